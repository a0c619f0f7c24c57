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
from .hand_shapes import (SHAPES_BARRIER, HandShapes, accumulate_hand_shapes, in_box, link_spheres,
                          shapes_with_gradient)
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
    link_spheres: wp.array2d(dtype=wp.vec4),
    object_points: wp.array(dtype=wp.vec3),
    shapes: HandShapes,
    hand_lo: wp.array(dtype=wp.vec3),
    hand_hi: wp.array(dtype=wp.vec3),
    d_hat: float,
    weight: float,
    # outputs
    energy_out: wp.array(dtype=float),
):
    """Object -> hand penetration: weight * sum_{o, s} b(sdf_s(o); d_hat) over object samples and hand shapes.

    Launch dim (B, N); link_rot, link_pos [B, L] (from forward_kinematics, on the tape); object_points [N];
    shapes: HandModel.shapes (whole links are culled by their bounding spheres first); hand_lo, hand_hi [B]: the
    posed hands' boxes (hand_shapes.hand_box_kernel with margin d_hat; points outside add nothing and skip the
    loop over the links). Catches object features (edges, corners) poking between hand samples.
    """
    b, i = wp.tid()
    x = object_points[i]
    if in_box(x, hand_lo[b], hand_hi[b]):
        accumulate_hand_shapes(x, b, link_rot, link_pos, link_spheres, shapes, -1, SHAPES_BARRIER, d_hat, weight,
                               energy_out)


@wp.kernel
def self_collision_barrier_kernel(
    points: wp.array2d(dtype=wp.vec3),
    point_link: wp.array(dtype=int),
    link_rot: wp.array2d(dtype=wp.mat33),
    link_pos: wp.array2d(dtype=wp.vec3),
    link_spheres: wp.array2d(dtype=wp.vec4),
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
    accumulate_hand_shapes(points[b, i], b, link_rot, link_pos, link_spheres, shapes, point_link[i], SHAPES_BARRIER,
                           d_hat, weight, energy_out)


# ------------------------------------------- the shape barriers (and E_pen's object part) with their gradient
# The taped kernels above differentiate the link-culled loop by replaying it in the backward pass (about twice the
# forward's cost). These compute the same energy and write its gradient in the same pass; launch_* below records a
# backward step that only scales that gradient by the energy's adjoint. Same energies; the gradient's terms are
# summed in another order (float rounding).


@wp.kernel(enable_backward=False)
def object_hand_gradient_kernel(
    link_rot: wp.array2d(dtype=wp.mat33),
    link_pos: wp.array2d(dtype=wp.vec3),
    link_spheres: wp.array2d(dtype=wp.vec4),
    object_points: wp.array(dtype=wp.vec3),
    shapes: HandShapes,
    hand_lo: wp.array(dtype=wp.vec3),
    hand_hi: wp.array(dtype=wp.vec3),
    mode: int,
    reach: float,
    weight: float,
    # outputs
    energy_out: wp.array(dtype=float),
    d_rot_out: wp.array2d(dtype=wp.mat33),
    d_pos_out: wp.array2d(dtype=wp.vec3),
):
    """Object points against the hand's shapes with the gradient: object_hand_barrier_kernel's energy (mode
    SHAPES_BARRIER, reach d_hat) or contact_map.object_hand_penetration_kernel's (SHAPES_LINEAR, reach the margin),
    plus dE/d link_rot, dE/d link_pos [B, L] added into d_rot_out, d_pos_out (zero them first). Launch dim (B, N),
    off the tape."""
    b, i = wp.tid()
    x = object_points[i]
    if in_box(x, hand_lo[b], hand_hi[b]):
        shapes_with_gradient(x, b, link_rot, link_pos, link_spheres, shapes, -1, mode, reach, weight, energy_out,
                             d_rot_out, d_pos_out)


@wp.kernel(enable_backward=False)
def self_collision_barrier_gradient_kernel(
    points: wp.array2d(dtype=wp.vec3),
    point_link: wp.array(dtype=int),
    link_rot: wp.array2d(dtype=wp.mat33),
    link_pos: wp.array2d(dtype=wp.vec3),
    link_spheres: wp.array2d(dtype=wp.vec4),
    shapes: HandShapes,
    d_hat: float,
    weight: float,
    # outputs
    energy_out: wp.array(dtype=float),
    d_rot_out: wp.array2d(dtype=wp.mat33),
    d_pos_out: wp.array2d(dtype=wp.vec3),
    d_points_out: wp.array2d(dtype=wp.vec3),
):
    """self_collision_barrier_kernel's energy, plus its gradient: d_rot_out, d_pos_out [B, L] (added; zero them
    first) and dE/d points [B, Q] (written). Launch dim (B, Q), off the tape."""
    b, i = wp.tid()
    d_points_out[b, i] = shapes_with_gradient(points[b, i], b, link_rot, link_pos, link_spheres, shapes, point_link[i],
                                              SHAPES_BARRIER, d_hat, weight, energy_out, d_rot_out, d_pos_out)


@wp.kernel(enable_backward=False)
def scale_into_grad_kernel(
    adj_energy: wp.array(dtype=float),
    d_value: wp.array2d(dtype=wp.vec3),
    # outputs
    grad_out: wp.array2d(dtype=wp.vec3),
):
    """grad_out[b, j] += adj_energy[b] * d_value[b, j]: the chain rule of a gradient written in the forward pass."""
    b, j = wp.tid()
    grad_out[b, j] = grad_out[b, j] + adj_energy[b] * d_value[b, j]


@wp.kernel(enable_backward=False)
def scale_into_grad_mat_kernel(
    adj_energy: wp.array(dtype=float),
    d_value: wp.array2d(dtype=wp.mat33),
    # outputs
    grad_out: wp.array2d(dtype=wp.mat33),
):
    """scale_into_grad_kernel for mat33 arrays."""
    b, j = wp.tid()
    grad_out[b, j] = grad_out[b, j] + adj_energy[b] * d_value[b, j]


def active_tape():
    """The wp.Tape recording on this thread, or None."""
    from warp._src import context

    return context.runtime.tape


def record_chain_rule(energy_out, pairs):
    """On the active tape (if any), a backward step adding energy_out.grad[b] * d[b, j] into x.grad[b, j] for each
    (x, d) of pairs (x: an input array on the tape, d: dE/dx written by a gradient kernel)."""
    tape = active_tape()
    if tape is None or energy_out.grad is None:
        return
    pairs = [(x, d) for x, d in pairs if x.requires_grad and x.grad is not None]

    def backward():
        for x, d in pairs:
            kernel = scale_into_grad_mat_kernel if d.dtype == wp.mat33 else scale_into_grad_kernel
            wp.launch(kernel, dim=d.shape, device=d.device, inputs=[energy_out.grad, d], outputs=[x.grad])

    tape.record_func(backward, arrays=[x for x, _ in pairs])


def launch_object_hand(mode, link_rot, link_pos, object_points, shapes, hand_lo, hand_hi, reach, weight, energy_out,
                       scratch):
    """object_hand_gradient_kernel's energy (mode SHAPES_BARRIER or SHAPES_LINEAR) into energy_out [B], its gradient
    through the active tape: computed here in one pass, chained in the backward pass. scratch: barrier_scratch(B, L)
    (the caller's, reused, so a step loop does not allocate)."""
    d_rot, d_pos, spheres = prepare_gradient(link_rot, link_pos, shapes, scratch)
    wp.launch(object_hand_gradient_kernel, dim=(link_rot.shape[0], object_points.shape[0]), device=link_rot.device,
              inputs=[link_rot, link_pos, spheres, object_points, shapes, hand_lo, hand_hi, mode, reach, weight],
              outputs=[energy_out, d_rot, d_pos], record_tape=False)
    record_chain_rule(energy_out, [(link_rot, d_rot), (link_pos, d_pos)])


def launch_object_hand_barrier(link_rot, link_pos, object_points, shapes, hand_lo, hand_hi, d_hat, weight,
                               energy_out, scratch):
    """object_hand_barrier_kernel's energy and gradient in one pass (launch_object_hand, SHAPES_BARRIER)."""
    launch_object_hand(SHAPES_BARRIER, link_rot, link_pos, object_points, shapes, hand_lo, hand_hi, d_hat, weight,
                       energy_out, scratch)


def launch_self_collision_barrier(points, point_link, link_rot, link_pos, shapes, d_hat, weight, energy_out, scratch):
    """self_collision_barrier_kernel's energy into energy_out [B], its gradient as launch_object_hand_barrier's;
    scratch: barrier_scratch(B, L, Q)."""
    d_rot, d_pos, spheres = prepare_gradient(link_rot, link_pos, shapes, scratch)
    d_points = scratch[3]
    wp.launch(self_collision_barrier_gradient_kernel, dim=points.shape, device=points.device,
              inputs=[points, point_link, link_rot, link_pos, spheres, shapes, d_hat, weight],
              outputs=[energy_out, d_rot, d_pos, d_points], record_tape=False)
    record_chain_rule(energy_out, [(link_rot, d_rot), (link_pos, d_pos), (points, d_points)])


def barrier_scratch(B: int, L: int, Q: int = 0, device=None) -> tuple:
    """Buffers of one launch_* call site: d_rot [B, L] mat33, d_pos [B, L] vec3, link spheres [B, L] vec4, and for
    the self-collision barrier (Q > 0) d_points [B, Q] vec3."""
    bufs = (wp.zeros((B, L), dtype=wp.mat33, device=device), wp.zeros((B, L), dtype=wp.vec3, device=device),
            wp.zeros((B, L), dtype=wp.vec4, device=device))
    return bufs + ((wp.zeros((B, Q), dtype=wp.vec3, device=device),) if Q else ())


def prepare_gradient(link_rot, link_pos, shapes, scratch) -> tuple:
    """What every launch_* does first: zero the gradient buffers d_rot, d_pos and fill the link spheres; returns the
    three (scratch: barrier_scratch's)."""
    d_rot, d_pos, spheres = scratch[:3]
    d_rot.zero_()
    d_pos.zero_()
    link_spheres(link_rot, link_pos, shapes, spheres)
    return d_rot, d_pos, spheres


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
