"""Barrier functions shared by the collision and joint-limit energies (Warp funcs, differentiable)."""

import warp as wp

# The log barrier is replaced by its quadratic Taylor expansion below d0 = BARRIER_KNEE * d_hat.
BARRIER_KNEE = wp.constant(0.1)


@wp.func
def barrier(d: float, d_hat: float) -> float:
    """IPC log barrier of a distance d (m, negative = penetration) with activation distance d_hat > 0.

        b(d) = -(d - d_hat)^2 log(d / d_hat)        for d0 < d < d_hat
        b(d) = 0                                    for d >= d_hat
        b(d) = b(d0) + b'(d0) e + 0.5 b''(d0) e^2   for d <= d0, e = d - d0, d0 = 0.1 d_hat

    The pure log barrier is infinite at d = 0 and undefined for d < 0, but optimisers start from penetrating
    poses, so below d0 it is continued by its second-order Taylor polynomial at d0: value, slope and
    curvature match at d0 (C2), it stays finite for any d (penetration included) and, since b'(d0) < 0 and
    b''(d0) > 0, keeps growing as d decreases. With L = log(0.1), r0 = d0 - d_hat:
        b(d0) = -r0^2 L,  b'(d0) = -2 r0 L - r0^2 / d0,  b''(d0) = -2 L - 4 r0 / d0 + r0^2 / d0^2.
    """
    if d >= d_hat:
        return 0.0
    d0 = BARRIER_KNEE * d_hat
    if d > d0:
        r = d - d_hat
        return -r * r * wp.log(d / d_hat)
    lk = wp.log(BARRIER_KNEE)
    r0 = d0 - d_hat
    b0 = -r0 * r0 * lk
    b1 = -2.0 * r0 * lk - r0 * r0 / d0
    b2 = -2.0 * lk - 4.0 * r0 / d0 + r0 * r0 / (d0 * d0)
    e = d - d0
    return b0 + b1 * e + 0.5 * b2 * e * e


@wp.func
def barrier_slope(d: float, d_hat: float) -> float:
    """db/dd of barrier(d, d_hat), piece by piece (for kernels that write their gradient themselves)."""
    if d >= d_hat:
        return 0.0
    d0 = BARRIER_KNEE * d_hat
    if d > d0:
        r = d - d_hat
        return -2.0 * r * wp.log(d / d_hat) - r * r / d
    lk = wp.log(BARRIER_KNEE)
    r0 = d0 - d_hat
    b1 = -2.0 * r0 * lk - r0 * r0 / d0
    b2 = -2.0 * lk - 4.0 * r0 / d0 + r0 * r0 / (d0 * d0)
    return b1 + b2 * (d - d0)


@wp.kernel
def barrier_kernel(
    d: wp.array(dtype=float),
    d_hat: float,
    # outputs
    value_out: wp.array(dtype=float),
):
    """Elementwise barrier of distances d [N] (tests and plots); value_out [N]."""
    i = wp.tid()
    value_out[i] = barrier(d[i], d_hat)
