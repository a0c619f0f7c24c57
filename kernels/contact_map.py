"""GenDexGrasp contact maps and the energies that fit a hand to one, as Warp kernels (differentiable, wp.Tape).

Sizes: B grasps, N object points, P hand surface samples, Q hand collision samples, S hand shapes, K target maps.

Contact map of object point o (outward unit normal n_o) against the B posed hands (GenDexGrasp, Li et al. 2023,
"aligned distance"):

    D(o)  = min_h  d(h, o) * exp(gamma (1 - cos(h, o))),   d = |h - o|,  cos = <h - o, n_o> / d
    C(o)  = 1 - 2 (sigmoid(sharpness * sqrt(D(o))) - 0.5)  = 2 sigmoid(-sharpness sqrt(D(o)))

with gamma = 2 and sharpness = 10 (metres). C is 1 where a hand point touches o from outside, falls off with
distance and is suppressed for hand points behind the surface (cos < 0).

Gradient of the min: the arg-min hand point is found off the tape (contact_argmin_kernel, no adjoint) and the
map is re-evaluated at it on the tape (contact_map_kernel). min is differentiable almost everywhere and its
derivative is the derivative at the arg-min, so this is exact except on the measure-zero set of ties.
Singularities: d = sqrt(|h - o|^2 + CONTACT_DIST_EPS) and sqrt(D + CONTACT_SQRT_EPS) keep value and gradient
finite when a hand point sits exactly on o (d = 0); C(d = 0) = 0.999 instead of 1.
"""

import warp as wp

from .hand_shapes import SHAPES_LINEAR, HandShapes, accumulate_hand_shapes

CONTACT_DIST_EPS = wp.constant(1.0e-16)  # m^2, inside |h - o|: d >= 1e-8 m
CONTACT_SQRT_EPS = wp.constant(1.0e-12)  # m, inside sqrt(D)

LOSS_L2 = wp.constant(0)
LOSS_L1 = wp.constant(1)
L1_SMOOTH = wp.constant(1.0e-4)  # |x| ~ sqrt(x^2 + eps^2) - eps: smooth at 0


@wp.func
def aligned_distance(h: wp.vec3, o: wp.vec3, n: wp.vec3, gamma: float) -> float:
    """d(h, o) * exp(gamma (1 - cos)) of one hand point h against object point o with unit normal n (m)."""
    v = h - o
    d = wp.sqrt(wp.dot(v, v) + CONTACT_DIST_EPS)
    c = wp.dot(v, n) / d
    return d * wp.exp(gamma * (1.0 - c))


@wp.func
def contact_value(dist: float, sharpness: float) -> float:
    """C = 1 - 2 (sigmoid(sharpness sqrt(D)) - 0.5) = 2 sigmoid(-sharpness sqrt(D)), D >= 0 the aligned distance."""
    x = sharpness * wp.sqrt(dist + CONTACT_SQRT_EPS)
    return 2.0 / (1.0 + wp.exp(x))


@wp.kernel(enable_backward=False)
def contact_argmin_kernel(
    hand_points: wp.array2d(dtype=wp.vec3),
    object_points: wp.array(dtype=wp.vec3),
    object_normals: wp.array(dtype=wp.vec3),
    gamma: float,
    # outputs
    index_out: wp.array2d(dtype=int),
):
    """Arg-min hand point of D(o) for every (grasp, object point). Launch dim (B, N); hand_points [B, P] (object
    frame); object_points, object_normals [N]; index_out [B, N] indices into P. Off the tape (constants).
    Needs gamma >= 0 (the prune D >= d)."""
    b, i = wp.tid()
    o = object_points[i]
    n = object_normals[i]
    best = float(1.0e30)
    arg = int(0)
    best_sq = float(1.0e30)
    for k in range(hand_points.shape[1]):
        v = hand_points[b, k] - o
        d_sq = wp.dot(v, v)
        # D >= d (exp(gamma (1 - cos)) >= 1 for gamma >= 0): skip points no closer than the best D
        if d_sq < best_sq:
            dd = aligned_distance(hand_points[b, k], o, n, gamma)
            if dd < best:
                best = dd
                best_sq = dd * dd
                arg = k
    index_out[b, i] = arg


@wp.kernel
def contact_map_kernel(
    hand_points: wp.array2d(dtype=wp.vec3),
    object_points: wp.array(dtype=wp.vec3),
    object_normals: wp.array(dtype=wp.vec3),
    index: wp.array2d(dtype=int),
    gamma: float,
    sharpness: float,
    # outputs
    map_out: wp.array2d(dtype=float),
):
    """C(o) at the arg-min hand point. Launch dim (B, N); hand_points [B, P] (on the tape); index [B, N] from
    contact_argmin_kernel; map_out [B, N] (written, not accumulated). Gradients flow to hand_points."""
    b, i = wp.tid()
    h = hand_points[b, index[b, i]]
    map_out[b, i] = contact_value(aligned_distance(h, object_points[i], object_normals[i], gamma), sharpness)


@wp.kernel
def contact_error_kernel(
    contact_map: wp.array2d(dtype=float),
    target_map: wp.array2d(dtype=float),
    starts_per_target: int,
    loss: int,
    weight: float,
    # outputs
    energy_out: wp.array(dtype=float),
):
    """E_c = weight * mean_o err(C_b(o) - T_k(o)), k = b // starts_per_target (grasps are target-major).

    err: LOSS_L2 squared error, LOSS_L1 smoothed absolute error sqrt(x^2 + 1e-8) - 1e-4 (GenDexGrasp's code).
    Launch dim (B, N); contact_map [B, N] (contact_map_kernel); target_map [K, N]; energy_out [B] (accumulated).
    """
    b, i = wp.tid()
    x = contact_map[b, i] - target_map[b / starts_per_target, i]
    e = float(0.0)
    if loss == LOSS_L1:
        e = wp.sqrt(x * x + L1_SMOOTH * L1_SMOOTH) - L1_SMOOTH
    else:
        e = x * x
    wp.atomic_add(energy_out, b, weight * e / float(contact_map.shape[1]))


# ------------------------------------------------------------------------------- penetration (GenDexGrasp style)


@wp.kernel
def hand_object_penetration_kernel(
    points: wp.array2d(dtype=wp.vec3),
    closest: wp.array2d(dtype=wp.vec3),
    object_normal: wp.array2d(dtype=wp.vec3),
    margin: float,
    weight: float,
    # outputs
    energy_out: wp.array(dtype=float),
):
    """Hand in object: weight * sum_q relu(margin - (z - c) . n) (m), the signed distance of each hand collision
    sample z to the object (closest point c, outward normal n from kernels.matching.match_points_kernel, off the
    tape). Linear in the depth like GenDexGrasp's E_pen. Launch dim (B, Q); unmatched points (n = 0) skipped."""
    b, i = wp.tid()
    n = object_normal[b, i]
    if wp.length_sq(n) > 0.0:
        d = wp.dot(points[b, i] - closest[b, i], n)
        if d < margin:
            wp.atomic_add(energy_out, b, weight * (margin - d))


@wp.kernel
def object_hand_penetration_kernel(
    link_rot: wp.array2d(dtype=wp.mat33),
    link_pos: wp.array2d(dtype=wp.vec3),
    object_points: wp.array(dtype=wp.vec3),
    shapes: HandShapes,
    margin: float,
    weight: float,
    # outputs
    energy_out: wp.array(dtype=float),
):
    """Object in hand: weight * sum_{o, s} relu(margin - sdf_s(o)) over object points [N] and hand shapes
    (HandModel.shapes, link-culled). Launch dim (B, N); link_rot, link_pos [B, L] on the tape. Catches edges and
    corners between hand samples."""
    b, i = wp.tid()
    accumulate_hand_shapes(object_points[i], b, link_rot, link_pos, shapes, -1, SHAPES_LINEAR, margin, weight,
                           energy_out)


@wp.kernel
def select_best_kernel(
    energy: wp.array(dtype=float),
    starts_per_target: int,
    # outputs
    best_out: wp.array(dtype=int),
):
    """Index (into B) of the lowest-energy start of each target map. Launch dim K; energy [B]; best_out [K]."""
    k = wp.tid()
    s0 = k * starts_per_target
    best = s0
    for s in range(1, starts_per_target):
        e = energy[s0 + s]
        if e < energy[best] or not wp.isfinite(energy[best]):
            best = s0 + s
    best_out[k] = best


# ------------------------------------------------------------------------------------------------- launchers
def contact_argmin(hand_points, points, normals, gamma, index_out):
    """Arg-min hand point [B, N] of every object point (off the tape): the constant of the map's gradient."""
    wp.launch(contact_argmin_kernel, dim=index_out.shape, device=hand_points.device,
              inputs=[hand_points, points, normals, gamma], outputs=[index_out], record_tape=False)


def contact_values(hand_points, points, normals, index, gamma, sharpness, map_out):
    """Contact maps [B, N] at the given arg-mins (recorded on an active tape)."""
    wp.launch(contact_map_kernel, dim=map_out.shape, device=hand_points.device,
              inputs=[hand_points, points, normals, index, gamma, sharpness], outputs=[map_out])
