"""DiPGrasp energy terms as Warp kernels, differentiable with wp.Tape.

Sizes: B grasps, P hand surface samples, Q hand collision samples, N object surface samples, S hand shapes,
L links, K force-closure contacts, dof independent joints.

Every kernel adds `weight * (its energy of grasp b)` into `energy_out[b]` (float [B]) with wp.atomic_add, one
array per term so terms can be reported separately; zero `energy_out` before launching. Gradients flow through
the hand points / normals / link frames / pose; correspondence arrays (closest points, object normals, contact
indices, from kernels.matching launched off the tape) are constants. An object normal of zero marks an
unmatched point, which is skipped.
"""

import warp as wp

from .barriers import barrier
from .hand_shapes import SHAPES_BARRIER, HandShapes, accumulate_hand_shapes
from .kinematics import POSE_JOINT_START

# Inside the force-closure sqrt so its gradient stays finite when the residual wrench is 0.
FORCE_CLOSURE_EPS = wp.constant(1.0e-10)


# ----------------------------------------------------------------------------------------------- contact terms


@wp.kernel
def point_to_plane_energy_kernel(
    points: wp.array2d(dtype=wp.vec3),
    closest: wp.array2d(dtype=wp.vec3),
    object_normal: wp.array2d(dtype=wp.vec3),
    weight: float,
    # outputs
    energy_out: wp.array(dtype=float),
):
    """E_p = weight * sum_p ((x - y) . n^y)^2. Launch dim (B, P); points x, closest y, object_normal n^y [B, P]."""
    b, i = wp.tid()
    r = wp.dot(points[b, i] - closest[b, i], object_normal[b, i])
    wp.atomic_add(energy_out, b, weight * r * r)


@wp.kernel
def normal_alignment_energy_kernel(
    normals: wp.array2d(dtype=wp.vec3),
    object_normal: wp.array2d(dtype=wp.vec3),
    weight: float,
    # outputs
    energy_out: wp.array(dtype=float),
):
    """E_n = weight * sum_p (n^x . n^y + 1)^2: zero when the hand normal opposes the object normal.

    Launch dim (B, P); normals n^x (world hand normals) and object_normal n^y [B, P]; unmatched points skipped.
    """
    b, i = wp.tid()
    ny = object_normal[b, i]
    if wp.length_sq(ny) > 0.0:
        c = wp.dot(normals[b, i], ny) + 1.0
        wp.atomic_add(energy_out, b, weight * c * c)


@wp.kernel
def force_closure_wrench_kernel(
    points: wp.array2d(dtype=wp.vec3),
    object_normal: wp.array2d(dtype=wp.vec3),
    contact_idx: wp.array2d(dtype=int),
    com: wp.vec3,
    # outputs
    wrench_out: wp.array(dtype=wp.spatial_vector),
):
    """Residual wrench G c of the K contacts: force sum_k n_k (top 3), torque sum_k (x_k - com) x n_k (bottom 3).

    Launch dim (B, K); points x, object_normal n [B, P]; contact_idx [B, K]; com (object frame, m);
    wrench_out [B] (zero it first; feeds force_closure_energy_kernel).
    """
    b, k = wp.tid()
    i = contact_idx[b, k]
    n = object_normal[b, i]
    wp.atomic_add(wrench_out, b, wp.spatial_vector(n, wp.cross(points[b, i] - com, n)))


@wp.kernel
def force_closure_energy_kernel(
    wrench: wp.array(dtype=wp.spatial_vector),
    weight: float,
    # outputs
    energy_out: wp.array(dtype=float),
):
    """E_fc = weight * sqrt(|G c|^2 + eps). Launch dim B; wrench [B] from force_closure_wrench_kernel."""
    b = wp.tid()
    w = wrench[b]
    wp.atomic_add(energy_out, b, weight * wp.sqrt(wp.dot(w, w) + FORCE_CLOSURE_EPS))


# ------------------------------------------------------------------------------------------- collision terms


@wp.kernel
def hand_object_barrier_kernel(
    points: wp.array2d(dtype=wp.vec3),
    closest: wp.array2d(dtype=wp.vec3),
    object_normal: wp.array2d(dtype=wp.vec3),
    d_hat: float,
    weight: float,
    # outputs
    energy_out: wp.array(dtype=float),
):
    """Hand -> object penetration: weight * sum_q b((z - c) . n; d_hat).

    Launch dim (B, Q); points z (world hand collision samples, on the tape) and closest c, object_normal n
    [B, Q] from match_points_kernel (constants; c, n re-queried every step). Unmatched points skipped.
    """
    b, i = wp.tid()
    n = object_normal[b, i]
    if wp.length_sq(n) > 0.0:
        d = wp.dot(points[b, i] - closest[b, i], n)
        if d < d_hat:
            wp.atomic_add(energy_out, b, weight * barrier(d, d_hat))


@wp.kernel
def object_hand_barrier_kernel(
    link_rot: wp.array2d(dtype=wp.mat33),
    link_pos: wp.array2d(dtype=wp.vec3),
    object_points: wp.array(dtype=wp.vec3),
    shapes: HandShapes,
    d_hat: float,
    weight: float,
    # outputs
    energy_out: wp.array(dtype=float),
):
    """Object -> hand penetration: weight * sum_{o, s} b(sdf_s(o); d_hat) over object samples and hand shapes.

    Launch dim (B, N); link_rot, link_pos [B, L] (from forward_kinematics, on the tape); object_points [N];
    shapes: HandModel.shapes (whole links are culled by their bounding spheres first). Catches object features
    (edges, corners) poking between hand samples.
    """
    b, i = wp.tid()
    accumulate_hand_shapes(object_points[i], b, link_rot, link_pos, shapes, -1, SHAPES_BARRIER, d_hat, weight,
                           energy_out)


@wp.kernel
def self_collision_barrier_kernel(
    points: wp.array2d(dtype=wp.vec3),
    point_link: wp.array(dtype=int),
    link_rot: wp.array2d(dtype=wp.mat33),
    link_pos: wp.array2d(dtype=wp.vec3),
    shapes: HandShapes,
    d_hat: float,
    weight: float,
    # outputs
    energy_out: wp.array(dtype=float),
):
    """Finger self-collision: weight * sum_{q, s} b(sdf_s(z_q); d_hat) for shapes.link_pair_mask[link(q), link(s)]
    != 0 (HandModel's self-collision mask: welded, adjacent and sibling links exempt).

    Launch dim (B, Q); points z [B, Q] (world hand collision samples) with point_link [Q] (collision_link);
    link_rot, link_pos [B, L]. d_hat is the hand's self_threshold.
    """
    b, i = wp.tid()
    accumulate_hand_shapes(points[b, i], b, link_rot, link_pos, shapes, point_link[i], SHAPES_BARRIER, d_hat, weight,
                           energy_out)


# ------------------------------------------------------------------------------------------------ joint limits


@wp.kernel
def joint_limit_barrier_kernel(
    pose: wp.array2d(dtype=float),
    dof_lower: wp.array(dtype=float),
    dof_upper: wp.array(dtype=float),
    margin_fraction: float,
    weight: float,
    # outputs
    energy_out: wp.array(dtype=float),
):
    """Joint limits: weight * sum_i b(q_i - lower_i; m_i) + b(upper_i - q_i; m_i), m_i = margin_fraction * range.

    Launch dim (B, dof); pose [B, 9 + dof]; dof_lower, dof_upper [dof] (HandModel limits as float32).
    Continuous joints (infinite limits) are skipped.
    """
    b, i = wp.tid()
    lo = dof_lower[i]
    hi = dof_upper[i]
    if wp.isfinite(lo) and wp.isfinite(hi) and hi > lo:
        q = pose[b, POSE_JOINT_START + i]
        m = margin_fraction * (hi - lo)
        wp.atomic_add(energy_out, b, weight * (barrier(q - lo, m) + barrier(hi - q, m)))
