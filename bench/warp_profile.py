"""Where mujoco_warp's shake-test time goes: the time of one step against the world count, and its split by phase.

For each world count W, one (hand, object) pair's grasps are validated once on the mujoco_warp backend (this builds
the scene, compiles, and leaves the worlds in the state of the last push window). Then, on that state:
- `ms_per_step`: the captured graph of `--steps` steps replayed (the way validate() steps), best of 3;
- `trace`: mujoco_warp's own event trace (warp_util.EventTracer: CUDA events around each stage) of `--steps` eager
  steps, as ms per step per stage (collision, constraint, solver, ...); CUDA only;
- contacts per world, constraint rows per world, and the solver's iterations per step (mean, max over worlds).

    python bench/warp_profile.py --device cuda:0 --hand allegro --object 025_mug --worlds 384 3072 12288
"""

from __future__ import annotations

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from common import machine, markdown, object_path, parse_changes, quiet_hand, save  # noqa: E402


def flatten_trace(trace: dict, steps: int, prefix: str = "") -> dict:
    """{"step.forward.collision": ms per step, ...} of an EventTracer trace."""
    out = {}
    for name, (times, sub) in trace.items():
        out[prefix + name] = sum(times) / steps
        out.update(flatten_trace(sub, steps, prefix + name + "."))
    return out


def profile_stepper(stepper, steps: int, trace: bool) -> dict:
    import numpy as np
    import warp as wp

    dev = stepper.scene.device
    W = stepper.worlds
    best = float("inf")
    stepper.steps(steps, key="profile")  # eager + capture on CUDA
    for _ in range(3):
        wp.synchronize_device(dev)
        t = time.perf_counter()
        stepper.steps(steps, key="profile")
        wp.synchronize_device(dev)
        best = min(best, time.perf_counter() - t)
    d = stepper.d
    niter = d.solver_niter.numpy() if hasattr(d, "solver_niter") else np.zeros(W)
    row = {"worlds": W, "ms_per_step": 1e3 * best / steps, "world_steps_per_s": W * steps / best,
           "contacts_per_world": float(d.nacon.numpy()[0]) / W,
           "constraints_per_world": float(np.mean(d.nefc.numpy())) if hasattr(d, "nefc") else None,
           "solver_iterations_mean": float(np.mean(niter)), "solver_iterations_max": int(np.max(niter))}
    if trace and stepper.cuda:
        from mujoco_warp._src import warp_util

        with wp.ScopedDevice(dev), warp_util.EventTracer() as tracer:
            for _ in range(steps):
                stepper.mjw.step(stepper.m, stepper.d)
            wp.synchronize_device(dev)
            row["trace_ms_per_step"] = flatten_trace(tracer.trace(), steps)
    return row


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cuda:0")
    p.add_argument("--hand", default="allegro")
    p.add_argument("--object", default="025_mug")
    p.add_argument("--grasps", type=int, default=512, help="planned grasps (tiled to fill the largest world count)")
    p.add_argument("--worlds", type=int, nargs="+", default=[384, 3072, 12288])
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--changes", default="", help="SimOptions changes, e.g. iterations=20,ls_iterations=20")
    p.add_argument("--no-trace", action="store_true")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="warp-profile")
    args = p.parse_args(argv)

    import numpy as np
    import warp as wp

    wp.config.quiet = True
    import warpgrasp as wg
    from warpgrasp.sim import SimOptions, validate
    from warpgrasp.sim.scene import clear_scenes, get_scene

    hand = quiet_hand(args.hand, args.device)
    obj = wg.load_object(object_path(args.object), device=args.device)
    t = time.perf_counter()
    g = wg.plan(hand, obj, args.grasps, seed=args.seed)
    print(f"{args.hand} / {obj.name}: {len(g)} planned grasps in {time.perf_counter() - t:.1f} s", file=sys.stderr)
    rows = []
    for W in args.worlds:
        opt = SimOptions(backend="mujoco_warp", worlds=W).replace(**parse_changes(args.changes))
        n = max(1, W // 6)
        gw = g.subset(np.resize(np.arange(len(g)), n))
        t = time.perf_counter()
        r = validate(hand, obj, gw, device=args.device, options=opt)
        first = time.perf_counter() - t
        scene = get_scene(hand, obj, opt, "mujoco_warp", args.device)
        row = {"hand": args.hand, "object": obj.name, "grasps": n, "first_validate_s": first,
               "success": r.success_rate, **profile_stepper(scene.steppers[W], args.steps, not args.no_trace)}
        rows.append(row)
        tr = row.get("trace_ms_per_step", {})
        top = sorted(((v, k) for k, v in tr.items() if k.count(".") <= 2), reverse=True)[:8]
        print(f"  worlds {W}: {row['ms_per_step']:.2f} ms/step, {row['world_steps_per_s'] / 1e3:.0f} k world-steps/s, "
              f"{row['contacts_per_world']:.1f} contacts/world, solver iterations {row['solver_iterations_mean']:.1f}"
              f" (max {row['solver_iterations_max']}); " + ", ".join(f"{k} {v:.2f}" for v, k in top), file=sys.stderr)
        clear_scenes()
    info = machine(args.device)
    print(markdown(rows, ["worlds", "ms_per_step", "world_steps_per_s", "contacts_per_world",
                          "solver_iterations_mean", "solver_iterations_max"]))
    path = save(args.out, args.device, {"machine": info, "args": vars(args), "rows": rows})
    print(f"wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
