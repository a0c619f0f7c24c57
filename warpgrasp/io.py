"""File output shared by every writer: atomic replacement and the numpy-aware JSON encoding of metadata."""

from __future__ import annotations

import json
import os

import numpy as np

__all__ = ["atomic_write", "json_default", "NumpyJSONEncoder", "dumps_json", "dump_json"]


def atomic_write(path: str, write) -> None:
    """Call write(tmp_path), then rename onto path, so readers never see a half-written file.

    The temporary file sits beside `path` (same filesystem, so the rename is atomic) and is named
    `.<name>.<pid>.tmp<ext>`; it is removed when `write` raises.
    """
    path = os.fspath(path)
    if os.path.isdir(path):
        raise IsADirectoryError(f"{path} is a folder; give the path of a file to write")
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    base, ext = os.path.splitext(os.path.basename(path))
    tmp = os.path.join(folder, f".{base}.{os.getpid()}.tmp{ext}")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def json_default(o):
    """`default=` hook of json.dumps: numpy arrays -> lists, numpy scalars -> Python numbers, tuples -> lists,
    anything else -> str(o)."""
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    if isinstance(o, tuple):
        return list(o)
    return str(o)


class NumpyJSONEncoder(json.JSONEncoder):
    """json.JSONEncoder that encodes what `json_default` does (for `json.dumps(obj, cls=NumpyJSONEncoder)`)."""

    def default(self, o):
        return json_default(o)


def dumps_json(obj, **kw) -> str:
    """json.dumps with the numpy-aware encoder; keyword arguments go to json.dumps."""
    return json.dumps(obj, default=json_default, **kw)


def dump_json(obj, path: str, indent: int | None = 1, sort_keys: bool = False) -> None:
    """Write obj as JSON (numpy-aware, newline-terminated) to path, atomically."""
    text = dumps_json(obj, indent=indent, sort_keys=sort_keys) + "\n"

    def write(tmp):
        with open(tmp, "w") as f:
            f.write(text)

    atomic_write(path, write)
