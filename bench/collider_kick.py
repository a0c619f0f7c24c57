"""Why planned grasps lose a weightless object before the fingers close: the collider stands proud of the mesh.

    python bench/collider_kick.py [--hand shadow] [--objects 025_mug 005_tomato_soup_can 013_apple] [--num 24]

Per object: how far the simulation's collider (SimOptions' convex parts) stands outside the mesh, measured at
surface samples of each part that lie on the parts' union boundary (median, 90th / 99th percentile, max, mm).
Per planned grasp (warpgrasp.plan, default options; MuJoCo C, the default strict protocol):
- start_penetration_mm: the deepest hand-object contact at the start pose, against the collider (what the
  simulation starts with), next to the planner's penetration_mm against the mesh;
- kick_mm: how far the object moved in the first 10 steps (40 ms) from the start pose, before the fingers close;
- held: the shake test's verdict; held_relaxed: the verdict after warpgrasp.sim.relax (wrist and object fixed).
Result: bench/results/collider-kick-<hand>-<device>-<date>.json.
"""

import argparse

import numpy as np

from common import machine, markdown, quiet_hand, quiet_object, save


def collider_gap_mm(obj, parts, samples_per_part=2000, seed=0):
    """(median, p90, p99, max) mm from the mesh of the collider's outer surface: surface samples of each part
    that are neither inside another part nor on a face shared with one. On an open scan the parts also close its
    holes, and those caps count too."""
    import trimesh

    rng = np.random.default_rng(seed)
    hulls = [trimesh.Trimesh(V, F, process=False) for V, F in parts]
    pts, owner = [], []
    for j, h in enumerate(hulls):
        pts.append(trimesh.sample.sample_surface(h, samples_per_part, seed=int(rng.integers(1 << 31)))[0])
        owner.append(np.full(samples_per_part, j))
    pts, owner = np.concatenate(pts), np.concatenate(owner)
    covered = np.zeros(len(pts), bool)  # inside another part, or on a face it shares with one (within 0.5 mm)
    for j, h in enumerate(hulls):  # convex: inside = on the inner side of every face plane
        signed = np.einsum("pfk,fk->pf", pts[:, None, :] - h.triangles[None, :, 0], h.face_normals)
        covered |= (owner != j) & np.all(signed < 5e-4, axis=1)
    mesh = trimesh.Trimesh(np.asarray(obj.vertices), np.asarray(obj.faces), process=False)
    _, dist, _ = trimesh.proximity.closest_point(mesh, pts[~covered])
    return [float(1e3 * v) for v in np.percentile(dist, [50, 90, 99, 100])]


def kicks(scene, st, steps=10):
    """(start penetration m, object motion m after `steps` steps) per grasp, from its start pose (MuJoCo C)."""
    import mujoco

    m, oq = scene.mj_model, scene.obj_qadr
    pen, moved = np.zeros(len(st["qpos_start"])), np.zeros(len(st["qpos_start"]))
    for i in range(len(pen)):
        d = mujoco.MjData(m)
        d.qpos[:] = st["qpos_start"][i]
        d.ctrl[:] = st["ctrl_start"][i]
        mujoco.mj_forward(m, d)
        nc, c = d.ncon, d.contact
        pen[i] = scene.hand_object_contacts(c.geom1[:nc], c.geom2[:nc], c.dist[:nc])[1] if nc else 0.0
        p0 = d.qpos[oq:oq + 3].copy()
        mujoco.mj_step(m, d, steps)
        moved[i] = np.linalg.norm(d.qpos[oq:oq + 3] - p0)
    return pen, moved


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--hand", default="shadow")
    p.add_argument("--objects", nargs="+", default=["025_mug", "005_tomato_soup_can", "013_apple"])
    p.add_argument("--num", type=int, default=24)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--name", default=None)
    a = p.parse_args()

    import warpgrasp as wg
    from warpgrasp.sim import SimOptions, relax, validate
    from warpgrasp.sim.scene import get_scene, object_collision_parts

    sim = SimOptions(threads=a.threads, backend="mujoco_cpu")
    hand = quiet_hand(a.hand)
    rows, grasps = [], []
    for name in a.objects:
        obj = quiet_object(name)
        parts, what = object_collision_parts(obj, sim)
        gap = collider_gap_mm(obj, parts)
        g = wg.plan(hand, obj, a.num, seed=0)
        scene = get_scene(hand, obj, sim, "mujoco_cpu", "cpu")
        pen, moved = kicks(scene, scene.setup(g.pose, g.pregrasp, g.squeeze))
        held = np.asarray(validate(hand, obj, g, options=sim).success, bool)
        held_r = np.asarray(validate(hand, obj, relax(hand, obj, g, options=sim), options=sim).success, bool)
        big = moved > 1e-3
        rows.append({"object": name, "collider": what, "gap_median_mm": gap[0], "gap_p90_mm": gap[1],
                     "gap_p99_mm": gap[2], "gap_max_mm": gap[3], "grasps": len(g), "held": int(held.sum()),
                     "held_relaxed": int(held_r.sum()), "kicked_over_1mm": int(big.sum()),
                     "held_of_kicked": int(held[big].sum()), "held_of_rest": int(held[~big].sum()),
                     "start_pen_mean_mm": float(1e3 * pen.mean()), "mesh_pen_max_mm": float(g.penetration_mm.max())})
        print(rows[-1], flush=True)
        for i in range(len(g)):
            grasps.append({"object": name, "start_penetration_mm": float(1e3 * pen[i]),
                           "penetration_mm": float(g.penetration_mm[i]), "kick_mm": float(1e3 * moved[i]),
                           "held": bool(held[i]), "held_relaxed": bool(held_r[i])})
    print(markdown(rows, ["object", "gap_median_mm", "gap_p90_mm", "gap_max_mm", "grasps", "held", "held_relaxed",
                          "kicked_over_1mm", "held_of_kicked", "held_of_rest", "start_pen_mean_mm"]))
    print("saved", save(a.name or f"collider-kick-{a.hand}", "cpu", {"machine": machine("cpu"), "args": vars(a),
                                                                    "rows": rows, "grasps": grasps}))


if __name__ == "__main__":
    main()
