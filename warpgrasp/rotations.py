"""Rotation helpers (numpy) for the 6D rotation parameterisation used in every grasp vector.

A wrist rotation R (3x3) is stored as r6 = [R[:, 0], R[:, 1]] (its first two columns, 6 numbers), the continuous
representation of Zhou et al. (CVPR 2019) also used by DexGraspNet. It is turned back into a rotation by
Gram-Schmidt: b1 = a1/|a1|, b2 = normalise(a2 - (b1.a2) b1), b3 = b1 x b2, R = [b1 b2 b3]. Any r6 whose two
parts are not parallel gives a valid rotation, so optimisers can step r6 freely.
"""

import numpy as np

__all__ = ["matrix_to_r6", "r6_to_matrix", "random_rotations", "axis_angle_to_matrix", "rotation_between"]


def matrix_to_r6(R: np.ndarray) -> np.ndarray:
    """R: [..., 3, 3] -> r6: [..., 6] (column 0 then column 1)."""
    R = np.asarray(R, dtype=np.float64)
    return np.concatenate([R[..., :, 0], R[..., :, 1]], axis=-1)


def r6_to_matrix(r6: np.ndarray) -> np.ndarray:
    """r6: [..., 6] -> R: [..., 3, 3] by Gram-Schmidt (same formula as kernels.kinematics.rotation_from_r6)."""
    r6 = np.asarray(r6, dtype=np.float64)
    a1, a2 = r6[..., 0:3], r6[..., 3:6]
    b1 = a1 / np.linalg.norm(a1, axis=-1, keepdims=True)
    a2 = a2 - np.sum(b1 * a2, axis=-1, keepdims=True) * b1
    b2 = a2 / np.linalg.norm(a2, axis=-1, keepdims=True)
    b3 = np.cross(b1, b2)
    return np.stack([b1, b2, b3], axis=-1)


def random_rotations(count: int, rng: np.random.Generator) -> np.ndarray:
    """Uniformly random rotations [count, 3, 3] (from normalised Gaussian quaternions)."""
    q = rng.normal(size=(count, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def axis_angle_to_matrix(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues: axis [..., 3] (unit), angle [...] -> [..., 3, 3]."""
    axis = np.asarray(axis, dtype=np.float64)
    angle = np.asarray(angle, dtype=np.float64)[..., None, None]
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    zero = np.zeros_like(x)
    K = np.stack([np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1), np.stack([-y, x, zero], -1)], -2)
    eye = np.broadcast_to(np.eye(3), K.shape)
    return eye + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotations [..., 3, 3] turning unit vectors a [..., 3] onto b [..., 3]."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    a, b = np.broadcast_arrays(a, b)
    axis = np.cross(a, b)
    s = np.linalg.norm(axis, axis=-1)
    c = np.sum(a * b, axis=-1)
    # antiparallel vectors: any axis orthogonal to a
    ortho = np.cross(a, np.where(np.abs(a[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]))
    axis = np.where((s < 1e-9)[..., None], ortho, axis)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    return axis_angle_to_matrix(axis, np.arctan2(s, c))
