"""Planner quality against the shake test (warpgrasp.validate, default protocol), per hand and object, on YCB
objects that tuning never used.

    python bench/quality.py [--hands barrett allegro shadow leap] [--objects ...] [--num 12] [--threads 1]

For every (hand, object): plan `num` grasps, then shake-test EVERY planned grasp (valid or not), so that the
validity rule can be scored against the simulation. Per pair it reports:
- valid: share of planned grasps that `valid` accepts (the rule in force, PlanOptions' defaults);
- held of valid / held of planned: share of those that hold in all six pushes;
- precision / recall / agreement of `valid` against "held in simulation" (agreement = share of planned grasps on
  which the two agree), also for the rule before issue 16 (PlanOptions(**LEGACY_CHECK)) on the same grasps;
- diversity: mean over joints of the std of the joint values of valid grasps (rad), wrist translation std (m, mean
  over x, y, z) and the mean pairwise angle between the approach axes of valid grasps (rad);
- penetration: max and mean penetration of valid grasps (mm, the planner's final check).
Per grasp the checks (both rules) and the simulation outcome are written too, so a rule can be re-scored offline
(bench/results/quality-<device>-<date>.json).
"""

import argparse
import time

import numpy as np

from common import machine, markdown, quiet_hand, quiet_object, save

# Never used while tuning the validity rule or the search (tuning used 005_tomato_soup_can, 013_apple, 003_cracker_box,
# 025_mug); the tests use 005_tomato_soup_can.
OBJECTS = ["010_potted_meat_can", "014_lemon", "006_mustard_bottle", "077_rubiks_cube"]


def _scores(pred: np.ndarray, held: np.ndarray) -> dict:
    tp = int(np.sum(pred & held))
    return {"precision": tp / max(int(pred.sum()), 1), "recall": tp / max(int(held.sum()), 1),
            "agreement": float(np.mean(pred == held)) if len(held) else 0.0}


def _diversity(hand, g, sel) -> dict:
    from warpgrasp.seeds import palm_in_root

    q, n = g.joints[sel], int(sel.sum())
    out = {"diversity_rad": float(np.mean(np.std(q, axis=0))) if n > 1 else 0.0,
           "wrist_translation_std_m": float(np.mean(np.std(g.translation[sel], axis=0))) if n > 1 else 0.0,
           "approach_spread_rad": 0.0}
    if n > 1:
        R_pr, _ = palm_in_root(hand, hand.open_q)
        a = np.einsum("bij,j->bi", g.rotation[sel], R_pr @ hand.approach_axis)
        cos = np.clip(a @ a.T, -1.0, 1.0)
        out["approach_spread_rad"] = float(np.arccos(cos[np.triu_indices(n, 1)]).mean())
    return out


def run(device, hands, objects, num, seed=0, threads=1, plan_options=None):
    import warpgrasp as wg
    from warpgrasp.checks import is_valid, measure
    from warpgrasp.options import LEGACY_CHECK
    from warpgrasp.sim import SimOptions

    opt = plan_options or wg.PlanOptions()
    legacy = opt.replace(**LEGACY_CHECK)
    sim = SimOptions(threads=threads)
    rows, per_grasp = [], []
    for hand_name in hands:
        hand = quiet_hand(hand_name, device)
        pooled = []
        for obj_name in objects:
            obj = quiet_object(obj_name, device)
            t = time.perf_counter()
            g = wg.plan(hand, obj, num, seed=seed, options=opt)
            t_plan = time.perf_counter() - t
            old = measure(hand, obj, g.pose, legacy)
            old_valid = is_valid(old, legacy)
            t = time.perf_counter()
            r = wg.validate(hand, obj, g, options=sim)
            t_val = time.perf_counter() - t
            v, held = np.asarray(g.valid, bool), np.asarray(r.success, bool)
            row = {"hand": hand_name, "object": obj_name, "planned": len(g), "valid": float(v.mean()),
                   "held_of_valid": float(held[v].mean()) if v.any() else 0.0, "held_of_planned": float(held.mean()),
                   **_scores(v, held), **{f"legacy_{k}": x for k, x in _scores(old_valid, held).items()},
                   "legacy_valid": float(old_valid.mean()),
                   "max_pen_valid_mm": float(g.penetration_mm[v].max()) if v.any() else 0.0,
                   "mean_pen_valid_mm": float(g.penetration_mm[v].mean()) if v.any() else 0.0,
                   **_diversity(hand, g, v), "plan_s": t_plan, "validate_s": t_val,
                   "collision": r.object_collision}
            rows.append(row)
            pooled.append((g, v, held, old_valid))
            for i in range(len(g)):
                per_grasp.append({"hand": hand_name, "object": obj_name, "held": bool(held[i]),
                                  "failure": str(r.failure[i]), "valid": bool(v[i]), "legacy_valid": bool(old_valid[i]),
                                  "energy": float(g.energy[i]), "penetration_mm": float(g.penetration_mm[i]),
                                  "contact_count": int(g.contact_count[i]),
                                  **{k: float(x[i]) for k, x in g.terms.items()},
                                  "legacy_contact_count": int(old["contact_count"][i]),
                                  "legacy_opposition": float(old["opposition"][i]),
                                  "legacy_wrench_resistance": float(old["wrench_resistance"][i]),
                                  "legacy_contact_fingers": int(old["contact_fingers"][i]),
                                  "sim_penetration_mm": float(r.penetration_mm[i]), "pose": g.pose[i].tolist()})
            print(f"{hand_name} {obj_name}: valid {v.sum()}/{len(g)}, held {held.sum()}, held of valid "
                  f"{row['held_of_valid']:.2f}, precision {row['precision']:.2f} recall {row['recall']:.2f} "
                  f"(legacy {row['legacy_precision']:.2f} / {row['legacy_recall']:.2f}), {t_plan:.0f} + {t_val:.0f} s",
                  flush=True)
        v = np.concatenate([p[1] for p in pooled])
        held = np.concatenate([p[2] for p in pooled])
        old_valid = np.concatenate([p[3] for p in pooled])
        sub = [r for r in rows if r["hand"] == hand_name]
        rows.append({"hand": hand_name, "object": "ALL", "planned": len(v), "valid": float(v.mean()),
                     "held_of_valid": float(held[v].mean()) if v.any() else 0.0, "held_of_planned": float(held.mean()),
                     **_scores(v, held), **{f"legacy_{k}": x for k, x in _scores(old_valid, held).items()},
                     "legacy_valid": float(old_valid.mean()),
                     "max_pen_valid_mm": max(r["max_pen_valid_mm"] for r in sub),
                     "diversity_rad": float(np.mean([r["diversity_rad"] for r in sub])),
                     "wrist_translation_std_m": float(np.mean([r["wrist_translation_std_m"] for r in sub])),
                     "approach_spread_rad": float(np.mean([r["approach_spread_rad"] for r in sub])),
                     "plan_s": sum(r["plan_s"] for r in sub), "validate_s": sum(r["validate_s"] for r in sub)})
    return rows, per_grasp, sim


COLUMNS = ["hand", "object", "planned", "valid", "held_of_valid", "held_of_planned", "precision", "recall",
           "agreement", "legacy_valid", "legacy_precision", "legacy_recall", "legacy_agreement", "max_pen_valid_mm",
           "diversity_rad", "wrist_translation_std_m", "approach_spread_rad", "plan_s", "validate_s"]


def main(run=run, columns=COLUMNS, doc=__doc__, num=12, threads=1, name="quality", flags=()):
    """The command line of this bench and of bench/held_quality.py (its run, columns and defaults). flags: extra
    (flag, argparse keywords) whose values go to run() as keywords."""
    p = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cpu")
    p.add_argument("--hands", nargs="+", default=["barrett", "allegro", "shadow", "leap"])
    p.add_argument("--objects", nargs="+", default=OBJECTS)
    p.add_argument("--num", type=int, default=num)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=threads, help="MuJoCo C threads (0 = all cores)")
    p.add_argument("--name", default=name, help="result file prefix")
    dests = [p.add_argument(flag, **kw).dest for flag, kw in flags]
    a = p.parse_args()
    extra = {k: getattr(a, k) for k in dests}
    rows, per_grasp, sim = run(a.device, a.hands, a.objects, a.num, a.seed, a.threads, **extra)
    print(markdown(rows, columns))
    import warpgrasp as wg

    print("saved", save(a.name, a.device, {"machine": machine(a.device), "protocol": sim.protocol,
                                          "plan_options": wg.PlanOptions().to_dict(), "num": a.num, "seed": a.seed,
                                          **extra,
                                          "rows": rows, "grasps": per_grasp}))


if __name__ == "__main__":
    main()
