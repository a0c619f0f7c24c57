"""Optimiser steps for batched grasp vectors, all on the device (no host round trip, graph-capturable)."""

import warp as wp

from .kinematics import rotation_from_r6


@wp.kernel
def increment_kernel(counter: wp.array(dtype=int)):
    """counter[0] += 1 (the Adam step number lives on the device so a captured graph can replay it)."""
    counter[0] = counter[0] + 1


@wp.kernel
def adam_step_kernel(
    grad: wp.array2d(dtype=float),
    lr: wp.array(dtype=float),
    lower: wp.array(dtype=float),
    upper: wp.array(dtype=float),
    active: wp.array(dtype=int),
    counter: wp.array(dtype=int),
    beta1: float,
    beta2: float,
    eps: float,
    clip: float,
    decay: float,
    # outputs
    pose_out: wp.array2d(dtype=float),
    m_out: wp.array2d(dtype=float),
    v_out: wp.array2d(dtype=float),
):
    """Adam on pose [B, D] with a learning rate per column (translation, rotation, joint groups), gradients
    clipped to [-clip, clip], the rate decayed by decay^t, joints projected into [lower, upper] [D].
    Grasps with active[b] == 0 stay where they are."""
    b, k = wp.tid()
    if active[b] == 0:
        return
    g = wp.clamp(grad[b, k], -clip, clip)
    if not wp.isfinite(g):
        g = 0.0
    t = float(counter[0])
    m = beta1 * m_out[b, k] + (1.0 - beta1) * g
    v = beta2 * v_out[b, k] + (1.0 - beta2) * g * g
    m_out[b, k] = m
    v_out[b, k] = v
    m_hat = m / (1.0 - wp.pow(beta1, t))
    v_hat = v / (1.0 - wp.pow(beta2, t))
    step = lr[k] * wp.pow(decay, t) * m_hat / (wp.sqrt(v_hat) + eps)
    pose_out[b, k] = wp.clamp(pose_out[b, k] - step, lower[k], upper[k])


@wp.kernel
def orthonormalize_r6_kernel(pose_out: wp.array2d(dtype=float)):
    """Re-orthonormalise the r6 columns after a step so they stay well conditioned (same rotation)."""
    b = wp.tid()
    R = rotation_from_r6(wp.vec3(pose_out[b, 3], pose_out[b, 4], pose_out[b, 5]),
                         wp.vec3(pose_out[b, 6], pose_out[b, 7], pose_out[b, 8]))
    for i in range(3):
        pose_out[b, 3 + i] = R[i, 0]
        pose_out[b, 6 + i] = R[i, 1]
