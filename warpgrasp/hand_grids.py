"""Signed-distance grids of a hand's mesh shapes (issue 17, "mesh hands"): the object -> hand and self-collision
barriers and GenDexGrasp's penetration term read them instead of the meshes' BVHs during the search.

Per mesh shape, one dense grid over the mesh's bounding box (shape frame) grown by MESH_GRID_BAND, spacing
MESH_GRID_SPACING (coarser for big meshes, so that no grid exceeds MESH_GRID_MAX_NODES). Each node holds the signed
distance and outward normal of the nearest surface point (kernels/hand_shapes.py mesh_grid_kernel, the same
winding-number query the exact path makes); a query reads d and n by trilinear interpolation and takes p - d n as the
closest point. Points outside a grid, and every final-check depth, still query the mesh; there a closed mesh's grid
only skips the points it proves outside (kernels/hand_shapes.py grid_proves_outside), so the depths stay exact.

A grid is built once per mesh and settings and cached on disk beside the object fields
(`<cache_dir>/hand-grid-<sha256 of vertices, faces, origin, spacing, node counts>.npy`, cache_dir = $WARPGRASP_FIELD_CACHE,
else ~/.cache/warpgrasp/fields; written atomically, a file that does not load is rebuilt): a mesh hand such as the
Panda's loads in 0.7 s instead of 17 s on one CPU core. On CPU the build runs in slabs over every core.
"""

from __future__ import annotations

import hashlib
import os

import numpy as np
import warp as wp

from .devices import cpu_workers
from .io import atomic_write
from .kernels import hand_shapes
from .kernels.hand_shapes import mesh_grid_kernel
from .object_field import field_cache_dir

__all__ = ["mesh_shape_grids", "shape_meshes", "no_grids", "grid_key", "MESH_GRID_SPACING", "MESH_GRID_BAND", "MESH_GRID_MAX_NODES",
           "HAND_GRID_FORMAT"]

MESH_GRID_SPACING = 0.0015  # m. measured (tests/test_energies.py): distance within 0.5 mm of the mesh's in the band
MESH_GRID_BAND = 0.015  # m past the mesh's box: more than the barriers' reach (hand spec thresholds <= 1 cm)
MESH_GRID_MAX_NODES = 262_144  # per shape (4 MB); bigger meshes get a coarser spacing
HAND_GRID_FORMAT = 1  # bump when the node layout or the build changes: old cache files are then never read


def no_grids(count: int, device) -> dict:
    """The HandShapes grid fields for `count` shapes without grids (every query goes to the mesh)."""
    return dict(shape_grid_start=wp.array(np.full(count, -1, np.int32), dtype=int, device=device),
                shape_grid_dims=wp.zeros(count, dtype=wp.vec3i, device=device),
                shape_grid_origin=wp.zeros(count, dtype=wp.vec3, device=device),
                shape_grid_inv_h=wp.zeros(count, dtype=float, device=device),
                shape_grid_proof=wp.zeros(count, dtype=int, device=device),
                grid_values=wp.zeros(1, dtype=wp.vec4, device=device))


def shape_meshes(shapes, device) -> list:
    """A wp.Mesh (winding numbers on) per mesh shape of shapes (HandDescription shapes), None for primitives."""
    return [wp.Mesh(points=wp.array(s.vertices.astype(np.float32), dtype=wp.vec3, device=device),
                    indices=wp.array(s.faces.astype(np.int32).ravel(), dtype=int, device=device),
                    support_winding_number=True) if s.kind == "mesh" else None for s in shapes]


def mesh_shape_grids(shapes, meshes, device, spacing: float = MESH_GRID_SPACING, band: float = MESH_GRID_BAND,
                     max_nodes: int = MESH_GRID_MAX_NODES, cache: bool = True, cache_dir: str | None = None,
                     threads: int = 0) -> dict:
    """HandShapes grid fields for shapes (HandDescription shapes, in HandShapes order) with their wp.Mesh (None for
    primitives; shape_meshes). cache: read / write the disk cache (module docstring; cache_dir overrides its folder). threads: CPU
    threads of a build (0: one per core; the grid does not depend on it)."""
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
        lo, h, n, reach = _grid_layout(shape.vertices, spacing, band, max_nodes)
        key = grid_key(shape, lo, h, n)
        path = os.path.join(field_cache_dir(cache_dir), f"hand-grid-{key}.npy") if cache else ""
        values = _load(path, int(np.prod(n)))
        if values is None:
            values = _build(mesh, lo, h, n, reach, device, threads)
            if path:
                try:
                    atomic_write(path, lambda tmp: np.save(tmp, values))
                except OSError:  # a read-only cache folder: the grid still works, it is just not kept
                    pass
        parts.append(values)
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


def _grid_layout(vertices, spacing, band, max_nodes):
    """(origin float32 [3] m, spacing h m, node counts int64 [3], query reach m) of a mesh's grid: its box grown by
    band, spacing `spacing` or coarser so that the grid has at most max_nodes nodes."""
    lo = vertices.min(axis=0) - band
    ext = vertices.max(axis=0) + band - lo
    h = max(spacing, float(np.prod(ext) / max_nodes) ** (1.0 / 3.0))
    n = np.maximum(np.ceil(ext / h).astype(np.int64) + 1, 2)
    while np.prod(n) > max_nodes:  # rounding up can overshoot the cap
        h *= 1.05
        n = np.maximum(np.ceil(ext / h).astype(np.int64) + 1, 2)
    return lo.astype(np.float32), float(h), n, float(np.linalg.norm(ext)) + 1.0  # every node finds the surface


def grid_key(shape, origin, h: float, n) -> str:
    """sha256 (hex) of a mesh shape's float32 vertices and faces, the grid's float32 origin, spacing and node counts,
    and the format."""
    k = hashlib.sha256()
    k.update(f"warpgrasp-hand-grid-{HAND_GRID_FORMAT}|{h:.9g}|{int(n[0])},{int(n[1])},{int(n[2])}|".encode())
    k.update(np.ascontiguousarray(origin, dtype=np.float32).tobytes())
    k.update(np.ascontiguousarray(shape.vertices, dtype=np.float32).tobytes())
    k.update(np.ascontiguousarray(shape.faces, dtype=np.int64).tobytes())
    return k.hexdigest()


def _load(path: str, nodes: int):
    """A cached grid's values (float32 [nodes, 4]), or None where there is none or it does not load."""
    if not path or not os.path.isfile(path):
        return None
    try:
        values = np.load(path)
    except Exception:  # a damaged or foreign file: rebuild it
        return None
    ok = values.dtype == np.float32 and values.shape == (nodes, 4) and np.isfinite(values).all()
    return values if ok else None


def _build(mesh, lo, h, n, reach, device, threads):
    """The grid's values (float32 [nodes, 4]) from the mesh's BVH; on CPU in slabs of nodes over `threads` threads
    (Warp releases the GIL in a launch; every node is computed from its own index, so slabs give one launch's
    values)."""
    nodes = int(np.prod(n))
    values = wp.zeros(nodes, dtype=wp.vec4, device=device)
    workers = cpu_workers(device, threads)
    edges = np.linspace(0, nodes, workers + 1).astype(int)

    def fill(a, b):
        wp.launch(mesh_grid_kernel, dim=b - a, device=device,
                  inputs=[mesh.id, wp.vec3(*lo), h, int(n[1]), int(n[2]), reach, int(a)], outputs=[values[a:b]],
                  record_tape=False)

    if workers == 1:
        fill(0, nodes)
    else:
        from concurrent.futures import ThreadPoolExecutor

        wp.load_module(hand_shapes, device=device)  # Warp does not lock a module's first load
        with ThreadPoolExecutor(max_workers=workers) as pool:
            for f in [pool.submit(fill, int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if b > a]:
                f.result()
    return values.numpy()


def _closed(shape) -> bool:
    """Whether a mesh shape is watertight (vertices merged first: mesh files often repeat them per face)."""
    import trimesh

    return bool(trimesh.Trimesh(shape.vertices, shape.faces, process=True).is_watertight)
