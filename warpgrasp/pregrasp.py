"""Poses derived from a grasp: the pre-grasp (for execution) and the squeeze target (for simulation)."""

from __future__ import annotations

import numpy as np

from .rotations import r6_to_matrix
from .seeds import palm_in_root

__all__ = ["pregrasp_poses", "squeeze_poses"]


def squeeze_poses(hand, pose: np.ndarray, options) -> np.ndarray:
    """Joints moved options.squeeze_fraction of the way toward the closed pose (the closing target in simulation)."""
    out = pose.copy()
    out[:, 9:] += options.squeeze_fraction * (hand.closed_q - out[:, 9:])
    return out


def pregrasp_poses(hand, pose: np.ndarray, options) -> np.ndarray:
    """Fingers options.pregrasp_open_fraction of the way back to the open pose and the wrist backed off
    options.pregrasp_backoff (m) along the approach axis (for execution)."""
    out = pose.copy()
    out[:, 9:] += options.pregrasp_open_fraction * (hand.open_q - out[:, 9:])
    R = r6_to_matrix(pose[:, 3:9])
    R_pr, _ = palm_in_root(hand, hand.open_q)
    approach_world = np.einsum("bij,j->bi", R, R_pr @ hand.approach_axis)
    out[:, :3] -= options.pregrasp_backoff * approach_world
    return out
