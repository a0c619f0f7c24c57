"""Poses derived from a grasp: the pre-grasp (for execution) and the squeeze target (for simulation)."""

from __future__ import annotations

import numpy as np

from .rotations import r6_to_matrix
from .seeds import palm_in_root

__all__ = ["pregrasp_poses", "squeeze_poses", "closing_joints"]


def closing_joints(hand) -> np.ndarray:
    """bool [dof]: the joints that close a finger (closed pose != open pose). The others (a Barrett's spread, an
    Allegro's abduction) keep the grasp's value in the squeeze and pregrasp poses and in the squeeze refinement:
    moving them toward the pose the spec gives swings whole fingers sideways through the object (measured: a Barrett
    spread at -2.75 rad swept 0.41 rad by a 15% squeeze pushed the object 16 cm away)."""
    return np.abs(np.asarray(hand.closed_q, np.float64) - np.asarray(hand.open_q, np.float64)) > 1e-9


def squeeze_poses(hand, pose: np.ndarray, options) -> np.ndarray:
    """The closing joints (closing_joints) moved options.squeeze_fraction of the way toward the closed pose (the
    closing target in simulation); the other joints stay."""
    out = np.array(pose, dtype=np.float64)
    out[:, 9:] += options.squeeze_fraction * (hand.closed_q - out[:, 9:]) * closing_joints(hand)
    return out


def pregrasp_poses(hand, pose: np.ndarray, options) -> np.ndarray:
    """The closing joints options.pregrasp_open_fraction of the way back to the open pose and the wrist backed off
    options.pregrasp_backoff (m) along the approach axis (for execution)."""
    out = np.array(pose, dtype=np.float64)
    out[:, 9:] += options.pregrasp_open_fraction * (hand.open_q - out[:, 9:]) * closing_joints(hand)
    R = r6_to_matrix(pose[:, 3:9])
    R_pr, _ = palm_in_root(hand, hand.open_q)
    approach_world = np.einsum("bij,j->bi", R, R_pr @ hand.approach_axis)
    out[:, :3] -= options.pregrasp_backoff * approach_world
    return out
