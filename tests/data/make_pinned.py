"""Record the pinned results of tests/test_pinned.py: run once on the code before the search-engine refactor
(commit 9e19c19) with `PYTHONPATH=<old checkout> python tests/data/make_pinned.py`; the test then checks that the
refactored engine gives the same grasps for the same seeds on CPU. Writes tests/data/pinned.npz."""

import os
import warnings

import numpy as np

import warpgrasp as wg
from warpgrasp.contact_maps import contact_map

HERE = os.path.dirname(os.path.abspath(__file__))


def panda_urdf():
    import importlib.util

    spec = importlib.util.find_spec("pybullet_data")
    if spec is None:
        return None  # the GPU machine has no pybullet: record() then skips the mesh hand
    return os.path.join(list(spec.submodule_search_locations)[0], "franka_panda", "panda.urdf")


def scene_cloud(device="cpu"):
    """A can standing on a table beside a box: points, normals, labels (0 table, 1 can, 2 box)."""
    can = wg.load_object("can", device=device)
    box = wg.load_object("box", device=device)
    cp, cn = can.numpy_surface()
    bp, bn = box.numpy_surface()
    cz = cp[:, 2].min()
    cp = cp - [0, 0, cz]
    bp = bp - [0, 0, bp[:, 2].min()] + [0.12, 0.0, 0.0]
    g = np.stack(np.meshgrid(np.linspace(-0.2, 0.3, 40), np.linspace(-0.2, 0.2, 32)), -1).reshape(-1, 2)
    tp = np.concatenate([g, np.zeros((len(g), 1))], 1)
    tn = np.tile([0.0, 0.0, 1.0], (len(tp), 1))
    pts = np.concatenate([tp, cp, bp])
    nrm = np.concatenate([tn, cn, bn])
    lab = np.concatenate([np.zeros(len(tp)), np.ones(len(cp)), np.full(len(bp), 2)]).astype(np.int64)
    return pts, nrm, lab


# The pins predate issue 16: they are recorded and checked with its rule off (warpgrasp.options.LEGACY_CHECK: 5 mm
# contacts, no finger count, no wrench or approach test) and without the depenetration and the squeeze refinement,
# so that they keep pinning the search engine. The new rule and both refinements have their own tests
# (tests/test_validity.py, tests/test_depenetrate.py).
OLD = {"contact_distance": 0.005, "min_contact_fingers": 0, "min_wrench_resistance": 0.0,
       "max_approach_penetration_mm": float("inf"), "squeeze_refine_steps": 0, "depenetrate_steps": 0}


def record(device="cpu"):
    out = {}
    short = wg.PlanOptions(outer_steps=2, inner_steps=4, **OLD)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        barrett = wg.load_hand("barrett", device=device)
        shadow = wg.load_hand("shadow", device=device)
        jaw = wg.load_hand("parallel_jaw", device=device)
        panda = wg.load_hand(panda_urdf(), device=device) if panda_urdf() else None
        can = wg.load_object("can", device=device)
        sphere = wg.load_object("sphere", device=device)
        box = wg.load_object("box", device=device)

    g = wg.plan(barrett, can, 3, seed=7, options=short)
    out.update(barrett_pose=g.pose, barrett_energy=g.energy, barrett_valid=g.valid, barrett_pen=g.penetration_mm,
               barrett_contacts=g.contact_count)
    for t, v in g.terms.items():
        out[f"barrett_term_{t}"] = v
    g = wg.plan(shadow, sphere, 2, seed=1, options=wg.PlanOptions(outer_steps=1, inner_steps=3, **OLD))
    out.update(shadow_pose=g.pose, shadow_energy=g.energy)
    if panda is not None:
        g = wg.plan(panda, box, 2, seed=2, options=wg.PlanOptions(outer_steps=1, inner_steps=3, **OLD))
        out.update(panda_pose=g.pose, panda_energy=g.energy, panda_pen=g.penetration_mm)

    coarse = out["barrett_pose"].copy()
    coarse[:, :3] += [0.01, -0.01, 0.005]
    from warpgrasp.scene.refine import REFINE_OPTIONS

    r = wg.refine(barrett, can, coarse, steps=3,  # refine's defaults without its finishing steps (see OLD)
                  options=wg.PlanOptions(**REFINE_OPTIONS, squeeze_refine_steps=0, depenetrate_steps=0))
    out.update(refine_pose=r.pose, refine_energy=r.energy)

    from warpgrasp.scene import plan_in_scene

    pts, nrm, lab = scene_cloud(device)
    s = plan_in_scene(jaw, pts, nrm, lab, target=1, num_grasps=3, seed=4,
                      options=wg.PlanOptions(outer_steps=1, inner_steps=3, **OLD))
    out.update(scene_pose=s.pose, scene_energy=s.energy, scene_valid=s.valid)

    jg = wg.plan(jaw, box, 2, seed=0, options=short)
    target = contact_map(jaw, box, jg.pose[:1])
    from warpgrasp.gendex import FitOptions, fit_contact_map

    # the fit as recorded: arg-mins every step and E_pen on the BVH (issue 18 made both CPU speed-ups defaults,
    # contact_rematch_every=10 and object_field=True; tests/test_gendex_fit_speed.py covers them), start joints in
    # the lower half and no finger barrier (the defaults before 2026-12-18; tests/test_contact_maps.py covers the new)
    exact = FitOptions(contact_rematch_every=1, object_field=False, joint_init_scale=0.5, weight_self_collision=0.0)
    f = fit_contact_map(jaw, box, target, num_starts=3, steps=5, seed=0, return_all=True, options=exact)
    out.update(fit_pose=f.pose, fit_energy=f.energy, fit_mae=f.terms["contact_mae"])

    from warpgrasp.datasets.mala import MalaOptions, mala_sample

    m = mala_sample(barrett, can, 2, seed=3, options=MalaOptions(steps=3))
    out.update(mala_pose=m.pose, mala_energy=m.energy)

    total, terms = wg.evaluate_energy(barrett, can, out["barrett_pose"])
    out["eval_total"] = total
    chk = wg.final_check(barrett, can, out["barrett_pose"], wg.PlanOptions(**OLD))
    for k, v in chk.items():
        out[f"check_{k}"] = v
    return out


if __name__ == "__main__":
    import sys

    device = sys.argv[1] if len(sys.argv) > 1 else "cpu"
    data = record(device)
    path = os.path.join(HERE, "pinned.npz") if len(sys.argv) < 3 else sys.argv[2]
    np.savez(path + ".tmp.npz", **data)
    os.replace(path + ".tmp.npz", path)
    print(f"wrote {path}: {len(data)} arrays")
