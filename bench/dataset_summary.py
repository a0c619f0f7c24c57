"""What a `warpgrasp dataset` run made: held grasps per hand and object, the share held, and task seconds.

    python bench/dataset_summary.py DIR [DIR ...] --out dataset-held-multihand [--device cpu]

Reads only the manifests (counts and per-task seconds the generator recorded). Per hand: tasks done, planned,
held (kept with --keep success), the share held, summed task seconds and held grasps per task-second; per
(hand, object) the held counts; totals over all folders, and each folder's planner, protocol, backend and state
(complete or not). Writes bench/results/<--out>-<device>-<date>.json and prints a markdown table.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections import defaultdict

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.dirname(HERE))

from common import machine, markdown, save  # noqa: E402


def summarize(dirs: list) -> dict:
    hands = defaultdict(lambda: {"tasks": 0, "planned": 0, "held": 0, "seconds": 0.0})
    per_pair = defaultdict(int)
    folders = []
    for d in dirs:
        with open(os.path.join(d, "manifest.json")) as f:
            m = json.load(f)
        gen, sim = m["generation"], m["options"]["sim"]
        folders.append({"dir": os.path.abspath(d), "complete": m["complete"], "counts": m["counts"],
                        "planner": gen.get("planner", "plan"), "keep": gen["keep"], "per_object": gen["per_object"],
                        "base_seed": gen["base_seed"], "device": gen.get("device"),
                        "protocol": sim.get("protocol"), "backend": sim.get("backend"),
                        "seconds": round(sum(m["seconds"].values()), 1)})
        for key, e in m["shards"].items():
            h = hands[e["hand"]]
            h["tasks"] += 1
            h["planned"] += e["counts"]["planned"]
            h["held"] += e["counts"]["success"]
            h["seconds"] += float(m["seconds"].get(key, m["seconds"].get(str(e["task"]), 0.0)))
            per_pair[(e["hand"], e["object"])] += e["counts"]["success"]
    rows = []
    for name, h in sorted(hands.items()):
        rows.append({"hand": name, "tasks": h["tasks"], "planned": h["planned"], "held": h["held"],
                     "held_share": round(h["held"] / max(h["planned"], 1), 3), "task_seconds": round(h["seconds"], 1),
                     "held_per_task_second": round(h["held"] / h["seconds"], 2) if h["seconds"] else None})
    objects = sorted({o for _, o in per_pair})
    table = {o: {hn: per_pair.get((hn, o), 0) for hn in sorted(hands)} for o in objects}
    total = {k: sum(r[k] for r in rows) for k in ("tasks", "planned", "held", "task_seconds")}
    total["held_share"] = round(total["held"] / max(total["planned"], 1), 3)
    return {"folders": folders, "hands": rows, "total": total, "objects": len(objects), "held_per_object": table}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("dirs", nargs="+")
    p.add_argument("--out", required=True)
    p.add_argument("--device", default="cpu", help="the device the folders were made on (names the result file)")
    p.add_argument("--note", default="")
    a = p.parse_args(argv)
    result = summarize(a.dirs)
    result.update(benchmark="dataset_summary", machine=machine(a.device), note=a.note)
    path = save(a.out, a.device, result)
    print(markdown(result["hands"], ["hand", "tasks", "planned", "held", "held_share", "task_seconds",
                                     "held_per_task_second"]))
    print(f"total {result['total']}, {result['objects']} objects -> {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
