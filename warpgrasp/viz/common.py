"""What the HTML viewer and the PNG renderer share: grasp selection, hand link meshes and frames, report and
contact-map inputs (checked, with one-line errors)."""

from __future__ import annotations

import json
import math
import os

import numpy as np

from ..errors import WarpGraspError

__all__ = ["VizInputError", "select_grasps", "hand_link_meshes", "grasp_link_frames", "read_report",
           "read_contact_map", "contact_colors", "HAND_RGB", "OBJECT_RGB", "BACKGROUND_RGB"]

HAND_RGB = (90, 140, 220)  # export.hand_mesh's blue
OBJECT_RGB = (176, 176, 176)  # grey
BACKGROUND_RGB = (255, 255, 255)

# contact-map ramp: 0 = object grey, 0.5 = orange, 1 = red
_RAMP = np.array([[176, 176, 176], [245, 150, 40], [215, 25, 28]], dtype=np.float64) / 255.0


class VizInputError(WarpGraspError):
    """A viewer input (report JSON, contact map, --top) cannot be used."""


def select_grasps(grasps, top=None) -> np.ndarray:
    """Indices (into the file's order) of the `top` best grasps: valid first, then by ascending energy."""
    n = len(grasps)
    if top is not None:
        top = int(top)
        if top < 1:
            raise VizInputError(f"--top must be >= 1, got {top}")
    energy = np.zeros(n) if grasps.energy is None else np.nan_to_num(np.asarray(grasps.energy, np.float64), nan=1e29)
    invalid = np.zeros(n) if grasps.valid is None else (~np.asarray(grasps.valid, bool)).astype(np.float64)
    order = np.lexsort((np.arange(n), energy, invalid))
    return order if top is None else order[:top]


def hand_link_meshes(hand) -> list:
    """[(link index, vertices [V, 3] float64 in the link frame, faces [F, 3] int)] one entry per link with geometry."""
    from ..hand_geometry import shape_mesh

    by_link: dict = {}
    for s in hand.description.shapes:
        v, f = shape_mesh(s)
        by_link.setdefault(int(s.link), []).append((np.asarray(v, np.float64), np.asarray(f, np.int64)))
    out = []
    for link in sorted(by_link):
        vs, fs, base = [], [], 0
        for v, f in by_link[link]:
            vs.append(v)
            fs.append(f + base)
            base += len(v)
        out.append((link, np.concatenate(vs), np.concatenate(fs)))
    return out


def grasp_link_frames(hand, pose_row) -> tuple:
    """(R [L, 3, 3], t [L, 3]) of every link in the object frame at one grasp vector (numpy reference FK)."""
    from ..hand_geometry import link_fk_numpy
    from ..rotations import r6_to_matrix

    pose_row = np.asarray(pose_row, np.float64)
    return link_fk_numpy(hand.description, hand.dof_names, pose_row[9:], r6_to_matrix(pose_row[3:9]), pose_row[:3])


def _finite(x):
    try:
        x = float(x)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def read_report(report, num_grasps: int):
    """(summary dict, per-grasp list of dicts or None) from a ValidationReport, its to_dict(), or a JSON path."""
    if report is None:
        return None, None
    if isinstance(report, (str, os.PathLike)):
        path = os.fspath(report)
        if not os.path.isfile(path):
            raise VizInputError(f"validation report not found: {path}")
        try:
            with open(path) as f:
                report = json.load(f)
        except (OSError, ValueError) as e:
            raise VizInputError(f"{path}: not a JSON validation report ({e})") from e
        where = path
    else:
        where = "report"
    if hasattr(report, "to_dict"):
        report = report.to_dict()
    if not isinstance(report, dict):
        raise VizInputError(f"{where}: a validation report must be a JSON object, got {type(report).__name__}")
    per = report.get("grasps")
    summary = {k: report.get(k) for k in ("success_rate", "num_grasps", "num_success", "mean_penetration_mm",
                                          "max_penetration_mm", "diversity_rad", "backend", "object_collision")
               if k in report}
    if per is None:
        return summary, None
    if not isinstance(per, list) or len(per) != num_grasps:
        got = len(per) if isinstance(per, list) else type(per).__name__
        raise VizInputError(f"{where}: the report has {got} grasps, the grasp file {num_grasps}; "
                            "pass the report `warpgrasp validate` wrote for this grasp file")
    rows = []
    for g in per:
        g = g if isinstance(g, dict) else {}
        drift = [d for d in (_finite(v) for v in g.get("drift") or []) if d is not None]
        rot = [d for d in (_finite(v) for v in g.get("rotation") or []) if d is not None]
        settle = _finite(g.get("settle_drift"))
        rows.append({"success": bool(g.get("success", False)),
                     "max_drift_mm": None if not drift else round(1000.0 * max(drift), 3),
                     "max_rotation_deg": None if not rot else round(math.degrees(max(rot)), 3),
                     "settle_drift_mm": None if settle is None else round(1000.0 * settle, 3)})
    return summary, rows


def read_contact_map(contact_map, obj, num_grasps: int, selected: np.ndarray):
    """Contact values [K, N] for the K selected grasps (or None), from an array or an .npy path.

    Accepted shapes: [N] (one map for every grasp), [B, N] (one per grasp of the file) or [K, N] (one per selected
    grasp, in display order); N = obj.surface_count, values in [0, 1].
    """
    if contact_map is None:
        return None
    where = "contact map"
    if isinstance(contact_map, (str, os.PathLike)):
        where = os.fspath(contact_map)
        if not os.path.isfile(where):
            raise VizInputError(f"contact map not found: {where}")
        try:
            contact_map = np.load(where, allow_pickle=False)
        except Exception as e:
            raise VizInputError(f"{where}: not an .npy array ({e})") from e
        if not isinstance(contact_map, np.ndarray):  # an .npz archive
            contact_map.close()
            raise VizInputError(f"{where}: an .npz archive, not an .npy array; save the map with numpy.save")
    m = np.asarray(contact_map)
    if m.dtype.kind not in "fiub":
        raise VizInputError(f"{where}: contact map must be numeric, got dtype {m.dtype}")
    m = m.astype(np.float64)
    n = obj.surface_count
    if m.ndim == 1:
        m = m[None]
    if m.ndim != 2 or m.shape[1] != n:
        raise VizInputError(f"{where}: contact map has shape {tuple(np.shape(contact_map))}; object '{obj.name}' has "
                            f"{n} surface samples, so it must be [{n}] or [K, {n}]")
    if not np.all(np.isfinite(m)):
        raise VizInputError(f"{where}: contact map holds NaN or infinite values")
    if m.min() < -1e-6 or m.max() > 1 + 1e-6:
        raise VizInputError(f"{where}: contact values must lie in [0, 1], got [{m.min():.3g}, {m.max():.3g}]")
    m = np.clip(m, 0.0, 1.0)
    k = len(selected)
    if len(m) == 1:
        return np.repeat(m, k, axis=0)
    if len(m) == num_grasps:
        return m[selected]
    if len(m) == k:
        return m
    raise VizInputError(f"{where}: contact map has {len(m)} rows; expected 1, {num_grasps} (one per grasp in the "
                        f"file) or {k} (one per shown grasp)")


def contact_colors(values: np.ndarray) -> np.ndarray:
    """RGB in [0, 1], shape [..., 3], of contact values in [0, 1] (grey -> orange -> red)."""
    v = np.clip(np.asarray(values, np.float64), 0.0, 1.0) * (len(_RAMP) - 1)
    i = np.minimum(v.astype(int), len(_RAMP) - 2)
    f = (v - i)[..., None]
    return _RAMP[i] * (1 - f) + _RAMP[i + 1] * f


def vertex_values(obj, samples_values: np.ndarray, k: int = 4) -> np.ndarray:
    """Per-vertex contact values [K, V] from per-sample values [K, N] (inverse-distance weights, k nearest)."""
    from scipy.spatial import cKDTree

    pts = obj.surface_points.numpy().astype(np.float64)
    k = min(k, len(pts))
    d, idx = cKDTree(pts).query(np.asarray(obj.vertices, np.float64), k=k)
    d, idx = np.atleast_2d(d.T).T, np.atleast_2d(idx.T).T
    w = 1.0 / np.maximum(d, 1e-6)
    w /= w.sum(axis=1, keepdims=True)
    return np.einsum("vk,bvk->bv", w, samples_values[:, idx])
