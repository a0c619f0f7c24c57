"""Final-check and seed-filter queries (no gradients): penetration depths, links in contact."""

import warp as wp

from .field import ObjectField, field_proves_outside
from .geometry import object_closest
from .hand_shapes import SHAPES_DEPTH, HandShapes, accumulate_hand_shapes, link_spheres
from .matching import outside_box


@wp.func
def depth_in_object(mesh: wp.uint64, sign_method: int, x: wp.vec3, max_dist: float) -> float:
    """Depth (m, >= 0) of x inside the object by an exact BVH query; 0 outside or beyond max_dist."""
    hit = object_closest(mesh, sign_method, x, max_dist)
    if hit.found != 0 and hit.distance < 0.0:
        return -hit.distance
    return 0.0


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
    wp.atomic_max(depth_out, b, depth_in_object(mesh, sign_method, points[b, i], max_dist))


@wp.kernel(enable_backward=False)
def hand_into_object_depth_field_kernel(
    mesh: wp.uint64,
    sign_method: int,
    max_dist: float,
    box_lo: wp.vec3,
    box_hi: wp.vec3,
    field: ObjectField,
    points: wp.array2d(dtype=wp.vec3),
    # outputs
    depth_out: wp.array(dtype=float),
):
    """hand_into_object_depth_kernel for a closed object with its field: a point the field proves outside
    (field_proves_outside) skips the exact query, so the depths are the same."""
    b, i = wp.tid()
    if outside_box(points[b, i], box_lo, box_hi, 0.0):
        return
    if field_proves_outside(field, points[b, i]):
        return
    wp.atomic_max(depth_out, b, depth_in_object(mesh, sign_method, points[b, i], max_dist))


@wp.kernel(enable_backward=False)
def object_into_hand_depth_kernel(
    object_points: wp.array(dtype=wp.vec3),
    link_rot: wp.array2d(dtype=wp.mat33),
    link_pos: wp.array2d(dtype=wp.vec3),
    link_spheres: wp.array2d(dtype=wp.vec4),
    shapes: HandShapes,
    # outputs
    depth_out: wp.array(dtype=float),
):
    """Deepest object surface sample inside any hand shape, m. Launch (B, N); link_spheres [B, L]
    (link_spheres_kernel); depth_out [B], zeroed. Catches thin objects between finger samples that the hand -> object
    query misses."""
    b, i = wp.tid()
    accumulate_hand_shapes(object_points[i], b, link_rot, link_pos, link_spheres, shapes, -1, SHAPES_DEPTH, 0.0, 1.0,
                           depth_out)


@wp.kernel(enable_backward=False)
def self_penetration_depth_kernel(
    points: wp.array2d(dtype=wp.vec3),
    point_link: wp.array(dtype=int),
    link_rot: wp.array2d(dtype=wp.mat33),
    link_pos: wp.array2d(dtype=wp.vec3),
    link_spheres: wp.array2d(dtype=wp.vec4),
    shapes: HandShapes,
    # outputs
    depth_out: wp.array(dtype=float),
):
    """Deepest hand collision sample inside a shape of another link that may not touch it
    (shapes.link_pair_mask [L, L] == 1). points [B, Q], point_link [Q]; link_spheres [B, L]; depth_out [B], zeroed."""
    b, i = wp.tid()
    accumulate_hand_shapes(points[b, i], b, link_rot, link_pos, link_spheres, shapes, point_link[i], SHAPES_DEPTH,
                           0.0, 1.0, depth_out)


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
    point_sum_out: wp.array2d(dtype=wp.vec3),
):
    """contact_out[b, link] counts the link's surface samples within contact_distance of the object (inside counts
    too); normal_sum_out[b, link] and point_sum_out[b, link] sum the object normals and closest object points at
    those samples (their means are the link's contact normal and point). points [B, P]; outputs [B, L], zeroed."""
    b, i = wp.tid()
    hit = object_closest(mesh, sign_method, points[b, i], contact_distance)
    if hit.found != 0 and hit.distance < contact_distance:
        link = point_link[i]
        wp.atomic_add(contact_out, b, link, 1)
        wp.atomic_add(normal_sum_out, b, link, hit.normal)
        wp.atomic_add(point_sum_out, b, link, hit.point)


# ------------------------------------------------------------------------------------------------- launchers
def penetration_depths(hand, obj, link_rot, link_pos, check_points, object_points, max_dist, hand_depth_out,
                       object_depth_out, self_depth_out=None, field=None):
    """Deepest hand check sample inside obj, deepest object point [N] inside the hand's shapes and (when
    self_depth_out is given) deepest self-penetration, each [B] in m; the outputs must be zeroed. field: an
    ObjectField struct of obj, CLOSED objects only (it skips exact queries it proves unneeded; same depths)."""
    B = link_rot.shape[0]
    lo = wp.vec3(*obj.bbox_min.astype("float32"))
    hi = wp.vec3(*obj.bbox_max.astype("float32"))
    if field is not None:
        wp.launch(hand_into_object_depth_field_kernel, dim=(B, check_points.shape[1]), device=hand.device,
                  inputs=[obj.mesh.id, obj.sign_method, max_dist, lo, hi, field, check_points],
                  outputs=[hand_depth_out])
    else:
        wp.launch(hand_into_object_depth_kernel, dim=(B, check_points.shape[1]), device=hand.device,
                  inputs=[obj.mesh.id, obj.sign_method, max_dist, lo, hi, check_points], outputs=[hand_depth_out])
    spheres = link_spheres(link_rot, link_pos, hand.shapes)
    wp.launch(object_into_hand_depth_kernel, dim=(B, object_points.shape[0]), device=hand.device,
              inputs=[object_points, link_rot, link_pos, spheres, hand.shapes], outputs=[object_depth_out])
    if self_depth_out is not None:
        wp.launch(self_penetration_depth_kernel, dim=(B, check_points.shape[1]), device=hand.device,
                  inputs=[check_points, hand.check_link, link_rot, link_pos, spheres, hand.shapes],
                  outputs=[self_depth_out])


def links_in_contact(hand, obj, contact_distance, surface_points):
    """Per grasp and link [B, L]: (how many surface samples touch obj, the sums of the object normals and of the
    closest object points there), new Warp arrays."""
    B, L, d = surface_points.shape[0], hand.link_count, hand.device
    count = wp.zeros((B, L), dtype=int, device=d)
    normal_sum = wp.zeros((B, L), dtype=wp.vec3, device=d)
    point_sum = wp.zeros((B, L), dtype=wp.vec3, device=d)
    wp.launch(links_in_contact_kernel, dim=surface_points.shape, device=d,
              inputs=[obj.mesh.id, obj.sign_method, contact_distance, surface_points, hand.surface_link],
              outputs=[count, normal_sum, point_sum])
    return count, normal_sum, point_sum
