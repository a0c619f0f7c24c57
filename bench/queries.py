"""BVH closest-point query throughput on a device: the practical limit of the planner's inner loop.

Queries near the surface (1 cm Gaussian offsets from surface samples), signed by angle-weighted normals, on
spheres of increasing triangle count. python bench/queries.py --device cuda:0
"""

import argparse
import warnings

import numpy as np

from common import machine, markdown, save, timeit


def run(device: str, subdivisions=(3, 5, 6), count: int = 1 << 20) -> list[dict]:
    import trimesh
    import warp as wp

    import warpgrasp as wg
    from warpgrasp.kernels.geometry import object_closest_kernel

    rows = []
    for sub in subdivisions:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            obj = wg.load_object(trimesh.creation.icosphere(subdivisions=sub, radius=0.05), device=device)
        pts, _ = obj.numpy_surface()
        rng = np.random.default_rng(0)
        q = pts[rng.integers(len(pts), size=count)] + rng.normal(scale=0.01, size=(count, 3))
        qa = wp.array(q.astype(np.float32), dtype=wp.vec3, device=device)
        c, n = (wp.zeros(count, dtype=wp.vec3, device=device) for _ in range(2))
        d = wp.zeros(count, dtype=float, device=device)

        def go():
            wp.launch(object_closest_kernel, dim=count, inputs=[obj.mesh.id, obj.sign_method, 0.1, qa],
                      outputs=[c, n, d], device=device)

        t = timeit(go, 3, wp.synchronize)
        rows.append({"triangles": len(obj.faces), "queries": count, "seconds": t, "queries_per_s": count / t})
    return rows


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cpu")
    p.add_argument("--count", type=int, default=1 << 20)
    a = p.parse_args()
    rows = run(a.device, count=a.count)
    print(markdown(rows, ["triangles", "queries", "seconds", "queries_per_s"]))
    print("saved", save("queries", a.device, {"machine": machine(a.device), "rows": rows}))


if __name__ == "__main__":
    main()
