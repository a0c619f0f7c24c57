"""Final-check and seed-filter queries (no gradients): penetration depths, links in contact."""

import warp as wp

from .energies import near_link
from .geometry import object_closest, shape_sdf
from .matching import outside_box


@wp.func
def link_penetration(x: wp.vec3, R: wp.mat33, t: wp.vec3, first: int, last: int,
                     shape_type: wp.array(dtype=int), shape_rot: wp.array(dtype=wp.mat33),
                     shape_pos: wp.array(dtype=wp.vec3), shape_size: wp.array(dtype=wp.vec3),
                     shape_mesh: wp.array(dtype=wp.uint64), shape_bound_radius: wp.array(dtype=float)) -> float:
    """Depth (m, >= 0) of world point x inside the union of one posed link's shapes first..last-1."""
    depth = float(0.0)
    for s in range(first, last):
        centre = t + R * shape_pos[s]
        if wp.length(x - centre) < shape_bound_radius[s]:
            local = wp.transpose(R * shape_rot[s]) * (x - centre)
            d = shape_sdf(shape_type[s], shape_size[s], shape_mesh[s], local, shape_bound_radius[s])
            depth = wp.max(depth, -d)
    return depth


@wp.kernel(enable_backward=False)
def hand_into_object_depth_kernel(
    mesh: wp.uint64,
    sign_method: int,
    max_dist: float,
    box_lo: wp.vec3,
    box_hi: wp.vec3,
    points: wp.array2d(dtype=wp.vec3),
    # outputs
    depth_out: wp.array(dtype=float),
):
    """Deepest hand collision sample inside the object, m (0 when none). points [B, Q]; depth_out [B], zeroed.
    Points outside the object's bounding box [box_lo, box_hi] cannot be inside and skip the query."""
    b, i = wp.tid()
    if outside_box(points[b, i], box_lo, box_hi, 0.0):
        return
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
    link_shape_start: wp.array(dtype=int),
    link_bound_centre: wp.array(dtype=wp.vec3),
    link_bound_radius: wp.array(dtype=float),
    # outputs
    depth_out: wp.array(dtype=float),
):
    """Deepest object surface sample inside any hand shape, m. Launch (B, N); depth_out [B], zeroed.
    Catches thin objects between finger samples that the hand -> object query misses."""
    b, i = wp.tid()
    o = object_points[i]
    for link in range(link_bound_radius.shape[0]):
        if near_link(o, link_rot[b, link], link_pos[b, link], link_bound_centre[link], link_bound_radius[link], 0.0):
            depth = link_penetration(o, link_rot[b, link], link_pos[b, link], link_shape_start[link],
                                     link_shape_start[link + 1], shape_type, shape_rot, shape_pos, shape_size,
                                     shape_mesh, shape_bound_radius)
            if depth > 0.0:
                wp.atomic_max(depth_out, b, depth)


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
    link_shape_start: wp.array(dtype=int),
    link_bound_centre: wp.array(dtype=wp.vec3),
    link_bound_radius: wp.array(dtype=float),
    # outputs
    depth_out: wp.array(dtype=float),
):
    """Deepest hand collision sample inside a shape of another link that may not touch it (pair_mask [L, L]
    == 1). points [B, Q], point_link [Q]; depth_out [B], zeroed."""
    b, i = wp.tid()
    x = points[b, i]
    a = point_link[i]
    for link in range(link_bound_radius.shape[0]):
        if pair_mask[a, link] != 0:
            if near_link(x, link_rot[b, link], link_pos[b, link], link_bound_centre[link], link_bound_radius[link],
                         0.0):
                depth = link_penetration(x, link_rot[b, link], link_pos[b, link], link_shape_start[link],
                                         link_shape_start[link + 1], shape_type, shape_rot, shape_pos, shape_size,
                                         shape_mesh, shape_bound_radius)
                if depth > 0.0:
                    wp.atomic_max(depth_out, b, depth)


@wp.kernel(enable_backward=False)
def links_in_contact_kernel(
    mesh: wp.uint64,
    sign_method: int,
    contact_distance: float,
    points: wp.array2d(dtype=wp.vec3),
    point_link: wp.array(dtype=int),
    # outputs
    contact_out: wp.array2d(dtype=int),
    normal_sum_out: wp.array2d(dtype=wp.vec3),
):
    """contact_out[b, link] = 1 when a surface sample of that link lies within contact_distance of the object
    (inside counts too); normal_sum_out[b, link] sums the object normals at those samples (their mean direction
    is the link's contact normal). points [B, P]; outputs [B, L], zeroed."""
    b, i = wp.tid()
    hit = object_closest(mesh, sign_method, points[b, i], contact_distance)
    if hit.found != 0 and hit.distance < contact_distance:
        link = point_link[i]
        contact_out[b, link] = 1
        wp.atomic_add(normal_sum_out, b, link, hit.normal)
