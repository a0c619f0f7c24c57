"""Scene planning and refinement, with and without the planner's finishing steps (depenetrate, squeeze).

    python bench/scene_quality.py [--hands barrett allegro] [--num 32] [--threads 2] [--device cpu]

`plan` ends with warpgrasp.depenetrate and warpgrasp.squeeze (fingers closed onto the surface: the search leaves
them hovering beyond the 1 mm contact distance). `plan_in_scene` and `refine` now end the same way; "search only"
turns both steps off (depenetrate_steps = squeeze_refine_steps = 0), which is what they did before (refine's other
change, returning a grasp as given where refinement made a valid grasp invalid, is on in both rows).

Scenes: the two of README ("Command line" and "Scenes, refinement, noisy clouds"), seed 0, every target. Per row:
valid grasps by the scene check (target, obstacles, table, clearance), the mean contact count, and how many
of the valid ones and of all hold in the default strict shake test on the target's TRUE mesh (the scene's object
alone: the shake test has no neighbours or table). Refinement: Barrett on the shipped can, the planner's grasps perturbed
by 1-2 cm, 10 degrees and 0.2 rad (as tests/test_scene.py), refined for 13 steps; and the planner's own grasps
refined as they are. "alone": each object of the first scene alone on the table, plan_in_scene against plan() on
the true mesh without a table. Writes bench/results/<--name>-<device>-<date>.json (atomic).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.dirname(HERE))

from common import machine, markdown, save  # noqa: E402

SCENES = {"cli": ["005_tomato_soup_can", "011_banana", "025_mug"],
          "python": ["005_tomato_soup_can", "010_potted_meat_can", "061_foam_brick"]}
SEARCH_ONLY = dict(depenetrate_steps=0, squeeze_refine_steps=0)


def perturb(hand, pose, rng):
    """Planned poses moved 1-2 cm, turned 10 degrees about a random axis, joints moved 0.2 rad (tests/test_scene.py)."""
    import numpy as np

    from warpgrasp.rotations import axis_angle_to_matrix, matrix_to_r6, r6_to_matrix

    B = len(pose)
    out = pose.copy()
    d = rng.normal(size=(B, 3))
    out[:, :3] += d / np.linalg.norm(d, axis=1, keepdims=True) * rng.uniform(0.01, 0.02, size=(B, 1))
    axis = rng.normal(size=(B, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    out[:, 3:9] = matrix_to_r6(axis_angle_to_matrix(axis, np.full(B, np.deg2rad(10.0))) @ r6_to_matrix(pose[:, 3:9]))
    out[:, 9:] = np.clip(out[:, 9:] + rng.choice([-0.2, 0.2], size=(B, hand.dof)), hand.dof_lower, hand.dof_upper)
    return out


def held(hand, obj, grasps, sim):
    """bool [B]: each grasp held in the shake test."""
    import numpy as np

    from warpgrasp.sim import validate

    if len(grasps) == 0:
        return np.zeros(0, dtype=bool)
    return np.asarray(validate(hand, obj, grasps, options=sim).success, dtype=bool)


def scene_rows(hands, num, sim, device):
    import numpy as np

    import warpgrasp as wg
    from warpgrasp.scene import make_scene, plan_in_scene

    rows = []
    for scene_name, objects in SCENES.items():
        cloud = make_scene(objects, seed=0)
        truths = cloud.true_meshes()
        for hand_name in hands:
            hand = wg.load_hand(hand_name, device=device)
            for target, name in enumerate(objects, start=1):
                true_obj = wg.load_object(truths[target - 1], device=device, name=name)
                for variant, extra in (("search only (before)", SEARCH_ONLY), ("finished (now)", {})):
                    t = time.perf_counter()
                    g = plan_in_scene(hand, cloud.points, cloud.normals, cloud.labels, target=target, num_grasps=num,
                                      seed=0, options=wg.PlanOptions(**extra), viewpoint=cloud.camera_position)
                    seconds = time.perf_counter() - t
                    ok = held(hand, true_obj, g, sim)
                    rows.append({"scene": scene_name, "hand": hand_name, "target": name, "variant": variant,
                                 "grasps": len(g), "valid": int(g.valid.sum()),
                                 "contacts (mean)": float(np.mean(g.contact_count)) if len(g) else 0.0,
                                 "held, of valid": int((ok & g.valid).sum()), "held, of all": int(ok.sum()),
                                 "plan s": seconds})
                    print(rows[-1], flush=True)
    return rows


def alone_rows(hands, num, sim, device):
    """Each object of the CLI scene alone on the table: plan_in_scene against plan() on the true mesh, whose grasps
    may pass through the table (counted: the hand's check samples more than 1 mm below it)."""
    import warpgrasp as wg
    from warpgrasp.scene import make_scene, plan_in_scene

    rows = []
    for name in SCENES["cli"]:
        cloud = make_scene([name], seed=0)
        true_obj = wg.load_object(cloud.true_meshes()[0], device=device, name=name)
        for hand_name in hands:
            hand = wg.load_hand(hand_name, device=device)
            g = plan_in_scene(hand, cloud.points, cloud.normals, cloud.labels, target=1, num_grasps=num, seed=0,
                              viewpoint=cloud.camera_position)
            ok = held(hand, true_obj, g, sim)
            m = wg.plan(hand, true_obj, num, seed=0)
            ok_m = held(hand, true_obj, m, sim)
            pts, _ = wg.hand_samples(hand, m.pose, "check")
            clear = pts[..., 2].min(axis=1) >= -1e-3
            rows.append({"object": name, "hand": hand_name, "scene grasps": len(g), "scene valid": int(g.valid.sum()),
                         "scene held": int(ok.sum()), "mesh grasps": len(m), "mesh valid": int(m.valid.sum()),
                         "mesh held": int(ok_m.sum()), "mesh clear of the table": int(clear.sum()),
                         "mesh held and clear": int((ok_m & clear).sum())})
            print(rows[-1], flush=True)
    return rows


def refine_rows(num, sim, device):
    import numpy as np

    import warpgrasp as wg
    from warpgrasp.scene import refine

    hand, obj = wg.load_hand("barrett", device=device), wg.load_object("can", device=device)
    planned = wg.plan(hand, obj, num, seed=0)
    rows = [{"start": "planned (plan itself)", "variant": "-", "grasps": len(planned),
             "valid": int(planned.valid.sum()), "contacts (mean)": float(planned.contact_count.mean()),
             "held, of valid": int((ok := held(hand, obj, planned, sim))[planned.valid].sum()),
             "held, of all": int(ok.sum()), "kept as given": 0, "energy": float(planned.energy.mean())}]
    starts = {"planned, perturbed": perturb(hand, planned.pose, np.random.default_rng(0)),
              "planned as they are": planned.pose}
    for start, pose in starts.items():
        for variant, extra in (("search only (before)", SEARCH_ONLY), ("finished (now)", {})):
            opt = wg.PlanOptions(inner_steps=1, lr_decay=0.9, beta1=0.5, **extra)  # refine's REFINE_OPTIONS
            out = refine(hand, obj, pose, steps=13, options=opt)
            rows.append({"start": start, "variant": variant, "grasps": len(out), "valid": int(out.valid.sum()),
                         "contacts (mean)": float(out.contact_count.mean()),
                         "held, of valid": int((ok := held(hand, obj, out, sim))[out.valid].sum()),
                         "held, of all": int(ok.sum()), "kept as given": out.metadata["refine_kept_input"],
                         "energy": float(out.metadata["energy_after_mean"])})
            print(rows[-1], flush=True)
    return rows


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--hands", nargs="+", default=["barrett", "allegro"])
    p.add_argument("--num", type=int, default=32, help="grasps per (hand, target), and refined grasps")
    p.add_argument("--threads", type=int, default=2, help="MuJoCo C threads of the shake test")
    p.add_argument("--device", default="cpu")
    p.add_argument("--name", default="scene-quality", help="result file name (before -<device>-<date>.json)")
    p.add_argument("--parts", nargs="+", default=["scene", "alone", "refine"], choices=["scene", "alone", "refine"])
    args = p.parse_args()
    warnings.simplefilter("ignore")
    from warpgrasp.sim import SimOptions

    sim = SimOptions(threads=args.threads)
    t0 = time.perf_counter()
    scene = scene_rows(args.hands, args.num, sim, args.device) if "scene" in args.parts else []
    alone = alone_rows(args.hands, args.num, sim, args.device) if "alone" in args.parts else []
    refined = refine_rows(2 * args.num, sim, args.device) if "refine" in args.parts else []
    for rows in (scene, alone, refined):
        if rows:
            print(markdown(rows, list(rows[0])))
    path = save(args.name, args.device, {
        "machine": machine(args.device), "args": vars(args), "protocol": sim.protocol, "scenes": SCENES,
        "scene": scene, "alone": alone, "refine": refined, "seconds": time.perf_counter() - t0})
    print("wrote", path)


if __name__ == "__main__":
    main()
