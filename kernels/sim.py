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
    p = wp.vec3(qpos[w, qadr], qpos[w, qadr + 1], qpos[w, qadr + 2])
    p0 = wp.vec3(ref[w, 0], ref[w, 1], ref[w, 2])
    d = wp.length(p - p0)
    q = wp.vec4(qpos[w, qadr + 3], qpos[w, qadr + 4], qpos[w, qadr + 5], qpos[w, qadr + 6])
    q0 = wp.vec4(ref[w, 3], ref[w, 4], ref[w, 5], ref[w, 6])
    c = wp.abs(wp.dot(q, q0)) / wp.max(wp.length(q) * wp.length(q0), 1.0e-30)
    a = 2.0 * wp.acos(wp.clamp(c, 0.0, 1.0))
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
