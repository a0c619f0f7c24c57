"""Shake-test validator (GenDexGrasp evaluation) on Newton + MuJoCo.

Scene, one per (hand, object, options): the hand's root link is welded to the world at the identity, so the scene
is simulated in the WRIST frame; the object is a free body placed at T_wrist^-1 (it sits at the origin of the object
frame). Gravity is off, so this is the same physics as a fixed wrist at T_wrist, and one compiled model serves every
grasp (only qpos / ctrl / forces change per grasp, no recompilation). Push forces given along object-frame axes are
rotated into the wrist frame; drift lengths and rotation angles do not depend on the frame.

Per grasp: joints start at the grasp's q; every independent joint is PD-driven toward its squeeze target
q + step * sign(q_closed - q) (step: squeeze_prismatic m / squeeze_revolute rad; no squeeze for joints already at the
closed pose; clipped to the joint limits, not to q_closed, so a blocked finger presses). URDF mimic joints become
MuJoCo joint equalities and their drives get the consistent target. Settle for settle_time, then six pushes
(+x, -x, +y, -y, +z, -z in the object frame, force push_accel * mass at the centre of mass for push_time), each from
the settled state. success = every drift < max_drift, every rotation < max_rotation, settle drift < max_settle_drift
(a start that penetrates ejects the object while settling) and a finite simulation.

Object collision: MuJoCo collides a mesh geom as its convex hull, so convex objects use their hull, other objects a
V-HACD convex decomposition (trimesh + vhacdx, cached per object); the report says which. Mass, centre of mass and
inertia come from the ObjectModel (or SimOptions.object_density), never from the collision parts.

Backends: "mujoco_cpu" steps solver.mj_model / mj_data with mujoco.mj_step directly (Newton builds and converts the
model; no per-step Python work), grasps spread over threads; "mujoco_warp" runs SimOptions.worlds worlds per call,
six per grasp (one push direction each: settle, then push, no state restore).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import threading
import time
import warnings
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from ..errors import OptionsError
from ..grasps import Grasps, atomic_write
from .options import SimOptions

__all__ = ["validate", "ValidationReport", "DIRECTIONS", "DIRECTION_NAMES"]

DIRECTIONS = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.float64)
DIRECTION_NAMES = ("+x", "-x", "+y", "-y", "+z", "-z")


# ---------------------------------------------------------------------------------------------------------------------
# report
# ---------------------------------------------------------------------------------------------------------------------
@dataclass
class ValidationReport:
    """Shake-test outcome of B grasps. Per grasp arrays first, then aggregates.

    drift / rotation: [B, 6] object displacement (m) / rotation (rad) after each push, directions DIRECTION_NAMES
    (object frame); settle_drift [B] object displacement while settling (m); contact_count [B] hand-object contacts
    in the simulation at the end of settling; penetration_mm [B] geometric hand-object penetration before
    simulation (planner.final_check, full mesh); settled_q [B, dof] joints after settling.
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
    hand_name: str = ""
    object_name: str = ""
    object_mass: float = 0.0
    dof_names: tuple = ()
    options: dict = field(default_factory=dict)
    notes: tuple = ()

    def summary(self) -> str:
        return (f"{self.num_success}/{self.num_grasps} grasps hold ({100 * self.success_rate:.1f}%), penetration "
                f"mean {self.mean_penetration_mm:.2f} mm max {self.max_penetration_mm:.2f} mm, diversity "
                f"{self.diversity_rad:.3f}, {self.grasps_per_second:.1f} grasps/s on {self.device} ({self.backend}, "
                f"object: {self.object_collision})")

    def to_dict(self, per_grasp: bool = True) -> dict:
        d = {"success_rate": _num(self.success_rate), "num_grasps": int(self.num_grasps),
             "num_success": int(self.num_success), "mean_penetration_mm": _num(self.mean_penetration_mm),
             "max_penetration_mm": _num(self.max_penetration_mm), "diversity_rad": _num(self.diversity_rad),
             "seconds": _num(self.seconds), "grasps_per_second": _num(self.grasps_per_second),
             "device": self.device, "backend": self.backend, "object_collision": self.object_collision,
             "hand": self.hand_name, "object": self.object_name, "object_mass": _num(self.object_mass),
             "dof_names": list(self.dof_names), "directions": list(DIRECTION_NAMES), "options": dict(self.options),
             "notes": list(self.notes)}
        if per_grasp:
            d["grasps"] = [{"success": bool(self.success[i]), "drift": _nums(self.drift[i]),
                            "rotation": _nums(self.rotation[i]), "settle_drift": _num(self.settle_drift[i]),
                            "contact_count": int(self.contact_count[i]), "penetration_mm": _num(self.penetration_mm[i]),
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


# ---------------------------------------------------------------------------------------------------------------------
# small math
# ---------------------------------------------------------------------------------------------------------------------
def _mat_to_quat_wxyz(R: np.ndarray) -> np.ndarray:
    m = R
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = np.sqrt(tr + 1.0) * 2
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = np.asarray(q)
    return q / np.linalg.norm(q)


def _quat_angle(q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Angle between unit quaternions (same convention), batched on the last axis."""
    n = np.linalg.norm(q0, axis=-1) * np.linalg.norm(q1, axis=-1)
    d = np.abs(np.sum(q0 * q1, axis=-1)) / np.maximum(n, 1e-30)
    return 2.0 * np.arccos(np.clip(d, 0.0, 1.0))


# ---------------------------------------------------------------------------------------------------------------------
# object collision geometry
# ---------------------------------------------------------------------------------------------------------------------
_parts_cache: "OrderedDict[tuple, tuple]" = OrderedDict()
_PARTS_CACHE_SIZE = 16


def _object_key(obj) -> str:
    h = hashlib.sha1()
    h.update(np.ascontiguousarray(obj.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(obj.faces, dtype=np.int64).tobytes())
    return h.hexdigest()


def _nearly_convex(obj, mesh, tolerance: float) -> bool:
    """True when every surface sample lies within `tolerance` (m) of the convex hull's surface: scanned meshes
    (YCB) are rarely exactly convex or closed, and their hull is then a truer collider than a decomposition."""
    import trimesh

    if mesh.is_convex:
        return True
    pts, _ = obj.numpy_surface()
    depth = trimesh.proximity.signed_distance(mesh.convex_hull, pts)  # positive inside the hull
    return bool(np.max(depth) <= tolerance)


def object_collision_parts(obj, opt: SimOptions):
    """(parts [(V, F), ...], description) of the object's collision geometry in the object frame (cached)."""
    import trimesh

    key = (_object_key(obj), opt.collision, opt.decomposition_max_parts, opt.decomposition_resolution)
    if key in _parts_cache:
        _parts_cache.move_to_end(key)
        return _parts_cache[key]
    mesh = trimesh.Trimesh(np.asarray(obj.vertices, dtype=np.float64), np.asarray(obj.faces, dtype=np.int64),
                           process=False)
    convex = (not obj.is_cloud) and _nearly_convex(obj, mesh, opt.convex_tolerance)
    mode = opt.collision
    if mode == "auto":
        mode = "hull" if (convex or obj.is_cloud) else "decomposition"
    parts = None
    if mode == "decomposition":
        try:
            raw = trimesh.decomposition.convex_decomposition(
                mesh, maxConvexHulls=int(opt.decomposition_max_parts), resolution=int(opt.decomposition_resolution))
            if isinstance(raw, dict):
                raw = [raw]
            parts = []
            for p in raw:
                v, f = (p["vertices"], p["faces"]) if isinstance(p, dict) else (p.vertices, p.faces)
                if len(v) >= 4 and len(f) >= 4:
                    parts.append((np.asarray(v, np.float64), np.asarray(f, np.int64)))
            if not parts:
                raise RuntimeError("V-HACD returned no parts")
            what = f"convex decomposition ({len(parts)} parts)"
        except Exception as e:  # vhacdx missing or failed: fall back to the hull, and say so
            warnings.warn(f"object '{obj.name}': convex decomposition failed ({e}); colliding with its convex hull")
            parts = None
    if parts is None:
        hull = mesh.convex_hull
        parts = [(np.asarray(hull.vertices, np.float64), np.asarray(hull.faces, np.int64))]
        what = "convex hull" if (convex or mode == "hull") else "convex hull (decomposition failed)"
    _parts_cache[key] = (parts, what)
    while len(_parts_cache) > _PARTS_CACHE_SIZE:
        _parts_cache.popitem(last=False)
    return parts, what


def object_inertials(obj, opt: SimOptions, mass_scale: float = 1.0):
    """(mass kg, centre of mass [3], inertia [3, 3] about the COM) of the simulated object."""
    mass = float(obj.mass)
    inertia = np.asarray(obj.inertia, dtype=np.float64)
    if opt.object_density is not None:
        if obj.volume > 0:
            new = float(opt.object_density) * float(obj.volume)
        else:  # unknown volume: load_object's own fallback (half the bounding box)
            new = float(opt.object_density) * 0.5 * float(np.prod(obj.bbox_max - obj.bbox_min))
        inertia = inertia * (new / max(mass, 1e-30))
        mass = new
    if not (mass > 0 and np.all(np.isfinite(inertia))):
        raise OptionsError(f"object '{obj.name}' has mass {mass} kg; set SimOptions.object_density")
    # a valid inertia needs positive principal moments (thin objects can round to 0)
    w, vecs = np.linalg.eigh(0.5 * (inertia + inertia.T))
    w = np.maximum(w, 1e-9 * max(float(w.max()), 1e-12) + 1e-12)
    inertia = (vecs * w) @ vecs.T
    return mass * mass_scale, np.asarray(obj.center_of_mass, dtype=np.float64), inertia * mass_scale


# ---------------------------------------------------------------------------------------------------------------------
# scene: one compiled model per (hand, object, options, backend, device, worlds)
# ---------------------------------------------------------------------------------------------------------------------
def _short(label: str) -> str:
    return label.split("/")[-1]


class _Scene:
    """A Newton-built, MuJoCo-converted hand + object model plus the index bookkeeping to drive it."""

    def __init__(self, hand, obj, opt: SimOptions, backend: str, device: str, worlds: int = 1, relax: bool = False):
        import newton
        import warp as wp

        self.opt, self.backend, self.device, self.relax = opt, backend, device, relax
        self.parts, self.object_collision = object_collision_parts(obj, opt)
        self.mass, com, inertia = object_inertials(obj, opt, opt.relax_object_mass_scale if relax else 1.0)
        b = newton.ModelBuilder(gravity=(0.0, 0.0, 0.0))
        newton.solvers.SolverMuJoCo.register_custom_attributes(b)
        b.default_shape_cfg.mu = float(opt.friction)
        b.default_shape_cfg.margin = float(opt.contact_margin)
        if opt.hand_density is not None:
            b.default_shape_cfg.density = float(opt.hand_density)
        path = hand.description_path
        kw = dict(floating=False, xform=wp.transform_identity(), enable_self_collisions=False)
        if path.lower().endswith((".xml", ".mjcf")):
            b.add_mjcf(path, **kw)
        else:
            b.add_urdf(path, ignore_inertial_definitions=opt.hand_density is not None, **kw)
        hand_joints = b.joint_count
        self.hand_shape_count = b.shape_count

        # object: free body, inertials from the ObjectModel, massless convex collision parts
        body = b.add_body(xform=wp.transform((0.0, 0.0, 0.5), wp.quat_identity()), label="object")
        pcfg = newton.ModelBuilder.ShapeConfig(density=0.0, mu=float(opt.friction), margin=float(opt.contact_margin),
                                               mu_torsional=float(opt.mu_torsional), mu_rolling=float(opt.mu_rolling))
        cattr = {"mujoco:condim": int(opt.condim)}
        for k, (pv, pf) in enumerate(self.parts):
            mesh = newton.Mesh(np.asarray(pv, np.float32), np.asarray(pf, np.int32).reshape(-1),
                               maxhullvert=int(opt.maxhullvert))
            b.add_shape_mesh(body, mesh=mesh, cfg=pcfg, label=f"object_part{k}", custom_attributes=cattr)
        b.body_mass[body] = self.mass
        b.body_inv_mass[body] = 1.0 / self.mass
        b.body_com[body] = wp.vec3(*com)
        b.body_inertia[body] = wp.mat33(*inertia.reshape(-1))
        b.body_inv_inertia[body] = wp.mat33(*np.linalg.inv(inertia).reshape(-1))
        self.obj_body = body

        self._layout(b, hand, hand_joints)
        self._drives(b, newton, relax)

        solver_kw = dict(solver=opt.solver, integrator=opt.integrator, cone=opt.cone, impratio=float(opt.impratio),
                         iterations=int(opt.iterations), ls_iterations=int(opt.ls_iterations),
                         use_mujoco_contacts=True, kinematic_switchable_roots=False,
                         enable_multiccd=bool(opt.multiccd))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if backend == "mujoco_cpu":
                self.worlds = 1
                model = b.finalize(device="cpu")
                self.solver = newton.solvers.SolverMuJoCo(model, use_mujoco_cpu=True, **solver_kw)
            else:
                self.worlds = int(worlds)
                mb = newton.ModelBuilder(gravity=(0.0, 0.0, 0.0))
                newton.solvers.SolverMuJoCo.register_custom_attributes(mb)
                mb.replicate(b, self.worlds)
                model = mb.finalize(device=device)
                ncon = max(64, 8 * self.hand_shape_count * min(len(self.parts), 4))
                self.solver = newton.solvers.SolverMuJoCo(model, use_mujoco_cpu=False, nconmax=ncon,
                                                          njmax=6 * ncon, **solver_kw)
        self.model = model
        self._mujoco_indices(newton)

    # -- bookkeeping -------------------------------------------------------------------------------------------------
    def _layout(self, b, hand, hand_joints):
        import newton

        name_to_joint = {_short(lbl): j for j, lbl in enumerate(b.joint_label[:hand_joints])}
        self.indep = []  # (newton coord, joint type, lower, upper) per hand dof, in hand.dof_names order
        for n in hand.dof_names:
            if n not in name_to_joint:
                raise OptionsError(f"hand '{hand.name}': joint '{n}' not found by the simulator's importer "
                                   f"(it read {sorted(name_to_joint)})")
            j = name_to_joint[n]
            if b.joint_mimic_joint[j] >= 0:
                raise OptionsError(f"hand '{hand.name}': joint '{n}' is a mimic follower in the simulator")
            d = b.joint_qd_start[j]
            self.indep.append((b.joint_q_start[j], b.joint_type[j], float(b.joint_limit_lower[d]),
                               float(b.joint_limit_upper[d])))
        jidx = {name_to_joint[n]: i for i, n in enumerate(hand.dof_names)}
        self.mimic = []  # (follower coord, index of the leader in dof_names, c0, c1)
        self.hand_dofs = []  # (coord, dof, type) of every 1-dof hand joint
        for j in range(hand_joints):
            jt = b.joint_type[j]
            if jt in (newton.JointType.PRISMATIC, newton.JointType.REVOLUTE):
                self.hand_dofs.append((b.joint_q_start[j], b.joint_qd_start[j], jt))
            elif jt not in (newton.JointType.FIXED,):
                raise OptionsError(f"hand '{hand.name}': joint '{b.joint_label[j]}' has type {jt}; only fixed, "
                                   "revolute and prismatic hand joints can be simulated")
            r = b.joint_mimic_joint[j]
            if r >= 0:
                if r not in jidx:
                    raise OptionsError(f"hand '{hand.name}': mimic leader '{b.joint_label[r]}' is not a hand dof")
                c0, c1 = b.joint_mimic_coeffs[j]
                self.mimic.append((b.joint_q_start[j], jidx[r], float(c0), float(c1)))
        self.closed_q = np.asarray(hand.closed_q, dtype=np.float64)
        self.coords = b.joint_coord_count
        self.prismatic = np.array([jt == newton.JointType.PRISMATIC for (_, jt, _, _) in self.indep], dtype=bool)

    def _drives(self, b, newton, relax):
        o = self.opt
        s = o.relax_gain_scale if relax else 1.0
        for c, d, jt in self.hand_dofs:
            pris = jt == newton.JointType.PRISMATIC
            b.joint_target_ke[d] = s * (o.ke_prismatic if pris else o.ke_revolute)
            b.joint_target_kd[d] = s * (o.kd_prismatic if pris else o.kd_revolute)
            b.joint_target_mode[d] = int(newton.JointTargetMode.POSITION)
            b.joint_armature[d] = o.armature

    def _mujoco_indices(self, newton):
        solver, model = self.solver, self.model
        m = solver.mj_model  # one world (the template) on both backends
        self.mj_model = m
        m.opt.timestep = float(self.opt.dt)
        jnt_map = solver.mjc_jnt_to_newton_jnt.numpy()[0]
        jq_start = model.joint_q_start.numpy()
        jtype = model.joint_type.numpy()
        qpos_of_coord = {}
        self.obj_qadr = self.obj_vadr = None
        for mj in range(m.njnt):
            nj = int(jnt_map[mj])
            if nj < 0:
                continue
            if jtype[nj] == int(newton.JointType.FREE):
                self.obj_qadr, self.obj_vadr = int(m.jnt_qposadr[mj]), int(m.jnt_dofadr[mj])
            else:
                qpos_of_coord[int(jq_start[nj])] = int(m.jnt_qposadr[mj])
        if self.obj_qadr is None:
            raise RuntimeError("simulator model has no free object joint")
        inv = {v: k for k, v in qpos_of_coord.items()}
        self.act_coord = [inv[int(m.jnt_qposadr[int(m.actuator_trnid[a, 0])])] for a in range(m.nu)]
        self.qpos_of_coord = qpos_of_coord
        self.hand_qadr = np.array([qpos_of_coord[c] for (c, _, _, _) in self.indep], dtype=np.int64)
        self.obj_mjbody = int(np.where(solver.mjc_body_to_newton.numpy()[0] == self.obj_body)[0][0])
        self.geom_is_obj = np.asarray(m.geom_bodyid) == self.obj_mjbody

    # -- per grasp setup ---------------------------------------------------------------------------------------------
    def setup(self, pose: np.ndarray, squeeze: bool = True):
        """Per grasp: (qpos [B, nq], ctrl [B, nu], object position in the wrist frame [B, 3], R_wrist [B, 3, 3])."""
        from ..rotations import r6_to_matrix

        o, m = self.opt, self.mj_model
        B = len(pose)
        R = r6_to_matrix(pose[:, 3:9])
        qpos = np.tile(np.asarray(m.qpos0, dtype=np.float64), (B, 1))
        ctrl = np.zeros((B, m.nu))
        p_obj = np.zeros((B, 3))
        for i in range(B):
            Rt = R[i].T
            p_obj[i] = -Rt @ pose[i, :3]
            qpos[i, self.obj_qadr:self.obj_qadr + 3] = p_obj[i]
            qpos[i, self.obj_qadr + 3:self.obj_qadr + 7] = _mat_to_quat_wxyz(Rt)
            q = np.zeros(self.coords)
            t = np.zeros(self.coords)
            for k, (c, jt, lo, hi) in enumerate(self.indep):
                qi = float(pose[i, 9 + k])
                dq = float(self.closed_q[k]) - qi
                step = o.squeeze_prismatic if self.prismatic[k] else o.squeeze_revolute
                sgn = np.sign(dq) if abs(dq) > 1e-6 else 0.0
                tgt = qi + sgn * step if squeeze else qi
                q0 = qi - sgn * step * o.preopen if squeeze else qi
                q[c] = np.clip(q0, lo, hi)
                t[c] = np.clip(tgt, lo, hi)
            for c, r, c0, c1 in self.mimic:
                q[c] = c0 + c1 * q[self.indep[r][0]]
                t[c] = c0 + c1 * t[self.indep[r][0]]
            for c, adr in self.qpos_of_coord.items():
                qpos[i, adr] = q[c]
            ctrl[i] = [t[c] for c in self.act_coord]
        return qpos, ctrl, p_obj, R

    def count_contacts(self, geom1, geom2, dist) -> int:
        g1, g2 = self.geom_is_obj[geom1], self.geom_is_obj[geom2]
        return int(np.sum((g1 != g2) & (dist <= self.opt.contact_distance)))


_scene_cache: "OrderedDict[tuple, _Scene]" = OrderedDict()
_SCENE_CACHE_SIZE = 4
_scene_lock = threading.Lock()


def get_scene(hand, obj, opt: SimOptions, backend: str, device: str, worlds: int = 1, relax: bool = False) -> _Scene:
    try:
        mtime = os.path.getmtime(hand.description_path)
    except OSError:
        mtime = 0.0
    key = (hand.description_path, mtime, tuple(hand.dof_names), tuple(np.round(hand.closed_q, 12)), _object_key(obj),
           float(obj.mass), tuple(np.round(obj.center_of_mass, 12)), tuple(sorted(opt.to_dict().items())), backend,
           device, int(worlds), bool(relax))
    with _scene_lock:
        if key in _scene_cache:
            _scene_cache.move_to_end(key)
            return _scene_cache[key]
    scene = _Scene(hand, obj, opt, backend, device, worlds, relax)
    with _scene_lock:
        _scene_cache[key] = scene
        while len(_scene_cache) > _SCENE_CACHE_SIZE:
            _scene_cache.popitem(last=False)
    return scene


def clear_cache() -> None:
    """Forget the compiled scenes and convex decompositions."""
    _scene_cache.clear()
    _parts_cache.clear()


# ---------------------------------------------------------------------------------------------------------------------
# backend: MuJoCo C, stepped directly
# ---------------------------------------------------------------------------------------------------------------------
def _run_cpu(scene: _Scene, pose: np.ndarray, bar=None):
    import mujoco

    opt, m = scene.opt, scene.mj_model
    B = len(pose)
    qpos_all, ctrl_all, p_obj, R = scene.setup(pose)
    n_settle, n_push = opt.settle_steps, opt.push_steps
    oq = scene.obj_qadr
    out = dict(drift=np.full((B, 6), np.nan), rotation=np.full((B, 6), np.nan), settle_drift=np.full(B, np.nan),
               contact_count=np.zeros(B, np.int64), settled_q=np.full((B, len(scene.indep)), np.nan))
    local = threading.local()

    def one(i):
        d = getattr(local, "d", None)
        if d is None:
            d = local.d = mujoco.MjData(m)
        mujoco.mj_resetData(m, d)
        d.qpos[:] = qpos_all[i]
        d.ctrl[:] = ctrl_all[i]
        mujoco.mj_forward(m, d)
        mujoco.mj_step(m, d, n_settle)
        mujoco.mj_forward(m, d)  # contacts at the settled state
        nc = d.ncon
        if nc:
            con = d.contact
            out["contact_count"][i] = scene.count_contacts(np.asarray(con.geom1[:nc]), np.asarray(con.geom2[:nc]),
                                                           np.asarray(con.dist[:nc]))
        qpos0, qvel0, ws = d.qpos.copy(), d.qvel.copy(), d.qacc_warmstart.copy()
        p0, r0 = qpos0[oq:oq + 3].copy(), qpos0[oq + 3:oq + 7].copy()
        out["settle_drift"][i] = np.linalg.norm(p0 - p_obj[i])
        out["settled_q"][i] = qpos0[scene.hand_qadr]
        f = (DIRECTIONS * (opt.push_accel * scene.mass)) @ R[i]  # rows: R^T f (force in the wrist frame)
        for k in range(6):
            d.qpos[:] = qpos0
            d.qvel[:] = qvel0
            d.qacc_warmstart[:] = ws
            d.time = 0.0
            d.xfrc_applied[:] = 0.0
            d.xfrc_applied[scene.obj_mjbody, 0:3] = f[k]
            mujoco.mj_step(m, d, n_push)
            out["drift"][i, k] = np.linalg.norm(d.qpos[oq:oq + 3] - p0)
            out["rotation"][i, k] = _quat_angle(d.qpos[oq + 3:oq + 7], r0)
        d.xfrc_applied[:] = 0.0

    threads = opt.threads or (os.cpu_count() or 1)
    threads = max(1, min(int(threads), B))
    if threads == 1:
        for i in range(B):
            one(i)
            if bar is not None:
                bar.update(1)
    else:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(threads) as ex:
            for _ in ex.map(one, range(B)):
                if bar is not None:
                    bar.update(1)
    return out


# ---------------------------------------------------------------------------------------------------------------------
# backend: mujoco_warp, batched worlds (6 per grasp, one push direction each)
# ---------------------------------------------------------------------------------------------------------------------
class _WarpStepper:
    """n steps of all worlds; on CUDA one step is captured as a graph and replayed."""

    def __init__(self, scene: _Scene):
        import warp as wp

        self.scene, self.wp = scene, wp
        self.solver = scene.solver
        self.mjw = self.solver._mujoco_warp if hasattr(self.solver, "_mujoco_warp") else __import__("mujoco_warp")
        self.m, self.d = self.solver.mjw_model, self.solver.mjw_data
        self.m.opt.timestep.fill_(float(scene.opt.dt))
        self.cuda = wp.get_device(scene.device).is_cuda
        self.graph = None

    def _ctx(self):
        ctx = getattr(self.solver, "_scoped_mujoco_warp_execution", None)
        if ctx is None:
            import contextlib

            return contextlib.nullcontext()
        return ctx()

    def _one(self):
        if hasattr(self.solver, "_mujoco_warp_step"):
            self.solver._mujoco_warp_step()
        else:
            self.mjw.step(self.m, self.d)

    def steps(self, n: int):
        wp = self.wp
        with wp.ScopedDevice(self.scene.device), self._ctx():
            if not self.cuda:
                for _ in range(n):
                    self._one()
                return
            if self.graph is None:
                self._one()  # compile / warm up outside the capture
                n -= 1
                with wp.ScopedCapture() as cap:
                    self._one()
                self.graph = cap.graph
            for _ in range(n):
                wp.capture_launch(self.graph)

    def forward(self):
        with self.wp.ScopedDevice(self.scene.device), self._ctx():
            self.mjw.forward(self.m, self.d)

    def reset(self):
        with self.wp.ScopedDevice(self.scene.device), self._ctx():
            self.mjw.reset_data(self.m, self.d)


def _run_warp(scene: _Scene, pose: np.ndarray, bar=None):
    import warp as wp

    opt = scene.opt
    W = scene.worlds
    per_call = W // 6
    B = len(pose)
    qpos_all, ctrl_all, p_obj, R = scene.setup(pose)
    oq = scene.obj_qadr
    out = dict(drift=np.full((B, 6), np.nan), rotation=np.full((B, 6), np.nan), settle_drift=np.full(B, np.nan),
               contact_count=np.zeros(B, np.int64), settled_q=np.full((B, len(scene.indep)), np.nan))
    stepper = getattr(scene, "_stepper", None)
    if stepper is None:
        stepper = scene._stepper = _WarpStepper(scene)
    d = stepper.d
    nbody = scene.mj_model.nbody
    for start in range(0, B, per_call):
        idx = np.arange(start, min(B, start + per_call))
        g = np.repeat(idx, 6)  # grasp of each world
        g = np.concatenate([g, np.full(W - len(g), idx[0])])  # pad unused worlds with a copy
        k = np.tile(np.arange(6), per_call)[:W]
        stepper.reset()
        d.qpos.assign(qpos_all[g].astype(np.float32))
        d.qvel.zero_()
        d.ctrl.assign(ctrl_all[g].astype(np.float32))
        d.xfrc_applied.zero_()
        stepper.steps(opt.settle_steps)
        stepper.forward()
        qs = d.qpos.numpy().astype(np.float64)
        nacon = int(d.nacon.numpy()[0])
        if nacon:
            nacon = min(nacon, d.contact.worldid.shape[0])
            wid = d.contact.worldid.numpy()[:nacon]
            geom = d.contact.geom.numpy()[:nacon]
            dist = d.contact.dist.numpy()[:nacon]
        p0 = qs[:, oq:oq + 3]
        r0 = qs[:, oq + 3:oq + 7]
        for j, i in enumerate(idx):
            w = 6 * j
            out["settle_drift"][i] = np.linalg.norm(p0[w] - p_obj[i])
            out["settled_q"][i] = qs[w, scene.hand_qadr]
            if nacon:
                sel = wid == w
                out["contact_count"][i] = scene.count_contacts(geom[sel, 0], geom[sel, 1], dist[sel])
        xf = np.zeros((W, nbody, 6), dtype=np.float32)
        f = np.einsum("wj,wjk->wk", DIRECTIONS[k] * (opt.push_accel * scene.mass), R[g])  # R^T f per world
        xf[:, scene.obj_mjbody, 0:3] = f
        d.xfrc_applied.assign(wp.array(xf, dtype=wp.spatial_vector, device=scene.device))
        stepper.steps(opt.push_steps)
        qe = d.qpos.numpy().astype(np.float64)
        for j, i in enumerate(idx):
            for kk in range(6):
                w = 6 * j + kk
                out["drift"][i, kk] = np.linalg.norm(qe[w, oq:oq + 3] - p0[w])
                out["rotation"][i, kk] = _quat_angle(qe[w, oq + 3:oq + 7], r0[w])
        d.xfrc_applied.zero_()
        if bar is not None:
            bar.update(len(idx))
    return out


# ---------------------------------------------------------------------------------------------------------------------
# public entry point
# ---------------------------------------------------------------------------------------------------------------------
def _pose_of(hand, grasps) -> np.ndarray:
    from ..errors import GraspFileError
    from ..kinematics import check_pose

    if isinstance(grasps, Grasps):
        if grasps.hand_name and grasps.hand_name != hand.name and tuple(grasps.dof_names) != tuple(hand.dof_names):
            raise GraspFileError(f"grasps are for hand '{grasps.hand_name}', not '{hand.name}'")
        pose = grasps.pose
    else:
        pose = grasps
    return check_pose(hand, pose, "grasps")


def resolve_backend(opt: SimOptions, device) -> tuple[str, str]:
    """(backend, device name) for the options and a device (None: the hand's)."""
    import warp as wp

    dev = str(wp.get_device(device))
    backend = opt.backend
    if backend == "auto":
        backend = "mujoco_warp" if wp.get_device(dev).is_cuda else "mujoco_cpu"
    if backend == "mujoco_cpu":
        dev = "cpu"
    return backend, dev


def _worlds(opt: SimOptions, B: int) -> int:
    """Worlds per mujoco_warp call: a multiple of 6, no more than the batch needs."""
    W = max(6, (int(opt.worlds) // 6) * 6)
    return min(W, 6 * max(1, B))


def validate(hand, obj, grasps, device=None, options: SimOptions | None = None, progress: bool = False
             ) -> ValidationReport:
    """Shake-test every grasp (module docstring); returns a ValidationReport.

    hand / obj: HandModel / ObjectModel (same device); grasps: Grasps or a [B, 9 + dof] array.
    device: None = the hand's device; "cpu" runs MuJoCo C, a CUDA device mujoco_warp (SimOptions.backend overrides).
    """
    from ..planner import final_check

    opt = options or SimOptions()
    if not isinstance(opt, SimOptions):
        raise OptionsError(f"options must be a SimOptions, got {type(opt).__name__}")
    t0 = time.perf_counter()
    pose = _pose_of(hand, grasps)
    B = len(pose)
    backend, dev = resolve_backend(opt, hand.device if device is None else device)
    pen = final_check(hand, obj, pose)["penetration_mm"] if B else np.zeros(0)
    worlds = _worlds(opt, B) if backend == "mujoco_warp" else 1
    scene = get_scene(hand, obj, opt, backend, dev, worlds)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=B, desc="validating" if progress is True else str(progress), unit="grasp", leave=False)
    try:
        res = (_run_cpu if backend == "mujoco_cpu" else _run_warp)(scene, pose, bar) if B else \
            dict(drift=np.zeros((0, 6)), rotation=np.zeros((0, 6)), settle_drift=np.zeros(0),
                 contact_count=np.zeros(0, np.int64), settled_q=np.zeros((0, hand.dof)))
    finally:
        if bar is not None:
            bar.close()
    drift, rot, sd = res["drift"], res["rotation"], res["settle_drift"]
    with np.errstate(invalid="ignore"):
        success = (np.all(np.isfinite(drift), axis=1) & np.all(np.isfinite(rot), axis=1) & np.isfinite(sd)
                   & np.all(drift < opt.max_drift, axis=1) & np.all(rot < opt.max_rotation, axis=1)
                   & (sd < opt.max_settle_drift))
    q = pose[success, 9:]
    diversity = float(np.mean(np.std(q, axis=0))) if len(q) >= 2 and hand.dof else 0.0
    seconds = time.perf_counter() - t0
    notes = []
    if "failed" in scene.object_collision:
        notes.append("convex decomposition failed; the object collides as its convex hull")
    return ValidationReport(
        success=success, drift=drift, rotation=rot, settle_drift=sd, contact_count=res["contact_count"],
        penetration_mm=pen, settled_q=res["settled_q"], success_rate=float(success.mean()) if B else 0.0,
        num_grasps=B, num_success=int(success.sum()), mean_penetration_mm=float(pen.mean()) if B else 0.0,
        max_penetration_mm=float(pen.max()) if B else 0.0, diversity_rad=diversity, seconds=seconds,
        grasps_per_second=B / seconds if seconds > 0 else 0.0, device=dev, backend=backend,
        object_collision=scene.object_collision, hand_name=hand.name, object_name=obj.name,
        object_mass=scene.mass, dof_names=tuple(hand.dof_names), options=opt.to_dict(), notes=tuple(notes))
