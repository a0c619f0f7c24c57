"""Shared helpers: atomic writes and numpy-aware JSON (warpgrasp.io), the options base (warpgrasp.option_base)."""

import json
import os
from dataclasses import dataclass

import numpy as np
import pytest

from warpgrasp.errors import OptionsError
from warpgrasp.io import NumpyJSONEncoder, atomic_write, dump_json, dumps_json, json_default
from warpgrasp.option_base import Options, check_nonnegative, check_numbers, check_positive, check_within


def test_atomic_write_replaces_whole_files_and_cleans_up_after_a_failure(tmp_path):
    path = tmp_path / "sub" / "out.txt"
    atomic_write(path, lambda tmp: open(tmp, "w").write("first"))
    assert path.read_text() == "first"

    def broken(tmp):
        with open(tmp, "w") as f:
            f.write("half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        atomic_write(path, broken)
    assert path.read_text() == "first"  # the old file is untouched
    assert os.listdir(path.parent) == ["out.txt"]  # and no temporary file is left behind


def test_numpy_values_encode_as_plain_json(tmp_path):
    obj = {"a": np.arange(3), "f": np.float32(0.5), "i": np.int64(7), "b": np.bool_(True), "t": (1, 2)}
    want = {"a": [0, 1, 2], "f": 0.5, "i": 7, "b": True, "t": [1, 2]}
    assert json.loads(dumps_json(obj)) == want
    assert json.loads(json.dumps(obj, default=json_default)) == want
    assert json.loads(json.dumps(obj, cls=NumpyJSONEncoder)) == want
    dump_json(obj, tmp_path / "x.json")
    text = (tmp_path / "x.json").read_text()
    assert text.endswith("\n") and json.loads(text) == want


@dataclass(frozen=True)
class _Example(Options):
    steps: int = 10
    rate: float = 0.5
    margin: float = 0.0
    name: str = "x"

    def __post_init__(self):
        check_numbers(self, skip=("name",), allow_bool=False)
        check_positive(self, ["steps"])
        check_nonnegative(self, ["margin"])
        check_within(self, ["rate"])


def test_options_base_replace_to_dict_and_checks():
    o = _Example()
    assert o.to_dict() == {"steps": 10, "rate": 0.5, "margin": 0.0, "name": "x"}
    assert o.replace(steps=3).steps == 3 and o.steps == 10
    with pytest.raises(OptionsError, match=r"unknown _Example fields \['nope'\]"):
        o.replace(nope=1)
    with pytest.raises(OptionsError, match=r"_Example.steps must be > 0, got 0"):
        o.replace(steps=0)  # replace validates again
    with pytest.raises(OptionsError, match=r"_Example.margin must be >= 0, got -1"):
        _Example(margin=-1)
    with pytest.raises(OptionsError, match=r"_Example.rate must be within \[0, 1\], got 2"):
        _Example(rate=2)
    with pytest.raises(OptionsError, match=r"_Example.steps must be a number, got True"):
        _Example(steps=True)
    with pytest.raises(OptionsError, match=r"_Example.rate must be a number, got nan"):
        _Example(rate=float("nan"))


def test_every_options_class_shares_the_base():
    import warpgrasp as wg
    from warpgrasp.gendex.options import FitOptions

    for cls in (wg.PlanOptions, FitOptions):
        assert issubclass(cls, Options)
        with pytest.raises(OptionsError, match=f"unknown {cls.__name__} fields"):
            cls().replace(no_such_field=1)
        assert cls(**cls().to_dict()) == cls()


def test_grasps_replace_rows_takes_only_those_rows():
    """Grasps.replace_rows: the named rows come from the other grasps in every field and shared term, the rest and
    the metadata stay; the original is not modified; a term the other lacks is dropped."""
    from warpgrasp.grasps import Grasps

    def grasps(n, fill, terms):
        return Grasps("h", ("j",), np.full((n, 10), fill), np.full(n, fill), {t: np.full(n, fill) for t in terms},
                      np.full(n, fill), np.full(n, int(fill)), np.full(n, fill > 0), np.full((n, 10), fill),
                      np.full((n, 10), fill), {"k": 1})

    base, other = grasps(4, 0.0, ("a", "b")), grasps(2, 7.0, ("a",))
    out = base.replace_rows(np.array([3, 1]), other)
    for field in ("pose", "energy", "penetration_mm", "contact_count", "valid", "pregrasp", "squeeze"):
        got = np.asarray(getattr(out, field), float).reshape(4, -1)[:, 0]
        want = np.array([0, 7, 0, 7]) * (1 if field != "valid" else 1 / 7)
        np.testing.assert_array_equal(got, want, err_msg=field)
        assert not np.asarray(getattr(base, field)).any(), field
    np.testing.assert_array_equal(out.terms["a"], [0, 7, 0, 7])
    assert set(out.terms) == {"a"} and out.metadata == {"k": 1}
