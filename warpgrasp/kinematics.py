"""Batched forward kinematics on the device: link frames and world-space hand samples for B grasps.

Gradients: run inside a `wp.Tape` with `pose.requires_grad=True`; tape.backward fills pose.grad [B, D].
"""

from __future__ import annotations

import numpy as np
import warp as wp

from .errors import GraspFileError
from .kernels.kinematics import SAMPLE_SETS, launch_forward_kinematics, launch_transform_samples
from .types import HandModel

__all__ = ["check_pose", "to_pose_array", "forward_kinematics", "transform_samples", "hand_samples"]


def check_pose(hand: HandModel, pose: np.ndarray, what: str = "pose") -> np.ndarray:
    """Validate a [B, 9 + dof] pose array (or the poses of a Grasps of this hand); returns it as float64."""
    if hasattr(pose, "dof_names") and hasattr(pose, "pose"):  # a Grasps
        if len(pose.dof_names) and tuple(pose.dof_names) != tuple(hand.dof_names):
            raise GraspFileError(f"{what}: the grasps are for hand '{pose.hand_name}' (joints differ from "
                                 f"'{hand.name}')")
        pose = pose.pose
    pose = np.asarray(pose, dtype=np.float64)
    if pose.ndim == 1:
        pose = pose[None]
    if pose.ndim != 2 or pose.shape[1] != hand.pose_size:
        raise GraspFileError(
            f"{what} has shape {tuple(pose.shape)} but hand '{hand.name}' needs [B, {hand.pose_size}] "
            f"(3 translation + 6 rotation + {hand.dof} joints); is it a grasp of another hand?")
    if not np.all(np.isfinite(pose)):
        bad = int(np.argwhere(~np.all(np.isfinite(pose), axis=1))[0, 0])
        raise GraspFileError(f"{what} row {bad} contains NaN or infinite values")
    r6 = pose[:, 3:9]
    a1, a2 = r6[:, :3], r6[:, 3:]
    n1 = np.linalg.norm(a1, axis=1)
    cr = np.linalg.norm(np.cross(a1, a2), axis=1)
    degenerate = (n1 < 1e-9) | (cr < 1e-9 * np.maximum(n1 * np.linalg.norm(a2, axis=1), 1e-30))
    if np.any(degenerate):
        bad = int(np.flatnonzero(degenerate)[0])
        raise GraspFileError(f"{what} row {bad}: the rotation part (columns 3..8) is degenerate (zero or parallel vectors)")
    return pose


def to_pose_array(hand: HandModel, pose, requires_grad: bool = False) -> wp.array:
    """A [B, D] float32 Warp array on the hand's device (validated when given as numpy)."""
    if isinstance(pose, wp.array):
        if pose.ndim != 2 or pose.shape[1] != hand.pose_size:
            raise GraspFileError(f"pose array has shape {pose.shape}; hand '{hand.name}' needs [B, {hand.pose_size}]")
        return pose
    pose = check_pose(hand, pose)
    return wp.array(pose.astype(np.float32), dtype=float, device=hand.device, requires_grad=requires_grad)


def forward_kinematics(hand: HandModel, pose: wp.array, link_rot: wp.array | None = None,
                       link_pos: wp.array | None = None):
    """Link frames of B grasps: (link_rot mat33 [B, L], link_pos vec3 [B, L]) in the object frame.
    pose: a Warp array [B, 9 + dof], or numpy (checked and copied to the hand's device)."""
    if not isinstance(pose, wp.array):
        pose = to_pose_array(hand, pose)
    B = pose.shape[0]
    rg = pose.requires_grad
    if link_rot is None:
        link_rot = wp.zeros((B, hand.link_count), dtype=wp.mat33, device=hand.device, requires_grad=rg)
        link_pos = wp.zeros((B, hand.link_count), dtype=wp.vec3, device=hand.device, requires_grad=rg)
    launch_forward_kinematics(hand, pose, link_rot, link_pos)
    return link_rot, link_pos


def transform_samples(hand: HandModel, link_rot, link_pos, which: str = "surface", points=None, normals=None):
    """World-space (object-frame) samples of B grasps: (points vec3 [B, P], normals vec3 [B, P])."""
    if which not in SAMPLE_SETS:
        raise ValueError(f"which must be 'surface', 'collision' or 'check', got {which!r}")
    link = getattr(hand, SAMPLE_SETS[which][0])
    B, P = link_rot.shape[0], link.shape[0]
    if points is None:
        rg = link_rot.requires_grad
        points = wp.zeros((B, P), dtype=wp.vec3, device=hand.device, requires_grad=rg)
        normals = wp.zeros((B, P), dtype=wp.vec3, device=hand.device, requires_grad=rg)
    launch_transform_samples(hand, which, link_rot, link_pos, points, normals)
    return points, normals


def hand_samples(hand: HandModel, pose, which: str = "surface"):
    """Convenience: numpy (points [B, P, 3], normals [B, P, 3]) of the hand samples at the given poses."""
    pose = to_pose_array(hand, pose)
    link_rot, link_pos = forward_kinematics(hand, pose)
    pts, nrm = transform_samples(hand, link_rot, link_pos, which)
    return pts.numpy(), nrm.numpy()
