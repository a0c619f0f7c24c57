"""Does penetration at the start make planned grasps fail the strict shake test? The same planned grasps
validated as planned and after warpgrasp.sim.relax (contacts push penetrating fingers out, wrist fixed).

    python bench/relax_planned.py [--hands barrett allegro shadow leap] [--objects ...] [--num 12]

Per (hand, object): plan `num` grasps (PlanOptions defaults), validate every one (default strict protocol, MuJoCo
C), relax them (SimOptions defaults) and validate again. Rows: held, failures, planner penetration (median mm),
MuJoCo start depth (median mm). Written after every pair (bench/results/<out>-cpu-<date>.json).
"""

import time

import numpy as np

from common import PLANNER_SELECTION_OBJECTS, machine, markdown, pair_parser, pairs, save



def main():
    args = pair_parser(__doc__, PLANNER_SELECTION_OBJECTS, "relax-planned").parse_args()

    import warp as wp

    wp.config.quiet = True
    import warpgrasp as wg
    from warpgrasp.sim import relax

    info, rows = machine("cpu"), []
    for hand_name, hand, obj_name, obj in pairs(args.hands, args.objects):
        g = wg.plan(hand, obj, args.num, seed=args.seed)
        t = time.perf_counter()
        relaxed = relax(hand, obj, g)
        row = {"hand": hand_name, "object": obj_name, "planned": len(g), "relax s": time.perf_counter() - t}
        for name, gg in (("as planned", g), ("relaxed", relaxed)):
            r = wg.validate(hand, obj, gg)
            row[name] = int(r.success.sum())
            row[f"{name} failures"] = r.failure_counts()
            row[f"{name} penetration p50 mm"] = float(np.median(gg.penetration_mm))
            row[f"{name} start depth p50 mm"] = float(np.nanmedian(r.start_penetration_mm))
        rows.append(row)
        print(hand_name, obj_name, {k: (round(v, 2) if isinstance(v, float) else v) for k, v in row.items()
                                    if "failures" not in k}, flush=True)
        save(args.out, "cpu", {"machine": info, "num": args.num, "seed": args.seed, "rows": rows})
    totals = [{"hand": h, **{k: sum(r[k] for r in rows if r["hand"] == h) for k in ("planned", "as planned",
                                                                                   "relaxed")}}
              for h in dict.fromkeys(r["hand"] for r in rows)]
    print(markdown(totals, ["hand", "planned", "as planned", "relaxed"]))


if __name__ == "__main__":
    main()
