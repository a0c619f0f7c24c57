"""Scene kernels: the support-plane barrier and the scene checks' depth and clearance queries."""

import warp as wp

from .barriers import barrier


@wp.kernel
def half_space_barrier_kernel(
    points: wp.array2d(dtype=wp.vec3),
    normal: wp.vec3,
    offset: float,
    d_hat: float,
    weight: float,
    # outputs
    energy_out: wp.array(dtype=float),
):
    """Support plane: weight * sum_q b(n . z_q + offset; d_hat); launch dim (B, Q), points [B, Q] on the tape,
    (normal, offset) the plane n . x + offset = 0 with n (unit) pointing to the free side."""
    b, i = wp.tid()
    d = wp.dot(normal, points[b, i]) + offset
    if d < d_hat:
        wp.atomic_add(energy_out, b, weight * barrier(d, d_hat))


@wp.kernel(enable_backward=False)
def below_plane_depth_kernel(
    points: wp.array2d(dtype=wp.vec3),
    normal: wp.vec3,
    offset: float,
    # outputs
    depth_out: wp.array(dtype=float),
):
    """Deepest point below the plane, m (0 when none). points [B, P]; depth_out [B], zeroed."""
    b, i = wp.tid()
    d = wp.dot(normal, points[b, i]) + offset
    if d < 0.0:
        wp.atomic_max(depth_out, b, -d)


@wp.kernel(enable_backward=False)
def min_distance_kernel(
    mesh: wp.uint64,
    max_dist: float,
    points: wp.array2d(dtype=wp.vec3),
    # outputs
    dist_out: wp.array(dtype=float),
):
    """Smallest unsigned distance of points [B, P] to a mesh, capped at max_dist; dist_out [B] filled with
    max_dist first."""
    b, i = wp.tid()
    q = wp.mesh_query_point_no_sign(mesh, points[b, i], max_dist)
    if q.result:
        c = wp.mesh_eval_position(mesh, q.face, q.u, q.v)
        wp.atomic_min(dist_out, b, wp.length(points[b, i] - c))


# ------------------------------------------------------------------------------------------------- launchers
def below_plane_depth(plane, points, depth_out):
    """Deepest of points [B, P] below plane (a, b, c, d) into depth_out [B] (zeroed), m."""
    wp.launch(below_plane_depth_kernel, dim=points.shape, device=points.device,
              inputs=[points, wp.vec3(*[float(v) for v in plane[:3]]), float(plane[3])], outputs=[depth_out])


def min_distance(mesh_id, max_dist, points, dist_out):
    """Smallest distance of points [B, P] to a mesh into dist_out [B] (filled with max_dist first)."""
    wp.launch(min_distance_kernel, dim=points.shape, device=points.device, inputs=[mesh_id, max_dist, points],
              outputs=[dist_out])
