"""Object fields for the search: a signed-distance + normal field of an object on two dense grids (kernels.field),
built in Warp from the object's BVH once and cached on disk by mesh hash.

    field = object_field(obj)                       # ObjectFieldData; field.struct goes to the kernels
    field = object_field(obj, spacing=0.001)        # finer grid (8x the memory of 2x finer)

The search reads it instead of BVH closest-point queries when PlanOptions.object_field is on; the final check
always queries the full mesh. Cache: `<cache_dir>/<sha256 of vertices, faces, sign rule, grid sizes>.npz`,
cache_dir = the argument, else $WARPGRASP_FIELD_CACHE, else ~/.cache/warpgrasp/fields; written atomically (a
reader never sees half a file; two writers of the same field write the same bytes). A file that does not load
is rebuilt. A field over MAX_FIELD_MB is refused (FieldTooLargeError): the search and the fit then query the
BVH instead, with a warning (an object of 0.45 m or more at the default spacing, or a mesh in millimetres).
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass

import numpy as np
import warp as wp

from .devices import cpu_workers
from .errors import FieldTooLargeError, ObjectError
from .io import atomic_write
from .kernels import field as field_kernels
from .types import ObjectModel

__all__ = ["ObjectFieldData", "object_field", "field_cache_dir", "field_key", "FIELD_FORMAT", "MAX_FIELD_MB",
           "field_or_none"]

FIELD_FORMAT = 1  # bump when the grid layout or the build changes: old cache files are then never read
MAX_FIELD_MB = 512.0  # both grids, float32 vec4 per node: a 0.1 m YCB object takes ~20 MB at 1.5 mm
# Build every node against the BVH out to this distance (m): far nodes of the coarse grid still find the surface.
_BUILD_REACH = 10.0


@dataclass
class ObjectFieldData:
    """An object's field on one device. struct: kernels.field.ObjectField (the arrays below, for launches).

    fine / coarse: vec4 [nx, ny, nz] device arrays of (signed distance m, outward normal); *_origin float64 [3] m
    (node (0, 0, 0)); *_spacing m. key: the cache key (hash); path: the cache file ('' when not cached);
    built: True when built in this process (False: loaded from the cache); build_seconds.
    """

    struct: object
    fine: wp.array
    coarse: wp.array
    fine_origin: np.ndarray
    fine_spacing: float
    coarse_origin: np.ndarray
    coarse_spacing: float
    key: str
    path: str
    built: bool
    build_seconds: float

    @property
    def nbytes(self) -> int:
        """Device memory of both grids, bytes."""
        return int(16 * (np.prod(self.fine.shape) + np.prod(self.coarse.shape)))


def field_cache_dir(cache_dir: str | None = None) -> str:
    """Where fields are cached: cache_dir, else $WARPGRASP_FIELD_CACHE, else ~/.cache/warpgrasp/fields."""
    return os.fspath(cache_dir or os.environ.get("WARPGRASP_FIELD_CACHE")
                     or os.path.join(os.path.expanduser("~"), ".cache", "warpgrasp", "fields"))


def _grid(lo, hi, margin, spacing):
    origin = np.asarray(lo, dtype=np.float64) - margin
    shape = np.ceil((np.asarray(hi, dtype=np.float64) + margin - origin) / spacing).astype(int) + 1
    return origin, tuple(int(max(2, s)) for s in shape)


def field_key(obj: ObjectModel, spacing: float, band: float, coarse_spacing: float, reach: float) -> str:
    """sha256 (hex) of the object's mesh (float32 vertices, faces), its sign rule and the grid parameters."""
    h = hashlib.sha256()
    h.update(f"warpgrasp-field-{FIELD_FORMAT}|{obj.sign_method}|{spacing:.9g}|{band:.9g}|{coarse_spacing:.9g}|"
             f"{reach:.9g}|".encode())
    h.update(np.ascontiguousarray(obj.vertices, dtype=np.float32).tobytes())
    h.update(np.ascontiguousarray(obj.faces, dtype=np.int64).tobytes())
    return h.hexdigest()


_memory: dict = {}  # (id(obj), key) -> (obj, ObjectFieldData): the latest few objects of this process


def _build(obj, fine_origin, fine_spacing, fine, coarse, coarse_origin, coarse_spacing, threads):
    """Both grids from obj's BVH; on CPU in slabs of x rows over `threads` threads (Warp releases the GIL in a
    launch; every node is computed from its own index, so the slabs give the same values as one launch)."""
    jobs = [(fine_origin, fine_spacing, fine), (coarse_origin, coarse_spacing, coarse)]
    n = cpu_workers(obj.device, threads)
    if n == 1:
        for origin, h, grid in jobs:
            field_kernels.build_grid(obj.mesh.id, obj.sign_method, origin, h, _BUILD_REACH, grid)
        return
    from concurrent.futures import ThreadPoolExecutor

    wp.load_module(field_kernels, device=obj.device)  # Warp does not lock a module's first load
    slabs = []
    for origin, h, grid in jobs:
        edges = np.linspace(0, grid.shape[0], n + 1).astype(int)
        slabs += [(origin, h, grid[a:b], int(a)) for a, b in zip(edges[:-1], edges[1:]) if b > a]
    with ThreadPoolExecutor(max_workers=n) as pool:
        for f in [pool.submit(field_kernels.build_grid, obj.mesh.id, obj.sign_method, origin, h, _BUILD_REACH, view,
                              first) for origin, h, view, first in slabs]:
            f.result()


def field_or_none(obj: ObjectModel, **grid) -> ObjectFieldData | None:
    """object_field(obj, **grid), or None with a warning where the field would be too large: callers then query
    the BVH (slower, the same energies to the field's accuracy)."""
    import warnings

    try:
        return object_field(obj, **grid)
    except FieldTooLargeError as e:
        warnings.warn(f"{e}; the search queries the mesh's BVH instead", stacklevel=3)
        return None


def object_field(obj: ObjectModel, spacing: float = 0.0015, band: float = 0.025, coarse_spacing: float = 0.005,
                 reach: float = 0.1, cache: bool = True, cache_dir: str | None = None,
                 threads: int = 0) -> ObjectFieldData:
    """The field of obj (built from its own BVH, so pass the full mesh, not a decimated search copy).

    spacing: fine grid spacing (m) over the bounding box grown by band (m); coarse_spacing over the box grown by
    reach (m; the search's match_max_distance). cache: read / write the disk cache (module docstring).
    threads: CPU threads of the build (0: one per core; the field does not depend on it).
    """
    for name, value in (("spacing", spacing), ("band", band), ("coarse_spacing", coarse_spacing), ("reach", reach)):
        if not (np.isfinite(value) and value > 0):
            raise ObjectError(f"object_field: {name} must be a positive number of metres, got {value!r}")
    key = field_key(obj, spacing, band, coarse_spacing, reach)
    hit = _memory.get((id(obj), key))
    if hit is not None and hit[0] is obj:
        return hit[1]
    fo, fshape = _grid(obj.bbox_min, obj.bbox_max, band, spacing)
    co, cshape = _grid(obj.bbox_min, obj.bbox_max, reach, coarse_spacing)
    mb = 16 * (np.prod(fshape, dtype=np.float64) + np.prod(cshape, dtype=np.float64)) / 2**20
    if mb > MAX_FIELD_MB:
        size = " x ".join(f"{v:.3g}" for v in np.asarray(obj.bbox_max) - np.asarray(obj.bbox_min))
        raise FieldTooLargeError(f"object '{obj.name}' is {size} m across: its distance field at {1e3 * spacing:g} mm "
                                 f"would take {mb:,.0f} MB (limit {MAX_FIELD_MB:g} MB; a mesh in millimetres needs "
                                 f"scale=0.001)")
    path = os.path.join(field_cache_dir(cache_dir), f"{key}.npz") if cache else ""
    fine = coarse = None
    built, seconds = False, 0.0
    if path and os.path.isfile(path):
        try:
            with np.load(path) as f:
                fine, coarse = f["fine"], f["coarse"]
            if fine.shape != (*fshape, 4) or coarse.shape != (*cshape, 4):
                fine = coarse = None
        except Exception:  # a damaged or foreign file: rebuild it
            fine = coarse = None
    d = obj.device
    if fine is None:
        import time

        t = time.perf_counter()
        fine_wp = wp.zeros(fshape, dtype=wp.vec4, device=d)
        coarse_wp = wp.zeros(cshape, dtype=wp.vec4, device=d)
        _build(obj, fo, spacing, fine_wp, coarse_wp, co, coarse_spacing, threads)
        fine, coarse = fine_wp.numpy(), coarse_wp.numpy()
        seconds, built = time.perf_counter() - t, True
        if path:
            def write(tmp):
                with open(tmp, "wb") as fh:
                    np.savez(fh, fine=fine, coarse=coarse)

            try:
                atomic_write(path, write)
            except OSError:  # a read-only cache folder: the field still works, it is just not kept
                path = ""
    else:
        fine_wp = wp.array(fine, dtype=wp.vec4, device=d)
        coarse_wp = wp.array(coarse, dtype=wp.vec4, device=d)
    s = field_kernels.ObjectField()
    s.fine, s.fine_origin, s.fine_inv_h = fine_wp, wp.vec3(*fo.astype(np.float32)), float(1.0 / spacing)
    s.coarse, s.coarse_origin, s.coarse_inv_h = coarse_wp, wp.vec3(*co.astype(np.float32)), float(1.0 / coarse_spacing)
    data = ObjectFieldData(s, fine_wp, coarse_wp, fo, float(spacing), co, float(coarse_spacing), key, path, built,
                           seconds)
    if len(_memory) >= 4:
        _memory.pop(next(iter(_memory)))
    _memory[(id(obj), key)] = (obj, data)
    return data
