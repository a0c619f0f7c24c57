"""Seed pre-shapes against diversity and the strict shake test: the same objects planned with seeds whose joints
start part of the way toward closed (PlanOptions.seed_preshape), every planned grasp shake-tested.

    python bench/seed_preshape.py [--hands barrett allegro shadow leap] [--objects ...] [--num 12]
        [--preshapes 0 0.3 0.6] [--out seed-preshape]

Per (hand, object, preshape): held of planned, failures, and the diversity of the HELD grasps (mean over joints of
the joint-value std, rad; issue 16's target >= 0.30). Written after every pair (bench/results/<out>-cpu-<date>.json).
"""

import numpy as np

from common import PLANNER_SELECTION_OBJECTS, machine, markdown, pair_parser, pairs, save



def main():
    p = pair_parser(__doc__, PLANNER_SELECTION_OBJECTS, "seed-preshape")
    p.add_argument("--preshapes", nargs="+", type=float, default=[0.0, 0.3, 0.6])
    args = p.parse_args()

    import warp as wp

    wp.config.quiet = True
    import warpgrasp as wg

    info, rows = machine("cpu"), []
    for hand_name, hand, obj_name, obj in pairs(args.hands, args.objects):
        for preshape in args.preshapes:
            g = wg.plan(hand, obj, args.num, seed=args.seed, options=wg.PlanOptions(seed_preshape=preshape))
            r = wg.validate(hand, obj, g)
            held = g.pose[r.success, 9:]
            rows.append({"hand": hand_name, "object": obj_name, "preshape": preshape, "planned": len(g),
                         "held": int(r.success.sum()), "failures": r.failure_counts(),
                         "held diversity rad": float(held.std(axis=0).mean()) if len(held) > 1 else None})
            print({k: v for k, v in rows[-1].items() if k != "failures"}, flush=True)
        save(args.out, "cpu", {"machine": info, "num": args.num, "seed": args.seed, "rows": rows})
    totals = []
    for hand_name in [*dict.fromkeys(r["hand"] for r in rows), None]:
        for preshape in args.preshapes:
            sel = [r for r in rows if r["preshape"] == preshape and (hand_name is None or r["hand"] == hand_name)]
            div = [r["held diversity rad"] for r in sel if r["held diversity rad"] is not None]
            totals.append({"hand": hand_name or "ALL", "preshape": preshape, "planned": sum(r["planned"] for r in sel),
                           "held": sum(r["held"] for r in sel), "held diversity rad": float(np.mean(div))})
    print(markdown(totals, ["hand", "preshape", "planned", "held", "held diversity rad"]))
    save(args.out, "cpu", {"machine": info, "num": args.num, "seed": args.seed, "rows": rows, "totals": totals})


if __name__ == "__main__":
    main()
