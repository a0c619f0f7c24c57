"""Simulation helpers on mujoco_warp's batched data (no gradients): hold the object in place, track its worst drift.

Launchers `hold_object(...)` and `track_object(...)` launch the kernels with all their arrays.
"""

import warp as wp


@wp.kernel(enable_backward=False)
def hold_object_kernel(
    # Data in:
    fixed: wp.array2d(dtype=float),
    qadr: int,
    vadr: int,
    # Data out:
    qpos_out: wp.array2d(dtype=float),
    qvel_out: wp.array2d(dtype=float),
):
    """Put the object back at its pose and stop it, in every world. fixed [W, 7] (position, quaternion wxyz);
    qpos_out [W, nq], qvel_out [W, nv]: the free joint at qadr / vadr is overwritten."""
    w = wp.tid()
    for k in range(7):
        qpos_out[w, qadr + k] = fixed[w, k]
    for k in range(6):
        qvel_out[w, vadr + k] = 0.0


@wp.func
def _drift_of(qpos: wp.array2d(dtype=float), w: int, qadr: int, ref: wp.array2d(dtype=float), j: int):
    """Displacement (m) and rotation (rad) of world w's object (free joint at qadr) from ref[j] (position, wxyz)."""
    p = wp.vec3(qpos[w, qadr], qpos[w, qadr + 1], qpos[w, qadr + 2])
    d = wp.length(p - wp.vec3(ref[j, 0], ref[j, 1], ref[j, 2]))
    q = wp.vec4(qpos[w, qadr + 3], qpos[w, qadr + 4], qpos[w, qadr + 5], qpos[w, qadr + 6])
    q0 = wp.vec4(ref[j, 3], ref[j, 4], ref[j, 5], ref[j, 6])
    c = wp.abs(wp.dot(q, q0)) / wp.max(wp.length(q) * wp.length(q0), 1.0e-30)
    return wp.vec2(d, 2.0 * wp.acos(wp.clamp(c, 0.0, 1.0)))


@wp.kernel(enable_backward=False)
def track_object_kernel(
    # Data in:
    qpos: wp.array2d(dtype=float),
    qadr: int,
    ref: wp.array2d(dtype=float),
    # Data out:
    drift_out: wp.array(dtype=float),
    rotation_out: wp.array(dtype=float),
):
    """Worst object displacement (m) and rotation (rad) so far, per world. qpos [W, nq] (object free joint at
    qadr: position, quaternion wxyz); ref [W, 7] the reference pose; drift_out / rotation_out [W] keep their
    maximum (a NaN sample makes them NaN, so a diverged world fails)."""
    w = wp.tid()
    dv = _drift_of(qpos, w, qadr, ref, w)
    d = dv[0]
    a = dv[1]
    if d != d or a != a:  # NaN: the simulation diverged
        drift_out[w] = d
        rotation_out[w] = a
        return
    if d > drift_out[w]:
        drift_out[w] = d
    if a > rotation_out[w]:
        rotation_out[w] = a


def hold_object(qpos, qvel, fixed, qadr: int, vadr: int, device=None):
    """Launch hold_object_kernel over the worlds of qpos [W, nq] / qvel [W, nv] (fixed [W, 7])."""
    wp.launch(hold_object_kernel, dim=qpos.shape[0], inputs=[fixed, int(qadr), int(vadr)], outputs=[qpos, qvel],
              device=device)


def track_object(qpos, qadr: int, ref, drift, rotation, device=None):
    """Launch track_object_kernel over the worlds of qpos [W, nq] (ref [W, 7]; drift / rotation [W] updated)."""
    wp.launch(track_object_kernel, dim=qpos.shape[0], inputs=[qpos, int(qadr), ref], outputs=[drift, rotation],
              device=device)


# --- one world per grasp: the shake test's whole sequence run on the device (warpgrasp/sim/warp_queue.py) ----------
@wp.kernel(enable_backward=False)
def count_settled_contacts_kernel(
    # Data in:
    nacon: wp.array(dtype=int),
    contact_world: wp.array(dtype=int),
    contact_geom: wp.array(dtype=wp.vec2i),
    contact_dist: wp.array(dtype=float),
    geom_kind: wp.array(dtype=int),
    max_dist: float,
    world_grasp: wp.array(dtype=int),
    world_dir: wp.array(dtype=int),
    world_step: wp.array(dtype=int),
    # Data out:
    contact_count_out: wp.array(dtype=int),
):
    """Hand-object contacts within max_dist, per grasp, of the worlds whose step just taken was their first push
    step (its collision pass saw the settled state: what mj_forward at the settled state reports).
    geom_kind [ngeom]: 1 = hand, 2 = object, 0 = other."""
    c = wp.tid()
    if c >= nacon[0]:
        return
    w = contact_world[c]
    if world_dir[w] != 0 or world_step[w] != 0 or world_grasp[w] < 0:
        return
    g = contact_geom[c]
    if g[0] < 0 or g[1] < 0:
        return
    a = geom_kind[g[0]]
    b = geom_kind[g[1]]
    if a + b == 3 and a * b == 2 and contact_dist[c] <= max_dist:
        wp.atomic_add(contact_count_out, world_grasp[w], 1)


@wp.kernel(enable_backward=False)
def queue_sequencer_kernel(
    # Data in: the schedule of the approach and squeeze (segment s ends after seg_end[s] steps; its targets are
    # ctrl_from[p] + seg_frac[s] (ctrl_to[p] - ctrl_from[p]) of phase p = seg_phase[s])
    seg_end: wp.array(dtype=int),
    seg_phase: wp.array(dtype=int),
    seg_frac: wp.array(dtype=float),
    ctrl_from: wp.array3d(dtype=float),
    ctrl_to: wp.array3d(dtype=float),
    qpos_start: wp.array2d(dtype=float),
    push_force: wp.array3d(dtype=float),
    order: wp.array(dtype=int),
    n_order: wp.array(dtype=int),
    qadr: int,
    obj_body: int,
    n_push: int,
    n_check: int,
    limits: wp.vec3,  # max drift m, max rotation rad, max settle drift m
    min_contacts: int,
    ref_is_start: int,
    early_exit: int,
    steady: int,
    steady_k: int,
    steady_bars: wp.vec3,  # speed m/s, rate rad/s, margin
    dt: float,
    contact_count: wp.array(dtype=int),
    # Data in / out: per world, its grasp (-1 none), steps in the stage, direction (-1 before the pushes)
    world_grasp: wp.array(dtype=int),
    world_step: wp.array(dtype=int),
    world_dir: wp.array(dtype=int),
    world_ref: wp.array2d(dtype=float),
    world_start: wp.array2d(dtype=float),
    world_worst: wp.array2d(dtype=float),
    world_hist: wp.array3d(dtype=float),
    saved_qpos: wp.array2d(dtype=float),
    saved_qvel: wp.array2d(dtype=float),
    saved_qacc: wp.array2d(dtype=float),
    next_grasp: wp.array(dtype=int),
    done_count: wp.array(dtype=int),
    qpos: wp.array2d(dtype=float),
    qvel: wp.array2d(dtype=float),
    qacc_warmstart: wp.array2d(dtype=float),
    ctrl: wp.array2d(dtype=float),
    xfrc: wp.array2d(dtype=wp.spatial_vector),
    # Data out: per grasp
    drift_out: wp.array2d(dtype=float),
    rotation_out: wp.array2d(dtype=float),
    settle_drift_out: wp.array(dtype=float),
    settled_qpos_out: wp.array2d(dtype=float),
):
    """After every step, per world: advance its grasp through approach -> squeeze -> six pushes (each from the
    settled state, saved and restored: MuJoCo C's mj_get/setState), record the grasp's worst drift per window, and
    hand a finished world the next grasp of `order`. The rules are validate()'s (module docstring there), the
    steady-exit rule warpgrasp.sim.drift.SteadyExit's."""
    w = wp.tid()
    nq = qpos.shape[1]
    nv = qvel.shape[1]
    nu = ctrl.shape[1]
    nseg = seg_end.shape[0]
    g = world_grasp[w]
    finished = int(0)
    if g >= 0:
        s = world_step[w] + 1
        world_step[w] = s
        k = world_dir[w]
        if k < 0:
            if s < seg_end[nseg - 1]:  # targets of the segment the next step belongs to
                j = int(0)
                while seg_end[j] <= s:
                    j += 1
                p = seg_phase[j]
                f = seg_frac[j]
                for u in range(nu):
                    ctrl[w, u] = ctrl_from[p, g, u] + f * (ctrl_to[p, g, u] - ctrl_from[p, g, u])
            else:  # squeezed: settle checks, save the state, first push
                dv = _drift_of(qpos, w, qadr, world_start, w)
                settle_drift_out[g] = dv[0]
                ok = int(1)
                for i in range(nq):
                    settled_qpos_out[g, i] = qpos[w, i]
                    if not wp.isfinite(qpos[w, i]):
                        ok = 0
                if not (dv[0] < limits[2]):
                    ok = 0
                if ok == 0 and early_exit != 0:
                    finished = 1
                else:
                    for i in range(nq):
                        saved_qpos[w, i] = qpos[w, i]
                        if ref_is_start == 0 and i >= qadr and i < qadr + 7:
                            world_ref[w, i - qadr] = qpos[w, i]
                    for i in range(nv):
                        saved_qvel[w, i] = qvel[w, i]
                        saved_qacc[w, i] = qacc_warmstart[w, i]
                    if ref_is_start != 0:
                        for i in range(7):
                            world_ref[w, i] = world_start[w, i]
                    world_dir[w] = 0
                    world_step[w] = 0
                    world_worst[w, 0] = 0.0
                    world_worst[w, 1] = 0.0
                    xfrc[w, obj_body] = wp.spatial_vector(push_force[g, 0, 0], push_force[g, 0, 1],
                                                          push_force[g, 0, 2], 0.0, 0.0, 0.0)
        elif k == 0 and s == 1 and early_exit != 0 and contact_count[g] < min_contacts:
            finished = 1  # "no contact" (the host labels it); the pushes do not run
        elif s % n_check == 0 or s >= n_push:
            dv = _drift_of(qpos, w, qadr, world_ref, w)
            wd = world_worst[w, 0]
            wr = world_worst[w, 1]
            if wd == wd and not (dv[0] <= wd):  # larger or NaN (a NaN already kept stays)
                wd = dv[0]
            if wr == wr and not (dv[1] <= wr):
                wr = dv[1]
            world_worst[w, 0] = wd
            world_worst[w, 1] = wr
            failed = not (wd < limits[0] and wr < limits[1])
            n = s // n_check  # samples so far in this window
            slot = n % (steady_k + 1)
            for i in range(7):
                world_hist[w, slot, i] = qpos[w, qadr + i]
            at_rest = False
            if steady != 0 and not failed and n > steady_k and s < n_push:
                old = (n - steady_k) % (steady_k + 1)
                span = float(steady_k * n_check) * dt
                dm = _drift_of(qpos, w, qadr, world_hist[w], old)
                v = dm[0] / span
                r = dm[1] / span
                if v < steady_bars[0] and r < steady_bars[1]:
                    left = steady_bars[2] * float(n_push - s) * dt  # dv: the sample above, from the reference
                    at_rest = wp.max(wd, dv[0] + v * left) < limits[0] and wp.max(wr, dv[1] + r * left) < limits[1]
            if failed or at_rest or s >= n_push:
                drift_out[g, k] = wd
                rotation_out[g, k] = wr
                if (failed and early_exit != 0) or k == 5:
                    finished = 1
                else:  # the next direction, from the settled state
                    for i in range(nq):
                        qpos[w, i] = saved_qpos[w, i]
                    for i in range(nv):
                        qvel[w, i] = saved_qvel[w, i]
                        qacc_warmstart[w, i] = saved_qacc[w, i]
                    world_dir[w] = k + 1
                    world_step[w] = 0
                    world_worst[w, 0] = 0.0
                    world_worst[w, 1] = 0.0
                    xfrc[w, obj_body] = wp.spatial_vector(push_force[g, k + 1, 0], push_force[g, k + 1, 1],
                                                          push_force[g, k + 1, 2], 0.0, 0.0, 0.0)
    if finished != 0:
        wp.atomic_add(done_count, 0, 1)
        world_grasp[w] = -1
        g = -1
    if g < 0:  # an idle world takes the next grasp
        i = wp.atomic_add(next_grasp, 0, 1)
        if i < n_order[0]:
            g = order[i]
            world_grasp[w] = g
            world_step[w] = 0
            world_dir[w] = -1
            for j in range(nq):
                qpos[w, j] = qpos_start[g, j]
            for j in range(nv):
                qvel[w, j] = 0.0
                qacc_warmstart[w, j] = 0.0
            for j in range(7):
                world_start[w, j] = qpos_start[g, qadr + j]
            p = seg_phase[0]
            f = seg_frac[0]
            for u in range(nu):
                ctrl[w, u] = ctrl_from[p, g, u] + f * (ctrl_to[p, g, u] - ctrl_from[p, g, u])
            xfrc[w, obj_body] = wp.spatial_vector(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        else:  # nothing left: the world idles unpushed
            world_grasp[w] = -1
            xfrc[w, obj_body] = wp.spatial_vector(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
