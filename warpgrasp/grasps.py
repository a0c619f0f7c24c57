"""Grasps: a batch of grasp vectors with their energies, checks and metadata; saved as .npz + JSON metadata."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field, replace

import numpy as np

from .errors import GraspFileError
from .io import atomic_write, json_default  # atomic_write re-exported: older callers import it from here

__all__ = ["Grasps"]

FORMAT_VERSION = 1
# the per-grasp arrays (one row per grasp) besides terms; subset and replace_rows map every one of them
ROW_FIELDS = ("pose", "energy", "penetration_mm", "contact_count", "valid", "pregrasp", "squeeze")


@dataclass
class Grasps:
    """B grasps of one hand on one object (object frame, m / rad). Layout of `pose`: README "Grasp vector layout".

    pose: float64 [B, 9 + dof]; energy: float64 [B] total energy (lower is better); terms: name -> float64 [B]
    per-term energies; penetration_mm: float64 [B] deepest hand-object interpenetration; contact_count: int [B]
    hand samples within the contact distance; valid: bool [B] passed the final check; pregrasp / squeeze:
    [B, 9 + dof] approach and closing targets for simulation and execution (None when not computed).
    """

    hand_name: str
    dof_names: tuple
    pose: np.ndarray
    energy: np.ndarray | None = None
    terms: dict = field(default_factory=dict)
    penetration_mm: np.ndarray | None = None
    contact_count: np.ndarray | None = None
    valid: np.ndarray | None = None
    pregrasp: np.ndarray | None = None
    squeeze: np.ndarray | None = None
    metadata: dict = field(default_factory=dict)

    def __post_init__(self):
        self.pose = np.atleast_2d(np.asarray(self.pose, dtype=np.float64))
        if self.pose.ndim != 2:
            raise GraspFileError(f"grasp poses have shape {self.pose.shape}; they must be [B, 9 + dof]")
        B, D = self.pose.shape
        if D != 9 + len(self.dof_names):
            raise GraspFileError(f"grasp poses have {D} columns; hand '{self.hand_name}' with {len(self.dof_names)} "
                                 f"joints needs {9 + len(self.dof_names)}")
        for key in ("energy", "penetration_mm", "contact_count", "valid"):
            v = getattr(self, key)
            if v is not None and len(v) != B:
                raise GraspFileError(f"'{key}' has {len(v)} entries for {B} grasps")
        for key in ("pregrasp", "squeeze"):  # save() would write a file that load() refuses
            v = getattr(self, key)
            if v is not None and np.shape(v) != (B, D):
                raise GraspFileError(f"'{key}' has shape {np.shape(v)}; it must match the poses' {(B, D)}")
        for k, v in self.terms.items():
            if np.ndim(v) < 1 or len(v) != B:
                raise GraspFileError(f"term '{k}' has shape {np.shape(v)}; it needs one entry per grasp ({B})")

    def __len__(self) -> int:
        return len(self.pose)

    @property
    def translation(self) -> np.ndarray:
        return self.pose[:, :3]

    @property
    def rotation(self) -> np.ndarray:
        from .rotations import r6_to_matrix

        return r6_to_matrix(self.pose[:, 3:9])

    @property
    def joints(self) -> np.ndarray:
        return self.pose[:, 9:]

    def subset(self, index) -> "Grasps":
        """The grasps picked by an index array or boolean mask, same metadata."""
        def pick(a):
            return None if a is None else np.asarray(a)[index]

        return replace(self, terms={k: pick(v) for k, v in self.terms.items()}, metadata=dict(self.metadata),
                       **{f: pick(getattr(self, f)) for f in ROW_FIELDS})

    def replace_rows(self, rows, other: "Grasps") -> "Grasps":
        """These grasps with rows `rows` (index array) taken from `other` (one grasp per row); the metadata stays
        this one's, terms that `other` lacks are dropped."""
        def put(a, b):
            if a is None:
                return None
            a = np.array(a, copy=True)
            a[rows] = b
            return a

        terms = {k: put(v, other.terms[k]) for k, v in self.terms.items() if k in other.terms}
        return replace(self, terms=terms, metadata=dict(self.metadata),
                       **{f: put(getattr(self, f), getattr(other, f)) for f in ROW_FIELDS})

    def valid_only(self) -> "Grasps":
        return self if self.valid is None else self.subset(np.flatnonzero(self.valid))

    def sort_order(self) -> np.ndarray:
        """Row order of sorted(): valid grasps first, each group by ascending energy (identity without energies)."""
        if self.energy is None:
            return np.arange(len(self))
        key = self.energy if self.valid is None else np.where(self.valid, 0, 1) * 1e30 + np.nan_to_num(self.energy, nan=1e29)
        return np.argsort(key, kind="stable")

    def sorted(self) -> "Grasps":
        """Valid grasps first, each group by ascending energy."""
        return self if self.energy is None else self.subset(self.sort_order())

    def save(self, path: str) -> None:
        """Write `path` (.npz) atomically: arrays plus a JSON `metadata` entry."""
        arrays = {"pose": self.pose}
        for key in ("energy", "penetration_mm", "contact_count", "valid", "pregrasp", "squeeze"):
            if getattr(self, key) is not None:
                arrays[key] = np.asarray(getattr(self, key))
        for k, v in self.terms.items():
            arrays[f"term_{k}"] = np.asarray(v)
        meta = {"format_version": FORMAT_VERSION, "hand_name": self.hand_name, "dof_names": list(self.dof_names),
                **self.metadata}
        arrays["metadata"] = np.array(json.dumps(meta, default=json_default))

        def write(tmp):
            with open(tmp, "wb") as f:
                np.savez_compressed(f, **arrays)

        atomic_write(path, write)

    @staticmethod
    def load(path: str, hand=None) -> "Grasps":
        """Read a file written by `save`; with `hand`, check it belongs to that hand (name and joints)."""
        path = os.fspath(path)
        if not os.path.isfile(path):
            raise GraspFileError(f"grasp file not found: {path}")
        if hand is not None and not hasattr(hand, "pose_size"):
            raise GraspFileError(f"hand must be a HandModel (wg.load_hand(...)), got {type(hand).__name__} {hand!r}")
        try:
            data = np.load(path, allow_pickle=False)
            meta = json.loads(str(data["metadata"]))
            pose = data["pose"]
        except Exception as e:
            raise GraspFileError(f"{path}: not a warpgrasp grasp file ({e})") from e
        if not isinstance(meta, dict):
            raise GraspFileError(f"{path}: not a warpgrasp grasp file (metadata is a {type(meta).__name__}, not a mapping)")
        if pose.dtype.kind not in "fiu":
            raise GraspFileError(f"{path}: 'pose' holds {pose.dtype} values; grasp poses must be numbers")
        if pose.ndim != 2:
            raise GraspFileError(f"{path}: 'pose' has shape {tuple(pose.shape)}; grasp poses must be [B, 9 + dof]")
        version = meta.get("format_version", FORMAT_VERSION)
        if isinstance(version, bool) or not isinstance(version, int) or version > FORMAT_VERSION:
            raise GraspFileError(f"{path}: grasp file format {version!r}; this warpgrasp reads format "
                                 f"{FORMAT_VERSION} and older (a newer warpgrasp wrote it? upgrade)")
        B = len(pose)
        try:  # every other array: numbers, one entry per grasp (a file edited by hand or another tool)
            for k in data.files:
                if k == "metadata" or k == "pose":
                    continue
                a = data[k]
                if a.dtype.kind not in "fiub" or a.ndim < 1 or len(a) != B:
                    raise GraspFileError(f"{path}: '{k}' has shape {tuple(a.shape)} and dtype {a.dtype}; every "
                                         f"array needs one number row per grasp ({B})")
        except GraspFileError:
            raise
        except Exception as e:
            raise GraspFileError(f"{path}: not a warpgrasp grasp file ({e})") from e
        dof_names = tuple(meta.get("dof_names", ()))
        if hand is not None:
            if pose.ndim != 2 or pose.shape[1] != hand.pose_size:
                raise GraspFileError(f"{path}: grasps have {pose.shape[-1]} columns, hand '{hand.name}' needs "
                                     f"{hand.pose_size}; the file is for hand '{meta.get('hand_name')}'")
            if dof_names and dof_names != tuple(hand.dof_names):
                raise GraspFileError(f"{path}: joint names differ from hand '{hand.name}' "
                                     f"(file is for '{meta.get('hand_name')}')")
            dof_names = tuple(hand.dof_names)
        get = (lambda k: data[k] if k in data.files else None)
        terms = {k[5:]: data[k] for k in data.files if k.startswith("term_")}
        rest = {k: v for k, v in meta.items() if k not in ("hand_name", "dof_names", "format_version")}
        return Grasps(meta.get("hand_name", ""), dof_names, pose, get("energy"), terms, get("penetration_mm"),
                      get("contact_count"), get("valid"), get("pregrasp"), get("squeeze"), rest)

