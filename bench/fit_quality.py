"""Fit quality and time of contact-map fitting under FitOptions variants (the check behind a change of defaults).

    python bench/fit_quality.py --object 025_mug --configs 1:0,10:1        # exact (old) fit, then the defaults

Per object: k maps from the shipped CVAE (seed 0), Shadow fitted with 32 starts x 300 steps under each config
"rematch:field" (FitOptions.contact_rematch_every, object_field 0/1), every start kept (return_all). Reported:
valid_all (fraction of all starts valid, checks.is_valid with FitOptions' thresholds on the full mesh), valid_best
(maps whose lowest-energy start, what generate returns, is valid), valid_top8_of_32, contact_mae of the returned
grasps and of all, penetration and energy of the returned grasps, seconds. Rows are added to the "quality" section
of bench/results/generate-shadow-cpu-2026-12-16.json (or --out). Seconds are comparable only between rows run
under the same load.
"""

from __future__ import annotations

import argparse
import json
import os
import time
import warnings

from common import object_path
from generate import DEFAULT_OUT


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--hand", default="shadow")
    p.add_argument("--object", default="025_mug")
    p.add_argument("--maps", type=int, default=8)
    p.add_argument("--configs", default="1:0,10:1", help="comma-separated rematch:field pairs")
    p.add_argument("--model", default=None, help="CVAE checkpoint (default: warpgrasp.cvae.SHIPPED_WEIGHTS)")
    p.add_argument("--out", default=DEFAULT_OUT)
    a = p.parse_args(argv)

    import numpy as np
    import warp as wp

    wp.config.quiet = True
    import warpgrasp as wg
    from warpgrasp.cvae import SHIPPED_WEIGHTS, load_model, sample_contact_maps
    from warpgrasp.gendex import FitOptions, fit_contact_map

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        hand = wg.load_hand(a.hand, device="cpu")
        obj = wg.load_object(object_path(a.object), device="cpu")
    K = a.maps
    maps = np.asarray(sample_contact_maps(load_model(a.model or SHIPPED_WEIGHTS, device="cpu"), obj, K, seed=0))
    fit_contact_map(hand, obj, maps[:1], num_starts=2, steps=2, seed=0)  # warm-up: kernels, object field
    rows = []
    for config in a.configs.split(","):
        rematch, field = (int(x) for x in config.split(":"))
        opt = FitOptions(contact_rematch_every=rematch, object_field=bool(field))
        t = time.perf_counter()
        g = fit_contact_map(hand, obj, maps, seed=0, options=opt, return_all=True)
        sec = time.perf_counter() - t
        S = opt.num_starts
        e = np.where(np.isfinite(g.energy), g.energy, np.inf).reshape(K, S)
        order = np.argsort(e, axis=1)
        valid = np.take_along_axis(np.asarray(g.valid).reshape(K, S), order, axis=1)
        pick = np.arange(K) * S + order[:, 0]
        row = {"object": a.object, "maps": K, "rematch": rematch, "field": bool(field), "seconds": round(sec, 1),
               "load_average_1min": round(os.getloadavg()[0], 2), "valid_all": round(float(np.mean(g.valid)), 4),
               "valid_best": int(valid[:, 0].sum()), "valid_top8_of_32": round(float(valid[:, :8].mean()), 4),
               "contact_mae_best": round(float(np.mean(g.terms["contact_mae"][pick])), 4),
               "contact_mae_all": round(float(np.mean(g.terms["contact_mae"])), 4),
               "pen_mm_best": round(float(np.mean(g.penetration_mm[pick])), 3),
               "energy_best": round(float(np.mean(g.energy[pick])), 4)}
        print(json.dumps(row), flush=True)
        rows.append(row)
    data = {}
    if os.path.isfile(a.out):
        with open(a.out) as f:
            data = json.load(f)
    quality = data.setdefault("quality", {})
    quality.setdefault("runs", []).extend(rows)
    tmp = a.out + ".tmp"
    with open(tmp, "w") as f:
        json.dump(data, f, indent=1)
    os.replace(tmp, a.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
