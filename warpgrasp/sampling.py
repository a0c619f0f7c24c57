"""Surface sampling: area-weighted samples on a triangle mesh, then farthest point sampling (FPS)."""

import numpy as np

__all__ = ["farthest_point_sampling", "sample_surface", "sample_surface_fps"]


def farthest_point_sampling(points: np.ndarray, count: int, start: int = 0) -> np.ndarray:
    """Indices [min(count, N)] of points [N, 3] chosen greedily, each the farthest from those chosen so far."""
    points = np.asarray(points, dtype=np.float64)
    n = len(points)
    count = min(int(count), n)
    if count <= 0:
        return np.zeros(0, dtype=np.int64)
    chosen = np.empty(count, dtype=np.int64)
    chosen[0] = start % n
    dist = np.sum((points - points[chosen[0]]) ** 2, axis=1)
    for i in range(1, count):
        chosen[i] = int(np.argmax(dist))
        dist = np.minimum(dist, np.sum((points - points[chosen[i]]) ** 2, axis=1))
    return chosen


def sample_surface(vertices: np.ndarray, faces: np.ndarray, count: int, rng: np.random.Generator):
    """Area-weighted uniform samples on a triangle mesh: (points [count, 3], face normals [count, 3], face ids)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    tri = v[f]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = 0.5 * np.linalg.norm(cross, axis=1)
    total = area.sum()
    if total <= 0:
        raise ValueError("cannot sample a mesh with zero surface area")
    face_ids = rng.choice(len(f), size=count, p=area / total)
    r1 = np.sqrt(rng.random(count))[:, None]
    r2 = rng.random(count)[:, None]
    t = tri[face_ids]
    pts = (1 - r1) * t[:, 0] + r1 * (1 - r2) * t[:, 1] + r1 * r2 * t[:, 2]
    normals = cross[face_ids] / np.maximum(2 * area[face_ids], 1e-30)[:, None]
    return pts, normals, face_ids


def sample_surface_fps(vertices, faces, count: int, rng: np.random.Generator, oversample: int = 16,
                       keep=None):
    """`count` well-spread surface points and normals: area-weighted oversampling, optional filter, then FPS.

    keep: optional callable(points [M,3], normals [M,3]) -> bool [M] that drops samples (e.g. those hidden
    inside other shapes).
    """
    pts, nrm, _ = sample_surface(vertices, faces, max(count * oversample, 256), rng)
    if keep is not None:
        mask = keep(pts, nrm)
        if mask.sum() >= count:
            pts, nrm = pts[mask], nrm[mask]
    idx = farthest_point_sampling(pts, count)
    return pts[idx], nrm[idx]
