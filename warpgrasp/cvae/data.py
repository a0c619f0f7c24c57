"""Training data for the contact-map CVAE: objects (surface samples + normals) and contact maps aligned with them.

`ContactMapData` holds, as numpy (float32 unless noted):

    points       [M, N, 3]  the N surface samples of each of M objects (object frame, m), e.g. ObjectModel's 2048 FPS
    normals      [M, N, 3]  unit outward normals at those samples
    maps         [K, N]     K contact maps in [0, 1]; maps[j, i] belongs to points[object_index[j], i]
    object_index [K] int64  which object each map is on
    object_names [M] str    (default "object0", ...)
    hands        [K] str or None   hand that made each map (for data cards; the model ignores it)
    poses        [K, D] float32 or None   the grasp vector that made each map (README's layout, object frame),
                            NaN-padded to the widest hand's D = 9 + dof; rows without a recorded pose are all NaN.
                            Read from the shards' `pose` column; used by the optional Warp fit term of training.

Build it from arrays (`ContactMapData.from_arrays`) or from a dataset folder (`ContactMapData.from_dataset_dir`),
normally one written by `warpgrasp dataset` (warpgrasp/datasets/format.py), read through
`warpgrasp.datasets` (which checks each shard's sha256); folders in the other layouts below are read directly:

    DIR/manifest.json   {"objects": {name: {...}} or [{"name", "source", "sha256", "scale"}],
                         "shards": {key: {"file": "shards/....npz", "hand", "object", "task", ...}} or [path, ...]}
                        (no "shards": every *.npz under DIR)
    DIR/<shard>.npz     contact_map [K, N] float32 (also read: contact_maps, cmap, cmaps, maps)
                        object_points / object_normals [N, 3] float32: the surface samples the maps are on
                        success / valid [K] bool (optional, see `keep`)
                        metadata: JSON string with "hand" and "object" (or per-row object_index [K] int into the
                        manifest objects, or object [K] str; hand [K] str)
    DIR/objects.npz     optional: points [M, N, 3], normals [M, N, 3] in manifest order

Object geometry comes from, first to last: the shards' object_points (every shard of one object must agree),
objects.npz, else `warpgrasp.load_object(source, scale)` with N samples (a file source is checked against the
manifest's sha256 first). Shards without contact maps are skipped.
"""

from __future__ import annotations

import glob
import hashlib
import json
import os
from dataclasses import dataclass, field

import numpy as np

from ..datasets.format import open_dataset
from ..errors import WarpGraspError
from .model import CVAEError

__all__ = ["ContactMapData"]

_MAP_KEYS = ("contact_maps", "contact_map", "cmaps", "cmap", "maps")
_INDEX_KEYS = ("object_index", "object_idx", "object_id")
_NAME_KEYS = ("object", "object_name", "object_names")
_HAND_KEYS = ("hand", "hand_name", "hands")


@dataclass
class ContactMapData:
    """Objects and contact maps for `warpgrasp.cvae.train` (see the module docstring for shapes)."""

    points: np.ndarray
    normals: np.ndarray
    maps: np.ndarray
    object_index: np.ndarray
    object_names: list = field(default_factory=list)
    hands: list | None = None
    source: str = "arrays"
    poses: np.ndarray | None = None

    def __post_init__(self):
        self.points = np.ascontiguousarray(self.points, dtype=np.float32)
        self.normals = np.ascontiguousarray(self.normals, dtype=np.float32)
        self.maps = np.ascontiguousarray(self.maps, dtype=np.float32)
        self.object_index = np.asarray(self.object_index, dtype=np.int64).reshape(-1)
        P, Nn, C, I = self.points, self.normals, self.maps, self.object_index
        if P.ndim != 3 or P.shape[-1] != 3 or Nn.shape != P.shape:
            raise CVAEError(f"object points and normals must both be [M, N, 3], got {P.shape} and {Nn.shape}")
        M, N = P.shape[:2]
        if M == 0 or N == 0:
            raise CVAEError(f"need at least one object with points, got points {P.shape}")
        if C.ndim != 2 or C.shape[1] != N:
            raise CVAEError(f"contact maps must be [K, N] with N = {N} (the objects' sample count), got {C.shape}")
        if len(I) != len(C):
            raise CVAEError(f"object_index has {len(I)} entries for {len(C)} contact maps")
        if len(I) and (I.min() < 0 or I.max() >= M):
            raise CVAEError(f"object_index must be in 0..{M - 1}, got values {I.min()}..{I.max()}")
        if not (np.isfinite(P).all() and np.isfinite(Nn).all() and np.isfinite(C).all()):
            raise CVAEError("object points, normals or contact maps contain NaN / infinite values")
        if len(C) and (C.min() < -1e-4 or C.max() > 1 + 1e-4):
            raise CVAEError(f"contact maps must lie in [0, 1], got {C.min():.4g}..{C.max():.4g}")
        np.clip(C, 0.0, 1.0, out=C)
        if not self.object_names:
            self.object_names = [f"object{i}" for i in range(M)]
        self.object_names = [str(n) for n in self.object_names]
        if len(self.object_names) != M:
            raise CVAEError(f"{len(self.object_names)} object names for {M} objects")
        if self.hands is not None:
            self.hands = [str(h) for h in self.hands]
            if len(self.hands) != len(C):
                raise CVAEError(f"{len(self.hands)} hand names for {len(C)} contact maps")
        if self.poses is not None:
            self.poses = np.ascontiguousarray(self.poses, dtype=np.float32)
            if self.poses.ndim != 2 or len(self.poses) != len(C) or self.poses.shape[1] < 9:
                raise CVAEError(f"poses must be [K, D] with K = {len(C)} maps and D >= 9, got {self.poses.shape}")
            if self.hands is None:
                raise CVAEError("poses given without hands: a grasp vector means nothing without its hand")

    # -- construction -------------------------------------------------------------------------------------------
    @staticmethod
    def from_arrays(points, normals, maps, object_index, object_names=None, hands=None,
                    poses=None) -> "ContactMapData":
        """From in-memory arrays: points / normals [M, N, 3], maps [K, N] in [0, 1], object_index [K] int; hands
        [K] str and poses [K, D] (NaN-padded grasp vectors) optional."""
        return ContactMapData(points, normals, maps, object_index, list(object_names or []),
                              None if hands is None else list(hands), poses=poses)

    @staticmethod
    def from_dataset_dir(path, keep: str = "success") -> "ContactMapData":
        """From a dataset folder (manifest.json + .npz shards); see the module docstring for what is read.

        keep: "success" keeps the maps of grasps whose shake test held (column `success`; `valid` when a shard
        has no `success`; every map when it has neither), "valid" those that passed the planner's check, "all"
        every map."""
        path = os.fspath(path)
        if not os.path.isdir(path):
            raise CVAEError(f"dataset folder not found: {path}")
        if keep not in ("success", "valid", "all"):
            raise CVAEError(f"keep must be 'success', 'valid' or 'all', got {keep!r}")
        return _read_dataset_dir(path, keep)

    # -- views --------------------------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.maps)

    @property
    def num_objects(self) -> int:
        return len(self.points)

    @property
    def num_points(self) -> int:
        return self.points.shape[1]

    def first_points(self, n: int) -> "ContactMapData":
        """The same maps on the first n surface samples of each object. The samples are in farthest-point order, so
        the first n cover the surface evenly: a cheaper training set for a PointNet, which takes any N at inference."""
        n = int(n)
        if not 1 <= n <= self.num_points:
            raise CVAEError(f"points must be in [1, {self.num_points}], got {n}")
        return ContactMapData(self.points[:, :n], self.normals[:, :n], self.maps[:, :n], self.object_index,
                              list(self.object_names), None if self.hands is None else list(self.hands),
                              poses=self.poses)

    def subset(self, rows) -> "ContactMapData":
        """The same objects with the contact maps `rows` only."""
        rows = np.asarray(rows, dtype=np.int64)
        return ContactMapData(self.points, self.normals, self.maps[rows], self.object_index[rows],
                              list(self.object_names), None if self.hands is None else [self.hands[r] for r in rows],
                              self.source, None if self.poses is None else self.poses[rows])

    def select_objects(self, names) -> "ContactMapData":
        """Only the objects `names` (in this data's order) and their maps; the other objects' geometry is dropped
        too. Unknown names raise CVAEError."""
        names = [str(n) for n in names]
        unknown = sorted(set(names) - set(self.object_names))
        if unknown:
            raise CVAEError(f"objects {unknown} are not in the data; it has {self.object_names}")
        keep = [j for j, n in enumerate(self.object_names) if n in set(names)]
        remap = np.full(self.num_objects, -1, dtype=np.int64)
        remap[keep] = np.arange(len(keep))
        rows = np.flatnonzero(remap[self.object_index] >= 0)
        return ContactMapData(self.points[keep], self.normals[keep], self.maps[rows],
                              remap[self.object_index[rows]], [self.object_names[j] for j in keep],
                              None if self.hands is None else [self.hands[r] for r in rows], self.source,
                              None if self.poses is None else self.poses[rows])

    def split_by_object(self, test_objects):
        """(train, test) by object: test holds the objects named in `test_objects` and all their maps, train the
        others (neither holds the other's geometry). test is None when test_objects is empty."""
        test_objects = [str(n) for n in (test_objects or [])]
        if not test_objects:
            return self, None
        test = self.select_objects(test_objects)
        rest = [n for n in self.object_names if n not in set(test_objects)]
        if not rest:
            raise CVAEError(f"every object ({self.object_names}) is a test object: nothing left to train on")
        train = self.select_objects(rest)
        if len(train) == 0:
            raise CVAEError(f"no contact maps left on the training objects {rest}")
        return train, test

    def pick_test_objects(self, fraction: float, seed: int = 0) -> list:
        """round(fraction x M) object names (at least 1 when fraction > 0, at most M - 1), drawn by a seeded
        permutation, in this data's object order."""
        if not (0.0 <= float(fraction) < 1.0):
            raise CVAEError(f"test fraction must be in [0, 1), got {fraction}")
        M = self.num_objects
        n = int(round(M * float(fraction)))
        n = min(max(n, 1), M - 1) if fraction > 0 and M >= 2 else 0
        chosen = set(np.random.default_rng(seed).permutation(M)[:n].tolist())
        return [nm for j, nm in enumerate(self.object_names) if j in chosen]

    def split(self, val_fraction: float, seed: int = 0):
        """(train, val) by random maps (seeded). val is None when val_fraction is 0 or there is one map."""
        if not (0.0 <= float(val_fraction) < 1.0):
            raise CVAEError(f"val_fraction must be in [0, 1), got {val_fraction}")
        K = len(self)
        n_val = int(round(K * float(val_fraction)))
        if val_fraction > 0 and K >= 2:
            n_val = min(max(n_val, 1), K - 1)
        else:
            n_val = 0
        if n_val == 0:
            return self, None
        perm = np.random.default_rng(seed).permutation(K)
        return self.subset(np.sort(perm[n_val:])), self.subset(np.sort(perm[:n_val]))

    def norm_scale(self) -> float:
        """Mean over objects of the farthest sample's distance from the object's centroid (m): the model's fixed
        normalisation length."""
        c = self.points - self.points.mean(axis=1, keepdims=True)
        return float(np.linalg.norm(c, axis=-1).max(axis=1).mean())

    def fingerprint(self) -> str:
        """sha256 over the arrays (resume refuses other data)."""
        h = hashlib.sha256()
        for a in (self.points, self.normals, self.maps, self.object_index):
            h.update(str(a.shape).encode())
            h.update(np.ascontiguousarray(a).tobytes())
        return h.hexdigest()

    def summary(self) -> dict:
        """Counts for logs and data cards: objects, maps, maps per object and per hand, mean contact fraction."""
        per_obj = np.bincount(self.object_index, minlength=self.num_objects)
        out = {"source": self.source, "num_objects": self.num_objects, "num_maps": len(self),
               "num_points": self.num_points, "objects": list(self.object_names),
               "maps_per_object": {n: int(c) for n, c in zip(self.object_names, per_obj)},
               "mean_contact": float(self.maps.mean()) if len(self) else 0.0}
        if self.hands is not None:
            names, counts = np.unique(np.asarray(self.hands, dtype=str), return_counts=True)
            out["maps_per_hand"] = {str(n): int(c) for n, c in zip(names, counts)}
            table = {}
            for h, j in zip(self.hands, self.object_index.tolist()):
                row = table.setdefault(h, {})
                row[self.object_names[j]] = row.get(self.object_names[j], 0) + 1
            out["maps_per_hand_object"] = {h: table[h] for h in sorted(table)}
        out["has_poses"] = self.poses is not None
        return out


# -- dataset folders --------------------------------------------------------------------------------------------

def _shards_via_api(path: str):
    """(hand, object, file, arrays, meta) per shard through warpgrasp.datasets (checks shard sha256s)."""
    ds = open_dataset(path)
    out = []
    for sh in ds:
        out.append((str(sh.hand), str(sh.object), sh.entry.get("file", sh.key), sh.arrays, sh.meta))
    return out, ds.manifest


def _shards_direct(path: str):
    """The same, reading manifest.json and the .npz files directly (any of the layouts the module docstring
    lists)."""
    man_path = os.path.join(path, "manifest.json")
    if not os.path.isfile(man_path):
        raise CVAEError(f"{path}: no manifest.json; a contact-map dataset folder holds manifest.json and .npz "
                        f"shards (write one with `warpgrasp dataset`)")
    try:
        with open(man_path) as f:
            manifest = json.load(f)
    except (OSError, json.JSONDecodeError) as e:
        raise CVAEError(f"{man_path}: not readable JSON ({e})") from e
    entries = manifest.get("shards")
    if entries is None:
        entries = sorted(os.path.relpath(p, path) for p in glob.glob(os.path.join(path, "**", "*.npz"),
                                                                      recursive=True)
                         if os.path.basename(p) != "objects.npz")
    elif isinstance(entries, dict):
        entries = sorted(entries.values(), key=lambda e: int(e.get("task", 0)))
    out = []
    for entry in entries:
        meta = {} if isinstance(entry, str) else dict(entry)
        rel = entry if isinstance(entry, str) else (entry.get("file") or entry.get("path"))
        spath = os.path.join(path, rel)
        if not os.path.isfile(spath):
            raise CVAEError(f"{man_path}: shard {rel} not found")
        with np.load(spath, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        if "metadata" in arrays:
            try:
                meta.update(json.loads(str(arrays.pop("metadata"))))
            except json.JSONDecodeError:
                pass
        out.append((meta.get("hand"), meta.get("object"), rel, arrays, meta))
    return out, manifest


def _is_warpgrasp_dataset(path: str) -> bool:
    """manifest.json says it is a `warpgrasp dataset` folder (read through warpgrasp.datasets, sha256-checked)."""
    from ..datasets.format import FORMAT_NAME

    try:
        with open(os.path.join(path, "manifest.json")) as f:
            return json.load(f).get("format") == FORMAT_NAME
    except (OSError, ValueError, AttributeError):
        return False


def _manifest_objects(manifest: dict) -> list:
    objs = manifest.get("objects") or []
    if isinstance(objs, dict):  # {name: {...}} (warpgrasp.datasets) or a list of {"name": ...}
        objs = [dict(v if isinstance(v, dict) else {}, name=k) for k, v in objs.items()]
    return [dict(o) for o in objs]


def _first(arrays: dict, keys):
    for k in keys:
        if k in arrays:
            return arrays[k]
    return None


def _read_dataset_dir(path: str, keep: str = "success") -> ContactMapData:
    if _is_warpgrasp_dataset(path):
        try:
            shards, manifest = _shards_via_api(path)
        except WarpGraspError:
            raise
        except Exception:  # a layout warpgrasp.datasets does not read: fall back to the files
            shards, manifest = _shards_direct(path)
    else:  # another layout (module docstring): read manifest.json and the shards directly
        shards, manifest = _shards_direct(path)

    objects = _manifest_objects(manifest)
    names = [str(o.get("name", f"object{i}")) for i, o in enumerate(objects)]
    name_to_idx = {n: i for i, n in enumerate(names)}
    geom: dict = {}
    maps, idx, hands, poses = [], [], [], []
    any_hand = any_pose = False
    for hand, obj_name, rel, a, meta in shards:
        C = _first(a, _MAP_KEYS)
        if C is None or np.size(C) == 0:
            continue  # a shard written without contact maps, or one that kept no grasp
        C = np.asarray(C, dtype=np.float32).reshape(len(C), -1)
        rows = np.ones(len(C), dtype=bool)
        if keep in ("success", "valid"):
            col = a.get("success") if keep == "success" else None
            if col is None:
                col = a.get("valid")
            if col is not None:
                rows = np.asarray(col, dtype=bool).reshape(-1)
        I = _first(a, _INDEX_KEYS)
        if I is None:
            nm = _first(a, _NAME_KEYS)
            if nm is None and obj_name is None:
                raise CVAEError(f"{path}/{rel}: which object the maps belong to is not recorded (looked for "
                                f"{', '.join(_INDEX_KEYS + _NAME_KEYS)} or metadata 'object')")
            nm = np.broadcast_to(np.asarray(nm if nm is not None else obj_name).astype(str), (len(C),))
            for n in dict.fromkeys(nm.tolist()):
                if n not in name_to_idx:
                    name_to_idx[n] = len(names)
                    names.append(n)
                    objects.append({"name": n})
            I = np.array([name_to_idx[n] for n in nm], dtype=np.int64)
        I = np.broadcast_to(np.asarray(I, dtype=np.int64).reshape(-1), (len(C),))
        H = _first(a, _HAND_KEYS)
        if H is not None:
            H = np.broadcast_to(np.asarray(H).astype(str), (len(C),)).tolist()
            any_hand = True
        elif hand is not None:
            H = [str(hand)] * len(C)
            any_hand = True
        else:
            H = [""] * len(C)
        if "object_points" in a:
            OP = np.asarray(a["object_points"], dtype=np.float32)
            ON = a.get("object_normals")
            if ON is None:
                raise CVAEError(f"{path}/{rel}: object_points without object_normals")
            ON = np.asarray(ON, dtype=np.float32)
            if OP.ndim == 2:
                OP, ON = OP[None], ON[None]
            used = list(dict.fromkeys(I.tolist()))
            pairs = [(used[0], 0)] if (len(OP) == 1 and len(used) == 1) else list(zip(range(len(OP)), range(len(OP))))
            for j, r in pairs:
                if j in geom:
                    if geom[j][0].shape != OP[r].shape or not np.allclose(geom[j][0], OP[r], atol=1e-6):
                        raise CVAEError(f"{path}/{rel}: object {names[j]!r} has other surface samples than in an "
                                        f"earlier shard (made from a different mesh?)")
                else:
                    geom[j] = (OP[r], ON[r])
        maps.append(C[rows])
        idx.append(I[rows])
        hands += [h for h, r in zip(H, rows) if r]
        pose = a.get("pose")
        if pose is not None and np.ndim(pose) == 2 and len(pose) == len(C):
            poses.append(np.asarray(pose, dtype=np.float32)[rows])
            any_pose = True
        else:
            poses.append(np.full((int(rows.sum()), 9), np.nan, dtype=np.float32))
    if not maps:
        raise CVAEError(f"{path}: no shard holds contact maps (key contact_map); generate the dataset with them: "
                        f"warpgrasp dataset ... --contact-maps")
    maps = np.concatenate(maps)
    idx = np.concatenate(idx)
    if len(maps) == 0:
        raise CVAEError(f"{path}: no contact maps left after keeping only '{keep}' grasps; pass keep='all'")
    N = maps.shape[1]
    if idx.max() >= len(objects):
        raise CVAEError(f"{path}: object index {idx.max()} but the manifest lists {len(objects)} objects")

    obj_file = os.path.join(path, "objects.npz")
    if len(geom) < len(objects) and os.path.isfile(obj_file):
        with np.load(obj_file, allow_pickle=False) as z:
            OP = np.asarray(z["points"], dtype=np.float32)
            ON = np.asarray(z["normals"], dtype=np.float32)
        for j in range(min(len(OP), len(objects))):
            geom.setdefault(j, (OP[j], ON[j]))
    used = sorted(set(idx.tolist()))  # drop objects with no maps left
    for j in used:
        if j not in geom:
            geom[j] = _load_object_samples(objects[j], N, path)
    remap = {j: r for r, j in enumerate(used)}
    pts = np.stack([geom[j][0] for j in used])
    nrm = np.stack([geom[j][1] for j in used])
    idx = np.array([remap[j] for j in idx.tolist()], dtype=np.int64)
    pose_arr = None
    if any_pose and any_hand:
        width = max(p.shape[1] for p in poses)
        pose_arr = np.full((len(maps), width), np.nan, dtype=np.float32)
        r = 0
        for p in poses:
            pose_arr[r:r + len(p), :p.shape[1]] = p
            r += len(p)
    return ContactMapData(pts, nrm, maps, idx, [names[j] for j in used], hands if any_hand else None, source=path,
                          poses=pose_arr)


def _load_object_samples(entry: dict, num_samples: int, root: str):
    import warnings

    import warpgrasp as wg

    src = entry.get("source") or entry.get("path") or entry.get("name")
    if not src:
        raise CVAEError(f"{root}: manifest object {entry} has no source to load its geometry from")
    cand = src if os.path.isabs(src) else os.path.join(root, src)
    if os.path.isfile(cand):
        src = cand
        want = entry.get("sha256")
        if want and _sha256(src) != want:
            raise CVAEError(f"{root}: object {entry.get('name')!r} source {src} does not match the manifest "
                            f"sha256 (the mesh changed since the dataset was written)")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        obj = wg.load_object(src, scale=float(entry.get("scale", 1.0)), device="cpu", num_samples=num_samples)
    p, n = obj.numpy_surface()
    return p.astype(np.float32), n.astype(np.float32)


def _sha256(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
