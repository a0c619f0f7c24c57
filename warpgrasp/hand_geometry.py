"""Numpy geometry of a hand description: reference FK, shape tessellation, signed distances.

These run once per hand at load time (sampling) and serve as references for the Warp kernels in tests.
"""

from __future__ import annotations

import numpy as np

from .rotations import axis_angle_to_matrix

__all__ = ["link_fk_numpy", "shape_mesh", "shape_sdf_numpy", "shape_centres", "joint_values"]


def joint_values(desc, dof_names, q_dof: np.ndarray) -> dict:
    """Value of every non-fixed joint (mimic rules applied) from the independent joint vector."""
    q_dof = np.asarray(q_dof, dtype=np.float64)
    index = {n: i for i, n in enumerate(dof_names)}
    by_name = {j.name: j for j in desc.joints}
    out = {}
    for j in desc.joints:
        if j.kind == "fixed":
            continue
        scale, offset, leader = 1.0, 0.0, j.name
        while by_name[leader].mimic is not None:
            lname, m, o = by_name[leader].mimic
            scale, offset = scale * m, scale * o + offset  # q = m * q_l + o, composed down the chain
            leader = lname
        out[j.name] = scale * q_dof[..., index[leader]] + offset
    return out


def link_fk_numpy(desc, dof_names, q_dof, root_R=None, root_t=None):
    """Link frames (R [L, 3, 3], t [L, 3]) for one independent joint vector; the root at (root_R, root_t)."""
    values = joint_values(desc, dof_names, q_dof)
    L = len(desc.link_names)
    R = np.zeros((L, 3, 3))
    t = np.zeros((L, 3))
    R[0] = np.eye(3) if root_R is None else root_R
    t[0] = np.zeros(3) if root_t is None else root_t
    for j in desc.joints:
        M = np.eye(4)
        if j.kind in ("revolute", "continuous"):
            M[:3, :3] = axis_angle_to_matrix(j.axis, values[j.name])
        elif j.kind == "prismatic":
            M[:3, 3] = values[j.name] * j.axis
        P = np.eye(4)
        P[:3, :3], P[:3, 3] = R[j.parent], t[j.parent]
        X = P @ j.origin @ M @ j.post
        R[j.child], t[j.child] = X[:3, :3], X[:3, 3]
    return R, t


def shape_mesh(shape):
    """Triangle mesh (vertices [V, 3], faces [F, 3]) of a shape in its link frame."""
    import trimesh

    r, h = shape.size[0], shape.size[1]
    if shape.kind == "box":
        m = trimesh.creation.box(extents=2.0 * shape.size)
    elif shape.kind == "sphere":
        m = trimesh.creation.icosphere(subdivisions=2, radius=r)
    elif shape.kind == "cylinder":
        m = trimesh.creation.cylinder(radius=r, height=2.0 * h, sections=24)
    elif shape.kind == "capsule":
        m = trimesh.creation.capsule(height=2.0 * h, radius=r, count=[16, 8])
    else:
        v = shape.vertices @ shape.xform[:3, :3].T + shape.xform[:3, 3]
        return v, shape.faces
    v = np.asarray(m.vertices) @ shape.xform[:3, :3].T + shape.xform[:3, 3]
    return v, np.asarray(m.faces)


def shape_sdf_numpy(shape, points_link: np.ndarray) -> np.ndarray:
    """Signed distance (m, negative inside) of link-frame points [N, 3] to a primitive shape."""
    p = (np.asarray(points_link, dtype=np.float64) - shape.xform[:3, 3]) @ shape.xform[:3, :3]
    r, h = shape.size[0], shape.size[1]
    if shape.kind == "box":
        q = np.abs(p) - shape.size
        return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
    if shape.kind == "sphere":
        return np.linalg.norm(p, axis=1) - r
    if shape.kind == "capsule":
        z = np.clip(p[:, 2], -h, h)
        return np.linalg.norm(p - np.stack([np.zeros_like(z), np.zeros_like(z), z], 1), axis=1) - r
    if shape.kind == "cylinder":
        d = np.stack([np.linalg.norm(p[:, :2], axis=1) - r, np.abs(p[:, 2]) - h], 1)
        return np.minimum(d.max(axis=1), 0.0) + np.linalg.norm(np.maximum(d, 0.0), axis=1)
    import trimesh

    m = trimesh.Trimesh(shape.vertices, shape.faces, process=False)
    return -trimesh.proximity.signed_distance(m, p)  # trimesh: positive inside


def shape_centres(desc, R, t) -> dict:
    """Centre of each link's geometry (bbox centre of its shapes) in the root frame, for links with shapes."""
    out = {}
    for li in {s.link for s in desc.shapes}:
        verts = np.concatenate([shape_mesh(s)[0] for s in desc.shapes if s.link == li])
        c = 0.5 * (verts.min(0) + verts.max(0))
        out[li] = R[li] @ c + t[li]
    return out
