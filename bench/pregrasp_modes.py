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

import dataclasses

import numpy as np

from common import PLANNER_SELECTION_OBJECTS, machine, markdown, pair_parser, pairs, per_hand, save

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
    args = pair_parser(__doc__, PLANNER_SELECTION_OBJECTS, "pregrasp-modes", VARIANTS).parse_args()

    import warp as wp

    wp.config.quiet = True
    import warpgrasp as wg
    from warpgrasp.sim import SimOptions

    opt, info, rows = wg.PlanOptions(), machine("cpu"), []
    for hand_name, hand, obj_name, obj in pairs(args.hands, args.objects):
        g = wg.plan(hand, obj, args.num, seed=args.seed, options=opt)
        row = {"hand": hand_name, "object": obj_name, "planned": len(g), "valid": int(g.valid.sum())}
        for name in args.variants:
            sim = SimOptions(approach_time=0.0) if VARIANTS[name] == "none" else SimOptions()
            r = wg.validate(hand, obj, dataclasses.replace(g, pregrasp=pregrasps(hand, g, name, opt)), options=sim)
            row[name] = int(r.success.sum())
            row[f"{name} failures"] = r.failure_counts()
        rows.append(row)
        print(hand_name, obj_name, {k: row[k] for k in ["planned", *args.variants]}, flush=True)
        save(args.out, "cpu", {"machine": info, "num": args.num, "seed": args.seed, "variants": args.variants,
                               "rows": rows})
    print(markdown(per_hand(rows, ["planned", *args.variants]), ["hand", "planned", *args.variants]))


if __name__ == "__main__":
    main()
