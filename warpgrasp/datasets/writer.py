"""Safe writes: shards (workers) and the manifest (driver only).

Every file is written to a temporary name and renamed (`warpgrasp.io.atomic_write`), so a reader or a rerun
never sees half a file. Order per task: the worker writes its shard, then the driver adds it to the manifest and
rewrites the manifest. A job killed between the two leaves a complete shard that the manifest does not list yet;
the next run of the same command adopts it (its metadata names the task and the settings hash) instead of
recomputing it. A listed shard whose checksum no longer matches is recomputed.
"""

from __future__ import annotations

import os
import time

from .format import (FORMAT_NAME, MANIFEST, SCHEMA_VERSION, SHARD_DIR, DatasetError, dumps, read_manifest, read_npz,
                     sha256_bytes, sha256_file, write_json, write_npz)

__all__ = ["DatasetWriter", "write_shard", "config_hash"]


def config_hash(config: dict) -> str:
    """sha256 of the settings that decide a dataset's content (hands, objects, options, seeds, counts, keep)."""
    return sha256_bytes(dumps(config, sort_keys=True).encode())


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")


def write_shard(root: str, task: dict, arrays: dict, meta: dict) -> dict:
    """Write one task's shard atomically; returns its manifest entry (file, sha256, bytes, counts, ...)."""
    path = os.path.join(root, task["file"])
    write_npz(path, arrays, meta)
    return shard_entry(root, task["file"], meta)


def shard_entry(root: str, rel: str, meta: dict) -> dict:
    path = os.path.join(root, rel)
    return {"file": rel, "sha256": sha256_file(path), "bytes": os.path.getsize(path), "task": int(meta["task"]),
            "hand": meta["hand"], "object": meta["object"], "seed": int(meta["seed"]), "counts": dict(meta["counts"])}


class DatasetWriter:
    """The driver's view of an output directory: which tasks are done, and the manifest it rewrites."""

    def __init__(self, root: str, manifest_base: dict, tasks: list):
        self.root = os.fspath(root)
        self.base = manifest_base  # hands, objects, options, seeds, generation, config, config_sha256
        self.tasks = tasks
        self.shards: dict = {}
        self.failed: dict = {}
        self.seconds: dict = {}
        self.created = _now()
        self.adopted = 0
        self.redo = 0

    # -- resume ------------------------------------------------------------------------------------------------
    def resume(self) -> set:
        """Load an existing manifest and shards; returns the task indices already done. Refuses a directory that
        holds a dataset made with other settings."""
        os.makedirs(self.root, exist_ok=True)
        self._remove_stale_temporaries()
        want = self.base["config_sha256"]
        old, corrupted = None, set()
        if os.path.isfile(os.path.join(self.root, MANIFEST)):
            old = read_manifest(self.root)
            if old.get("config_sha256") != want:
                diff = _diff(old.get("config", {}), self.base["config"])
                raise DatasetError(f"{self.root} holds a dataset made with other settings ({diff}); use another --out "
                                   f"or the same command as before")
            self.created = old.get("created", self.created)
            for name, o in old.get("objects", {}).items():  # facts workers reported (mesh hash, samples)
                cur = self.base["objects"].get(name)
                if cur is not None:
                    for k, v in o.items():
                        if cur.get(k) is None and v is not None:
                            cur[k] = v
            for key, e in old.get("shards", {}).items():
                p = os.path.join(self.root, e["file"])
                if os.path.isfile(p) and sha256_file(p) == e["sha256"]:
                    self.shards[int(e["task"])] = e
                    self.seconds[int(e["task"])] = old.get("seconds", {}).get(str(e["task"]))
                else:
                    self.redo += 1
                    corrupted.add(int(e["task"]))
        by_index = {int(t["index"]): t for t in self.tasks}
        for idx, t in by_index.items():  # shards written after the last manifest update (killed job)
            if idx in self.shards or idx in corrupted:  # a shard that fails its manifest sha256 is never adopted
                continue
            p = os.path.join(self.root, t["file"])
            if not os.path.isfile(p):
                continue
            try:
                _, meta = read_npz(p)
            except Exception:
                continue  # unreadable: recomputed
            if meta.get("config_sha256") == want and int(meta.get("task", -1)) == idx:
                self.shards[idx] = shard_entry(self.root, t["file"], meta)
                self.adopted += 1
        for k in list(self.shards):
            if k not in by_index:
                del self.shards[k]
        return set(self.shards)

    def _remove_stale_temporaries(self) -> None:
        """Temporary files a killed job left behind (atomic_write names them .<name>.<pid>.tmp.<ext>)."""
        for folder in (self.root, os.path.join(self.root, SHARD_DIR)):
            if not os.path.isdir(folder):
                continue
            for fn in os.listdir(folder):
                if fn.startswith(".") and ".tmp." in fn:
                    try:
                        os.remove(os.path.join(folder, fn))
                    except OSError:
                        pass

    # -- updates -----------------------------------------------------------------------------------------------
    def add(self, entry: dict, seconds: float | None = None, extra: dict | None = None) -> None:
        idx = int(entry["task"])
        self.shards[idx] = entry
        self.failed.pop(idx, None)
        if seconds is not None:
            self.seconds[idx] = round(float(seconds), 3)
        if extra:  # per-object facts reported by workers (mesh hash)
            obj = self.base["objects"].get(entry["object"])
            if obj is not None:
                for k, v in extra.items():
                    if obj.get(k) is None:
                        obj[k] = v

    def fail(self, index: int, message: str) -> None:
        self.failed[int(index)] = message

    def counts(self) -> dict:
        c = {"tasks": len(self.tasks), "shards": len(self.shards), "failed": len(self.failed),
             "planned": 0, "valid": 0, "success": 0, "kept": 0}
        for e in self.shards.values():
            for k in ("planned", "valid", "success", "kept"):
                c[k] += int(e["counts"].get(k, 0))
        return c

    def manifest(self, complete: bool | None = None) -> dict:
        if complete is None:
            complete = len(self.shards) == len(self.tasks)
        shards = {f"{i:06d}": self.shards[i] for i in sorted(self.shards)}
        m = {"format": FORMAT_NAME, "schema_version": SCHEMA_VERSION, **self.base, "created": self.created,
             "updated": _now(), "complete": bool(complete), "counts": self.counts(), "tasks": self.tasks,
             "shards": shards, "failed": {str(k): v for k, v in sorted(self.failed.items())},
             "seconds": {str(k): v for k, v in sorted(self.seconds.items()) if v is not None}}
        return m

    def flush(self, complete: bool | None = None) -> dict:
        """Rewrite manifest.json atomically with what is done now."""
        m = self.manifest(complete)
        write_json(os.path.join(self.root, MANIFEST), m)
        return m


def _diff(old: dict, new: dict) -> str:
    keys = sorted(set(old) | set(new))
    changed = [k for k in keys if dumps(old.get(k), sort_keys=True) != dumps(new.get(k), sort_keys=True)]
    return "differs in: " + ", ".join(changed) if changed else "settings hash differs"
