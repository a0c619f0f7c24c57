"""Fit any hand to target contact maps (GenDexGrasp): random starts -> Adam on the device -> best start per map.

    grasps = fit_contact_map(hand, obj, target_map, num_starts=32, steps=300, seed=0)

E(pose) = w_c E_c + w_pen E_pen + w_j E_joint (+ w_self E_self):
    E_c     mean_o (C(o) - C_target(o))^2 (or mean |.|, FitOptions.contact_loss), C the contact map of
            warpgrasp.contact_maps on the map's object points,
    E_pen   GenDexGrasp-style linear penetration depth (m), both ways, each averaged over its samples: hand
            collision samples inside the object (mesh signed distance) + object samples inside the hand shapes
            (shape SDFs),
    E_joint the DiPGrasp joint-limit barrier (kernels/energies.joint_limit_barrier_kernel),
    E_self  the DiPGrasp finger self-collision barrier (off by default).
Every step (FK, queries, energies, backward, Adam, r6 re-orthonormalisation) runs on the device without a host
round trip; on CUDA it is captured once as a graph and replayed. Grasps are target-major: grasp b fits map
b // num_starts.
"""

from __future__ import annotations

import time

import numpy as np
import warp as wp

from ..contact_maps import GAMMA, SHARPNESS, object_points
from ..errors import OptionsError
from ..grasps import Grasps
from ..kernels import contact_map as ck
from ..kernels import energies, matching, optim
from ..kernels.kinematics import forward_kinematics_kernel, transform_points_kernel
from ..options import PlanOptions
from ..rotations import axis_angle_to_matrix, matrix_to_r6, rotation_between
from ..seeds import palm_in_root
from ..types import HandModel, ObjectModel
from .options import FitOptions

__all__ = ["fit_contact_map", "random_starts", "FIT_TERMS"]

FIT_TERMS = ("contact_error", "penetration", "joint_limit", "self_collision")


def random_starts(hand: HandModel, obj: ObjectModel, count: int, rng: np.random.Generator,
                  options: FitOptions | None = None, points: np.ndarray | None = None) -> np.ndarray:
    """`count` start poses [count, 9 + dof]: a random direction u from the object centre (bbox centre), the palm
    origin at the object's support radius along u plus start_distance_scale * U(spec.palm_offset) beyond it,
    the palm approach axis along -u (facing the centre), a random roll, joints random within the limits
    (lower + joint_init_scale * U(0, 1) * range, GenDexGrasp) or at the open pose."""
    opt = options or FitOptions()
    pts = obj.numpy_surface()[0] if points is None else np.asarray(points, dtype=np.float64)
    c = 0.5 * (obj.bbox_min + obj.bbox_max)
    u = rng.normal(size=(count, 3))
    u /= np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-12)
    support = np.max((pts - c) @ u.T, axis=0)  # [count]
    lo, hi = hand.spec.palm_offset
    dist = support * opt.start_distance_scale + opt.start_distance_offset + rng.uniform(lo, hi, size=count)
    approach = -u
    R_align = rotation_between(np.broadcast_to(hand.approach_axis, (count, 3)), approach)
    R_roll = axis_angle_to_matrix(approach, rng.uniform(0, 2 * np.pi, size=count))
    R_palm = R_roll @ R_align
    palm_pos = c + u * dist[:, None]
    R_pr, t_pr = palm_in_root(hand, hand.open_q)
    R_root = R_palm @ R_pr.T
    t_root = palm_pos - np.einsum("bij,j->bi", R_root, t_pr)
    if opt.joint_init == "open":
        q = np.broadcast_to(hand.open_q, (count, hand.dof)).copy()
    else:
        lo_q = np.where(np.isfinite(hand.dof_lower), hand.dof_lower, -np.pi)
        hi_q = np.where(np.isfinite(hand.dof_upper), hand.dof_upper, np.pi)
        q = lo_q + opt.joint_init_scale * rng.uniform(0, 1, size=(count, hand.dof)) * (hi_q - lo_q)
    return np.concatenate([t_root, matrix_to_r6(R_root), q], axis=1)


class _FitBatch:
    """Device buffers of B = K x S grasps fitting K target maps; `step()` advances all of them."""

    def __init__(self, hand: HandModel, obj: ObjectModel, pts: wp.array, nrm: wp.array, target: np.ndarray,
                 pose: np.ndarray, starts: int, opt: FitOptions, pair_mask=None):
        d = self.device = hand.device
        self.hand, self.obj, self.opt, self.S = hand, obj, opt, starts
        B, L, P, Q, D = len(pose), hand.link_count, hand.surface_count, hand.collision_count, hand.pose_size
        N = pts.shape[0]
        self.B, self.N = B, N

        def z(shape, dtype=float, grad=False):
            return wp.zeros(shape, dtype=dtype, device=d, requires_grad=grad)

        self.pts, self.nrm = pts, nrm
        self.target = wp.array(np.asarray(target, dtype=np.float32), dtype=float, device=d)
        self.pose = wp.array(pose.astype(np.float32), dtype=float, device=d, requires_grad=True)
        self.m, self.v = z((B, D)), z((B, D))
        self.link_rot, self.link_pos = z((B, L), wp.mat33, True), z((B, L), wp.vec3, True)
        self.surf, self.surf_n = z((B, P), wp.vec3, True), z((B, P), wp.vec3, True)
        self.col, self.col_n = z((B, Q), wp.vec3, True), z((B, Q), wp.vec3, True)
        self.col_c, self.col_cn, self.col_d = z((B, Q), wp.vec3), z((B, Q), wp.vec3), z((B, Q))
        self.index = z((B, N), int)
        self.cmap = z((B, N), float, True)
        self.energy = z(B, grad=True)
        self.ones = wp.ones(B, dtype=float, device=d)
        self.active = wp.ones(B, dtype=int, device=d)
        self.counter = wp.zeros(1, dtype=int, device=d)
        self.pair_mask = None if pair_mask is None else wp.array(pair_mask, dtype=int, device=d)
        from ..planner import adam_groups

        self.lr, self.lower, self.upper, self.dof_lower, self.dof_upper = adam_groups(
            hand, opt.lr_translation, opt.lr_rotation, opt.lr_joint)
        self.max_dist = float(max(0.2, 2.0 * obj.extent))
        self.pen_points = obj.surface_points[: min(obj.surface_count, opt.penetration_object_points)]
        self.loss = ck.LOSS_L1 if opt.contact_loss == "l1" else ck.LOSS_L2
        self.graph = None

    def kinematics(self):
        h, d = self.hand, self.device
        wp.launch(forward_kinematics_kernel, dim=self.B, device=d,
                  inputs=[self.pose, h.joint_parent, h.joint_type, h.joint_dof, h.joint_scale, h.joint_offset,
                          h.joint_axis, h.joint_origin_rot, h.joint_origin_pos, h.joint_post_rot, h.joint_post_pos],
                  outputs=[self.link_rot, self.link_pos])
        wp.launch(transform_points_kernel, dim=(self.B, h.surface_count), device=d,
                  inputs=[self.link_rot, self.link_pos, h.surface_link, h.surface_local, h.surface_normal_local],
                  outputs=[self.surf, self.surf_n])
        wp.launch(transform_points_kernel, dim=(self.B, h.collision_count), device=d,
                  inputs=[self.link_rot, self.link_pos, h.collision_link, h.collision_local, h.collision_normal_local],
                  outputs=[self.col, self.col_n])

    def queries(self):
        """Off the tape: arg-min hand points of the contact map, closest object points of the collision samples."""
        o, d = self.obj, self.device
        wp.launch(ck.contact_argmin_kernel, dim=(self.B, self.N), device=d,
                  inputs=[self.surf, self.pts, self.nrm, GAMMA], outputs=[self.index], record_tape=False)
        wp.launch(matching.match_points_kernel, dim=(self.B, self.hand.collision_count), device=d,
                  inputs=[o.mesh.id, o.sign_method, self.max_dist, self.col],
                  outputs=[self.col_c, self.col_cn, self.col_d], record_tape=False)

    def energies(self, out: dict, weights: dict):
        """Add each term times its weight into out[term] (arrays [B]; one array may serve several terms)."""
        h, d, B, opt = self.hand, self.device, self.B, self.opt
        shapes = [h.shape_link, h.shape_type, h.shape_rot, h.shape_pos, h.shape_size, h.shape_mesh,
                  h.shape_bound_radius]
        if weights["contact_error"] > 0:
            wp.launch(ck.contact_map_kernel, dim=(B, self.N), device=d,
                      inputs=[self.surf, self.pts, self.nrm, self.index, GAMMA, SHARPNESS], outputs=[self.cmap])
            wp.launch(ck.contact_error_kernel, dim=(B, self.N), device=d,
                      inputs=[self.cmap, self.target, self.S, self.loss, weights["contact_error"]],
                      outputs=[out["contact_error"]])
        if weights["penetration"] > 0:
            wp.launch(ck.hand_object_penetration_kernel, dim=(B, h.collision_count), device=d,
                      inputs=[self.col, self.col_c, self.col_cn, opt.penetration_margin,
                              weights["penetration"] / h.collision_count],
                      outputs=[out["penetration"]])
            wp.launch(ck.object_hand_penetration_kernel, dim=(B, self.pen_points.shape[0]), device=d,
                      inputs=[self.link_rot, self.link_pos, self.pen_points, *shapes, opt.penetration_margin,
                              weights["penetration"] / self.pen_points.shape[0]], outputs=[out["penetration"]])
        if weights["joint_limit"] > 0 and h.dof > 0:
            wp.launch(energies.joint_limit_barrier_kernel, dim=(B, h.dof), device=d,
                      inputs=[self.pose, self.dof_lower, self.dof_upper, opt.joint_margin_fraction,
                              weights["joint_limit"]], outputs=[out["joint_limit"]])
        if weights["self_collision"] > 0 and self.pair_mask is not None:
            wp.launch(energies.self_collision_barrier_kernel, dim=(B, h.collision_count), device=d,
                      inputs=[self.col, h.collision_link, self.link_rot, self.link_pos, self.pair_mask, *shapes,
                              h.spec.self_threshold, weights["self_collision"]], outputs=[out["self_collision"]])

    def weights(self) -> dict:
        o = self.opt
        return {"contact_error": o.weight_contact, "penetration": o.weight_penetration,
                "joint_limit": o.weight_joint_limit, "self_collision": o.weight_self_collision}

    def _step_body(self):
        tape = wp.Tape()
        self.energy.zero_()
        with tape:
            self.kinematics()
        self.queries()
        with tape:
            self.energies({t: self.energy for t in FIT_TERMS}, self.weights())
        tape.backward(grads={self.energy: self.ones})
        o = self.opt
        wp.launch(optim.increment_kernel, dim=1, inputs=[self.counter], device=self.device, record_tape=False)
        wp.launch(optim.adam_step_kernel, dim=(self.B, self.hand.pose_size), device=self.device,
                  inputs=[self.pose.grad, self.lr, self.lower, self.upper, self.active, self.counter, o.beta1,
                          o.beta2, o.adam_eps, o.grad_clip, o.lr_decay], outputs=[self.pose, self.m, self.v])
        wp.launch(optim.orthonormalize_r6_kernel, dim=self.B, inputs=[self.pose], device=self.device)
        tape.zero()

    def step(self):
        if not wp.get_device(self.device).is_cuda:
            self._step_body()
            return
        if self.graph is None:
            with wp.ScopedCapture(device=self.device) as cap:
                self._step_body()
            self.graph = cap.graph
        wp.capture_launch(self.graph)

    def term_values(self) -> dict:
        """Unweighted value of every term at the current poses, numpy float64 [B] each, plus the maps [B, N]."""
        self.kinematics()
        self.queries()
        out = {t: wp.zeros(self.B, dtype=float, device=self.device) for t in FIT_TERMS}
        w = {t: 1.0 for t in FIT_TERMS}
        if self.pair_mask is None:
            w["self_collision"] = 0.0
        self.energies(out, w)
        return {t: a.numpy().astype(np.float64) for t, a in out.items()}, self.cmap.numpy().astype(np.float64)


def _check_target(target_map, N: int) -> np.ndarray:
    t = np.asarray(target_map, dtype=np.float64)
    if t.ndim == 1:
        t = t[None]
    if t.ndim != 2 or t.shape[1] != N:
        raise OptionsError(f"target_map has shape {tuple(np.shape(target_map))}; expected [K, {N}] or [{N}] (one value "
                           f"per object point; pass points= / normals= for maps on other points)")
    if not np.all(np.isfinite(t)):
        raise OptionsError(f"target_map row {int(np.argwhere(~np.all(np.isfinite(t), axis=1))[0, 0])} has NaN or "
                           f"infinite values")
    return t


def fit_contact_map(hand: HandModel, obj: ObjectModel, target_map, num_starts: int | None = None,
                    steps: int | None = None, seed: int = 0, options: FitOptions | None = None, points=None,
                    normals=None, start_poses: np.ndarray | None = None, return_all: bool = False,
                    progress: bool = False) -> Grasps:
    """Fit `hand` to each target contact map [K, N] (or [N]) on `obj` (GenDexGrasp). Returns K Grasps, grasp k the
    lowest-final-energy start of map k (target order, not sorted), or all K x num_starts when return_all.

    points / normals: the object points [N, 3] the maps are defined on (default: obj's surface samples).
    start_poses: [K x S, 9 + dof] starts instead of random_starts (target-major). Grasps.terms: contact_error,
    penetration, joint_limit, self_collision (unweighted), contact_mae (mean |C - C_target|),
    self_penetration_mm; penetration_mm / contact_count / valid from planner.final_check on the full mesh.
    """
    from ..planner import _check_devices, final_check, is_valid, pregrasp_poses, search_object, self_collision_mask, \
        squeeze_poses

    opt = options or FitOptions()
    if not isinstance(opt, FitOptions):
        raise OptionsError(f"options must be a FitOptions, got {type(opt).__name__}")
    S = int(opt.num_starts if num_starts is None else num_starts)
    steps = int(opt.steps if steps is None else steps)
    if S < 1 or steps < 0:
        raise OptionsError(f"num_starts must be >= 1 and steps >= 0, got {S} and {steps}")
    _check_devices(hand, obj)
    t0 = time.perf_counter()
    pts, nrm = object_points(obj, points, normals)
    target = _check_target(target_map, pts.shape[0])
    K = len(target)
    rng = np.random.default_rng(seed)
    if start_poses is None:
        pose0 = random_starts(hand, obj, K * S, rng, opt, pts.numpy())
    else:
        from ..kinematics import check_pose

        pose0 = check_pose(hand, start_poses, "start_poses")
        if len(pose0) != K * S:
            raise OptionsError(f"start_poses has {len(pose0)} rows; need K x num_starts = {K} x {S}")
    mask = self_collision_mask(hand) if opt.weight_self_collision > 0 else None
    batch = _FitBatch(hand, search_object(obj), pts, nrm, target, pose0, S, opt, mask)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=steps, desc="fitting", unit="step", leave=False)
    for _ in range(steps):
        batch.step()
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    pose = batch.pose.numpy().astype(np.float64)
    terms, cmap = batch.term_values()
    w = batch.weights()
    total = sum(w[t] * terms[t] for t in FIT_TERMS if w[t] > 0)
    terms["contact_mae"] = np.mean(np.abs(cmap - np.repeat(target, S, axis=0)), axis=1)
    target_index = np.repeat(np.arange(K), S)
    if not return_all:
        e = np.where(np.isfinite(total), total, np.inf).reshape(K, S)
        pick = np.arange(K) * S + np.argmin(e, axis=1)
        pose, total, target_index = pose[pick], total[pick], target_index[pick]
        terms = {k: v[pick] for k, v in terms.items()}
    popt = PlanOptions(contact_distance=opt.contact_distance, max_penetration_mm=max(opt.max_penetration_mm, 1e-9),
                       min_contact_links=int(opt.min_contact_links))
    chk = final_check(hand, obj, pose, popt)
    terms["self_penetration_mm"] = chk["self_penetration_mm"]
    terms["opposition"] = chk["opposition"]
    valid = is_valid(chk, popt)  # the planner's rule, so fitted and planned grasps are judged alike
    seconds = time.perf_counter() - t0
    meta = {"method": "gendex_fit", "object": obj.name, "object_source": obj.source, "seed": int(seed),
            "num_targets": int(K), "num_starts": S, "steps": steps, "options": opt.to_dict(),
            "target_index": target_index.tolist(), "device": hand.device, "seconds": seconds}
    return Grasps(hand.name, tuple(hand.dof_names), pose, total, terms, chk["penetration_mm"], chk["contact_count"],
                  valid, pregrasp_poses(hand, pose, popt), squeeze_poses(hand, pose, popt), meta)
