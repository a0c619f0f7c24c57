"""A validity rule chosen by its agreement with the strict shake test: thresholds on the final check's features at
a 5 mm contact distance (the squeeze's contacts), searched on one set of bench/quality.py files and scored on
another (issue 16).

    python bench/rule_search.py --fit bench/results/quality-pregrasp-selection-cpu-2026-12-16.json \\
        --test bench/results/quality-pregrasp-cpu-2026-12-16.json [--out rule-search]

Features come from the quality files' per-grasp records (the `legacy_*` checks are those at 5 mm). Rule:
warpgrasp.checks.is_valid (PlanOptions' other thresholds) with penetration <= P mm, >= F fingers, wrench resistance
>= W (0 = off) and approach penetration <= A mm. The grid's rule with the highest agreement on the fit files (ties: the simpler, then
the stricter) is scored on the test files, per hand, against the current rule on the same grasps.
"""

import argparse
import itertools
import json

import numpy as np

from common import markdown, quiet_hand, save

GRID = {"P": (1.0, 2.0, 3.0, np.inf), "F": (0, 2, 3), "W": (0.0, 0.5, 0.8, 0.9, 0.95, 0.99, 0.999),
        "A": (2.0, 5.0, np.inf)}


def records(paths):
    out = []
    for p in paths:
        with open(p) as f:
            out += json.load(f)["grasps"]
    return out


def accepts(gs, rule, finger_counts) -> np.ndarray:
    """bool [G]: warpgrasp.checks.is_valid on the records' 5 mm checks, with the rule's thresholds."""
    from warpgrasp.checks import is_valid
    from warpgrasp.options import PlanOptions

    P, F, W, A = rule
    check = {"penetration_mm": np.array([g["penetration_mm"] for g in gs]),
             "self_penetration_mm": np.array([g["self_penetration_mm"] for g in gs]),
             "contact_count": np.array([g["legacy_contact_count"] for g in gs]),
             "opposition": np.array([g["legacy_opposition"] for g in gs]),
             "contact_fingers": np.array([g["legacy_contact_fingers"] for g in gs]),
             "hand_fingers": np.array([finger_counts[g["hand"]] for g in gs]),
             "wrench_resistance": np.array([g["legacy_wrench_resistance"] for g in gs]),
             "approach_penetration_mm": np.array([g["approach_penetration_mm"] for g in gs])}
    return is_valid(check, PlanOptions(max_penetration_mm=P, min_contact_fingers=F, min_wrench_resistance=W,
                                       max_approach_penetration_mm=A))


def score(gs, valid) -> dict:
    held = np.array([g["held"] for g in gs], bool)
    return {"grasps": len(gs), "valid": float(valid.mean()), "held of valid": float(held[valid].mean())
            if valid.any() else float("nan"), "recall": float(valid[held].mean()) if held.any() else float("nan"),
            "agreement": float((valid == held).mean()), "held of planned": float(held.mean())}


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--fit", nargs="+", required=True)
    p.add_argument("--test", nargs="+", required=True)
    p.add_argument("--out", default="rule-search")
    args = p.parse_args()
    fit, test = records(args.fit), records(args.test)
    finger_counts = {name: quiet_hand(name).finger_count for name in {g["hand"] for g in fit + test}}
    grid = []
    for rule in itertools.product(*GRID.values()):
        s = score(fit, accepts(fit, rule, finger_counts))
        simplicity = sum(v in (np.inf, 0, 0.0) for v in rule)
        grid.append({"rule": dict(zip(GRID, rule)), **s, "_key": (s["agreement"], simplicity, -s["valid"])})
    grid.sort(key=lambda r: r["_key"], reverse=True)
    best = grid[0]["rule"]
    rows = []
    for label, gs in (("fit", fit), ("test", test)):
        for hand in [*dict.fromkeys(g["hand"] for g in gs), "ALL"]:
            sub = [g for g in gs if hand == "ALL" or g["hand"] == hand]
            rows.append({"set": label, "hand": hand, "rule": "searched",
                         **score(sub, accepts(sub, tuple(best.values()), finger_counts))})
            rows.append({"set": label, "hand": hand, "rule": "current",
                         **score(sub, np.array([g["valid"] for g in sub], bool))})
    for r in grid:
        r.pop("_key")
    print("best on the fit files:", best)
    print(markdown(rows, ["set", "hand", "rule", "valid", "held of valid", "recall", "agreement", "held of planned"]))
    save(args.out, "cpu", {"fit": args.fit, "test": args.test, "grid": GRID, "best": best, "rows": rows,
                           "top": grid[:20]})


if __name__ == "__main__":
    main()
