"""GenDexGrasp contact maps of posed hands on object points (kernels/contact_map.py has the formula).

    cmap = contact_map(hand, obj, pose)                    # numpy [B, N], N = obj.surface_count by default
    out = contact_map_device(hand, pose_wp, pts, nrm)      # wp.array [B, N]; records on an active wp.Tape

C(o) = 1 - 2 (sigmoid(10 sqrt(D(o))) - 0.5), D(o) = min_h |h - o| exp(2 (1 - cos)); hand points h are the
hand's surface samples (contact links) in the object frame. Values in (0, 1], 1 = touching.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from .errors import ObjectError, OptionsError
from .option_base import is_number
from .kernels import contact_map as ck
from .kinematics import forward_kinematics, to_pose_array, transform_samples
from .types import HandModel, ObjectModel

__all__ = ["contact_map", "contact_map_device", "contact_map_from_points", "contact_map_reference",
           "object_points", "point_groups", "GAMMA", "SHARPNESS"]

GAMMA = 2.0  # GenDexGrasp: exp(2 (1 - cos))
SHARPNESS = 10.0  # GenDexGrasp: sigmoid(10 sqrt(D)), D in metres


def point_groups(count: int, labels=None, device=None) -> wp.array:
    """Group starts int [G + 1] of `count` hand points for the grouped arg-min (kernels.contact_map.group_starts):
    runs of equal `labels` [count] (e.g. the samples' links; None: one run), cut into pieces of at most
    kernels.contact_map.GROUP_SIZE consecutive points. A hand's surface samples have theirs:
    HandModel.surface_groups."""
    labels = np.zeros(count, dtype=np.int64) if labels is None else np.asarray(labels).reshape(-1)
    if len(labels) != count:
        raise OptionsError(f"labels has {len(labels)} entries for {count} points")
    return wp.array(ck.group_starts(labels), dtype=int, device=device)


def object_points(obj: ObjectModel, points=None, normals=None):
    """(points vec3 [N], normals vec3 [N]) on the object's device: the object's surface samples by default, or
    the given [N, 3] arrays (normals required, made unit)."""
    if points is None:
        if normals is not None:
            raise OptionsError("normals given without points; pass both or neither")
        return obj.surface_points, obj.surface_normals
    if isinstance(points, wp.array) and isinstance(normals, wp.array):
        return points, normals
    if normals is None:
        raise OptionsError("points given without normals: the contact map needs the outward normal of every point")
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    n = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    if len(p) != len(n) or len(p) == 0:
        raise ObjectError(f"points [{len(p)}, 3] and normals [{len(n)}, 3] must be non-empty and the same length")
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(n))):
        raise ObjectError("points or normals contain NaN or infinite values")
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    if np.any(ln < 1e-9):
        raise ObjectError(f"normal {int(np.argmin(ln))} is zero")
    d = obj.device
    return (wp.array(p.astype(np.float32), dtype=wp.vec3, device=d),
            wp.array((n / ln).astype(np.float32), dtype=wp.vec3, device=d))


def contact_map_from_points(hand_points: wp.array, points: wp.array, normals: wp.array, out: wp.array | None = None,
                            index: wp.array | None = None, gamma: float = GAMMA, sharpness: float = SHARPNESS,
                            groups: wp.array | None = None):
    """Contact maps [B, N] of world hand points hand_points vec3 [B, P] on points / normals vec3 [N].

    The arg-min is computed off the tape into `index` (int [B, N]); the map itself is recorded on an active
    wp.Tape, so tape.backward fills hand_points.grad. Pass `out` / `index` to reuse buffers. groups: the points'
    point_groups (default: runs of kernels.contact_map.GROUP_SIZE consecutive points); the result does not depend on it.
    """
    B, N = hand_points.shape[0], points.shape[0]
    d = hand_points.device
    if out is None:
        out = wp.zeros((B, N), dtype=float, device=d, requires_grad=hand_points.requires_grad)
    if index is None:
        index = wp.zeros((B, N), dtype=int, device=d)
    if groups is None:
        groups = point_groups(hand_points.shape[1], device=d)
    ck.contact_argmin(hand_points, points, normals, gamma, index, groups)
    ck.contact_values(hand_points, points, normals, index, gamma, sharpness, out)
    return out


def contact_map_device(hand: HandModel, pose: wp.array, points: wp.array, normals: wp.array,
                       out: wp.array | None = None, gamma: float = GAMMA, sharpness: float = SHARPNESS):
    """Contact maps wp.array [B, N] of grasp vectors pose float [B, D] (device array): FK, surface samples, map.
    Inside a wp.Tape with pose.requires_grad, tape.backward gives pose.grad (wrist and joints)."""
    link_rot, link_pos = forward_kinematics(hand, pose)
    surf, _ = transform_samples(hand, link_rot, link_pos, "surface")
    return contact_map_from_points(surf, points, normals, out=out, gamma=gamma, sharpness=sharpness,
                                   groups=hand.surface_groups)


def contact_map(hand: HandModel, obj: ObjectModel, pose, points=None, normals=None, gamma: float = GAMMA,
                sharpness: float = SHARPNESS) -> np.ndarray:
    """Contact maps float64 [B, N] of grasp vectors pose [B, 9 + dof] (numpy or device array) on the object's
    surface samples (default) or on the given points [N, 3] with outward normals [N, 3]. pose may be a Grasps."""
    if hand.device != obj.device:
        raise OptionsError(f"hand is on '{hand.device}' but object on '{obj.device}'; load both on one device")
    for name, value, low in (("gamma", gamma, 0.0), ("sharpness", sharpness, 1e-12)):  # gamma 0: plain distance
        if not is_number(value) or not (np.isfinite(value) and value >= low):
            raise OptionsError(f"{name} must be a finite number {'>= 0' if low == 0 else '> 0'}, got {value!r}")
    pts, nrm = object_points(obj, points, normals)
    pose_wp = to_pose_array(hand, pose)
    if pose_wp.shape[0] == 0:
        return np.zeros((0, pts.shape[0]))
    return contact_map_device(hand, pose_wp, pts, nrm, gamma=gamma, sharpness=sharpness).numpy().astype(np.float64)


def contact_map_reference(hand_points: np.ndarray, points: np.ndarray, normals: np.ndarray, gamma: float = GAMMA,
                          sharpness: float = SHARPNESS) -> np.ndarray:
    """Brute-force float64 numpy reference: hand_points [B, P, 3] (or [P, 3]), points / normals [N, 3] ->
    [B, N] (for tests and for building contact-map data sets without Warp)."""
    h = np.asarray(hand_points, dtype=np.float64)
    if h.ndim == 2:
        h = h[None]
    o = np.asarray(points, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    v = h[:, None, :, :] - o[None, :, None, :]  # [B, N, P, 3]
    d = np.sqrt(np.sum(v * v, axis=-1) + 1e-16)
    cos = np.einsum("bnpk,nk->bnp", v, n) / d
    D = np.min(d * np.exp(gamma * (1.0 - cos)), axis=2)
    return 2.0 / (1.0 + np.exp(sharpness * np.sqrt(D + 1e-12)))
