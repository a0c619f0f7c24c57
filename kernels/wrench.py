"""Wrench resistance of grasps (no gradients): can contact forces inside the friction cones, within the hand's joint
torques, hold the object against a push along each of six test directions (+x, -x, +y, -y, +z, -z)?

Contacts are per link (warpgrasp.checks): the mean object point and the mean outward object normal of the link's
samples in contact. Each contact's soft-finger cone (sliding friction mu, torsional friction mu_t, MuJoCo's condim 4)
is linearised by GENERATORS unit-normal-force wrenches on the object: FRICTION_EDGES sliding edges
-n + mu (cos t u + sin t v) and two torsional ones, -n with a moment +-mu_t (-n). The polytope lies inside the elliptic
cone, so the test is conservative.

Per grasp b and direction d one small problem is solved by projected coordinate descent over the generator weights
lambda >= 0 (one Newton step per coordinate, clipped at 0; the objective is convex and piecewise quadratic):

    min  |G lambda + w_d|^2 / F^2  +  sum_j relu(|tau_j(lambda)| - tau_max_j)^2 / tau_max_j^2

w_d: the push (force F along d at the centre of mass, no moment), torques scaled by 1 / length; G: the generators'
wrenches about the centre of mass; tau_j: the torque (revolute, N m) or force (prismatic, N) that joint j's drive
must hold, summed over the contacts below it on the kinematic chain. residual_out = |G lambda + w_d| / F (scaled the
same way) and violation_out = max_j relu(|tau_j| - tau_max_j) / tau_max_j after `sweeps` sweeps; the launcher says how
they become a score.
"""

import warp as wp

FRICTION_EDGES = wp.constant(8)
GENERATORS = wp.constant(10)  # FRICTION_EDGES sliding edges + 2 torsional
JOINT_PRISMATIC = wp.constant(2)  # HandModel.joint_type


@wp.func
def push_direction(d: int) -> wp.vec3:
    """Test direction d of +x, -x, +y, -y, +z, -z (the shake test's order)."""
    s = wp.where(d % 2 == 0, 1.0, -1.0)
    axis = d // 2
    return wp.vec3(wp.where(axis == 0, s, 0.0), wp.where(axis == 1, s, 0.0), wp.where(axis == 2, s, 0.0))


@wp.func
def tangent_u(n: wp.vec3) -> wp.vec3:
    """A unit vector orthogonal to the unit vector n."""
    a = wp.where(wp.abs(n[0]) < 0.9, wp.vec3(1.0, 0.0, 0.0), wp.vec3(0.0, 1.0, 0.0))
    return wp.normalize(wp.cross(n, a))


@wp.func
def generator_force(n: wp.vec3, u: wp.vec3, mu: float, k: int) -> wp.vec3:
    """Force on the object (N per N of normal force) of generator k of a contact with outward object normal n."""
    f = -n
    if k < FRICTION_EDGES:
        t = 2.0 * wp.pi * float(k) / float(FRICTION_EDGES)
        v = wp.cross(n, u)
        f = f + mu * (wp.cos(t) * u + wp.sin(t) * v)
    return f


@wp.func
def generator_moment(n: wp.vec3, mu_t: float, k: int) -> wp.vec3:
    """Pure moment on the object (N m per N of normal force) of generator k: the torsional friction ones."""
    if k < FRICTION_EDGES:
        return wp.vec3(0.0)
    s = wp.where(k == FRICTION_EDGES, 1.0, -1.0)
    return -s * mu_t * n


@wp.func
def joint_load(kind: int, axis: wp.vec3, origin: wp.vec3, p: wp.vec3, f: wp.vec3, m: wp.vec3) -> float:
    """Torque (N m, revolute) or force (N, prismatic) on a joint from force f at p plus moment m on its subtree."""
    if kind == JOINT_PRISMATIC:
        return wp.dot(axis, f)
    return wp.dot(axis, wp.cross(p - origin, f) + m)


@wp.kernel(enable_backward=False)
def link_contacts_kernel(
    # Data in:
    sample_count: wp.array2d(dtype=int),
    normal_sum: wp.array2d(dtype=wp.vec3),
    point_sum: wp.array2d(dtype=wp.vec3),
    # Data out:
    contact_point_out: wp.array2d(dtype=wp.vec3),
    contact_normal_out: wp.array2d(dtype=wp.vec3),
):
    """Per grasp and link [B, L]: the mean object point (m) and the unit mean outward normal of the link's samples
    in contact (sample_count > 0; untouched links and a zero normal sum give zeros)."""
    b, l = wp.tid()
    c = sample_count[b, l]
    if c == 0:
        return
    s = normal_sum[b, l]
    if wp.length(s) < 1e-9:
        return
    contact_point_out[b, l] = point_sum[b, l] / float(c)
    contact_normal_out[b, l] = wp.normalize(s)


@wp.kernel(enable_backward=False)
def joint_frames_kernel(
    # Model:
    joint_parent: wp.array(dtype=int),
    joint_origin_rot: wp.array(dtype=wp.mat33),
    joint_origin_pos: wp.array(dtype=wp.vec3),
    joint_axis: wp.array(dtype=wp.vec3),
    # Data in:
    link_rot: wp.array2d(dtype=wp.mat33),
    link_pos: wp.array2d(dtype=wp.vec3),
    # Data out:
    axis_out: wp.array2d(dtype=wp.vec3),
    origin_out: wp.array2d(dtype=wp.vec3),
):
    """World (object-frame) axis and origin of every joint [B, J]: the joint frame sits at joint_origin in its
    parent link's frame and moves about (or along) joint_axis there."""
    b, j = wp.tid()
    P = joint_parent[j]
    R = link_rot[b, P]
    axis_out[b, j] = wp.normalize(R * (joint_origin_rot[j] * joint_axis[j]))
    origin_out[b, j] = link_pos[b, P] + R * joint_origin_pos[j]


@wp.kernel(enable_backward=False)
def wrench_resistance_kernel(
    # Model:
    chain_joint: wp.array2d(dtype=int),
    joint_type: wp.array(dtype=int),
    # Data in:
    sample_count: wp.array2d(dtype=int),
    contact_point: wp.array2d(dtype=wp.vec3),
    contact_normal: wp.array2d(dtype=wp.vec3),
    joint_axis_w: wp.array2d(dtype=wp.vec3),
    joint_origin_w: wp.array2d(dtype=wp.vec3),
    torque_limit: wp.array2d(dtype=float),
    com: wp.vec3,
    push_force: float,
    length: float,
    mu: float,
    mu_t: float,
    sweeps: int,
    # Scratch (zeroed):
    lam: wp.array3d(dtype=float),
    tau: wp.array3d(dtype=float),
    # Data out:
    residual_out: wp.array2d(dtype=float),
    violation_out: wp.array2d(dtype=float),
):
    """Launch (B, 6). chain_joint [L, K]: the moving joints between link l and the root (-1 padded); joint_type [J];
    sample_count, contact_point, contact_normal [B, L] (link_contacts_kernel); joint_axis_w, joint_origin_w,
    torque_limit [B, J] (N m or N); lam [B, 6, L * GENERATORS] and tau [B, 6, J] zeroed scratch;
    residual_out, violation_out [B, 6] (module docstring)."""
    b, d = wp.tid()
    L = sample_count.shape[1]
    K = chain_joint.shape[1]
    inv_l2 = 1.0 / (length * length)
    inv_f2 = 1.0 / (push_force * push_force)
    r_f = push_force * push_direction(d)  # net force on the object (push + contacts), N
    r_m = wp.vec3(0.0)  # net moment about the centre of mass, N m
    for sweep in range(sweeps):
        for l in range(L):
            if sample_count[b, l] == 0:
                continue
            n = contact_normal[b, l]
            if wp.length(n) < 0.5:
                continue
            p = contact_point[b, l]
            u = tangent_u(n)
            for k in range(GENERATORS):
                gf = generator_force(n, u, mu, k)
                gm_own = generator_moment(n, mu_t, k)
                gm = wp.cross(p - com, gf) + gm_own
                grad = 2.0 * (wp.dot(gf, r_f) + wp.dot(gm, r_m) * inv_l2) * inv_f2
                curv = 2.0 * (wp.dot(gf, gf) + wp.dot(gm, gm) * inv_l2) * inv_f2
                for i in range(K):
                    j = chain_joint[l, i]
                    if j >= 0:
                        c = joint_load(joint_type[j], joint_axis_w[b, j], joint_origin_w[b, j], p, gf, gm_own)
                        lim = torque_limit[b, j]
                        t = tau[b, d, j]
                        excess = wp.abs(t) - lim
                        if excess > 0.0:
                            grad += 2.0 * excess * wp.sign(t) * c / (lim * lim)
                        curv += 2.0 * c * c / (lim * lim)
                idx = l * GENERATORS + k
                old = lam[b, d, idx]
                new = wp.max(0.0, old - grad / curv)
                delta = new - old
                if delta != 0.0:
                    lam[b, d, idx] = new
                    r_f = r_f + delta * gf
                    r_m = r_m + delta * gm
                    for i in range(K):
                        j = chain_joint[l, i]
                        if j >= 0:
                            c = joint_load(joint_type[j], joint_axis_w[b, j], joint_origin_w[b, j], p, gf, gm_own)
                            tau[b, d, j] = tau[b, d, j] + delta * c
    residual_out[b, d] = wp.sqrt((wp.dot(r_f, r_f) + wp.dot(r_m, r_m) * inv_l2) * inv_f2)
    worst = float(0.0)
    for j in range(tau.shape[2]):
        lim = torque_limit[b, j]
        worst = wp.max(worst, (wp.abs(tau[b, d, j]) - lim) / lim)
    violation_out[b, d] = worst


# ------------------------------------------------------------------------------------------------- launchers
def solve_wrench_resistance(device, sample_count, contact_point, contact_normal, chain_joint, joint_type, joint_axis_w,
                            joint_origin_w, torque_limit, com, push_force, length, mu, mu_t, sweeps, residual_out,
                            violation_out):
    """wrench_resistance_kernel over contact slots [B, C] (module docstring): residual_out, violation_out [B, 6].

    sample_count [B, C] int (0: no contact in the slot), contact_point, contact_normal [B, C] vec3 (unit, outward);
    chain_joint [C, K] int, joint_type [J] int, joint_axis_w, joint_origin_w [B, J] vec3, torque_limit [B, J] float
    (N m / N, > 0); com: 3 floats (m); push_force N; length m; mu, mu_t (m); sweeps.
    """
    B, C = sample_count.shape
    J = torque_limit.shape[1]
    lam = wp.zeros((B, 6, C * GENERATORS), dtype=float, device=device)
    tau = wp.zeros((B, 6, J), dtype=float, device=device)
    wp.launch(wrench_resistance_kernel, dim=(B, 6), device=device,
              inputs=[chain_joint, joint_type, sample_count, contact_point, contact_normal, joint_axis_w,
                      joint_origin_w, torque_limit, wp.vec3(*[float(c) for c in com]), float(push_force), float(length),
                      float(mu), float(mu_t), int(sweeps), lam, tau], outputs=[residual_out, violation_out])


def grasp_wrench_resistance(hand, link_rot, link_pos, sample_count, normal_sum, point_sum, chain_joint, torque_limit,
                            com, push_force, length, mu, mu_t, sweeps, residual_out, violation_out):
    """The test on posed hands, one contact per link: link_rot, link_pos [B, L] (FK); sample_count [B, L] int,
    normal_sum, point_sum [B, L] vec3 (checks.links_in_contact); chain_joint [L, K] int (the moving joints between
    each link and the root); torque_limit [B, J]; the rest as solve_wrench_resistance. Outputs [B, 6]."""
    B, L = sample_count.shape
    J = hand.joint_parent.shape[0]
    dev = hand.device
    point = wp.zeros((B, L), dtype=wp.vec3, device=dev)
    normal = wp.zeros((B, L), dtype=wp.vec3, device=dev)
    wp.launch(link_contacts_kernel, dim=(B, L), device=dev, inputs=[sample_count, normal_sum, point_sum],
              outputs=[point, normal])
    axis = wp.zeros((B, J), dtype=wp.vec3, device=dev)
    origin = wp.zeros((B, J), dtype=wp.vec3, device=dev)
    wp.launch(joint_frames_kernel, dim=(B, J), device=dev,
              inputs=[hand.joint_parent, hand.joint_origin_rot, hand.joint_origin_pos, hand.joint_axis, link_rot,
                      link_pos], outputs=[axis, origin])
    solve_wrench_resistance(dev, sample_count, point, normal, chain_joint, hand.joint_type, axis, origin, torque_limit,
                            com, push_force, length, mu, mu_t, sweeps, residual_out, violation_out)
