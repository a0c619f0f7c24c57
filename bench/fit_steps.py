"""Seconds per step of contact-map fitting under several FitOptions, side by side in one process.

    python bench/fit_steps.py                          # shadow, 025_mug, 32 starts of one CVAE map

Poses are taken at three stages of a default fit (after 0, 50 and 150 of its 300 steps: far from the object,
approaching, wrapped around it); at each stage every option set runs 10 steps of one search of the 32 starts (one
chunk, one thread), the sets interleaved so that a shared CPU's load falls on all of them alike. Results go into
the "fit_steps" section of bench/results/generate-shadow-cpu-2026-12-16.json (or --out).
"""

from __future__ import annotations

import argparse
import json
import os
import time
import warnings

from common import object_path
from generate import DEFAULT_OUT

SETS = {
    "exact (every-step arg-min, BVH)": {"contact_rematch_every": 1, "object_field": False},
    "every-step arg-min, field": {"contact_rematch_every": 1, "object_field": True},
    "rematch 10, BVH": {"contact_rematch_every": 10, "object_field": False},
    "rematch 10, field (default)": {"contact_rematch_every": 10, "object_field": True},
}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--hand", default="shadow")
    p.add_argument("--object", default="025_mug")
    p.add_argument("--steps", type=int, default=10)
    p.add_argument("--out", default=DEFAULT_OUT)
    a = p.parse_args(argv)

    import numpy as np
    import warp as wp

    wp.config.quiet = True
    import warpgrasp as wg
    from warpgrasp.cvae import SHIPPED_WEIGHTS, load_model, sample_contact_maps
    from warpgrasp.gendex import FitOptions, fit_contact_map, fit_field
    from warpgrasp.kernels import contact_map as ck
    from warpgrasp.object_model import search_object
    from warpgrasp.search import FIT_TERMS, ContactTarget, Search

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        hand = wg.load_hand(a.hand, device="cpu")
        obj = wg.load_object(object_path(a.object), device="cpu")
    maps = np.asarray(sample_contact_maps(load_model(SHIPPED_WEIGHTS, device="cpu"), obj, 1, seed=0))
    stages = {s: fit_contact_map(hand, obj, maps, steps=s, seed=0, return_all=True).pose for s in (0, 50, 150)}
    target = ContactTarget(obj.surface_points, obj.surface_normals,
                           wp.array(maps.astype(np.float32), dtype=float, device="cpu"), 32, ck.LOSS_L1)
    so = search_object(obj)
    out = {name: {} for name in SETS}
    for stage, pose in stages.items():
        for name, changes in SETS.items():
            opt = FitOptions(**changes)
            field = fit_field(obj, opt) if opt.object_field else None
            s = Search(hand, so, pose, opt, FIT_TERMS, target=target, field=field)
            s.run(1)
            t = time.perf_counter()
            s.run(a.steps, opt.contact_rematch_every)
            out[name][f"after_{stage}_steps"] = round((time.perf_counter() - t) / a.steps, 4)
    result = {"what": f"seconds per step of one search of 32 starts ({a.hand}, {a.object}, one CVAE map, one thread), "
                      f"{a.steps} steps timed per stage", "load_average_1min": round(os.getloadavg()[0], 2),
              "seconds_per_step": out}
    data = {}
    if os.path.isfile(a.out):
        with open(a.out) as f:
            data = json.load(f)
    data["fit_steps"] = result
    tmp = a.out + ".tmp"
    with open(tmp, "w") as f:
        json.dump(data, f, indent=1)
    os.replace(tmp, a.out)
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
