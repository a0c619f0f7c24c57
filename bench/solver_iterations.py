"""How many Newton-solver iterations MuJoCo C uses in the shake test, and what capping them changes.

    python bench/solver_iterations.py [--grasps bench/results/validate-repeat-allegro-meat-grasps.npz]

Validates the saved grasps (32 Allegro grasps on the YCB potted meat can by default) under the default protocol on
one MuJoCo C thread, recording d.solver_niter after every step, once at the protocol's settings (100 iterations,
50 line-search) and once per cap; reports the iteration distribution and how many verdicts each cap flips.
Writes bench/results/solver-iterations-cpu-<date>.json.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from common import machine, markdown, quiet_hand, quiet_object, save  # noqa: E402

CAPS = {"iterations 20": dict(iterations=20), "ls_iterations 20": dict(ls_iterations=20),
        "ls_iterations 10": dict(ls_iterations=10), "iterations 10, ls 20": dict(iterations=10, ls_iterations=20)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--grasps", default=os.path.join(HERE, "results", "validate-repeat-allegro-meat-grasps.npz"))
    p.add_argument("--hand", default="allegro")
    p.add_argument("--object", default="010_potted_meat_can")
    args = p.parse_args(argv)

    import mujoco
    import numpy as np
    import warp as wp

    wp.config.quiet = True
    import warpgrasp as wg
    from warpgrasp.sim import SimOptions, validate

    hand, obj = quiet_hand(args.hand), quiet_object(args.object)
    g = wg.Grasps.load(args.grasps)
    niter = []
    step = mujoco.mj_step

    def recording_step(m, d, nstep=1):  # the validator steps MuJoCo C through mujoco.mj_step
        for _ in range(nstep):
            step(m, d)
            niter.append(int(d.solver_niter[0]))

    rows, full = [], None
    mujoco.mj_step = recording_step
    try:
        for name, change in {"protocol (100 / 50)": {}, **CAPS}.items():
            niter.clear()
            t = time.perf_counter()
            r = validate(hand, obj, g, device="cpu", options=SimOptions(threads=1, **change))
            sec = time.perf_counter() - t
            full = r.success if full is None else full
            n = np.array(niter)
            rows.append({"settings": name, "grasps": len(g), "held": int(r.num_success),
                         "verdicts_flipped": int(np.sum(r.success != full)), "steps": len(n),
                         "niter_mean": float(n.mean()), "niter_p50": float(np.percentile(n, 50)),
                         "niter_p99": float(np.percentile(n, 99)), "niter_max": int(n.max()), "seconds": sec,
                         "failures": r.failure_counts()})
            print(f"{name}: held {r.num_success}/{len(g)}, {rows[-1]['verdicts_flipped']} flipped, niter mean "
                  f"{n.mean():.1f} p99 {rows[-1]['niter_p99']:.0f} max {n.max()}", file=sys.stderr)
    finally:
        mujoco.mj_step = step
    print(markdown(rows, ["settings", "held", "verdicts_flipped", "niter_mean", "niter_p99", "niter_max", "seconds"]))
    path = save("solver-iterations", "cpu", {
        "benchmark": "solver_iterations", "time": time.strftime("%Y-%m-%dT%H:%M:%S"), "machine": machine("cpu"),
        "args": vars(args), "protocol": SimOptions().protocol, "rows": rows,
        "note": "d.solver_niter after every MuJoCo C step of the shake test, one thread; verdicts against the "
                "protocol's own settings"})
    print(f"wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
