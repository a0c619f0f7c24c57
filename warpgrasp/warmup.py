"""Compile (and cache) the Warp kernels once: `python -m warpgrasp.warmup [--device cpu]`.

The first use of each kernel module costs seconds of LLVM / NVRTC compilation; the cache under
~/.cache/warp makes every later process start fast.
"""

import argparse
import time
import warnings


def warmup(device: str = "cpu") -> float:
    import numpy as np

    import warpgrasp as wg

    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        hand = wg.load_hand(wg.list_hands()[0], device=device)
        wg.load_object("cube", device=device)
        pose = np.concatenate([np.zeros(3), [1, 0, 0, 0, 1, 0], hand.open_q])[None]
        wg.hand_samples(hand, pose)
    try:
        from warpgrasp import planner

        planner.warmup(device)
    except ImportError:
        pass
    return time.perf_counter() - t0


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--device", default="cpu")
    a = p.parse_args()
    print(f"warpgrasp kernels ready on {a.device} in {warmup(a.device):.1f} s")


if __name__ == "__main__":
    main()
