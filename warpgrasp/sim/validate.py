"""Shake-test validator on Newton + MuJoCo, under a named protocol (warpgrasp.sim.protocols).

Per grasp, in the scene of warpgrasp.sim.scene (wrist frame, gravity off):
1. penetration: the deepest hand-object contact at the grasp pose, and at the start pose (the pregrasp) when the
   protocol has an approach; deeper than max_start_penetration (when > 0) fails ("penetration").
2. approach (approach_time > 0): from the pregrasp (Grasps.pregrasp, else the grasp's wrist with the joints
   pregrasp_open_fraction toward open) the wrist and joint targets move to the grasp in approach_segments steps;
   then squeeze (settle_time): the joint targets move to the squeeze pose ("pose": Grasps.squeeze, else
   squeeze_fraction toward closed; "step": squeeze_prismatic / squeeze_revolute past the grasp; "off").
   URDF mimic joints are MuJoCo joint equalities, their drives get consistent targets.
3. contact: at the end of squeezing the hand must touch the object (min_contacts contacts, "no contact"); the
   object must have moved less than max_settle_drift ("settle drift").
4. pushes: a force push_accel x object mass at the centre of mass along +x, -x, +y, -y, +z, -z (object frame),
   each from the settled state, for up to push_time; the object's displacement and rotation from the reference
   (drift_reference: the start pose or the settled pose) are sampled every check_interval and the WORST sample
   counts; a direction fails when it reaches max_drift or max_rotation ("drift" / "rotation"). With early_exit
   the grasp stops at its first failure (directions not run are NaN); with steady_exit a window ends once the
   object is at rest with room to the limits (drift.SteadyExit).
success = no failure above and a finite simulation ("diverged").

Backends: "mujoco_cpu" steps the one MjModel with mujoco.mj_step, grasps spread over threads, the six directions
one after another in one MjData from a saved state; "mujoco_warp" runs, by SimOptions.warp_schedule, six worlds per
grasp ("directions": one direction each, the whole sequence, every window in full) or one world per grasp ("queue":
warp_queue.py, the directions in turn as on the CPU, finished worlds refilled), `SimOptions.worlds` worlds per
launch, the drift tracked on the device (kernels/sim.py) and the step loop replayed as a CUDA graph.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import OptionsError
from ..grasps import Grasps
from ..io import atomic_write
from .drift import SteadyExit, WorstDrift
from .sequence import (DIRECTIONS, empty_results, gate_penetration, label_failures, phases, push_failure,
                       warp_penetrations)
from .options import SimOptions
from .scene import clear_cache, get_scene, grasp_poses, object_collision_parts, resolve_backend
from .steppers import map_threads, thread_count, thread_data, warp_stepper
from .warp_queue import run_warp_queue

__all__ = ["validate", "ValidationReport", "DIRECTIONS", "DIRECTION_NAMES", "FAILURES", "clear_cache",
           "object_collision_parts", "resolve_backend"]

DIRECTION_NAMES = ("+x", "-x", "+y", "-y", "+z", "-z")
FAILURES = ("", "penetration", "no contact", "settle drift", "drift", "rotation", "diverged")


# ---------------------------------------------------------------------------------------------------------------------
# report
# ---------------------------------------------------------------------------------------------------------------------
@dataclass
class ValidationReport:
    """Shake-test outcome of B grasps under `protocol`. Per grasp arrays first, then aggregates.

    success [B] bool; failure [B] str: the first failure (FAILURES; "" for a success);
    drift / rotation [B, 6]: worst object displacement (m) / rotation (rad) over each push window, from the
    protocol's reference pose, directions DIRECTION_NAMES (object frame), NaN where not run;
    settle_drift [B] m: object motion from the start to the end of squeezing; contact_count [B]: hand-object
    contacts at the end of squeezing; penetration_mm [B]: deepest hand-object contact at the grasp pose (MuJoCo,
    against the collision geometry); start_penetration_mm [B]: the deepest of the grasp and start poses (what the
    start-penetration gate reads); settled_q [B, dof] joints after squeezing.
    diversity_rad: mean over joints of the std of the joint values of the successful grasps (m for prismatic joints).
    """

    success: np.ndarray
    drift: np.ndarray
    rotation: np.ndarray
    settle_drift: np.ndarray
    contact_count: np.ndarray
    penetration_mm: np.ndarray
    settled_q: np.ndarray
    success_rate: float
    num_grasps: int
    num_success: int
    mean_penetration_mm: float
    max_penetration_mm: float
    diversity_rad: float
    seconds: float
    grasps_per_second: float
    device: str
    backend: str
    object_collision: str
    protocol: str = ""
    failure: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=object))
    start_penetration_mm: np.ndarray = field(default_factory=lambda: np.zeros(0))
    hand_name: str = ""
    object_name: str = ""
    object_mass: float = 0.0
    dof_names: tuple = ()
    options: dict = field(default_factory=dict)
    notes: tuple = ()

    def summary(self) -> str:
        return (f"{self.num_success}/{self.num_grasps} grasps hold ({100 * self.success_rate:.1f}%, protocol "
                f"{self.protocol}), penetration mean {self.mean_penetration_mm:.2f} mm max "
                f"{self.max_penetration_mm:.2f} mm, diversity {self.diversity_rad:.3f}, {self.grasps_per_second:.1f} "
                f"grasps/s on {self.device} ({self.backend}, object: {self.object_collision})")

    def failure_counts(self) -> dict:
        """{failure: count} over the failed grasps."""
        names, counts = np.unique(np.asarray(self.failure, dtype=str)[~np.asarray(self.success, bool)],
                                  return_counts=True)
        return {str(n): int(c) for n, c in zip(names, counts)}

    def to_dict(self, per_grasp: bool = True) -> dict:
        d = {"protocol": self.protocol, "success_rate": _num(self.success_rate), "num_grasps": int(self.num_grasps),
             "num_success": int(self.num_success), "failures": self.failure_counts(),
             "mean_penetration_mm": _num(self.mean_penetration_mm),
             "max_penetration_mm": _num(self.max_penetration_mm), "diversity_rad": _num(self.diversity_rad),
             "seconds": _num(self.seconds), "grasps_per_second": _num(self.grasps_per_second),
             "device": self.device, "backend": self.backend, "object_collision": self.object_collision,
             "hand": self.hand_name, "object": self.object_name, "object_mass": _num(self.object_mass),
             "dof_names": list(self.dof_names), "directions": list(DIRECTION_NAMES), "options": _jsonable(self.options),
             "notes": list(self.notes)}
        if per_grasp:
            d["grasps"] = [{"success": bool(self.success[i]), "failure": str(self.failure[i]),
                            "drift": _nums(self.drift[i]), "rotation": _nums(self.rotation[i]),
                            "settle_drift": _num(self.settle_drift[i]), "contact_count": int(self.contact_count[i]),
                            "penetration_mm": _num(self.penetration_mm[i]),
                            "start_penetration_mm": _num(self.start_penetration_mm[i]),
                            "settled_q": _nums(self.settled_q[i])} for i in range(self.num_grasps)]
        return d

    def save_json(self, path: str) -> None:
        text = json.dumps(self.to_dict(), indent=1)

        def write(tmp):
            with open(tmp, "w") as f:
                f.write(text)

        atomic_write(path, write)


def _num(x):
    x = float(x)
    return x if math.isfinite(x) else None  # JSON has no NaN / inf


def _nums(a):
    return [_num(v) for v in np.asarray(a).reshape(-1)]


def _jsonable(d: dict) -> dict:
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}


# ---------------------------------------------------------------------------------------------------------------------
# backend: MuJoCo C, stepped directly
# ---------------------------------------------------------------------------------------------------------------------
def _run_cpu(scene, st, bar=None):
    import mujoco

    opt, m = scene.opt, scene.mj_model
    B = len(st["p_obj"])
    oq = scene.obj_qadr
    out = empty_results(B, len(scene.indep))
    schedule = phases(scene, st)
    n_push, n_check = opt.push_steps, opt.check_steps
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    size = mujoco.mj_stateSize(m, spec)

    def depth_at(d, qpos):
        mujoco.mj_resetData(m, d)
        d.qpos[:] = qpos
        mujoco.mj_forward(m, d)
        nc = d.ncon
        if nc == 0:
            return 0, 0.0
        c = d.contact
        return scene.hand_object_contacts(c.geom1[:nc], c.geom2[:nc], c.dist[:nc])

    def one(i):
        d = thread_data(scene)
        _, pen = depth_at(d, st["qpos_grasp"][i])
        start_pen = max(pen, depth_at(d, st["qpos_start"][i])[1]) if scene.approach else pen
        out["penetration"][i], out["start_penetration"][i] = pen, start_pen
        fail = ""
        if gate_penetration(opt, start_pen):
            fail = "penetration"
            if opt.early_exit:
                out["failure"][i] = fail
                return
        mujoco.mj_resetData(m, d)
        d.qpos[:] = st["qpos_start"][i]
        d.ctrl[:] = st["ctrl_start"][i]
        mujoco.mj_forward(m, d)
        p_start, r_start = d.qpos[oq:oq + 3].copy(), d.qpos[oq + 3:oq + 7].copy()
        for c_from, c_to, segs in schedule:
            for j, n in enumerate(segs):
                d.ctrl[:] = c_from[i] + (c_to[i] - c_from[i]) * ((j + 1) / len(segs))
                mujoco.mj_step(m, d, n)
        mujoco.mj_forward(m, d)  # contacts at the settled state
        nc = d.ncon
        if nc:
            c = d.contact
            out["contact_count"][i] = scene.hand_object_contacts(c.geom1[:nc], c.geom2[:nc], c.dist[:nc])[0]
        p0, r0 = d.qpos[oq:oq + 3].copy(), d.qpos[oq + 3:oq + 7].copy()
        out["settle_drift"][i] = np.linalg.norm(p0 - p_start)
        out["settled_q"][i] = d.qpos[scene.hand_qadr]
        if not fail and not np.all(np.isfinite(d.qpos)):
            fail = "diverged"
        if not fail and out["contact_count"][i] < opt.min_contacts:
            fail = "no contact"
        if not fail and not out["settle_drift"][i] < opt.max_settle_drift:
            fail = "settle drift"
        if fail and opt.early_exit:
            out["failure"][i] = fail
            return
        ref_p, ref_r = (p_start, r_start) if opt.drift_reference == "start" else (p0, r0)
        state = np.empty(size)
        mujoco.mj_getState(m, d, state, spec)
        f = (DIRECTIONS * (opt.push_accel * scene.mass)) @ st["R"][i]  # rows: R^T f (force in the wrist frame)
        for k in range(6):
            mujoco.mj_setState(m, d, state, spec)
            d.xfrc_applied[:] = 0.0
            d.xfrc_applied[scene.obj_mjbody, 0:3] = f[k]
            track = WorstDrift(ref_p, ref_r, opt.max_drift, opt.max_rotation)
            steady = SteadyExit(opt.steady_time, opt.steady_speed, opt.steady_rate, n_push * opt.dt,
                                opt.steady_margin) \
                if opt.steady_exit else None
            done = 0
            while done < n_push:
                n = min(n_check, n_push - done)
                mujoco.mj_step(m, d, n)
                done += n
                if track.update_qpos(d.qpos, oq):
                    if opt.early_exit:
                        break
                elif steady is not None and steady.update(done * opt.dt, d.qpos, oq, track):
                    break
            out["drift"][i, k], out["rotation"][i, k] = track.drift[0], track.rotation[0]
            if track.failed[0] and not fail:
                fail = push_failure(opt, track.drift[0], track.rotation[0])
                if opt.early_exit:
                    break
        d.xfrc_applied[:] = 0.0
        out["failure"][i] = fail

    map_threads(one, B, thread_count(opt, B), bar)
    return out


# ---------------------------------------------------------------------------------------------------------------------
# backend: mujoco_warp, batched worlds (6 per grasp, one push direction each)
# ---------------------------------------------------------------------------------------------------------------------
def _run_warp(scene, st, worlds: int, bar=None):
    import warp as wp

    from ..kernels.sim import track_object

    opt = scene.opt
    B = len(st["p_obj"])
    W = worlds
    per_call = W // 6
    oq = scene.obj_qadr
    out = empty_results(B, len(scene.indep))
    stepper = warp_stepper(scene, W)
    d = stepper.d
    nbody = scene.mj_model.nbody
    schedule = phases(scene, st)
    n_push, n_check = opt.push_steps, opt.check_steps
    dev = scene.device
    # the stepper's arrays, not fresh ones: the "track" graph captured by an earlier call writes these addresses
    ref, drift, rot = (stepper.buffer("track_ref", (W, 7)), stepper.buffer("track_drift", W),
                       stepper.buffer("track_rot", W))
    f32 = np.float32

    for start in range(0, B, per_call):
        idx = np.arange(start, min(B, start + per_call))
        g = np.repeat(idx, 6)  # grasp of each world
        g = np.concatenate([g, np.full(W - len(g), idx[0])])  # pad unused worlds with a copy
        k = np.tile(np.arange(6), per_call)[:W]
        first = 6 * np.arange(len(idx))  # first world of each grasp
        pen, spen = warp_penetrations(scene, stepper, st, g)
        out["penetration"][idx], out["start_penetration"][idx] = pen[first], spen[first]
        stepper.reset()
        d.qpos.assign(st["qpos_start"][g].astype(f32))
        d.qvel.zero_()
        d.ctrl.assign(st["ctrl_start"][g].astype(f32))
        d.xfrc_applied.zero_()
        stepper.forward()
        q_start = d.qpos.numpy().astype(np.float64)
        for c_from, c_to, segs in schedule:
            for j, n in enumerate(segs):
                d.ctrl.assign((c_from[g] + (c_to[g] - c_from[g]) * ((j + 1) / len(segs))).astype(f32))
                stepper.steps(n)
        stepper.forward()
        qs = d.qpos.numpy().astype(np.float64)
        wid, geom, dist = stepper.contacts()
        for j, i in enumerate(idx):
            w = first[j]
            out["settle_drift"][i] = np.linalg.norm(qs[w, oq:oq + 3] - q_start[w, oq:oq + 3])
            out["settled_q"][i] = qs[w, scene.hand_qadr]
            sel = wid == w
            out["contact_count"][i] = scene.hand_object_contacts(geom[sel, 0], geom[sel, 1], dist[sel])[0]
        src = q_start if opt.drift_reference == "start" else qs
        ref.assign(src[:, oq:oq + 7].astype(f32))
        drift.zero_()
        rot.zero_()
        xf = np.zeros((W, nbody, 6), dtype=f32)
        R = st["R"][g]
        xf[:, scene.obj_mjbody, 0:3] = np.einsum("wj,wjk->wk", DIRECTIONS[k] * (opt.push_accel * scene.mass), R)
        d.xfrc_applied.assign(wp.array(xf, dtype=wp.spatial_vector, device=dev))
        done, checks = 0, 0
        while done < n_push:
            n = min(n_check, n_push - done)
            stepper.steps(n, after=lambda: track_object(d.qpos, oq, ref, drift, rot, device=dev), key="track")
            done += n
            checks += 1
            if opt.early_exit and checks % 10 == 0:  # a host read every 10 samples: stop when every world failed
                with np.errstate(invalid="ignore"):
                    alive = (drift.numpy() < opt.max_drift) & (rot.numpy() < opt.max_rotation)
                if not alive[:6 * len(idx)].any():
                    break
        dr, ro = drift.numpy().astype(np.float64), rot.numpy().astype(np.float64)
        for j, i in enumerate(idx):
            w = slice(first[j], first[j] + 6)
            out["drift"][i], out["rotation"][i] = dr[w], ro[w]
        d.xfrc_applied.zero_()
        if bar is not None:
            bar.update(len(idx))
    label_failures(opt, out)
    return out


# ---------------------------------------------------------------------------------------------------------------------
# public entry point
# ---------------------------------------------------------------------------------------------------------------------
def _worlds(opt: SimOptions, B: int) -> int:
    """Worlds per mujoco_warp launch: a multiple of 6, no more than the batch needs."""
    W = max(6, (int(opt.worlds) // 6) * 6)
    return min(W, 6 * max(1, B))


def _extra_pose(grasps, name, B, hand):
    v = getattr(grasps, name, None) if isinstance(grasps, Grasps) else None
    if v is None:
        return None
    v = grasp_poses(hand, v, f"grasps.{name}")
    return v if len(v) == B else None


def validate(hand, obj, grasps, device=None, options: SimOptions | None = None, progress: bool = False
             ) -> ValidationReport:
    """Shake-test every grasp under options.protocol (module docstring); returns a ValidationReport.

    hand / obj: HandModel / ObjectModel (same device); grasps: Grasps (its pregrasp / squeeze poses are used when
    present) or a [B, 9 + dof] array. device: None = the hand's device; "cpu" runs MuJoCo C, a CUDA device
    mujoco_warp (SimOptions.backend overrides). options: SimOptions(), i.e. the "dexgraspbench" protocol, if None.
    """
    opt = options or SimOptions()
    if not isinstance(opt, SimOptions):
        raise OptionsError(f"options must be a SimOptions, got {type(opt).__name__}")
    t0 = time.perf_counter()
    pose = grasp_poses(hand, grasps)
    B = len(pose)
    pregrasp = _extra_pose(grasps, "pregrasp", B, hand) if opt.pregrasp == "grasps" else None
    squeeze = _extra_pose(grasps, "squeeze", B, hand)
    notes = []
    if pregrasp is not None and opt.approach_steps > 0:
        from ..rotations import r6_to_matrix

        dR = np.einsum("bji,bjk->bik", r6_to_matrix(pose[:, 3:9]), r6_to_matrix(pregrasp[:, 3:9]))
        if np.any(np.abs(dR - np.eye(3)) > 1e-6):
            notes.append("pregrasp wrist rotations differ from the grasps'; the approach keeps the grasp's rotation")
    backend, dev = resolve_backend(opt, hand.device if device is None else device)
    scene = get_scene(hand, obj, opt, backend, dev)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=B, desc="validating" if progress is True else str(progress), unit="grasp", leave=False)
    try:
        if B:
            st = scene.setup(pose, pregrasp, squeeze)
            if backend == "mujoco_cpu":
                res = _run_cpu(scene, st, bar)
            elif opt.warp_schedule == "queue":
                res = run_warp_queue(scene, st, opt.worlds, bar)
            else:
                res = _run_warp(scene, st, _worlds(opt, B), bar)
        else:
            res = empty_results(0, hand.dof)
    finally:
        if bar is not None:
            bar.close()
    failure = res["failure"]
    success = np.array([f == "" for f in failure], dtype=bool)
    pen = 1e3 * res["penetration"]
    q = pose[success, 9:]
    diversity = float(np.mean(np.std(q, axis=0))) if len(q) >= 2 and hand.dof else 0.0
    seconds = time.perf_counter() - t0
    if "failed" in scene.object_collision:
        notes.append("convex decomposition failed; the object collides as its convex hull")
    return ValidationReport(
        success=success, drift=res["drift"], rotation=res["rotation"], settle_drift=res["settle_drift"],
        contact_count=res["contact_count"], penetration_mm=pen, settled_q=res["settled_q"],
        success_rate=float(success.mean()) if B else 0.0, num_grasps=B, num_success=int(success.sum()),
        mean_penetration_mm=float(pen.mean()) if B else 0.0, max_penetration_mm=float(pen.max()) if B else 0.0,
        diversity_rad=diversity, seconds=seconds, grasps_per_second=B / seconds if seconds > 0 else 0.0, device=dev,
        backend=backend, object_collision=scene.object_collision, protocol=opt.protocol, failure=failure,
        start_penetration_mm=1e3 * res["start_penetration"], hand_name=hand.name, object_name=obj.name,
        object_mass=scene.mass, dof_names=tuple(hand.dof_names), options=opt.to_dict(), notes=tuple(notes))
