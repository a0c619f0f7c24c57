"""Noise robustness: valid rate and shake-test success vs Gaussian point-cloud noise.

    python bench/noise.py [--hands barrett schunk_svh] [--objects 005_tomato_soup_can 010_potted_meat_can]
                          [--sigmas 0 1 2 5] [--num 8] [--points 2048] [--steps 200] [--device cpu]

Each object is given to the planner as a point cloud: `--points` area-weighted samples of its YCB mesh, Gaussian
noise of standard deviation sigma (mm) added to every coordinate, normals re-estimated from the noisy points (PCA,
k = 16, oriented away from the centroid), `ObjectModel.from_points`. The planner's own check runs on that cloud
(valid %); the same grasps are then checked against the TRUE mesh (mesh-valid %: same thresholds) and shake-tested
on the TRUE mesh (warpgrasp.sim.validate: success % of the cloud-valid grasps and of all grasps). Prints a markdown
table and writes JSON (atomic) under bench/results/, naming the machine (CPU model / GPU).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.dirname(HERE))

from common import machine, markdown, save  # noqa: E402

FALLBACK = {"005_tomato_soup_can": "can", "010_potted_meat_can": "box"}


def noisy_cloud(mesh_obj, count: int, sigma_m: float, rng, device):
    import numpy as np

    import warpgrasp as wg
    from warpgrasp.object_model import estimate_normals
    from warpgrasp.sampling import sample_surface

    pts, _, _ = sample_surface(mesh_obj.vertices, mesh_obj.faces, count, rng)
    if sigma_m > 0:
        pts = pts + rng.normal(0.0, sigma_m, size=pts.shape)
    nrm = estimate_normals(pts)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return wg.ObjectModel.from_points(pts, nrm, name=f"{mesh_obj.name}_cloud", device=device)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--hands", nargs="+", default=["barrett", "schunk_svh"])
    p.add_argument("--objects", nargs="+", default=["005_tomato_soup_can", "010_potted_meat_can"])
    p.add_argument("--sigmas", nargs="+", type=float, default=[0.0, 1.0, 2.0, 5.0], help="noise, mm")
    p.add_argument("--num", type=int, default=8, help="grasps planned per (hand, object, sigma)")
    p.add_argument("--points", type=int, default=2048, help="cloud size")
    p.add_argument("--steps", type=int, default=200, help="optimiser steps (x 10 re-matching)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="cpu")
    p.add_argument("--out", default=None, help="JSON path (default bench/results/noise-<device>-<date>.json)")
    args = p.parse_args(argv)

    import numpy as np
    import warp as wp

    wp.config.quiet = True
    import warpgrasp as wg
    from warpgrasp.checks import is_valid
    from warpgrasp.options import options_for_steps
    from warpgrasp.scene.synthetic import resolve_mesh
    from warpgrasp.sim import SimOptions, validate

    info = machine(args.device)
    opt = options_for_steps(args.steps)
    rows, t_all = [], time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        objects = []
        for name in args.objects:
            try:
                mesh, src, short = resolve_mesh(name)
            except Exception:
                mesh, src, short = resolve_mesh(FALLBACK.get(name, name))
            objects.append(wg.load_object(mesh, name=short, device=args.device))
        hands = [wg.load_hand(h, device=args.device) for h in args.hands]
    for hand in hands:
        for sigma in args.sigmas:
            t0 = time.perf_counter()
            n = n_valid = n_mesh_valid = n_hold = n_hold_valid = 0
            for k, true_obj in enumerate(objects):
                rng = np.random.default_rng([args.seed, k, int(round(sigma * 1000))])
                cloud = noisy_cloud(true_obj, args.points, sigma * 1e-3, rng, args.device)
                g = wg.plan(hand, cloud, args.num, seed=args.seed + k, options=opt)
                if len(g) == 0:
                    continue
                chk = wg.final_check(hand, true_obj, g.pose, opt)
                mesh_valid = is_valid(chk, opt)  # the planner's rule, on the true mesh
                rep = validate(hand, true_obj, g, options=SimOptions())
                n += len(g)
                n_valid += int(g.valid.sum())
                n_mesh_valid += int(mesh_valid.sum())
                n_hold += int(rep.success.sum())
                n_hold_valid += int((rep.success & g.valid).sum())
            pct = (lambda a, b: 100.0 * a / b if b else 0.0)
            row = {"hand": hand.name, "sigma_mm": sigma, "grasps": n, "valid_%": pct(n_valid, n),
                   "mesh_valid_%": pct(n_mesh_valid, n), "shake_of_valid_%": pct(n_hold_valid, n_valid),
                   "shake_all_%": pct(n_hold, n), "seconds": time.perf_counter() - t0}
            rows.append(row)
            print(f"{hand.name:<11} sigma {sigma:4.1f} mm: valid {row['valid_%']:5.1f}%  mesh-valid "
                  f"{row['mesh_valid_%']:5.1f}%  hold (valid) {row['shake_of_valid_%']:5.1f}%  hold (all) "
                  f"{row['shake_all_%']:5.1f}%  ({row['seconds']:.0f} s)", flush=True)
    where = info.get("gpu") or f"{info['cpu']} ({info['cores']} cores)"
    table = markdown(rows, ["hand", "sigma_mm", "grasps", "valid_%", "mesh_valid_%", "shake_of_valid_%",
                            "shake_all_%", "seconds"])
    print(f"\nNoise robustness on {where}, objects {', '.join(o.name for o in objects)} as {args.points}-point "
          f"clouds, {args.num} grasps each, {args.steps} steps; total {time.perf_counter() - t_all:.0f} s\n")
    print(table)
    payload = {"machine": info, "machine_name": where, "objects": [o.name for o in objects], "points": args.points,
               "grasps_per_object": args.num, "steps": args.steps, "sigmas_mm": args.sigmas, "rows": rows,
               "table_markdown": table, "seconds": time.perf_counter() - t_all}
    if args.out:
        from warpgrasp.io import atomic_write
        import json

        def write(tmp):
            with open(tmp, "w") as f:
                json.dump(payload, f, indent=1)

        atomic_write(args.out, write)
        path = args.out
    else:
        path = save("noise", args.device, payload)
    md = os.path.splitext(path)[0] + ".md"
    from warpgrasp.io import atomic_write

    def write_md(tmp):
        with open(tmp, "w") as f:
            f.write(f"# Noise robustness ({where})\n\n{table}")

    atomic_write(md, write_md)
    print(f"wrote {path} and {md}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
