"""Repeated validate() calls on one cached scene must give the same verdicts: the check that found the replayed
CUDA graphs writing into freed drift arrays (commit 375fc69). Three mujoco_warp calls and one MuJoCo C call on the
same grasps, per-grasp verdict, worst drift and rotation, and the agreement of each call with C.

    python bench/validate_repeat.py --grasps bench/results/validate-repeat-allegro-meat-grasps.npz --num 21

The committed grasps are 21 planned-valid Allegro grasps on the YCB potted meat can (of 32 planned). Logs of the
H100 run before and after the fix: bench/results/validate-repeat-{before,after}-fix-cuda0-2026-12-16.log.
"""

import argparse
import os
import time
import warnings

import numpy as np

from common import object_path


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--grasps", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "results",
                                                  "validate-repeat-allegro-meat-grasps.npz"))
    p.add_argument("--hand", default="allegro")
    p.add_argument("--object", default="010_potted_meat_can")
    p.add_argument("--num", type=int, default=21)
    p.add_argument("--device", default="cuda:0")
    a = p.parse_args()
    warnings.simplefilter("ignore")
    import warpgrasp as wg
    from warpgrasp.sim import SimOptions, validate

    hand = wg.load_hand(a.hand, device=a.device)
    obj = wg.load_object(object_path(a.object), device=a.device)
    g = wg.Grasps.load(a.grasps, hand=hand).valid_only()
    g = g.subset(np.arange(min(a.num, len(g.pose))))
    opt = SimOptions()
    t = time.time()
    c = validate(hand, obj, g, device="cpu", options=opt)
    print(f"{opt.protocol} C: {time.time() - t:.1f}s success {int(c.success.sum())}/{len(g.pose)}")
    for call in (1, 2, 3):
        t = time.time()
        w = validate(hand, obj, g, device=a.device, options=opt.replace(backend="mujoco_warp"))
        agree = float(np.mean(w.success == c.success))
        print(f"{opt.protocol} warp call {call}: {time.time() - t:.1f}s success {int(w.success.sum())}/{len(g.pose)}, "
              f"agree with C {agree:.0%}")


if __name__ == "__main__":
    main()
