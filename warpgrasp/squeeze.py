"""Squeeze refinement: the last step of planning, closing each finger onto the object.

The local search ends with fingers that hover a few millimetres off the surface (the barriers keep them out), and
a contact counts only within PlanOptions.contact_distance (1 mm). Per finger (HandModel.link_finger), one finger at a
time (coupled fingers as one group), its joints move toward the closed pose along a line of `squeeze_refine_steps` fractions up to
`squeeze_refine_reach`; the finger stops at the first fraction where it touches the object, provided the grasp's
penetration stays within max(its penetration before, squeeze_refine_penetration_mm); a finger that touches
nothing along the line stays where it was. Poses are evaluated in batches with checks.measure (no gradients).
"""

from __future__ import annotations

import numpy as np

from .checks import measure
from .types import HandModel, ObjectModel

__all__ = ["finger_dofs", "squeeze_refine"]


def finger_dofs(hand: HandModel) -> list[tuple[int, np.ndarray]]:
    """Finger groups that close together: (bit mask of the group's fingers, the independent joints - indices into
    q - that move only links of those fingers). Fingers coupled by a shared joint (a parallel jaw's mimic pair)
    form one group; a joint that also moves the palm or a link shared by fingers belongs to none."""
    joint_dof = hand.joint_dof.numpy()
    owner = {}
    for j, k in enumerate(joint_dof):
        if k >= 0:
            owner.setdefault(int(k), set()).add(int(hand.link_finger[j + 1]))  # joint j places link j + 1
    group = list(range(hand.finger_count))  # union-find over fingers that share a joint

    def root(f):
        while group[f] != f:
            f = group[f]
        return f

    for fs in owner.values():
        if -1 not in fs:
            fs = sorted(fs)
            for f in fs[1:]:
                group[root(f)] = root(fs[0])
    out = []
    for r in sorted({root(f) for f in range(hand.finger_count)}):
        members = [f for f in range(hand.finger_count) if root(f) == r]
        dofs = np.array(sorted(k for k, fs in owner.items() if fs <= set(members)), dtype=np.int64)
        out.append((sum(1 << f for f in members), dofs))
    return out


def squeeze_refine(hand: HandModel, obj: ObjectModel, pose: np.ndarray, opt) -> np.ndarray:
    """Poses [B, D] with each finger closed until it touches the object (module docstring); opt: PlanOptions
    (squeeze_refine_steps, squeeze_refine_reach, squeeze_refine_penetration_mm, contact_distance,
    max_self_penetration_mm). Returns a new array."""
    steps = int(opt.squeeze_refine_steps)
    pose = np.array(pose, dtype=np.float64)
    if steps <= 0 or len(pose) == 0:
        return pose
    fractions = np.linspace(0.0, opt.squeeze_refine_reach, steps + 1)[1:]
    for bit, dofs in finger_dofs(hand):
        if len(dofs) == 0:
            continue
        base = measure(hand, obj, pose, opt, depths=False)  # contacts only; depths below, where a pose may change
        todo = np.flatnonzero((base["touching_fingers"] & bit) != bit)
        if len(todo) == 0:
            continue
        n = len(todo)
        delta = hand.closed_q[dofs] - pose[todo][:, 9 + dofs]  # [n, k]

        def at(t, rows=slice(None)):  # poses of the grasps `todo[rows]` with finger f moved fraction t [n'] closed
            p = pose[todo[rows]].copy()
            p[:, 9 + dofs] += t[:, None] * delta[rows]
            return p

        def touches(p):  # the scan and bisection read contacts only: no penetration queries
            return (measure(hand, obj, p, opt, depths=False)["touching_fingers"] & bit) == bit  # the whole group

        # coarse scan for the first fraction that touches (inside counts as touching) ...
        grid = np.repeat(fractions[:, None], n, axis=1)  # [T, n]
        cand = np.concatenate([at(grid[i]) for i in range(steps)])
        hit = touches(cand)
        hit = hit.reshape(steps, n)
        found = hit.any(axis=0)
        first = hit.argmax(axis=0)
        hi = fractions[first]
        lo = np.where(first > 0, fractions[np.maximum(first - 1, 0)], 0.0)
        # ... then bisect down to the first touch, so the finger stops at the surface, not past it
        rows = np.flatnonzero(found)
        for _ in range(opt.squeeze_refine_bisections):
            if len(rows) == 0:
                break
            mid = 0.5 * (lo[rows] + hi[rows])
            t_hit = touches(at(mid, rows))
            hi[rows] = np.where(t_hit, mid, hi[rows])
            lo[rows] = np.where(t_hit, lo[rows], mid)
        if len(rows) == 0:
            continue
        final = at(hi[rows], rows)
        m = len(rows)  # the refined poses and their starting poses, depths in one call
        chk = measure(hand, obj, np.concatenate([final, pose[todo[rows]]]), opt, contacts=False)
        pen, self_pen = chk["penetration_mm"], chk["self_penetration_mm"]
        limit = np.maximum(pen[m:], opt.squeeze_refine_penetration_mm)
        self_limit = np.maximum(self_pen[m:], opt.max_self_penetration_mm)
        ok = (pen[:m] <= limit) & (self_pen[:m] <= self_limit)
        pose[todo[rows[ok]]] = final[ok]
    return pose
