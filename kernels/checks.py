"""Final-check and seed-filter queries (no gradients): penetration depths, links in contact."""

import warp as wp

from .geometry import object_closest, shape_sdf


@wp.kernel(enable_backward=False)
def hand_into_object_depth_kernel(
    mesh: wp.uint64,
    sign_method: int,
    max_dist: float,
    points: wp.array2d(dtype=wp.vec3),
    # outputs
    depth_out: wp.array(dtype=float),
):
    """Deepest hand collision sample inside the object, m (0 when none). points [B, Q]; depth_out [B], zeroed."""
    b, i = wp.tid()
    hit = object_closest(mesh, sign_method, points[b, i], max_dist)
    if hit.found != 0 and hit.distance < 0.0:
        wp.atomic_max(depth_out, b, -hit.distance)


@wp.kernel(enable_backward=False)
def object_into_hand_depth_kernel(
    object_points: wp.array(dtype=wp.vec3),
    link_rot: wp.array2d(dtype=wp.mat33),
    link_pos: wp.array2d(dtype=wp.vec3),
    # Model:
    shape_link: wp.array(dtype=int),
    shape_type: wp.array(dtype=int),
    shape_rot: wp.array(dtype=wp.mat33),
    shape_pos: wp.array(dtype=wp.vec3),
    shape_size: wp.array(dtype=wp.vec3),
    shape_mesh: wp.array(dtype=wp.uint64),
    shape_bound_radius: wp.array(dtype=float),
    # outputs
    depth_out: wp.array(dtype=float),
):
    """Deepest object surface sample inside any hand shape, m. Launch (B, N); depth_out [B], zeroed.
    Catches thin objects between finger samples that the hand -> object query misses."""
    b, i = wp.tid()
    o = object_points[i]
    for s in range(shape_link.shape[0]):
        link = shape_link[s]
        R = link_rot[b, link]
        centre = link_pos[b, link] + R * shape_pos[s]
        if wp.length(o - centre) < shape_bound_radius[s]:
            local = wp.transpose(R * shape_rot[s]) * (o - centre)
            d = shape_sdf(shape_type[s], shape_size[s], shape_mesh[s], local, shape_bound_radius[s])
            if d < 0.0:
                wp.atomic_max(depth_out, b, -d)


@wp.kernel(enable_backward=False)
def self_penetration_depth_kernel(
    points: wp.array2d(dtype=wp.vec3),
    point_link: wp.array(dtype=int),
    link_rot: wp.array2d(dtype=wp.mat33),
    link_pos: wp.array2d(dtype=wp.vec3),
    pair_mask: wp.array2d(dtype=int),
    # Model:
    shape_link: wp.array(dtype=int),
    shape_type: wp.array(dtype=int),
    shape_rot: wp.array(dtype=wp.mat33),
    shape_pos: wp.array(dtype=wp.vec3),
    shape_size: wp.array(dtype=wp.vec3),
    shape_mesh: wp.array(dtype=wp.uint64),
    shape_bound_radius: wp.array(dtype=float),
    # outputs
    depth_out: wp.array(dtype=float),
):
    """Deepest hand collision sample inside a shape of another link that may not touch it (pair_mask [L, L]
    == 1). points [B, Q], point_link [Q]; depth_out [B], zeroed."""
    b, i = wp.tid()
    x = points[b, i]
    a = point_link[i]
    for s in range(shape_link.shape[0]):
        link = shape_link[s]
        if pair_mask[a, link] != 0:
            R = link_rot[b, link]
            centre = link_pos[b, link] + R * shape_pos[s]
            if wp.length(x - centre) < shape_bound_radius[s]:
                local = wp.transpose(R * shape_rot[s]) * (x - centre)
                d = shape_sdf(shape_type[s], shape_size[s], shape_mesh[s], local, shape_bound_radius[s])
                if d < 0.0:
                    wp.atomic_max(depth_out, b, -d)


@wp.kernel(enable_backward=False)
def links_in_contact_kernel(
    mesh: wp.uint64,
    sign_method: int,
    contact_distance: float,
    points: wp.array2d(dtype=wp.vec3),
    point_link: wp.array(dtype=int),
    # outputs
    contact_out: wp.array2d(dtype=int),
):
    """contact_out[b, link] = 1 when a surface sample of that link lies within contact_distance of the object
    (inside counts too). points [B, P]; contact_out [B, L], zeroed."""
    b, i = wp.tid()
    hit = object_closest(mesh, sign_method, points[b, i], contact_distance)
    if hit.found != 0 and hit.distance < contact_distance:
        contact_out[b, point_link[i]] = 1
