"""Generate the multi-hand GenDexGrasp dataset of the shipped CVAE on one GPU machine.

    python tools/make_multihand_dataset.py --out data/multihand [--per-object 64] [--time-limit S]
    python tools/make_multihand_dataset.py --out data/multihand --preset cpu [--seed 1]     # no GPU

Runs one `warpgrasp dataset` process per hand group at the same time, each into its own folder under --out (a
dataset folder is written by one process): the planner runs on cuda:0 in every group; the shake test (the default
strict protocol) runs on the GPU (mujoco_warp) for some groups and in MuJoCo C threads on the CPU cores for the
others, so the GPU and the CPU cores work at once (the two backends agree on >= 95% of verdicts, see README).
Objects: the ycb-multihand set (warpgrasp/datasets/object_sets.py: 42 training + 5 held-out YCB scans), so the
CVAE's split by object is made at training time. With --time-limit every process gets SIGINT after S seconds,
keeps its finished shards, and rerunning the same command resumes all of them. Prints one JSON summary line.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time

# hand group -> shake-test backend; the slowest group (shadow: 22 joints, many contacts) runs alone on the GPU
GROUPS = {
    "gpu-a": (["shadow", "allegro"], "mujoco_warp"),
    "gpu-b": (["barrett"], "mujoco_warp"),
    "cpu": (["robotiq3f", "ezgripper"], "mujoco_cpu"),
    # the dexterous hands on MuJoCo C: on one H100 + 16 cores this ran ~4x the grasps/s of mujoco_warp at 64 grasps
    # per task (the GPU groups spend their time building scenes, and ran out of memory with two processes)
    "cpu-dex": (["allegro", "shadow"], "mujoco_cpu"),
    # --preset cpu (a 2-core machine, no GPU): two processes, one per core's worth of work, with the default backend
    # (MuJoCo C) and thread counts; the dexterous hands' shake tests cost about twice the grippers'
    "dexA": (["shadow", "allegro"], None),
    "jawB": (["barrett", "robotiq3f", "ezgripper"], None),
}
PRESETS = {"gpu": {"groups": "gpu-a,gpu-b,cpu", "device": "cuda:0", "per_object": 64},
           "cpu": {"groups": "dexA,jawB", "device": "cpu", "per_object": 128}}
OBJECTS = "ycb-multihand"
SEED = 0


def group_command(name: str, out: str, per_object: int, device: str, cpu_threads: int, objects: str = OBJECTS,
                  seed: int = SEED) -> list:
    hands, backend = GROUPS[name]
    folder = os.path.join(out, name if seed == SEED else f"{name}-seed{seed}")
    cmd = [sys.executable, "-m", "warpgrasp.cli", "dataset", "--hands", ",".join(hands), "--objects", objects,
           "--per-object", str(per_object), "--seed", str(seed), "--keep", "success", "--contact-maps",
           "--device", device, "--out", folder, "--no-progress", "--json"]
    if backend is not None:  # None: the device's default backend and thread count
        cmd += ["--sim-backend", backend]
    if backend == "mujoco_cpu":
        cmd += ["--sim-threads", str(cpu_threads)]
    return cmd


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True)
    p.add_argument("--preset", choices=sorted(PRESETS), default="gpu",
                   help="gpu (default): one GPU machine, groups " + PRESETS["gpu"]["groups"] + "; cpu: a CPU-only "
                        "machine, groups " + PRESETS["cpu"]["groups"] + " at 128 grasps per object")
    p.add_argument("--per-object", type=int, default=None, help="grasps planned per (hand, object) (preset's)")
    p.add_argument("--device", default=None, help="the planner's device (preset's)")
    p.add_argument("--objects", default=OBJECTS, help="object set / list for `warpgrasp dataset --objects`")
    p.add_argument("--seed", type=int, default=SEED, help="base seed of every group")
    p.add_argument("--groups", default=None, help="comma-separated subset of " + ", ".join(GROUPS) + " (preset's)")
    p.add_argument("--cpu-threads", type=int, default=max(1, (os.cpu_count() or 4) - 4),
                   help="MuJoCo C threads of the cpu group (default: CPU count - 4)")
    p.add_argument("--time-limit", type=float, default=None, help="seconds; then SIGINT (shards kept, resumable)")
    args = p.parse_args(argv)
    for key, value in PRESETS[args.preset].items():
        if getattr(args, key) is None:
            setattr(args, key, value)
    os.makedirs(args.out, exist_ok=True)
    procs = {}
    for name in args.groups.split(","):
        log = open(os.path.join(args.out, f"{name}.log"), "a")
        procs[name] = (subprocess.Popen(group_command(name, args.out, args.per_object, args.device, args.cpu_threads,
                                                        args.objects, args.seed),
                                        stdout=subprocess.PIPE, stderr=log, text=True), log)
    t0 = time.monotonic()
    while any(pr.poll() is None for pr, _ in procs.values()):
        if args.time_limit is not None and time.monotonic() - t0 > args.time_limit:
            for pr, _ in procs.values():
                if pr.poll() is None:
                    pr.send_signal(signal.SIGINT)
            break
        time.sleep(1.0)
    summary = {"seconds": round(time.monotonic() - t0, 1), "groups": {}}
    for name, (pr, log) in procs.items():
        out, _ = pr.communicate()
        log.close()
        line = (out or "").strip().splitlines()
        summary["groups"][name] = {"hands": GROUPS[name][0], "backend": GROUPS[name][1] or "default",
                                   "returncode": pr.returncode,
                                   "summary": json.loads(line[-1]) if line and line[-1].startswith("{") else None}
    print(json.dumps(summary))
    return 0 if all(g["returncode"] == 0 for g in summary["groups"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
