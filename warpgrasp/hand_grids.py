"""Signed-distance grids of a hand's mesh shapes (issue 17, "mesh hands"): the object -> hand and self-collision
barriers and GenDexGrasp's penetration term read them instead of the meshes' BVHs during the search.

Per mesh shape, one dense grid over the mesh's bounding box (shape frame) grown by MESH_GRID_BAND, spacing
MESH_GRID_SPACING (coarser for big meshes, so that no grid exceeds MESH_GRID_MAX_NODES). Each node holds the signed
distance and outward normal of the nearest surface point (kernels/hand_shapes.py mesh_grid_kernel, the same
winding-number query the exact path makes); a query reads d and n by trilinear interpolation and takes p - d n as the
closest point. Points outside a grid, and every final-check depth, still query the mesh; there a closed mesh's grid
only skips the points it proves outside (kernels/hand_shapes.py grid_proves_outside), so the depths stay exact.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from .kernels.hand_shapes import mesh_grid_kernel

__all__ = ["mesh_shape_grids", "no_grids", "MESH_GRID_SPACING", "MESH_GRID_BAND", "MESH_GRID_MAX_NODES"]

MESH_GRID_SPACING = 0.0015  # m. measured (tests/test_energies.py): distance within 0.5 mm of the mesh's in the band
MESH_GRID_BAND = 0.015  # m past the mesh's box: more than the barriers' reach (hand spec thresholds <= 1 cm)
MESH_GRID_MAX_NODES = 262_144  # per shape (4 MB); bigger meshes get a coarser spacing


def no_grids(count: int, device) -> dict:
    """The HandShapes grid fields for `count` shapes without grids (every query goes to the mesh)."""
    return dict(shape_grid_start=wp.array(np.full(count, -1, np.int32), dtype=int, device=device),
                shape_grid_dims=wp.zeros(count, dtype=wp.vec3i, device=device),
                shape_grid_origin=wp.zeros(count, dtype=wp.vec3, device=device),
                shape_grid_inv_h=wp.zeros(count, dtype=float, device=device),
                shape_grid_proof=wp.zeros(count, dtype=int, device=device),
                grid_values=wp.zeros(1, dtype=wp.vec4, device=device))


def mesh_shape_grids(shapes, meshes, device, spacing: float = MESH_GRID_SPACING, band: float = MESH_GRID_BAND,
                     max_nodes: int = MESH_GRID_MAX_NODES) -> dict:
    """HandShapes grid fields for shapes (HandDescription shapes, in HandShapes order) with their wp.Mesh (None for
    primitives)."""
    count = len(shapes)
    start = np.full(count, -1, np.int32)
    dims = np.zeros((count, 3), np.int32)
    origin = np.zeros((count, 3), np.float32)
    inv_h = np.zeros(count, np.float32)
    proof = np.zeros(count, np.int32)
    parts, offset = [], 0
    for s, (shape, mesh) in enumerate(zip(shapes, meshes)):
        if mesh is None:
            continue
        lo = shape.vertices.min(axis=0) - band
        ext = shape.vertices.max(axis=0) + band - lo
        h = max(spacing, float(np.prod(ext) / max_nodes) ** (1.0 / 3.0))
        n = np.maximum(np.ceil(ext / h).astype(np.int64) + 1, 2)
        while np.prod(n) > max_nodes:  # rounding up can overshoot the cap
            h *= 1.05
            n = np.maximum(np.ceil(ext / h).astype(np.int64) + 1, 2)
        values = wp.zeros(int(np.prod(n)), dtype=wp.vec4, device=device)
        reach = float(np.linalg.norm(ext)) + 1.0  # every node finds the surface
        wp.launch(mesh_grid_kernel, dim=len(values), device=device,
                  inputs=[mesh.id, wp.vec3(*lo.astype(np.float32)), float(h), int(n[1]), int(n[2]), reach],
                  outputs=[values])
        parts.append(values.numpy())
        start[s], dims[s], origin[s], inv_h[s] = offset, n, lo, 1.0 / h
        proof[s] = int(_closed(shape))
        offset += len(values)
    if not parts:
        return no_grids(count, device)
    return dict(shape_grid_start=wp.array(start, dtype=int, device=device),
                shape_grid_dims=wp.array(dims, dtype=wp.vec3i, device=device),
                shape_grid_origin=wp.array(origin, dtype=wp.vec3, device=device),
                shape_grid_inv_h=wp.array(inv_h, dtype=float, device=device),
                shape_grid_proof=wp.array(proof, dtype=int, device=device),
                grid_values=wp.array(np.concatenate(parts), dtype=wp.vec4, device=device))


def _closed(shape) -> bool:
    """Whether a mesh shape is watertight (vertices merged first: mesh files often repeat them per face)."""
    import trimesh

    return bool(trimesh.Trimesh(shape.vertices, shape.faces, process=True).is_watertight)
