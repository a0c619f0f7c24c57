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
from .geometry import SHAPE_MESH, shape_sdf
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


@wp.func
def mesh_closest_point(mesh: wp.uint64, p: wp.vec3, max_dist: float) -> wp.vec4:
    """Closest point on a shape mesh to p (xyz, shape frame) and the side of p (w: +1 outside, -1 inside,
    0 when nothing lies within max_dist). Its custom adjoint is zero: the closest point is a constant."""
    q = wp.mesh_query_point_sign_winding_number(mesh, p, max_dist)
    if q.result:
        c = wp.mesh_eval_position(mesh, q.face, q.u, q.v)
        return wp.vec4(c[0], c[1], c[2], q.sign)
    return wp.vec4(0.0)


@wp.func_grad(mesh_closest_point)
def adj_mesh_closest_point(mesh: wp.uint64, p: wp.vec3, max_dist: float, adj_ret: wp.vec4):
    # Stop the gradient: d = sign |p - c| with c fixed has the exact SDF gradient sign (p - c) / |p - c|.
    pass


@wp.func
def hand_shape_distance(kind: int, size: wp.vec3, mesh: wp.uint64, p: wp.vec3, max_dist: float) -> float:
    """Signed distance (m) of p (shape frame) to one hand shape; meshes use a constant closest point and give
    max_dist when nothing lies within it."""
    if kind == SHAPE_MESH:
        c = mesh_closest_point(mesh, p, max_dist)
        if c[3] == 0.0:
            return max_dist
        return c[3] * wp.length(p - wp.vec3(c[0], c[1], c[2]))
    return shape_sdf(kind, size, mesh, p, max_dist)


@wp.func
def near_link(x: wp.vec3, link_R: wp.mat33, link_t: wp.vec3, centre: wp.vec3, radius: float, margin: float) -> bool:
    """Whether x lies within margin of a link's bounding sphere (radius < 0: the link has no shapes)."""
    if radius < 0.0:
        return False
    return wp.length(x - (link_t + link_R * centre)) <= radius + margin


@wp.func
def posed_shape_barrier(
    x: wp.vec3,
    link_R: wp.mat33,
    link_t: wp.vec3,
    shape_R: wp.mat33,
    shape_t: wp.vec3,
    kind: int,
    size: wp.vec3,
    mesh: wp.uint64,
    bound: float,
    d_hat: float,
) -> float:
    """barrier(sdf) of a world point x against one shape of a posed link; 0 without an SDF query when the
    shape's bound sphere is farther than d_hat."""
    if wp.length(x - (link_t + link_R * shape_t)) > bound + d_hat:
        return 0.0
    p = wp.transpose(shape_R) * (wp.transpose(link_R) * (x - link_t) - shape_t)
    # 2 * bound + d_hat reaches the surface from any point of the bound sphere, inside or out.
    return barrier(hand_shape_distance(kind, size, mesh, p, 2.0 * bound + d_hat), d_hat)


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
    d_hat: float,
    weight: float,
    # outputs
    energy_out: wp.array(dtype=float),
):
    """Object -> hand penetration: weight * sum_{o, s} b(sdf_s(o); d_hat) over object samples and hand shapes.

    Launch dim (B, N); link_rot, link_pos [B, L] (from forward_kinematics, on the tape); object_points [N];
    shape_* [S] and link_* [L] (HandModel.shape_inputs; whole links are culled by their bounding spheres
    first). Catches object features (edges, corners) poking between hand samples.
    """
    b, i = wp.tid()
    o = object_points[i]
    for link in range(link_bound_radius.shape[0]):
        if near_link(o, link_rot[b, link], link_pos[b, link], link_bound_centre[link], link_bound_radius[link], d_hat):
            for s in range(link_shape_start[link], link_shape_start[link + 1]):
                e = posed_shape_barrier(o, link_rot[b, link], link_pos[b, link], shape_rot[s], shape_pos[s],
                                        shape_type[s], shape_size[s], shape_mesh[s], shape_bound_radius[s], d_hat)
                if e > 0.0:
                    wp.atomic_add(energy_out, b, weight * e)


@wp.kernel
def self_collision_barrier_kernel(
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
    d_hat: float,
    weight: float,
    # outputs
    energy_out: wp.array(dtype=float),
):
    """Finger self-collision: weight * sum_{q, s} b(sdf_s(z_q); d_hat) for pair_mask[link(q), link(s)] != 0.

    Launch dim (B, Q); points z [B, Q] (world hand collision samples) with point_link [Q] (collision_link);
    link_rot, link_pos [B, L]; pair_mask int [L, L] built by the caller (1 = check; leave the diagonal and
    touching neighbours 0); shape_* [S]. d_hat is the hand's self_threshold.
    """
    b, i = wp.tid()
    x = points[b, i]
    la = point_link[i]
    for link in range(link_bound_radius.shape[0]):
        if pair_mask[la, link] != 0:
            if near_link(x, link_rot[b, link], link_pos[b, link], link_bound_centre[link], link_bound_radius[link],
                         d_hat):
                for s in range(link_shape_start[link], link_shape_start[link + 1]):
                    e = posed_shape_barrier(x, link_rot[b, link], link_pos[b, link], shape_rot[s], shape_pos[s],
                                            shape_type[s], shape_size[s], shape_mesh[s], shape_bound_radius[s],
                                            d_hat)
                    if e > 0.0:
                        wp.atomic_add(energy_out, b, weight * e)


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
