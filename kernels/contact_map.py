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

import numpy as np
import warp as wp

from .energies import launch_object_hand
from .hand_shapes import SHAPES_LINEAR, HandShapes, accumulate_hand_shapes, in_box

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
    """Arg-min hand point of D(o) for every (grasp, object point), brute force over P. Launch dim (B, N);
    hand_points [B, P] (object frame); object_points, object_normals [N]; index_out [B, N] indices into P. Off
    the tape (constants). Needs gamma >= 0 (the prune D >= d). The reference of contact_argmin_grouped_kernel."""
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


# Slack of the group prune: a group is skipped only when its bound exceeds the best D by this relative amount, far
# above float32 rounding, so no point that could be the (first-index) minimum is ever skipped.
GROUP_PRUNE_SLACK = wp.constant(1.0e-4)
GROUP_RADIUS_SLACK = wp.constant(1.0e-6)  # m added to every group radius


@wp.kernel(enable_backward=False)
def group_spheres_kernel(
    hand_points: wp.array2d(dtype=wp.vec3),
    group_start: wp.array(dtype=int),
    # outputs
    sphere_out: wp.array2d(dtype=wp.vec4),
):
    """Bounding sphere (centroid, radius + GROUP_RADIUS_SLACK) of each group of consecutive hand points. Launch dim
    (B, G); hand_points [B, P]; group_start [G + 1] (group g = points group_start[g] .. group_start[g + 1] - 1);
    sphere_out [B, G] vec4(centre m, radius m)."""
    b, g = wp.tid()
    a = group_start[g]
    e = group_start[g + 1]
    c = wp.vec3(0.0)
    for k in range(a, e):
        c += hand_points[b, k]
    c = c / float(wp.max(e - a, 1))
    r = float(0.0)
    for k in range(a, e):
        r = wp.max(r, wp.length(hand_points[b, k] - c))
    sphere_out[b, g] = wp.vec4(c[0], c[1], c[2], r + GROUP_RADIUS_SLACK)


@wp.func
def group_lower_bound(sphere: wp.vec4, o: wp.vec3, n: wp.vec3, gamma: float, best: float) -> float:
    """A lower bound of D(o) over every hand point inside sphere (centre, radius): with v = centre - o,
    dmin = |v| - r, dmax = |v| + r and t_max = <v, n> + r >= <h - o, n>,
        cos <= t_max / dmin when 0 <= t_max < dmin,   cos <= t_max / dmax when t_max < 0,
    so D >= dmin exp(gamma (1 - t_max / dmin)) or dmin exp(gamma (1 - t_max / dmax)) (dmin when t_max >= dmin).
    Returns dmin alone when that already exceeds best (no exp needed)."""
    c = wp.vec3(sphere[0], sphere[1], sphere[2])
    r = sphere[3]
    v = c - o
    dc = wp.length(v)
    dmin = dc - r
    if dmin <= 0.0:
        return 0.0
    t = wp.dot(v, n) + r
    if t >= dmin or dmin > best:
        return dmin
    if t >= 0.0:
        return dmin * wp.exp(gamma * (1.0 - t / dmin))
    return dmin * wp.exp(gamma * (1.0 - t / (dc + r)))


@wp.kernel(enable_backward=False)
def contact_argmin_grouped_kernel(
    hand_points: wp.array2d(dtype=wp.vec3),
    group_start: wp.array(dtype=int),
    spheres: wp.array2d(dtype=wp.vec4),
    object_points: wp.array(dtype=wp.vec3),
    object_normals: wp.array(dtype=wp.vec3),
    gamma: float,
    warm: int,
    # outputs
    index_out: wp.array2d(dtype=int),
):
    """contact_argmin_kernel with the hand points in groups (a link's samples): the same index (the first one of
    the minimum of D(o)) without visiting most points. It starts from one point's D as the best: with warm != 0
    the index already in index_out (the previous step's arg-min, which the hand has barely moved from), else a
    point of the group with the lowest bound. Then every group whose bound (group_lower_bound) can beat the best
    is searched, points no nearer than the best skipped, ties to the lower index; the result does not depend on
    the start. Launch dim (B, N); hand_points [B, P]; group_start [G + 1]; spheres [B, G] (group_spheres_kernel
    at these hand points); object_points, object_normals [N]; index_out [B, N] (read when warm, written). Off
    the tape. Needs gamma >= 0."""
    b, i = wp.tid()
    o = object_points[i]
    n = object_normals[i]
    G = spheres.shape[1]
    P = hand_points.shape[1]
    arg = int(0)
    if warm != 0:
        arg = wp.clamp(index_out[b, i], 0, P - 1)
    else:
        lowest = float(1.0e30)
        for g in range(G):
            lb = group_lower_bound(spheres[b, g], o, n, gamma, lowest)
            if lb < lowest:
                lowest = lb
                arg = group_start[g]
    best = aligned_distance(hand_points[b, arg], o, n, gamma)
    behind = wp.exp(2.0 * gamma)  # D^2 >= e^(2 gamma) d^2 for a point behind o (cos <= 0)
    ahead = (1.0 + gamma) * (1.0 + gamma)
    for g in range(G):
        sphere = spheres[b, g]
        v = wp.vec3(sphere[0], sphere[1], sphere[2]) - o
        bound = best * (1.0 + GROUP_PRUNE_SLACK) + GROUP_RADIUS_SLACK
        reach = bound + sphere[3]
        if wp.dot(v, v) > reach * reach:  # the whole group is farther than the best D (D >= d)
            continue
        if group_lower_bound(sphere, o, n, gamma, best) * (1.0 - GROUP_PRUNE_SLACK) > best:
            continue
        for k in range(group_start[g], group_start[g + 1]):
            h = hand_points[b, k]
            w = h - o
            d_sq = wp.dot(w, w)
            if d_sq > bound * bound:  # D >= d
                continue
            # cheap bounds before the exp: cos <= 0 gives D >= e^gamma d; else exp(x) >= 1 + x gives
            # D >= (1 + gamma) d - gamma t with t = <h - o, n> > 0
            t = wp.dot(w, n)
            if t <= 0.0:
                if d_sq * behind > bound * bound:
                    continue
            else:
                q = bound + gamma * t
                if d_sq * ahead > q * q:
                    continue
            dd = aligned_distance(h, o, n, gamma)
            if dd < best or (dd == best and k < arg):
                best = dd
                arg = k
                bound = best * (1.0 + GROUP_PRUNE_SLACK) + GROUP_RADIUS_SLACK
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
    link_spheres: wp.array2d(dtype=wp.vec4),
    object_points: wp.array(dtype=wp.vec3),
    shapes: HandShapes,
    hand_lo: wp.array(dtype=wp.vec3),
    hand_hi: wp.array(dtype=wp.vec3),
    margin: float,
    weight: float,
    # outputs
    energy_out: wp.array(dtype=float),
):
    """Object in hand: weight * sum_{o, s} relu(margin - sdf_s(o)) over object points [N] and hand shapes
    (HandModel.shapes, link-culled). Launch dim (B, N); link_rot, link_pos [B, L] on the tape; hand_lo, hand_hi
    [B] the hands' boxes (hand_box_kernel with this margin): points outside skip the loop over the links (they
    add nothing). Catches edges and corners between hand samples."""
    b, i = wp.tid()
    x = object_points[i]
    if in_box(x, hand_lo[b], hand_hi[b]):
        accumulate_hand_shapes(x, b, link_rot, link_pos, link_spheres, shapes, -1, SHAPES_LINEAR, margin, weight,
                               energy_out)


def launch_object_hand_penetration(link_rot, link_pos, object_points, shapes, hand_lo, hand_hi, margin, weight,
                                   energy_out, scratch):
    """object_hand_penetration_kernel's energy and gradient in one pass (energies.launch_object_hand,
    SHAPES_LINEAR; scratch: energies.barrier_scratch(B, L))."""
    launch_object_hand(SHAPES_LINEAR, link_rot, link_pos, object_points, shapes, hand_lo, hand_hi, margin, weight,
                       energy_out, scratch)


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
GROUP_SIZE = 32  # hand points per group of the grouped arg-min at most (a link's samples: 32 on the shipped hands)


def group_starts(labels, max_size: int = GROUP_SIZE) -> np.ndarray:
    """Starts int32 [G + 1] of the groups of contact_argmin_grouped_kernel for points labelled labels [P] (their
    links): runs of equal labels, each cut into pieces of at most max_size consecutive points (tight spheres)."""
    labels = np.asarray(labels).reshape(-1)
    runs = np.concatenate([[0], np.flatnonzero(np.diff(labels)) + 1, [len(labels)]]) if len(labels) else [0, 0]
    starts = [k for a, b in zip(runs[:-1], runs[1:]) for k in range(int(a), int(b), max_size)]
    return np.asarray(starts + [len(labels)], dtype=np.int32)


def contact_argmin(hand_points, points, normals, gamma, index_out, group_start=None, spheres=None,
                   warm: bool = False):
    """Arg-min hand point [B, N] of every object point (off the tape): the constant of the map's gradient.

    group_start: int [G + 1], the hand points in G groups of consecutive indices (group_starts): the grouped
    search, same indices as the brute force, most points never visited; spheres: a vec4 [B, G] buffer for the
    groups' bounds (allocated when None); warm: index_out holds valid indices (the last arg-min) to start from.
    Without group_start: the brute force over all P points."""
    d = hand_points.device
    if group_start is None:
        wp.launch(contact_argmin_kernel, dim=index_out.shape, device=d,
                  inputs=[hand_points, points, normals, gamma], outputs=[index_out], record_tape=False)
        return
    B, G = hand_points.shape[0], group_start.shape[0] - 1
    if spheres is None:
        spheres = wp.empty((B, G), dtype=wp.vec4, device=d)
    wp.launch(group_spheres_kernel, dim=(B, G), device=d, inputs=[hand_points, group_start], outputs=[spheres],
              record_tape=False)
    wp.launch(contact_argmin_grouped_kernel, dim=index_out.shape, device=d,
              inputs=[hand_points, group_start, spheres, points, normals, gamma, int(bool(warm))], outputs=[index_out],
              record_tape=False)


def contact_values(hand_points, points, normals, index, gamma, sharpness, map_out):
    """Contact maps [B, N] at the given arg-mins (recorded on an active tape)."""
    wp.launch(contact_map_kernel, dim=map_out.shape, device=hand_points.device,
              inputs=[hand_points, points, normals, index, gamma, sharpness], outputs=[map_out])


def contact_error(contact_map, target_map, starts_per_target, loss, weight, energy_out):
    """E_c [B] of contact_error_kernel, accumulated into energy_out (recorded on an active tape; gradients flow to
    both contact_map [B, N] and target_map [K, N])."""
    wp.launch(contact_error_kernel, dim=contact_map.shape, device=contact_map.device,
              inputs=[contact_map, target_map, int(starts_per_target), int(loss), float(weight)],
              outputs=[energy_out])
