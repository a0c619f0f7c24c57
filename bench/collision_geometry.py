"""Object collision geometry in the shake test: how far each decomposition's surface stands off the mesh, and what
that does to the verdicts of the same planned grasps under the default strict protocol.

    python bench/collision_geometry.py [--hands barrett allegro shadow leap] [--objects ...] [--num 12]
        [--variants "vhacd 16" "coacd 0.05" ...] [--out collision-geometry]

Per object and variant: the parts' count, the time to decompose, and the OUTWARD error: points sampled on the
parts' outer surface (not inside another part) and their distance to the mesh where they lie outside it (mm,
p50 / p90 / p99 / max). A collider that stands proud of the mesh makes grasps planned on the mesh start deep in
MuJoCo. Per (hand, object): plan `num` grasps once (PlanOptions defaults), validate EVERY planned grasp with each
variant (nothing else changes): held counts, failures, start depth in MuJoCo, validation seconds, and the share
of verdicts equal to those under --reference (a fine decomposition: how much of a verdict is the collider's, the
way issue 15 asks simulation settings to be chosen; a second fine variant shows how converged the reference is).
Written after every pair (bench/results/<out>-cpu-<date>.json).
"""

import time

import numpy as np

from common import UNTUNED_OBJECTS, machine, markdown, pair_parser, pairs, per_hand, quiet_object, save

VARIANTS = {
    "vhacd 8": dict(decomposition="vhacd", decomposition_max_parts=8),
    "vhacd 16": dict(decomposition="vhacd", decomposition_max_parts=16),  # the default before 2026-12-17
    "vhacd 32": dict(decomposition="vhacd", decomposition_max_parts=32),  # the default
    "vhacd 64": dict(decomposition="vhacd", decomposition_max_parts=64),
    # fine references: more parts on 4x V-HACD's default voxel count
    "vhacd 128, 400k voxels": dict(decomposition="vhacd", decomposition_max_parts=128, decomposition_resolution=400000),
    "vhacd 256, 400k voxels": dict(decomposition="vhacd", decomposition_max_parts=256, decomposition_resolution=400000),
    "coacd 0.05": dict(decomposition="coacd", coacd_threshold=0.05),
    "coacd 0.05, <= 16 parts": dict(decomposition="coacd", coacd_threshold=0.05, coacd_max_parts=16),
}


def outward_error_mm(mesh, parts, samples: int = 4000) -> np.ndarray:
    """Distance (mm) to the mesh of points on the parts' outer surface, 0 where a point lies inside the mesh (sign
    from the nearest face's normal, which also works on open scans)."""
    import trimesh

    hulls = [trimesh.Trimesh(v, f).convex_hull for v, f in parts]
    areas = np.array([h.area for h in hulls])
    counts = np.random.default_rng(0).multinomial(samples, areas / areas.sum())
    outer = []
    for i, (h, n) in enumerate(zip(hulls, counts)):
        if n == 0:
            continue
        p, _ = trimesh.sample.sample_surface(h, int(n), seed=i)
        buried = np.zeros(len(p), bool)  # inside another part by > 0.5 mm: not a colliding surface
        for j, g in enumerate(hulls):
            if j != i:
                plane = p @ g.face_normals.T - np.einsum("fk,fk->f", g.triangles[:, 0], g.face_normals)
                buried |= plane.max(axis=1) < -5e-4
        outer.append(p[~buried])
    pts = np.concatenate(outer)
    closest, dist, tri = trimesh.proximity.closest_point(mesh, pts)
    outside = np.einsum("pk,pk->p", pts - closest, mesh.face_normals[tri]) > 0
    return 1000.0 * np.where(outside, dist, 0.0)


def fidelity(obj, sim, names):
    import trimesh

    from warpgrasp.sim.scene import object_collision_parts

    mesh = trimesh.Trimesh(np.asarray(obj.vertices, np.float64), np.asarray(obj.faces, np.int64), process=False)
    rows = []
    for name in names:
        t = time.perf_counter()
        parts, what = object_collision_parts(obj, sim.replace(**VARIANTS[name]))
        sec = time.perf_counter() - t  # 0 when cached on disk
        e = outward_error_mm(mesh, parts)
        rows.append({"object": obj.name, "variant": name, "collision": what, "parts": len(parts),
                     "seconds (0 = cached)": sec, "outward p50 mm": float(np.median(e)),
                     "outward p90 mm": float(np.percentile(e, 90)), "outward p99 mm": float(np.percentile(e, 99)),
                     "outward max mm": float(e.max()), "outward > 1 mm": float(np.mean(e > 1.0))})
        print({k: (round(v, 2) if isinstance(v, float) else v) for k, v in rows[-1].items()}, flush=True)
    return rows


def main():
    p = pair_parser(__doc__, UNTUNED_OBJECTS, "collision-geometry", VARIANTS)
    p.add_argument("--collision", default="auto", help="SimOptions.collision of every variant: auto (hulls for "
                                                       "nearly convex objects) or decomposition (always)")
    p.add_argument("--threads", type=int, default=0, help="MuJoCo C threads (0 = every core)")
    p.add_argument("--reference", default="vhacd 128, 400k voxels", choices=list(VARIANTS),
                   help="the variant whose verdicts the others are compared with (run even if not in --variants)")
    args = p.parse_args()
    if args.reference not in args.variants:
        args.variants = [args.reference] + args.variants
    agree = [f"{name} agree" for name in args.variants]
    counts = ["planned", "valid", *args.variants, *agree, *(f"{name} s" for name in args.variants)]

    import warp as wp

    wp.config.quiet = True
    import warpgrasp as wg
    from warpgrasp.sim import SimOptions

    opt, sim = wg.PlanOptions(), SimOptions(threads=args.threads, collision=args.collision)
    info, geometry, rows = machine("cpu"), [], []
    objects = {name: quiet_object(name) for name in args.objects}
    for obj in objects.values():
        geometry += fidelity(obj, sim, args.variants)

    def write():
        save(args.out, "cpu", {"machine": info, "protocol": sim.protocol, "num": args.num, "seed": args.seed,
                               "collision": args.collision, "variants": {k: VARIANTS[k] for k in args.variants},
                               "reference": args.reference,
                               "geometry": geometry, "rows": rows, "per_hand": per_hand(rows, counts)})

    write()
    for hand_name, hand, obj_name, obj in pairs(args.hands, objects):
        g = wg.plan(hand, obj, args.num, seed=args.seed, options=opt)
        row = {"hand": hand_name, "object": obj_name, "planned": len(g), "valid": int(g.valid.sum())}
        verdicts = {}
        for name in args.variants:
            t = time.perf_counter()
            r = wg.validate(hand, obj, g, options=sim.replace(**VARIANTS[name]))
            verdicts[name] = np.asarray(r.success, bool)
            row[f"{name} s"] = time.perf_counter() - t
            row[name] = int(r.success.sum())
            row[f"{name} failures"] = r.failure_counts()
            row[f"{name} start depth p50 mm"] = float(np.nanmedian(r.start_penetration_mm))
            row[f"{name} start depth max mm"] = float(np.nanmax(r.start_penetration_mm))
        for name in args.variants:  # verdicts equal to the reference's (count)
            row[f"{name} agree"] = int(np.sum(verdicts[name] == verdicts[args.reference]))
        row["verdicts"] = {k: v.tolist() for k, v in verdicts.items()}
        rows.append(row)
        print(hand_name, obj_name, {k: row[k] for k in ["planned", "valid"] + args.variants}, flush=True)
        write()
    print(markdown(geometry, ["object", "variant", "parts", "outward p90 mm", "outward p99 mm", "outward max mm"]))
    print(markdown(per_hand(rows, counts), ["hand", "planned"] + args.variants))
    print(markdown(per_hand(rows, ["planned"] + agree), ["hand", "planned"] + agree))


if __name__ == "__main__":
    main()
