"""Contact-map packs: one .npz that holds a whole CVAE training set (`ContactMapData`), for moving data between
machines and for training from several dataset folders at once.

    from warpgrasp.cvae.packs import pack_dataset_dirs, load_pack
    pack_dataset_dirs(["data/a", "data/b"], "maps.npz")     # the held maps of both folders, maps as float16
    data = load_pack("maps.npz")                             # ContactMapData; or merge_data([...]) in memory

File keys: points / normals [M, N, 3] float32, object_names [M], maps [K, N] float16 (a map value is in [0, 1]:
float16 keeps it to < 5e-4), object_index [K] int64, hands [K] str (optional), poses [K, D] float32 (optional,
NaN-padded), sources [S] str (the folders it came from), format = PACK_FORMAT. Written atomically.
"""

from __future__ import annotations

import os

import numpy as np

from ..io import atomic_write
from .data import ContactMapData
from .model import CVAEError

__all__ = ["PACK_FORMAT", "save_pack", "load_pack", "merge_data", "pack_dataset_dirs", "load_training_data"]

PACK_FORMAT = 1


def merge_data(parts: list) -> ContactMapData:
    """One ContactMapData from several: objects matched by name (their samples must agree), maps concatenated."""
    if not parts:
        raise CVAEError("nothing to merge")
    names, points, normals = [], [], []
    for d in parts:
        for j, n in enumerate(d.object_names):
            if n in names:
                i = names.index(n)
                if points[i].shape != d.points[j].shape or not np.allclose(points[i], d.points[j], atol=1e-6):
                    raise CVAEError(f"object '{n}' has different surface samples in two parts (another mesh?)")
            else:
                names.append(n)
                points.append(d.points[j])
                normals.append(d.normals[j])
    maps = np.concatenate([d.maps for d in parts])
    index = np.concatenate([np.array([names.index(d.object_names[i]) for i in d.object_index], np.int64)
                            for d in parts])
    hands = None
    if all(d.hands is not None for d in parts):
        hands = [h for d in parts for h in d.hands]
    poses = None
    if hands is not None and all(d.poses is not None for d in parts):
        width = max(d.poses.shape[1] for d in parts)
        poses = np.full((len(maps), width), np.nan, np.float32)
        row = 0
        for d in parts:
            poses[row:row + len(d), :d.poses.shape[1]] = d.poses
            row += len(d)
    out = ContactMapData.from_arrays(np.stack(points), np.stack(normals), maps, index, names, hands, poses)
    out.source = ",".join(str(d.source) for d in parts)
    return out


def save_pack(data: ContactMapData, path: str) -> None:
    """Write `data` as a pack (module docstring)."""
    arrays = {"format": np.array(PACK_FORMAT), "points": data.points, "normals": data.normals,
              "object_names": np.array(data.object_names), "maps": data.maps.astype(np.float16),
              "object_index": data.object_index, "sources": np.array(str(data.source).split(","))}
    if data.hands is not None:
        arrays["hands"] = np.array(data.hands)
    if data.poses is not None:
        arrays["poses"] = data.poses

    def write(tmp):
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)
    atomic_write(path, write)


def load_pack(path: str) -> ContactMapData:
    """The ContactMapData of a pack file."""
    if not os.path.isfile(path):
        raise CVAEError(f"contact-map pack '{path}' does not exist")
    try:
        with np.load(path, allow_pickle=False) as z:
            if "format" not in z or int(z["format"]) != PACK_FORMAT:
                raise CVAEError(f"'{path}' is not a contact-map pack of format {PACK_FORMAT}")
            a = {k: z[k] for k in z.files}
    except CVAEError:
        raise
    except Exception as e:
        raise CVAEError(f"cannot read contact-map pack '{path}': {e}") from None
    d = ContactMapData.from_arrays(a["points"], a["normals"], a["maps"].astype(np.float32), a["object_index"],
                                   a["object_names"].tolist(), a["hands"].tolist() if "hands" in a else None,
                                   a.get("poses"))
    d.source = os.fspath(path)
    return d


def pack_dataset_dirs(dirs: list, path: str, keep: str = "success") -> ContactMapData:
    """Read the held (keep) maps of several dataset folders, merge them and write one pack; returns the data."""
    data = merge_data([ContactMapData.from_dataset_dir(d, keep=keep) for d in dirs])
    save_pack(data, path)
    return data


def load_training_data(spec: str, keep: str = "success") -> ContactMapData:
    """`train-cvae --data`: a dataset folder, a pack (.npz), or several of them comma-separated (merged)."""
    items = [s for s in str(spec).split(",") if s]
    parts = [load_pack(s) if s.endswith(".npz") else ContactMapData.from_dataset_dir(s, keep=keep) for s in items]
    return parts[0] if len(parts) == 1 else merge_data(parts)
