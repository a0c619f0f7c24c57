"""Object fields: a signed distance and outward normal of the object sampled on two dense grids, read by trilinear
interpolation in place of BVH closest-point queries during the search (issue 17, "object fields").

Two grids, one struct (`ObjectField`):
    fine    spacing h_f over the object's bounding box grown by the band (default 1.5 mm, 25 mm): every hand point
            the collision barrier can reach, and the contact energies' near matches
    coarse  spacing h_c over the box grown by the matching reach (default 5 mm, 0.1 m): the far pull of the
            surface matching, where a few mm of error only changes which way a distant finger is drawn

Each node stores vec4(d, n): the signed distance (m, negative inside) and the outward unit normal of the nearest
surface point, both from the object's BVH (the same `object_closest` the BVH path uses). A query x gives
d(x) and n(x) by trilinear interpolation (n re-normalised); the closest point is x - d n. Storing n instead of
differentiating d keeps the normal second-order accurate in h (the gradient of a trilinear d is only first
order); `field_distance` is still differentiable in x (Warp's adjoint of the interpolation weights) for a term
that wants the analytic gradient.
"""

import warp as wp

from .geometry import SurfaceHit, object_closest


@wp.struct
class ObjectField:
    """Signed distance + normal grids of one object (warpgrasp.object_field builds and caches them)."""

    fine: wp.array3d(dtype=wp.vec4)  # [nx, ny, nz] (d m, outward normal) at fine_origin + h_f (i, j, k)
    fine_origin: wp.vec3  # m, object frame
    fine_inv_h: float  # 1 / h_f, 1/m
    coarse: wp.array3d(dtype=wp.vec4)  # [mx, my, mz], same layout at spacing h_c
    coarse_origin: wp.vec3
    coarse_inv_h: float


@wp.func
def grid_inside(grid: wp.array3d(dtype=wp.vec4), origin: wp.vec3, inv_h: float, x: wp.vec3) -> bool:
    u = (x - origin) * inv_h
    return (u[0] >= 0.0 and u[1] >= 0.0 and u[2] >= 0.0 and u[0] <= float(grid.shape[0] - 1)
            and u[1] <= float(grid.shape[1] - 1) and u[2] <= float(grid.shape[2] - 1))


@wp.func
def grid_sample(grid: wp.array3d(dtype=wp.vec4), origin: wp.vec3, inv_h: float, x: wp.vec3) -> wp.vec4:
    """Trilinear vec4 at x (clamped to the grid; callers test grid_inside first)."""
    u = (x - origin) * inv_h
    i = wp.clamp(int(wp.floor(u[0])), 0, grid.shape[0] - 2)
    j = wp.clamp(int(wp.floor(u[1])), 0, grid.shape[1] - 2)
    k = wp.clamp(int(wp.floor(u[2])), 0, grid.shape[2] - 2)
    fx = u[0] - float(i)
    fy = u[1] - float(j)
    fz = u[2] - float(k)
    c00 = grid[i, j, k] * (1.0 - fx) + grid[i + 1, j, k] * fx
    c10 = grid[i, j + 1, k] * (1.0 - fx) + grid[i + 1, j + 1, k] * fx
    c01 = grid[i, j, k + 1] * (1.0 - fx) + grid[i + 1, j, k + 1] * fx
    c11 = grid[i, j + 1, k + 1] * (1.0 - fx) + grid[i + 1, j + 1, k + 1] * fx
    c0 = c00 * (1.0 - fy) + c10 * fy
    c1 = c01 * (1.0 - fy) + c11 * fy
    return c0 * (1.0 - fz) + c1 * fz


@wp.func
def field_value(field: ObjectField, x: wp.vec3) -> wp.vec4:
    """vec4(d, n) at x from the fine grid where it covers x, else the coarse grid; w = 0 (no normal) marks x
    outside both (the caller treats it as unmatched)."""
    if grid_inside(field.fine, field.fine_origin, field.fine_inv_h, x):
        return grid_sample(field.fine, field.fine_origin, field.fine_inv_h, x)
    if grid_inside(field.coarse, field.coarse_origin, field.coarse_inv_h, x):
        return grid_sample(field.coarse, field.coarse_origin, field.coarse_inv_h, x)
    return wp.vec4(1.0e10, 0.0, 0.0, 0.0)


@wp.func
def field_distance(field: ObjectField, x: wp.vec3) -> float:
    """Signed distance (m) at x, differentiable in x (trilinear weights); 1e10 outside both grids."""
    return field_value(field, x)[0]


@wp.func
def field_proves_outside(field: ObjectField, x: wp.vec3) -> bool:
    """True when the field proves x outside a CLOSED object, so an exact inside test can be skipped: the trilinear
    value is a weighted mean of the signed distance at 8 nodes, each within h sqrt(3) of x, and a closed surface's
    signed distance is 1-Lipschitz, so a value above h sqrt(3) (h the spacing of the grid read; plus 10 um for
    float32) means d(x) > 0. Nodes beyond the build's reach store a lower bound, which keeps the argument."""
    if grid_inside(field.fine, field.fine_origin, field.fine_inv_h, x):
        v = grid_sample(field.fine, field.fine_origin, field.fine_inv_h, x)
        return v[0] > 1.7320508 / field.fine_inv_h + 1.0e-5
    if grid_inside(field.coarse, field.coarse_origin, field.coarse_inv_h, x):
        v = grid_sample(field.coarse, field.coarse_origin, field.coarse_inv_h, x)
        return v[0] > 1.7320508 / field.coarse_inv_h + 1.0e-5
    return False


@wp.func
def field_closest(field: ObjectField, x: wp.vec3, max_dist: float) -> SurfaceHit:
    """object_closest read from the field: found when |d| <= max_dist and the interpolated normal is not
    degenerate (it cancels only across a medial axis); closest point x - d n."""
    hit = SurfaceHit()
    hit.found = 0
    hit.distance = max_dist
    v = field_value(field, x)
    n = wp.vec3(v[1], v[2], v[3])
    length = wp.length(n)
    if wp.abs(v[0]) <= max_dist and length > 1.0e-3:
        n = n / length
        hit.found = 1
        hit.point = x - v[0] * n
        hit.normal = n
        hit.distance = v[0]
    return hit


@wp.kernel(enable_backward=False)
def build_field_kernel(
    mesh: wp.uint64,
    sign_method: int,
    origin: wp.vec3,
    h: float,
    max_dist: float,
    first_i: int,
    # outputs
    grid_out: wp.array3d(dtype=wp.vec4),
):
    """One grid of an ObjectField from the object's BVH, or the slab of it from x index first_i on (grid_out a
    view of those rows). Launch dim grid_out.shape; node (i, j, k) of the full grid sits at origin + h (i, j, k).
    Nodes with nothing within max_dist get (max_dist, 0): no normal."""
    t, j, k = wp.tid()
    i = t + first_i
    x = origin + h * wp.vec3(float(i), float(j), float(k))
    hit = object_closest(mesh, sign_method, x, max_dist)
    if hit.found != 0:
        grid_out[t, j, k] = wp.vec4(hit.distance, hit.normal[0], hit.normal[1], hit.normal[2])
    else:
        grid_out[t, j, k] = wp.vec4(max_dist, 0.0, 0.0, 0.0)


@wp.kernel(enable_backward=False)
def field_closest_kernel(
    field: ObjectField,
    max_dist: float,
    points: wp.array(dtype=wp.vec3),
    # outputs
    closest_out: wp.array(dtype=wp.vec3),
    normal_out: wp.array(dtype=wp.vec3),
    distance_out: wp.array(dtype=float),
    found_out: wp.array(dtype=int),
):
    """field_closest of query points [N] (tests and benchmarks; geometry.object_closest_kernel's twin)."""
    i = wp.tid()
    hit = field_closest(field, points[i], max_dist)
    closest_out[i] = hit.point
    normal_out[i] = hit.normal
    distance_out[i] = hit.distance
    found_out[i] = hit.found


# ------------------------------------------------------------------------------------------------- launchers
def build_grid(mesh_id, sign_method, origin, h, max_dist, grid_out, first_i: int = 0):
    """Fill one field grid (vec4 array3d) from a BVH: build_field_kernel over every node; grid_out may be the
    slab of rows first_i.. of the grid (a view), so CPU threads can fill slabs side by side."""
    wp.launch(build_field_kernel, dim=grid_out.shape, device=grid_out.device,
              inputs=[mesh_id, int(sign_method), wp.vec3(*[float(c) for c in origin]), float(h), float(max_dist),
                      int(first_i)], outputs=[grid_out], record_tape=False)


def query_field(field, max_dist, points, closest_out, normal_out, distance_out, found_out):
    """field_closest_kernel of points [N]."""
    wp.launch(field_closest_kernel, dim=points.shape[0], device=points.device, inputs=[field, float(max_dist), points],
              outputs=[closest_out, normal_out, distance_out, found_out], record_tape=False)
