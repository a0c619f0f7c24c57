"""FK throughput: link frames + surface samples for B grasps, forward and forward+backward (wp.Tape).

    python bench/fk.py --device cpu --hand shadow --batch 4096
"""

import argparse
import warnings

import numpy as np

from common import machine, markdown, save, timeit


def run(device: str, hands, batches, repeat=3) -> list[dict]:
    import warp as wp

    import warpgrasp as wg
    from warpgrasp.rotations import matrix_to_r6, random_rotations

    rows = []
    for name in hands:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            hand = wg.load_hand(name, device=device)
        for B in batches:
            rng = np.random.default_rng(0)
            q = rng.uniform(hand.dof_lower, hand.dof_upper, size=(B, hand.dof))
            pose_np = np.concatenate([rng.normal(size=(B, 3)) * 0.1, matrix_to_r6(random_rotations(B, rng)), q], 1)
            pose = wp.array(pose_np.astype(np.float32), dtype=float, device=device, requires_grad=True)
            rot = wp.zeros((B, hand.link_count), dtype=wp.mat33, device=device, requires_grad=True)
            pos = wp.zeros((B, hand.link_count), dtype=wp.vec3, device=device, requires_grad=True)
            pts = wp.zeros((B, hand.surface_count), dtype=wp.vec3, device=device, requires_grad=True)
            nrm = wp.zeros((B, hand.surface_count), dtype=wp.vec3, device=device, requires_grad=True)

            def forward():
                wg.forward_kinematics(hand, pose, rot, pos)
                wg.transform_samples(hand, rot, pos, "surface", pts, nrm)

            tape = wp.Tape()
            with tape:
                forward()

            def backward():
                tape.backward(grads={pts: wp.ones_like(pts)})
                tape.zero()

            sync = wp.synchronize
            t_f = timeit(forward, repeat, sync)
            t_b = timeit(backward, repeat, sync)
            rows.append({"hand": name, "dof": hand.dof, "links": hand.link_count, "points": hand.surface_count,
                         "batch": B, "forward_ms": 1e3 * t_f, "backward_ms": 1e3 * t_b,
                         "grasps_per_s_forward": B / t_f, "grasps_per_s_fwd_bwd": B / (t_f + t_b)})
    return rows


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cpu")
    p.add_argument("--hand", default="shadow")
    p.add_argument("--batch", type=int, nargs="+", default=[4096])
    a = p.parse_args()
    rows = run(a.device, [a.hand], a.batch)
    print(markdown(rows, ["hand", "dof", "points", "batch", "forward_ms", "backward_ms", "grasps_per_s_forward",
                          "grasps_per_s_fwd_bwd"]))
    print("saved", save("fk", a.device, {"machine": machine(a.device), "rows": rows}))


if __name__ == "__main__":
    main()
