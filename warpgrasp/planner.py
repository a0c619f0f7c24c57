"""DiPGrasp planner: seeds -> batched local search (warpgrasp.search, Adam on all poses at once) -> final check.

A thin front-end: FPS seeds with a collision prefilter (`collision_free_seeds`), the search engine with the
DiPGrasp terms (`search.PLAN_TERMS`, re-matching every `inner_steps` steps, paper: 20 x 10), and
`checks.assemble_grasps` (energies, final check, validity, pregrasp / squeeze poses).
"""

from __future__ import annotations

import time
import warnings

import numpy as np
import warp as wp

from ._version import __version__
from .checks import assemble_grasps, final_check, is_valid, object_penetration_mm
from .depenetrate import depenetrate
from .devices import check_same_device, resolve_device
from .errors import OptionsError
from .grasps import Grasps
from .kinematics import check_pose
from .object_model import SEARCH_MESH_FACES, search_object
from .option_base import whole_number
from .options import PlanOptions
from .pregrasp import pregrasp_poses, squeeze_poses
from .search import PLAN_TERMS, adam_groups, chunk_size, chunks, descend, evaluate_energy, memory_per_pose, search_field
from .seeds import seed_options, seed_poses
from .squeeze import squeeze_refine
from .types import HandModel, ObjectModel

__all__ = ["plan", "optimize", "final_check", "evaluate_energy", "is_valid", "self_collision_mask", "memory_per_pose",
           "search_object", "warmup", "TERMS", "collision_free_seeds", "plan_metadata", "whole_number",
           "pregrasp_poses", "squeeze_poses", "adam_groups", "SEARCH_MESH_FACES"]

TERMS = PLAN_TERMS


def self_collision_mask(hand: HandModel) -> np.ndarray:
    """int [L, L]: the hand's self-collision mask (computed once by load_hand; see hand_model.self_collision_mask)."""
    return hand.self_collision_mask


def optimize(hand: HandModel, obj: ObjectModel, pose: np.ndarray, options: PlanOptions | None = None,
             steps: int | None = None, progress: bool | str = False) -> np.ndarray:
    """Run the batched local search from grasp vectors pose [B, 9 + dof]; returns the optimised poses.

    steps: total steps (default outer_steps x inner_steps); re-matching every inner_steps.
    """
    opt = options or PlanOptions()
    pose = check_pose(hand, pose)
    check_same_device(hand, obj)
    steps = opt.total_steps if steps is None else whole_number(steps, "steps")
    bar = _progress(progress, len(pose) * steps, "optimising")
    out = descend(hand, search_object(obj), pose, opt, steps, opt.inner_steps, PLAN_TERMS,
                  progress=bar.update if bar else None, cuda_graph=opt.cuda_graph, field=_field(obj, opt))
    if bar:
        bar.close()
    return out


def _check_size(hand, opt, num_grasps: int) -> None:
    """Refuse a plan above PlanOptions.max_grasps up front, saying what it would cost."""
    if num_grasps <= opt.max_grasps:
        return
    per = memory_per_pose(hand, opt)
    n_chunks = -(-num_grasps // chunk_size(hand, opt))
    cost = (f"it would need {num_grasps * per / 2**30:.1f} GB of working memory in all (run as {n_chunks} chunks of "
            f"PlanOptions.memory_budget_mb={opt.memory_budget_mb:g} MB)")
    if not wp.get_device(hand.device).is_cuda:
        # ~1,000 grasp-steps/s: an 8-DOF hand on a 2-core CPU (bench/results, plan-barrett-cpu)
        hours = num_grasps * opt.total_steps / 1000.0 / 3600.0
        took = f"{hours:.1f} hours" if hours < 48 else f"{hours / 24:.0f} days"
        cost += f" and roughly {took} on a CPU at ~1,000 grasp-steps/s ({opt.total_steps} steps per grasp)"
    raise OptionsError(f"num_grasps={num_grasps} exceeds PlanOptions.max_grasps={opt.max_grasps}: {cost}. Plan in "
                       "several calls (different seeds), or raise max_grasps if you mean it")


def _field(obj, opt):
    """The search's object field when options.object_field is on: built from the full mesh (not the decimated
    search copy), so the field is as accurate as the final check's BVH allows."""
    return search_field(obj, opt) if opt.object_field else None


def _optimize_chunks(hand, obj, seeds, opt, progress):
    """optimize() chunk by chunk: (poses of the finished chunks, interrupted). Ctrl-C (KeyboardInterrupt) keeps
    the finished chunks, so a long plan() returns what it has; with none finished it propagates."""
    done = []
    try:
        search_obj, field = search_object(obj), _field(obj, opt)
        for a, b in chunks(len(seeds), chunk_size(hand, opt)):
            bar = _progress(progress, (b - a) * opt.total_steps, "optimising")
            # descend splits each chunk again over opt.threads worker threads on CPU (same result)
            done.append(descend(hand, search_obj, seeds[a:b], opt, opt.total_steps, opt.inner_steps, PLAN_TERMS,
                                progress=bar.update if bar else None, cuda_graph=opt.cuda_graph, field=field))
            if bar:
                bar.close()
    except KeyboardInterrupt:
        if not done:
            raise
        return np.concatenate(done), True
    return np.concatenate(done), False


def _progress(progress, total, desc):
    if not progress:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc if progress is True else str(progress), unit="step", unit_scale=True,
                leave=False, mininterval=0.5)


def collision_free_seeds(hand, obj, count, rng, opt):
    """Seeds whose open hand does not penetrate the object: the coarse prefilter; colliding seeds are re-drawn
    farther out (offset x 1.25 per round), and dropped after seed_retries rounds."""
    pts, nrm = obj.numpy_surface()
    poses = seed_poses(hand, pts, nrm, count, rng, **seed_options(hand, opt))
    ok = np.zeros(count, dtype=bool)
    for round_ in range(opt.seed_retries + 1):
        todo = np.flatnonzero(~ok)
        if len(todo) == 0:
            break
        if round_ > 0:
            fresh = seed_poses(hand, pts, nrm, len(todo), rng, offset_scale=1.25 ** round_,
                               start=int(rng.integers(len(pts))), **seed_options(hand, opt))
            poses[todo] = fresh
        ok[todo] = object_penetration_mm(hand, obj, poses[todo], opt) <= 0.0
    return poses[ok]


def plan(hand: HandModel, obj: ObjectModel, num_grasps: int, seed: int = 0, device=None,
         options: PlanOptions | None = None, progress: bool = False) -> Grasps:
    """Plan `num_grasps` grasps of `hand` on `obj` (DiPGrasp). Returns all of them, valid first, by energy.

    device: must match the models' device when given (load both with device=...).
    num_grasps above options.max_grasps is refused (OptionsError with the memory and time it would need).
    Ctrl-C during the search returns the chunks already optimised, with metadata["interrupted"] = True.
    """
    opt = options or PlanOptions()
    if not isinstance(opt, PlanOptions):
        raise OptionsError(f"options must be a PlanOptions, got {type(opt).__name__}")
    check_same_device(hand, obj)
    num_grasps = whole_number(num_grasps, "num_grasps")
    seed = whole_number(seed, "seed")
    _check_size(hand, opt, num_grasps)
    if device is not None and resolve_device(device) != hand.device:
        raise OptionsError(f"device '{device}' differs from the hand's '{hand.device}'; load the hand and object with "
                           f"device='{device}'")
    check_same_device(hand, obj)
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    seeds = collision_free_seeds(hand, obj, num_grasps, rng, opt) if num_grasps else np.zeros((0, hand.pose_size))
    pose, interrupted = _optimize_chunks(hand, obj, seeds, opt, progress) if len(seeds) else (seeds, False)
    pose = depenetrate(hand, obj, pose, opt)  # out of the object and of itself (warpgrasp.depenetrate)
    pose = squeeze_refine(hand, obj, pose, opt)  # close each finger onto the object (warpgrasp.squeeze)
    grasps = assemble_grasps(hand, obj, pose, opt)
    grasps.metadata.update(plan_metadata(hand, obj, opt, seed, num_grasps, len(seeds), time.perf_counter() - t0))
    if interrupted:  # Ctrl-C during the search: the finished chunks only
        grasps.metadata.update(interrupted=True, completed=len(pose))
    return grasps.sorted()


def plan_metadata(hand, obj, opt, seed, requested, seeded, seconds) -> dict:
    """Grasps.metadata of a planning run: hand file and hash, object, options, seed, version, device, counts."""
    import hashlib

    with open(hand.description_path, "rb") as f:
        digest = hashlib.sha256(f.read()).hexdigest()[:16]
    return {"hand_file": hand.description_path, "hand_sha256": digest, "object": obj.name, "object_source": obj.source,
            "object_faces": int(len(obj.faces)), "options": opt.to_dict(), "seed": int(seed), "version": __version__,
            "device": hand.device, "requested": requested, "seeded": seeded, "seconds": seconds}


def warmup(device: str = "cpu") -> None:
    """Compile the planner kernels (a 2-grasp plan of the smallest shipped hand on a cube)."""
    from .hand_model import load_hand, list_hands
    from .object_model import load_object

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        name = "parallel_jaw" if "parallel_jaw" in list_hands() else list_hands()[0]
        plan(load_hand(name, device=device), load_object("cube", device=device), 2,
             options=PlanOptions(outer_steps=1, inner_steps=2))
