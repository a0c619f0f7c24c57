"""Can contact-map fitting find the grasp a map was recorded from? Per (hand, object), up to --num maps the hand
itself recorded in a contact-map pack (warpgrasp.cvae.packs: maps with the poses that made them), each fitted three
ways with the same FitOptions:

- "recorded": the recorded pose itself, 0 steps (its energy: what a perfect fit would reach);
- "from recorded": 300 steps started at the recorded pose (does the optimiser stay at a good minimum?);
- "random": GenDexGrasp's fit, the best of --starts random starts x --steps steps.

Reported per pair (medians over the maps): energy and mean |C - C_target| of each, the share of maps whose random
fit ends below the recorded pose's energy, and the share valid after fitting (the planner's rule, FitOptions'
finishing squeeze included). No shake test.

    python bench/fit_recorded.py --pack multihand_maps.npz [--hands shadow allegro barrett] [--objects ...]
        [--num 8] [--fit-option lr_decay=0.99] [--out fit-recorded]

Result: bench/results/<out>-cpu-<date>.json, written after every pair.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from common import machine, markdown, parse_changes, quiet_hand, quiet_object, save  # noqa: E402

HELD_OUT = ["007_tuna_fish_can", "016_pear", "021_bleach_cleanser", "025_mug", "054_softball"]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--pack", required=True, help="contact-map pack (.npz) with poses and hands")
    p.add_argument("--hands", nargs="+", default=["shadow", "allegro", "barrett"])
    p.add_argument("--objects", nargs="+", default=HELD_OUT)
    p.add_argument("--num", type=int, default=8)
    p.add_argument("--starts", type=int, default=32)
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--fit-option", action="append", default=[], metavar="NAME=VALUE")
    p.add_argument("--out", default="fit-recorded")
    args = p.parse_args(argv)

    import warp as wp

    wp.config.quiet = True
    from warpgrasp.cvae.model import sharpen_maps
    from warpgrasp.gendex import FitOptions, fit_contact_map

    changes = parse_changes(",".join(args.fit_option))
    opt = FitOptions(**changes)
    pack = np.load(args.pack)
    names = [str(n) for n in pack["object_names"]]
    rows, path = [], None
    for hand_name in args.hands:
        hand = quiet_hand(hand_name)
        for obj_name in args.objects:
            if obj_name not in names:
                continue
            i = names.index(obj_name)
            mine = np.flatnonzero((pack["object_index"] == i) & (pack["hands"] == hand_name))
            if not len(mine):
                continue
            mine = np.random.default_rng(args.seed).choice(mine, size=min(args.num, len(mine)), replace=False)
            obj = quiet_object(obj_name)
            maps = sharpen_maps(pack["maps"][mine].astype(np.float64))
            recorded = pack["poses"][mine][:, :hand.pose_size].astype(np.float64)
            fits = {"recorded": fit_contact_map(hand, obj, maps, num_starts=1, steps=0, start_poses=recorded,
                                                options=opt, return_all=True),
                    "from recorded": fit_contact_map(hand, obj, maps, num_starts=1, steps=args.steps,
                                                     start_poses=recorded, options=opt, return_all=True),
                    "random": fit_contact_map(hand, obj, maps, num_starts=args.starts, steps=args.steps,
                                              seed=args.seed, options=opt)}
            row = {"hand": hand_name, "object": obj_name, "maps": len(mine)}
            for name, g in fits.items():
                row[f"E {name}"] = float(np.median(g.energy))
                row[f"mae {name}"] = float(np.median(g.terms["contact_mae"]))
                row[f"valid {name}"] = float(np.mean(g.valid))
            row["random below recorded"] = float(np.mean(fits["random"].energy < fits["recorded"].energy))
            rows.append(row)
            print(row, file=sys.stderr, flush=True)
            path = save(args.out, "cpu", {"machine": machine("cpu"), "args": vars(args), "rows": rows})
    cols = ["hand", "object", "maps", "E recorded", "E from recorded", "E random", "random below recorded",
            "valid recorded", "valid from recorded", "valid random"]
    print(markdown(rows, cols))
    print(f"wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
