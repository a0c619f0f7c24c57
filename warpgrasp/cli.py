"""The `warpgrasp` command line. User mistakes print one line and exit with status 2."""

from __future__ import annotations

import argparse
import json
import sys

__all__ = ["main"]

EXAMPLES = """examples:
  warpgrasp hands
  warpgrasp show-hand barrett --out barrett.glb
  warpgrasp plan --hand barrett --object can --num 64 --out grasps.npz
"""


def _cmd_hands(args) -> int:
    import warpgrasp as wg

    rows = []
    for name in wg.list_hands():
        hand = wg.load_hand(name, device="cpu")
        rows.append({"name": name, "dof": hand.dof, "links": hand.link_count, "palm": hand.spec.palm_link})
    if args.json:
        print(json.dumps(rows))
    else:
        for r in rows:
            print(f"{r['name']:<14} dof {r['dof']:>2}  links {r['links']:>2}  palm {r['palm']}")
    return 0


def _cmd_show_hand(args) -> int:
    import warpgrasp as wg
    from warpgrasp.export import hand_scene_open_closed, save_scene

    hand = wg.load_hand(args.hand, device="cpu")
    save_scene(hand_scene_open_closed(hand), args.out)
    print(f"wrote {args.out}: {hand.name} open (left) and closed (right), {hand.dof} joints")
    return 0


def _cmd_plan(args) -> int:
    import time

    import warpgrasp as wg

    t0 = time.perf_counter()
    hand = wg.load_hand(args.hand, device=args.device)
    obj = wg.load_object(args.object, scale=args.scale, device=hand.device)
    opts = wg.PlanOptions() if args.steps is None else wg.PlanOptions(outer_steps=max(1, args.steps // 10), inner_steps=10)
    t1 = time.perf_counter()
    grasps = wg.plan(hand, obj, args.num, seed=args.seed, options=opts, progress=not args.json)
    seconds = time.perf_counter() - t1
    grasps.save(args.out)
    n_valid = int(grasps.valid.sum()) if len(grasps) else 0
    summary = {"hand": hand.name, "object": obj.name, "num_grasps": len(grasps), "num_valid": n_valid,
               "seconds": round(seconds, 3), "load_seconds": round(t1 - t0, 3),
               "valid_grasps_per_second": round(n_valid / max(seconds, 1e-9), 3), "device": hand.device,
               "out": args.out}
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{hand.name} on {obj.name}: {n_valid}/{len(grasps)} valid in {seconds:.1f} s "
              f"({summary['valid_grasps_per_second']:.2f} valid grasps/s, {hand.device}) -> {args.out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="warpgrasp", description="Grasp synthesis for any robot hand (NVIDIA Warp).",
                                epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)
    h = sub.add_parser("hands", help="list the shipped hands with their DOF")
    h.add_argument("--json", action="store_true", help="print a JSON list")
    h.set_defaults(func=_cmd_hands)
    s = sub.add_parser("show-hand", help="write a hand at its open and closed poses as a viewable file",
                       epilog="example: warpgrasp show-hand allegro --out allegro.glb")
    s.add_argument("hand", help="shipped hand name or URDF / MJCF path")
    s.add_argument("--out", required=True, help="output file (.glb, .obj, .ply, .stl)")
    s.set_defaults(func=_cmd_show_hand)
    pl = sub.add_parser("plan", help="plan grasps with DiPGrasp",
                        epilog="example: warpgrasp plan --hand barrett --object can --num 64 --out grasps.npz")
    pl.add_argument("--hand", required=True, help="shipped hand name or URDF / MJCF path")
    pl.add_argument("--object", required=True, help="mesh file or shipped object name (box, cube, can, sphere, bottle)")
    pl.add_argument("--num", type=int, default=64, help="number of grasps (seeds) to optimise")
    pl.add_argument("--seed", type=int, default=0)
    pl.add_argument("--device", default=None, help="cpu or cuda (default: Warp's default device)")
    pl.add_argument("--scale", type=float, default=1.0, help="object scale (0.001 for millimetre files)")
    pl.add_argument("--steps", type=int, default=None, help="optimiser steps (default 200 = 20 x 10)")
    pl.add_argument("--out", required=True, help="output .npz")
    pl.add_argument("--json", action="store_true", help="print a JSON summary")
    pl.set_defaults(func=_cmd_plan)
    for register in _PLUGINS:
        register(sub)
    return p


def _sim_register(sub):
    from warpgrasp.sim.cli import register

    register(sub)


_PLUGINS = [_sim_register]  # subcommands that live beside their modules


def main(argv=None) -> int:
    from warpgrasp.errors import WarpGraspError

    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (WarpGraspError, FileNotFoundError) as e:
        print(f"warpgrasp {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"warpgrasp {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
