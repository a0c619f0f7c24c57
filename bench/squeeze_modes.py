"""Squeeze targets compared on the same planned grasps: the fraction squeeze against the force squeeze (BODex's,
warpgrasp.squeeze_force), each shake-tested under the default strict protocol.

    python bench/squeeze_modes.py [--hands barrett allegro shadow leap] [--objects ...] [--num 12]
        [--variants fraction "force 6 N, 5 mm" ...] [--out squeeze-modes]

Per (hand, object): plan `num` grasps once (PlanOptions defaults), then validate EVERY planned grasp with each
variant's squeeze poses (nothing else changes). Writes held counts and failures per variant, per pair and per hand,
after every pair (bench/results/<out>-<device>-<date>.json).
"""

import dataclasses
import time

import numpy as np

from common import UNTUNED_OBJECTS, machine, markdown, pair_parser, pairs, per_hand, save

VARIANTS = {
    "fraction": dict(squeeze_mode="fraction"),
    "force 6 N, 3 mm": dict(squeeze_mode="force", squeeze_force=6.0, squeeze_contact_distance=0.003),
    "force 6 N, 5 mm": dict(squeeze_mode="force", squeeze_force=6.0, squeeze_contact_distance=0.005),
    "force 15 N, 5 mm": dict(squeeze_mode="force", squeeze_force=15.0, squeeze_contact_distance=0.005),
}


def main():
    p = pair_parser(__doc__, UNTUNED_OBJECTS, "squeeze-modes", VARIANTS)
    p.add_argument("--threads", type=int, default=0, help="MuJoCo C threads (0 = every core)")
    args = p.parse_args()
    counts = ["planned", "valid", *args.variants]

    import warp as wp

    wp.config.quiet = True
    import warpgrasp as wg
    from warpgrasp.sim import SimOptions
    from warpgrasp.squeeze_force import squeeze_targets

    opt, sim = wg.PlanOptions(), SimOptions(threads=args.threads)
    info, rows = machine("cpu"), []
    for hand_name, hand, obj_name, obj in pairs(args.hands, args.objects):
        g = wg.plan(hand, obj, args.num, seed=args.seed, options=opt)
        row = {"hand": hand_name, "object": obj_name, "planned": len(g), "valid": int(g.valid.sum())}
        for name in args.variants:
            t = time.perf_counter()
            sq = squeeze_targets(hand, obj, g.pose, opt.replace(**VARIANTS[name]))
            t_sq = time.perf_counter() - t
            r = wg.validate(hand, obj, dataclasses.replace(g, squeeze=sq), options=sim)
            row[name] = int(r.success.sum())
            row[f"{name} held of valid"] = int((r.success & g.valid).sum())
            row[f"{name} failures"] = r.failure_counts()
            row[f"{name} squeeze s"] = t_sq
            row[f"{name} max joint move rad"] = float(np.abs(sq[:, 9:] - g.pose[:, 9:]).max())
        rows.append(row)
        print(hand_name, obj_name, {k: row[k] for k in ["planned", "valid"] + args.variants}, flush=True)
        save(args.out, "cpu", {"machine": info, "protocol": sim.protocol, "num": args.num, "seed": args.seed,
                               "variants": {k: VARIANTS[k] for k in args.variants}, "rows": rows,
                               "per_hand": per_hand(rows, counts)})
    print(markdown(per_hand(rows, counts), ["hand", "planned"] + args.variants))


if __name__ == "__main__":
    main()
