"""`warpgrasp show` (HTML viewer, optionally served live) and `warpgrasp render` (PNG grid).

Wired into the main command line by `register(subparsers)` (warpgrasp/cli.py keeps the list of registrars).
"""

from __future__ import annotations

import argparse
import json
import sys

__all__ = ["register", "cmd_show", "cmd_render"]

SHOW_EXAMPLES = """examples:
  warpgrasp show --hand allegro --object can --grasps grasps.npz --top 16 --out view.html
  warpgrasp show --hand allegro --object can --grasps grasps.npz --report report.json --contact-map map.npy --out view.html
  warpgrasp show --hand allegro --object can --grasps grasps.npz --serve --port 8080

The page is one self-contained file (no network): drag to orbit, right-drag to pan, wheel to zoom, left / right
arrows to step through the grasps, a to overlay all, c to toggle the contact map, r to reset the view.
--serve rebuilds the page when the grasp / report / contact-map files change; the open page reloads itself.
"""

RENDER_EXAMPLES = """examples:
  warpgrasp render --hand allegro --object can --grasps grasps.npz --top 9 --out grid.png
  warpgrasp render --hand barrett --object can --grasps grasps.npz --top 4 --size 384 --camera side --out grid.png

One tile per grasp (valid first, then by energy), captioned '#index  E energy  valid|invalid'; object grey, hand
blue. Headless: a numpy rasteriser, no display or GPU needed.
"""


def _progress(args) -> bool:
    if getattr(args, "progress", None) is not None:
        return bool(args.progress)
    return (not getattr(args, "json", False)) and sys.stderr.isatty()


def _load(args):
    import os

    import warpgrasp as wg
    from warpgrasp.errors import GraspFileError
    from warpgrasp.grasps import Grasps

    for flag, path in (("--grasps", args.grasps), ("--report", getattr(args, "report", None)),
                       ("--contact-map", args.contact_map)):
        if path is not None and not os.path.isfile(path):  # fail before seconds of loading
            what = "grasp file" if flag == "--grasps" else f"{flag} file"
            raise GraspFileError(f"{what} not found: {path}")
    hand = wg.load_hand(args.hand, device="cpu")
    # the pictures need the mesh only; contact maps need the planner's surface samples (the default count)
    samples = {} if args.contact_map is not None else {"num_samples": 256}
    obj = wg.load_object(args.object, scale=args.scale, device="cpu", **samples)
    grasps = Grasps.load(args.grasps, hand=hand)
    return hand, obj, grasps


def cmd_show(args) -> int:
    from warpgrasp.errors import OptionsError

    from .html import write_html
    from .live import serve

    if not args.serve and not args.out:
        raise OptionsError("give --out view.html, or --serve for the live viewer")
    hand, obj, grasps = _load(args)
    summary = {"command": "show", "hand": hand.name, "object": obj.name, "grasps_in_file": len(grasps)}
    if args.out:
        summary.update(write_html(hand, obj, grasps, args.out, top=args.top, report=args.report,
                                  contact_map=args.contact_map))
        if not args.json:
            print(f"wrote {args.out}: {summary['grasps']} of {len(grasps)} grasps of {hand.name} on {obj.name} "
                  f"({summary['bytes'] / 1e6:.2f} MB, self-contained; open it in a browser)")
    if not args.serve:
        if args.json:
            print(json.dumps(summary))
        return 0
    server = serve(hand, obj, args.grasps, top=args.top, report=args.report, contact_map=args.contact_map,
                   port=args.port)
    summary["url"] = server.url
    if args.json:
        print(json.dumps(summary), flush=True)
    else:
        print(f"serving {hand.name} on {obj.name} at {server.url} (reloads when {args.grasps} changes; "
              "Ctrl-C stops)", flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        print("stopped", file=sys.stderr)
    return 0


def cmd_render(args) -> int:
    from .render import render_grid

    hand, obj, grasps = _load(args)
    info = render_grid(hand, obj, grasps, args.out, top=args.top, size=args.size, camera=args.camera,
                       contact_map=args.contact_map, columns=args.columns, progress=_progress(args))
    if args.json:
        print(json.dumps({"command": "render", "hand": hand.name, "object": obj.name, **info}))
    else:
        print(f"wrote {args.out}: {info['tiles']} grasps of {hand.name} on {obj.name}, "
              f"{info['width']}x{info['height']} px")
    return 0


def _common(p, json_help):
    p.add_argument("--hand", required=True, help="shipped hand name or URDF / MJCF path")
    p.add_argument("--object", required=True, help="mesh file or shipped object name (box, cube, can, sphere, bottle)")
    p.add_argument("--scale", type=float, default=1.0, help="object scale, as given to `plan` (default 1)")
    p.add_argument("--grasps", required=True, help="grasp file (.npz) written by `warpgrasp plan`")
    p.add_argument("--top", type=int, default=None, help="show the K best grasps (valid first, then by energy; "
                                                         "default all)")
    p.add_argument("--contact-map", default=None, dest="contact_map",
                   help="contact values in [0, 1] per object surface sample (.npy, shape [N], [B, N] or [K, N])")
    p.add_argument("--json", action="store_true", help=json_help)


def register(subparsers) -> None:
    """Add the `show` and `render` subcommands to an argparse subparsers object."""
    raw = argparse.RawDescriptionHelpFormatter
    s = subparsers.add_parser("show", help="write a self-contained HTML viewer of grasps (or serve it live)",
                              description="Write a self-contained HTML page (WebGL, canvas 2D fallback) showing "
                                          "the object and the best grasps, with their energies and checks.",
                              epilog=SHOW_EXAMPLES, formatter_class=raw)
    _common(s, "print a JSON summary (with --serve: one line with the URL, then serve)")
    s.add_argument("--report", default=None, help="validation report JSON from `warpgrasp validate` (success, drift)")
    s.add_argument("--out", default=None, help="output .html (required unless --serve)")
    s.add_argument("--serve", action="store_true", help="serve the viewer on http://127.0.0.1:PORT/ and reload it "
                                                        "when the files change (Ctrl-C stops)")
    s.add_argument("--port", type=int, default=8080, help="port for --serve (default 8080, 0 = any free port)")
    s.set_defaults(func=cmd_show)
    r = subparsers.add_parser("render", help="write a PNG grid of the best grasps (headless)",
                              description="Render the best grasps to a PNG grid from a fixed camera, headless "
                                          "(numpy z-buffer rasteriser, flat Lambert shading).",
                              epilog=RENDER_EXAMPLES, formatter_class=raw)
    _common(r, "print a JSON summary")
    r.add_argument("--out", required=True, help="output .png")
    r.add_argument("--size", type=int, default=256, help="tile size in pixels (default 256)")
    r.add_argument("--columns", type=int, default=None, help="tiles per row (default: a square-ish grid)")
    r.add_argument("--camera", default="fixed", choices=["fixed", "side"],
                   help="fixed: one view for every tile (default); side: per tile, from beside the hand")
    r.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar on stderr (default: when stderr is a terminal and not --json)")
    r.set_defaults(func=cmd_render)
