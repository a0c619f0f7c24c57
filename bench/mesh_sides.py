"""Inside / outside of closed hand meshes: Warp's ray-parity vote against the winding number (kernels/hand_shapes.py
mesh_closest_point takes parity on closed meshes). Per third-party hand file, every closed mesh shape: points
uniform in the mesh's box grown by 1 cm and points within ~0.5 mm of the surface; counts where the two sides differ.

    python bench/mesh_sides.py [--hands FILE ...] [--points 20000]

Default hands: robosuite-models' Schunk SVH MJCF, pybullet's Franka Panda URDF, gymnasium-robotics' Shadow MJCF.
Result: bench/results/mesh-sides-<device>-<date>.json.
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from common import machine, markdown, package_files, save  # noqa: E402

DEFAULT = (("robosuite_models", ("assets", "grippers", "schunk_svh_right_hand.xml")),
           ("pybullet_data", ("franka_panda", "panda.urdf")),
           ("gymnasium_robotics", ("envs", "assets", "hand", "reach.xml")))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--hands", nargs="+", default=None)
    p.add_argument("--points", type=int, default=20000, help="per kind (box, near the surface) and mesh")
    p.add_argument("--device", default="cpu")
    args = p.parse_args(argv)

    import warp as wp

    import warpgrasp as wg

    @wp.kernel
    def both(mesh: wp.uint64, pts: wp.array(dtype=wp.vec3), out: wp.array2d(dtype=float)):
        i = wp.tid()
        a = wp.mesh_query_point_sign_winding_number(mesh, pts[i], 1.0)
        b = wp.mesh_query_point_sign_parity(mesh, pts[i], 1.0)
        if a.result:
            out[i, 0] = a.sign * wp.length(pts[i] - wp.mesh_eval_position(mesh, a.face, a.u, a.v))
        if b.result:
            out[i, 1] = b.sign * wp.length(pts[i] - wp.mesh_eval_position(mesh, b.face, b.u, b.v))

    rng = np.random.default_rng(0)
    rows = []
    for path in args.hands or package_files(DEFAULT):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            hand = wg.load_hand(path, device=args.device)
        closed = hand.shapes.shape_grid_proof.numpy()
        ids = hand.shapes.shape_mesh.numpy()
        meshes = points = differ = 0
        worst = 0.0
        for s, sh in enumerate(hand.description.shapes):
            if ids[s] == 0 or closed[s] == 0:
                continue
            v, f = np.asarray(sh.vertices), np.asarray(sh.faces)
            box = rng.uniform(v.min(0) - 0.01, v.max(0) + 0.01, (args.points, 3))
            tri = v[f[rng.integers(len(f), size=args.points)]]
            near = np.einsum("nk,nkd->nd", rng.dirichlet([1, 1, 1], args.points), tri)
            near += rng.normal(0, 0.0005, near.shape)
            pts = np.concatenate([box, near]).astype(np.float32)
            out = wp.zeros((len(pts), 2), dtype=float, device=args.device)
            wp.launch(both, dim=len(pts), device=args.device,
                      inputs=[wp.uint64(int(ids[s])), wp.array(pts, dtype=wp.vec3, device=args.device)], outputs=[out])
            o = out.numpy()
            bad = np.sign(o[:, 0]) != np.sign(o[:, 1])
            meshes, points, differ = meshes + 1, points + len(pts), differ + int(bad.sum())
            if bad.any():
                worst = max(worst, float(np.abs(o[bad, 0]).max()))
        rows.append({"hand": os.path.basename(path), "closed_meshes": meshes, "points": points, "sides_differ": differ,
                     "largest_distance_where_they_differ_mm": 1e3 * worst})
        print(rows[-1], file=sys.stderr)
    print(markdown(rows, ["hand", "closed_meshes", "points", "sides_differ", "largest_distance_where_they_differ_mm"]))
    print("wrote", save("mesh-sides", args.device, {"machine": machine(args.device), "args": vars(args), "rows": rows}),
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
