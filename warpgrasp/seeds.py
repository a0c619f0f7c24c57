"""DiPGrasp seeds: FPS points on the object, palm at an offset along the normal, approach against it, random
roll, hand open; seeds whose open hand already penetrates the object are pushed out or dropped."""

from __future__ import annotations

import numpy as np

from .hand_geometry import link_fk_numpy
from .rotations import axis_angle_to_matrix, matrix_to_r6, rotation_between
from .sampling import farthest_point_sampling

__all__ = ["seed_poses", "palm_in_root", "spread_joints", "seed_options", "closing_axis", "narrow_axes"]

# a joint counts as a spread joint (abduction, Barrett's finger spread, thumb rotation) when closing the hand moves
# it by at most this share of its range: the search's closing barely changes it, so only the seed can vary it
SPREAD_CLOSING_SHARE = 0.3
# a narrow side needs its in-plane spread (std) below this share of the wide one; rounder outlines keep random rolls
NARROW_RATIO = 0.8
NARROW_ROLL_NOISE_DEG = 10.0  # std of the roll noise about the aligned roll


def palm_in_root(hand, q: np.ndarray):
    """Palm link frame (R [3, 3], t [3]) relative to the root link at joints q."""
    R, t = link_fk_numpy(hand.description, hand.dof_names, q)
    return R[hand.palm_link], t[hand.palm_link]


def spread_joints(hand) -> np.ndarray:
    """Boolean mask [dof] of the joints that closing the hand (open_q -> closed_q) moves by at most
    SPREAD_CLOSING_SHARE of their range."""
    span = np.maximum(hand.dof_upper - hand.dof_lower, 1e-9)
    return np.abs(hand.closed_q - hand.open_q) <= SPREAD_CLOSING_SHARE * span


def closing_axis(hand):
    """Unit vector [3] in the palm frame along which the hand closes across an object, or None.

    Halfway between the open and the closed pose (where fingers hold a mid-sized object; closed, the tips meet),
    the opposing finger is the one whose tip (the mean surface sample of its most distal sampled link) lies
    farthest from the centroid of the other fingers' tips; the axis runs from that tip to the centroid, with its
    component along the approach axis removed. None for fewer than two fingers or an axis shorter than 1 mm
    (nothing opposes across the palm)."""
    link, local, _ = hand.numpy_samples("surface")
    R, t = link_fk_numpy(hand.description, hand.dof_names, 0.5 * (hand.open_q + hand.closed_q))
    Rp, tp = R[hand.palm_link], t[hand.palm_link]
    pts = np.einsum("pji,pj->pi", Rp[None], np.einsum("pij,pj->pi", R[link], local) + t[link] - tp)
    depth = np.zeros(hand.link_count, dtype=int)  # links between each link and the root
    for i in range(hand.link_count):
        j = hand.link_parent[i]
        while j >= 0:
            depth[i], j = depth[i] + 1, hand.link_parent[j]
    finger = np.asarray(hand.link_finger)[link]
    tips = []
    for f in range(hand.finger_count):
        on = finger == f
        if on.any():
            last = link[on][np.argmax(depth[link[on]])]
            tips.append(pts[link == last].mean(axis=0))
    if len(tips) < 2:
        return None
    tips = np.asarray(tips)
    others = [(tips.sum(axis=0) - tip) / (len(tips) - 1) for tip in tips]
    k = int(np.argmax([np.linalg.norm(tip - o) for tip, o in zip(tips, others)]))
    a = np.asarray(hand.approach_axis, dtype=np.float64)
    axis = others[k] - tips[k]
    axis = axis - (axis @ a) * a
    norm = np.linalg.norm(axis)
    return None if norm < 1e-3 else axis / norm


def narrow_axes(points: np.ndarray, approach: np.ndarray):
    """Per approach direction [B, 3] (unit): the object's narrowest direction orthogonal to it [B, 3] (the minor
    axis of the surface samples' covariance projected on the plane orthogonal to the approach) and whether the
    outline is narrow at all [B] (minor std < NARROW_RATIO x major std)."""
    C = np.cov(np.asarray(points, dtype=np.float64).T)
    ref = np.where(np.abs(approach[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    u = np.cross(approach, ref)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(approach, u)
    uu, vv, uv = (np.einsum("bi,ij,bj->b", x, C, y) for x, y in ((u, u), (v, v), (u, v)))
    angle = 0.5 * np.arctan2(2 * uv, uu - vv)  # major axis of the 2x2 covariance, from u
    mean, half = 0.5 * (uu + vv), np.sqrt(0.25 * (uu - vv) ** 2 + uv ** 2)
    major_var, minor_var = mean + half, np.maximum(mean - half, 0.0)
    minor = -np.sin(angle)[:, None] * u + np.cos(angle)[:, None] * v
    return minor, np.sqrt(minor_var) < NARROW_RATIO * np.sqrt(np.maximum(major_var, 1e-18))


def seed_options(hand, opt) -> dict:
    """seed_poses' keyword arguments from PlanOptions: tilt, pre-shape, spread and narrow roll (the hand spec's
    seed_spread / seed_narrow_roll where the PlanOptions field is None)."""
    spread = hand.spec.seed_spread if opt.seed_spread is None else opt.seed_spread
    narrow = hand.spec.seed_narrow_roll if opt.seed_narrow_roll is None else opt.seed_narrow_roll
    return dict(tilt_deg=opt.seed_tilt_deg, preshape=opt.seed_preshape, spread=float(spread),
                narrow_roll=float(narrow))


def seed_poses(hand, points: np.ndarray, normals: np.ndarray, count: int, rng: np.random.Generator,
               tilt_deg: float = 10.0, offset_scale: float = 1.0, start: int = 0, preshape: float = 0.0,
               spread: float = 0.0, narrow_roll: float = 0.0) -> np.ndarray:
    """`count` open-hand grasp vectors [count, 9 + dof] facing FPS points of the object's surface samples.

    The palm origin sits `offset` (uniform in spec.palm_offset, times offset_scale) out along the normal of the
    chosen point, the palm approach axis points back along -normal (tilted by up to tilt_deg at random),
    with a random roll about it. preshape > 0: each joint starts a random fraction in [0, preshape) of the way from
    open toward closed (drawn after everything else, so preshape 0 keeps the random stream of before).
    spread > 0: each spread joint (spread_joints) starts uniform in [open - spread (open - lower), open + spread
    (upper - open)], so 1 covers its whole range (drawn after preshape; spread 0 keeps the stream).
    narrow_roll > 0: that share of the seeds, where the object's outline across the approach is narrow
    (narrow_axes), rolls the hand's closing axis (closing_axis) onto the narrow direction, either way round, with
    NARROW_ROLL_NOISE_DEG of noise (drawn last; 0 keeps the stream and the random rolls).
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
    roll = rng.uniform(0, 2 * np.pi, size=count)
    q = np.broadcast_to(hand.open_q, (count, hand.dof))
    if preshape > 0:
        q = q + preshape * rng.uniform(0, 1, size=(count, hand.dof)) * (hand.closed_q - hand.open_q)
    if spread > 0:
        spread_lo = hand.open_q - spread * (hand.open_q - hand.dof_lower)
        spread_hi = hand.open_q + spread * (hand.dof_upper - hand.open_q)
        q = np.where(spread_joints(hand), rng.uniform(spread_lo, spread_hi, size=(count, hand.dof)), q)
    if narrow_roll > 0:
        roll = _narrow_rolls(hand, points, approach_world, R_align, roll, narrow_roll, rng)
    R_palm = axis_angle_to_matrix(approach_world, roll) @ R_align
    palm_pos = p + n * offset[:, None]
    R_pr, t_pr = palm_in_root(hand, hand.open_q)
    R_root = R_palm @ R_pr.T
    t_root = palm_pos - np.einsum("bij,j->bi", R_root, t_pr)
    return np.concatenate([t_root, matrix_to_r6(R_root), q], axis=1)


def _narrow_rolls(hand, points, approach, R_align, roll, share, rng):
    """Rolls about the approach axes that put the closing axis across the narrow side (seed_poses' narrow_roll)."""
    count = len(roll)
    pick, flip = rng.uniform(size=count) < share, rng.integers(0, 2, size=count)
    noise = np.deg2rad(NARROW_ROLL_NOISE_DEG) * rng.normal(size=count)
    axis = closing_axis(hand)
    if axis is None:
        return roll
    minor, narrow = narrow_axes(points, approach)
    c = np.einsum("bij,j->bi", R_align, axis)  # the closing axis at roll 0, orthogonal to the approach
    aligned = np.arctan2(np.einsum("bi,bi->b", np.cross(c, minor), approach), np.einsum("bi,bi->b", c, minor))
    return np.where(pick & narrow, aligned + np.pi * flip + noise, roll)
