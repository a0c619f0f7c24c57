"""`warpgrasp generate`: GenDexGrasp. Contact maps sampled from a CVAE (warpgrasp.cvae) or read from a file, each
fitted by any hand (warpgrasp.gendex.fit_contact_map), optionally relaxed and shake-tested in simulation.

Wire it into the main command line with `register(subparsers)` (warpgrasp/cli.py keeps the list of registrars).
"""

from __future__ import annotations

import json
import os

__all__ = ["register", "cmd_generate", "load_contact_maps", "sample_maps"]

EXAMPLE = """examples:
  warpgrasp generate --hand allegro --object can --model cvae.pt --num 16 --out grasps.npz
  warpgrasp generate --hand barrett --object mug.stl --contact-map maps.npy --out grasps.npz --relax --validate
"""


def load_contact_maps(path: str, obj):
    """(maps [K, N], points [N, 3] or None, normals [N, 3] or None) from a .npy ([K, N] or [N]) or a .npz with
    `contact_map` (and optionally `points`, `normals`; default: the object's surface samples)."""
    import numpy as np

    from ..errors import OptionsError

    if not os.path.isfile(path):
        raise FileNotFoundError(f"contact map file '{path}' does not exist")
    try:
        data = np.load(path, allow_pickle=False)
    except Exception as e:
        raise OptionsError(f"cannot read contact map file '{path}': {e}") from None
    points = normals = None
    if isinstance(data, np.ndarray):
        maps = data
    else:
        if "contact_map" not in data:
            raise OptionsError(f"'{path}' has no 'contact_map' array (found {sorted(data.files)})")
        maps = data["contact_map"]
        if "points" in data:
            points = data["points"]
            if "normals" not in data:
                raise OptionsError(f"'{path}' has 'points' but no 'normals'; the contact map needs both")
            normals = data["normals"]
    maps = np.atleast_2d(np.asarray(maps, dtype=np.float64))
    n = obj.surface_count if points is None else len(points)
    if maps.ndim != 2 or maps.shape[1] != n:
        raise OptionsError(f"contact maps in '{path}' have shape {maps.shape}; expected [K, {n}] (one value per "
                           f"{'object surface sample' if points is None else 'point'})")
    return maps, points, normals


def sample_maps(model_path: str, obj, k: int, seed: int = 0):
    """k contact maps [k, N] on obj's surface samples from the CVAE in warpgrasp.cvae (imported here, lazily:
    it needs torch, an optional dependency)."""
    import numpy as np

    from ..errors import OptionsError

    if not os.path.isfile(model_path):
        raise FileNotFoundError(f"model file '{model_path}' does not exist")
    try:
        from ..cvae import load_model, sample_contact_maps
    except ImportError as e:  # torch missing: the message says what to install
        raise OptionsError(f"--model needs the contact-map CVAE: {e}; or pass --contact-map maps.npy to fit "
                           f"given maps instead") from None
    torch_device = "cuda" if obj.device.startswith("cuda") else "cpu"
    model = load_model(model_path, device=torch_device)
    maps = np.atleast_2d(np.asarray(sample_contact_maps(model, obj, k, seed=seed), dtype=np.float64))
    if maps.shape != (k, obj.surface_count):
        raise OptionsError(f"the CVAE returned contact maps of shape {maps.shape}; expected [{k}, {obj.surface_count}]")
    return maps


def cmd_generate(args) -> int:
    import time

    import warpgrasp as wg

    from .fit import fit_contact_map
    from .options import FitOptions

    t0 = time.perf_counter()
    hand = wg.load_hand(args.hand, device=args.device)
    obj = wg.load_object(args.object, scale=args.scale, device=hand.device)
    points = normals = None
    if args.model is None and args.contact_map is None:
        args.model = _shipped_model()
    if args.model is not None:
        maps = sample_maps(args.model, obj, args.num, args.seed)
    else:
        maps, points, normals = load_contact_maps(args.contact_map, obj)
        if args.num is not None:
            maps = maps[: args.num]
    opt = FitOptions()
    t1 = time.perf_counter()
    grasps = fit_contact_map(hand, obj, maps, num_starts=args.starts, steps=args.steps, seed=args.seed,
                             options=opt, points=points, normals=normals, progress=args.progress)
    grasps.metadata.update({"source": args.model or args.contact_map, "hand_file": hand.description_path})
    fit_seconds = time.perf_counter() - t1
    report = None
    if args.relax:
        from ..sim import relax

        grasps = relax(hand, obj, grasps)
    if args.validate:
        from ..sim import validate

        report = validate(hand, obj, grasps, progress=args.progress)
        report_path = os.path.splitext(args.out)[0] + ".validate.json"
        report.save_json(report_path)
        grasps.metadata["validation"] = {"report": report_path, "success_rate": report.success_rate}
    grasps.save(args.out)
    n_valid = int(grasps.valid.sum()) if len(grasps) and grasps.valid is not None else 0
    summary = {"hand": hand.name, "object": obj.name, "num_maps": int(len(maps)), "num_grasps": len(grasps),
               "num_valid": n_valid, "fit_seconds": round(fit_seconds, 3),
               "seconds": round(time.perf_counter() - t0, 3), "device": hand.device, "out": args.out}
    if report is not None:
        summary["sim_success_rate"] = report.success_rate
    if args.json:
        print(json.dumps(summary))
    else:
        extra = f", sim success {report.success_rate:.0%}" if report is not None else ""
        print(f"{hand.name} on {obj.name}: {n_valid}/{len(grasps)} valid fits of {len(maps)} contact maps in "
              f"{fit_seconds:.1f} s{extra} -> {args.out}")
    return 0


def _shipped_model() -> str:
    """The CVAE checkpoint that ships with the package (trained by tools/train_shipped_cvae.py)."""
    import os

    path = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "cvae", "weights",
                        "contact_cvae.pt")
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no shipped contact-map model at {path}; pass --model or --contact-map")
    return path


def register(subparsers) -> None:
    """Add the `generate` subcommand to an argparse subparsers object."""
    import argparse

    g = subparsers.add_parser("generate", help="GenDexGrasp: sample contact maps (CVAE) or read them, fit a hand",
                              epilog=EXAMPLE, formatter_class=argparse.RawDescriptionHelpFormatter)
    g.add_argument("--hand", required=True, help="shipped hand name or URDF / MJCF path")
    g.add_argument("--object", required=True, help="shipped object name (box, cube, can, sphere, bottle) or mesh path")
    src = g.add_mutually_exclusive_group()
    src.add_argument("--model", default=None, help="contact-map CVAE checkpoint (.pt) for warpgrasp.cvae "
                                                   "(default: the shipped model, warpgrasp/cvae/weights)")
    src.add_argument("--contact-map", dest="contact_map", default=None,
                     help="target maps instead of a model: .npy [K, N] / [N] on the object's surface samples, or "
                          ".npz with contact_map (+ points, normals)")
    g.add_argument("--num", type=int, default=None, help="contact maps to sample (with --model, default 16) or the "
                                                         "first N maps of --contact-map")
    g.add_argument("--starts", type=int, default=None, help="random starts per map (default 32)")
    g.add_argument("--steps", type=int, default=None, help="Adam steps (default 300)")
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--device", default=None, help="cpu or cuda (default: Warp's default device)")
    g.add_argument("--scale", type=float, default=1.0, help="object scale (0.001 for millimetre files)")
    g.add_argument("--relax", action="store_true", help="relax the fitted joints in simulation (warpgrasp.sim.relax)")
    g.add_argument("--validate", action="store_true",
                   help="shake-test the grasps (warpgrasp.sim.validate); report beside --out as .validate.json")
    g.add_argument("--out", required=True, help="output .npz")
    g.add_argument("--json", action="store_true", help="print a JSON summary")
    g.add_argument("--progress", action="store_true", help="show progress bars")
    g.set_defaults(func=_cmd_generate_checked)


def _cmd_generate_checked(args) -> int:
    from ..errors import OptionsError

    if args.model is not None and args.num is None:
        args.num = 16
    if args.num is not None and args.num < 1:
        raise OptionsError(f"--num must be >= 1, got {args.num}")
    return cmd_generate(args)
