"""A validity rule chosen by its agreement with the strict shake test: thresholds on the final check's features at
a 5 mm contact distance (the squeeze's contacts), searched on one set of bench/quality.py files and scored on
another (issue 16).

    python bench/rule_search.py --fit bench/results/quality-pregrasp-selection-cpu-2026-12-16.json \\
        --test bench/results/quality-pregrasp-cpu-2026-12-16.json [--out rule-search]

Features come from the quality files' per-grasp records (the `legacy_*` checks are those at 5 mm). Rule: penetration
<= P mm, self-penetration <= 2 mm, >= 2 touching links opposing (<= -0.3), >= F fingers, wrench resistance >= W,
approach penetration <= A mm. The grid's rule with the highest agreement on the fit files (ties: the simpler, then
the stricter) is scored on the test files, per hand, against the current rule on the same grasps.
"""

import argparse
import itertools
import json

import numpy as np

from common import markdown, save

GRID = {"P": (1.0, 2.0, 3.0, np.inf), "F": (0, 2, 3), "W": (0.0, 0.5, 0.8, 0.9, 0.95, 0.99, 0.999),
        "A": (2.0, 5.0, np.inf)}


def records(paths):
    out = []
    for p in paths:
        with open(p) as f:
            out += json.load(f)["grasps"]
    return out


def accepts(g, P, F, W, A) -> bool:
    fingers = min(F, 2) if g["hand"] == "parallel_jaw" else F
    return (g["penetration_mm"] <= P and g["self_penetration_mm"] <= 2.0 and g["legacy_contact_count"] >= 2
            and g["legacy_opposition"] >= 0.3 and g["legacy_contact_fingers"] >= fingers
            and g["legacy_wrench_resistance"] >= W and g["approach_penetration_mm"] <= A)


def score(gs, rule=None, current=False) -> dict:
    valid = np.array([g["valid"] if current else accepts(g, *rule) for g in gs], bool)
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
    grid = []
    for rule in itertools.product(*GRID.values()):
        s = score(fit, rule)
        simplicity = sum(v in (np.inf, 0, 0.0) for v in rule)
        grid.append({"rule": dict(zip(GRID, rule)), **s, "_key": (s["agreement"], simplicity, -s["valid"])})
    grid.sort(key=lambda r: r["_key"], reverse=True)
    best = grid[0]["rule"]
    rows = []
    for label, gs in (("fit", fit), ("test", test)):
        for hand in [*dict.fromkeys(g["hand"] for g in gs), "ALL"]:
            sub = [g for g in gs if hand == "ALL" or g["hand"] == hand]
            rows.append({"set": label, "hand": hand, "rule": "searched", **score(sub, tuple(best.values()))})
            rows.append({"set": label, "hand": hand, "rule": "current", **score(sub, current=True)})
    for r in grid:
        r.pop("_key")
    print("best on the fit files:", best)
    print(markdown(rows, ["set", "hand", "rule", "valid", "held of valid", "recall", "agreement", "held of planned"]))
    save(args.out, "cpu", {"fit": args.fit, "test": args.test, "grid": GRID, "best": best, "rows": rows,
                           "top": grid[:20]})


if __name__ == "__main__":
    main()
