"""`warpgrasp validate`: shake-test a grasp file in simulation and write a JSON report.

Wire it into the main command line with `register(subparsers)` (warpgrasp/cli.py keeps the list of registrars).
"""

from __future__ import annotations

import json

from .protocols import DEFAULT_PROTOCOL, PROTOCOLS, describe

__all__ = ["register", "cmd_validate"]

EXAMPLE = ("example: warpgrasp validate --hand parallel_jaw --object cube --grasps grasps.npz "
           "--report report.json --protocol dexgraspbench")


def cmd_validate(args) -> int:
    import warpgrasp as wg
    from warpgrasp.grasps import Grasps
    from warpgrasp.sim import SimOptions, validate

    device = args.device
    hand = wg.load_hand(args.hand, device=device)
    obj = wg.load_object(args.object, device=device)
    grasps = Grasps.load(args.grasps, hand=hand)
    kw = {"protocol": args.protocol}
    if args.backend is not None:
        kw["backend"] = args.backend
    if args.push_time is not None:
        kw["push_time"] = args.push_time
    if args.full_windows:
        kw["steady_exit"] = False
    if args.warp_schedule is not None:
        kw["warp_schedule"] = args.warp_schedule
    opt = SimOptions(**kw)
    report = validate(hand, obj, grasps, device=device, options=opt, progress=args.progress)
    report.save_json(args.report)
    if args.json:
        print(json.dumps(report.to_dict(per_grasp=False)))
    else:
        print(f"{report.summary()}; wrote {args.report}")
    return 0


def register(subparsers) -> None:
    """Add the `validate` subcommand to an argparse subparsers object."""
    v = subparsers.add_parser("validate", help="shake-test grasps in simulation (Newton + MuJoCo) and write a report",
                              epilog=EXAMPLE)
    v.add_argument("--hand", required=True, help="shipped hand name or URDF / MJCF path")
    v.add_argument("--object", required=True, help="shipped object name (box, cube, can, sphere, bottle) or mesh path")
    v.add_argument("--grasps", required=True, help="grasp file (.npz) written by `warpgrasp plan`")
    v.add_argument("--report", required=True, help="output JSON report")
    v.add_argument("--device", default="cpu", help="Warp device: cpu (MuJoCo C) or cuda[:N] (mujoco_warp); "
                                                   "default cpu")
    v.add_argument("--backend", default=None, choices=["auto", "mujoco_cpu", "mujoco_warp"],
                   help="simulator backend (default: from the device)")
    v.add_argument("--protocol", default=DEFAULT_PROTOCOL, choices=sorted(PROTOCOLS),
                   help="shake test: " + "; ".join(f"{n}: {describe(n)}" for n in sorted(PROTOCOLS))
                   + f" (default {DEFAULT_PROTOCOL})")
    v.add_argument("--push-time", type=float, default=None,
                   help="seconds per push direction (default: the protocol's, 2 s for dexgraspbench); 1 s agreed "
                        "with the 2 s verdicts on 158 of 160 Allegro grasps (README, shake-test levers)")
    v.add_argument("--full-windows", action="store_true",
                   help="run every push window to its end (default: a window ends once the object is at rest; the "
                        "full windows' verdict on 768 of 768 planned grasps, README 'Steady exit')")
    v.add_argument("--warp-schedule", default=None, choices=["directions", "queue"],
                   help="mujoco_warp: six worlds per grasp (directions, default) or one world per grasp with the "
                        "directions in turn (queue)")
    v.add_argument("--json", action="store_true", help="print the summary as one JSON line")
    v.add_argument("--progress", action="store_true", help="show a progress bar")
    v.set_defaults(func=cmd_validate)
