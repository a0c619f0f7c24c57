"""`warpgrasp make-scene`, `warpgrasp plan-scene` and `warpgrasp refine`.

Wire them into the main command line with `register(subparsers)` (warpgrasp/cli.py keeps the list of registrars).
"""

from __future__ import annotations

import json

__all__ = ["register", "cmd_make_scene", "cmd_plan_scene", "cmd_refine"]

MAKE_EXAMPLES = """examples:
  warpgrasp make-scene --objects 005_tomato_soup_can,010_potted_meat_can,061_foam_brick --out scene.npz
  warpgrasp make-scene --objects can,box,cube --seed 3 --noise-mm 2 --erode 2 --out scene.ply
"""

PLAN_EXAMPLES = """examples:
  warpgrasp plan-scene --hand parallel_jaw --cloud scene.npz --target 1 --num 32 --out grasps.npz
  warpgrasp plan-scene --hand barrett --cloud scene.ply --target 2 --num 64 --steps 120 --out grasps.npz --json
"""

REFINE_EXAMPLES = """examples:
  warpgrasp refine --hand barrett --object can --grasps coarse.npz --steps 13 --out refined.npz
"""


def cmd_make_scene(args) -> int:
    from warpgrasp.errors import OptionsError
    from warpgrasp.scene import make_scene

    names = [o.strip() for o in args.objects.split(",") if o.strip()]
    if not names:
        raise OptionsError("--objects needs at least one name (comma separated)")
    cloud = make_scene(names, seed=args.seed, noise_mm=args.noise_mm, erode_px=args.erode, dilate_px=args.dilate,
                       width=args.width, height=args.height, device=args.device)
    cloud.save(args.out)
    counts = {int(k): int((cloud.labels == k).sum()) for k in range(len(names) + 1)}
    summary = {"command": "make-scene", "objects": list(cloud.names), "points": len(cloud), "label_points": counts,
               "out": args.out}
    if args.json:
        print(json.dumps(summary))
    else:
        per = ", ".join(f"{k}: {n}" for k, n in counts.items())
        print(f"{len(cloud)} points ({per}; 0 = table, then {', '.join(cloud.names)}) -> {args.out}")
    return 0


def cmd_plan_scene(args) -> int:
    import time

    import warpgrasp as wg
    from warpgrasp.errors import OptionsError
    from warpgrasp.options import options_for_steps
    from warpgrasp.scene import load_cloud, plan_in_scene

    if args.num < 1:
        raise OptionsError(f"--num must be >= 1, got {args.num}")
    cloud = load_cloud(args.cloud)
    hand = wg.load_hand(args.hand, device=args.device)
    t0 = time.perf_counter()
    grasps = plan_in_scene(hand, cloud.points, cloud.normals, cloud.labels, args.target, args.num, seed=args.seed,
                           options=options_for_steps(args.steps), table_plane=cloud.table_plane,
                           viewpoint=cloud.camera_position)
    grasps.metadata.update(cloud=args.cloud)
    seconds = time.perf_counter() - t0
    grasps.save(args.out)
    n_valid = int(grasps.valid.sum()) if len(grasps) else 0
    summary = {"command": "plan-scene", "hand": hand.name, "cloud": args.cloud, "target": args.target,
               "num_grasps": len(grasps), "num_valid": n_valid, "seconds": round(seconds, 3), "out": args.out}
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{hand.name} on instance {args.target} of {args.cloud}: {n_valid}/{len(grasps)} valid in "
              f"{seconds:.1f} s -> {args.out} (scene frame)")
    return 0


def cmd_refine(args) -> int:
    import warpgrasp as wg
    from warpgrasp.grasps import Grasps
    from warpgrasp.scene import refine

    hand = wg.load_hand(args.hand, device=args.device)
    obj = wg.load_object(args.object, scale=args.scale, device=hand.device)
    grasps = Grasps.load(args.grasps, hand=hand)
    out = refine(hand, obj, grasps, steps=args.steps)
    out.save(args.out)
    m = out.metadata
    summary = {"command": "refine", "hand": hand.name, "object": obj.name, "num_grasps": len(out),
               "num_valid": int(out.valid.sum()) if len(out) else 0, "steps": args.steps,
               "energy_before_mean": m["energy_before_mean"], "energy_after_mean": m["energy_after_mean"],
               "seconds": round(m["refine_seconds"], 3), "out": args.out}
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"refined {len(out)} grasps in {args.steps} steps: mean energy {m['energy_before_mean']:.3f} -> "
              f"{m['energy_after_mean']:.3f}, {summary['num_valid']} valid -> {args.out}")
    return 0


def register(subparsers) -> None:
    """Add make-scene, plan-scene and refine to an argparse subparsers object."""
    import argparse

    raw = argparse.RawDescriptionHelpFormatter
    m = subparsers.add_parser("make-scene", help="render a synthetic table-top scene to a labelled point cloud",
                              description="Place objects on a table, ray cast them with a virtual depth camera and "
                                          "write the labelled partial cloud (.npz or .ply).",
                              epilog=MAKE_EXAMPLES, formatter_class=raw)
    m.add_argument("--objects", required=True, help="comma-separated YCB names (005_tomato_soup_can or "
                                                    "tomato_soup_can), shipped objects (can, box, ...) or mesh paths")
    m.add_argument("--out", required=True, help="output .npz or .ply")
    m.add_argument("--seed", type=int, default=0, help="placement, yaw, camera azimuth and noise seed (default 0)")
    m.add_argument("--noise-mm", type=float, default=0.0, help="Gaussian depth noise, mm (default 0)")
    m.add_argument("--erode", type=int, default=0, help="erode every object mask by this many pixels")
    m.add_argument("--dilate", type=int, default=0, help="dilate every object mask into the table by this many pixels")
    m.add_argument("--width", type=int, default=480, help="image width, px (default 480)")
    m.add_argument("--height", type=int, default=360, help="image height, px (default 360)")
    m.add_argument("--device", default="cpu", help="Warp device for the ray casts (default cpu)")
    m.add_argument("--json", action="store_true", help="print a JSON summary")
    m.set_defaults(func=cmd_make_scene)

    p = subparsers.add_parser("plan-scene", help="plan grasps of one instance of a segmented scene cloud",
                              description="Plan grasps of the points with label --target; every other point and "
                                          "the table are obstacles. Grasps are in the cloud's frame.",
                              epilog=PLAN_EXAMPLES, formatter_class=raw)
    p.add_argument("--hand", required=True, help="shipped hand name or URDF / MJCF path")
    p.add_argument("--cloud", required=True, help="scene cloud (.npz or .ply with a label property)")
    p.add_argument("--target", type=int, required=True, help="instance label to grasp (1..K; 0 is the table)")
    p.add_argument("--num", type=int, default=32, help="number of grasps (seeds) to optimise (default 32)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--steps", type=int, default=None, help="optimiser steps: up to 10, or a multiple of 10 (default 200 = 20 x 10)")
    p.add_argument("--device", default=None, help="cpu or cuda[:N] (default: Warp's default device)")
    p.add_argument("--out", required=True, help="output grasp file (.npz)")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(func=cmd_plan_scene)

    r = subparsers.add_parser("refine", help="refine coarse grasps (a network's or another planner's) in a few steps",
                              description="Refine grasps with a short DiPGrasp descent, re-matching every step; "
                                          "energies before and after go to the file's metadata.",
                              epilog=REFINE_EXAMPLES, formatter_class=raw)
    r.add_argument("--hand", required=True, help="shipped hand name or URDF / MJCF path")
    r.add_argument("--object", required=True, help="mesh file or shipped object name")
    r.add_argument("--scale", type=float, default=1.0, help="object scale (0.001 for millimetre files)")
    r.add_argument("--grasps", required=True, help="input grasp file (.npz)")
    r.add_argument("--steps", type=int, default=13, help="optimiser steps (default 13)")
    r.add_argument("--device", default=None, help="cpu or cuda[:N] (default: Warp's default device)")
    r.add_argument("--out", required=True, help="output grasp file (.npz)")
    r.add_argument("--json", action="store_true", help="print a JSON summary")
    r.set_defaults(func=cmd_refine)
