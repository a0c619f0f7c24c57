"""On-disk format of a warpgrasp dataset, and the lazy reader (`open_dataset`) and checker (`verify`).

A dataset is one directory:

    DIR/manifest.json                 written last, atomically, by the driver only
    DIR/shards/tNNNNNN_<hand>_<object>.npz   one shard per task (hand, object, seed range), written atomically

Shard (.npz, no pickles; K = grasps kept by the task, D = 9 + dof, N = object surface samples):

    pose            float64 [K, D]  grasp vectors, README "Grasp vector layout" (object frame, m / rad)
    planned_pose    float64 [K, D]  the planner's pose before physics relaxation (only with relax)
    pregrasp        float64 [K, D]  approach pose; squeeze float64 [K, D] closing target
    energy          float64 [K]     total DiPGrasp energy of `pose`; term_<name> float64 [K] per term
    valid           bool    [K]     planner's final check passed
    contact_count   int64   [K]     links within PlanOptions.contact_distance (planner's final check)
    penetration_mm  float64 [K]     deepest hand-object penetration of `pose` (full mesh)
    success         bool    [K]     Newton / MuJoCo shake test held in all six directions
    drift           float64 [K, 6]  object displacement per push (m), directions +x -x +y -y +z -z
    rotation        float64 [K, 6]  object rotation per push (rad)
    settle_drift    float64 [K]     object displacement while settling (m)
    sim_contact_count int64 [K]     simulated hand-object contacts at the end of settling
    grasp_index     int64   [K]     row of the grasp in the task's planned batch (valid first, by energy)
    contact_map     float32 [K, N]  GenDexGrasp contact map on the object's surface samples (with contact maps)
    object_points / object_normals float32 [N, 3]  those surface samples (with contact maps)
    metadata        0-d str         JSON: schema_version, hand, dof_names, object, task, seed, counts, hashes

Shards are written with fixed zip timestamps, so the same task gives the same bytes (same sha256) on any run.

Manifest (JSON, schema_version 1):

    format "warpgrasp-dataset", schema_version, package_version, created, updated, complete (every task done)
    config          what decides the content (generation, plan_options, sim_options, hand and object hashes);
    config_sha256   its hash: a rerun with other settings into the same directory is refused
    generation      per_object, task_size, keep, relax, contact_maps, base_seed, device, runner, command
    hands           name -> {source, file, sha256 (URDF / MJCF), spec_sha256 (spec.yaml), dof, dof_names, pose_size}
    objects         name -> {source, file_sha256 (mesh file, null for shipped), mesh_sha256 (loaded mesh: float64
                    vertices + int64 faces), scale, samples}
    options         {plan: PlanOptions as a dict, sim: SimOptions as a dict}
    seeds           {base_seed, rule}: task_seed = SeedSequence([base_seed, task_index]).generate_state(1)[0]
    tasks           [{index, hand, object, seed, first, num_grasps, file, ...}] every task of the command
    shards          "%06d" task -> {file, sha256, bytes, task, hand, object, seed,
                    counts {planned, valid, success, kept}}
    failed          task -> error message (tasks that failed after their retries); seconds: task -> seconds
    counts          {tasks, shards, failed, planned, valid, success, kept}
"""

from __future__ import annotations

import builtins
import hashlib
import io
import json
import os
import re
import zipfile

import numpy as np

from ..errors import WarpGraspError
from ..io import atomic_write, dump_json, dumps_json  # one numpy-aware JSON encoder for grasp files and datasets

__all__ = ["SCHEMA_VERSION", "MANIFEST", "SHARD_DIR", "DatasetError", "Dataset", "Shard", "VerifyReport",
           "open_dataset", "verify", "read_manifest", "sha256_file", "write_npz", "read_npz", "shard_name"]

SCHEMA_VERSION = 1
FORMAT_NAME = "warpgrasp-dataset"
MANIFEST = "manifest.json"
SHARD_DIR = "shards"
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)


class DatasetError(WarpGraspError):
    """A dataset directory, manifest or shard is missing, corrupted or inconsistent."""


# ---------------------------------------------------------------------------------------------------------------------
# files
# ---------------------------------------------------------------------------------------------------------------------
def sha256_file(path: str, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with builtins.open(path, "rb") as f:
        while True:
            b = f.read(chunk)
            if not b:
                break
            h.update(b)
    return h.hexdigest()


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def dumps(obj, **kw) -> str:
    return dumps_json(obj, **kw)


def write_npz(path: str, arrays: dict, metadata: dict | None = None) -> None:
    """Write arrays (+ a JSON `metadata` entry) as a compressed .npz, atomically and byte-reproducibly."""
    arrays = dict(arrays)
    if metadata is not None:
        arrays["metadata"] = np.array(dumps(metadata, sort_keys=True))

    def write(tmp):
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED, allowZip64=True) as zf:
            for key in sorted(arrays):
                info = zipfile.ZipInfo(key + ".npy", date_time=_ZIP_TIME)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                buf = io.BytesIO()
                np.lib.format.write_array(buf, np.asanyarray(arrays[key]), allow_pickle=False)
                zf.writestr(info, buf.getvalue())

    atomic_write(path, write)


def read_npz(path: str, data: bytes | None = None) -> tuple[dict, dict]:
    """(arrays, metadata) of a shard; `data` = the file's bytes when already read."""
    src = io.BytesIO(data) if data is not None else path
    with np.load(src, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays.pop("metadata"))) if "metadata" in arrays else {}
    return arrays, meta


def write_json(path: str, obj) -> None:
    dump_json(obj, path, indent=1, sort_keys=False)


def safe_name(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "-", str(name)).strip("-") or "x"


def shard_name(index: int, hand: str, obj: str) -> str:
    """Relative path of task `index`'s shard."""
    return f"{SHARD_DIR}/t{int(index):06d}_{safe_name(hand)}_{safe_name(obj)}.npz"


def read_manifest(root: str) -> dict:
    root = os.fspath(root)
    path = os.path.join(root, MANIFEST)
    if not os.path.isdir(root):
        raise DatasetError(f"dataset directory not found: {root}")
    if not os.path.isfile(path):
        raise DatasetError(f"{root}: no {MANIFEST}; not a warpgrasp dataset (or its generation never finished a "
                           f"task: rerun the generate command)")
    try:
        with builtins.open(path) as f:
            m = json.load(f)
    except (OSError, ValueError) as e:
        raise DatasetError(f"{path}: cannot read the manifest ({e})") from e
    if not isinstance(m, dict) or m.get("format") != FORMAT_NAME:
        raise DatasetError(f"{path}: not a warpgrasp dataset manifest")
    if int(m.get("schema_version", -1)) > SCHEMA_VERSION:
        raise DatasetError(f"{path}: schema version {m.get('schema_version')} is newer than this warpgrasp "
                           f"supports ({SCHEMA_VERSION}); upgrade warpgrasp")
    return m


# ---------------------------------------------------------------------------------------------------------------------
# reading
# ---------------------------------------------------------------------------------------------------------------------
class Shard:
    """One task's grasps. Metadata from the manifest is available without reading the file; `arrays`, `meta`
    and `grasps()` read it (once) and check its sha256 against the manifest."""

    def __init__(self, root: str, key: str, entry: dict, verify: bool = True):
        self.root, self.key, self.entry, self.verify = root, key, entry, verify
        self._arrays = None
        self._meta = None

    hand = property(lambda self: self.entry["hand"])
    object = property(lambda self: self.entry["object"])
    task = property(lambda self: int(self.entry["task"]))
    seed = property(lambda self: int(self.entry["seed"]))
    path = property(lambda self: os.path.join(self.root, self.entry["file"]))

    def __len__(self) -> int:
        return int(self.entry["counts"]["kept"])

    def __repr__(self) -> str:
        return f"Shard({self.entry['file']!r}, hand={self.hand!r}, object={self.object!r}, kept={len(self)})"

    def _load(self):
        if self._arrays is not None:
            return
        path = self.path
        if not os.path.isfile(path):
            raise DatasetError(f"shard missing: {self.entry['file']} (task {self.task}, {self.hand} on {self.object}); "
                               f"rerun the generate command to recreate it")
        with builtins.open(path, "rb") as f:
            data = f.read()
        if self.verify and sha256_bytes(data) != self.entry["sha256"]:
            raise DatasetError(f"shard corrupted: {self.entry['file']} (sha256 differs from the manifest); delete it "
                               f"and rerun the generate command to recreate it")
        try:
            self._arrays, self._meta = read_npz(path, data)
        except Exception as e:
            raise DatasetError(f"shard unreadable: {self.entry['file']} ({e})") from e

    @property
    def arrays(self) -> dict:
        self._load()
        return self._arrays

    @property
    def meta(self) -> dict:
        self._load()
        return self._meta

    def __getitem__(self, name):
        return self.arrays[name]

    def grasps(self):
        """The shard as a `warpgrasp.Grasps` (pose, energies, checks; metadata holds the shard's)."""
        from ..grasps import Grasps

        a = self.arrays
        terms = {k[5:]: v for k, v in a.items() if k.startswith("term_")}
        return Grasps(self.meta["hand"], tuple(self.meta["dof_names"]), a["pose"], a.get("energy"), terms,
                      a.get("penetration_mm"), a.get("contact_count"), a.get("valid"), a.get("pregrasp"),
                      a.get("squeeze"), dict(self.meta))


class Dataset:
    """A dataset directory, read lazily: `open_dataset(dir)`. Shards are read only when their arrays are used.

        ds = warpgrasp.datasets.open("out/")
        for shard in ds.filter(hand="barrett"):      # Shard objects, manifest order
            shard["pose"], shard["success"]
        cols = ds.concat(hand="barrett", object="can")   # one dict of concatenated arrays
    """

    def __init__(self, root: str, manifest: dict, keys=None, verify: bool = True):
        self.root = os.fspath(root)
        self.manifest = manifest
        self.verify = verify
        shards = manifest.get("shards", {})
        keys = sorted(shards, key=lambda k: int(shards[k]["task"])) if keys is None else list(keys)
        self._shards = [Shard(self.root, k, shards[k], verify) for k in keys]

    @property
    def hands(self) -> list:
        return list(self.manifest.get("hands", {}))

    @property
    def objects(self) -> list:
        return list(self.manifest.get("objects", {}))

    @property
    def complete(self) -> bool:
        return bool(self.manifest.get("complete"))

    @property
    def shards(self) -> list:
        return list(self._shards)

    def dof_names(self, hand: str) -> list:
        return list(self.manifest["hands"][hand]["dof_names"])

    def __iter__(self):
        return iter(self._shards)

    def __len__(self) -> int:
        """Grasps kept in the selected shards (from the manifest, no file read)."""
        return sum(len(s) for s in self._shards)

    def __repr__(self) -> str:
        return (f"Dataset({self.root!r}, shards={len(self._shards)}, grasps={len(self)}, hands={self.hands}, "
                f"complete={self.complete})")

    def filter(self, hand=None, object=None) -> "Dataset":
        """The shards of some hands / objects (a name or a list of names each)."""
        hands = None if hand is None else ({hand} if isinstance(hand, str) else set(hand))
        objs = None if object is None else ({object} if isinstance(object, str) else set(object))
        keys = [s.key for s in self._shards
                if (hands is None or s.hand in hands) and (objs is None or s.object in objs)]
        return Dataset(self.root, self.manifest, keys, self.verify)

    def concat(self, hand=None, object=None, fields=None) -> dict:
        """Concatenate the selected shards' arrays (one hand: grasp vectors of different hands differ in length).

        Adds `object` (str [K]), `task` (int [K]) and `seed` (int [K]) columns. fields: names to keep (default all).
        """
        sel = self.filter(hand, object)
        hands = sorted({s.hand for s in sel})
        if len(hands) > 1:
            raise DatasetError(f"concat needs one hand (grasp vectors differ in length); pass hand= one of {hands}")
        if not sel._shards:
            return {}
        parts: dict = {}
        for s in sel:
            a = s.arrays
            K = int(len(a["pose"]))
            names = [k for k in a if fields is None or k in fields]
            for k in names:
                if k in ("object_points", "object_normals"):
                    continue
                parts.setdefault(k, []).append(a[k])
            parts.setdefault("object", []).append(np.full(K, s.object, dtype=object_dtype(sel)))
            parts.setdefault("task", []).append(np.full(K, s.task, dtype=np.int64))
            parts.setdefault("seed", []).append(np.full(K, s.seed, dtype=np.int64))
        out = {}
        for k, v in parts.items():
            if len(v) != len(sel._shards):
                raise DatasetError(f"field '{k}' is missing from some shards; pass fields= to select common ones")
            out[k] = np.concatenate(v, axis=0)
        return out

    def grasps(self, hand=None, object=None):
        """The selected shards as one `warpgrasp.Grasps` (one hand)."""
        from ..grasps import Grasps

        cols = self.concat(hand, object)
        sel = self.filter(hand, object)
        if not cols:
            h = hand if isinstance(hand, str) else (self.hands[0] if self.hands else "")
            dof = self.dof_names(h) if h in self.manifest.get("hands", {}) else []
            return Grasps(h, tuple(dof), np.zeros((0, 9 + len(dof))))
        h = sel._shards[0].hand
        terms = {k[5:]: v for k, v in cols.items() if k.startswith("term_")}
        meta = {"dataset": self.root, "object": cols["object"].tolist(), "task": cols["task"].tolist()}
        return Grasps(h, tuple(self.dof_names(h)), cols["pose"], cols.get("energy"), terms,
                      cols.get("penetration_mm"), cols.get("contact_count"), cols.get("valid"),
                      cols.get("pregrasp"), cols.get("squeeze"), meta)


def object_dtype(ds: Dataset):
    n = max([len(s.object) for s in ds._shards] + [1])
    return f"<U{n}"


def open_dataset(root: str, verify: bool = True) -> Dataset:
    """Open a dataset directory lazily. verify: check each shard's sha256 when it is read."""
    return Dataset(root, read_manifest(root), verify=verify)


# ---------------------------------------------------------------------------------------------------------------------
# verify
# ---------------------------------------------------------------------------------------------------------------------
class VerifyReport:
    """Outcome of `verify`: ok, problems (one line each, naming the shard), notes, counts."""

    def __init__(self, root):
        self.root = root
        self.problems: list = []
        self.notes: list = []
        self.checked = 0
        self.expected = 0
        self.grasps = 0

    @property
    def ok(self) -> bool:
        return not self.problems

    def to_dict(self) -> dict:
        return {"dir": self.root, "ok": self.ok, "shards_checked": self.checked, "tasks": self.expected,
                "grasps": self.grasps, "problems": list(self.problems), "notes": list(self.notes)}

    def summary(self) -> str:
        if self.ok:
            return f"{self.root}: OK, {self.checked} shards of {self.expected} tasks, {self.grasps} grasps"
        return f"{self.root}: {len(self.problems)} problem(s)\n" + "\n".join(f"  {p}" for p in self.problems)


def verify(root: str, deep: bool = True) -> VerifyReport:
    """Check every shard's sha256 against the manifest, that every task has a shard, and (deep) that each shard
    reads and matches its manifest entry (hand, object, task, grasp count)."""
    root = os.fspath(root)
    rep = VerifyReport(root)
    try:
        m = read_manifest(root)
    except DatasetError as e:
        rep.problems.append(str(e))
        return rep
    shards = m.get("shards", {})
    tasks = m.get("tasks", [])
    rep.expected = len(tasks)
    by_task = {int(e["task"]): k for k, e in shards.items()}
    for t in tasks:
        if int(t["index"]) not in by_task:
            rep.problems.append(f"missing shard: {shard_name(t['index'], t['hand'], t['object'])} (task {t['index']}, "
                                f"{t['hand']} on {t['object']}, not generated; rerun the generate command)")
    mesh_hash: dict = {}
    for key in sorted(shards, key=lambda k: int(shards[k]["task"])):
        e = shards[key]
        path = os.path.join(root, e["file"])
        if not os.path.isfile(path):
            rep.problems.append(f"missing shard: {e['file']} (listed in the manifest, file not found)")
            continue
        digest = sha256_file(path)
        if digest != e.get("sha256"):
            rep.problems.append(f"corrupted shard: {e['file']} (sha256 {digest[:12]}... differs from the manifest's "
                                f"{str(e.get('sha256'))[:12]}...)")
            continue
        rep.checked += 1
        rep.grasps += int(e["counts"]["kept"])
        if deep:
            try:
                arrays, meta = read_npz(path)
            except Exception as ex:
                rep.problems.append(f"unreadable shard: {e['file']} ({ex})")
                continue
            want = (e["hand"], e["object"], int(e["task"]), int(e["counts"]["kept"]))
            got = (meta.get("hand"), meta.get("object"), int(meta.get("task", -1)), int(len(arrays.get("pose", []))))
            if want != got:
                rep.problems.append(f"inconsistent shard: {e['file']} holds {got}, manifest says {want}")
            h = meta.get("mesh_sha256")
            if h:
                prev = mesh_hash.setdefault(e["object"], (h, e["file"]))
                if prev[0] != h:
                    rep.problems.append(f"inconsistent shard: {e['file']} was made from a different mesh of "
                                        f"'{e['object']}' than {prev[1]}")
    listed = {os.path.normpath(e["file"]) for e in shards.values()}
    sdir = os.path.join(root, SHARD_DIR)
    if os.path.isdir(sdir):
        for fn in sorted(os.listdir(sdir)):
            rel = os.path.normpath(f"{SHARD_DIR}/{fn}")
            if fn.endswith(".npz") and not fn.startswith(".") and rel not in listed:
                rep.notes.append(f"unlisted file: {rel} (not in the manifest; a rerun adopts it if it belongs)")
    if not m.get("complete") and not rep.problems:
        rep.notes.append("manifest is marked incomplete")
    return rep
