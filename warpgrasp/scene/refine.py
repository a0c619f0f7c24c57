"""Refinement of coarse grasps (a network's predictions, another planner's output): a short DiPGrasp descent.

`refine` runs the search engine (warpgrasp.search, the planner's DiPGrasp terms) from the given poses for `steps` steps, re-matching the nearest object points at
every step (inner_steps = 1: coarse poses move far enough in one step that stale correspondences mislead), with
REFINE_OPTIONS (a faster step decay and less momentum than planning: the first steps travel centimetres, the last
ones settle), then the planner's finishing steps (warpgrasp.depenetrate, warpgrasp.squeeze) and its final check; a grasp that
passed the check as given and fails it after refinement comes back as given. The total energy before and after (PlanOptions weights, full mesh) is kept
per grasp and as means in metadata (energy_before, energy_after, energy_before_mean, energy_after_mean).
"""

from __future__ import annotations

import time

import numpy as np

from ..checks import assemble_grasps
from ..depenetrate import depenetrate
from ..devices import check_same_device
from ..errors import OptionsError
from ..grasps import Grasps
from ..kinematics import check_pose
from ..object_model import search_object
from ..option_base import whole_number
from ..options import PlanOptions
from ..search import PLAN_TERMS, descend, evaluate
from ..squeeze import squeeze_refine
from ..types import HandModel, ObjectModel

__all__ = ["refine", "REFINE_OPTIONS"]

# Defaults for refinement: re-match every step, decay the steps faster than planning (13 steps, not 200) and
# less momentum (beta1 0.5: a pose that starts inside the object turns back within a step or two). Measured on
# Barrett / can grasps perturbed by 1-2 cm, 10 degrees and 0.2 rad: median energy 1.4x the unperturbed one after
# 13 steps (beta1 0.9: 1.6x, and half as many valid).
REFINE_OPTIONS = dict(inner_steps=1, lr_decay=0.9, beta1=0.5)


def refine(hand: HandModel, obj: ObjectModel, grasps, steps: int = 13, options: PlanOptions | None = None) -> Grasps:
    """Refine grasps (Grasps or a [B, 9 + dof] array, object frame) on `obj` for `steps` optimiser steps.

    options: PlanOptions for the energies, checks and step sizes; None uses PlanOptions() with REFINE_OPTIONS.
    inner_steps is always 1 (re-match every step). A grasp that passes the final check as given and fails it
    after refinement is returned as given (metadata refine_kept_input counts them). Returns Grasps in the input
    order (not sorted) with metadata energy_before / energy_after (lists, per grasp) and their means.
    """
    steps = whole_number(steps, "steps")
    if options is None:
        opt = PlanOptions(**REFINE_OPTIONS)
    elif isinstance(options, PlanOptions):
        opt = options.replace(inner_steps=1)
    else:
        raise OptionsError(f"options must be a PlanOptions, got {type(options).__name__}")
    opt = opt.replace(outer_steps=max(steps, 1))
    if isinstance(grasps, Grasps):
        if grasps.dof_names and tuple(grasps.dof_names) != tuple(hand.dof_names):
            raise OptionsError(f"grasps are for hand '{grasps.hand_name}' (joints differ from '{hand.name}')")
        pose, meta = grasps.pose, dict(grasps.metadata)
    else:
        pose, meta = grasps, {}
    pose = check_pose(hand, pose, "grasps")
    check_same_device(hand, obj)
    t0 = time.perf_counter()
    before = evaluate(hand, obj, pose, opt, PLAN_TERMS)[0] if len(pose) else np.zeros(0)
    if len(pose) and steps > 0:
        out = descend(hand, search_object(obj), pose, opt, steps, 1, PLAN_TERMS, cuda_graph=opt.cuda_graph)
        # the planner's finishing steps: out of the object, then each finger closed onto it (the descent leaves
        # fingers hovering beyond the 1 mm contact distance, so refined grasps would otherwise touch nothing)
        out = squeeze_refine(hand, obj, depenetrate(hand, obj, out, opt), opt)
    else:
        out = pose.copy()
    result = assemble_grasps(hand, obj, out, opt)
    kept = np.zeros(len(out), dtype=bool)
    if len(out) and steps > 0:  # never worse: a grasp valid as given stays as given where its refinement is not
        kept = assemble_grasps(hand, obj, pose, opt).valid & ~result.valid
        if kept.any():
            out = np.where(kept[:, None], pose, out)
            result = assemble_grasps(hand, obj, out, opt)
    after = result.energy if len(out) else np.zeros(0)
    meta.update(refine_steps=steps, refine_kept_input=int(kept.sum()), refine_seconds=time.perf_counter() - t0, refine_options=opt.to_dict(),
                energy_before=before.tolist(), energy_after=np.asarray(after).tolist(),
                energy_before_mean=float(np.mean(before)) if len(before) else 0.0,
                energy_after_mean=float(np.mean(after)) if len(after) else 0.0,
                object=obj.name, object_source=obj.source)
    result.metadata = meta
    return result
