"""plan_held (valid = penetration gate + held in the shake test) per hand and object, on YCB objects that tuning
never used, with independent re-checks of the grasps it calls valid.

    python bench/held_quality.py [--hands barrett allegro shadow leap] [--objects ...] [--num 24] [--threads 2]
                                 [--no-relax-failures]

Per (hand, object): `warpgrasp.held.plan_held(num)` under the default protocol. Then, for scoring only:
- every planned grasp that failed the gate is shake-tested too, so `valid` can be scored against "held" over all
  planned grasps (agreement; by construction valid grasps hold in this simulation, so the disagreements are the
  held grasps the gate rejects);
- the valid grasps are re-tested with the literal full 2 s windows (steady exit off) and with half the timestep
  (2 ms), the protocol's own unconverged setting (README: 87.5-96.9% agreement with 4 ms for Allegro): held of valid
  under a check that did not choose them.
Reported: valid, gate, held of planned, held of valid (full windows / fine step), agreement, penetration of valid
(final check, mm), diversity of valid (joint std, wrist translation std, approach spread), the share of grasps made
valid by plan_held's second chance (relaxed), plan + shake seconds (shake: the tests and the second chance) and
valid grasps per second of plan_held. Result: bench/results/held-quality-<device>-<date>.json.
"""

import time

import numpy as np

import quality
from common import quiet_hand, quiet_object
from quality import _diversity


def run(device, hands, objects, num, seed=0, threads=2, no_relax_failures=False):
    import warpgrasp as wg
    from warpgrasp.held import plan_held
    from warpgrasp.sim import SimOptions

    sim = SimOptions(threads=threads)
    checks = {"full_windows": sim.replace(steady_exit=False), "fine_step": sim.replace(dt=sim.dt / 2)}
    rows, per_grasp = [], []
    for hand_name in hands:
        hand = quiet_hand(hand_name, device)
        pooled = []
        for obj_name in objects:
            obj = quiet_object(obj_name, device)
            wg.validate(hand, obj, wg.plan(hand, obj, 2, seed=seed + 99), options=sim)  # builds and caches the scene
            t = time.perf_counter()
            g = plan_held(hand, obj, num, seed=seed, sim_options=sim, relax_failures=not no_relax_failures)
            seconds = time.perf_counter() - t
            val = g.metadata["validation"]
            gate, held, valid = g.terms["gate"] > 0, g.terms["held"].copy(), np.asarray(g.valid, bool)
            rest = np.flatnonzero(~gate)
            if len(rest):  # scoring only: the gate-rejected grasps' verdicts
                held[rest] = np.asarray(wg.validate(hand, obj, g.subset(rest), options=sim).success, float)
            held = held > 0
            again = {}
            for name, o in checks.items():
                again[name] = np.zeros(len(g), bool)
                if valid.any():
                    again[name][valid] = np.asarray(wg.validate(hand, obj, g.valid_only(), options=o).success, bool)
            n_valid = int(valid.sum())
            row = {"hand": hand_name, "object": obj_name, "planned": len(g), "valid": float(valid.mean()),
                   "gate": float(gate.mean()), "held_of_planned": float(held.mean()),
                   "held_of_valid_full_windows": float(again["full_windows"][valid].mean()) if n_valid else 0.0,
                   "held_of_valid_fine_step": float(again["fine_step"][valid].mean()) if n_valid else 0.0,
                   "agreement": float(np.mean(valid == held)),
                   "rule_valid": float(np.mean(g.terms["rule_valid"] > 0)),
                   "max_pen_valid_mm": float(g.penetration_mm[valid].max()) if n_valid else 0.0,
                   "mean_pen_valid_mm": float(g.penetration_mm[valid].mean()) if n_valid else 0.0,
                   **_diversity(hand, g, valid), "relaxed": float(np.mean(g.terms["relaxed"] > 0)),
                   "plan_s": seconds - val["seconds"], "shake_s": val["seconds"],
                   "seconds": seconds, "valid_per_s": n_valid / seconds}
            rows.append(row)
            pooled.append((g, valid, held, gate, again))
            for i in range(len(g)):
                per_grasp.append({"hand": hand_name, "object": obj_name, "valid": bool(valid[i]), "gate": bool(gate[i]),
                                  "held": bool(held[i]), "rule_valid": bool(g.terms["rule_valid"][i] > 0),
                                  **{f"held_{k}": bool(a[i]) for k, a in again.items()},
                                  "penetration_mm": float(g.penetration_mm[i]), "pose": g.pose[i].tolist()})
            print(f"{hand_name} {obj_name}: valid {n_valid}/{len(g)} (gate {gate.sum()}, held {held.sum()}), held of "
                  f"valid {row['held_of_valid_full_windows']:.2f} full windows / {row['held_of_valid_fine_step']:.2f} "
                  f"fine step, agreement {row['agreement']:.2f}, {row['plan_s']:.0f} + {row['shake_s']:.0f} s",
                  flush=True)
        valid = np.concatenate([p[1] for p in pooled])
        held = np.concatenate([p[2] for p in pooled])
        gate = np.concatenate([p[3] for p in pooled])
        again = {k: np.concatenate([p[4][k] for p in pooled]) for k in checks}
        sub = [r for r in rows if r["hand"] == hand_name]
        secs = sum(r["seconds"] for r in sub)
        rows.append({"hand": hand_name, "object": "ALL", "planned": len(valid), "valid": float(valid.mean()),
                     "gate": float(gate.mean()), "held_of_planned": float(held.mean()),
                     **{f"held_of_valid_{k}": float(a[valid].mean()) if valid.any() else 0.0 for k, a in again.items()},
                     "agreement": float(np.mean(valid == held)),
                     "rule_valid": float(np.mean([r["rule_valid"] for r in sub])),
                     "max_pen_valid_mm": max(r["max_pen_valid_mm"] for r in sub),
                     "mean_pen_valid_mm": float(np.mean([r["mean_pen_valid_mm"] for r in sub])),
                     "diversity_rad": float(np.mean([r["diversity_rad"] for r in sub])),
                     "wrist_translation_std_m": float(np.mean([r["wrist_translation_std_m"] for r in sub])),
                     "approach_spread_rad": float(np.mean([r["approach_spread_rad"] for r in sub])),
                     "relaxed": float(np.mean([r["relaxed"] for r in sub])),
                     "plan_s": sum(r["plan_s"] for r in sub), "shake_s": sum(r["shake_s"] for r in sub),
                     "seconds": secs, "valid_per_s": float(valid.sum()) / secs})
    return rows, per_grasp, sim


COLUMNS = ["hand", "object", "planned", "valid", "gate", "held_of_planned", "held_of_valid_full_windows",
           "held_of_valid_fine_step", "agreement", "rule_valid", "max_pen_valid_mm", "diversity_rad",
           "wrist_translation_std_m", "approach_spread_rad", "relaxed", "plan_s", "shake_s", "valid_per_s"]


def main():
    quality.main(run, COLUMNS, __doc__, num=24, threads=2, name="held-quality",
                 flags=[("--no-relax-failures", dict(action="store_true",
                                                     help="plan_held(relax_failures=False): no second chance"))])


if __name__ == "__main__":
    main()
