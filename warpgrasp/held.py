"""Plan, then keep what holds: DiPGrasp with the shake test as its final check (issue 16).

The planner's geometric rule (checks.is_valid) is precise but accepts few of the grasps that hold in the
simulation (bench/results/quality-defaults-cpu-2026-12-16.json: 1-10% valid where 62-84% hold), and no static rule
measured agrees with the simulation better than accepting everything. `plan_held` therefore judges each planned
grasp by the thing the rule tries to predict: the shake test itself.

valid = geometric gate and held, where the gate is the part of the rule a simulation cannot stand in for:
penetration <= max_penetration_mm (MuJoCo tolerates a few mm), self-penetration <= max_self_penetration_mm (the
simulated hand does not collide with itself) and the approach from the pregrasp within
max_approach_penetration_mm. Contacts, fingers, opposition and the wrench test are replaced by the simulation's
verdict. Only grasps that pass the gate are simulated.

Second chance (`relax_failures`, on by default): the simulation collides with convex parts of the object, which
stand up to a few mm proud of the mesh the planner checks against, so a grasp that touches the mesh can start a few
mm inside the collider; the contact then kicks the weightless object away before the fingers close (most of Shadow's
"no contact" failures). Every grasp that fails the gate or the shake test is relaxed once against that collider
(warpgrasp.sim.relax_joints: wrist and object fixed, contacts push the fingers out), re-assembled as the planner
assembles its grasps (checks.assemble_grasps: energies, final check, pregrasp, squeeze), gated and shake-tested
again; where the relaxed grasp passes, it replaces the planned one (terms["relaxed"] = 1).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .checks import assemble_grasps, within_penetration_limits
from .grasps import Grasps
from .options import PlanOptions
from .planner import plan

__all__ = ["plan_held", "plan_held_with_report", "geometric_gate", "with_shake_verdict", "SIM_ROW_FIELDS"]

# per-grasp fields of a ValidationReport that plan_held_with_report carries over, each [B] or [B, 6]
SIM_ROW_FIELDS = ("success", "drift", "rotation", "settle_drift", "contact_count", "penetration_mm")


def geometric_gate(grasps: Grasps, options: PlanOptions) -> np.ndarray:
    """bool [B]: the grasps whose penetration, self-penetration and approach penetration (where the grasps have
    that term: planned grasps do, fitted ones do not) are within options' limits (checks.within_penetration_limits,
    the part of checks.is_valid that plan_held keeps)."""
    check = {"penetration_mm": grasps.penetration_mm, "self_penetration_mm": grasps.terms["self_penetration_mm"]}
    if "approach_penetration_mm" in grasps.terms:
        check["approach_penetration_mm"] = grasps.terms["approach_penetration_mm"]
    return within_penetration_limits(check, options)


def _gate_and_test(hand, obj, grasps: Grasps, opt, sopt, progress):
    """(gate [B] bool, held [B] float: 1 / 0, NaN where not simulated, report or None) of grasps."""
    from .sim import validate

    gate = geometric_gate(grasps, opt) if len(grasps) else np.zeros(0, dtype=bool)
    held = np.full(len(grasps), np.nan)
    report = None
    if gate.any():
        idx = np.flatnonzero(gate)
        report = validate(hand, obj, grasps.subset(idx), options=sopt, progress=progress)
        held[idx] = np.asarray(report.success, dtype=np.float64)
    return gate, held, report


def plan_held(hand, obj, num_grasps: int, seed: int = 0, options: PlanOptions | None = None, sim_options=None,
              progress: bool = False, relax_failures: bool = True) -> Grasps:
    """plan() + the shake test on every grasp that passes the geometric gate. Returns all planned grasps, valid
    (gate and held) first, by energy; terms gain "rule_valid" (checks.is_valid's verdict, 0 / 1), "gate" (0 / 1)
    and "held" (1 held, 0 failed, NaN not simulated); metadata["valid_rule"] = "shake" and
    metadata["validation"] the report's aggregates (protocol, backend, success rate of the simulated grasps,
    seconds; per-grasp detail: plan_held_with_report). sim_options: SimOptions (default: the strict
    default protocol). relax_failures: the second chance of the module docstring (terms gain "relaxed", 0 / 1;
    metadata["validation"] counts "num_relaxed_held" and includes the relaxation's seconds)."""
    return plan_held_with_report(hand, obj, num_grasps, seed, options, sim_options, progress, relax_failures)[0]


def plan_held_with_report(hand, obj, num_grasps: int, seed: int = 0, options: PlanOptions | None = None,
                          sim_options=None, progress: bool = False, relax_failures: bool = True):
    """(plan_held's Grasps, rows): rows maps each SIM_ROW_FIELDS name to the shake test's per-grasp values in the
    returned grasps' order (from the second chance where it replaced the grasp; NaN / False / -1 where not
    simulated). Datasets store these beside the grasps without simulating them twice."""
    import time

    from .sim import SimOptions
    from .sim.relax import relax_joints  # Newton loads only when asked

    opt = options or PlanOptions()
    sopt = sim_options or SimOptions()
    grasps = plan(hand, obj, num_grasps, seed=seed, options=opt, progress=progress)
    gate, held, report = _gate_and_test(hand, obj, grasps, opt, sopt, progress)
    sim_rows = _empty_rows(len(grasps))
    _fill_rows(sim_rows, np.flatnonzero(gate), report)
    summary = {"protocol": sopt.protocol, "num_simulated": int(gate.sum()), "num_held": 0, "seconds": 0.0}
    if report is not None:
        summary.update(backend=report.backend, device=report.device, num_held=int(report.num_success),
                       success_rate=float(report.success_rate), seconds=float(report.seconds),
                       object_collision=report.object_collision)
    relaxed = np.zeros(len(grasps))
    retry = np.flatnonzero(~(gate & (held == 1.0)))
    if relax_failures:
        summary.update(num_relaxed=int(len(retry)), num_relaxed_simulated=0, num_relaxed_held=0)
    if relax_failures and len(retry):
        t = time.perf_counter()
        pose, _ = relax_joints(hand, obj, grasps.pose[retry], options=sopt)
        again = assemble_grasps(hand, obj, pose, opt)  # in retry's order
        gate_r, held_r, report_r = _gate_and_test(hand, obj, again, opt, sopt, progress)
        won = gate_r & (held_r == 1.0)
        if won.any():  # the relaxed grasp replaces the planned one, its rule verdict (valid) included
            rows = retry[won]
            grasps = grasps.replace_rows(rows, again.subset(np.flatnonzero(won)))
            gate[rows], held[rows], relaxed[rows] = True, 1.0, 1.0
            simulated = np.flatnonzero(gate_r)  # report_r's rows, in again's order
            at = {int(i): k for k, i in enumerate(simulated)}
            _fill_rows(sim_rows, rows, report_r, [at[int(i)] for i in np.flatnonzero(won)])
        summary.update(num_relaxed_simulated=int(gate_r.sum()), num_relaxed_held=int(won.sum()),
                       num_held=summary["num_held"] + int(won.sum()),
                       seconds=summary["seconds"] + time.perf_counter() - t)
    out = with_shake_verdict(grasps, gate, held, metadata={"validation": summary}, relaxed=relaxed)
    order = out.sort_order()
    return out.subset(order), {k: v[order] for k, v in sim_rows.items()}


def with_shake_verdict(grasps: Grasps, gate, held, metadata: dict | None = None, **terms) -> Grasps:
    """grasps with valid = gate and held (plan_held's rule; held 1 / True held, 0 / False / NaN not); terms gain
    rule_valid (the geometric rule's verdict, 0 / 1), gate (0 / 1), held and the given **terms; metadata gains
    valid_rule = "shake" and `metadata`."""
    gate = np.asarray(gate, dtype=bool)
    held = np.asarray(held, dtype=np.float64)
    rule = np.zeros(len(grasps)) if grasps.valid is None else np.asarray(grasps.valid, dtype=np.float64)
    all_terms = dict(grasps.terms, rule_valid=rule, gate=gate.astype(np.float64), held=held, **terms)
    return dataclasses.replace(grasps, terms=all_terms, valid=gate & (held == 1.0),
                               metadata=dict(grasps.metadata, valid_rule="shake", **(metadata or {})))


def _empty_rows(n: int) -> dict:
    return {"success": np.zeros(n, dtype=bool), "drift": np.full((n, 6), np.nan), "rotation": np.full((n, 6), np.nan),
            "settle_drift": np.full(n, np.nan), "contact_count": np.full(n, -1, dtype=np.int64),
            "penetration_mm": np.full(n, np.nan)}


def _fill_rows(rows: dict, dest, report, src=None) -> None:
    """rows[f][dest] = report.f[src] (src: all of the report's rows, in order, when None)."""
    if report is None or len(dest) == 0:
        return
    src = np.arange(len(dest)) if src is None else np.asarray(src, dtype=np.int64)
    for f in SIM_ROW_FIELDS:
        v = np.asarray(getattr(report, f))
        rows[f][dest] = v.reshape(len(v), -1)[src].reshape(rows[f][dest].shape)
