"""DiPGrasp seeds: FPS points on the object, palm at an offset along the normal, approach against it, random
roll, hand open; seeds whose open hand already penetrates the object are pushed out or dropped."""

from __future__ import annotations

import numpy as np

from .hand_geometry import link_fk_numpy
from .rotations import axis_angle_to_matrix, matrix_to_r6, rotation_between
from .sampling import farthest_point_sampling

__all__ = ["seed_poses", "palm_in_root", "spread_joints", "seed_spread_of"]

# a joint counts as a spread joint (abduction, Barrett's finger spread, thumb rotation) when closing the hand moves
# it by at most this share of its range: the search's closing barely changes it, so only the seed can vary it
SPREAD_CLOSING_SHARE = 0.3


def palm_in_root(hand, q: np.ndarray):
    """Palm link frame (R [3, 3], t [3]) relative to the root link at joints q."""
    R, t = link_fk_numpy(hand.description, hand.dof_names, q)
    return R[hand.palm_link], t[hand.palm_link]


def spread_joints(hand) -> np.ndarray:
    """Boolean mask [dof] of the joints that closing the hand (open_q -> closed_q) moves by at most
    SPREAD_CLOSING_SHARE of their range."""
    span = np.maximum(hand.dof_upper - hand.dof_lower, 1e-9)
    return np.abs(hand.closed_q - hand.open_q) <= SPREAD_CLOSING_SHARE * span


def seed_spread_of(hand, opt) -> float:
    """PlanOptions.seed_spread, or the hand spec's seed_spread where the option is None."""
    return float(hand.spec.seed_spread if opt.seed_spread is None else opt.seed_spread)


def seed_poses(hand, points: np.ndarray, normals: np.ndarray, count: int, rng: np.random.Generator,
               tilt_deg: float = 10.0, offset_scale: float = 1.0, start: int = 0, preshape: float = 0.0,
               spread: float = 0.0) -> np.ndarray:
    """`count` open-hand grasp vectors [count, 9 + dof] facing FPS points of the object's surface samples.

    The palm origin sits `offset` (uniform in spec.palm_offset, times offset_scale) out along the normal of the
    chosen point, the palm approach axis points back along -normal (tilted by up to tilt_deg at random),
    with a random roll about it. preshape > 0: each joint starts a random fraction in [0, preshape) of the way from
    open toward closed (drawn after everything else, so preshape 0 keeps the random stream of before).
    spread > 0: each spread joint (spread_joints) starts uniform in [open - spread (open - lower), open + spread
    (upper - open)], so 1 covers its whole range (drawn last; spread 0 keeps the stream).
    """
    n_pts = len(points)
    order = farthest_point_sampling(points, min(count, n_pts), start=start)
    if count > n_pts:  # more seeds than samples: cycle through the FPS order with fresh rolls and offsets
        order = np.resize(order, count)
    p, n = points[order], normals[order]
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    lo, hi = hand.spec.palm_offset
    offset = rng.uniform(lo, hi, size=count) * offset_scale
    approach_world = -n
    if tilt_deg > 0:  # tilt about a random axis orthogonal to the normal
        axis = np.cross(n, rng.normal(size=(count, 3)))
        axis /= np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-12)
        tilt = axis_angle_to_matrix(axis, np.deg2rad(tilt_deg) * rng.uniform(0, 1, size=count))
        approach_world = np.einsum("bij,bj->bi", tilt, approach_world)
    R_align = rotation_between(np.broadcast_to(hand.approach_axis, (count, 3)), approach_world)
    R_roll = axis_angle_to_matrix(approach_world, rng.uniform(0, 2 * np.pi, size=count))
    R_palm = R_roll @ R_align
    palm_pos = p + n * offset[:, None]
    R_pr, t_pr = palm_in_root(hand, hand.open_q)
    R_root = R_palm @ R_pr.T
    t_root = palm_pos - np.einsum("bij,j->bi", R_root, t_pr)
    q = np.broadcast_to(hand.open_q, (count, hand.dof))
    if preshape > 0:
        q = q + preshape * rng.uniform(0, 1, size=(count, hand.dof)) * (hand.closed_q - hand.open_q)
    if spread > 0:
        lo = hand.open_q - spread * (hand.open_q - hand.dof_lower)
        hi = hand.open_q + spread * (hand.dof_upper - hand.open_q)
        q = np.where(spread_joints(hand), rng.uniform(lo, hi, size=(count, hand.dof)), q)
    return np.concatenate([t_root, matrix_to_r6(R_root), q], axis=1)
