"""Worst-drift bookkeeping of a push window: the object's displacement and rotation from a reference pose, kept as
the maximum over every sample of the window (an object pushed out and back is caught), with NaN (a diverged
simulation) sticking. The mujoco_warp backend runs the same rule on the device (kernels/sim.py track_object)."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["WorstDrift", "quat_angle"]


def quat_angle(q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Angle (rad) between unit quaternions (same convention), batched on the last axis."""
    n = np.linalg.norm(q0, axis=-1) * np.linalg.norm(q1, axis=-1)
    d = np.abs(np.sum(q0 * q1, axis=-1)) / np.maximum(n, 1e-30)
    return 2.0 * np.arccos(np.clip(d, 0.0, 1.0))


class WorstDrift:
    """Worst displacement / rotation of n objects over a window.

    ref_pos [n, 3] m and ref_quat [n, 4] (w, x, y, z): the reference poses; max_drift m / max_rotation rad: the
    limits. `update(pos, quat)` takes one sample ([n, 3], [n, 4]) and returns `failed` [n]."""

    def __init__(self, ref_pos, ref_quat, max_drift: float, max_rotation: float):
        self.ref_pos = np.atleast_2d(np.asarray(ref_pos, dtype=np.float64))
        self.ref_quat = np.atleast_2d(np.asarray(ref_quat, dtype=np.float64))
        self.max_drift, self.max_rotation = float(max_drift), float(max_rotation)
        n = len(self.ref_pos)
        self.drift = np.zeros(n)  # m, worst so far
        self.rotation = np.zeros(n)  # rad, worst so far
        self.samples = 0

    def update(self, pos, quat) -> np.ndarray:
        d = np.linalg.norm(np.atleast_2d(pos) - self.ref_pos, axis=-1)
        a = quat_angle(np.atleast_2d(quat), self.ref_quat)
        self.drift = np.maximum(self.drift, d)  # np.maximum propagates NaN: a diverged sample fails for good
        self.rotation = np.maximum(self.rotation, a)
        self.samples += 1
        return self.failed

    def update_qpos(self, qpos, adr: int) -> bool:
        """One sample of a single object (n = 1) read from a MuJoCo qpos at the free joint's address `adr`;
        returns failed. The same rule as update() in plain floats (a push window samples it every few steps)."""
        p, q = self.ref_pos[0], self.ref_quat[0]
        x, y, z = qpos[adr] - p[0], qpos[adr + 1] - p[1], qpos[adr + 2] - p[2]
        w0, w1, w2, w3 = qpos[adr + 3], qpos[adr + 4], qpos[adr + 5], qpos[adr + 6]
        d = math.sqrt(x * x + y * y + z * z)
        n = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2 + w3 * w3) * math.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)
        c = abs(w0 * q[0] + w1 * q[1] + w2 * q[2] + w3 * q[3]) / max(n, 1e-30)
        a = 2.0 * math.acos(min(max(c, 0.0), 1.0)) if c == c else math.nan
        cur = self.drift[0]
        if cur == cur and not d <= cur:  # larger or NaN; a NaN already kept stays
            self.drift[0] = d
        cur = self.rotation[0]
        if cur == cur and not a <= cur:
            self.rotation[0] = a
        self.samples += 1
        return not (self.drift[0] < self.max_drift and self.rotation[0] < self.max_rotation)

    @property
    def failed(self) -> np.ndarray:
        """bool [n]: worst drift or rotation reached its limit, or a sample was not finite."""
        with np.errstate(invalid="ignore"):
            return ~((self.drift < self.max_drift) & (self.rotation < self.max_rotation))
