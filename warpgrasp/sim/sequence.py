"""The shake test's sequence, shared by the validator's backends: the phases' drive targets, the per-grasp result
arrays, the failure rules applied to recorded results, and contacts of mujoco_warp worlds."""

from __future__ import annotations

import numpy as np

__all__ = ["DIRECTIONS", "phases", "segments", "empty_results", "gate_penetration", "push_failure",
           "label_failures", "warp_contacts", "warp_penetrations"]

DIRECTIONS = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.float64)


def segments(total: int, parts: int) -> list[int]:
    """Split `total` steps into `parts` near-equal runs (no empty run)."""
    parts = max(1, min(int(parts), total)) if total > 0 else 0
    edges = [round(j * total / parts) for j in range(parts + 1)]
    return [b - a for a, b in zip(edges[:-1], edges[1:]) if b > a]


def phases(scene, st):
    """[(ctrl_from [B, nu], ctrl_to [B, nu], steps per segment)] of the approach and squeeze phases."""
    opt = scene.opt
    out = []
    if scene.approach:
        out.append((st["ctrl_start"], st["ctrl_grasp"], segments(opt.approach_steps, opt.approach_segments)))
    seg = opt.approach_segments if opt.squeeze == "pose" else 1  # "step": one target, as the GenDex test
    out.append((st["ctrl_grasp"] if scene.approach else st["ctrl_start"], st["ctrl_squeeze"],
                segments(opt.settle_steps, seg)))
    return out


def empty_results(B, dof):
    return dict(drift=np.full((B, 6), np.nan), rotation=np.full((B, 6), np.nan), settle_drift=np.full(B, np.nan),
                contact_count=np.zeros(B, np.int64), settled_q=np.full((B, dof), np.nan), penetration=np.zeros(B),
                start_penetration=np.zeros(B), failure=np.array([""] * B, dtype=object))


def gate_penetration(opt, depth: float) -> bool:
    return opt.max_start_penetration > 0 and depth > opt.max_start_penetration


def push_failure(opt, drift, rotation) -> str:
    if not (np.isfinite(drift) and np.isfinite(rotation)):
        return "diverged"
    return "drift" if drift >= opt.max_drift else "rotation"


def warp_contacts(scene, stepper, qpos) -> np.ndarray:
    """[W, 2] (hand-object contacts within contact_distance, deepest penetration m) of each world at qpos [W, nq]
    (the stepper's state is overwritten)."""
    d = stepper.d
    stepper.reset()
    d.qpos.assign(qpos.astype(np.float32))
    stepper.forward()
    wid, geom, dist = stepper.contacts()
    res = np.zeros((len(qpos), 2))
    for w in np.unique(wid):
        sel = wid == w
        res[w] = scene.hand_object_contacts(geom[sel, 0], geom[sel, 1], dist[sel])
    return res


def warp_penetrations(scene, stepper, st, g) -> tuple[np.ndarray, np.ndarray]:
    """(penetration m at the grasp, the deeper of it and the start's) of grasp g[w] in each world w (the
    stepper's state is overwritten)."""
    pen = warp_contacts(scene, stepper, st["qpos_grasp"][g])[:, 1]
    if not scene.approach:
        return pen, pen
    return pen, np.maximum(pen, warp_contacts(scene, stepper, st["qpos_start"][g])[:, 1])


def label_failures(opt, out) -> None:
    """out["failure"] from the recorded quantities, in the order the CPU backend meets them (mujoco_warp paths)."""
    B = len(out["failure"])
    for i in range(B):
        fail = ""
        if gate_penetration(opt, out["start_penetration"][i]):
            fail = "penetration"
        elif not np.all(np.isfinite(out["settled_q"][i])):
            fail = "diverged"
        elif out["contact_count"][i] < opt.min_contacts:
            fail = "no contact"
        elif not out["settle_drift"][i] < opt.max_settle_drift:
            fail = "settle drift"
        else:
            with np.errstate(invalid="ignore"):
                bad = ~((out["drift"][i] < opt.max_drift) & (out["rotation"][i] < opt.max_rotation))
            if bad.any():
                kk = int(np.flatnonzero(bad)[0])
                fail = push_failure(opt, out["drift"][i, kk], out["rotation"][i, kk])
                if opt.early_exit:  # what MuJoCo C reports: the directions after the first failure did not run
                    out["drift"][i, kk + 1:] = out["rotation"][i, kk + 1:] = np.nan
        out["failure"][i] = fail
        if fail and opt.early_exit and fail != "drift" and fail != "rotation":
            out["drift"][i] = out["rotation"][i] = np.nan
            if fail == "penetration":  # MuJoCo C does not simulate these at all
                out["contact_count"][i], out["settle_drift"][i], out["settled_q"][i] = 0, np.nan, np.nan
