"""Planner throughput of two checkouts in one run, side by side: each round plans the same batch with the same
seed in a fresh process of each checkout, alternating, so both see the same machine load.

    git worktree add /tmp/before <commit>
    python bench/side_by_side.py --before /tmp/before --hand barrett --object 005_tomato_soup_can --batch 64

--call plan_held times warpgrasp.held.plan_held instead (valid = held in the strict shake test; after one small
plan_held that compiles and builds the object's field and collision parts).

Reports per checkout the best and median seconds of `--rounds` plans (after one warm-up plan in the same
process), grasps/s, valid grasps/s, and whether both produced identical poses; writes
bench/results/side_by_side-<hand>-<device>-<date>.json.
"""

import argparse
import json
import os
import subprocess
import sys

import numpy as np

from common import machine, markdown, object_path, save

HERE = os.path.dirname(os.path.abspath(__file__))
NOW = os.path.dirname(HERE)

CHILD = r"""
import json, sys, time, warnings
import numpy as np
warnings.simplefilter("ignore")
import warpgrasp as wg
device, hand_name, obj_path, batch, seed, out, call = sys.argv[1:8]
hand = wg.load_hand(hand_name, device=device)
obj = wg.load_object(obj_path, device=device)
opt = wg.PlanOptions()
if call == "plan_held":
    from warpgrasp.held import plan_held
    plan_held(hand, obj, 8, seed=int(seed) + 1)  # compile, object field and collision parts
    t = time.perf_counter()
    g = plan_held(hand, obj, int(batch), seed=int(seed))
    shake = g.metadata["validation"]["seconds"]
else:
    wg.plan(hand, obj, 4, seed=int(seed), options=opt.replace(outer_steps=1, inner_steps=2))  # compile / load
    t = time.perf_counter()
    g = wg.plan(hand, obj, int(batch), seed=int(seed), options=opt)
    shake = 0.0
dt = time.perf_counter() - t
np.save(out, g.pose)
print(json.dumps({"seconds": dt, "shake_s": shake, "valid": int(g.valid.sum()), "planned": len(g.pose),
                  "file": wg.__file__}))
"""



def run_once(checkout, args, out):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([os.path.abspath(checkout)] + [
        p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p and os.path.abspath(p) != NOW]))
    res = subprocess.run([sys.executable, "-c", CHILD, args.device, args.hand, object_path(args.object),
                          str(args.batch), str(args.seed), out, args.call], cwd=checkout, env=env, capture_output=True,
                         text=True, check=True)
    row = json.loads(res.stdout.strip().splitlines()[-1])
    if not row["file"].startswith(os.path.abspath(checkout)):
        raise RuntimeError(f"{checkout} imported warpgrasp from {row['file']}")
    return row


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--before", required=True, help="checkout of the reference code")
    p.add_argument("--after", default=NOW, help="checkout of the new code (default: this one)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--hand", default="barrett")
    p.add_argument("--object", default="005_tomato_soup_can")
    p.add_argument("--batch", type=int, default=64)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--call", choices=["plan", "plan_held"], default="plan",
                   help="plan (the geometric rule's valid) or plan_held (valid = held in the strict shake test)")
    p.add_argument("--name", default=None, help="result file name (default side_by_side-<hand file stem>)")
    a = p.parse_args()
    runs = {"before": [], "after": []}
    poses = {}
    for r in range(a.rounds):
        for label in ("before", "after"):
            out = f"/tmp/side_by_side_{label}.npy"
            runs[label].append(run_once(getattr(a, label), a, out))
            poses[label] = np.load(out)
            print(label, r, runs[label][-1], flush=True)
    rows = []
    for label, rs in runs.items():
        s = np.array([x["seconds"] for x in rs])
        rows.append({"code": label, "checkout": os.path.abspath(getattr(a, label)), "hand": a.hand,
                     "object": a.object, "batch": a.batch, "best_s": float(s.min()), "median_s": float(np.median(s)),
                     "grasps_per_s": a.batch / float(np.median(s)), "valid_per_s": rs[0]["valid"] / float(np.median(s)),
                     "valid": rs[0]["valid"], "seconds_all": s.tolist(), "call": a.call,
                     "shake_s_all": [x.get("shake_s", 0.0) for x in rs]})
    same = bool(np.array_equal(poses["before"], poses["after"]))
    print(markdown(rows, ["code", "hand", "batch", "best_s", "median_s", "grasps_per_s", "valid_per_s", "valid"]))
    print("identical poses:", same)
    name = a.name or f"side_by_side-{os.path.splitext(os.path.basename(a.hand))[0]}"
    print("saved", save(name, a.device, {"machine": machine(a.device), "rows": rows, "identical_poses": same,
                                         "rounds": a.rounds}))


if __name__ == "__main__":
    main()
