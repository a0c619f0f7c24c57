"""Exporters: DexGraspNet-style per-object lists and a flat table (parquet through pyarrow, an optional extra).

DexGraspNet layout (what its tools and loaders read): one list per object of dicts

    {"qpos": {"WRJTx", "WRJTy", "WRJTz": wrist translation (m, object frame),
              "WRJRx", "WRJRy", "WRJRz": wrist rotation as static-axis x-y-z Euler angles (rad; transforms3d "sxyz",
                                         R = Rz(WRJRz) Ry(WRJRy) Rx(WRJRx)),
              <joint name>: value (rad / m) for every independent joint, hand.dof_names order},
     "scale": object scale (the pose is in the scaled object's frame),
     "energy", "E_dis" (point_plane), "E_fc" (force_closure), "E_pen" (collision_hand + collision_object),
     "E_spen" (self_collision), "E_joints" (joint_limit),
     warpgrasp extras: "hand", "object", "pose" (the raw grasp vector), "success", "valid", "penetration_mm",
     "max_drift" (m), "contact_count", "sim_contact_count", "task", "seed", "grasp_index"}

`save_dexgraspnet` writes DIR/<hand>/<object>.npy (np.save of an object array of those dicts, allow_pickle, as
DexGraspNet does: load with np.load(path, allow_pickle=True)).
"""

from __future__ import annotations

import os

import numpy as np

from .format import DatasetError, Dataset, dumps

__all__ = ["to_dexgraspnet", "save_dexgraspnet", "table_columns", "to_arrow", "to_parquet", "matrix_to_euler_sxyz",
           "euler_sxyz_to_matrix"]

TRANSLATION_NAMES = ("WRJTx", "WRJTy", "WRJTz")
ROTATION_NAMES = ("WRJRx", "WRJRy", "WRJRz")


def matrix_to_euler_sxyz(R: np.ndarray) -> np.ndarray:
    """[B, 3, 3] -> [B, 3] static x-y-z Euler angles (R = Rz(c) Ry(b) Rx(a)), as transforms3d mat2euler(R, 'sxyz')."""
    from scipy.spatial.transform import Rotation

    R = np.asarray(R, dtype=np.float64).reshape(-1, 3, 3)
    if len(R) == 0:
        return np.zeros((0, 3))
    return Rotation.from_matrix(R).as_euler("xyz")


def euler_sxyz_to_matrix(e: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    e = np.asarray(e, dtype=np.float64).reshape(-1, 3)
    return Rotation.from_euler("xyz", e).as_matrix() if len(e) else np.zeros((0, 3, 3))


def _one_hand(ds: Dataset, hand):
    hands = sorted({s.hand for s in ds})
    if hand is None:
        if len(hands) > 1:
            raise DatasetError(f"the dataset holds several hands {hands}; pass hand=")
        return hands[0] if hands else (ds.hands[0] if ds.hands else None)
    if hand not in ds.hands:
        raise DatasetError(f"hand '{hand}' is not in the dataset (hands: {ds.hands})")
    return hand


def _f(a, i, default=None):
    return default if a is None else a[i].item()


def to_dexgraspnet(ds: Dataset, hand: str | None = None, objects=None) -> dict:
    """{object: [dict, ...]} for one hand (module docstring for the dict layout), every kept grasp."""
    from ..rotations import r6_to_matrix

    hand = _one_hand(ds, hand)
    out: dict = {}
    if hand is None:
        return out
    names = ds.dof_names(hand)
    for shard in ds.filter(hand=hand, object=objects):
        a = shard.arrays
        pose = a["pose"]
        out.setdefault(shard.object, [])
        if len(pose) == 0:
            continue
        euler = matrix_to_euler_sxyz(r6_to_matrix(pose[:, 3:9]))
        scale = float(shard.meta.get("scale", ds.manifest["objects"].get(shard.object, {}).get("scale", 1.0)))
        term = lambda n: a.get(f"term_{n}")  # noqa: E731
        pen = None
        if term("collision_hand") is not None and term("collision_object") is not None:
            pen = term("collision_hand") + term("collision_object")
        for i in range(len(pose)):
            qpos = {n: float(v) for n, v in zip(TRANSLATION_NAMES, pose[i, :3])}
            qpos.update({n: float(v) for n, v in zip(ROTATION_NAMES, euler[i])})
            qpos.update({n: float(v) for n, v in zip(names, pose[i, 9:])})
            out[shard.object].append({
                "qpos": qpos, "scale": scale, "energy": _f(a.get("energy"), i), "E_dis": _f(term("point_plane"), i),
                "E_fc": _f(term("force_closure"), i), "E_pen": _f(pen, i), "E_spen": _f(term("self_collision"), i),
                "E_joints": _f(term("joint_limit"), i), "hand": hand, "object": shard.object,
                "pose": pose[i].tolist(), "success": bool(a["success"][i]), "valid": bool(a["valid"][i]),
                "penetration_mm": float(a["penetration_mm"][i]), "max_drift": float(np.max(a["drift"][i])),
                "contact_count": int(a["contact_count"][i]), "sim_contact_count": int(a["sim_contact_count"][i]),
                "task": shard.task, "seed": shard.seed, "grasp_index": int(a["grasp_index"][i])})
    return out


def save_dexgraspnet(ds: Dataset, out_dir: str) -> list:
    """Write out_dir/<hand>/<object>.npy for every hand and object; returns the paths written."""
    from ..io import atomic_write

    paths = []
    for hand in sorted({s.hand for s in ds}):
        for obj, rows in to_dexgraspnet(ds, hand).items():
            path = os.path.join(out_dir, hand, f"{obj}.npy")
            arr = np.empty(len(rows), dtype=object)
            arr[:] = rows

            def write(tmp, arr=arr):
                with open(tmp, "wb") as f:
                    np.save(f, arr, allow_pickle=True)

            atomic_write(path, write)
            paths.append(path)
    return paths


def table_columns(ds: Dataset) -> dict:
    """The flat table as columns (one row per grasp; no pyarrow needed): hand, object, task, seed, grasp_index,
    pose / pregrasp / squeeze / drift / rotation (lists), joint values (`q`, list), every scalar field, and
    contact_map (list) where computed."""
    cols: dict = {}
    rows = 0
    shards = list(ds)
    scalar_keys, list_keys = set(), set()
    for s in shards:
        for k, v in s.arrays.items():
            if k in ("object_points", "object_normals"):
                continue
            (scalar_keys if v.ndim == 1 else list_keys).add(k)
    list_keys.add("q")
    for s in shards:
        a = s.arrays
        K = len(a["pose"])
        for k, v in (("hand", s.hand), ("object", s.object), ("task", s.task), ("seed", s.seed)):
            cols.setdefault(k, []).extend([v] * K)
        for k in sorted(scalar_keys):
            vals = a[k].tolist() if k in a else [None] * K
            cols.setdefault(k, []).extend(vals)
        for k in sorted(list_keys):
            src = a["pose"][:, 9:] if k == "q" else a.get(k)
            cols.setdefault(k, []).extend([None] * K if src is None else [r.tolist() for r in src])
        rows += K
    return cols


def to_arrow(ds: Dataset):
    """A pyarrow.Table of `table_columns`, with the dataset's hands (joint names) in the schema metadata."""
    pa = _pyarrow()
    cols = table_columns(ds)
    table = pa.table({k: pa.array(v) for k, v in cols.items()}) if cols else pa.table({})
    meta = {"warpgrasp.hands": dumps({h: v.get("dof_names") for h, v in ds.manifest.get("hands", {}).items()}),
            "warpgrasp.schema_version": str(ds.manifest.get("schema_version")),
            "warpgrasp.layout": "pose = [t (3, m) | r6 (6) | q (dof)], README 'Grasp vector layout'"}
    return table.replace_schema_metadata(meta)


def to_parquet(ds: Dataset, path: str) -> str:
    """Write the flat table as one parquet file (atomically); needs pyarrow."""
    from ..io import atomic_write

    _pyarrow()
    import pyarrow.parquet as pq

    table = to_arrow(ds)
    atomic_write(path, lambda tmp: pq.write_table(table, tmp))
    return path


def _pyarrow():
    try:
        import pyarrow as pa
    except ImportError as e:
        raise DatasetError("the table export needs pyarrow, which is not installed: pip install pyarrow "
                           "(or use table_columns() for plain Python columns)") from e
    return pa
