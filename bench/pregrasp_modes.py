"""Pre-grasps compared on the same planned grasps under the default strict protocol (the shake test starts at the
grasps' pregrasp and drives wrist and joints to the grasp in 0.4 s before squeezing).

    python bench/pregrasp_modes.py [--hands barrett allegro shadow leap] [--objects ...] [--num 12]
        [--variants chosen "backoff 0, open 0.1" ...] [--out pregrasp-modes]

Variants: "chosen" (checks.choose_pregrasps, the planner's pregrasp), "backoff B, open F" (pregrasp_poses with that
wrist backoff m and open fraction), "mirrored squeeze" (the grasp's wrist, joints q - s (q_squeeze - q), s = 1, or
0.5 for "x0.5": each finger backed off along its contact forces' direction, as far as the squeeze pushes it in, or
half), "at the grasp" (pregrasp = grasp: no travel, the wrist still on the approach sliders) and "no approach"
(SimOptions(approach_time=0): the test starts at the grasp with the wrist fixed, no sliders); the last two are
diagnoses, not pregrasps. Per (hand, object): held, failures. Written after
every pair (bench/results/<out>-cpu-<date>.json).
"""

import argparse
import dataclasses

import numpy as np

from common import machine, markdown, quiet_hand, quiet_object, save

OBJECTS = ["005_tomato_soup_can", "013_apple", "003_cracker_box", "025_mug"]  # bench/squeeze_modes' selection set
VARIANTS = {
    "chosen": None,
    "backoff 0.05, open 0.5": (0.05, 0.5),
    "backoff 0, open 0.1": (0.0, 0.1),
    "backoff 0, open 0.25": (0.0, 0.25),
    "backoff 0.01, open 0.1": (0.01, 0.1),
    "mirrored squeeze": "mirror",
    "mirrored squeeze x0.5": "mirror 0.5",
    "backoff 0, open 0.03": (0.0, 0.03),
    "at the grasp": "grasp",
    "no approach": "none",
}


def pregrasps(hand, g, variant, opt):
    from warpgrasp.pregrasp import pregrasp_poses

    spec = VARIANTS[variant]
    if spec is None or spec == "none":
        return g.pregrasp
    if spec == "grasp":  # zero travel, the wrist still on its approach sliders (a diagnosis, not a pregrasp)
        return g.pose.copy()
    if isinstance(spec, str) and spec.startswith("mirror"):
        scale = float(spec.split()[1]) if " " in spec else 1.0
        pre = g.pose.copy()
        pre[:, 9:] = np.clip(g.pose[:, 9:] - scale * (g.squeeze[:, 9:] - g.pose[:, 9:]), hand.dof_lower,
                             hand.dof_upper)
        return pre
    backoff, open_fraction = spec
    return pregrasp_poses(hand, g.pose, opt.replace(pregrasp_backoff=backoff, pregrasp_open_fraction=open_fraction))


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--hands", nargs="+", default=["barrett", "allegro", "shadow", "leap"])
    p.add_argument("--objects", nargs="+", default=OBJECTS)
    p.add_argument("--num", type=int, default=12)
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="pregrasp-modes")
    args = p.parse_args()

    import warp as wp

    wp.config.quiet = True
    import warpgrasp as wg
    from warpgrasp.sim import SimOptions

    opt, info, rows = wg.PlanOptions(), machine("cpu"), []
    for hand_name in args.hands:
        hand = quiet_hand(hand_name)
        for obj_name in args.objects:
            obj = quiet_object(obj_name)
            g = wg.plan(hand, obj, args.num, seed=args.seed, options=opt)
            row = {"hand": hand_name, "object": obj_name, "planned": len(g), "valid": int(g.valid.sum())}
            for name in args.variants:
                sim = SimOptions(approach_time=0.0) if VARIANTS[name] == "none" else SimOptions()
                r = wg.validate(hand, obj, dataclasses.replace(g, pregrasp=pregrasps(hand, g, name, opt)),
                                options=sim)
                row[name] = int(r.success.sum())
                row[f"{name} failures"] = r.failure_counts()
            rows.append(row)
            print(hand_name, obj_name, {k: row[k] for k in ["planned", *args.variants]}, flush=True)
            save(args.out, "cpu", {"machine": info, "num": args.num, "seed": args.seed, "variants": args.variants,
                                   "rows": rows})
    totals = [{"hand": h, **{k: sum(r[k] for r in rows if r["hand"] == h) for k in ["planned", *args.variants]}}
              for h in [*dict.fromkeys(r["hand"] for r in rows)]]
    totals.append({"hand": "ALL", **{k: sum(r[k] for r in rows) for k in ["planned", *args.variants]}})
    print(markdown(totals, ["hand", "planned", *args.variants]))


if __name__ == "__main__":
    main()
