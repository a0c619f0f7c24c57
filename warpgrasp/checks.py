"""The final check of grasps on the full object mesh, the validity rule, and the assembly of a `Grasps` batch.

Runs on FK-only buffers (no gradients). Thresholds come from the caller's options (a PlanOptions, or any
object with the fields named below): the planner, the fitter, the scene planner and the simulator all judge
grasps with the thresholds they were given.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from .devices import check_same_device
from .grasps import Grasps
from .kernels import checks as check_kernels
from .kinematics import check_pose, forward_kinematics, to_pose_array, transform_samples
from .pregrasp import pregrasp_poses, squeeze_poses
from .search import PLAN_TERMS, chunk_size, chunks, evaluate
from .types import HandModel, ObjectModel

__all__ = ["final_check", "measure", "is_valid", "opposition", "assemble_grasps", "empty_grasps"]


def final_check(hand: HandModel, obj: ObjectModel, pose: np.ndarray, options=None) -> dict:
    """Penetration (mm), self-penetration (mm) and links in contact of each grasp, on the full object mesh.

    Uses the hand's dense check samples (check_samples_per_link) and all object samples.
    Returns numpy arrays [B]: penetration_mm (deepest of hand-in-object and object-in-hand), self_penetration_mm,
    contact_count (links with a surface sample within options.contact_distance), opposition (-(smallest dot
    product of two links' contact normals): 1 for an antipodal pair, 0 with all contacts at right angles or on
    one side). options: PlanOptions (default PlanOptions()); contact_distance and memory_budget_mb are read.
    """
    from .options import PlanOptions

    check_same_device(hand, obj)
    return measure(hand, obj, check_pose(hand, pose), options or PlanOptions())


def measure(hand: HandModel, obj: ObjectModel, pose: np.ndarray, opt) -> dict:
    """final_check of poses that are already validated (float [B, D] of this hand): the planner's own seeds and
    results skip check_pose."""
    d = hand.device
    out = {"penetration_mm": [], "self_penetration_mm": [], "contact_count": [], "opposition": []}
    for a, b in chunks(len(pose), chunk_size(hand, opt)):
        B = b - a
        link_rot, link_pos = forward_kinematics(hand, to_pose_array(hand, pose[a:b]))
        dense, _ = transform_samples(hand, link_rot, link_pos, "check")
        surf, _ = transform_samples(hand, link_rot, link_pos, "surface")
        depth_h, depth_o, depth_s = (wp.zeros(B, dtype=float, device=d) for _ in range(3))
        check_kernels.penetration_depths(hand, obj, link_rot, link_pos, dense, obj.surface_points,
                                         float(2.0 * obj.extent), depth_h, depth_o, depth_s)
        touching = wp.zeros((B, hand.link_count), dtype=int, device=d)
        normal_sum = wp.zeros((B, hand.link_count), dtype=wp.vec3, device=d)
        check_kernels.links_in_contact(hand, obj, opt.contact_distance, surf, touching, normal_sum)
        out["opposition"].append(opposition(normal_sum.numpy()))
        out["penetration_mm"].append(1e3 * np.maximum(depth_h.numpy(), depth_o.numpy()))
        out["self_penetration_mm"].append(1e3 * depth_s.numpy())
        out["contact_count"].append(touching.numpy().sum(axis=1))
    if not out["opposition"]:
        return {k: np.zeros(0, dtype=np.float64 if k != "contact_count" else np.int64) for k in out}
    return {k: np.concatenate(v).astype(np.float64 if k != "contact_count" else np.int64) for k, v in out.items()}


def opposition(normal_sum: np.ndarray) -> np.ndarray:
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


def is_valid(check: dict, options) -> np.ndarray:
    """The validity rule on a final_check result: bool [B]. Penetration (max_penetration_mm) and
    self-penetration (max_self_penetration_mm) within limits, at least min_contact_links links touching, and two
    of them opposing each other (min_opposition)."""
    return ((check["penetration_mm"] <= options.max_penetration_mm)
            & (check["self_penetration_mm"] <= options.max_self_penetration_mm)
            & (check["contact_count"] >= options.min_contact_links)
            & (check["opposition"] >= options.min_opposition))


def empty_grasps(hand: HandModel, term_names=PLAN_TERMS) -> Grasps:
    """A Grasps batch of zero grasps of this hand."""
    return Grasps(hand.name, hand.dof_names, np.zeros((0, hand.pose_size)), np.zeros(0),
                  {t: np.zeros(0) for t in term_names}, np.zeros(0), np.zeros(0, dtype=np.int64),
                  np.zeros(0, dtype=bool))


def assemble_grasps(hand: HandModel, obj: ObjectModel, pose: np.ndarray, options) -> Grasps:
    """Grasps of poses [B, D]: DiPGrasp energies (options' weights, full mesh), the final check, `valid` by
    is_valid with options' thresholds, and the pregrasp / squeeze poses. In the given order (not sorted)."""
    if len(pose) == 0:
        return empty_grasps(hand)
    pose = check_pose(hand, pose)  # once: a search that diverged to NaN is reported here
    check_same_device(hand, obj)
    total, terms = evaluate(hand, obj, pose, options, PLAN_TERMS)
    chk = measure(hand, obj, pose, options)
    terms["self_penetration_mm"] = chk["self_penetration_mm"]
    terms["opposition"] = chk["opposition"]
    return Grasps(hand.name, hand.dof_names, pose, total, terms, chk["penetration_mm"], chk["contact_count"],
                  is_valid(chk, options), pregrasp_poses(hand, pose, options), squeeze_poses(hand, pose, options))
