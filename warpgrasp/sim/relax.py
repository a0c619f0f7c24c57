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

import time

import numpy as np

from ..checks import final_check, is_valid
from ..errors import OptionsError
from ..grasps import Grasps
from ..options import PlanOptions
from ..search import evaluate_energy
from ..squeeze_force import squeeze_targets
from .options import SimOptions
from .scene import get_scene, grasp_poses, resolve_backend
from .steppers import map_threads, thread_count, thread_data, warp_stepper

__all__ = ["relax", "relax_joints"]


def _relax_cpu(scene, pose):
    import mujoco

    m, opt = scene.mj_model, scene.opt
    st = scene.setup(pose, squeeze_mode="off")
    qpos_all, ctrl_all = st["qpos_grasp"], st["ctrl_grasp"]
    B = len(pose)
    q_out = np.full((B, len(scene.indep)), np.nan)
    moved = np.zeros(B)
    oq, ov = scene.obj_qadr, scene.obj_vadr

    def one(i):
        d = thread_data(scene)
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

    map_threads(one, B, thread_count(opt, B))
    return q_out, moved


def _relax_warp(scene, pose, worlds: int):
    from ..kernels.sim import hold_object

    st = scene.setup(pose, squeeze_mode="off")
    qpos_all, ctrl_all = st["qpos_grasp"], st["ctrl_grasp"]
    B, W = len(pose), worlds
    q_out = np.full((B, len(scene.indep)), np.nan)
    moved = np.zeros(B)
    oq = scene.obj_qadr
    stepper = warp_stepper(scene, W)
    d = stepper.d
    fixed = stepper.buffer("hold_fixed", (W, 7))  # the stepper's: the "hold" graph of an earlier call writes it
    for start in range(0, B, W):
        idx = np.arange(start, min(B, start + W))
        g = np.concatenate([idx, np.full(W - len(idx), idx[0])])
        stepper.reset()
        d.qpos.assign(qpos_all[g].astype(np.float32))
        d.qvel.zero_()
        d.ctrl.assign(ctrl_all[g].astype(np.float32))
        d.xfrc_applied.zero_()
        fixed.assign(qpos_all[g][:, oq:oq + 7].astype(np.float32))
        for _ in range(scene.opt.relax_steps):  # the object is held in place (kinematic) after every step
            stepper.steps(1, after=lambda: hold_object(d.qpos, d.qvel, fixed, oq, scene.obj_vadr,
                                                       device=scene.device), key="hold")
        qe = d.qpos.numpy().astype(np.float64)
        q_out[idx] = qe[:len(idx)][:, scene.hand_qadr]
        moved[idx] = np.linalg.norm(qe[:len(idx), oq:oq + 3] - qpos_all[idx, oq:oq + 3], axis=1)
    return q_out, moved


def relax_joints(hand, obj, pose, device=None, options: SimOptions | None = None):
    """(relaxed poses [B, 9 + dof], object displacement [B] m) for a pose array; no checks recomputed."""
    opt = options or SimOptions()
    if not isinstance(opt, SimOptions):
        raise OptionsError(f"options must be a SimOptions, got {type(opt).__name__}")
    pose = grasp_poses(hand, pose)
    B = len(pose)
    if B == 0:
        return pose.copy(), np.zeros(0)
    backend, dev = resolve_backend(opt, hand.device if device is None else device)
    scene = get_scene(hand, obj, opt, backend, dev, relax=True)
    if backend == "mujoco_cpu":
        q, moved = _relax_cpu(scene, pose)
    else:
        q, moved = _relax_warp(scene, pose, min(max(1, int(opt.worlds)), B))
    out = pose.copy()
    ok = np.all(np.isfinite(q), axis=1)
    lo = np.where(np.isfinite(hand.dof_lower), hand.dof_lower, -np.inf)
    hi = np.where(np.isfinite(hand.dof_upper), hand.dof_upper, np.inf)
    out[ok, 9:] = np.clip(q[ok], lo, hi)  # a diverged simulation keeps the grasp's own joints
    return out, moved


def relax(hand, obj, grasps, device=None, options: SimOptions | None = None,
          check_options: PlanOptions | None = None) -> Grasps:
    """Relax the grasps' joints in simulation (module docstring) and recompute their checks.

    grasps: Grasps or a [B, 9 + dof] array. options: the simulation (SimOptions() if None). check_options: the
    thresholds that judge the relaxed grasps (a PlanOptions, or any object with its threshold fields; PlanOptions()
    if None) - pass the options the grasps were planned with. Returns a new Grasps with the settled joints,
    penetration_mm / contact_count / valid / terms["self_penetration_mm", "opposition"] from
    warpgrasp.checks.final_check and is_valid, energy and terms from warpgrasp.search.evaluate_energy (check_options'
    weights), pregrasp / squeeze recomputed when the input had them (same
    wrist; joints pregrasp_open_fraction toward open of check_options; the squeeze by
    squeeze_force.squeeze_targets under check_options, as the planner makes them), and metadata["relax"].
    """
    t0 = time.perf_counter()
    copt = check_options if check_options is not None else PlanOptions()
    if isinstance(grasps, Grasps):
        grasp_poses(hand, grasps)  # checked: a Grasps must name the hand's joints
        src = grasps
    else:
        src = Grasps(hand.name, tuple(hand.dof_names), grasp_poses(hand, grasps))
    before = src.penetration_mm
    pose, moved = relax_joints(hand, obj, src.pose, device, options)
    opt = options or SimOptions()
    meta = dict(src.metadata)
    if len(pose) == 0:
        meta["relax"] = {"seconds": time.perf_counter() - t0}
        return Grasps(hand.name, tuple(hand.dof_names), pose, metadata=meta)
    chk = final_check(hand, obj, pose, copt)
    energy, terms = evaluate_energy(hand, obj, pose, copt)  # DiPGrasp energies with check_options' weights
    terms.update(self_penetration_mm=chk["self_penetration_mm"], opposition=chk["opposition"])
    valid = is_valid(chk, copt)
    q = pose[:, 9:]
    pregrasp = squeeze = None
    if src.pregrasp is not None:  # the wrist did not move, so the planner's back-off stays as it was
        pregrasp = np.array(src.pregrasp, dtype=np.float64)
        pregrasp[:, 9:] = q + copt.pregrasp_open_fraction * (hand.open_q - q)
    if src.squeeze is not None:  # as the planner makes it (check_options.squeeze_mode)
        squeeze = squeeze_targets(hand, obj, pose, copt)
    if before is None:
        before = final_check(hand, obj, src.pose, copt)["penetration_mm"]
    meta["relax"] = {"seconds": time.perf_counter() - t0, "relax_time": opt.relax_time,
                     "penetration_mm_before": np.asarray(before, dtype=np.float64).tolist(),
                     "max_object_motion_m": float(np.max(moved)), "wrist": "fixed"}
    return Grasps(hand.name, tuple(hand.dof_names), pose, energy, terms, chk["penetration_mm"],
                  chk["contact_count"], valid, pregrasp, squeeze, meta)
