"""Worst-drift bookkeeping of a push window: the object's displacement and rotation from a reference pose, kept as
the maximum over every sample of the window (an object pushed out and back is caught), with NaN (a diverged
simulation) sticking. The mujoco_warp backend runs the same rule on the device (kernels/sim.py track_object)."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["WorstDrift", "SteadyExit", "quat_angle"]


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


class SteadyExit:
    """Ends a push window early once the object has come to rest in the hand (SimOptions.steady_exit).

    Every drift sample is kept for the last `span` seconds. The object counts as steady when, over that span, it moved
    slower than `speed` m/s and turned slower than `rate` rad/s, AND `margin` times those rates, kept up for the rest
    of the window, would still leave the worst drift and rotation under the limits. Under a constant push a grasp
    that holds comes to rest (a contact inside its friction cone only creeps by the solver's regularisation), while
    one that slips keeps moving; the bench measures how often the full window's verdict differs (bench/validate.py
    --levers). kernels/sim.py's queue_sequencer_kernel runs the same rule on the device."""

    def __init__(self, span: float, speed: float, rate: float, window: float, margin: float = 2.0):
        self.span, self.speed, self.rate, self.window = float(span), float(speed), float(rate), float(window)
        self.margin = float(margin)
        self.hist = []  # (t, position [3], quaternion [4]) of the last `span` seconds

    def update(self, t: float, qpos, adr: int, track: "WorstDrift") -> bool:
        """One sample at time t (s into the window) of the object at qpos[adr:adr + 7]; True = steady, stop here."""
        p, q = np.array(qpos[adr:adr + 3], dtype=np.float64), np.array(qpos[adr + 3:adr + 7], dtype=np.float64)
        self.hist.append((t, p, q))
        while len(self.hist) > 1 and t - self.hist[1][0] >= self.span - 1e-9:
            self.hist.pop(0)
        t0, p0, q0 = self.hist[0]
        if t - t0 < self.span - 1e-9:
            return False
        v = float(np.linalg.norm(p - p0)) / (t - t0)
        w = float(quat_angle(q, q0)) / (t - t0)
        if not (v < self.speed and w < self.rate):  # NaN is never steady
            return False
        left = self.margin * max(0.0, self.window - t)
        drift = max(track.drift[0], float(np.linalg.norm(p - track.ref_pos[0])) + v * left)
        rot = max(track.rotation[0], float(quat_angle(q, track.ref_quat[0])) + w * left)
        return drift < track.max_drift and rot < track.max_rotation
