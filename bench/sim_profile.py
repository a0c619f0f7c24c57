"""What limits mujoco_warp shake-test throughput: world-steps/s against the world count, per-kernel time of a step,
solver iterations and contacts per world, and the steps a grasp needs (issue 15, "what stops throughput").

    python bench/sim_profile.py --device cuda:0 --hand allegro --object 025_mug --worlds 1024 4096 16384
    python bench/sim_profile.py --device cpu --hand allegro --object 025_mug --grasps 16   # MuJoCo C's split

Planned-valid grasps (bench/validate.planned_valid) are placed in W worlds (tiled), squeezed for the protocol's
settle time, then pushed along the six directions in turn (one per world): the state of most steps of a shake test.
Per variant (SimOptions changes; each is a new scene):
- world-steps/s of the captured step graph (CUDA graphs, the validator's own stepper), per world count;
- mean / max solver iterations and contacts per world over those steps;
- the time split per kernel of `--profile-steps` eager steps at the largest world count (CUDA only, Warp's
  kernel timer), grouped as collision / constraint / solver / smooth;
- grasps/s of validate() (queue schedule, steady exit) on the same grasps and the steps each grasp took, so
  that throughput = world-steps/s / steps per grasp can be checked.
With `--device cpu` the same held state runs on MuJoCo C instead, one grasp at a time in one thread: microseconds
per mj_step, of them mj_collision alone, contacts and solver iterations per step, per variant (the CPU backend's
cost split; no kernel timer, no queue run), the variants interleaved over `--rounds` rounds, the fastest kept.
Result: bench/results/sim-profile-<hand>-<object>-<device>-<date>.json.
"""

from __future__ import annotations

import argparse
import collections
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.dirname(HERE))

from common import machine, markdown, quiet_hand, quiet_object, save  # noqa: E402

VARIANTS = {
    "protocol": {},
    "iterations 20, ls 20": dict(iterations=20, ls_iterations=20),
    "noslip off": dict(noslip_iterations=0),
    "8 parts": dict(decomposition_max_parts=8),
    "maxhullvert 32": dict(maxhullvert=32),
    "pyramidal cone": dict(cone="pyramidal"),
}

CATEGORIES = (  # first match wins, on the kernel's name
    ("collision", ("collision", "broadphase", "narrowphase", "ccd", "gjk", "epa", "convex", "box", "sphere",
                   "capsule", "plane", "mesh", "hfield", "contact", "_sap", "nxn", "primitive")),
    ("solver", ("solve", "linesearch", "_ls_", "cg", "newton", "hessian", "cholesky", "noslip", "efc", "gauss")),
    ("constraint", ("constraint", "efc", "_eq", "limit", "friction")),
    ("smooth / integrate", ("",)),
)


def category(name: str) -> str:
    n = name.lower()
    for cat, keys in CATEGORIES:
        if any(k in n for k in keys):
            return cat
    return "smooth / integrate"


def held_state(scene, stepper, st, g):
    """Worlds at grasp g[w], squeezed for the settle time, then the push of direction w % 6 switched on."""
    import warp as wp

    from warpgrasp.sim.sequence import DIRECTIONS

    d, opt = stepper.d, scene.opt
    f32 = np.float32
    stepper.reset()
    d.qpos.assign(st["qpos_grasp"][g].astype(f32))
    d.qvel.zero_()
    d.ctrl.assign(st["ctrl_squeeze"][g].astype(f32))
    d.xfrc_applied.zero_()
    stepper.steps(max(1, int(opt.settle_steps)), key="settle")
    W = len(g)
    xf = np.zeros((W, scene.mj_model.nbody, 6), dtype=f32)
    k = np.arange(W) % 6
    xf[:, scene.obj_mjbody, 0:3] = np.einsum("wj,wjk->wk", DIRECTIONS[k] * (opt.push_accel * scene.mass), st["R"][g])
    d.xfrc_applied.assign(wp.array(xf, dtype=wp.spatial_vector, device=scene.device))


def step_rate(scene, st, W, steps, block):
    """(world-steps/s of the captured graph, mean / max solver iterations, mean / max contacts per world)."""
    import warp as wp

    from warpgrasp.sim.steppers import WarpStepper

    stepper = WarpStepper(scene, W)
    g = np.arange(W) % len(st["qpos_grasp"])
    held_state(scene, stepper, st, g)
    d = stepper.d
    stepper.steps(block, key="timed")  # eager + capture (CUDA)
    wp.synchronize_device(scene.device)
    niter, ncon, t_total = [], [], 0.0
    for _ in range(max(1, steps // block)):
        t = time.perf_counter()
        stepper.steps(block, key="timed")
        wp.synchronize_device(scene.device)
        t_total += time.perf_counter() - t
        niter.append(d.solver_niter.numpy().astype(np.float64))
        ncon.append(float(d.nacon.numpy()[0]) / W)
    n = np.concatenate(niter)
    done = block * max(1, steps // block)
    return dict(worlds=W, steps=done, seconds=t_total, world_steps_per_s=W * done / t_total,
                ms_per_step=1e3 * t_total / done, solver_iterations_mean=float(n.mean()),
                solver_iterations_max=float(n.max()), contacts_per_world=float(np.mean(ncon)),
                contacts_per_world_max=float(np.max(ncon))), stepper


def kernel_split(scene, st, W, steps):
    """{kernel: seconds} over `steps` eager steps (CUDA kernel timer), at W worlds in the held state."""
    import warp as wp

    from warpgrasp.sim.steppers import WarpStepper

    stepper = WarpStepper(scene, W)
    stepper.cuda = False  # eager: every kernel is timed
    held_state(scene, stepper, st, np.arange(W) % len(st["qpos_grasp"]))
    stepper.steps(2)
    wp.synchronize_device(scene.device)
    with wp.ScopedTimer("steps", cuda_filter=wp.TIMING_KERNEL, synchronize=True, print=False) as timer:
        stepper.steps(steps)
    totals = collections.defaultdict(float)
    counts = collections.Counter()
    for r in timer.timing_results:
        totals[r.name] += r.elapsed / 1e3  # ms -> s
        counts[r.name] += 1
    return totals, counts


def mujoco_c_rate(scene, st, steps: int) -> dict:
    """MuJoCo C in the held state of every grasp (squeezed, then pushed along direction i % 6), one thread:
    microseconds per mj_step and per mj_collision alone, contacts and solver iterations per step."""
    import mujoco

    from warpgrasp.sim.sequence import DIRECTIONS

    m, opt = scene.mj_model, scene.opt
    step_s = coll_s = 0.0
    ncon, niter, n = [], [], 0
    for i in range(len(st["qpos_grasp"])):
        d = mujoco.MjData(m)
        d.qpos[:] = st["qpos_grasp"][i]
        d.ctrl[:] = st["ctrl_squeeze"][i]
        mujoco.mj_forward(m, d)
        mujoco.mj_step(m, d, max(1, int(opt.settle_steps)))
        d.xfrc_applied[scene.obj_mjbody, 0:3] = (DIRECTIONS[i % 6] * (opt.push_accel * scene.mass)) @ st["R"][i]
        t = time.perf_counter()
        for _ in range(steps):
            mujoco.mj_step(m, d)
            ncon.append(d.ncon)
            niter.append(int(d.solver_niter[0]))
        step_s += time.perf_counter() - t
        t = time.perf_counter()
        for _ in range(steps):
            mujoco.mj_collision(m, d)
        coll_s += time.perf_counter() - t
        n += steps
    return dict(grasps=len(st["qpos_grasp"]), steps=n, us_per_step=1e6 * step_s / n,
                collision_us_per_step=1e6 * coll_s / n, collision_share=coll_s / step_s,
                contacts_per_step=float(np.mean(ncon)), solver_iterations_mean=float(np.mean(niter)),
                geoms=int(m.ngeom), object_parts=len(scene.parts))


def queue_run(hand, obj, grasps, device, opt):
    """(grasps/s of the second validate() call, steps each grasp took, success rate) with the queue schedule."""
    from warpgrasp.sim import steppers, validate

    counted = {"steps": 0}
    orig = steppers.WarpStepper.steps

    def counting(self, n, *a, **k):
        counted["steps"] += int(n) * self.worlds
        return orig(self, n, *a, **k)

    validate(hand, obj, grasps, device=device, options=opt)
    steppers.WarpStepper.steps = counting
    try:
        t = time.perf_counter()
        r = validate(hand, obj, grasps, device=device, options=opt)
        sec = time.perf_counter() - t
    finally:
        steppers.WarpStepper.steps = orig
    return dict(grasps=len(grasps), seconds=sec, grasps_per_s=len(grasps) / sec,
                world_steps_per_grasp=counted["steps"] / len(grasps), success=float(r.success_rate))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cuda:0")
    p.add_argument("--hand", default="allegro")
    p.add_argument("--object", default="025_mug")
    p.add_argument("--grasps", type=int, default=256, help="planned-valid grasps (tiled over the worlds)")
    p.add_argument("--worlds", type=int, nargs="+", default=[1024, 4096, 16384])
    p.add_argument("--steps", type=int, default=200, help="timed steps per world count")
    p.add_argument("--block", type=int, default=50, help="steps per captured graph")
    p.add_argument("--profile-steps", type=int, default=10, help="eager steps under the kernel timer (CUDA)")
    p.add_argument("--queue-worlds", type=int, default=1024, help="worlds of the validate() queue run (0 = skip)")
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    p.add_argument("--rounds", type=int, default=3, help="CPU: rounds over the variants (the fastest is the row)")
    p.add_argument("--name", default=None)
    args = p.parse_args(argv)

    from validate import planned_valid  # bench/validate.py

    from warpgrasp.sim import SimOptions
    from warpgrasp.sim.scene import get_scene, grasp_poses
    from warpgrasp.sim.validate import _extra_pose

    dev = args.device
    hand, obj = quiet_hand(args.hand, dev), quiet_object(args.object, dev)
    grasps = planned_valid(hand, obj, args.grasps)
    print(f"{len(grasps)} planned-valid {args.hand} grasps on {args.object}", file=sys.stderr)
    info = machine(dev)
    out = {"machine": info, "args": vars(args), "rates": [], "kernels": [], "queue": []}
    name = args.name or f"sim-profile-{args.hand}-{args.object}"
    cpu = not dev.startswith("cuda")
    cpu_scenes = []
    for variant in args.variants:
        backend = "mujoco_cpu" if cpu else "mujoco_warp"
        opt = SimOptions(backend=backend, **VARIANTS[variant])
        scene = get_scene(hand, obj, opt, backend, dev)
        pose = grasp_poses(hand, grasps)
        st = scene.setup(pose, _extra_pose(grasps, "pregrasp", len(pose), hand),
                         _extra_pose(grasps, "squeeze", len(pose), hand))
        if cpu:  # MuJoCo C: measured below, the variants interleaved
            cpu_scenes.append((variant, scene, st))
            continue
        for W in args.worlds:
            try:
                row, stepper = step_rate(scene, st, W, args.steps, args.block)
            except Exception as e:  # noqa: BLE001 -- out of memory at a large count ends this variant's sweep
                print(f"  {variant} W={W}: {type(e).__name__}: {e}", file=sys.stderr)
                out["rates"].append({"variant": variant, "worlds": W, "error": f"{type(e).__name__}: {e}"})
                break
            row = {"variant": variant, **row}
            out["rates"].append(row)
            print(f"  {variant} W={W}: {row['world_steps_per_s'] / 1e6:.3f} M world-steps/s, "
                  f"{row['ms_per_step']:.2f} ms/step, solver iters {row['solver_iterations_mean']:.1f} "
                  f"(max {row['solver_iterations_max']:.0f}), contacts/world {row['contacts_per_world']:.1f}",
                  file=sys.stderr)
            del stepper
            save(name, dev, out)
        if dev.startswith("cuda") and args.profile_steps > 0:
            W = max(r["worlds"] for r in out["rates"] if r["variant"] == variant and "error" not in r)
            try:
                totals, counts = kernel_split(scene, st, W, args.profile_steps)
            except Exception as e:  # noqa: BLE001 -- a profiler failure keeps the rates measured above
                print(f"  {variant} kernel split failed: {type(e).__name__}: {e}", file=sys.stderr)
                totals = {}
            if totals:
                whole = sum(totals.values())
                cats = collections.defaultdict(float)
                for k, v in totals.items():
                    cats[category(k)] += v
                top = sorted(totals.items(), key=lambda kv: -kv[1])[:25]
                out["kernels"].append({"variant": variant, "worlds": W, "steps": args.profile_steps,
                                       "kernel_seconds": whole,
                                       "categories": {c: v / whole for c, v in cats.items()},
                                       "top": [{"kernel": k, "share": v / whole,
                                                "ms_per_step": 1e3 * v / args.profile_steps,
                                                "launches_per_step": counts[k] / args.profile_steps} for k, v in top]})
                print(f"  {variant} kernel split at W={W}: " +
                      ", ".join(f"{c} {100 * v / whole:.0f}%" for c, v in sorted(cats.items(), key=lambda kv: -kv[1])),
                      file=sys.stderr)
                for k, v in top[:8]:
                    print(f"    {100 * v / whole:5.1f}%  {k}", file=sys.stderr)
        if args.queue_worlds > 0:
            q = queue_run(hand, obj, grasps, dev, opt.replace(warp_schedule="queue", steady_exit=True,
                                                            worlds=args.queue_worlds))
            out["queue"].append({"variant": variant, "worlds": args.queue_worlds, **q})
            print(f"  {variant} validate (queue, {args.queue_worlds} worlds): {q['grasps_per_s']:.1f} grasps/s, "
                  f"{q['world_steps_per_grasp']:.0f} world-steps per grasp, success {100 * q['success']:.1f}%",
                  file=sys.stderr)
        save(name, dev, out)
    if cpu:  # rounds over the variants, so that the VM's drift hits them alike; the fastest round is the row
        best = {}
        for _ in range(args.rounds):
            for variant, scene, st in cpu_scenes:
                row = {"variant": variant, **mujoco_c_rate(scene, st, args.steps)}
                if variant not in best or row["us_per_step"] < best[variant]["us_per_step"]:
                    best[variant] = row
                print(f"  {variant} MuJoCo C: {row['us_per_step']:.0f} us/step, "
                      f"collision {row['collision_us_per_step']:.0f} us, contacts {row['contacts_per_step']:.1f}, "
                      f"solver iters {row['solver_iterations_mean']:.1f}", file=sys.stderr)
        out["rates"] = [best[v] for v, _, _ in cpu_scenes]
        print(markdown(out["rates"], ["variant", "us_per_step", "collision_us_per_step", "collision_share",
                                      "contacts_per_step", "solver_iterations_mean", "object_parts"]))
    else:
        print(markdown([r for r in out["rates"] if "error" not in r],
                       ["variant", "worlds", "world_steps_per_s", "ms_per_step", "solver_iterations_mean",
                        "contacts_per_world"]))
    if out["queue"]:
        print(markdown(out["queue"], ["variant", "worlds", "grasps_per_s", "world_steps_per_grasp", "success"]))
    print(f"wrote {save(name, dev, out)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
