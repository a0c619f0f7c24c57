"""The `warpgrasp` command line.

Exit status: 0 ok, 2 user error (unknown hand, missing or bad file, bad option: one line on stderr, no traceback),
1 internal failure (a bug: one line; WARPGRASP_DEBUG=1 or --debug prints the traceback), 130 interrupted (Ctrl-C).
Every command has --help with examples and --json (one JSON document on stdout, nothing else there); progress bars
go to stderr, shown when stderr is a terminal (--progress / --no-progress to choose).

Subcommands that live beside their modules register themselves: each module in _PLUGINS has register(subparsers).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

__all__ = ["main", "build_parser"]

EXAMPLES = """examples:
  warpgrasp hands
  warpgrasp show-hand barrett --out barrett.glb
  warpgrasp plan --hand barrett --object can --num 64 --out grasps.npz
  warpgrasp validate --hand barrett --object can --grasps grasps.npz --report report.json
  warpgrasp show --hand barrett --object can --grasps grasps.npz --report report.json --out view.html
  warpgrasp render --hand barrett --object can --grasps grasps.npz --top 9 --out grid.png

Every command takes --help (with examples) and --json. Exit status: 0 ok, 2 user error, 1 internal error,
130 interrupted. WARPGRASP_DEBUG=1 prints tracebacks.
"""

HANDS_EXAMPLES = """examples:
  warpgrasp hands
  warpgrasp hands --json
"""

SHOW_HAND_EXAMPLES = """examples:
  warpgrasp show-hand allegro --out allegro.glb
  warpgrasp show-hand path/to/hand.urdf --out hand.obj --json
"""

PLAN_EXAMPLES = """examples:
  warpgrasp plan --hand barrett --object can --num 64 --out grasps.npz
  warpgrasp plan --hand allegro --object mug.stl --scale 0.001 --num 256 --seed 1 --device cuda --out grasps.npz
  warpgrasp plan --hand parallel_jaw --object cube --num 16 --steps 100 --out grasps.npz --json
  warpgrasp plan --hand allegro --object can --num 32 --validate --out held.npz   # valid = held in the shake test
"""


class _Parser(argparse.ArgumentParser):
    """Usage mistakes as one line (and exit status 2), pointing at --help."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def _progress(args) -> bool:
    """Show progress bars? --progress / --no-progress, else when stderr is a terminal and not --json."""
    if getattr(args, "progress", None) is not None:
        return bool(args.progress)
    return (not getattr(args, "json", False)) and sys.stderr.isatty()


def _add_progress(p):
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar on stderr (default: when stderr is a terminal and not --json)")


def _cmd_hands(args) -> int:
    import warnings

    from tqdm import tqdm

    import warpgrasp as wg

    rows = []
    names = wg.list_hands()
    with tqdm(names, desc="loading hands", unit="hand", file=sys.stderr, leave=False,
              disable=not _progress(args)) as bar:
        for name in bar:
            bar.set_postfix_str(name)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                hand = wg.load_hand(name, device="cpu")
            rows.append({"name": name, "dof": hand.dof, "links": hand.link_count, "palm": hand.spec.palm_link})
    if args.json:
        print(json.dumps(rows))
    else:
        for r in rows:
            print(f"{r['name']:<14} dof {r['dof']:>2}  links {r['links']:>2}  palm {r['palm']}")
    return 0


def _cmd_show_hand(args) -> int:
    import warpgrasp as wg
    from warpgrasp.export import hand_scene_open_closed, save_scene
    from warpgrasp.errors import OptionsError

    ext = os.path.splitext(args.out)[1].lower()
    if ext not in (".glb", ".gltf", ".obj", ".ply", ".stl"):
        raise OptionsError(f"--out {args.out}: the file type comes from the extension; use .glb, .gltf, .obj, "
                           ".ply or .stl")
    hand = wg.load_hand(args.hand, device="cpu")
    save_scene(hand_scene_open_closed(hand), args.out)
    if args.json:
        print(json.dumps({"command": "show-hand", "hand": hand.name, "dof": hand.dof, "out": args.out}))
    else:
        print(f"wrote {args.out}: {hand.name} open (left) and closed (right), {hand.dof} joints")
    return 0


def _cmd_plan(args) -> int:
    import time

    import warpgrasp as wg
    from warpgrasp.errors import OptionsError
    from warpgrasp.options import options_for_steps

    if args.num < 1:
        raise OptionsError(f"--num must be >= 1, got {args.num}")
    t0 = time.perf_counter()
    hand = wg.load_hand(args.hand, device=args.device)
    obj = wg.load_object(args.object, scale=args.scale, device=hand.device)
    opts = options_for_steps(args.steps)
    t1 = time.perf_counter()
    if args.validate:  # valid = geometric gate + held in the shake test (warpgrasp.held)
        from warpgrasp.held import plan_held
        from warpgrasp.sim import SimOptions

        sopt = SimOptions() if args.protocol is None else SimOptions(protocol=args.protocol)
        grasps = plan_held(hand, obj, args.num, seed=args.seed, options=opts, sim_options=sopt,
                           progress=_progress(args), relax_failures=not args.no_relax_failures)
    else:
        grasps = wg.plan(hand, obj, args.num, seed=args.seed, options=opts, progress=_progress(args))
    seconds = time.perf_counter() - t1
    grasps.save(args.out)
    n_valid = int(grasps.valid.sum()) if len(grasps) else 0
    summary = {"command": "plan", "hand": hand.name, "object": obj.name, "num_grasps": len(grasps),
               "num_valid": n_valid, "seconds": round(seconds, 3), "load_seconds": round(t1 - t0, 3),
               "valid_grasps_per_second": round(n_valid / max(seconds, 1e-9), 3), "device": hand.device,
               "out": args.out, "valid_rule": grasps.metadata.get("valid_rule", "geometry")}
    if args.validate:
        summary["validation"] = grasps.metadata.get("validation")
    interrupted = bool(grasps.metadata.get("interrupted"))
    if interrupted:
        summary["interrupted"] = True
    if args.json:
        print(json.dumps(summary))
    else:
        rule = " (held in the shake test)" if args.validate else ""
        print(f"{hand.name} on {obj.name}: {n_valid}/{len(grasps)} valid{rule} in {seconds:.1f} s "
              f"({summary['valid_grasps_per_second']:.2f} valid grasps/s, {hand.device}) -> {args.out}")
    if interrupted:  # Ctrl-C: plan() returned the finished chunks, saved above
        print(f"warpgrasp plan: interrupted; saved the {len(grasps)} grasps finished of {args.num} to {args.out}",
              file=sys.stderr)
        return 130
    return 0


def build_parser() -> argparse.ArgumentParser:
    raw = argparse.RawDescriptionHelpFormatter
    p = _Parser(prog="warpgrasp", description="Grasp synthesis for any robot hand (NVIDIA Warp).",
                epilog=EXAMPLES, formatter_class=raw)
    from ._version import __version__

    p.add_argument("--version", action="version", version=f"warpgrasp {__version__}")
    p.add_argument("--debug", action="store_true", help="print tracebacks of errors (also WARPGRASP_DEBUG=1)")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    h = sub.add_parser("hands", help="list the shipped hands with their DOF", epilog=HANDS_EXAMPLES,
                       description="List the shipped hands: name, independent joints, links, palm link.",
                       formatter_class=raw)
    h.add_argument("--json", action="store_true", help="print a JSON list")
    _add_progress(h)
    h.set_defaults(func=_cmd_hands)
    s = sub.add_parser("show-hand", help="write a hand at its open and closed poses as a viewable file",
                       description="Write the hand's collision geometry at its open (left) and closed (right) "
                                   "poses as a 3D file.", epilog=SHOW_HAND_EXAMPLES, formatter_class=raw)
    s.add_argument("hand", help="shipped hand name or URDF / MJCF path")
    s.add_argument("--out", required=True, help="output file (.glb, .gltf, .obj, .ply, .stl)")
    s.add_argument("--json", action="store_true", help="print a JSON summary")
    s.set_defaults(func=_cmd_show_hand)
    pl = sub.add_parser("plan", help="plan grasps with DiPGrasp", epilog=PLAN_EXAMPLES, formatter_class=raw,
                        description="Plan grasps with DiPGrasp and write them (valid first, by energy) to an .npz.")
    pl.add_argument("--hand", required=True, help="shipped hand name or URDF / MJCF path")
    pl.add_argument("--object", required=True, help="mesh file or shipped object name (box, cube, can, sphere, bottle)")
    pl.add_argument("--num", type=int, default=64, help="number of grasps (seeds) to optimise (default 64)")
    pl.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    pl.add_argument("--device", default=None, help="cpu or cuda[:N] (default: Warp's default device)")
    pl.add_argument("--scale", type=float, default=1.0, help="object scale (0.001 for millimetre files)")
    pl.add_argument("--steps", type=int, default=None, help="optimiser steps: up to 10, or a multiple of 10 (default 200 = 20 x 10)")
    pl.add_argument("--out", required=True, help="output .npz")
    pl.add_argument("--validate", action="store_true",
                    help="valid = penetration gate + held in the shake test (warpgrasp.held.plan_held) instead of "
                         "the geometric rule")
    pl.add_argument("--protocol", default=None, help="with --validate: the shake test's protocol (default "
                                                     "dexgraspbench)")
    pl.add_argument("--no-relax-failures", action="store_true",
                    help="with --validate: no second chance (failing grasps are not relaxed and tested again)")
    pl.add_argument("--json", action="store_true", help="print a JSON summary")
    _add_progress(pl)
    pl.set_defaults(func=_cmd_plan)
    _register_plugins(sub)
    return p


# Subcommands that live beside their modules: each module has register(subparsers).
_PLUGINS = ["warpgrasp.sim.cli", "warpgrasp.viz.cli", "warpgrasp.datasets.cli", "warpgrasp.gendex.cli",
            "warpgrasp.cvae.cli", "warpgrasp.scene.cli"]


def _register_plugins(sub) -> None:
    import importlib

    for name in _PLUGINS:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as e:
            if e.name is not None and name.startswith(e.name):
                continue  # that part of the package is not installed in this build
            _plugin_failed(name, e)
            continue
        except Exception as e:  # a broken plugin must not take every other command down with it
            _plugin_failed(name, e)
            continue
        module.register(sub)


def _plugin_failed(name, e) -> None:
    if os.environ.get("WARPGRASP_DEBUG", "") not in ("", "0"):
        raise e
    print(f"warpgrasp: warning: {name} failed to import ({type(e).__name__}: {_one_line(e)}); its commands are "
          "unavailable (WARPGRASP_DEBUG=1 for the traceback)", file=sys.stderr)


def _one_line(e: BaseException) -> str:
    text = " ".join(str(e).split()) or type(e).__name__
    if isinstance(e, OSError) and e.filename is not None and str(e.filename) not in text:
        text = f"{e.filename}: {text}"
    return text


def _format_warning(message, category, filename, lineno, line=None):
    return f"warpgrasp: warning: {' '.join(str(message).split())}\n"


class _NativeStderr:
    """Capture what native code (Warp's runtime) writes to file descriptor 2; `text` after the block.

    Warp prints a warning on every start on machines without a CUDA driver, and CUDA errors when a missing GPU is
    asked for; the CLI turns those into its own one-line messages instead.
    """

    def __enter__(self):
        import tempfile

        self.text = ""
        try:
            sys.stderr.flush()
            self._tmp = tempfile.TemporaryFile(mode="w+b")
            self._saved = os.dup(2)
            os.dup2(self._tmp.fileno(), 2)
        except (OSError, ValueError, AttributeError):  # no real fd 2 (embedded, pytest capture): leave it alone
            self._saved = None
        return self

    def __exit__(self, *exc):
        if self._saved is None:
            return False
        try:
            sys.stderr.flush()
        except (OSError, ValueError):
            pass
        os.dup2(self._saved, 2)
        os.close(self._saved)
        self._tmp.seek(0)
        self.text = self._tmp.read().decode("utf-8", "replace")
        self._tmp.close()
        return False


_QUIET_NATIVE = ("Could not find or load the NVIDIA CUDA driver",)


def _init_warp(debug: bool) -> None:
    import warp as wp

    wp.config.quiet = True  # keep stdout for results (and --json); Warp's kernel-load log goes away too
    wp.config.log_level = wp.LOG_WARNING
    with _NativeStderr() as cap:
        wp.init()
    for line in cap.text.splitlines():  # pass on anything but the known no-driver notice
        if line.strip() and (debug or not any(q in line for q in _QUIET_NATIVE)):
            print(line, file=sys.stderr)


def _check_device(args) -> None:
    """A bad --device is a user error (Warp raises a generic exception)."""
    device = getattr(args, "device", None)
    if device is None:
        return
    from .devices import resolve_device
    from .errors import OptionsError

    try:
        with _NativeStderr():
            resolve_device(device)
    except ValueError as e:
        raise OptionsError(f"--device {device}: unknown or unavailable Warp device (use cpu, or cuda[:N] on a "
                           "machine with an NVIDIA GPU)") from e


def main(argv=None) -> int:
    import warnings

    from warpgrasp.errors import WarpGraspError

    try:
        args = build_parser().parse_args(argv)
    except SystemExit as e:  # --help, --version (0) or a usage mistake (2), already printed
        return int(e.code or 0) if not isinstance(e.code, str) else 2
    debug = args.debug or os.environ.get("WARPGRASP_DEBUG", "") not in ("", "0")
    _init_warp(debug)
    name = f"warpgrasp {args.command}"
    old_format = warnings.formatwarning
    warnings.formatwarning = _format_warning
    try:
        _check_device(args)
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print(f"\n{name}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `warpgrasp hands | head -1`
        try:
            sys.stdout = open(os.devnull, "w")
        except OSError:
            pass
        return 0
    except (WarpGraspError, OSError) as e:
        if debug:
            import traceback

            traceback.print_exc()
        print(f"{name}: error: {_one_line(e)}", file=sys.stderr)
        return 2
    except Exception as e:  # a bug: one line, the traceback on request
        import traceback

        if debug:
            traceback.print_exc()
        where = traceback.extract_tb(e.__traceback__)[-1] if e.__traceback__ else None
        at = f" at {os.path.basename(where.filename)}:{where.lineno}" if where else ""
        print(f"{name}: internal error: {type(e).__name__}: {_one_line(e)}{at} (a bug; rerun with "
              "WARPGRASP_DEBUG=1 for the traceback and report it)", file=sys.stderr)
        return 1
    finally:
        warnings.formatwarning = old_format


if __name__ == "__main__":
    sys.exit(main())
