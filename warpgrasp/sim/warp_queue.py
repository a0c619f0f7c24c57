"""mujoco_warp shake test with one world per grasp (SimOptions.warp_schedule = "queue").

Each world runs one grasp's whole sequence: approach, squeeze, then the six pushes one after another, each from the
settled state saved on the device (as the MuJoCo C backend does with mj_get/setState), stopping at the first failure
(early_exit) and, with steady_exit, ending a window once the object is at rest. A world that finishes takes the next
grasp of the batch, so a grasp costs the steps it needs rather than six worlds for the longest window, and no world
waits for the slowest one of its launch. All of it runs in kernels/sim.py's queue_sequencer_kernel after every step,
inside the captured step graph; the host only reads the count of finished grasps every `BLOCK` steps.

The verdicts follow validate()'s rules (its module docstring); the contacts at the settled state are those of the
first push step's collision pass, which sees the settled state.
"""

from __future__ import annotations

import math

import numpy as np

from .sequence import DIRECTIONS, empty_results, gate_penetration, label_failures, phases, warp_penetrations
from .steppers import warp_stepper

__all__ = ["run_warp_queue", "BLOCK"]

BLOCK = 50  # steps per replayed graph between two host reads of the finished count


def _schedule(scene, st):
    """(seg_end [S], seg_phase [S], seg_frac [S], ctrl_from [P, B, nu], ctrl_to [P, B, nu]) of validate's phases."""
    sched = phases(scene, st)
    ends, phase, frac, total = [], [], [], 0
    for p, (_, _, segs) in enumerate(sched):
        for j, n in enumerate(segs):
            total += n
            ends.append(total)
            phase.append(p)
            frac.append((j + 1) / len(segs))
    ctrl_from = np.stack([c for c, _, _ in sched])
    ctrl_to = np.stack([c for _, c, _ in sched])
    return np.array(ends), np.array(phase), np.array(frac), ctrl_from, ctrl_to


def run_warp_queue(scene, st, worlds: int, bar=None):
    """validate()'s per-grasp results (the dict of validate._empty) on `worlds` mujoco_warp worlds, one grasp each."""
    import warp as wp

    from ..kernels.sim import count_settled_contacts_kernel, queue_sequencer_kernel

    opt, m = scene.opt, scene.mj_model
    if m.na:
        raise NotImplementedError("warp_schedule='queue' does not save actuator activations (the model has na > 0)")
    B = len(st["p_obj"])
    out = empty_results(B, len(scene.indep))
    W = max(1, min(int(worlds), B))
    stepper = warp_stepper(scene, W)
    d, dev = stepper.d, scene.device

    # penetration at the grasp and at the start, W grasps at a time (worlds padded with the last grasp)
    for start in range(0, B, W):
        idx = np.arange(start, min(B, start + W))
        pen, spen = warp_penetrations(scene, stepper, st, np.concatenate([idx, np.full(W - len(idx), idx[-1])]))
        out["penetration"][idx], out["start_penetration"][idx] = pen[:len(idx)], spen[:len(idx)]
    gated = np.array([gate_penetration(opt, x) for x in out["start_penetration"]], dtype=bool)
    order = np.flatnonzero(~gated) if opt.early_exit else np.arange(B)

    seg_end, seg_phase, seg_frac, ctrl_from, ctrl_to = _schedule(scene, st)
    force = np.einsum("kj,bji->bki", DIRECTIONS * (opt.push_accel * scene.mass), st["R"])  # R^T d per direction
    K = max(1, math.ceil(opt.steady_time / (opt.check_steps * opt.dt) - 1e-9))
    nq, nv = m.nq, m.nv

    def buf(name, shape, dtype=float, value=None):
        a = stepper.buffer("queue_" + name, shape, dtype)  # the same arrays on every call: the graph holds them
        if value is None:
            a.zero_()
        else:
            a.assign(np.asarray(value, dtype=np.float32 if dtype is float else np.int32).reshape(a.shape))
        return a

    geom_kind = scene.geom_is_hand.astype(np.int32) + 2 * scene.geom_is_obj.astype(np.int32)
    a = dict(
        seg_end=buf("seg_end", len(seg_end), int, seg_end),
        seg_phase=buf("seg_phase", len(seg_end), int, seg_phase),
        seg_frac=buf("seg_frac", len(seg_end), float, seg_frac),
        ctrl_from=buf("ctrl_from", ctrl_from.shape, float, ctrl_from),
        ctrl_to=buf("ctrl_to", ctrl_to.shape, float, ctrl_to),
        qpos_start=buf("qpos_start", (B, nq), float, st["qpos_start"]),
        push_force=buf("push_force", (B, 6, 3), float, force),
        order=buf("order", B, int, np.concatenate([order, np.zeros(B - len(order), np.int64)])),
        n_order=buf("n_order", 1, int, [len(order)]),
        contact_count=buf("contact_count", B, int),
        world_grasp=buf("world_grasp", W, int, np.full(W, -1)),
        world_step=buf("world_step", W, int),
        world_dir=buf("world_dir", W, int, np.full(W, -1)),
        world_ref=buf("world_ref", (W, 7)),
        world_start=buf("world_start", (W, 7)),
        world_worst=buf("world_worst", (W, 2)),
        world_hist=buf("world_hist", (W, K + 1, 7)),
        saved_qpos=buf("saved_qpos", (W, nq)),
        saved_qvel=buf("saved_qvel", (W, nv)),
        saved_qacc=buf("saved_qacc", (W, nv)),
        next_grasp=buf("next_grasp", 1, int),
        done_count=buf("done_count", 1, int),
        drift=buf("drift", (B, 6), float, np.full((B, 6), np.nan)),
        rotation=buf("rotation", (B, 6), float, np.full((B, 6), np.nan)),
        settle_drift=buf("settle_drift", B, float, np.full(B, np.nan)),
        settled_qpos=buf("settled_qpos", (B, nq), float, np.full((B, nq), np.nan)),
        geom_kind=buf("geom_kind", len(geom_kind), int, geom_kind),
    )
    limits = wp.vec3(opt.max_drift, opt.max_rotation, opt.max_settle_drift)
    bars = wp.vec3(opt.steady_speed, opt.steady_rate, opt.steady_margin)

    def sequence():
        wp.launch(queue_sequencer_kernel, dim=W, device=dev, inputs=[
            a["seg_end"], a["seg_phase"], a["seg_frac"], a["ctrl_from"], a["ctrl_to"], a["qpos_start"],
            a["push_force"], a["order"], a["n_order"], int(scene.obj_qadr), int(scene.obj_mjbody),
            int(opt.push_steps), int(opt.check_steps), limits, int(opt.min_contacts),
            int(opt.drift_reference == "start"), int(bool(opt.early_exit)), int(bool(opt.steady_exit)), int(K), bars,
            float(opt.dt), a["contact_count"], a["world_grasp"], a["world_step"], a["world_dir"], a["world_ref"],
            a["world_start"], a["world_worst"], a["world_hist"], a["saved_qpos"], a["saved_qvel"], a["saved_qacc"],
            a["next_grasp"], a["done_count"], d.qpos, d.qvel, d.qacc_warmstart, d.ctrl, d.xfrc_applied],
            outputs=[a["drift"], a["rotation"], a["settle_drift"], a["settled_qpos"]])

    def after_step():
        wp.launch(count_settled_contacts_kernel, dim=d.contact.dist.shape[0], device=dev, inputs=[
            d.nacon, d.contact.worldid, d.contact.geom, d.contact.dist, a["geom_kind"], float(opt.contact_distance),
            a["world_grasp"], a["world_dir"], a["world_step"]], outputs=[a["contact_count"]])
        sequence()

    stepper.reset()
    d.xfrc_applied.zero_()
    with wp.ScopedDevice(dev):
        sequence()  # every world takes its first grasp
    longest = int(seg_end[-1]) + 6 * opt.push_steps + 2
    budget = (math.ceil(len(order) / W) + 1) * longest + BLOCK  # steps no schedule can exceed
    steps, done = 0, 0
    while done < len(order):
        if steps > budget:
            raise RuntimeError(f"the mujoco_warp queue did not finish {len(order)} grasps in {steps} steps")
        stepper.steps(BLOCK, after=after_step, key="queue", each=True)
        steps += BLOCK
        now = int(a["done_count"].numpy()[0])
        if bar is not None and now > done:
            bar.update(now - done)
        done = now
    out["drift"] = a["drift"].numpy().astype(np.float64)
    out["rotation"] = a["rotation"].numpy().astype(np.float64)
    out["settle_drift"] = a["settle_drift"].numpy().astype(np.float64)
    out["settled_q"] = a["settled_qpos"].numpy().astype(np.float64)[:, scene.hand_qadr]
    out["contact_count"] = a["contact_count"].numpy().astype(np.int64)
    if bar is not None and gated.any() and opt.early_exit:
        bar.update(int(gated.sum()))
    label_failures(opt, out)
    return out
