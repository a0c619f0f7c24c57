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
"""

from __future__ import annotations

import numpy as np

from .checks import within_penetration_limits
from .grasps import Grasps
from .options import PlanOptions
from .planner import plan

__all__ = ["plan_held", "geometric_gate"]


def geometric_gate(grasps: Grasps, options: PlanOptions) -> np.ndarray:
    """bool [B]: the grasps whose penetration, self-penetration and approach penetration are within options'
    limits (checks.within_penetration_limits, the part of checks.is_valid that plan_held keeps)."""
    return within_penetration_limits({"penetration_mm": grasps.penetration_mm,
                                      "self_penetration_mm": grasps.terms["self_penetration_mm"],
                                      "approach_penetration_mm": grasps.terms["approach_penetration_mm"]}, options)


def plan_held(hand, obj, num_grasps: int, seed: int = 0, options: PlanOptions | None = None, sim_options=None,
              progress: bool = False) -> Grasps:
    """plan() + the shake test on every grasp that passes the geometric gate. Returns all planned grasps, valid
    (gate and held) first, by energy; terms gain "rule_valid" (checks.is_valid's verdict, 0 / 1), "gate" (0 / 1)
    and "held" (1 held, 0 failed, NaN not simulated); metadata["valid_rule"] = "shake" and
    metadata["validation"] the report's aggregates (protocol, backend, success rate of the simulated grasps,
    seconds; per-grasp detail: validate() the valid grasps again). sim_options: SimOptions (default: the strict
    default protocol)."""
    from .sim import SimOptions, validate  # Newton loads only when asked

    opt = options or PlanOptions()
    sopt = sim_options or SimOptions()
    grasps = plan(hand, obj, num_grasps, seed=seed, options=opt, progress=progress)
    B = len(grasps)
    gate = geometric_gate(grasps, opt) if B else np.zeros(0, dtype=bool)
    held = np.full(B, np.nan)
    summary = {"protocol": sopt.protocol, "num_simulated": int(gate.sum()), "num_held": 0, "seconds": 0.0}
    if gate.any():
        idx = np.flatnonzero(gate)
        report = validate(hand, obj, grasps.subset(idx), options=sopt, progress=progress)
        held[idx] = np.asarray(report.success, dtype=np.float64)
        summary.update(backend=report.backend, device=report.device,
                       num_held=int(report.num_success), success_rate=float(report.success_rate),
                       seconds=float(report.seconds), object_collision=report.object_collision)
    terms = dict(grasps.terms, rule_valid=np.asarray(grasps.valid, dtype=np.float64), gate=gate.astype(np.float64),
                 held=held)
    out = Grasps(grasps.hand_name, grasps.dof_names, grasps.pose, grasps.energy, terms, grasps.penetration_mm,
                 grasps.contact_count, gate & (held == 1.0), grasps.pregrasp, grasps.squeeze,
                 dict(grasps.metadata, valid_rule="shake", validation=summary))
    return out.sorted()
