"""Depenetration: back a grasp out of the object, and its fingers out of each other, before the squeeze refinement.

The local search settles where the attraction (E_p) and the barriers balance. On YCB scans that leaves more than
1 mm of penetration (up to 4 mm) in 20-29% of Barrett's, Allegro's and LEAP's grasps, and on small objects
fingertips that wrap around press into each other (self-penetration over 2 mm in 35% of Barrett's and 23% of
LEAP's grasps; bench/results/quality-defaults-cpu-2026-12-16.json). Both fail the final check's limits, though
most of those grasps hold in the shake test.

For each grasp over PlanOptions.max_penetration_mm or max_self_penetration_mm, one finger group at a time
(squeeze.finger_dofs), its joints move toward the open pose by the fractions `depenetrate_reach` x (1..steps) /
steps; the smallest fraction that brings the grasp within both limits is kept, or else the one that lowers the
worst violation most (none if nothing lowers it). Grasps still over a limit then retreat the wrist against the
approach axis by up to `depenetrate_retreat_mm`, the same way. The squeeze refinement that follows closes fingers
that lost their contact again, within its own penetration bound.
"""

from __future__ import annotations

import numpy as np

from .checks import measure
from .pregrasp import pregrasp_poses
from .squeeze import finger_dofs
from .types import HandModel, ObjectModel

__all__ = ["depenetrate", "violation"]


def violation(chk: dict, opt) -> np.ndarray:
    """float [B]: the worst of penetration / max_penetration_mm and self-penetration / max_self_penetration_mm;
    <= 1 means within both limits."""
    return np.maximum(chk["penetration_mm"] / opt.max_penetration_mm,
                      chk["self_penetration_mm"] / opt.max_self_penetration_mm)


def _pick(v: np.ndarray, cand_v: np.ndarray) -> np.ndarray:
    """Per row of cand_v [n, k] (violations of k candidates, mildest change first): the first candidate within
    the limits, else the one with the lowest violation, or -1 where none is lower than v [n]."""
    within = cand_v <= 1.0
    k = np.where(within.any(axis=1), within.argmax(axis=1), cand_v.argmin(axis=1))
    better = cand_v[np.arange(len(k)), k] < v - 1e-3
    return np.where(better, k, -1)


def _apply(pose, v, rows, cand, cand_v):
    """Move pose[rows] (and v) to the picked candidates; cand [n * k, D] row-major per grasp."""
    n, k = cand_v.shape
    pick = _pick(v[rows], cand_v)
    hit = pick >= 0
    pose[rows[hit]] = cand.reshape(n, k, -1)[np.flatnonzero(hit), pick[hit]]
    v[rows[hit]] = cand_v[np.flatnonzero(hit), pick[hit]]


def depenetrate(hand: HandModel, obj: ObjectModel, pose: np.ndarray, opt) -> np.ndarray:
    """Poses [B, D] backed out of penetration and self-penetration (module docstring); opt: PlanOptions
    (depenetrate_steps, depenetrate_reach, depenetrate_retreat_mm and the final check's limits). Returns a new
    array; poses already within the limits are unchanged."""
    steps = int(opt.depenetrate_steps)
    pose = np.array(pose, dtype=np.float64)
    if steps <= 0 or len(pose) == 0:
        return pose
    v = violation(measure(hand, obj, pose, opt, contacts=False), opt)
    fractions = opt.depenetrate_reach * np.arange(1, steps + 1) / steps
    for _, dofs in finger_dofs(hand):
        rows = np.flatnonzero(v > 1.0)
        if len(rows) == 0 or len(dofs) == 0:
            continue
        cand = np.repeat(pose[rows], steps, axis=0)
        toward_open = np.repeat(hand.open_q[dofs] - pose[rows][:, 9 + dofs], steps, axis=0)
        cand[:, 9 + dofs] += np.tile(fractions, len(rows))[:, None] * toward_open
        cand_v = violation(measure(hand, obj, cand, opt, contacts=False), opt).reshape(len(rows), steps)
        _apply(pose, v, rows, cand, cand_v)
    rows = np.flatnonzero(v > 1.0)
    if len(rows) and opt.depenetrate_retreat_mm > 0:  # the wrist backed off along the approach axis, joints kept
        backs = 1e-3 * opt.depenetrate_retreat_mm * np.arange(1, steps + 1) / steps
        cand = np.stack([pregrasp_poses(hand, pose[rows], opt.replace(pregrasp_backoff=float(b),
                                                                      pregrasp_open_fraction=0.0))
                         for b in backs], axis=1).reshape(len(rows) * steps, -1)
        cand_v = violation(measure(hand, obj, cand, opt, contacts=False), opt).reshape(len(rows), steps)
        _apply(pose, v, rows, cand, cand_v)
    return pose
