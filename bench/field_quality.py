"""The object field against BVH queries in the planner's search: speed and quality side by side, every planned grasp
shake-tested (issue 17: "quality must not drop", measured in the same run as the speed).

    python bench/field_quality.py [--hands barrett allegro shadow leap] [--objects ...] [--num 24] [--out ...]

Per (hand, object, search): planning seconds (the field's one-off build per object is timed apart, as `field_s`,
and cached on disk afterwards), grasps/s, valid (PlanOptions' rule), held of planned and held of valid under the
default strict shake test. Written after every pair (bench/results/<out>-cpu-<date>.json).
"""

import time

from common import UNTUNED_OBJECTS, machine, markdown, pair_parser, pairs, per_hand, save

VARIANTS = {"bvh": dict(object_field=False), "field": dict(object_field=True)}


def main():
    p = pair_parser(__doc__, UNTUNED_OBJECTS, "field-quality", VARIANTS)
    p.set_defaults(num=24)
    args = p.parse_args()

    import warp as wp

    wp.config.quiet = True
    import warpgrasp as wg

    info, rows = machine("cpu"), []
    for hand_name, hand, obj_name, obj in pairs(args.hands, args.objects):
        for name in args.variants:
            opt = wg.PlanOptions(**VARIANTS[name])
            field_s = 0.0
            if opt.object_field:  # build (or load) the field first, so the timing below is the search's
                from warpgrasp.search import search_field

                t = time.perf_counter()
                search_field(obj, opt)
                field_s = time.perf_counter() - t
            t = time.perf_counter()
            g = wg.plan(hand, obj, args.num, seed=args.seed, options=opt)
            plan_s = time.perf_counter() - t
            r = wg.validate(hand, obj, g)
            valid = g.valid
            rows.append({"hand": hand_name, "object": obj_name, "search": name, "planned": len(g),
                         "valid": int(valid.sum()), "held": int(r.success.sum()),
                         "held_of_valid": int((r.success & valid).sum()), "plan_s": plan_s, "field_s": field_s,
                         "grasps_per_s": len(g) / plan_s, "failures": r.failure_counts()})
            print({k: v for k, v in rows[-1].items() if k != "failures"}, flush=True)
        save(args.out, "cpu", {"machine": info, "num": args.num, "seed": args.seed, "rows": rows})
    totals = []
    for name in args.variants:
        for t in per_hand([r for r in rows if r["search"] == name], ["planned", "valid", "held", "held_of_valid",
                                                                      "plan_s"]):
            totals.append({**t, "search": name, "grasps_per_s": t["planned"] / t["plan_s"]})
    print(markdown(totals, ["hand", "search", "planned", "valid", "held", "held_of_valid", "grasps_per_s"]))
    save(args.out, "cpu", {"machine": info, "num": args.num, "seed": args.seed, "rows": rows, "totals": totals})


if __name__ == "__main__":
    main()
