"""GenDexGrasp's finishing steps, measured: which pregrasp and squeeze the fitted grasps get before the shake test.

    python bench/gendex_finish.py --hands barrett allegro shadow --objects 005_tomato_soup_can 014_lemon 061_foam_brick

Per (hand, object): the shipped CVAE samples --num maps, fit_contact_map fits each (--starts x --steps) with its
finishing squeeze off (FitOptions.squeeze_refine_steps=0: the paper's fit), then the same fitted poses are finished
in several ways and shake-tested under both protocols (MuJoCo C on the CPU):
- "relax": warpgrasp.sim.relax only (the paper's pipeline: the fit, then the physics relaxation);
- "squeeze, relax": warpgrasp.squeeze.squeeze_refine on the fitted poses (the planner's last step), then relax:
  what fit_contact_map (default FitOptions) + relax gives, the squeeze target by FitOptions.squeeze_mode;
- "squeeze, relax, fraction" / "squeeze, relax, force": the same with the shake test's squeeze target pinned: every
  joint 15% toward closed (the default before 2026-12-17, and what "squeeze, relax" means in earlier result files),
  or balanced contact forces (warpgrasp.squeeze_force, the planner's and now the fit's default);
- "relax, squeeze": relax, then squeeze_refine and the planner's checks;
- "relax, pregrasp half open": relax with the pregrasp's fingers half open (PlanOptions' default before the 3%
  pregrasp; relax keeps the grasp's wrist).
Each row: success per protocol, valid (the fit's rule after finishing), usable (valid and held under the strict
protocol), held_in_gate (held under the strict protocol with penetration and self-penetration within the limits:
the rule plan_held applies to planned grasps, warpgrasp.held.geometric_gate; fits carry no approach check),
failures, penetration, and the joints of the strict-held grasps. The summary also gives, per hand and variant, the
diversity of all its strict-held grasps pooled over the objects (GenDexGrasp's per-hand figure, as
bench/gendex_eval.py reports it beside the paper's row); the rows' diversity_rad_strict_held is per pair.
`--maps data|data-hand|mean --pack PACK` fits controls instead of the CVAE's samples:
recorded maps of the object from the pack (any hand / the fitted hand's own), or --num copies of their mean.
Writes bench/results/<--out>-cpu-<date>.json after every pair.

bench/results/gendex-finish-cpu-2026-12-16.json was measured with the code before these finishing steps were
defaults (commit d52a697), where its variants were: "fit pregrasp" (relax; the back-off pregrasp the fit gave),
"chosen pregrasp" (relax, then choose_pregrasps), "squeeze, relax" and "relax, squeeze".
"""

from __future__ import annotations

import argparse
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.dirname(HERE))

from common import machine, markdown, parse_changes, quiet_hand, quiet_object, save  # noqa: E402

SELECTION_OBJECTS = ["005_tomato_soup_can", "014_lemon", "061_foam_brick"]  # the CVAE's selection objects: not
# trained on and not the held-out test objects (warpgrasp.datasets.object_sets.YCB_MULTIHAND_TEST)
MAP_SOURCES = ("cvae", "data", "data-hand", "mean")
VARIANTS = ("relax", "squeeze, relax", "squeeze, relax, fraction", "squeeze, relax, force", "relax, squeeze",
            "relax, pregrasp half open")
SUMMARY_KEYS = ("strict", "gendex", "valid", "usable", "held_in_gate")


def finish(hand, obj, fitted, variant, popt):
    """Grasps of the fitted poses finished as `variant` (module docstring)."""
    import warpgrasp as wg
    from warpgrasp.checks import assemble_grasps
    from warpgrasp.sim import relax
    from warpgrasp.squeeze import squeeze_refine

    g = fitted
    if variant == "relax, pregrasp half open":  # the pregrasp before the planner's default moved to 3% open
        popt = popt.replace(pregrasp_open_fraction=0.5)
    if variant in ("squeeze, relax, fraction", "squeeze, relax, force"):
        popt = popt.replace(squeeze_mode=variant.rsplit(", ", 1)[1])
    if variant.startswith("squeeze, relax"):
        pose = squeeze_refine(hand, obj, g.pose, popt)
        g = wg.Grasps(g.hand_name, g.dof_names, pose, pregrasp=g.pregrasp, squeeze=g.squeeze)
    g = relax(hand, obj, g, check_options=popt)
    if variant == "relax, squeeze":
        return assemble_grasps(hand, obj, squeeze_refine(hand, obj, g.pose, popt), popt)
    return g


def object_maps(args, model, pack, obj, hand_name):
    """[num, N] maps for `obj` from args.maps (see --maps; pack: the --pack arrays), float64; None where
    'data-hand' has none."""
    import numpy as np
    from warpgrasp.cvae import sample_contact_maps
    from warpgrasp.cvae.model import sharpen_maps

    if args.maps == "cvae":
        return np.asarray(sample_contact_maps(model, obj, args.num, seed=args.seed), dtype=np.float64)
    names = [str(n) for n in pack["object_names"]]
    if obj.name not in names:
        raise SystemExit(f"--pack {args.pack} has no maps of {obj.name}")
    i = names.index(obj.name)
    if not np.allclose(pack["points"][i], np.asarray(obj.surface_points), atol=1e-6):
        raise SystemExit(f"--pack {args.pack}: {obj.name}'s points differ from the object's surface samples")
    mine = pack["object_index"] == i
    if args.maps == "data-hand":
        mine &= pack["hands"] == hand_name
        if not mine.any():
            return None
    recorded = pack["maps"][mine].astype(np.float64)
    if args.maps == "mean":
        return np.repeat(sharpen_maps(recorded.mean(axis=0, keepdims=True)), args.num, axis=0)
    pick = np.random.default_rng(args.seed).choice(len(recorded), size=args.num, replace=len(recorded) < args.num)
    return sharpen_maps(recorded[pick]).astype(np.float64)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--hands", nargs="+", default=["barrett", "allegro", "shadow"])
    p.add_argument("--objects", nargs="+", default=SELECTION_OBJECTS)
    p.add_argument("--num", type=int, default=16, help="contact maps (= fitted grasps) per pair")
    p.add_argument("--starts", type=int, default=32)
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=VARIANTS)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--model", default=None, help="CVAE checkpoint (default: the shipped one)")
    p.add_argument("--maps", default="cvae", choices=MAP_SOURCES,
                   help="where the fitted maps come from: the CVAE's samples (default), or, as controls, --num of "
                        "the --pack's recorded maps of the object ('data': an oracle CVAE; 'data-hand': only maps the "
                        "fitted hand recorded, pairs without one skipped) or their mean ('mean': a CVAE whose latent "
                        "is ignored); all sharpened like the CVAE's")
    p.add_argument("--pack", default=None, help="contact-map pack (.npz of warpgrasp.cvae.packs) for --maps data/mean")
    p.add_argument("--fit-option", action="append", default=[], metavar="NAME=VALUE",
                   help="a FitOptions field for the fit (repeatable), e.g. lr_decay=0.99")
    p.add_argument("--out", default="gendex-finish")
    args = p.parse_args(argv)
    if args.maps != "cvae" and not args.pack:
        p.error(f"--maps {args.maps} needs --pack")

    import numpy as np
    import warp as wp

    wp.config.quiet = True
    from warpgrasp.cvae import SHIPPED_WEIGHTS, load_model
    from warpgrasp.gendex import FitOptions, fit_contact_map
    from warpgrasp.gendex.fit import fit_check_options
    from warpgrasp.held import geometric_gate
    from warpgrasp.sim import SimOptions, validate

    info = machine("cpu")
    model = load_model(args.model or SHIPPED_WEIGHTS, device="cpu")
    changes = parse_changes(",".join(args.fit_option))
    opt = FitOptions(**changes).replace(squeeze_refine_steps=0)  # the fit alone; the variants finish it
    popt = fit_check_options(FitOptions(**changes))
    pack = dict(np.load(args.pack)) if args.maps != "cvae" else None  # read once, every pair indexes it
    rows = []
    for hand_name in args.hands:
        hand = quiet_hand(hand_name)
        for obj_name in args.objects:
            obj = quiet_object(obj_name)
            t = time.perf_counter()
            maps = object_maps(args, model, pack, obj, hand_name)
            if maps is None:
                print(f"{hand_name} / {obj.name}: no recorded maps of this hand, skipped", file=sys.stderr)
                continue
            fitted = fit_contact_map(hand, obj, maps, num_starts=args.starts, steps=args.steps, seed=args.seed,
                                     options=opt)
            fit_s = time.perf_counter() - t
            print(f"{hand_name} / {obj.name}: {len(fitted)} fitted in {fit_s:.0f} s", file=sys.stderr)
            for variant in args.variants:
                t = time.perf_counter()
                g = finish(hand, obj, fitted, variant, popt)
                finish_s = time.perf_counter() - t
                rep = {name: validate(hand, obj, g, device="cpu", options=SimOptions(protocol=name))
                       for name in ("dexgraspbench", "gendexgrasp")}
                strict = rep["dexgraspbench"]
                valid = np.asarray(g.valid, bool)
                gate = geometric_gate(g, popt)
                rows.append({"hand": hand_name, "object": obj.name, "variant": variant, "grasps": len(g),
                             "strict": strict.success_rate, "gendex": rep["gendexgrasp"].success_rate,
                             "valid": float(valid.mean()), "usable": float(np.mean(valid & strict.success)),
                             "held_in_gate": float(np.mean(gate & strict.success)),
                             "failures_strict": strict.failure_counts(),
                             "failures_gendex": rep["gendexgrasp"].failure_counts(),
                             "diversity_rad_strict_held": strict.diversity_rad,
                             "q_strict_held": np.asarray(g.pose)[np.asarray(strict.success, bool), 9:].tolist(),
                             "sim_max_penetration_mm": strict.max_penetration_mm,
                             "check_max_penetration_mm": float(np.max(g.penetration_mm)),
                             "map_std": float(maps.std(axis=0).mean()), "fit_seconds": fit_s,
                             "finish_seconds": finish_s})
                r = rows[-1]
                print(f"  {variant}: strict {100 * r['strict']:.0f}%, gendex {100 * r['gendex']:.0f}%, valid "
                      f"{100 * r['valid']:.0f}%, usable {100 * r['usable']:.0f}% {r['failures_strict']}",
                      file=sys.stderr)
            path = write(args, info, rows)
    summary = []
    for variant in args.variants:
        sel = [r for r in rows if r["variant"] == variant]
        if sel:
            summary.append({"variant": variant, "pairs": len(sel),
                            **{k: float(np.mean([r[k] for r in sel])) for k in SUMMARY_KEYS}})
    hands = per_hand(rows, args.variants)
    print(markdown(rows, ["hand", "object", "variant", *SUMMARY_KEYS]))
    print(markdown(summary, ["variant", "pairs", *SUMMARY_KEYS]))
    print(markdown(hands, ["hand", "variant", "pairs", "strict_held", *SUMMARY_KEYS, "diversity_rad_pairs",
                           "diversity_rad_hand"]))
    path = write(args, info, rows, summary, hands)
    print(f"wrote {path}", file=sys.stderr)
    return 0


def per_hand(rows: list, variants) -> list:
    """Per hand and variant: the SUMMARY_KEYS means over its pairs, diversity_rad_pairs (the mean over pairs of the
    per-pair diversity, pairs with >= 2 strict-held grasps) and diversity_rad_hand (the diversity of all its
    strict-held grasps pooled over the objects)."""
    import numpy as np
    from warpgrasp.gendex.report import diversity

    out = []
    for hand in dict.fromkeys(r["hand"] for r in rows):
        for variant in variants:
            sel = [r for r in rows if r["hand"] == hand and r["variant"] == variant]
            if not sel:
                continue
            q = [np.asarray(r["q_strict_held"], dtype=np.float64) for r in sel if len(r["q_strict_held"])]
            q = np.concatenate(q) if q else np.zeros((0, 0))
            pairs = [r["diversity_rad_strict_held"] for r in sel if len(r["q_strict_held"]) >= 2]
            out.append({"hand": hand, "variant": variant, "pairs": len(sel), "strict_held": len(q),
                        **{k: float(np.mean([r[k] for r in sel])) for k in SUMMARY_KEYS},
                        "diversity_rad_pairs": float(np.mean(pairs)) if pairs else None,
                        "diversity_rad_hand": diversity(q)})
    return out


def commit() -> str:
    import subprocess

    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=HERE,
                              check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return ""


def write(args, info, rows, summary=None, hands=None) -> str:
    payload = {"benchmark": "gendex_finish", "time": time.strftime("%Y-%m-%dT%H:%M:%S"), "machine": info,
               "args": vars(args), "rows": rows, "summary": summary or [], "per_hand": hands or [],
               "note": "same fitted poses per pair, finished four ways; success = shake-test verdicts (MuJoCo C); "
                       "usable = valid after finishing and held under dexgraspbench", "commit": commit()}
    return save(args.out, "cpu", payload)


if __name__ == "__main__":
    sys.exit(main())
