"""GenDexGrasp evaluation of the shipped contact-map CVAE on objects it never saw, against DiPGrasp.

    python bench/gendex_eval.py                                  # default: 2 held-out objects, 4 hands, k = 8, 4 starts
    python bench/gendex_eval.py --device cuda:0 --objects all --k 32 --starts 32 --steps 300 --baseline-num 64

For every (hand, held-out object):
  gendex   sample k contact maps from the CVAE (warpgrasp.cvae.sample_contact_maps), fit the hand to each
           (warpgrasp.gendex.fit_contact_map, best of --starts random starts), relax the joints in simulation
           (warpgrasp.sim.relax), shake-test under both protocols (warpgrasp.sim.validate, Newton / MuJoCo):
           dexgraspbench (the strict default) and gendexgrasp (the paper's weak test)
  dipgrasp plan --baseline-num grasps (warpgrasp.plan) and shake-test them the same way (no CVAE involved)
and, per (method, hand) over the objects:
  success   grasps that hold / grasps produced (every fitted map counts, as in the paper), per protocol
  diversity mean over joints of the std of the joint angles of the grasps that hold under the strict protocol
            (rad; GenDexGrasp's metric)
  penetration  max / mean hand-object contact depth at the start of the strict test (mm)
  usable    grasps within the penetration limits (warpgrasp.held.geometric_gate: the fit's limits for fits, the
            planner's for plans) that hold under the strict protocol: `warpgrasp generate --validate`'s and
            plan_held's rule
  s/usable  total seconds of the method (sampling + fitting + relaxing, or planning, + the strict test) /
            usable grasps (s/held: / grasps that hold under the strict protocol, the rule before 2026-12-18)
  map std   mean per-point std of the k sampled maps (how much the CVAE's samples vary)
The paper's rows (GenDexGrasp, Li et al. ICRA 2023, Table I, Shadow hand, GPU) are printed beside ours. The hands
shadow, allegro and barrett are in the CVAE's training set; leap (or schunk_svh) is not: it tests the claim that
contact maps transfer to new hands. Held-out objects are checked against the objects stored in the checkpoint.

Kernel compilation and each (hand, object) simulation scene are built once before timing (a 1-grasp warm-up).
Results: bench/results/gendex_eval-<device>-<date>.json (atomic), a markdown table on stdout.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings

import numpy as np

from common import machine, markdown, object_path, save

from warpgrasp.datasets.object_sets import YCB_MULTIHAND_TEST  # noqa: E402 (the shipped CVAE's held-out objects)

HELDOUT = list(YCB_MULTIHAND_TEST)
DEFAULT_OBJECTS = HELDOUT[:2]
PROTOCOLS = ("dexgraspbench", "gendexgrasp")
DEFAULT_HANDS = ["shadow", "allegro", "barrett", "leap"]

PAPER_ROWS = [
    {"method": "GenDexGrasp (paper)", "hand": "shadow", "in_training": "yes", "success_%": 77.2,
     "diversity_rad": 0.207, "s_per_usable": 16.4, "note": "Li et al. 2023, Table I, GPU"},
    {"method": "DFC (paper)", "hand": "shadow", "in_training": "-", "success_%": 79.5, "diversity_rad": 0.344,
     "s_per_usable": ">1800", "note": "Li et al. 2023, Table I"},
]

COLUMNS = ["method", "hand", "in_training", "objects", "grasps", "success_%", "success_gendex_%", "diversity_rad",
           "max_pen_mm", "usable_%", "s_per_usable", "s_per_held", "map_std", "fit_valid_%", "seconds", "note"]



def diversity(q: np.ndarray) -> float:
    """Mean over joints of the std of the joint values (rad): GenDexGrasp's diversity."""
    return float(np.mean(np.std(q, axis=0))) if len(q) >= 2 and q.shape[1] else float("nan")


def shake(hand, obj, g, sim_opts):
    """{protocol: ValidationReport} and the seconds of the strict (first) protocol's test."""
    from warpgrasp.sim import validate

    reps, t_strict = {}, 0.0
    for name, opt in sim_opts.items():
        t = time.perf_counter()
        reps[name] = validate(hand, obj, g, options=opt)
        if name == PROTOCOLS[0]:
            t_strict = time.perf_counter() - t
    return reps, t_strict


def verdicts(reps, g, gate):
    strict = reps[PROTOCOLS[0]]
    return {"success": int(strict.num_success), "success_gendex": int(reps[PROTOCOLS[1]].num_success),
            "usable": int(np.sum(np.asarray(gate, bool) & np.asarray(strict.success, bool))),
            "q_success": g.pose[strict.success, 9:].tolist(),
            "max_penetration_mm": float(np.max(strict.penetration_mm)) if len(g) else float("nan"),
            "mean_penetration_mm": strict.mean_penetration_mm}


def run_pair(hand, obj, model, args, sim_opts):
    """Both methods on one (hand, object); returns two per-pair result dicts."""
    import warpgrasp as wg
    from warpgrasp.cvae import sample_contact_maps
    from warpgrasp.gendex import FitOptions, fit_contact_map
    from warpgrasp.gendex.fit import fit_check_options
    from warpgrasp.held import geometric_gate
    from warpgrasp.sim import relax, validate

    fit_checks = fit_check_options(FitOptions())  # judges fits as `warpgrasp generate` does

    out = []
    # warm-up outside the timings: kernels and this pair's simulation scenes (shake test and relaxation)
    w = fit_contact_map(hand, obj, np.zeros(obj.surface_count), num_starts=1, steps=2, seed=args.seed)
    sim_opt = sim_opts[PROTOCOLS[0]]
    relax(hand, obj, w, options=sim_opt)
    for opt in sim_opts.values():
        validate(hand, obj, w, options=opt)
    wg.plan(hand, obj, 1, seed=args.seed, options=wg.PlanOptions().replace(outer_steps=1, inner_steps=2))

    # GenDexGrasp: CVAE maps -> fit -> relax -> shake test
    t0 = time.perf_counter()
    maps = sample_contact_maps(model, obj, args.k, seed=args.seed)
    t_sample = time.perf_counter() - t0
    g = fit_contact_map(hand, obj, maps, num_starts=args.starts, steps=args.steps, seed=args.seed)
    t_fit = time.perf_counter() - t0 - t_sample
    fit_valid = int(np.sum(g.valid))
    if not args.no_relax:
        g = relax(hand, obj, g, options=sim_opt, check_options=fit_checks)
    t_relax = time.perf_counter() - t0 - t_sample - t_fit
    reps, t_val = shake(hand, obj, g, sim_opts)
    sec = t_sample + t_fit + t_relax + t_val
    out.append({"method": "gendex", "hand": hand.name, "object": obj.name, "grasps": len(g),
                "fit_valid": fit_valid, "seconds": sec, **verdicts(reps, g, geometric_gate(g, fit_checks)),
                "seconds_split": {"sample": t_sample, "fit": t_fit, "relax": t_relax, "validate": t_val},
                "map_mean_contact": float(np.mean(maps)), "map_std": float(np.mean(np.std(maps, axis=0)))})

    # DiPGrasp baseline: plan -> shake test
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p = wg.plan(hand, obj, args.baseline_num, seed=args.seed)
    t_plan = time.perf_counter() - t0
    reps, t_val = shake(hand, obj, p, sim_opts)
    sec = t_plan + t_val
    out.append({"method": "dipgrasp", "hand": hand.name, "object": obj.name, "grasps": len(p),
                "fit_valid": int(np.sum(p.valid)), "seconds": sec,
                **verdicts(reps, p, geometric_gate(p, wg.PlanOptions())),
                "seconds_split": {"plan": t_plan, "validate": t_val}})
    return out


def summarise(pairs: list, trained_hands: set, device: str = "CPU") -> list:
    rows = []
    for method in ("gendex", "dipgrasp"):
        for hand in dict.fromkeys(r["hand"] for r in pairs):
            rs = [r for r in pairs if r["method"] == method and r["hand"] == hand]
            if not rs:
                continue
            n = sum(r["grasps"] for r in rs)
            s = sum(r["success"] for r in rs)
            s_gendex = sum(r["success_gendex"] for r in rs)
            u = sum(r.get("usable", r["success"]) for r in rs)
            sec = sum(r["seconds"] for r in rs)
            q = [np.asarray(r["q_success"]) for r in rs if len(r["q_success"])]
            q = np.concatenate(q) if q else np.zeros((0, 0))
            rows.append({"method": "GenDexGrasp (ours, CVAE + fit + relax)" if method == "gendex"
                         else "DiPGrasp planner (ours)", "hand": hand,
                         "in_training": ("yes" if hand in trained_hands else "**no**") if method == "gendex" else "-",
                         "objects": len(rs), "grasps": n, "success_%": round(100.0 * s / max(n, 1), 1),
                         "success_gendex_%": round(100.0 * s_gendex / max(n, 1), 1),
                         "diversity_rad": round(diversity(q), 3) if len(q) >= 2 else "-",
                         "max_pen_mm": round(max(r["max_penetration_mm"] for r in rs), 2),
                         "usable_%": round(100.0 * u / max(n, 1), 1),
                         "s_per_usable": round(sec / u, 3) if u else "inf",
                         "s_per_held": round(sec / s, 3) if s else "inf",
                         "map_std": round(float(np.mean([r["map_std"] for r in rs])), 3) if method == "gendex"
                         else "-",
                         "fit_valid_%": round(100.0 * sum(r["fit_valid"] for r in rs) / max(n, 1), 1),
                         "seconds": round(sec, 1), "note": device})
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--objects", default=",".join(DEFAULT_OBJECTS),
                   help=f"comma-separated held-out objects, or 'all' ({','.join(HELDOUT)})")
    p.add_argument("--hands", default=",".join(DEFAULT_HANDS))
    p.add_argument("--model", default=None, help="CVAE checkpoint (default: warpgrasp.cvae.SHIPPED_WEIGHTS)")
    p.add_argument("--k", type=int, default=8, help="contact maps sampled per (hand, object)")
    p.add_argument("--starts", type=int, default=4,
                   help="random starts per map (paper: 32; 4 keeps the default CPU run under 15 min)")
    p.add_argument("--steps", type=int, default=200, help="Adam steps of the fit (paper: 300)")
    p.add_argument("--baseline-num", type=int, default=8, help="DiPGrasp grasps planned per (hand, object)")
    p.add_argument("--no-relax", action="store_true", help="shake-test the fits as they are")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="cpu")
    p.add_argument("--sim-backend", default="auto", choices=["auto", "mujoco_cpu", "mujoco_warp"],
                   help="shake-test / relax backend (auto: mujoco_warp on CUDA; mujoco_cpu = MuJoCo C threads, "
                        "faster per (hand, object) pair at these small batches)")
    p.add_argument("--allow-seen", action="store_true", help="allow objects the CVAE was trained on")
    p.add_argument("--no-save", action="store_true")
    a = p.parse_args(argv)

    import warp as wp

    wp.config.quiet = True
    import warpgrasp as wg
    from warpgrasp.cvae import SHIPPED_WEIGHTS, load_model
    from warpgrasp.sim import SimOptions

    model_path = a.model or SHIPPED_WEIGHTS
    model = load_model(model_path)
    info = model.checkpoint_info
    card = info.get("card", {}) or {}
    trained_objects = set(info.get("objects") or (info.get("info", {}).get("split") or {}).get("train_objects") or [])
    trained_hands = set(card.get("hands") or (info.get("info", {}).get("data", {}).get("maps_per_hand") or {}))
    objects = HELDOUT if a.objects == "all" else [o for o in a.objects.split(",") if o]
    seen = [o for o in objects if o in trained_objects or os.path.splitext(os.path.basename(o))[0] in trained_objects]
    if seen and not a.allow_seen:
        raise SystemExit(f"{seen} are in the CVAE's training objects; pass held-out objects (or --allow-seen)")
    hands = [h for h in a.hands.split(",") if h]
    sim_opts = {name: SimOptions(protocol=name, backend=a.sim_backend) for name in PROTOCOLS}
    info_machine = machine(a.device)
    label = info_machine.get("gpu", "CPU")  # the rows' note
    t_all = time.perf_counter()
    pairs = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        loaded = {o: wg.load_object(object_path(o), device=a.device) for o in objects}
        for h in hands:
            hand = wg.load_hand(h, device=a.device)
            for o in objects:
                rs = run_pair(hand, loaded[o], model, a, sim_opts)
                for r in rs:
                    print(f"{r['method']:9s} {h:10s} {o:20s} {r['success']}/{r['grasps']} hold (strict), "
                          f"{r['success_gendex']} (gendexgrasp), {r['seconds']:.1f} s", file=sys.stderr, flush=True)
                pairs.extend(rs)
                if not a.no_save:  # after every pair, so a run stopped early keeps what it measured
                    save("gendex_eval", a.device, {"machine": info_machine, "partial": True, "pairs": pairs,
                                                   "rows": summarise(pairs, trained_hands, label)})
    rows = summarise(pairs, trained_hands, label)
    table = markdown(rows + PAPER_ROWS, COLUMNS)
    settings = {"objects": objects, "hands": hands, "k": a.k, "starts": a.starts, "steps": a.steps,
                "baseline_num": a.baseline_num, "relax": not a.no_relax, "seed": a.seed, "device": a.device,
                "sim_backend": a.sim_backend,
                "model": os.path.relpath(model_path, os.path.dirname(os.path.dirname(os.path.abspath(__file__)))),
                "model_epoch": info.get("epoch"), "trained_hands": sorted(trained_hands),
                "trained_objects": sorted(trained_objects)}
    print(f"\nGenDexGrasp on held-out objects {', '.join(objects)}: k = {a.k} maps, {a.starts} starts x {a.steps} "
          f"steps{'' if a.no_relax else ', relaxed'}; DiPGrasp {a.baseline_num} grasps; device {a.device}; "
          f"{time.perf_counter() - t_all:.0f} s total\n")
    print(table)
    if not a.no_save:
        path = save("gendex_eval", a.device, {"machine": info_machine, "settings": settings, "rows": rows,
                                              "paper_rows": PAPER_ROWS, "pairs": pairs, "table": table,
                                              "seconds": time.perf_counter() - t_all})
        print(f"saved {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
