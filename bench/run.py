"""Every benchmark in one run: planner, validator, contact maps, FK, energies (Warp vs the torch reference), BVH
queries, and scaling vs batch size, object mesh size and hand DOF (with log-log slopes).

    python bench/run.py --device cpu --suite quick        # minutes on a laptop CPU
    python bench/run.py --device cuda --suite full        # GPU scale: batches up to 65536, meshes up to 327k faces

Prints one markdown table per section and writes bench/results/<device>-<date>.json (machine: CPU model or GPU
card, versions, the suite's settings, every row). --only picks sections (plan validate contact_map fk energy
queries scaling).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import sys
import time
import warnings

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from common import machine, markdown, object_path, timeit  # noqa: E402

SECTIONS = ("plan", "validate", "contact_map", "fk", "energy", "queries", "scaling")
YCB_CAN = "005_tomato_soup_can"

SUITES = {
    "quick": dict(
        plan=dict(hand="barrett", object=YCB_CAN, batches=[64]),
        validate=dict(hands=["parallel_jaw"], object="can", sizes=[8, 32]),
        contact_map=dict(hands=["barrett", "shadow"], batches=[64, 256]),
        fk=dict(hands=["barrett", "shadow"], batches=[256, 4096]),
        energy=dict(hands=["barrett", "shadow"], batches=[64, 256], repeat=2, torch_repeat=1),
        queries=dict(subdivisions=[3, 5], count=1 << 16),
        scaling=dict(batch_hand="barrett", batches=[1, 4, 16, 64, 256], subdivisions=[3, 4, 5], mesh_batch=64,
                     dof_batch=64, repeat=2, torch_repeat=1),
    ),
    "full": dict(
        plan=dict(hand="barrett", object=YCB_CAN, batches=[1024, 8192, 32768], hands_extra=["shadow"]),
        validate=dict(hands=["parallel_jaw", "barrett"], object="can", sizes=[256, 2048]),
        contact_map=dict(hands=["barrett", "shadow"], batches=[1024, 8192, 32768]),
        fk=dict(hands=["barrett", "shadow"], batches=[4096, 65536]),
        energy=dict(hands=["barrett", "shadow"], batches=[1024, 8192, 65536], repeat=3, torch_repeat=3),
        queries=dict(subdivisions=[3, 5, 6, 7], count=1 << 20),
        scaling=dict(batch_hand="barrett", batches=[1, 16, 256, 1024, 4096, 16384, 65536], subdivisions=[3, 4, 5, 6, 7],
                     mesh_batch=4096, dof_batch=8192, repeat=3, torch_repeat=2),
    ),
}


def _quiet():
    warnings.simplefilter("ignore")
    import warp as wp

    wp.config.quiet = True


def _load(hand_name, obj, device):
    import warpgrasp as wg

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        hand = wg.load_hand(hand_name, device=device)
        o = obj if not isinstance(obj, str) else wg.load_object(object_path(obj), device=device)
    return hand, o


# ------------------------------------------------------------------------------------------------ sections


def section_plan(device, cfg):
    import plan

    rows, prof = plan.run(device, cfg["hand"], cfg["object"], cfg["batches"])
    for extra in cfg.get("hands_extra", []):
        rows += plan.run(device, extra, cfg["object"], cfg["batches"])[0]
    return {"rows": rows, "profile": prof,
            "tables": [markdown(rows, ["hand", "object", "faces", "batch", "seconds", "grasps_per_s", "valid_per_s",
                                       "valid_fraction", "max_pen_valid_mm", "memory_per_pose_kb"]),
                       markdown(prof[:10], ["kernel", "seconds", "share"])]}


def section_validate(device, cfg):
    import validate as vb

    from warpgrasp.sim import SimOptions, validate

    rows = []
    for name in cfg["hands"]:
        hand, obj = _load(name, cfg["object"], device)
        pose = vb.grasps_for(hand, obj, max(cfg["sizes"]))
        opt = SimOptions()
        validate(hand, obj, pose[: min(6, len(pose))], device=device, options=opt)  # build + compile, untimed
        for n in cfg["sizes"]:
            t = time.perf_counter()
            r = validate(hand, obj, pose[:n], device=device, options=opt)
            sec = time.perf_counter() - t
            rows.append({"hand": name, "object": obj.name, "backend": r.backend, "batch": n, "seconds": sec,
                         "grasps_per_s": n / sec, "success_rate": r.success_rate})
    return {"rows": rows, "tables": [markdown(rows, ["hand", "object", "backend", "batch", "seconds", "grasps_per_s",
                                                     "success_rate"])]}


def section_contact_map(device, cfg):
    import warp as wp

    from energy import seed_batch
    from warpgrasp.contact_maps import contact_map

    rows = []
    obj = None
    for name in cfg["hands"]:
        hand, obj = _load(name, obj or YCB_CAN, device)
        for B in cfg["batches"]:
            pose = seed_batch(hand, obj, B)
            t = timeit(lambda: contact_map(hand, obj, pose), 3, wp.synchronize)
            rows.append({"hand": name, "points": hand.surface_count, "object_points": obj.surface_count, "batch": B,
                         "ms": 1e3 * t, "maps_per_s": B / t})
    return {"rows": rows, "tables": [markdown(rows, ["hand", "points", "object_points", "batch", "ms", "maps_per_s"])]}


def section_fk(device, cfg):
    import fk

    rows = fk.run(device, cfg["hands"], cfg["batches"])
    return {"rows": rows, "tables": [markdown(rows, ["hand", "dof", "points", "batch", "forward_ms", "backward_ms",
                                                     "grasps_per_s_forward", "grasps_per_s_fwd_bwd"])]}


def section_energy(device, cfg):
    import energy

    rows = energy.run(device, cfg["hands"], cfg["batches"], repeat=cfg["repeat"], torch_repeat=cfg["torch_repeat"])
    return {"rows": rows, "tables": [markdown(rows, energy.COLUMNS)]}


def section_queries(device, cfg):
    import queries

    rows = queries.run(device, tuple(cfg["subdivisions"]), cfg["count"])
    return {"rows": rows, "tables": [markdown(rows, ["triangles", "queries", "seconds", "queries_per_s"])]}


def slopes(x, y):
    """Local log-log slopes between consecutive points (d log y / d log x) and the least-squares slope; points
    are sorted by x and repeated x values (two hands of one DOF) averaged in log space."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    ok = (x > 0) & (y > 0)
    x, y = np.log(x[ok]), np.log(y[ok])
    ux = np.unique(x)
    y = np.array([y[x == u].mean() for u in ux])
    x = ux
    local = list(np.diff(y) / np.diff(x)) if len(x) > 1 else []
    fit = float(np.polyfit(x, y, 1)[0]) if len(x) > 1 else float("nan")
    return [float(s) for s in local], fit


SUPERLINEAR = 1.15  # local slope above this = faster than linear (timing noise on shared CPUs is ~0.1)


def _slope_rows(label, xs, series):
    """One row per series: overall and local slopes, and where it grows faster than linear."""
    out = []
    ux = sorted(set(xs))
    for name, ys in series.items():
        local, fit = slopes(xs, ys)
        fast = [f"{ux[i]}->{ux[i + 1]}" for i, s in enumerate(local) if s > SUPERLINEAR]
        out.append({"vs": label, "series": name, "fit_slope": fit,
                    "local_slopes": " ".join(f"{s:.2f}" for s in local),
                    "superlinear_at": ", ".join(fast) if fast else "none"})
    return out


def section_scaling(device, cfg):
    import trimesh

    import energy
    import warpgrasp as wg
    from warpgrasp.options import PlanOptions

    opt = PlanOptions()
    try:
        import torch  # noqa: F401

        has_torch = True
    except ImportError:
        has_torch = False
    # vs batch size: the energy + gradient step of one hand on the can, Warp and torch
    hand, can = _load(cfg["batch_hand"], YCB_CAN, device)
    by_batch = []
    for B in cfg["batches"]:
        pose = energy.seed_batch(hand, can, B)
        t_w, _, mem_w, _ = energy.time_warp(hand, can, pose, opt, cfg["repeat"], norematch=False)
        row = {"batch": B, "warp_ms": 1e3 * t_w, "warp_us_per_pose": 1e6 * t_w / B, "warp_kb_per_pose": mem_w / 1024}
        if has_torch:
            t_t, mem_t, _ = energy.time_torch(hand, can, pose, opt, cfg["torch_repeat"])
            if t_t is not None:
                row.update(torch_ms=1e3 * t_t, torch_us_per_pose=1e6 * t_t / B, torch_kb_per_pose=mem_t / 1024,
                           torch_over_warp=t_t / t_w)
            else:
                row.update(torch_ms="OOM")
        by_batch.append(row)
    # vs mesh size: the Warp step on the FULL mesh (no search decimation); torch's cost does not depend on it
    by_mesh = []
    for sub in cfg["subdivisions"]:
        mesh = trimesh.creation.icosphere(subdivisions=sub, radius=0.04)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            obj = wg.load_object(mesh, device=device, name=f"icosphere{sub}")
        pose = energy.seed_batch(hand, obj, cfg["mesh_batch"])
        t_w, _, mem_w, _ = energy.time_warp(hand, obj, pose, opt, cfg["repeat"], search=False, norematch=False)
        by_mesh.append({"triangles": len(obj.faces), "batch": cfg["mesh_batch"], "warp_ms": 1e3 * t_w,
                        "warp_us_per_pose": 1e6 * t_w / cfg["mesh_batch"]})
    # vs hand DOF: every shipped hand at one batch size
    by_dof = []
    for h in sorted((_load(n, can, device)[0] for n in wg.list_hands()), key=lambda hm: hm.dof):
        name = h.name
        pose = energy.seed_batch(h, can, cfg["dof_batch"])
        t_w, _, mem_w, _ = energy.time_warp(h, can, pose, opt, cfg["repeat"], norematch=False)
        row = {"hand": name, "dof": h.dof, "links": h.link_count, "samples": h.surface_count + h.collision_count,
               "batch": cfg["dof_batch"], "warp_ms": 1e3 * t_w, "warp_kb_per_pose": mem_w / 1024}
        if has_torch:
            t_t, mem_t, _ = energy.time_torch(h, can, pose, opt, cfg["torch_repeat"])
            if t_t is not None:
                row.update(torch_ms=1e3 * t_t, torch_kb_per_pose=mem_t / 1024, torch_over_warp=t_t / t_w)
        by_dof.append(row)

    def series(rows, x, keys):
        good = [r for r in rows if all(isinstance(r.get(k), float) for k in keys)]
        return [r[x] for r in good], {k: [r[k] for r in good] for k in keys}

    slope_rows = []
    keys_b = ["warp_ms"] + (["torch_ms"] if has_torch else [])
    xs, ys = series(by_batch, "batch", keys_b)
    slope_rows += _slope_rows("batch", xs, ys)
    xs, ys = series(by_mesh, "triangles", ["warp_ms"])
    slope_rows += _slope_rows("triangles", xs, ys)
    dof_rows = [r for r in by_dof if r["dof"] > 0]
    xs, ys = series(dof_rows, "dof", keys_b)
    slope_rows += _slope_rows("dof", xs, ys)
    xs, ys = series(dof_rows, "samples", keys_b)
    slope_rows += _slope_rows("hand samples", xs, ys)
    return {"by_batch": by_batch, "by_mesh": by_mesh, "by_dof": by_dof, "slopes": slope_rows,
            "tables": [markdown(by_batch, ["batch", "warp_ms", "warp_us_per_pose", "warp_kb_per_pose", "torch_ms",
                                           "torch_us_per_pose", "torch_kb_per_pose", "torch_over_warp"]),
                       markdown(by_mesh, ["triangles", "batch", "warp_ms", "warp_us_per_pose"]),
                       markdown(by_dof, ["hand", "dof", "links", "samples", "batch", "warp_ms", "torch_ms",
                                         "torch_over_warp", "warp_kb_per_pose", "torch_kb_per_pose"]),
                       markdown(slope_rows, ["vs", "series", "fit_slope", "local_slopes", "superlinear_at"])]}


RUNNERS = {"plan": section_plan, "validate": section_validate, "contact_map": section_contact_map,
           "fk": section_fk, "energy": section_energy, "queries": section_queries, "scaling": section_scaling}


def versions() -> dict:
    out = {"numpy": np.__version__, "platform": platform.platform()}
    for mod in ("torch", "trimesh", "mujoco", "mujoco_warp"):
        try:
            out[mod] = __import__(mod).__version__
        except Exception:
            pass
    try:
        import torch

        out["torch_threads"] = torch.get_num_threads()
        if torch.cuda.is_available():
            out["torch_cuda"] = torch.version.cuda
    except Exception:
        pass
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cpu", help="cpu, cuda or cuda:N")
    p.add_argument("--suite", choices=sorted(SUITES), default="quick")
    p.add_argument("--only", nargs="+", choices=SECTIONS, default=None)
    p.add_argument("--out", default=None, help="JSON path (default bench/results/<device>-<date>.json)")
    a = p.parse_args(argv)
    _quiet()
    device = "cuda:0" if a.device == "cuda" else a.device
    suite = SUITES[a.suite]
    doc = {"benchmark": "run", "suite": a.suite, "time": time.strftime("%Y-%m-%dT%H:%M:%S"),
           "machine": machine(device), "versions": versions(), "settings": suite, "sections": {}, "errors": {}}
    t_all = time.perf_counter()
    for name in a.only or SECTIONS:
        t = time.perf_counter()
        print(f"\n## {name}\n", flush=True)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = RUNNERS[name](device, suite[name])
        except Exception as e:  # one broken section must not lose the others
            import traceback

            traceback.print_exc()
            doc["errors"][name] = f"{type(e).__name__}: {e}"
            continue
        res["seconds"] = time.perf_counter() - t
        for table in res.pop("tables"):
            print(table, flush=True)
        print(f"({res['seconds']:.0f} s)", flush=True)
        doc["sections"][name] = res
    doc["seconds"] = time.perf_counter() - t_all
    from warpgrasp.io import atomic_write, json_default

    out = a.out or os.path.join(HERE, "results", f"{device.replace(':', '')}-{datetime.date.today().isoformat()}.json")

    def write(tmp):
        with open(tmp, "w") as f:
            json.dump(doc, f, indent=1, default=json_default)

    atomic_write(out, write)
    print(f"\nwrote {out} ({doc['seconds']:.0f} s)")
    return 1 if doc["errors"] else 0


if __name__ == "__main__":
    sys.exit(main())
