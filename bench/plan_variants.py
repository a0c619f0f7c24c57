"""PlanOptions variants against the strict shake test: the same seeds planned with each variant, every planned grasp
shake-tested under the default protocol.

    python bench/plan_variants.py --variants "weight_force_closure=1" "weight_force_closure=3" [--hands ...]
        [--objects ...] [--num 16] [--out plan-variants]

A variant is NAME=VALUE[,NAME=VALUE] of PlanOptions fields, or open:JOINT=VALUE[,JOINT=VALUE] of the hand's open
pose (rad; the seeds' and pre-grasps' pose, the spec's open_pose), e.g. "open:THJ5=0"; "defaults" (today's
PlanOptions and spec) always runs first.
Per (hand, object, variant): held of planned, failures, valid (the planner's rule), mean opposition of the planned
grasps (checks.opposition: 1 antipodal, <= 0 one-sided), diversity of the held grasps (joint std, rad) and plan
seconds. Written after every pair (bench/results/<out>-cpu-<date>.json).
"""

import dataclasses
import time

import numpy as np

from common import PLANNER_SELECTION_OBJECTS, machine, markdown, pair_parser, pairs, parse_changes, save


def with_open_pose(hand, joints: dict):
    """hand with these open-pose joints changed (unknown names raise)."""
    q = hand.open_q.copy()
    for name, value in joints.items():
        if name not in hand.dof_names:
            raise SystemExit(f"open pose: {name!r} is not a joint of {hand.name}; joints: {', '.join(hand.dof_names)}")
        q[hand.dof_names.index(name)] = float(value)
    return dataclasses.replace(hand, open_q=q)


def main():
    p = pair_parser(__doc__, PLANNER_SELECTION_OBJECTS, "plan-variants")
    p.add_argument("--variants", nargs="+", required=True, help='PlanOptions changes, e.g. "weight_force_closure=1"')
    p.add_argument("--threads", type=int, default=2, help="MuJoCo C threads (0 = every core)")
    p.set_defaults(num=16)
    args = p.parse_args()
    variants = {"defaults": {}, **{v: parse_changes(v.removeprefix("open:")) for v in args.variants}}

    import warp as wp

    wp.config.quiet = True
    import warpgrasp as wg
    from warpgrasp.sim import SimOptions

    sim = SimOptions(threads=args.threads)
    options = {name: wg.PlanOptions().replace(**({} if name.startswith("open:") else changes))  # checks names
               for name, changes in variants.items()}
    info, rows = machine("cpu"), []

    def write(**more):
        save(args.out, "cpu", {"machine": info, "num": args.num, "seed": args.seed, "protocol": sim.protocol,
                               "variants": variants, "rows": rows, **more})

    for hand_name, hand, obj_name, obj in pairs(args.hands, args.objects):
        for name, opt in options.items():
            h = with_open_pose(hand, variants[name]) if name.startswith("open:") else hand
            t = time.perf_counter()
            g = wg.plan(h, obj, args.num, seed=args.seed, options=opt)
            plan_s = time.perf_counter() - t
            r = wg.validate(h, obj, g, options=sim)
            held = g.pose[r.success, 9:]
            rows.append({"hand": hand_name, "object": obj_name, "variant": name, "planned": len(g),
                         "held": int(r.success.sum()), "valid": int(g.valid.sum()),
                         "opposition": float(np.mean(g.terms["opposition"])), "failures": r.failure_counts(),
                         "held diversity rad": float(held.std(axis=0).mean()) if len(held) > 1 else None,
                         "plan s": plan_s})
            print({k: (round(v, 3) if isinstance(v, float) else v) for k, v in rows[-1].items() if k != "failures"},
                  flush=True)
        write()
    totals = []
    for hand_name in [*dict.fromkeys(r["hand"] for r in rows), None]:
        for name in variants:
            sub = [r for r in rows if r["variant"] == name and (hand_name is None or r["hand"] == hand_name)]
            n = sum(r["planned"] for r in sub)
            div = [r["held diversity rad"] for r in sub if r["held diversity rad"] is not None]
            totals.append({"hand": hand_name or "ALL", "variant": name, "planned": n,
                           "held": sum(r["held"] for r in sub), "valid": sum(r["valid"] for r in sub),
                           "opposition": float(np.mean([r["opposition"] for r in sub])),
                           "held diversity rad": float(np.mean(div)) if div else None,
                           "plan s": sum(r["plan s"] for r in sub)})
    write(totals=totals)
    print(markdown(totals, ["hand", "variant", "planned", "held", "valid", "opposition", "held diversity rad",
                            "plan s"]))


if __name__ == "__main__":
    main()
