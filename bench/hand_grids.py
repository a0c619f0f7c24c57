"""Loading a mesh hand: building its mesh shapes' distance grids on one thread, on every core, and reading them from
the disk cache (warpgrasp.hand_grids).

    python bench/hand_grids.py [--hands FILE ...] [--device cpu] [--rounds 3]

Per hand file (default: pybullet's Franka Panda URDF and robosuite-models' Schunk SVH MJCF), the best of --rounds
calls each: `load_hand` with mesh_grids=False (no grids, the floor), `mesh_shape_grids` with cache=False on 1 thread
and on every core, and `load_hand` reading a warm cache (a fresh cache folder per run). The grids of every variant
are checked equal.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
import warnings

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from common import machine, markdown, package_files, save  # noqa: E402


def default_hands() -> list:
    return package_files((("pybullet_data", ("franka_panda", "panda.urdf")),
                          ("robosuite_models", ("assets", "grippers", "schunk_svh_right_hand.xml"))))


def best(fn, rounds: int) -> tuple:
    out, times = None, []
    for _ in range(rounds):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--hands", nargs="*", default=None)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--out", default="hand-grids")
    args = ap.parse_args(argv)
    os.environ["WARPGRASP_FIELD_CACHE"] = tempfile.mkdtemp(prefix="warpgrasp-hand-grids-")
    import warp as wp

    import warpgrasp as wg
    from warpgrasp import hand_grids

    wp.load_module(hand_grids.hand_shapes, device=args.device)  # compile outside the timings
    rows = []
    for path in args.hands or default_hands():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # no spec beside third-party files: inferred fields
            no_grids, hand = best(lambda: wg.load_hand(path, device=args.device, mesh_grids=False), args.rounds)
            shapes = hand.description.shapes
            meshes = hand_grids.shape_meshes(shapes, args.device)
            one, g1 = best(lambda: hand_grids.mesh_shape_grids(shapes, meshes, args.device, cache=False, threads=1),
                           args.rounds)
            every, gn = best(lambda: hand_grids.mesh_shape_grids(shapes, meshes, args.device, cache=False),
                             args.rounds)
            wg.load_hand(path, device=args.device)  # fills the cache
            cached, hc = best(lambda: wg.load_hand(path, device=args.device), args.rounds)
        values = g1["grid_values"].numpy()
        same = bool(np.array_equal(values, gn["grid_values"].numpy())
                    and np.array_equal(values, hc.shapes.grid_values.numpy()))
        rows.append({"hand": os.path.basename(path), "mesh shapes": sum(s.kind == "mesh" for s in shapes),
                     "grid nodes": int(len(values)), "load without grids s": round(no_grids, 2),
                     "grids, 1 thread s": round(one, 2), "grids, every core s": round(every, 2),
                     "cached load s": round(cached, 2), "same grids": same})
        print(rows[-1], flush=True)
    cols = list(rows[0])
    print(markdown(rows, cols))
    print(save(args.out, args.device, {"machine": machine(args.device), "rounds": args.rounds, "rows": rows}))


if __name__ == "__main__":
    main()
