"""Mesh hands against the same hand built from primitives (issue 17, "mesh hands": at most 1.5x).

    python bench/mesh_hands.py [--hands FILE ...] [--object 005_tomato_soup_can] [--batch 16] [--device cpu]
        [--rounds 3]

Per third-party hand file (default: robosuite-models' Schunk SVH MJCF, 15 mesh shapes, and pybullet's Franka Panda
URDF), three variants of the SAME description, same seeds:
- "mesh, BVH": mesh shapes queried through their BVHs everywhere (load_hand(mesh_grids=False), the code before);
- "mesh, grids": the search reads each mesh's signed-distance grid (warpgrasp.hand_grids; the default);
- "boxes": every mesh shape replaced by its bounding box in the shape frame (the same hand from primitives).
Planning seconds: the best of --rounds identical calls per variant, the variants interleaved, after one call that
compiles; valid counts use the default rule.
"""

from __future__ import annotations

import argparse
import copy
import os
import sys
import time
import warnings

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from common import machine, markdown, package_files, parse_changes, quiet_object, save  # noqa: E402


def default_hands() -> list:
    return package_files((("robosuite_models", ("assets", "grippers", "schunk_svh_right_hand.xml")),
                          ("pybullet_data", ("franka_panda", "panda.urdf"))))


def boxed(desc):
    """A copy of the description with every mesh shape replaced by its bounding box (shape frame)."""
    desc = copy.deepcopy(desc)
    for s in desc.shapes:
        if s.kind != "mesh":
            continue
        lo, hi = s.vertices.min(axis=0), s.vertices.max(axis=0)
        shift = np.eye(4)
        shift[:3, 3] = (lo + hi) / 2
        s.kind, s.xform, s.size = "box", s.xform @ shift, np.maximum((hi - lo) / 2, 1e-4)
        s.vertices = s.faces = None
    return desc


def load_variant(path: str, variant: str, device: str):
    import warpgrasp as wg
    from warpgrasp.hand_description import read_description
    from warpgrasp.hand_model import _build

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # no spec beside third-party files: inferred fields
        if variant == "boxes":
            return _build(boxed(read_description(path)), {}, path, device)
        return wg.load_hand(path, device=device, mesh_grids=variant == "mesh, grids")


VARIANTS = ("mesh, BVH", "mesh, grids", "boxes")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--hands", nargs="+", default=None, help="URDF / MJCF files (default: see the docstring)")
    p.add_argument("--object", default="005_tomato_soup_can")
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--device", default="cpu")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--rounds", type=int, default=3, help="timed plans per variant, interleaved; the best is the row")
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=VARIANTS,
                   help="hand forms to time (the ratio needs 'boxes')")
    p.add_argument("--plan", default="", help="PlanOptions changes of every plan, e.g. 'seed_narrow_roll=0'")
    p.add_argument("--out", default="mesh-hands")
    args = p.parse_args(argv)

    import warp as wp

    wp.config.quiet = True
    import warpgrasp as wg

    obj = quiet_object(args.object, args.device)
    options = wg.PlanOptions().replace(**parse_changes(args.plan))
    rows, written = [], None
    variants = [v for v in VARIANTS if v in args.variants]
    for path in args.hands or default_hands():
        hands, load_s, seconds, grasps = {}, {}, {v: [] for v in variants}, {}
        for variant in variants:
            t = time.perf_counter()
            hands[variant] = load_variant(path, variant, args.device)
            load_s[variant] = time.perf_counter() - t
            wg.plan(hands[variant], obj, args.batch, seed=args.seed, options=options)  # compile
        for _ in range(args.rounds):  # the variants interleaved, so that all see the same machine load
            for variant in variants:
                t = time.perf_counter()
                grasps[variant] = wg.plan(hands[variant], obj, args.batch, seed=args.seed, options=options)
                seconds[variant].append(time.perf_counter() - t)
        for variant in variants:
            hand, g, sec = hands[variant], grasps[variant], min(seconds[variant])
            kinds = {}
            for s in hand.description.shapes:
                kinds[s.kind] = kinds.get(s.kind, 0) + 1
            rows.append({"hand": os.path.basename(path), "variant": variant, "dof": hand.dof, "shapes": kinds,
                         "batch": args.batch, "load_s": load_s[variant], "plan_s": sec,
                         "plan_s_all": seconds[variant], "grasps_per_s": args.batch / sec,
                         "valid": int(g.valid.sum())})
            print({k: v for k, v in rows[-1].items()}, file=sys.stderr, flush=True)
        base = next(r for r in rows[-len(variants):] if r["variant"] == "boxes")
        for r in rows[-len(variants):]:
            r["cost_vs_boxes"] = r["plan_s"] / base["plan_s"]
        written = save(args.out, args.device, {"machine": machine(args.device), "args": vars(args), "rows": rows})
    print(markdown(rows, ["hand", "variant", "dof", "batch", "plan_s", "grasps_per_s", "valid", "cost_vs_boxes"]))
    print(f"wrote {written}" if written else "no hand file found (robosuite-models / pybullet_data)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
