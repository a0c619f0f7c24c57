"""Numpy (float64) reference implementations of the energy kernels in kernels/energies.py, kernels/barriers.py
and kernels/matching.py. No Warp, no torch: used by tests and by benchmarks that compare against plain numpy.

Shapes follow the kernels: B grasps, P / Q hand samples, N object samples, S shapes, L links, K contacts.
Every energy returns float64 [B], already multiplied by `weight`.
"""

from __future__ import annotations

import numpy as np

from .hand_geometry import link_fk_numpy
from .rotations import r6_to_matrix

__all__ = [
    "BARRIER_KNEE", "FORCE_CLOSURE_EPS", "barrier", "barrier_grad",
    "link_frames", "world_samples", "hand_shape_arrays", "object_closest", "match_points", "select_contacts",
    "point_to_plane_energy", "normal_alignment_energy", "force_closure_energy", "hand_object_barrier",
    "object_hand_barrier", "self_collision_barrier", "joint_limit_barrier",
]

BARRIER_KNEE = 0.1  # d0 = BARRIER_KNEE * d_hat, as kernels.barriers
FORCE_CLOSURE_EPS = 1.0e-10  # as kernels.energies
SHAPE_BOX, SHAPE_SPHERE, SHAPE_CAPSULE, SHAPE_CYLINDER, SHAPE_MESH = range(5)


# --------------------------------------------------------------------------------------------------- barrier


def _knee(d_hat):
    d0 = BARRIER_KNEE * d_hat
    lk = np.log(BARRIER_KNEE)
    r0 = d0 - d_hat
    return d0, -r0 * r0 * lk, -2.0 * r0 * lk - r0 * r0 / d0, -2.0 * lk - 4.0 * r0 / d0 + r0 * r0 / (d0 * d0)


def barrier(d, d_hat):
    """Extended IPC barrier (see kernels.barriers.barrier), elementwise; d_hat scalar or broadcastable."""
    d = np.asarray(d, dtype=np.float64)
    d_hat = np.broadcast_to(np.asarray(d_hat, dtype=np.float64), d.shape)
    d0, b0, b1, b2 = _knee(d_hat)
    e = d - d0
    quad = b0 + b1 * e + 0.5 * b2 * e * e
    with np.errstate(divide="ignore", invalid="ignore"):
        log = -(d - d_hat) ** 2 * np.log(d / d_hat)
    return np.where(d >= d_hat, 0.0, np.where(d > d0, log, quad))


def barrier_grad(d, d_hat):
    """db/dd of `barrier`, elementwise."""
    d = np.asarray(d, dtype=np.float64)
    d_hat = np.broadcast_to(np.asarray(d_hat, dtype=np.float64), d.shape)
    d0, _, b1, b2 = _knee(d_hat)
    with np.errstate(divide="ignore", invalid="ignore"):
        log = -2.0 * (d - d_hat) * np.log(d / d_hat) - (d - d_hat) ** 2 / d
    return np.where(d >= d_hat, 0.0, np.where(d > d0, log, b1 + b2 * (d - d0)))


# ------------------------------------------------------------------------------------------ hand kinematics


def link_frames(hand, pose):
    """Link frames of B grasps in float64: (R [B, L, 3, 3], t [B, L, 3]), same layout as forward_kinematics."""
    pose = np.atleast_2d(np.asarray(pose, dtype=np.float64))
    out_R, out_t = [], []
    for row in pose:
        R, t = link_fk_numpy(hand.description, hand.dof_names, row[9:], r6_to_matrix(row[3:9]), row[0:3])
        out_R.append(R)
        out_t.append(t)
    return np.stack(out_R), np.stack(out_t)


def world_samples(hand, R, t, which: str = "surface"):
    """World (object-frame) hand samples from link frames: (points [B, P, 3], normals [B, P, 3])."""
    link, local, nlocal = hand.numpy_samples(which)
    Rl = R[:, link]  # [B, P, 3, 3]
    pts = np.einsum("bpij,pj->bpi", Rl, local.astype(np.float64)) + t[:, link]
    nrm = np.einsum("bpij,pj->bpi", Rl, nlocal.astype(np.float64))
    return pts, nrm


def hand_shape_arrays(hand) -> dict:
    """The hand's shape_* fields as numpy, plus 'meshes': per shape (vertices [V, 3] shape frame, faces) or None."""
    meshes = [(s.vertices, s.faces) if s.kind == "mesh" else None for s in hand.description.shapes]
    return dict(link=hand.shape_link.numpy(), type=hand.shape_type.numpy(),
                rot=hand.shape_rot.numpy().astype(np.float64), pos=hand.shape_pos.numpy().astype(np.float64),
                size=hand.shape_size.numpy().astype(np.float64),
                bound=hand.shape_bound_radius.numpy().astype(np.float64), meshes=meshes)


def _shape_sdf(kind, size, mesh, p):
    """Signed distance of shape-frame points p [M, 3] to one shape (same formulas as kernels.geometry)."""
    r, h = size[0], size[1]
    if kind == SHAPE_BOX:
        q = np.abs(p) - size
        return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
    if kind == SHAPE_SPHERE:
        return np.linalg.norm(p, axis=1) - r
    if kind == SHAPE_CAPSULE:
        z = np.clip(p[:, 2], -h, h)
        return np.linalg.norm(p - np.stack([0 * z, 0 * z, z], 1), axis=1) - r
    if kind == SHAPE_CYLINDER:
        dx = np.linalg.norm(p[:, :2], axis=1) - r
        dz = np.abs(p[:, 2]) - h
        return np.minimum(np.maximum(dx, dz), 0.0) + np.hypot(np.maximum(dx, 0.0), np.maximum(dz, 0.0))
    import trimesh

    m = trimesh.Trimesh(mesh[0], mesh[1], process=False)
    c, dist, _ = trimesh.proximity.closest_point(m, p)
    return np.where(m.contains(p), -dist, dist)


def _posed_shape_barrier(x, R, t, shapes, s, d_hat):
    """barrier of world points x [M, 3] against shape s posed by its link frame (R, t); the bound-sphere cull
    only skips points whose barrier is 0 anyway, so it is not repeated here."""
    p = ((x - t) @ R - shapes["pos"][s]) @ shapes["rot"][s]
    d = _shape_sdf(shapes["type"][s], shapes["size"][s], shapes["meshes"][s], p)
    return barrier(d, d_hat)


# ---------------------------------------------------------------------------------------------- matching


def object_closest(vertices, faces, points):
    """Closest object points, outward normals and signed distances of points [M, 3] on a watertight mesh."""
    import trimesh

    m = trimesh.Trimesh(vertices, faces, process=False)
    points = np.asarray(points, dtype=np.float64)
    c, dist, _ = trimesh.proximity.closest_point(m, points)
    sign = np.where(m.contains(points), -1.0, 1.0)
    n = (points - c) / np.maximum(dist, 1e-30)[:, None] * sign[:, None]
    return c, n, dist * sign


def match_points(vertices, faces, points):
    """match_points_kernel for points [B, P, 3]: (closest [B, P, 3], normal [B, P, 3], dist [B, P])."""
    B, P = points.shape[:2]
    c, n, d = object_closest(vertices, faces, points.reshape(-1, 3))
    return c.reshape(B, P, 3), n.reshape(B, P, 3), d.reshape(B, P)


def select_contacts(points, dist, K: int = 4, fraction: float = 0.2):
    """select_contacts_kernel: indices [B, K] by FPS among the max(K, ceil(fraction P)) points of least |d|."""
    points = np.asarray(points)
    a = np.abs(np.asarray(dist))
    B, P = a.shape
    m = min(max(int(np.ceil(np.float32(fraction) * np.float32(P))), K), P)
    out = np.zeros((B, K), dtype=np.int64)
    for b in range(B):
        thresh = np.partition(a[b], m - 1)[m - 1]
        cand = a[b] <= thresh
        out[b, 0] = int(np.argmin(a[b]))
        for k in range(1, K):
            d2 = np.min(np.sum((points[b][:, None] - points[b][out[b, :k]][None]) ** 2, axis=-1), axis=1)
            d2 = np.where(cand, d2, -np.inf)
            out[b, k] = int(np.argmax(d2))
    return out


# -------------------------------------------------------------------------------------------------- energies


def point_to_plane_energy(points, closest, object_normal, weight=1.0):
    r = np.sum((points - closest) * object_normal, axis=-1)
    return weight * np.sum(r * r, axis=1)


def normal_alignment_energy(normals, object_normal, weight=1.0):
    c = np.sum(normals * object_normal, axis=-1) + 1.0
    matched = np.sum(object_normal * object_normal, axis=-1) > 0.0
    return weight * np.sum(np.where(matched, c * c, 0.0), axis=1)


def force_closure_wrench(points, object_normal, contact_idx, com):
    """[B, 6]: force sum_k n_k, then torque sum_k (x_k - com) x n_k."""
    b = np.arange(points.shape[0])[:, None]
    x = points[b, contact_idx]
    n = object_normal[b, contact_idx]
    return np.concatenate([n.sum(1), np.cross(x - np.asarray(com), n).sum(1)], axis=1)


def force_closure_energy(points, object_normal, contact_idx, com, weight=1.0):
    w = force_closure_wrench(points, object_normal, contact_idx, com)
    return weight * np.sqrt(np.sum(w * w, axis=1) + FORCE_CLOSURE_EPS)


def hand_object_barrier(points, closest, object_normal, d_hat, weight=1.0):
    d = np.sum((points - closest) * object_normal, axis=-1)
    matched = np.sum(object_normal * object_normal, axis=-1) > 0.0
    return weight * np.sum(np.where(matched, barrier(d, d_hat), 0.0), axis=1)


def object_hand_barrier(R, t, object_points, shapes, d_hat, weight=1.0):
    """R [B, L, 3, 3], t [B, L, 3] link frames; object_points [N, 3]; shapes from hand_shape_arrays."""
    out = np.zeros(R.shape[0])
    for b in range(R.shape[0]):
        for s, link in enumerate(shapes["link"]):
            out[b] += _posed_shape_barrier(object_points, R[b, link], t[b, link], shapes, s, d_hat).sum()
    return weight * out


def self_collision_barrier(points, point_link, R, t, pair_mask, shapes, d_hat, weight=1.0):
    """points [B, Q, 3] with point_link [Q]; pair_mask [L, L] (1 = check points of row link vs shapes of column)."""
    out = np.zeros(R.shape[0])
    for b in range(R.shape[0]):
        for s, link in enumerate(shapes["link"]):
            sel = np.asarray(pair_mask)[point_link, link] != 0
            if np.any(sel):
                out[b] += _posed_shape_barrier(points[b, sel], R[b, link], t[b, link], shapes, s, d_hat).sum()
    return weight * out


def joint_limit_barrier(pose, lower, upper, margin_fraction=0.2, weight=1.0):
    pose = np.atleast_2d(np.asarray(pose, dtype=np.float64))
    lower = np.asarray(lower, dtype=np.float64)
    upper = np.asarray(upper, dtype=np.float64)
    ok = np.isfinite(lower) & np.isfinite(upper) & (upper > lower)
    q = pose[:, 9:][:, ok]
    lo, hi = lower[ok], upper[ok]
    m = margin_fraction * (hi - lo)
    return weight * np.sum(barrier(q - lo, m) + barrier(hi - q, m), axis=1)
