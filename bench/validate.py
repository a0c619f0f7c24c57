"""Shake-test throughput and success on planned-valid grasps, per hand, object, backend, device and protocol.

    python bench/validate.py --device cpu --hands allegro --objects 010_potted_meat_can 014_lemon --grasps 32
    python bench/validate.py --device cuda:0 --hands allegro shadow --grasps 512 --agreement   # GPU session

Grasps come from `warpgrasp.plan` on the device (planned until `--grasps` valid ones exist, `valid` kept), so the
timed grasps are the ones a dataset would validate. Each (hand, object, protocol, backend) is validated once
untimed at the SAME batch size (scene build, kernel compilation, CUDA graphs), then timed. With a CUDA device the
MuJoCo C backend runs on the host's CPU cores on the same grasps, and the verdict agreement of the two backends is
reported. `--levers` measures cheaper settings against the full protocol on the CPU backend (verdict agreement, and
time): shorter push windows, no noslip, coarser drift sampling. `--warp-levers` does the same on CUDA for the
mujoco_warp backend (solver / line-search iteration caps, tolerance, worlds per launch, push window), each judged by
its verdict agreement with MuJoCo C at the protocol's full settings on the same grasps (`--tile K` repeats the grasps
K times so that world counts above 6 x grasps can be timed; the verdicts of a repeated grasp are compared with its
one C verdict). Prints markdown and writes bench/results/validate-<device>-<date>.json (rewritten after every
(hand, object), so a cut-off run keeps what it measured).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.dirname(HERE))

from common import machine, markdown, object_path, parse_changes, quiet_hand, save  # noqa: E402

DEFAULT_OBJECTS = ["010_potted_meat_can", "014_lemon", "006_mustard_bottle", "077_rubiks_cube"]  # not used in tuning

# mujoco_warp levers (--warp-levers NAME ...): SimOptions changes timed against the protocol's settings
WARP_LEVERS = {
    "iterations 30": dict(iterations=30),
    "iterations 20": dict(iterations=20),
    "iterations 10": dict(iterations=10),
    "ls_iterations 20": dict(ls_iterations=20),
    "iterations 20, ls 20": dict(iterations=20, ls_iterations=20),
    "iterations 10, ls 20": dict(iterations=10, ls_iterations=20),
    "tolerance 1e-5": dict(tolerance=1e-5),
    "iterations 20, ls 20, tolerance 1e-5": dict(iterations=20, ls_iterations=20, tolerance=1e-5),
    "noslip off": dict(noslip_iterations=0),
    "pyramidal cone": dict(cone="pyramidal"),
    "push_time 1 s": dict(push_time=1.0),
    "queue": dict(warp_schedule="queue"),
    "queue, steady exit": dict(warp_schedule="queue", steady_exit=True),
    "queue, steady exit, worlds 512": dict(warp_schedule="queue", steady_exit=True, worlds=512),
    "queue, steady exit, worlds 1024": dict(warp_schedule="queue", steady_exit=True, worlds=1024),
    "queue, steady exit, iterations 20, ls 20": dict(warp_schedule="queue", steady_exit=True, iterations=20,
                                                     ls_iterations=20),
    "queue, steady exit, worlds 1024, iterations 20, ls 20": dict(warp_schedule="queue", steady_exit=True,
                                                                  worlds=1024, iterations=20, ls_iterations=20),
    "queue, steady exit, worlds 1024, maxhullvert 32": dict(warp_schedule="queue", steady_exit=True, worlds=1024,
                                                            maxhullvert=32),
    "queue, steady exit, worlds 1024, 8 parts": dict(warp_schedule="queue", steady_exit=True, worlds=1024,
                                                     decomposition_max_parts=8),
    "queue, steady exit, worlds 1024, noslip off": dict(warp_schedule="queue", steady_exit=True, worlds=1024,
                                                        noslip_iterations=0),
    "maxhullvert 32": dict(maxhullvert=32),
    "8 parts": dict(decomposition_max_parts=8),
    "16 parts": dict(decomposition_max_parts=16),
    "worlds 768": dict(worlds=768),
    "worlds 12288": dict(worlds=12288),
    "iterations 20, ls 20, noslip off": dict(iterations=20, ls_iterations=20, noslip_iterations=0),
    "iterations 10, ls 20, push_time 1 s": dict(iterations=10, ls_iterations=20, push_time=1.0),
    "iterations 10, ls 20, noslip off, push_time 1 s": dict(iterations=10, ls_iterations=20, noslip_iterations=0,
                                                             push_time=1.0),
}



def planned_valid(hand, obj, count: int, seed: int = 0, max_rounds: int = 4, batch: int = 0):
    """Grasps (warpgrasp.Grasps) that passed the planner's check: up to `count`, planned in rounds of
    max(batch, 1.5 x the missing count)."""
    import numpy as np

    import warpgrasp as wg

    kept, have = [], 0
    for r in range(max_rounds):
        v = wg.plan(hand, obj, max(8, batch, int(1.5 * (count - have)) + 4), seed=seed + r).valid_only()
        kept.append(v)
        have += len(v)
        if have >= count:
            break
    if have == 0:
        raise RuntimeError(f"the planner found no valid grasp of {hand.name} on {obj.name}")

    def cat(name):
        return np.concatenate([getattr(k, name) for k in kept])[:count]

    pose = cat("pose")
    return wg.Grasps(hand.name, hand.dof_names, pose, pregrasp=cat("pregrasp"), squeeze=cat("squeeze"),
                     valid=np.ones(len(pose), bool))


def grasps_for(hand, obj, count: int, seed: int = 0):
    """[count, 9 + dof] planned-valid poses (tiled when fewer exist); bench/run.py uses this."""
    import numpy as np

    g = planned_valid(hand, obj, count, seed)
    return np.resize(g.pose, (count, g.pose.shape[1]))


def timed(hand, obj, grasps, device, opt):
    """(report, seconds) of the second of two identical calls (the first builds and compiles)."""
    from warpgrasp.sim import validate

    validate(hand, obj, grasps, device=device, options=opt)
    t = time.perf_counter()
    r = validate(hand, obj, grasps, device=device, options=opt)
    return r, time.perf_counter() - t


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cpu", help="cpu (MuJoCo C) or cuda:N (mujoco_warp, plus MuJoCo C for "
                                                   "the agreement)")
    p.add_argument("--hands", nargs="+", default=["allegro"])
    p.add_argument("--objects", nargs="+", default=DEFAULT_OBJECTS[:2], help="YCB names or shipped objects")
    p.add_argument("--grasps", type=int, default=32, help="planned-valid grasps per (hand, object)")
    p.add_argument("--protocols", nargs="+", default=["dexgraspbench", "gendexgrasp"])
    p.add_argument("--worlds", type=int, default=None, help="mujoco_warp worlds per launch (default SimOptions')")
    p.add_argument("--threads", type=int, default=0, help="MuJoCo C threads (0 = every core)")
    p.add_argument("--population", choices=["valid", "planned"], default="valid",
                   help="valid: planned-valid grasps (default); planned: every planned grasp (for backend agreement "
                        "over a mix of holding and failing grasps)")
    p.add_argument("--agreement", action="store_true", help="on CUDA: also run MuJoCo C on the same grasps")
    p.add_argument("--levers", nargs="*", default=None, metavar="LEVER",
                   help="CPU: agreement and time of cheaper settings (all, or the names in cpu_levers())")
    p.add_argument("--warp-levers", nargs="*", default=[], choices=sorted(WARP_LEVERS) + ["all"], metavar="LEVER",
                   help=f"CUDA: mujoco_warp settings timed and judged against MuJoCo C at full settings "
                        f"(implies --agreement); names: {', '.join(WARP_LEVERS)}, or all")
    p.add_argument("--tile", type=int, default=1, help="mujoco_warp runs validate the grasps repeated this many "
                                                       "times (to time world counts above 6 x grasps)")
    p.add_argument("--plan-batch", type=int, default=0, help="plan at least this many grasps per round when "
                                                             "collecting planned-valid ones")
    p.add_argument("--base", default="", help="SimOptions changes of every run, e.g. 'iterations=20,ls_iterations=20'")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="result name (default validate-<device>-<date>.json)")
    args = p.parse_args(argv)

    import numpy as np
    import warp as wp

    wp.config.quiet = True
    import warpgrasp as wg
    from warpgrasp.sim import SimOptions
    from warpgrasp.sim.scene import clear_scenes

    device = args.device
    cuda = wp.get_device(device).is_cuda
    lever_names = list(WARP_LEVERS) if "all" in args.warp_levers else args.warp_levers
    args.agreement = args.agreement or bool(lever_names)
    base = parse_changes(args.base)
    info = machine(device)
    card = info.get("gpu", f"{info['cpu']} ({info['cores']} cores)")
    rows, agreement, levers = [], [], []
    for hand_name in args.hands:
        hand = quiet_hand(hand_name, device)
        for obj_name in args.objects:
            obj = wg.load_object(object_path(obj_name), device=device)
            t = time.perf_counter()
            if args.population == "valid":
                try:
                    g = planned_valid(hand, obj, args.grasps, args.seed, batch=args.plan_batch)
                except RuntimeError as e:  # one pair without valid grasps must not end a long GPU run
                    print(f"{hand_name} / {obj.name}: skipped, {e}", file=sys.stderr)
                    info.setdefault("pairs_without_valid_grasps", []).append([hand_name, obj.name])
                    continue
            else:
                g = wg.plan(hand, obj, args.grasps, seed=args.seed)
            gt = tile_grasps(g, args.tile) if cuda else g
            plan_s = time.perf_counter() - t
            print(f"{hand_name} / {obj.name}: {len(g)} planned-{args.population} grasps in {plan_s:.1f} s",
                  file=sys.stderr)
            for protocol in args.protocols:
                kw = dict(protocol=protocol, threads=args.threads)
                if args.worlds:
                    kw["worlds"] = args.worlds
                opt = SimOptions(**kw).replace(**base)
                runs = [("mujoco_warp" if cuda else "mujoco_cpu", device)]
                if cuda and args.agreement:
                    runs.append(("mujoco_cpu", "cpu"))
                reports = {}
                for backend, dev in runs:
                    gb = gt if backend == "mujoco_warp" else g
                    r, sec = timed(hand, obj, gb, dev, opt.replace(backend=backend))
                    reports[backend] = r
                    rows.append({"hand": hand_name, "object": obj.name, "protocol": protocol, "backend": backend,
                                 "device": dev, "card": card if dev == device else
                                 f"{info['cpu']} ({info['cores']} cores)", "batch": len(gb), "seconds": sec,
                                 "grasps_per_s": len(gb) / sec, "success": r.success_rate, "base": args.base,
                                 "failures": r.failure_counts(), "object_collision": r.object_collision,
                                 "threads": (opt.threads or os.cpu_count()) if backend == "mujoco_cpu" else None,
                                 "worlds": min(opt.worlds // 6 * 6, 6 * len(gb)) if backend == "mujoco_warp" else None,
                                 "sim_seconds_per_held_grasp": opt.sim_seconds_per_grasp,
                                 "plan_seconds": plan_s})
                    print(f"  {protocol} {backend} {dev}: {len(gb) / sec:.1f} grasps/s, success "
                          f"{100 * r.success_rate:.0f}% {r.failure_counts()}", file=sys.stderr)
                if len(reports) == 2:
                    a, b = reports["mujoco_warp"], reports["mujoco_cpu"]
                    ref = np.tile(b.success, args.tile)
                    agreement.append({"hand": hand_name, "object": obj.name, "protocol": protocol,
                                      "grasps": len(g), "agree": float(np.mean(a.success == ref)),
                                      "success_warp": a.success_rate, "success_cpu": b.success_rate,
                                      "base": args.base})
                    base_warp = next(x for x in reversed(rows) if x["backend"] == "mujoco_warp")
                    for name in lever_names:
                        clear_scenes()  # each setting builds its own scene; keep one on the card at a time
                        r, sec = timed(hand, obj, gt, device, opt.replace(backend="mujoco_warp", **WARP_LEVERS[name]))
                        levers.append({"hand": hand_name, "object": obj.name, "protocol": protocol, "lever": name,
                                       "backend": "mujoco_warp", "card": card, "batch": len(gt),
                                       "agree_with_cpu_full": float(np.mean(r.success == ref)),
                                       "agree_with_warp_full": float(np.mean(r.success == a.success)),
                                       "success": r.success_rate, "seconds": sec, "grasps_per_s": len(gt) / sec,
                                       "speedup": base_warp["seconds"] / sec, "failures": r.failure_counts()})
                        print(f"    warp lever {name}: agree with C {100 * levers[-1]['agree_with_cpu_full']:.1f}%, "
                              f"{len(gt) / sec:.1f} grasps/s ({levers[-1]['speedup']:.2f}x)", file=sys.stderr)
                        write(args, info, rows, agreement, levers)  # a long lever run keeps what it measured
                    clear_scenes()
                if args.levers is not None and not cuda:
                    full = reports["mujoco_cpu"]
                    base_s = rows[-1]["seconds"]
                    variants = cpu_levers(opt)
                    unknown = set(args.levers) - set(variants)
                    if unknown:
                        raise SystemExit(f"unknown --levers {sorted(unknown)}; known: {list(variants)}")
                    for name, change in variants.items():
                        if args.levers and name not in args.levers:
                            continue
                        r, sec = timed(hand, obj, g, device, opt.replace(**change))
                        levers.append({"hand": hand_name, "object": obj.name, "protocol": protocol, "lever": name,
                                       "agree_with_full": float(np.mean(r.success == full.success)),
                                       "backend": "mujoco_cpu",
                                       "success": r.success_rate, "seconds": sec, "speedup": base_s / sec})
                        print(f"    lever {name}: agree {100 * levers[-1]['agree_with_full']:.0f}%, "
                              f"{base_s / sec:.2f}x", file=sys.stderr)
            write(args, info, rows, agreement, levers)

    cols = ["hand", "object", "protocol", "backend", "card", "batch", "grasps_per_s", "success", "seconds"]
    print(markdown(rows, cols))
    if agreement:
        print(markdown(agreement, ["hand", "object", "protocol", "grasps", "agree", "success_warp", "success_cpu"]))
    if levers:
        print(markdown(levers, ["hand", "object", "protocol", "lever", "agree_with_full", "success", "speedup"]))
    print(f"wrote {write(args, info, rows, agreement, levers)}", file=sys.stderr)
    return 0


def cpu_levers(opt) -> dict:
    """{name: SimOptions changes} measured by --levers on the MuJoCo C backend."""
    return {f"push_time {opt.push_time / 2:g} s": dict(push_time=opt.push_time / 2),
            f"push_time {opt.push_time / 4:g} s": dict(push_time=opt.push_time / 4),
            "noslip off": dict(noslip_iterations=0),
            "check every 0.1 s": dict(check_interval=0.1),
            f"dt {opt.dt / 2 * 1e3:g} ms (finer)": dict(dt=opt.dt / 2),
            "decomposition <= 8 parts": dict(decomposition_max_parts=8),
            "no early exit": dict(early_exit=False),
            "steady exit": dict(steady_exit=True),
            "full windows (steady exit off)": dict(steady_exit=False),
            "steady exit, noslip off": dict(steady_exit=True, noslip_iterations=0),
            f"steady time {opt.steady_time / 2:g} s": dict(steady_exit=True, steady_time=opt.steady_time / 2),
            f"steady time {opt.steady_time / 4:g} s": dict(steady_exit=True, steady_time=opt.steady_time / 4),
            f"steady exit, push_time {opt.push_time / 2:g} s": dict(steady_exit=True, push_time=opt.push_time / 2),
            "check every 0.2 s (DGB's interval)": dict(check_interval=0.2),
            f"push_time {opt.push_time / 2:g} s + check 0.2 s": dict(push_time=opt.push_time / 2, check_interval=0.2),
            "iterations 100 / ls 50 (DGB: MuJoCo's defaults)": dict(iterations=100, ls_iterations=50),
            "iterations 20, ls 20": dict(iterations=20, ls_iterations=20),
            "iterations 10, ls 20": dict(iterations=10, ls_iterations=20)}


def write(args, info, rows, agreement, levers) -> str:
    payload = {"benchmark": "validate", "time": time.strftime("%Y-%m-%dT%H:%M:%S"), "machine": info,
               "args": vars(args), "rows": rows, "agreement": agreement, "levers": levers,
               "note": f"planned-{args.population} grasps; each row is the second of two identical calls (warm-up at the "
                       "timed size); success = the protocol's verdict; mujoco_warp rows validate the grasps repeated "
                       f"{args.tile} time(s)"}
    return save(args.out or "validate", args.device, payload)


def tile_grasps(g, k: int):
    """The grasps repeated k times (Grasps.subset of the indices tiled)."""
    import numpy as np

    return g if k <= 1 else g.subset(np.tile(np.arange(len(g)), k))

if __name__ == "__main__":
    sys.exit(main())
