"""The report of `warpgrasp generate --validate`: GenDexGrasp's metrics over the generated grasps, under every
shake-test protocol that judged them.

    report = generate_report(grasps, {"dexgraspbench": strict_report, "gendexgrasp": weak_report}, seconds)

A grasp is *usable* when it is held under the strict protocol (`STRICT_PROTOCOL`, warpgrasp.sim.protocols) and
passes a geometric rule (`USABLE_RULES`): within the penetration limits (`gate`, what plan_held keeps of the final
check; `warpgrasp generate`'s default) or valid by the fit's whole final check (Grasps.valid after relaxing).
Success under a protocol counts every generated grasp (one per contact map, as GenDexGrasp's paper does), valid or
not. The shake-test reports are taken as they come (anything with per-grasp `success` / `failure` arrays and
`penetration_mm`, i.e. warpgrasp.sim.ValidationReport), so this module does not import the simulator.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["generate_report", "diversity", "format_report", "STRICT_PROTOCOL", "USABLE_RULES", "USABLE_SECONDS"]

STRICT_PROTOCOL = "dexgraspbench"
# which grasps count as usable: "shake", within the penetration limits and held under the strict protocol (the
# rule warpgrasp.held.plan_held applies to planned grasps); "fit", valid by the fit's own rule (contacts within
# FitOptions.contact_distance on min_contact_links links, the wrench test, penetration) and held
USABLE_RULES = ("shake", "fit")
# the phases that produce usable grasps: seconds_per_usable divides their sum (the second protocol's test only
# reports, it does not decide what is usable, so it is left out)
USABLE_SECONDS = ("load", "sample", "fit", "relax", "validate_" + STRICT_PROTOCOL)


def diversity(q: np.ndarray) -> float | None:
    """GenDexGrasp's diversity: the mean over joints of the std of the joint values q [B, dof] (rad; m for
    prismatic joints); None for fewer than two grasps."""
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 2 or len(q) < 2 or q.shape[1] == 0:
        return None
    return float(np.mean(np.std(q, axis=0)))


def _num(x):
    x = float(x)
    return x if math.isfinite(x) else None  # JSON has no NaN / inf


def generate_report(grasps, reports: dict, seconds: dict, strict: str = STRICT_PROTOCOL, gate=None) -> dict:
    """JSON-ready report of generated grasps (Grasps, after relaxing) and their shake tests.

    reports: {protocol name: ValidationReport of these grasps, in the same order}; strict: the protocol that
    decides usability (must be in reports). seconds: {phase: s} of the run (load, sample, fit, relax,
    validate_<protocol>, ...). gate: bool [B], the grasps within the penetration limits (warpgrasp.held.geometric_gate
    under fit_check_options): usable = gate and held under strict (usable_rule "shake"); None: usable = valid (the
    fit's rule) and held (usable_rule "fit").

    Keys: num_grasps; num_valid (valid by the fit's rule after fit + relax); num_valid_and_held (those held under
    strict, whatever the usable rule); usable_rule; protocols {name: success_rate, num_success, failures,
    success [B] per-grasp verdicts, sim_mean_penetration_mm / sim_max_penetration_mm (MuJoCo contacts)};
    strict_protocol; usable [B]; num_usable; usable_rate; diversity_rad (diversity() of the usable grasps'
    joints); penetration_mm_mean / penetration_mm_max (final check on the full mesh, every grasp);
    seconds {phase: s}; seconds_per_usable (sum of USABLE_SECONDS phases / num_usable; None without one).
    """
    if strict not in reports:
        raise ValueError(f"the strict protocol {strict!r} has no report (got {sorted(reports)})")
    B = len(grasps)
    valid = np.zeros(B, dtype=bool) if grasps.valid is None else np.asarray(grasps.valid, dtype=bool)
    protocols = {}
    for name, rep in reports.items():
        success = np.asarray(rep.success, dtype=bool)
        if len(success) != B:
            raise ValueError(f"the {name} report judged {len(success)} grasps; there are {B}")
        failures = np.asarray(rep.failure, dtype=str)[~success] if len(rep.failure) == B else np.zeros(0, str)
        names, counts = np.unique(failures, return_counts=True)
        pen = np.asarray(rep.penetration_mm, dtype=np.float64)
        protocols[name] = {"success_rate": float(success.mean()) if B else 0.0, "num_success": int(success.sum()),
                           "failures": {str(n): int(c) for n, c in zip(names, counts)},
                           "sim_mean_penetration_mm": _num(pen.mean()) if B else 0.0,
                           "sim_max_penetration_mm": _num(pen.max()) if B else 0.0,
                           "success": success.tolist()}
    held = np.asarray(reports[strict].success, dtype=bool)
    if gate is None:
        usable, rule = valid & held, "fit"
    else:
        gate = np.asarray(gate, dtype=bool)
        if gate.shape != (B,):
            raise ValueError(f"gate has shape {gate.shape}; expected ({B},)")
        usable, rule = gate & held, "shake"
    pen = np.zeros(B) if grasps.penetration_mm is None else np.asarray(grasps.penetration_mm, dtype=np.float64)
    n_usable = int(usable.sum())
    spent = sum(float(seconds.get(k, 0.0)) for k in USABLE_SECONDS)
    return {"num_grasps": B, "num_valid": int(valid.sum()), "num_valid_and_held": int(np.sum(valid & held)),
            "usable_rule": rule, "protocols": protocols, "strict_protocol": strict, "usable": usable.tolist(),
            "num_usable": n_usable, "usable_rate": n_usable / B if B else 0.0,
            "diversity_rad": diversity(grasps.pose[usable, 9:]),
            "penetration_mm_mean": _num(pen.mean()) if B else 0.0, "penetration_mm_max": _num(pen.max()) if B else 0.0,
            "seconds": {k: round(float(v), 3) for k, v in seconds.items()},
            "seconds_per_usable": round(spent / n_usable, 3) if n_usable else None}


def format_report(report: dict) -> str:
    """The report as a few lines for the terminal."""
    strict = report["strict_protocol"]
    held = ", ".join(f"{name}{' (strict)' if name == strict else ''} {100 * p['success_rate']:.1f}% "
                     f"({p['num_success']}/{report['num_grasps']})" for name, p in report["protocols"].items())
    def num(x, fmt):
        return "-" if x is None else format(x, fmt)

    rule = ("within the penetration limits" if report.get("usable_rule") == "shake" else "valid after fit + relax")
    return (f"  held: {held}\n"
            f"  usable ({rule}, held under {strict}): {report['num_usable']}/{report['num_grasps']}; "
            f"diversity {num(report['diversity_rad'], '.3f')} rad; penetration mean "
            f"{num(report['penetration_mm_mean'], '.2f')} mm, max {num(report['penetration_mm_max'], '.2f')} mm; "
            f"{num(report['seconds_per_usable'], '.1f')} s per usable grasp\n"
            f"  seconds: " + ", ".join(f"{k} {v:.1f}" for k, v in report["seconds"].items()))
