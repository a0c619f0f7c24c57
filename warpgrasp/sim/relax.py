"""Physics relaxation (GenDexGrasp): let contacts push penetrating fingers out of the object.

A short simulation (SimOptions.relax_time) of the validator's scene with the WRIST FIXED and the OBJECT FIXED (its
mass and inertia times relax_object_mass_scale, and its pose reset after every step: MuJoCo's contact acceleration
does not depend on mass, so a penetrating palm would push even a heavy object away), every joint PD-driven toward
the grasp's own q with soft gains (drive gains times relax_gain_scale: a stiff drive would hold a finger inside the
object against MuJoCo's soft contacts). Contacts push the fingers out; the settled joint values replace q.

The wrist is kept fixed on purpose: moving it would let the whole hand slide off the object to resolve one
finger's penetration and change the grasp the planner chose; GenDexGrasp also relaxes the joints only. Penetration
of the palm itself therefore stays (the final check reports it).
"""

from __future__ import annotations

import os
import threading
import time

import numpy as np

from ..errors import OptionsError
from ..grasps import Grasps
from .options import SimOptions
from .validate import _pose_of, get_scene, resolve_backend

__all__ = ["relax", "relax_joints"]


def _relax_cpu(scene, pose):
    import mujoco

    m, opt = scene.mj_model, scene.opt
    qpos_all, ctrl_all, _, _ = scene.setup(pose, squeeze=False)
    B = len(pose)
    q_out = np.full((B, len(scene.indep)), np.nan)
    moved = np.zeros(B)
    oq, ov = scene.obj_qadr, scene.obj_vadr
    local = threading.local()

    def one(i):
        d = getattr(local, "d", None)
        if d is None:
            d = local.d = mujoco.MjData(m)
        mujoco.mj_resetData(m, d)
        d.qpos[:] = qpos_all[i]
        d.ctrl[:] = ctrl_all[i]
        mujoco.mj_forward(m, d)
        fixed = qpos_all[i, oq:oq + 7]
        for _ in range(opt.relax_steps):  # the object is held in place (kinematic): reset after every step
            mujoco.mj_step(m, d)
            d.qpos[oq:oq + 7] = fixed
            d.qvel[ov:ov + 6] = 0.0
        q_out[i] = d.qpos[scene.hand_qadr]
        moved[i] = np.linalg.norm(d.qpos[oq:oq + 3] - qpos_all[i, oq:oq + 3])

    threads = max(1, min(int(opt.threads or (os.cpu_count() or 1)), B))
    if threads == 1:
        for i in range(B):
            one(i)
    else:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(threads) as ex:
            list(ex.map(one, range(B)))
    return q_out, moved


_hold_kernel = None


def _hold_object_kernel():
    """Warp kernel: put the object back at its pose and stop it, in every world."""
    global _hold_kernel
    if _hold_kernel is None:
        import warp as wp

        @wp.kernel(enable_backward=False)
        def hold(qpos: wp.array2d(dtype=float), qvel: wp.array2d(dtype=float), fixed: wp.array2d(dtype=float),
                 qadr: int, vadr: int):
            w = wp.tid()
            for k in range(7):
                qpos[w, qadr + k] = fixed[w, k]
            for k in range(6):
                qvel[w, vadr + k] = 0.0

        _hold_kernel = hold
    return _hold_kernel


def _relax_warp(scene, pose):
    import warp as wp

    from .validate import _WarpStepper

    qpos_all, ctrl_all, _, _ = scene.setup(pose, squeeze=False)
    B, W = len(pose), scene.worlds
    q_out = np.full((B, len(scene.indep)), np.nan)
    moved = np.zeros(B)
    oq = scene.obj_qadr
    stepper = getattr(scene, "_stepper", None)
    if stepper is None:
        stepper = scene._stepper = _WarpStepper(scene)
    d = stepper.d
    for start in range(0, B, W):
        idx = np.arange(start, min(B, start + W))
        g = np.concatenate([idx, np.full(W - len(idx), idx[0])])
        stepper.reset()
        d.qpos.assign(qpos_all[g].astype(np.float32))
        d.qvel.zero_()
        d.ctrl.assign(ctrl_all[g].astype(np.float32))
        d.xfrc_applied.zero_()
        fixed = wp.array(qpos_all[g][:, oq:oq + 7].astype(np.float32), dtype=float, device=scene.device)
        hold = _hold_object_kernel()
        for _ in range(scene.opt.relax_steps):  # the object is held in place (kinematic) after every step
            stepper.steps(1)
            wp.launch(hold, dim=W, inputs=[d.qpos, d.qvel, fixed, oq, scene.obj_vadr], device=scene.device)
        qe = d.qpos.numpy().astype(np.float64)
        q_out[idx] = qe[:len(idx)][:, scene.hand_qadr]
        moved[idx] = np.linalg.norm(qe[:len(idx), oq:oq + 3] - qpos_all[idx, oq:oq + 3], axis=1)
    return q_out, moved


def relax_joints(hand, obj, pose, device=None, options: SimOptions | None = None):
    """(relaxed poses [B, 9 + dof], object displacement [B] m) for a pose array; no checks recomputed."""
    opt = options or SimOptions()
    if not isinstance(opt, SimOptions):
        raise OptionsError(f"options must be a SimOptions, got {type(opt).__name__}")
    pose = _pose_of(hand, pose)
    B = len(pose)
    if B == 0:
        return pose.copy(), np.zeros(0)
    backend, dev = resolve_backend(opt, hand.device if device is None else device)
    worlds = min(max(1, int(opt.worlds)), B) if backend == "mujoco_warp" else 1
    scene = get_scene(hand, obj, opt, backend, dev, worlds, relax=True)
    q, moved = (_relax_cpu if backend == "mujoco_cpu" else _relax_warp)(scene, pose)
    out = pose.copy()
    ok = np.all(np.isfinite(q), axis=1)
    lo = np.where(np.isfinite(hand.dof_lower), hand.dof_lower, -np.inf)
    hi = np.where(np.isfinite(hand.dof_upper), hand.dof_upper, np.inf)
    out[ok, 9:] = np.clip(q[ok], lo, hi)  # a diverged simulation keeps the grasp's own joints
    return out, moved


def relax(hand, obj, grasps, device=None, options: SimOptions | None = None) -> Grasps:
    """Relax the grasps' joints in simulation (module docstring) and recompute their checks.

    grasps: Grasps or a [B, 9 + dof] array. Returns a new Grasps with the settled joints, penetration_mm /
    contact_count / self-penetration from planner.final_check, energies from planner.evaluate_energy, `valid` by the
    planner's default thresholds, pregrasp / squeeze recomputed when the input had them, and metadata["relax"].
    """
    from .. import planner
    from ..options import PlanOptions

    t0 = time.perf_counter()
    src = grasps if isinstance(grasps, Grasps) else Grasps(hand.name, tuple(hand.dof_names), _pose_of(hand, grasps))
    before = src.penetration_mm
    pose, moved = relax_joints(hand, obj, src.pose, device, options)
    opt = options or SimOptions()
    meta = dict(src.metadata)
    if len(pose) == 0:
        meta["relax"] = {"seconds": time.perf_counter() - t0}
        return Grasps(src.hand_name or hand.name, tuple(hand.dof_names), pose, metadata=meta)
    popt = PlanOptions()
    chk = planner.final_check(hand, obj, pose, popt)
    try:
        energy, terms = planner.evaluate_energy(hand, obj, pose, popt)
    except Exception:  # energies are a convenience here; the checks above are what relax promises
        energy, terms = None, {}
    terms = dict(terms)
    terms["self_penetration_mm"] = chk["self_penetration_mm"]
    valid = planner.is_valid(chk, popt)
    pregrasp = planner.pregrasp_poses(hand, pose, popt) if src.pregrasp is not None else None
    squeeze = planner.squeeze_poses(hand, pose, popt) if src.squeeze is not None else None
    if before is None:
        before = planner.final_check(hand, obj, src.pose, popt)["penetration_mm"]
    meta["relax"] = {"seconds": time.perf_counter() - t0, "relax_time": opt.relax_time,
                     "penetration_mm_before": np.asarray(before, dtype=np.float64).tolist(),
                     "max_object_motion_m": float(np.max(moved)), "wrist": "fixed"}
    return Grasps(src.hand_name or hand.name, tuple(hand.dof_names), pose, energy, terms, chk["penetration_mm"],
                  chk["contact_count"], valid, pregrasp, squeeze, meta)
