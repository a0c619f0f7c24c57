"""`warpgrasp generate`: GenDexGrasp. Contact maps sampled from a CVAE (warpgrasp.cvae) or read from a file, each
fitted by any hand (warpgrasp.gendex.fit_contact_map), optionally relaxed and shake-tested in simulation.

Wire it into the main command line with `register(subparsers)` (warpgrasp/cli.py keeps the list of registrars).
"""

from __future__ import annotations

import json
import os

__all__ = ["register", "cmd_generate", "load_contact_maps", "load_cvae", "sample_maps"]

EXAMPLE = """examples:
  warpgrasp generate --hand shadow --object mug.stl --num 16 --out grasps.npz        # shipped CVAE, 16 maps x 32 starts
  warpgrasp generate --hand allegro --object can --model cvae.pt --num 16 --out grasps.npz --validate
  warpgrasp generate --hand barrett --object mug.stl --contact-map maps.npy --out grasps.npz --device cuda:0 --validate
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


def load_cvae(model_path: str, obj):
    """The contact-map CVAE of warpgrasp.cvae from a checkpoint, on the torch device matching obj's Warp device
    (imported here, lazily: it needs torch, an optional dependency)."""
    from ..errors import OptionsError

    if not os.path.isfile(model_path):
        raise FileNotFoundError(f"model file '{model_path}' does not exist")
    try:
        from ..cvae import load_model
    except ImportError as e:  # torch missing: the message says what to install
        raise OptionsError(f"--model needs the contact-map CVAE: {e}; or pass --contact-map maps.npy to fit "
                           f"given maps instead") from None
    return load_model(model_path, device=obj.device if obj.device.startswith("cuda") else "cpu")


def sample_maps(model_path: str, obj, k: int, seed: int = 0, model=None):
    """k contact maps [k, N] on obj's surface samples from the CVAE in warpgrasp.cvae (model: one load_cvae
    returned, else loaded from model_path)."""
    import numpy as np

    from ..errors import OptionsError

    model = load_cvae(model_path, obj) if model is None else model
    from ..cvae import sample_contact_maps  # importable now: load_cvae found torch

    maps = np.atleast_2d(np.asarray(sample_contact_maps(model, obj, k, seed=seed), dtype=np.float64))
    if maps.shape != (k, obj.surface_count):
        raise OptionsError(f"the CVAE returned contact maps of shape {maps.shape}; expected [{k}, {obj.surface_count}]")
    return maps


def cmd_generate(args) -> int:
    import time

    import warpgrasp as wg

    from .fit import fit_check_options, fit_contact_map
    from .options import FitOptions
    from .report import STRICT_PROTOCOL, format_report, generate_report

    seconds = {}
    clock = [time.perf_counter()]

    def lap(name):
        now = time.perf_counter()
        seconds[name] = seconds.get(name, 0.0) + now - clock[0]
        clock[0] = now

    t0 = clock[0]
    hand = wg.load_hand(args.hand, device=args.device)
    obj = wg.load_object(args.object, scale=args.scale, device=hand.device)
    points = normals = None
    if args.model is None and args.contact_map is None:
        args.model = _shipped_model()
    model = load_cvae(args.model, obj) if args.model is not None else None
    lap("load")
    if model is not None:
        maps = sample_maps(args.model, obj, args.num, args.seed, model=model)
        lap("sample")
    else:
        maps, points, normals = load_contact_maps(args.contact_map, obj)
        if args.num is not None:
            maps = maps[: args.num]
        lap("load")
    field = None if args.field is None else args.field == "on"
    changes = {k: v for k, v in (("threads", args.threads), ("object_field", field),
                                 ("joint_init_scale", args.joint_init_scale)) if v is not None}
    opt = FitOptions().replace(**changes)
    grasps = fit_contact_map(hand, obj, maps, num_starts=args.starts, steps=args.steps, seed=args.seed,
                             options=opt, points=points, normals=normals, progress=args.progress)
    grasps.metadata.update({"source": args.model or args.contact_map, "hand_file": hand.description_path})
    lap("fit")
    relaxed = args.relax or (args.validate and not args.no_relax)
    if relaxed:
        from ..sim import relax

        # judged by the fit's own thresholds, so valid means the same before and after relaxing
        grasps = relax(hand, obj, grasps, check_options=fit_check_options(opt))
        lap("relax")
    report = None
    if args.validate:
        from ..sim import SimOptions, validate

        reports, paths = {}, {}
        for name in (STRICT_PROTOCOL, "gendexgrasp"):
            reports[name] = validate(hand, obj, grasps, options=SimOptions(protocol=name),
                                     progress=f"shake test ({name})" if args.progress else False)
            lap("validate_" + name)
            # the strict report keeps the name it always had; the others are named after their protocol
            paths[name] = os.path.splitext(args.out)[0] + (".validate.json" if name == STRICT_PROTOCOL
                                                           else f".validate.{name}.json")
            reports[name].save_json(paths[name])
        gate = None
        if args.usable == "shake":
            from ..held import geometric_gate, with_shake_verdict

            gate = geometric_gate(grasps, fit_check_options(opt))
        report = generate_report(grasps, reports, seconds, gate=gate)
        report["relaxed"] = relaxed
        report["reports"] = paths
        if gate is not None:
            grasps = with_shake_verdict(grasps, gate, reports[STRICT_PROTOCOL].success)
        grasps.metadata["validation"] = report
    grasps.metadata["seconds"] = {k: round(v, 3) for k, v in seconds.items()}
    grasps.save(args.out)
    n_valid = int(grasps.valid.sum()) if len(grasps) and grasps.valid is not None else 0
    S = grasps.metadata.get("num_starts", args.starts)
    summary = {"hand": hand.name, "object": obj.name, "num_maps": int(len(maps)), "num_starts": S,
               "num_grasps": len(grasps), "num_valid": n_valid,
               "valid_rule": grasps.metadata.get("valid_rule", "fit"), "relaxed": relaxed,
               "fit_seconds": round(seconds["fit"], 3), "phases": {k: round(v, 3) for k, v in seconds.items()},
               "seconds": round(time.perf_counter() - t0, 3), "device": hand.device, "out": args.out}
    if report is not None:
        summary["validation"] = {k: v for k, v in report.items() if k != "usable"}
        summary["validation"]["protocols"] = {n: {k: v for k, v in p.items() if k != "success"}
                                              for n, p in report["protocols"].items()}
        summary["sim_success_rate"] = report["protocols"][STRICT_PROTOCOL]["success_rate"]
    if args.json:
        print(json.dumps(summary))
    else:
        verdict = "usable" if grasps.metadata.get("valid_rule") == "shake" else "valid"
        print(f"{hand.name} on {obj.name}: {n_valid}/{len(grasps)} {verdict}{' after relaxing' if relaxed else ''}, "
              f"{len(maps)} contact maps x {S} starts, fitted in {seconds['fit']:.1f} s on {hand.device} -> "
              f"{args.out}")
        if report is not None:
            print(format_report(report))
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
    g.add_argument("--num", type=int, default=None,
                   help="contact maps to sample (default 16) or the first N maps of --contact-map; each map is fitted "
                        "from --starts random starts and its best start kept, so --num 16 gives 16 grasps from "
                        "16 x 32 = 512 optimisations")
    g.add_argument("--starts", type=int, default=None, help="random starts per map (default 32)")
    g.add_argument("--steps", type=int, default=None, help="Adam steps (default 300)")
    g.add_argument("--joint-init-scale", dest="joint_init_scale", type=float, default=None,
                   help="start joints at lower + S * U(0, 1) * range (FitOptions.joint_init_scale; default 1.0, the "
                        "whole range; 0.5, GenDexGrasp's code: less diverse grasps)")
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--device", default=None, help="cpu, cuda or cuda:N (default: Warp's default device); the CVAE, "
                                                  "the fit and the simulation all run there")
    g.add_argument("--threads", type=int, default=None,
                   help="CPU worker threads of the fit (default: one per core; the grasps do not depend on it)")
    g.add_argument("--field", default=None, choices=("on", "off"),
                   help="penetration from a precomputed object field instead of BVH queries (FitOptions.object_field)")
    g.add_argument("--scale", type=float, default=1.0, help="object scale (0.001 for millimetre files)")
    g.add_argument("--relax", action="store_true", help="relax the fitted joints in simulation (warpgrasp.sim.relax)")
    g.add_argument("--validate", action="store_true",
                   help="relax (unless --no-relax), then shake-test under both protocols (dexgraspbench, the strict "
                        "default, and gendexgrasp) and report success, diversity, penetration and seconds per usable "
                        "grasp; reports beside --out as .validate.json / .validate.gendexgrasp.json")
    g.add_argument("--no-relax", dest="no_relax", action="store_true",
                   help="with --validate: test the fits as they are")
    from .report import USABLE_RULES

    g.add_argument("--usable", default=USABLE_RULES[0], choices=USABLE_RULES,
                   help="with --validate, which grasps are usable (and saved as valid): 'shake' (default), within the "
                        "penetration limits and held under the strict protocol, the rule plan_held applies to planned "
                        "grasps; 'fit', valid by the fit's own contact and wrench rule as well as held")
    g.add_argument("--out", required=True, help="output .npz")
    g.add_argument("--json", action="store_true", help="print a JSON summary")
    g.add_argument("--progress", action="store_true", help="show progress bars")
    g.set_defaults(func=_cmd_generate_checked)


def _cmd_generate_checked(args) -> int:
    from ..errors import OptionsError

    if args.contact_map is None and args.num is None:
        args.num = 16  # maps sampled from the model (given or shipped)
    if args.num is not None and args.num < 1:
        raise OptionsError(f"--num must be >= 1, got {args.num}")
    if args.threads is not None and args.threads < 0:
        raise OptionsError(f"--threads must be >= 0, got {args.threads}")
    return cmd_generate(args)
