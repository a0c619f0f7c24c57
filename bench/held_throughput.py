"""Valid grasps per second of plan_held (valid = penetration gate + held in the strict shake test) against the
geometric rule's valid grasps per second on the same grasps, per hand, object and batch.

    python bench/held_throughput.py [--hand barrett] [--object 005_tomato_soup_can] [--batch 64 256] [--repeat 3]

The scene and the object field are built by a warm-up call at the timed batch; each timed call plans with a new
seed. Reports per call: plan s, shake s, planned, gate, held, valid (plan_held), rule valid (checks.is_valid), and
valid/s of both; the median call per batch is the row. Result: bench/results/held-throughput-<device>-<date>.json.
"""

import argparse
import time

import numpy as np

from common import machine, markdown, quiet_hand, quiet_object, save


def run(device, hand_name, obj_name, batches, repeat, threads):
    from warpgrasp.held import plan_held
    from warpgrasp.sim import SimOptions

    hand, obj = quiet_hand(hand_name, device), quiet_object(obj_name, device)
    sim = SimOptions(threads=threads)
    rows, calls = [], []
    for B in batches:
        plan_held(hand, obj, B, seed=1000 + B, sim_options=sim)  # warm-up at the timed size
        runs = []
        for k in range(repeat):
            t = time.perf_counter()
            g = plan_held(hand, obj, B, seed=k, sim_options=sim)
            seconds = time.perf_counter() - t
            shake = g.metadata["validation"]["seconds"]
            valid, rule = int(np.sum(g.valid)), int(np.sum(g.terms["rule_valid"] > 0))
            runs.append({"batch": B, "seed": k, "seconds": seconds, "plan_s": seconds - shake, "shake_s": shake,
                         "gate": int(np.sum(g.terms["gate"] > 0)), "held": g.metadata["validation"]["num_held"],
                         "valid": valid, "rule_valid": rule, "valid_per_s": valid / seconds,
                         "rule_valid_per_s_plan_only": rule / (seconds - shake)})
            print(f"B={B} seed {k}: {seconds:.1f} s ({shake:.1f} s shake), valid {valid}/{B} -> "
                  f"{valid / seconds:.2f} valid/s; rule {rule} -> {rule / (seconds - shake):.2f}/s", flush=True)
        calls += runs
        mid = sorted(runs, key=lambda r: r["seconds"])[len(runs) // 2]
        rows.append({"hand": hand_name, "object": obj_name, "faces": int(len(obj.faces)), **mid})
    return rows, calls


COLUMNS = ["hand", "object", "faces", "batch", "seconds", "plan_s", "shake_s", "gate", "held", "valid", "valid_per_s",
           "rule_valid", "rule_valid_per_s_plan_only"]


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cpu")
    p.add_argument("--hand", default="barrett")
    p.add_argument("--object", default="005_tomato_soup_can")
    p.add_argument("--batch", type=int, nargs="+", default=[64, 256])
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--threads", type=int, default=0, help="MuJoCo C threads (0 = all cores)")
    p.add_argument("--name", default="held-throughput")
    a = p.parse_args()
    rows, calls = run(a.device, a.hand, a.object, a.batch, a.repeat, a.threads)
    print(markdown(rows, COLUMNS))
    print("saved", save(a.name, a.device, {"machine": machine(a.device), "rows": rows, "calls": calls}))


if __name__ == "__main__":
    main()
