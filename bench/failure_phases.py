"""Where planned grasps fail the strict shake test: the same planned grasps validated with one phase of the
protocol changed at a time (a diagnosis, not a protocol: the default stays DexGraspBench's).

    python bench/failure_phases.py [--hands barrett allegro shadow leap] [--objects ...] [--num 12]
        [--variants default "no push" ...] [--out failure-phases]

Variants (SimOptions changes): "no push" (push force 0: the windows still watch the object), "squeeze off" (the
hand holds the grasp's q, no squeeze target), "no approach" (the hand starts at the grasp, no pregrasp travel),
"30 deg" (rotation limit 30 instead of 15 degrees). Per (hand, object): held, failures and the worst rotation of
each grasp (deg, over the windows that ran). Written after every pair (bench/results/<out>-cpu-<date>.json).
"""

import math

import numpy as np

from common import UNTUNED_OBJECTS, machine, markdown, pair_parser, pairs, per_hand, save

VARIANTS = {
    "default": {},
    "no push": dict(push_accel=0.0),
    "squeeze off": dict(squeeze="off"),
    "no approach": dict(approach_time=0.0),
    "30 deg": dict(max_rotation=math.radians(30.0)),
}


def main():
    args = pair_parser(__doc__, UNTUNED_OBJECTS, "failure-phases", VARIANTS).parse_args()

    import warp as wp

    wp.config.quiet = True
    import warpgrasp as wg
    from warpgrasp.sim import SimOptions

    info, rows = machine("cpu"), []
    for hand_name, hand, obj_name, obj in pairs(args.hands, args.objects):
        g = wg.plan(hand, obj, args.num, seed=args.seed)
        row = {"hand": hand_name, "object": obj_name, "planned": len(g)}
        for name in args.variants:
            r = wg.validate(hand, obj, g, options=SimOptions(**VARIANTS[name]))
            row[name] = int(r.success.sum())
            row[f"{name} failures"] = r.failure_counts()
            with np.errstate(invalid="ignore"):
                worst = np.where(np.isfinite(r.rotation), r.rotation, -np.inf).max(axis=1)
            row[f"{name} worst rotation deg"] = [None if not np.isfinite(x) else round(math.degrees(x), 1)
                                                 for x in worst]
        rows.append(row)
        print(hand_name, obj_name, {k: row[k] for k in ["planned", *args.variants]}, flush=True)
        save(args.out, "cpu", {"machine": info, "num": args.num, "seed": args.seed,
                               "variants": {k: VARIANTS[k] for k in args.variants}, "rows": rows})
    print(markdown(per_hand(rows, ["planned", *args.variants]), ["hand", "planned", *args.variants]))


if __name__ == "__main__":
    main()
