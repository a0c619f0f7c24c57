"""Planner quality against the Newton shake test, per hand, on YCB objects not used while tuning the planner.

    python bench/quality.py [--hands barrett allegro shadow] [--objects ...] [--num 16]

For every (hand, object): plan, then validate every grasp. Reports the valid fraction, the fraction of valid
grasps that hold in all six pushes (the issue's ">= 95%" target), max penetration of valid grasps, diversity
(mean over joints of the std of joint angles over successful valid grasps, rad) and seconds.
"""

import argparse
import time
import warnings

import numpy as np

from common import machine, markdown, save
from plan import object_path

OBJECTS = ["010_potted_meat_can", "014_lemon", "006_mustard_bottle", "077_rubiks_cube"]


def run(device, hands, objects, num, seed=0):
    import warpgrasp as wg

    rows = []
    for hand_name in hands:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            hand = wg.load_hand(hand_name, device=device)
        all_ok = []
        for obj_name in objects:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                obj = wg.load_object(object_path(obj_name), device=device)
            t = time.perf_counter()
            g = wg.plan(hand, obj, num, seed=seed)
            t_plan = time.perf_counter() - t
            t = time.perf_counter()
            r = wg.validate(hand, obj, g)
            t_val = time.perf_counter() - t
            v, s = g.valid, r.success
            ok = v & s
            all_ok.append(g.joints[ok])
            rows.append({"hand": hand_name, "object": obj_name, "grasps": num, "valid_fraction": v.mean(),
                         "held_of_valid": ok.sum() / max(v.sum(), 1), "held_of_all": s.mean(),
                         "max_pen_valid_mm": float(g.penetration_mm[v].max()) if v.any() else 0.0,
                         "diversity_rad": float(np.mean(np.std(g.joints[ok], axis=0))) if ok.sum() > 1 else 0.0,
                         "plan_s": t_plan, "validate_s": t_val, "collision": r.object_collision})
        joints = np.concatenate(all_ok) if all_ok else np.zeros((0, hand.dof))
        sub = [r for r in rows if r["hand"] == hand_name]
        n_valid = sum(r["valid_fraction"] * r["grasps"] for r in sub)
        n_ok = sum(r["held_of_valid"] * r["valid_fraction"] * r["grasps"] for r in sub)
        rows.append({"hand": hand_name, "object": "ALL", "grasps": num * len(objects),
                     "valid_fraction": n_valid / (num * len(objects)), "held_of_valid": n_ok / max(n_valid, 1),
                     "held_of_all": np.mean([r["held_of_all"] for r in sub]),
                     "max_pen_valid_mm": max(r["max_pen_valid_mm"] for r in sub),
                     "diversity_rad": float(np.mean(np.std(joints, axis=0))) if len(joints) > 1 else 0.0,
                     "plan_s": sum(r["plan_s"] for r in sub), "validate_s": sum(r["validate_s"] for r in sub)})
    return rows


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cpu")
    p.add_argument("--hands", nargs="+", default=["barrett", "allegro", "shadow"])
    p.add_argument("--objects", nargs="+", default=OBJECTS)
    p.add_argument("--num", type=int, default=16)
    a = p.parse_args()
    rows = run(a.device, a.hands, a.objects, a.num)
    print(markdown(rows, ["hand", "object", "grasps", "valid_fraction", "held_of_valid", "held_of_all",
                          "max_pen_valid_mm", "diversity_rad", "plan_s", "validate_s"]))
    print("saved", save("quality", a.device, {"machine": machine(a.device), "rows": rows}))


if __name__ == "__main__":
    main()
