"""Where one plan or one contact-map fit spends its time: seconds per Warp kernel (every launch synchronised, so the
total is larger than an unprofiled call's) and, for a plan, the seconds of the post-processing's depth checks by
caller (seed filter and approach check, depenetration, squeeze refinement, final check).

    python bench/kernel_split.py --call plan --hand barrett --object 005_tomato_soup_can --batch 64
    python bench/kernel_split.py --call fit --hand shadow --object 025_mug --maps 2
    PYTHONPATH=<other checkout> python <other checkout>/bench/kernel_split.py ...   # the same split of older code

The warm-up is one small call of the same kind (compiles; builds and caches the object field). One thread
(PlanOptions / FitOptions threads=1), so the split is not blurred by worker threads. Result:
bench/results/<name>-<device>-<date>.json.
"""

from __future__ import annotations

import argparse
import collections
import os
import sys
import time
import traceback

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from common import kernel_timer, machine, markdown, quiet_hand, quiet_object, save  # noqa: E402


def check_timer():
    """Wrap checks.measure and checks.object_penetration_mm wherever they are imported: seconds, calls and poses
    per (caller file, line, depths)."""
    import warp as wp

    from warpgrasp import checks, depenetrate, planner, squeeze

    stats = collections.defaultdict(lambda: {"calls": 0, "poses": 0, "seconds": 0.0})
    measure, penetration = checks.measure, checks.object_penetration_mm

    def record(key, n, t):
        wp.synchronize()
        s = stats[key]
        s["calls"], s["poses"], s["seconds"] = s["calls"] + 1, s["poses"] + n, s["seconds"] + time.perf_counter() - t

    def timed_measure(hand, obj, pose, opt, **kw):
        caller = traceback.extract_stack()[-2]
        t = time.perf_counter()
        out = measure(hand, obj, pose, opt, **kw)
        flags = " ".join(f"{k}={v}" for k, v in sorted(kw.items()))
        record(f"measure {os.path.basename(caller.filename)}:{caller.lineno} {flags}".rstrip(), len(pose), t)
        return out

    def timed_penetration(hand, obj, pose, opt):
        caller = traceback.extract_stack()[-2]
        t = time.perf_counter()
        out = penetration(hand, obj, pose, opt)
        record(f"object_penetration_mm {os.path.basename(caller.filename)}:{caller.lineno}", len(pose), t)
        return out

    modules = (checks, squeeze, depenetrate, planner)
    saved = [(m, name, getattr(m, name)) for m in modules for name in ("measure", "object_penetration_mm")
             if hasattr(m, name)]
    for m, name, _ in saved:
        setattr(m, name, timed_measure if name == "measure" else timed_penetration)

    def restore():
        for m, name, f in saved:
            setattr(m, name, f)

    return stats, restore


def run(a):
    import numpy as np

    import warpgrasp as wg

    hand, obj = quiet_hand(a.hand, a.device), quiet_object(a.object, a.device)
    if a.call == "plan":
        opt = wg.PlanOptions(threads=1, cuda_graph=False)  # no synchronise inside a graph capture

        def call(n):
            return wg.plan(hand, obj, n, seed=a.seed, options=opt)

        small, size = 4, a.batch
    else:
        from warpgrasp.cvae import SHIPPED_WEIGHTS, load_model, sample_contact_maps
        from warpgrasp.gendex import FitOptions

        maps = sample_contact_maps(load_model(SHIPPED_WEIGHTS, device="cpu"), obj, a.maps, seed=a.seed)
        fopt = FitOptions(threads=1)

        def call(n):
            return wg.fit_contact_map(hand, obj, maps[:n], num_starts=a.starts if n == a.maps else 4,
                                      steps=a.steps if n == a.maps else 20, seed=a.seed, options=fopt)

        small, size = 1, a.maps
    call(small)
    totals, counts, restore_kernels = kernel_timer()
    stats, restore_checks = check_timer() if a.call == "plan" else ({}, lambda: None)
    try:
        t = time.perf_counter()
        g = call(size)
        wall = time.perf_counter() - t
    finally:
        restore_kernels()
        restore_checks()
    total = sum(totals.values())
    kernels = [{"kernel": k, "seconds": v, "share": v / total, "launches": counts[k]}
               for k, v in sorted(totals.items(), key=lambda kv: -kv[1])]
    checks = [{"caller": k, **v} for k, v in sorted(stats.items(), key=lambda kv: -kv[1]["seconds"])]
    return {"call": a.call, "hand": a.hand, "object": a.object, "size": size, "starts": a.starts, "steps": a.steps,
            "wall_s": wall, "in_launches_s": total, "valid": int(np.sum(g.valid)), "kernels": kernels,
            "checks": checks, "warpgrasp": wg.__file__}


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--call", choices=["plan", "fit"], default="plan")
    p.add_argument("--hand", default="barrett", help="shipped hand name or URDF / MJCF path")
    p.add_argument("--object", default="005_tomato_soup_can")
    p.add_argument("--batch", type=int, default=64, help="plan: grasps")
    p.add_argument("--maps", type=int, default=2, help="fit: contact maps sampled from the shipped CVAE")
    p.add_argument("--starts", type=int, default=32, help="fit: starts per map")
    p.add_argument("--steps", type=int, default=300, help="fit: Adam steps")
    p.add_argument("--device", default="cpu")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--name", default=None, help="result name (default kernel-split-<call>-<hand file stem>)")
    a = p.parse_args()
    res = run(a)
    print(f"{a.call} {a.hand}: wall {res['wall_s']:.2f} s, in launches {res['in_launches_s']:.2f} s")
    print(markdown(res["kernels"][:15], ["kernel", "seconds", "share", "launches"]))
    if res["checks"]:
        print(markdown(res["checks"], ["caller", "calls", "poses", "seconds"]))
    name = a.name or f"kernel-split-{a.call}-{os.path.splitext(os.path.basename(a.hand))[0]}"
    print("saved", save(name, a.device, {"machine": machine(a.device), "args": vars(a), **res}))


if __name__ == "__main__":
    main()
