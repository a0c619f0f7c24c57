"""The simulated scene: one compiled MuJoCo model per (hand, object, options), built by Newton, shared by the
validator and the relaxation on both backends.

Frame: the hand's root is fixed to the world at the identity, so the scene lives in the grasp's WRIST frame; the
object is a free body placed at T_wrist^-1 (its own frame's origin). Gravity is off in every protocol, so this is
the same physics as a fixed wrist at T_wrist, and one compiled model serves every grasp (only qpos / ctrl / forces
change per grasp, no recompilation). With an approach phase (SimOptions.approach_time > 0) three prismatic joints
(x, y, z of the wrist frame, stiff PD drives: a mocap weld) sit between the world and the hand root, so the wrist
can travel from the pregrasp to the grasp; the wrist's rotation is the grasp's throughout.

Newton imports the URDF / MJCF and converts the model to MuJoCo (`solver.mj_model`); contact and solver settings
of the protocol are then written onto that MjModel (friction, condim, solref / solimp of the hand's geoms, noslip,
tolerance), and the mujoco_warp backend puts the same MjModel on the device (`mujoco_warp.put_model`) with
`worlds` worlds of data, so both backends step one model.

Object collision: MuJoCo collides a mesh geom as its convex hull, so (nearly) convex objects use their hull, other
objects a V-HACD convex decomposition (trimesh + vhacdx, 2-3 s per YCB object; SimOptions.decomposition "coacd":
CoACD, 11-55 s), cached in memory and on disk (`parts_cache_dir()`: $WARPGRASP_PARTS_CACHE, else
~/.cache/warpgrasp/parts; one .npz per mesh and decomposition setting, written atomically, so a dataset over many
objects decomposes each once per machine). Mass, centre of mass and inertia come from the ObjectModel, scaled to
SimOptions.object_mass (or object_density), never from the collision parts.
"""

from __future__ import annotations

import hashlib
import os
import threading
import warnings
from collections import OrderedDict

import numpy as np

from ..errors import OptionsError
from .options import SimOptions

__all__ = ["Scene", "get_scene", "clear_cache", "clear_scenes", "object_collision_parts", "parts_cache_dir", "object_inertials", "grasp_poses",
           "resolve_backend", "mat_to_quat_wxyz"]


# ---------------------------------------------------------------------------------------------------------------------
# inputs
# ---------------------------------------------------------------------------------------------------------------------
def grasp_poses(hand, grasps, what: str = "grasps") -> np.ndarray:
    """[B, 9 + dof] float64 poses of a Grasps or of a pose array, checked against the hand (kinematics.check_pose:
    a Grasps must name the hand's joints)."""
    from ..kinematics import check_pose

    return check_pose(hand, grasps, what)


def resolve_backend(opt: SimOptions, device) -> tuple[str, str]:
    """(backend, device name) for the options and a device (None: Warp's default)."""
    import warp as wp

    dev = str(wp.get_device(device))
    backend = opt.backend
    if backend == "auto":
        backend = "mujoco_warp" if wp.get_device(dev).is_cuda else "mujoco_cpu"
    if backend == "mujoco_cpu":
        dev = "cpu"
    return backend, dev


def mat_to_quat_wxyz(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix [3, 3]."""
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


# ---------------------------------------------------------------------------------------------------------------------
# object collision geometry and inertials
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


PARTS_FORMAT = 1  # bump when the parts' computation changes: old cache files are then never read


def parts_cache_dir() -> str:
    """Where collision parts are cached on disk: $WARPGRASP_PARTS_CACHE, else ~/.cache/warpgrasp/parts."""
    return os.fspath(os.environ.get("WARPGRASP_PARTS_CACHE")
                     or os.path.join(os.path.expanduser("~"), ".cache", "warpgrasp", "parts"))


def _parts_file(key: tuple) -> str:
    name = hashlib.sha1(f"parts-{PARTS_FORMAT}|{'|'.join(map(str, key))}".encode()).hexdigest()
    return os.path.join(parts_cache_dir(), name + ".npz")


def _read_parts(path: str):
    """(parts, description) from a cache file, or None when it is missing or unreadable (then it is rebuilt)."""
    if not os.path.isfile(path):
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            V, F, nv, nf = z["vertices"], z["faces"], z["vertex_counts"], z["face_counts"]
            what = str(z["description"])
        ov, of = np.concatenate([[0], np.cumsum(nv)]), np.concatenate([[0], np.cumsum(nf)])
        return [(V[ov[i]:ov[i + 1]].astype(np.float64), F[of[i]:of[i + 1]].astype(np.int64))
                for i in range(len(nv))], what
    except Exception:  # noqa: BLE001 (a corrupt cache file is recomputed, never trusted)
        return None


def _write_parts(path: str, parts, what: str) -> None:
    from ..io import atomic_write

    def write(tmp):
        with open(tmp, "wb") as f:
            np.savez(f, vertices=np.concatenate([v for v, _ in parts]), faces=np.concatenate([f for _, f in parts]),
                     vertex_counts=np.array([len(v) for v, _ in parts]),
                     face_counts=np.array([len(f) for _, f in parts]), description=np.array(what))
    try:
        atomic_write(path, write)
    except OSError as e:  # a read-only home must not stop a validation
        warnings.warn(f"could not cache collision parts in {path} ({e})")


def object_collision_parts(obj, opt: SimOptions):
    """(parts [(V, F), ...], description) of the object's collision geometry in the object frame (cached)."""
    key = (_object_key(obj), opt.collision, opt.decomposition_max_parts, opt.decomposition_resolution,
           opt.convex_tolerance)
    if opt.decomposition != "vhacd":  # (V-HACD's key keeps its old form: caches already on disk stay valid)
        key += (opt.decomposition, opt.coacd_threshold, opt.coacd_max_parts)
    if key in _parts_cache:
        _parts_cache.move_to_end(key)
        return _parts_cache[key]
    path = _parts_file(key)
    found = _read_parts(path)
    if found is None:
        found = _compute_parts(obj, opt)
        if "failed" not in found[1]:  # a fallback is not cached: a later run with vhacdx decomposes
            _write_parts(path, *found)
    _parts_cache[key] = found
    while len(_parts_cache) > _PARTS_CACHE_SIZE:
        _parts_cache.popitem(last=False)
    return found


def _compute_parts(obj, opt: SimOptions):
    import trimesh

    mesh = trimesh.Trimesh(np.asarray(obj.vertices, dtype=np.float64), np.asarray(obj.faces, dtype=np.int64),
                           process=False)
    convex = (not obj.is_cloud) and _nearly_convex(obj, mesh, opt.convex_tolerance)
    mode = opt.collision
    if mode == "auto":
        mode = "hull" if (convex or obj.is_cloud) else "decomposition"
    parts = None
    if mode == "decomposition":
        try:
            parts = _decompose(mesh, opt)
            if not parts:
                raise RuntimeError(f"{opt.decomposition} returned no parts")
            what = f"convex decomposition ({len(parts)} parts)" + (", CoACD" if opt.decomposition == "coacd" else "")
        except ImportError:
            if opt.decomposition == "coacd":
                raise
            warnings.warn(f"object '{obj.name}': vhacdx is not installed; colliding with its convex hull")
            parts = None
        except Exception as e:  # the decomposition failed: fall back to the hull, and say so
            warnings.warn(f"object '{obj.name}': convex decomposition failed ({e}); colliding with its convex hull")
            parts = None
    if parts is None:
        hull = mesh.convex_hull
        parts = [(np.asarray(hull.vertices, np.float64), np.asarray(hull.faces, np.int64))]
        what = "convex hull" if (convex or mode == "hull") else "convex hull (decomposition failed)"
    return parts, what


def _decompose(mesh, opt: SimOptions):
    """Convex parts [(V, F), ...] of a trimesh by V-HACD (vhacdx) or CoACD (coacd), hulls of fewer than 4
    vertices or faces dropped."""
    import trimesh

    if opt.decomposition == "coacd":
        try:
            import coacd
        except ImportError as e:  # asked for by name: never silently collide with something else
            raise ImportError("SimOptions(decomposition='coacd') needs the coacd package: pip install coacd") from e

        coacd.set_log_level("error")
        raw = coacd.run_coacd(coacd.Mesh(mesh.vertices, mesh.faces), threshold=float(opt.coacd_threshold),
                              max_convex_hull=int(opt.coacd_max_parts) or -1, seed=0)
    else:
        raw = trimesh.decomposition.convex_decomposition(
            mesh, maxConvexHulls=int(opt.decomposition_max_parts), resolution=int(opt.decomposition_resolution))
        if isinstance(raw, dict):
            raw = [raw]
    parts = []
    for p in raw:  # trimesh gives dicts or Trimesh objects, coacd (vertices, faces) pairs
        if isinstance(p, dict):
            v, f = p["vertices"], p["faces"]
        elif hasattr(p, "faces"):
            v, f = p.vertices, p.faces
        else:
            v, f = p
        if len(v) >= 4 and len(f) >= 4:
            parts.append((np.asarray(v, np.float64), np.asarray(f, np.int64)))
    return parts


def object_inertials(obj, opt: SimOptions, mass_scale: float = 1.0):
    """(mass kg, centre of mass [3], inertia [3, 3] about the COM) of the simulated object.

    SimOptions.object_mass > 0 sets the mass (inertia scaled with it, as DexGraspBench sets a density); else
    object_density; else the ObjectModel's own mass and inertia."""
    mass = float(obj.mass)
    inertia = np.asarray(obj.inertia, dtype=np.float64)
    new = None
    if opt.object_mass > 0:
        new = float(opt.object_mass)
    elif opt.object_density is not None:
        if obj.volume > 0:
            new = float(opt.object_density) * float(obj.volume)
        else:  # unknown volume: load_object's own fallback (half the bounding box)
            new = float(opt.object_density) * 0.5 * float(np.prod(obj.bbox_max - obj.bbox_min))
    if new is not None:
        inertia = inertia * (new / max(mass, 1e-30))
        mass = new
    if not (mass > 0 and np.all(np.isfinite(inertia))):
        raise OptionsError(f"object '{obj.name}' has mass {mass} kg; set SimOptions.object_mass")
    # a valid inertia needs positive principal moments (thin objects can round to 0)
    w, vecs = np.linalg.eigh(0.5 * (inertia + inertia.T))
    w = np.maximum(w, 1e-9 * max(float(w.max()), 1e-12) + 1e-12)
    inertia = (vecs * w) @ vecs.T
    return mass * mass_scale, np.asarray(obj.center_of_mass, dtype=np.float64), inertia * mass_scale


# ---------------------------------------------------------------------------------------------------------------------
# scene
# ---------------------------------------------------------------------------------------------------------------------
def balance_inertia(b, bodies, hand_name: str) -> None:
    """Repair, with a warning, link inertias that MuJoCo refuses ("inertia must satisfy A + B >= C"): a principal
    moment larger than the sum of the other two is lowered to just below that sum (0.1%), as MuJoCo's compiler option
    balanceinertia does. Hand descriptions with virtual or merged links carry such inertias (robosuite-models'
    Schunk SVH MJCF). Changes b.body_inertia / body_inv_inertia in place."""
    import warp as wp

    fixed = []
    for k in bodies:
        inertia = np.array(b.body_inertia[k], dtype=np.float64).reshape(3, 3)
        if b.body_mass[k] <= 0.0 or not np.any(inertia):
            continue
        moments, axes = np.linalg.eigh(0.5 * (inertia + inertia.T))
        moments = np.maximum(moments, 1e-12)
        if moments[2] <= moments[0] + moments[1]:
            continue
        moments[2] = (moments[0] + moments[1]) * 0.999
        repaired = axes @ np.diag(moments) @ axes.T
        b.body_inertia[k] = wp.mat33(*repaired.reshape(-1))
        b.body_inv_inertia[k] = wp.mat33(*np.linalg.inv(repaired).reshape(-1))
        fixed.append(b.body_label[k])
    if fixed:
        warnings.warn(f"hand '{hand_name}': {len(fixed)} link inertia(s) violate A + B >= C and were balanced for "
                      f"MuJoCo (balanceinertia): {', '.join(_short(str(n)) for n in fixed[:4])}"
                      f"{' ...' if len(fixed) > 4 else ''}", stacklevel=3)


def _short(label: str) -> str:
    return label.split("/")[-1]


class Scene:
    """A Newton-built, MuJoCo-converted hand + object model and the index bookkeeping to drive it.

    mj_model: mujoco.MjModel of one world (both backends); mjw_model: its mujoco_warp copy (backend "mujoco_warp"
    only; steppers holds its data per world count). indep: (newton coord, joint type, lower, upper) per hand dof in
    hand.dof_names order; hand_qadr [dof]: their qpos addresses; obj_qadr / obj_vadr: the object's free joint;
    wrist_qadr [3] / wrist_act [3]: the approach sliders (empty without an approach); act_coord: newton coord of
    each actuator (None for sliders); geom_is_obj / geom_is_hand [ngeom].
    """

    def __init__(self, hand, obj, opt: SimOptions, backend: str, device: str, relax: bool = False):
        import newton
        import warp as wp

        self.opt, self.backend, self.device, self.relax = opt, backend, device, relax
        self.parts, self.object_collision = object_collision_parts(obj, opt)
        self.mass, com, inertia = object_inertials(obj, opt, opt.relax_object_mass_scale if relax else 1.0)
        self.approach = (not relax) and opt.approach_steps > 0
        b = newton.ModelBuilder(gravity=(0.0, 0.0, 0.0))
        newton.solvers.SolverMuJoCo.register_custom_attributes(b)
        b.default_shape_cfg.mu = float(opt.friction)
        b.default_shape_cfg.margin = float(opt.contact_margin)
        if opt.hand_density is not None:
            b.default_shape_cfg.density = float(opt.hand_density)

        parent = -1
        self.wrist_joints = []
        if self.approach:  # world -> x -> y -> z sliders -> hand root
            joints = []
            for k, axis in enumerate(((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))):
                link = b.add_link(mass=0.01, inertia=wp.mat33(*(1e-6 * np.eye(3)).reshape(-1)),
                                  label=f"wrist_slider_{'xyz'[k]}")
                j = b.add_joint_prismatic(parent, link, axis=axis, target_ke=float(opt.ke_wrist),
                                          target_kd=float(opt.kd_wrist), armature=0.0,
                                          label=f"wrist_slide_{'xyz'[k]}")
                joints.append(j)
                parent = link
            b.add_articulation(joints)
            self.wrist_joints = joints
        j0, body0 = b.joint_count, b.body_count
        path = hand.description_path
        kw = dict(floating=False, xform=wp.transform_identity(), enable_self_collisions=False, parent_body=parent)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if path.lower().endswith((".xml", ".mjcf")):
                b.add_mjcf(path, **kw)
            else:
                b.add_urdf(path, ignore_inertial_definitions=opt.hand_density is not None, **kw)
        balance_inertia(b, range(body0, b.body_count), hand.name)
        self.hand_joint_range = (j0, b.joint_count)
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

        self._layout(b, hand)
        self._drives(b, newton, relax)

        solver_kw = dict(solver=opt.solver, integrator=opt.integrator, cone=opt.cone, impratio=float(opt.impratio),
                         iterations=int(opt.iterations), ls_iterations=int(opt.ls_iterations),
                         tolerance=float(opt.tolerance), use_mujoco_contacts=True, kinematic_switchable_roots=False,
                         enable_multiccd=bool(opt.multiccd))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            model = b.finalize(device="cpu")
            self.solver = newton.solvers.SolverMuJoCo(model, use_mujoco_cpu=True, **solver_kw)
        self.model = model
        self._mujoco_indices(newton)
        self._contact_settings()
        self.mjw_model = None
        self.steppers = {}  # worlds -> WarpStepper (warpgrasp.sim.steppers), made on first use
        if backend == "mujoco_warp":
            import mujoco_warp as mjw

            with wp.ScopedDevice(device), warnings.catch_warnings():
                warnings.simplefilter("ignore")
                self.mjw_model = mjw.put_model(self.mj_model)

    # -- bookkeeping -------------------------------------------------------------------------------------------------
    def _layout(self, b, hand):
        import newton

        j0, j1 = self.hand_joint_range
        name_to_joint = {_short(b.joint_label[j]): j for j in range(j0, j1)}
        self.indep = []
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
        self.locked = []  # (coord, value) of joints with lower == upper
        for j in range(j0, j1):
            jt = b.joint_type[j]
            if jt in (newton.JointType.PRISMATIC, newton.JointType.REVOLUTE):
                self.hand_dofs.append((b.joint_q_start[j], b.joint_qd_start[j], jt))
                d = b.joint_qd_start[j]
                lo, hi = float(b.joint_limit_lower[d]), float(b.joint_limit_upper[d])
                if j not in jidx and b.joint_mimic_joint[j] < 0 and lo == hi:
                    # locked by the hand description (hand_description._lock_zero_range_joints): MuJoCo refuses a
                    # zero range, so it gets 1e-6 either side and its drive holds it at the value
                    self.locked.append((b.joint_q_start[j], lo))
                    b.joint_limit_lower[d], b.joint_limit_upper[d] = lo - 1e-6, hi + 1e-6
            elif jt not in (newton.JointType.FIXED,):
                raise OptionsError(f"hand '{hand.name}': joint '{b.joint_label[j]}' has type {jt}; only fixed, "
                                   "revolute and prismatic hand joints can be simulated")
            r = b.joint_mimic_joint[j]
            if r >= 0:
                if r not in jidx:
                    raise OptionsError(f"hand '{hand.name}': mimic leader '{b.joint_label[r]}' is not a hand dof")
                c0, c1 = b.joint_mimic_coeffs[j]
                self.mimic.append((b.joint_q_start[j], jidx[r], float(c0), float(c1)))
        self.wrist_coords = [b.joint_q_start[j] for j in self.wrist_joints]
        self.closed_q = np.asarray(hand.closed_q, dtype=np.float64)
        self.open_q = np.asarray(hand.open_q, dtype=np.float64)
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
        for j in self.wrist_joints:
            d = b.joint_qd_start[j]
            b.joint_target_mode[d] = int(newton.JointTargetMode.POSITION)

    def _mujoco_indices(self, newton):
        solver, model = self.solver, self.model
        m = solver.mj_model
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
        self.wrist_qadr = np.array([qpos_of_coord[c] for c in self.wrist_coords], dtype=np.int64)
        self.wrist_act = np.array([self.act_coord.index(c) for c in self.wrist_coords], dtype=np.int64)
        self.obj_mjbody = int(np.where(solver.mjc_body_to_newton.numpy()[0] == self.obj_body)[0][0])
        body = np.asarray(m.geom_bodyid)
        self.geom_is_obj = body == self.obj_mjbody
        # hand geoms: on a body other than the world, the object and the sliders
        slider_bodies = {int(m.jnt_bodyid[mj]) for mj in range(m.njnt)
                         if int(jnt_map[mj]) in set(self.wrist_joints)}
        self.geom_is_hand = (~self.geom_is_obj) & (body != 0) & ~np.isin(body, list(slider_bodies))

    def _contact_settings(self):
        """The protocol's contact and solver settings, written onto the converted MjModel."""
        o, m = self.opt, self.mj_model
        m.geom_friction[:, 0] = float(o.friction)
        m.geom_friction[:, 1] = float(o.mu_torsional)
        m.geom_friction[:, 2] = float(o.mu_rolling)
        m.geom_condim[:] = np.where(m.geom_contype | m.geom_conaffinity, int(o.condim), m.geom_condim)
        hand = self.geom_is_hand
        m.geom_solref[hand] = np.asarray(o.hand_solref)
        m.geom_solimp[hand, :3] = np.asarray(o.hand_solimp)
        # Newton converts its shape gap (default 0.1 m) into MuJoCo's geom_gap, which makes MuJoCo run the
        # narrowphase on every pair within 10 cm and then drop the contacts: 90% of a step (measured, Allegro).
        m.geom_margin[:] = float(o.contact_margin)
        m.geom_gap[:] = 0.0
        m.opt.noslip_iterations = int(o.noslip_iterations)
        m.opt.tolerance = float(o.tolerance)
        m.opt.iterations = int(o.iterations)
        m.opt.ls_iterations = int(o.ls_iterations)

    # -- per grasp setup ---------------------------------------------------------------------------------------------
    def _joint_vector(self, qi: np.ndarray) -> np.ndarray:
        """Newton coordinates [coords] of hand joint values [dof] (clipped to the limits, mimic joints filled)."""
        q = np.zeros(self.coords)
        for k, (c, _, lo, hi) in enumerate(self.indep):
            q[c] = np.clip(qi[k], lo, hi)
        for c, r, c0, c1 in self.mimic:
            q[c] = c0 + c1 * q[self.indep[r][0]]
        for c, value in self.locked:
            q[c] = value
        return q

    def _qpos_ctrl(self, q: np.ndarray, wrist: np.ndarray | None, qpos: np.ndarray, ctrl: np.ndarray):
        """Write coordinates q (and the slider values) into a qpos row and the matching ctrl row."""
        for c, adr in self.qpos_of_coord.items():
            qpos[adr] = q[c]
        if wrist is not None and len(self.wrist_coords):
            for k, c in enumerate(self.wrist_coords):
                q[c] = wrist[k]
                qpos[self.wrist_qadr[k]] = wrist[k]
        ctrl[:] = [q[c] for c in self.act_coord]

    def setup(self, pose: np.ndarray, pregrasp: np.ndarray | None = None, squeeze: np.ndarray | None = None,
              squeeze_mode: str | None = None) -> dict:
        """Per grasp states and targets.

        Returns {"qpos_grasp" [B, nq]: the grasp itself; "qpos_start" [B, nq]: where the simulation starts;
        "ctrl_start" / "ctrl_grasp" / "ctrl_squeeze" [B, nu]: drive targets at the start, at the grasp and while
        squeezing; "p_obj" [B, 3] object position in the wrist frame; "R" [B, 3, 3] wrist rotations}.
        squeeze_mode: SimOptions.squeeze unless given ("pose", "step" or "off").
        """
        from ..rotations import r6_to_matrix

        o, m = self.opt, self.mj_model
        mode = squeeze_mode or o.squeeze
        B = len(pose)
        R = r6_to_matrix(pose[:, 3:9])
        out = {k: np.tile(np.asarray(m.qpos0, dtype=np.float64), (B, 1)) for k in ("qpos_grasp", "qpos_start")}
        for k in ("ctrl_start", "ctrl_grasp", "ctrl_squeeze"):
            out[k] = np.zeros((B, m.nu))
        p_obj = np.zeros((B, 3))
        scratch = np.zeros(m.nq)
        for i in range(B):
            Rt = R[i].T
            p_obj[i] = -Rt @ pose[i, :3]
            for key in ("qpos_grasp", "qpos_start"):
                out[key][i, self.obj_qadr:self.obj_qadr + 3] = p_obj[i]
                out[key][i, self.obj_qadr + 3:self.obj_qadr + 7] = mat_to_quat_wxyz(Rt)
            qi = pose[i, 9:]
            zero = np.zeros(3)
            self._qpos_ctrl(self._joint_vector(qi), zero, out["qpos_grasp"][i], out["ctrl_grasp"][i])
            # squeeze target
            if mode == "pose":
                qs = squeeze[i, 9:] if squeeze is not None else qi + o.squeeze_fraction * (self.closed_q - qi)
                tgt = self._joint_vector(qs)
            elif mode == "step":
                tgt = np.zeros(self.coords)
                for k, (c, jt, lo, hi) in enumerate(self.indep):
                    dq = float(self.closed_q[k]) - float(qi[k])
                    step = o.squeeze_prismatic if self.prismatic[k] else o.squeeze_revolute
                    sgn = np.sign(dq) if abs(dq) > 1e-6 else 0.0
                    tgt[c] = np.clip(qi[k] + sgn * step, lo, hi)  # past the object: a blocked finger presses
                for c, r, c0, c1 in self.mimic:
                    tgt[c] = c0 + c1 * tgt[self.indep[r][0]]
            else:
                tgt = self._joint_vector(qi)
            self._qpos_ctrl(tgt, zero, scratch, out["ctrl_squeeze"][i])
            # start
            if self.approach:
                if pregrasp is not None:
                    q0, w0 = pregrasp[i, 9:], Rt @ (pregrasp[i, :3] - pose[i, :3])  # wrist offset, wrist frame
                else:
                    q0, w0 = qi + o.pregrasp_open_fraction * (self.open_q - qi), zero
                self._qpos_ctrl(self._joint_vector(q0), w0, out["qpos_start"][i], out["ctrl_start"][i])
            elif mode == "step" and o.preopen > 0:
                q0 = np.zeros(self.coords)
                for k, (c, jt, lo, hi) in enumerate(self.indep):
                    dq = float(self.closed_q[k]) - float(qi[k])
                    step = o.squeeze_prismatic if self.prismatic[k] else o.squeeze_revolute
                    sgn = np.sign(dq) if abs(dq) > 1e-6 else 0.0
                    q0[c] = np.clip(qi[k] - sgn * step * o.preopen, lo, hi)
                for c, r, c0, c1 in self.mimic:
                    q0[c] = c0 + c1 * q0[self.indep[r][0]]
                self._qpos_ctrl(q0, zero, out["qpos_start"][i], out["ctrl_start"][i])
            else:
                out["qpos_start"][i] = out["qpos_grasp"][i]
                out["ctrl_start"][i] = out["ctrl_grasp"][i]
        out["p_obj"], out["R"] = p_obj, R
        return out

    def hand_object_contacts(self, geom1, geom2, dist) -> tuple[int, float]:
        """(contacts within contact_distance, deepest penetration m >= 0) of the hand-object contacts given."""
        g1, g2 = np.asarray(geom1), np.asarray(geom2)
        ho = (self.geom_is_obj[g1] & self.geom_is_hand[g2]) | (self.geom_is_obj[g2] & self.geom_is_hand[g1])
        d = np.asarray(dist)[ho]
        count = int(np.sum(d <= self.opt.contact_distance))
        depth = float(max(0.0, -d.min())) if len(d) else 0.0
        return count, depth


_scene_cache: "OrderedDict[tuple, Scene]" = OrderedDict()
_SCENE_CACHE_SIZE = 4
_scene_lock = threading.Lock()


def get_scene(hand, obj, opt: SimOptions, backend: str, device: str, relax: bool = False) -> Scene:
    """The cached Scene of these inputs (built on first use)."""
    try:
        mtime = os.path.getmtime(hand.description_path)
    except OSError:
        mtime = 0.0
    key = (hand.description_path, mtime, tuple(hand.dof_names), tuple(np.round(hand.closed_q, 12)),
           tuple(np.round(hand.open_q, 12)), _object_key(obj), float(obj.mass),
           tuple(np.round(obj.center_of_mass, 12)), tuple(sorted((k, str(v)) for k, v in opt.to_dict().items())),
           backend, device, bool(relax))
    with _scene_lock:
        if key in _scene_cache:
            _scene_cache.move_to_end(key)
            return _scene_cache[key]
    scene = Scene(hand, obj, opt, backend, device, relax)
    with _scene_lock:
        _scene_cache[key] = scene
        while len(_scene_cache) > _SCENE_CACHE_SIZE:
            _scene_cache.popitem(last=False)
    return scene


def clear_cache() -> None:
    """Forget the compiled scenes and convex decompositions."""
    clear_scenes()
    _parts_cache.clear()


def clear_scenes() -> None:
    """Forget the compiled scenes (their device buffers are freed once nothing else holds them); the convex
    decompositions stay cached."""
    import gc

    with _scene_lock:
        _scene_cache.clear()
    gc.collect()
