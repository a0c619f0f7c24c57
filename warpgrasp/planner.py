"""DiPGrasp planner: seeds -> batched local search (Adam on all poses at once, in Warp) -> final check.

One chunk of B grasps lives in a `_Batch` of device buffers. Each step records FK + energies on a wp.Tape,
runs backward and an Adam step, with no host round trip; on CUDA the step is captured once as a graph.
Nearest object points are re-matched every `inner_steps` steps (paper: 20 x 10).
"""

from __future__ import annotations

import time
import warnings

import numpy as np
import warp as wp

from .errors import OptionsError
from .grasps import Grasps
from .hand_model import resolve_device
from .kernels import checks, energies, matching, optim
from .kernels.kinematics import forward_kinematics_kernel, transform_points_kernel
from .kinematics import check_pose, transform_samples
from .object_model import _make
from .options import PlanOptions
from .rotations import r6_to_matrix
from .seeds import palm_in_root, seed_poses
from .types import HandModel, ObjectModel

__all__ = ["plan", "optimize", "final_check", "evaluate_energy", "is_valid", "self_collision_mask", "memory_per_pose",
           "search_object", "warmup", "TERMS"]

TERMS = ("point_plane", "normal", "force_closure", "collision_hand", "collision_object", "joint_limit",
         "self_collision")
SEARCH_MESH_FACES = 4000  # the search runs on a decimated copy of larger meshes; the final check on the full mesh


def self_collision_mask(hand: HandModel) -> np.ndarray:
    """int [L, L]: 1 where link a's collision samples are checked against link b's shapes.

    Exempt: links welded by fixed joints (one rigid body), bodies joined by a moving joint, their direct
    siblings at the same parent body (finger bases sharing a palm), and the spec's collision_exceptions.
    """
    desc = hand.description
    L = hand.link_count
    body = np.arange(L)
    for j in desc.joints:  # joints are topological: parents are resolved first
        if j.kind == "fixed":
            body[j.child] = body[j.parent]
    parent_body = np.full(L, -1)
    for j in desc.joints:
        if j.kind != "fixed":
            parent_body[j.child] = body[j.parent]
    for li in range(L):
        if parent_body[li] < 0 and body[li] != li:
            parent_body[li] = parent_body[body[li]]
    has_geom = np.zeros(L, dtype=bool)
    has_geom[[s.link for s in desc.shapes]] = True
    mask = np.zeros((L, L), dtype=np.int32)
    for a in range(L):
        for b in range(L):
            ba, bb = body[a], body[b]
            if not (has_geom[a] and has_geom[b]) or ba == bb:
                continue
            pa, pb = parent_body[ba], parent_body[bb]
            if pa == bb or pb == ba or (pa == pb and pa >= 0):
                continue
            mask[a, b] = 1
    index = {n: i for i, n in enumerate(hand.link_names)}
    for la, lb in hand.spec.collision_exceptions:
        mask[index[la], index[lb]] = mask[index[lb], index[la]] = 0
    return mask


_search_cache: dict = {}


def search_object(obj: ObjectModel, max_faces: int = SEARCH_MESH_FACES) -> ObjectModel:
    """A decimated copy of a large mesh for the search loop (closest-point cost grows with the mesh); small
    meshes and clouds are returned as they are. Cached per object."""
    if obj.is_cloud or len(obj.faces) <= max_faces:
        return obj
    key = (id(obj), max_faces)
    if key not in _search_cache:
        import trimesh

        try:
            mesh = trimesh.Trimesh(obj.vertices, obj.faces, process=False).simplify_quadric_decimation(
                face_count=max_faces)
        except Exception as e:  # fast-simplification missing or failed: search on the full mesh
            warnings.warn(f"mesh decimation unavailable ({e}); searching on the full {len(obj.faces)}-face mesh")
            return obj
        pts, nrm = obj.numpy_surface()
        _search_cache.clear()  # keep one: objects are usually planned one after another
        # winding numbers only where the decimated mesh is open: normal-sign queries are several times cheaper
        sign = ObjectModel.SIGN_NORMAL if mesh.is_watertight else ObjectModel.SIGN_WINDING
        _search_cache[key] = (obj, _make(obj.name + "_search", obj.device, mesh.vertices, mesh.faces,
                                         sign, pts, nrm, obj.volume, obj.mass / max(obj.volume, 1e-12),
                                         obj.center_of_mass, obj.inertia, obj.scale, obj.source, False, False, ()))
    return _search_cache[key][1]


def memory_per_pose(hand: HandModel, options: PlanOptions | None = None) -> int:
    """Bytes of device memory one grasp needs during the search (buffers and their gradients)."""
    L, P, Q, D = hand.link_count, hand.surface_count, hand.collision_count, hand.pose_size
    K = (options or PlanOptions()).fc_contacts
    f = 4
    link = L * (36 + 12) * f * 2
    surface = P * (12 + 12) * f * 2 + P * (12 + 12 + 4) * f
    collision = Q * (12 + 12) * f * 2 + Q * (12 + 12 + 4) * f
    pose = D * f * 4  # pose, grad, m, v
    check = hand.check_count * 12 * 2 + L * 16  # final_check adds dense samples and per-link contact buffers
    return link + surface + collision + pose + check + K * 4 + len(TERMS) * f * 2 + 24 * f


def adam_groups(hand: HandModel, lr_translation: float, lr_rotation: float, lr_joint: float):
    """Device arrays for the Adam kernel: per-column rates [D], projection bounds [D] and the joint limits [dof].

    Prismatic joints move metres, not radians: their rate is scaled down with their range.
    """
    d = hand.device
    lr = np.concatenate([np.full(3, lr_translation), np.full(6, lr_rotation), np.full(hand.dof, lr_joint)])
    span = np.where(np.isfinite(hand.dof_upper - hand.dof_lower), hand.dof_upper - hand.dof_lower, 2 * np.pi)
    lr[9:] = np.minimum(lr[9:], lr_joint * span / 1.5)
    lo = np.concatenate([np.full(9, -1e30), np.where(np.isfinite(hand.dof_lower), hand.dof_lower, -1e30)])
    hi = np.concatenate([np.full(9, 1e30), np.where(np.isfinite(hand.dof_upper), hand.dof_upper, 1e30)])

    def arr(a):
        return wp.array(np.asarray(a, dtype=np.float32), dtype=float, device=d)

    return arr(lr), arr(lo), arr(hi), arr(hand.dof_lower), arr(hand.dof_upper)


class _Batch:
    """Device buffers of one chunk of B grasps; `step()` advances all of them by one optimiser step."""

    def __init__(self, hand: HandModel, obj: ObjectModel, pose: np.ndarray, opt: PlanOptions, pair_mask):
        d = self.device = hand.device
        self.hand, self.obj, self.opt = hand, obj, opt
        B, L, P, Q, D = len(pose), hand.link_count, hand.surface_count, hand.collision_count, hand.pose_size
        self.B = B

        def z(shape, dtype=float, grad=False):
            return wp.zeros(shape, dtype=dtype, device=d, requires_grad=grad)

        self.pose = wp.array(pose.astype(np.float32), dtype=float, device=d, requires_grad=True)
        self.m, self.v = z((B, D)), z((B, D))
        self.link_rot, self.link_pos = z((B, L), wp.mat33, True), z((B, L), wp.vec3, True)
        self.surf, self.surf_n = z((B, P), wp.vec3, True), z((B, P), wp.vec3, True)
        self.col, self.col_n = z((B, Q), wp.vec3, True), z((B, Q), wp.vec3, True)
        self.match_y, self.match_n, self.match_d = z((B, P), wp.vec3), z((B, P), wp.vec3), z((B, P))
        self.col_c, self.col_cn, self.col_d = z((B, Q), wp.vec3), z((B, Q), wp.vec3), z((B, Q))
        self.contacts = wp.zeros((B, opt.fc_contacts), dtype=int, device=d)
        self.wrench = z(B, wp.spatial_vector, True)
        self.energy = z(B, grad=True)
        self.ones = wp.ones(B, dtype=float, device=d)
        self.active = wp.ones(B, dtype=int, device=d)
        self.counter = wp.zeros(1, dtype=int, device=d)
        self.pair_mask = wp.array(pair_mask, dtype=int, device=d)
        self.lr, self.lower, self.upper, self.dof_lower, self.dof_upper = adam_groups(
            hand, opt.lr_translation, opt.lr_rotation, opt.lr_joint)
        self.com = wp.vec3(*obj.center_of_mass.astype(np.float32))
        self.box_lo, self.box_hi = wp.vec3(*obj.bbox_min.astype(np.float32)), wp.vec3(*obj.bbox_max.astype(np.float32))
        self.max_dist = float(opt.match_max_distance)
        # the collision barrier needs distances below d_hat only; deeper points are still found within this
        self.collision_max_dist = float(max(opt.collision_query_distance, 2.0 * hand.spec.object_threshold))
        self.check_max_dist = float(2.0 * obj.extent)
        # object -> hand barrier on the first FPS samples only (FPS order: a coarser, still even, cover)
        self.barrier_points = obj.surface_points[: min(obj.surface_count, opt.barrier_object_points)]
        self.graph = None

    # -- pieces of a step ------------------------------------------------------------------------------------
    def kinematics(self):
        h = self.hand
        wp.launch(forward_kinematics_kernel, dim=self.B, device=self.device,
                  inputs=[self.pose, h.joint_parent, h.joint_type, h.joint_dof, h.joint_scale, h.joint_offset,
                          h.joint_axis, h.joint_origin_rot, h.joint_origin_pos, h.joint_post_rot, h.joint_post_pos],
                  outputs=[self.link_rot, self.link_pos])
        wp.launch(transform_points_kernel, dim=(self.B, h.surface_count), device=self.device,
                  inputs=[self.link_rot, self.link_pos, h.surface_link, h.surface_local, h.surface_normal_local],
                  outputs=[self.surf, self.surf_n])
        wp.launch(transform_points_kernel, dim=(self.B, h.collision_count), device=self.device,
                  inputs=[self.link_rot, self.link_pos, h.collision_link, h.collision_local, h.collision_normal_local],
                  outputs=[self.col, self.col_n])

    def rematch(self):
        """Nearest object points of the surface samples and the force-closure contacts (off the tape)."""
        o = self.obj
        wp.launch(matching.match_points_kernel, dim=(self.B, self.hand.surface_count), device=self.device,
                  inputs=[o.mesh.id, o.sign_method, self.max_dist, self.surf],
                  outputs=[self.match_y, self.match_n, self.match_d], record_tape=False)
        wp.launch(matching.weight_matches_kernel, dim=(self.B, self.hand.surface_count), device=self.device,
                  inputs=[self.hand.surface_inner], outputs=[self.match_n, self.match_d], record_tape=False)
        wp.launch(matching.select_contacts_kernel, dim=self.B, device=self.device,
                  inputs=[self.surf, self.match_d, self.opt.fc_nearest_fraction], outputs=[self.contacts],
                  record_tape=False)

    def collision_query(self):
        o = self.obj
        wp.launch(matching.match_near_points_kernel, dim=(self.B, self.hand.collision_count), device=self.device,
                  inputs=[o.mesh.id, o.sign_method, self.collision_max_dist, self.box_lo, self.box_hi,
                          self.hand.spec.object_threshold, self.col],
                  outputs=[self.col_c, self.col_cn, self.col_d], record_tape=False)

    def energies(self, out, weights):
        """Add every term, each times its weight, into `out` [B]. weights: dict term -> float."""
        h, o, d, B = self.hand, self.obj, self.device, self.B
        shapes = h.shape_inputs
        P, Q, N = h.surface_count, h.collision_count, self.barrier_points.shape[0]
        wp.launch(energies.point_to_plane_energy_kernel, dim=(B, P), device=d,
                  inputs=[self.surf, self.match_y, self.match_n, weights["point_plane"]], outputs=[out])
        wp.launch(energies.normal_alignment_energy_kernel, dim=(B, P), device=d,
                  inputs=[self.surf_n, self.match_n, weights["normal"]], outputs=[out])
        self.wrench.zero_()
        wp.launch(energies.force_closure_wrench_kernel, dim=(B, self.opt.fc_contacts), device=d,
                  inputs=[self.surf, self.match_n, self.contacts, self.com], outputs=[self.wrench])
        wp.launch(energies.force_closure_energy_kernel, dim=B, device=d,
                  inputs=[self.wrench, weights["force_closure"]], outputs=[out])
        wp.launch(energies.hand_object_barrier_kernel, dim=(B, Q), device=d,
                  inputs=[self.col, self.col_c, self.col_cn, h.spec.object_threshold, weights["collision_hand"]],
                  outputs=[out])
        wp.launch(energies.object_hand_barrier_kernel, dim=(B, N), device=d,
                  inputs=[self.link_rot, self.link_pos, self.barrier_points, *shapes, h.spec.object_threshold,
                          weights["collision_object"]], outputs=[out])
        wp.launch(energies.joint_limit_barrier_kernel, dim=(B, h.dof), device=d,
                  inputs=[self.pose, self.dof_lower, self.dof_upper, self.opt.joint_margin_fraction,
                          weights["joint_limit"]], outputs=[out])
        if weights["self_collision"] > 0:
            wp.launch(energies.self_collision_barrier_kernel, dim=(B, Q), device=d,
                      inputs=[self.col, h.collision_link, self.link_rot, self.link_pos, self.pair_mask, *shapes,
                              h.spec.self_threshold, weights["self_collision"]], outputs=[out])

    def weights(self):
        o = self.opt
        return {"point_plane": o.weight_point_plane, "normal": o.weight_normal,
                "force_closure": o.weight_force_closure, "collision_hand": o.weight_collision,
                "collision_object": o.weight_collision, "joint_limit": o.weight_joint_limit,
                "self_collision": o.weight_self_collision}

    def _step_body(self, rematch: bool):
        tape = wp.Tape()
        self.energy.zero_()
        with tape:
            self.kinematics()
        if rematch:
            self.rematch()
        self.collision_query()
        with tape:
            self.energies(self.energy, self.weights())
        tape.backward(grads={self.energy: self.ones})
        wp.launch(optim.increment_kernel, dim=1, inputs=[self.counter], device=self.device, record_tape=False)
        o = self.opt
        wp.launch(optim.adam_step_kernel, dim=(self.B, self.hand.pose_size), device=self.device,
                  inputs=[self.pose.grad, self.lr, self.lower, self.upper, self.active, self.counter, o.beta1,
                          o.beta2, o.adam_eps, o.grad_clip, o.lr_decay], outputs=[self.pose, self.m, self.v])
        wp.launch(optim.orthonormalize_r6_kernel, dim=self.B, inputs=[self.pose], device=self.device)
        tape.zero()

    def step(self, rematch: bool):
        """One optimiser step; on CUDA the two step variants are captured as graphs once and replayed."""
        if not (wp.get_device(self.device).is_cuda and self.opt.cuda_graph):
            self._step_body(rematch)
            return
        if self.graph is None:
            self.graph = {}
        if rematch not in self.graph:
            self.graph[rematch] = None
            self._step_body(rematch)  # first call runs eagerly: kernels are compiled and loaded outside a capture
            return
        if self.graph[rematch] is None:
            with wp.ScopedCapture(device=self.device) as cap:
                self._step_body(rematch)
            self.graph[rematch] = cap.graph
            return
        wp.capture_launch(self.graph[rematch])

    def run(self, steps: int, inner: int, progress=None):
        for k in range(steps):
            self.step(rematch=(k % inner == 0))
            if progress is not None:
                progress(1)

    def term_values(self) -> dict:
        """Unweighted value of every term at the current poses (re-matched), numpy [B] each."""
        with wp.ScopedDevice(self.device):
            self.kinematics()
            self.rematch()
            self.collision_query()
            out = {}
            for name in TERMS:
                arr = wp.zeros(self.B, dtype=float, device=self.device)
                self.energies(arr, {t: (1.0 if t == name else 0.0) for t in TERMS})
                out[name] = arr.numpy().astype(np.float64)
        return out


def _chunks(total: int, per_chunk: int):
    for start in range(0, total, per_chunk):
        yield start, min(total, start + per_chunk)


def _chunk_size(hand, opt, device) -> int:
    per = memory_per_pose(hand, opt)
    budget = opt.memory_budget_mb * 2**20
    dev = wp.get_device(device)
    if dev.is_cuda:
        budget = min(budget, 0.5 * dev.free_memory)
    return max(1, int(budget // per))


def optimize(hand: HandModel, obj: ObjectModel, pose: np.ndarray, options: PlanOptions | None = None,
             steps: int | None = None, progress: bool | str = False) -> np.ndarray:
    """Run the batched local search from grasp vectors pose [B, 9 + dof]; returns the optimised poses.

    steps: total steps (default outer_steps x inner_steps); re-matching every inner_steps.
    """
    opt = options or PlanOptions()
    pose = check_pose(hand, pose)
    _check_devices(hand, obj)
    steps = opt.total_steps if steps is None else _whole_number(steps, "steps")
    search = search_object(obj)
    mask = self_collision_mask(hand)
    per_chunk = _chunk_size(hand, opt, hand.device)
    out = np.empty_like(pose)
    bar = _progress(progress, len(pose) * steps, "optimising")
    for a, b in _chunks(len(pose), per_chunk):
        batch = _Batch(hand, search, pose[a:b], opt, mask)
        batch.run(steps, opt.inner_steps, (lambda n, m=b - a: bar.update(n * m)) if bar else None)
        out[a:b] = batch.pose.numpy()
    if bar:
        bar.close()
    return out


def _whole_number(value, name: str) -> int:
    """A count given by the caller: an int (or a float / numpy number with no fraction) >= 0."""
    try:
        ok = not isinstance(value, bool) and float(value) == int(value)
    except (TypeError, ValueError, OverflowError):
        ok = False
    if not ok:
        raise OptionsError(f"{name} must be a whole number, got {value!r}")
    if int(value) < 0:
        raise OptionsError(f"{name} must be >= 0, got {int(value)}")
    return int(value)


def _check_size(hand, opt, num_grasps: int) -> None:
    """Refuse a plan above PlanOptions.max_grasps up front, saying what it would cost."""
    if num_grasps <= opt.max_grasps:
        return
    per = memory_per_pose(hand, opt)
    chunks = -(-num_grasps // _chunk_size(hand, opt, hand.device))
    cost = (f"it would need {num_grasps * per / 2**30:.1f} GB of working memory in all (run as {chunks} chunks of "
            f"PlanOptions.memory_budget_mb={opt.memory_budget_mb:g} MB)")
    if not wp.get_device(hand.device).is_cuda:
        # ~1,000 grasp-steps/s: an 8-DOF hand on a 2-core CPU (bench/results, plan-barrett-cpu)
        hours = num_grasps * opt.total_steps / 1000.0 / 3600.0
        took = f"{hours:.1f} hours" if hours < 48 else f"{hours / 24:.0f} days"
        cost += f" and roughly {took} on a CPU at ~1,000 grasp-steps/s ({opt.total_steps} steps per grasp)"
    raise OptionsError(f"num_grasps={num_grasps} exceeds PlanOptions.max_grasps={opt.max_grasps}: {cost}. Plan in "
                       "several calls (different seeds), or raise max_grasps if you mean it")


def _optimize_chunks(hand, obj, seeds, opt, progress):
    """optimize() chunk by chunk: (poses of the finished chunks, interrupted). Ctrl-C (KeyboardInterrupt) keeps
    the finished chunks, so a long plan() returns what it has; with none finished it propagates."""
    done = []
    try:
        for a, b in _chunks(len(seeds), _chunk_size(hand, opt, hand.device)):
            done.append(optimize(hand, obj, seeds[a:b], opt, progress=progress))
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


def _check_devices(hand, obj):
    if hand.device != obj.device:
        raise OptionsError(f"hand is on '{hand.device}' but object on '{obj.device}'; load both on one device")


def evaluate_energy(hand: HandModel, obj: ObjectModel, pose: np.ndarray, options: PlanOptions | None = None):
    """(total energy [B], per-term unweighted values {name: [B]}) at the given poses, full mesh."""
    opt = options or PlanOptions()
    pose = check_pose(hand, pose)
    _check_devices(hand, obj)
    mask = self_collision_mask(hand)
    weights = _Batch.weights(type("W", (), {"opt": opt})())
    totals, terms = [], {t: [] for t in TERMS}
    for a, b in _chunks(len(pose), _chunk_size(hand, opt, hand.device)):
        batch = _Batch(hand, obj, pose[a:b], opt, mask)
        vals = batch.term_values()
        totals.append(sum(weights[t] * vals[t] for t in TERMS))
        for t in TERMS:
            terms[t].append(vals[t])
    return np.concatenate(totals), {t: np.concatenate(v) for t, v in terms.items()}


def final_check(hand: HandModel, obj: ObjectModel, pose: np.ndarray, options: PlanOptions | None = None) -> dict:
    """Penetration (mm), self-penetration (mm) and links in contact of each grasp, on the full object mesh.

    Uses the hand's dense check samples (check_samples_per_link) and all object samples.
    Returns numpy arrays [B]: penetration_mm (deepest of hand-in-object and object-in-hand), self_penetration_mm,
    contact_count (links with a surface sample within contact_distance), opposition (-(smallest dot product of
    two links' contact normals): 1 for an antipodal pair, 0 with all contacts at right angles or on one side).
    """
    opt = options or PlanOptions()
    pose = check_pose(hand, pose)
    _check_devices(hand, obj)
    d = hand.device
    mask = wp.array(self_collision_mask(hand), dtype=int, device=d)
    shapes = hand.shape_inputs
    out = {"penetration_mm": [], "self_penetration_mm": [], "contact_count": [], "opposition": []}
    for a, b in _chunks(len(pose), _chunk_size(hand, opt, d)):
        batch = _Batch(hand, obj, pose[a:b], opt, self_collision_mask(hand))
        B = batch.B
        batch.kinematics()
        depth_h, depth_o, depth_s = (wp.zeros(B, dtype=float, device=d) for _ in range(3))
        dense, _ = transform_samples(hand, batch.link_rot, batch.link_pos, "check")
        wp.launch(checks.hand_into_object_depth_kernel, dim=(B, hand.check_count), device=d,
                  inputs=[obj.mesh.id, obj.sign_method, batch.check_max_dist, batch.box_lo, batch.box_hi, dense],
                  outputs=[depth_h])
        wp.launch(checks.object_into_hand_depth_kernel, dim=(B, obj.surface_count), device=d,
                  inputs=[obj.surface_points, batch.link_rot, batch.link_pos, *shapes], outputs=[depth_o])
        wp.launch(checks.self_penetration_depth_kernel, dim=(B, hand.check_count), device=d,
                  inputs=[dense, hand.check_link, batch.link_rot, batch.link_pos, mask, *shapes],
                  outputs=[depth_s])
        touching = wp.zeros((B, hand.link_count), dtype=int, device=d)
        normal_sum = wp.zeros((B, hand.link_count), dtype=wp.vec3, device=d)
        wp.launch(checks.links_in_contact_kernel, dim=(B, hand.surface_count), device=d,
                  inputs=[obj.mesh.id, obj.sign_method, opt.contact_distance, batch.surf, hand.surface_link],
                  outputs=[touching, normal_sum])
        out["opposition"].append(_opposition(normal_sum.numpy()))
        out["penetration_mm"].append(1e3 * np.maximum(depth_h.numpy(), depth_o.numpy()))
        out["self_penetration_mm"].append(1e3 * depth_s.numpy())
        out["contact_count"].append(touching.numpy().sum(axis=1))
    return {k: np.concatenate(v).astype(np.float64 if k != "contact_count" else np.int64) for k, v in out.items()}


def _opposition(normal_sum: np.ndarray) -> np.ndarray:
    """-(min over pairs of touching links of n_a . n_b) per grasp [B] from per-link normal sums [B, L, 3];
    0 with fewer than two touching links. A grasp squeezes the object only where contacts oppose."""
    length = np.linalg.norm(normal_sum, axis=2, keepdims=True)
    n = np.where(length > 1e-9, normal_sum / np.maximum(length, 1e-12), 0.0)
    dots = np.einsum("bli,bmi->blm", n, n)
    touching = (length[..., 0] > 1e-9)
    pair = touching[:, :, None] & touching[:, None, :]
    dots = np.where(pair, dots, np.inf)
    best = dots.reshape(len(n), -1).min(axis=1)
    return np.where(np.isfinite(best), -best, 0.0)


def _collision_free_seeds(hand, obj, count, rng, opt):
    """Seeds whose open hand does not penetrate the object: the coarse prefilter; colliding seeds are re-drawn
    farther out (offset x 1.25 per round), and dropped after seed_retries rounds."""
    pts, nrm = obj.numpy_surface()
    poses = seed_poses(hand, pts, nrm, count, rng, opt.seed_tilt_deg)
    ok = np.zeros(count, dtype=bool)
    for round_ in range(opt.seed_retries + 1):
        todo = np.flatnonzero(~ok)
        if len(todo) == 0:
            break
        if round_ > 0:
            fresh = seed_poses(hand, pts, nrm, len(todo), rng, opt.seed_tilt_deg, 1.25 ** round_,
                               start=int(rng.integers(len(pts))))
            poses[todo] = fresh
        chk = final_check(hand, obj, poses[todo], opt.replace(contact_distance=1e-4))
        ok[todo] = (chk["penetration_mm"] <= 0.0)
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
    num_grasps = _whole_number(num_grasps, "num_grasps")
    _check_size(hand, opt, num_grasps)
    if device is not None and resolve_device(device) != hand.device:
        raise OptionsError(f"device '{device}' differs from the hand's '{hand.device}'; load the hand and object with "
                           f"device='{device}'")
    _check_devices(hand, obj)
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    seeds = _collision_free_seeds(hand, obj, num_grasps, rng, opt) if num_grasps else np.zeros((0, hand.pose_size))
    pose, interrupted = _optimize_chunks(hand, obj, seeds, opt, progress) if len(seeds) else (seeds, False)
    grasps = _assemble(hand, obj, pose, opt)
    grasps.metadata.update(_metadata(hand, obj, opt, seed, num_grasps, len(seeds), time.perf_counter() - t0))
    if interrupted:  # Ctrl-C during the search: the finished chunks only
        grasps.metadata.update(interrupted=True, completed=len(pose))
    return grasps.sorted()


def is_valid(check: dict, options: PlanOptions) -> np.ndarray:
    """The planner's validity rule on a final_check result: bool [B]. Penetration and self-penetration within
    limits, at least min_contact_links links touching, and two of them opposing each other."""
    return ((check["penetration_mm"] <= options.max_penetration_mm)
            & (check["self_penetration_mm"] <= options.max_self_penetration_mm)
            & (check["contact_count"] >= options.min_contact_links)
            & (check["opposition"] >= options.min_opposition))


def _assemble(hand, obj, pose, opt) -> Grasps:
    if len(pose) == 0:
        return Grasps(hand.name, hand.dof_names, np.zeros((0, hand.pose_size)), np.zeros(0), {t: np.zeros(0) for t in TERMS},
                      np.zeros(0), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=bool))
    total, terms = evaluate_energy(hand, obj, pose, opt)
    chk = final_check(hand, obj, pose, opt)
    valid = is_valid(chk, opt)
    terms["self_penetration_mm"] = chk["self_penetration_mm"]
    terms["opposition"] = chk["opposition"]
    return Grasps(hand.name, hand.dof_names, pose, total, terms, chk["penetration_mm"], chk["contact_count"], valid,
                  pregrasp_poses(hand, pose, opt), squeeze_poses(hand, pose, opt))


def squeeze_poses(hand, pose, opt):
    """Joints moved squeeze_fraction of the way toward the closed pose (the closing target for simulation)."""
    out = pose.copy()
    out[:, 9:] += opt.squeeze_fraction * (hand.closed_q - out[:, 9:])
    return out


def pregrasp_poses(hand, pose, opt):
    """Fingers partly reopened and the wrist backed off along the approach axis (for execution)."""
    out = pose.copy()
    out[:, 9:] += opt.pregrasp_open_fraction * (hand.open_q - out[:, 9:])
    R = r6_to_matrix(pose[:, 3:9])
    R_pr, _ = palm_in_root(hand, hand.open_q)
    approach_world = np.einsum("bij,j->bi", R, R_pr @ hand.approach_axis)
    out[:, :3] -= opt.pregrasp_backoff * approach_world
    return out


def _metadata(hand, obj, opt, seed, requested, seeded, seconds):
    import hashlib

    from . import __version__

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
