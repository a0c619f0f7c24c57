"""Shake-test throughput: validated grasps per second vs batch size, on CPU (MuJoCo C) and CUDA (mujoco_warp).

    python bench/validate.py [--hands parallel_jaw barrett] [--object can] [--sizes 8 32 128] [--out PATH]

Grasps come from the planner (a short plan, tiled to the batch size) so contacts are realistic; the scene is built
and, on CUDA, the kernels compiled in an untimed warm-up call. Prints a markdown table and writes JSON (atomic) under
bench/results/.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
import warnings

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))


def machine_name(device: str) -> str:
    import warp as wp

    if wp.get_device(device).is_cuda:
        return wp.get_device(device).name
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return f"{line.split(':', 1)[1].strip()} ({os.cpu_count()} cores)"
    except OSError:
        pass
    return f"{platform.processor() or platform.machine()} ({os.cpu_count()} cores)"


def grasps_for(hand, obj, count: int, seed: int = 0):
    import numpy as np

    from warpgrasp.options import PlanOptions
    from warpgrasp.planner import plan

    g = plan(hand, obj, min(count, 16), seed=seed, options=PlanOptions(outer_steps=10))
    pose = g.pose if len(g) else np.zeros((0, hand.pose_size))
    if len(pose) == 0:
        raise RuntimeError(f"planner returned no grasps for {hand.name}")
    return np.resize(pose, (count, pose.shape[1]))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--hands", nargs="+", default=["parallel_jaw", "barrett"])
    p.add_argument("--object", default="can")
    p.add_argument("--sizes", nargs="+", type=int, default=[8, 32, 128])
    p.add_argument("--devices", nargs="+", default=None, help="default: cpu, plus cuda:0 when present")
    p.add_argument("--out", default=None, help="JSON path (default bench/results/validate_<host>.json)")
    args = p.parse_args(argv)

    import warp as wp

    wp.config.quiet = True
    import warpgrasp as wg
    from warpgrasp.grasps import atomic_write
    from warpgrasp.sim import SimOptions, validate

    devices = args.devices or (["cpu"] + (["cuda:0"] if wp.get_cuda_device_count() > 0 else []))
    rows = []
    for device in devices:
        machine = machine_name(device)
        for hand_name in args.hands:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                hand = wg.load_hand(hand_name, device=device)
                obj = wg.load_object(args.object, device=device)
            pose = grasps_for(hand, obj, max(args.sizes))
            opt = SimOptions()
            validate(hand, obj, pose[: min(6, len(pose))], device=device, options=opt)  # build + compile, untimed
            for n in args.sizes:
                t = time.perf_counter()
                r = validate(hand, obj, pose[:n], device=device, options=opt)
                sec = time.perf_counter() - t
                rows.append({"device": device, "machine": machine, "backend": r.backend, "hand": hand_name,
                             "object": obj.name, "object_collision": r.object_collision, "batch": n,
                             "seconds": sec, "grasps_per_second": n / sec, "success_rate": r.success_rate,
                             "threads": opt.threads or os.cpu_count(),
                             "worlds": (min(opt.worlds // 6 * 6, 6 * n) if r.backend == "mujoco_warp" else None),
                             "sim_seconds_per_grasp": opt.settle_time + 6 * opt.push_time})
                print(f"  {device} {hand_name} B={n}: {n / sec:.1f} grasps/s", file=sys.stderr)

    print("| device | machine | backend | hand | batch | grasps/s | seconds | success |")
    print("|---|---|---|---|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['device']} | {r['machine']} | {r['backend']} | {r['hand']} | {r['batch']} | "
              f"{r['grasps_per_second']:.1f} | {r['seconds']:.2f} | {100 * r['success_rate']:.0f}% |")
    out = args.out or os.path.join(HERE, "results", f"validate_{platform.node() or 'host'}.json")
    doc = {"benchmark": "validate", "time": time.strftime("%Y-%m-%dT%H:%M:%S"), "python": platform.python_version(),
           "rows": rows}

    def write(tmp):
        with open(tmp, "w") as f:
            json.dump(doc, f, indent=1)

    atomic_write(out, write)
    print(f"wrote {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
