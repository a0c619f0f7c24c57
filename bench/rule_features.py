"""How well each static feature of the final check predicts the strict shake test (issue 16).

    python bench/rule_features.py [--files bench/results/quality-cpu-2026-12-16.json ...] [--out rule-features]

Reads the per-grasp poses and shake-test outcomes of bench/quality.py result files, recomputes on every pose the
final check's features (wrench resistance, opposition, contact fingers / links) at several contact distances and
after squeeze refinements of several reaches (warpgrasp.squeeze), and scores each feature by its AUC against
"held in simulation" (0.5 = chance, 1 = a threshold separates held from dropped grasps perfectly), per file.
"""

import argparse
import json

import numpy as np

from common import machine, quiet_hand, quiet_object, save

FILES = ["bench/results/quality-tune-cpu-2026-12-16.json", "bench/results/quality-tune2-cpu-2026-12-16.json",
         "bench/results/quality-cpu-2026-12-16.json"]
FEATURES = ("wrench_resistance", "opposition", "contact_fingers", "contact_count")


def auc(x, held) -> float:
    """P(feature of a held grasp > feature of a dropped one), ties counted half."""
    x, held = np.asarray(x, dtype=np.float64), np.asarray(held, dtype=bool)
    p, n = x[held], x[~held]
    if len(p) == 0 or len(n) == 0:
        return float("nan")
    return float(((p[:, None] > n[None]).sum() + 0.5 * (p[:, None] == n[None]).sum()) / (len(p) * len(n)))


def features(grasps) -> dict:
    """Feature name -> values [G] over the grasps (dicts with hand, object, pose) of one file."""
    import warp as wp

    wp.config.quiet = True
    import warpgrasp as wg
    from warpgrasp.checks import measure
    from warpgrasp.squeeze import squeeze_refine

    opt = wg.PlanOptions()
    out = {}
    for hand_name, obj_name in dict.fromkeys((g["hand"], g["object"]) for g in grasps):
        idx = [i for i, g in enumerate(grasps) if (g["hand"], g["object"]) == (hand_name, obj_name)]
        hand, obj = quiet_hand(hand_name), quiet_object(obj_name)
        pose = np.array([grasps[i]["pose"] for i in idx])
        variants = {f"@{mm} mm": (pose, opt.replace(contact_distance=mm * 1e-3)) for mm in (1, 2, 3, 5, 8)}
        for reach in (0.15, 0.3, 0.5):
            refined = squeeze_refine(hand, obj, pose, opt.replace(squeeze_refine_reach=reach,
                                                                  squeeze_refine_penetration_mm=1.0))
            variants[f"after squeeze reach {reach}"] = (refined, opt)
        for label, (p, o) in variants.items():
            m = measure(hand, obj, p, o)
            for k in FEATURES:
                out.setdefault(f"{k} {label}", np.zeros(len(grasps)))[idx] = m[k]
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--files", nargs="+", default=FILES)
    p.add_argument("--out", default="rule-features")
    args = p.parse_args()
    scores = {}
    for f in args.files:
        grasps = json.load(open(f))["grasps"]
        held = [g["held"] for g in grasps]
        scores[f] = {"grasps": len(grasps), "held": int(sum(held)),
                     "auc": {k: auc(v, held) for k, v in features(grasps).items()}}
        a = scores[f]["auc"].values()
        print(f"{f}: {len(grasps)} grasps, {sum(held)} held, AUC {min(a):.3f}-{max(a):.3f}", flush=True)
    print(save(args.out, "cpu", {"machine": machine("cpu"), "files": scores}))


if __name__ == "__main__":
    main()
