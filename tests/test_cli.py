"""The command line: --help with examples everywhere, one-line user errors with exit status 2, --json output."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import warpgrasp as wg
from warpgrasp import cli
from warpgrasp.rotations import matrix_to_r6

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _commands():
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    return sub.choices


def _lines(err):
    """stderr lines, less the warning about a plugin that another part of the tree broke (not this test's topic)."""
    return [line for line in err.splitlines() if line.strip() and "its commands are unavailable" not in line]


def run_main(capsys, *argv):
    rc = cli.main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_every_command_has_help_with_an_example(capsys):
    rc, out, _ = run_main(capsys, "--help")
    assert rc == 0 and "examples:" in out
    commands = _commands()
    assert {"hands", "show-hand", "plan", "validate", "show", "render"} <= set(commands)
    for name in commands:
        rc, out, err = run_main(capsys, name, "--help")
        assert rc == 0, (name, err)
        assert "example" in out.lower() and f"warpgrasp {name}" in out, name


def test_every_command_has_json():
    for name, p in _commands().items():
        assert any("--json" in a.option_strings for a in p._actions), name


@pytest.mark.parametrize("argv, needle", [
    (["plan", "--hand", "no_such_hand", "--object", "can", "--out", "x.npz"], "unknown hand 'no_such_hand'"),
    (["show-hand", "no_such_hand", "--out", "x.glb"], "unknown hand"),
    (["plan", "--hand", "parallel_jaw", "--object", "missing_mesh.stl", "--out", "x.npz"], "object file not found"),
    (["render", "--hand", "parallel_jaw", "--object", "cube", "--grasps", "missing.npz", "--out", "g.png"],
     "grasp file not found"),
    (["show", "--hand", "parallel_jaw", "--object", "cube", "--grasps", "missing.npz", "--out", "v.html"],
     "grasp file not found"),
    (["validate", "--hand", "parallel_jaw", "--object", "cube", "--grasps", "missing.npz", "--report", "r.json"],
     "grasp file not found"),
    (["plan", "--hand", "parallel_jaw"], "required"),
    (["plan", "--hand", "parallel_jaw", "--object", "cube", "--out", "x.npz", "--num", "0"], "--num"),
    (["no-such-command"], "invalid choice"),
])
def test_user_errors_are_one_line_exit_2(capsys, tmp_path, monkeypatch, argv, needle):
    monkeypatch.chdir(tmp_path)
    rc, out, err = run_main(capsys, *argv)
    assert rc == 2, err
    lines = _lines(err)
    assert len(lines) == 1, err
    assert needle in lines[0] and "Traceback" not in err
    assert lines[0].startswith("warpgrasp")


def test_bad_grasp_file_and_wrong_hand(capsys, tmp_path):
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip file")
    rc, _, err = run_main(capsys, "render", "--hand", "parallel_jaw", "--object", "cube", "--grasps", str(junk),
                          "--out", str(tmp_path / "g.png"))
    assert rc == 2 and len(_lines(err)) == 1 and "not a warpgrasp grasp file" in err
    hand = wg.load_hand("parallel_jaw", device="cpu")
    pose = np.concatenate([[0, 0, 0.1], matrix_to_r6(np.eye(3)[None])[0], hand.open_q])[None]
    path = tmp_path / "pj.npz"
    wg.Grasps(hand.name, hand.dof_names, pose, np.zeros(1), {}, np.zeros(1), np.zeros(1, int), np.ones(1, bool)).save(path)
    rc, _, err = run_main(capsys, "show", "--hand", "ezgripper", "--object", "cube", "--grasps", str(path),
                          "--out", str(tmp_path / "v.html"))
    assert rc == 2 and len(_lines(err)) == 1 and "hand 'ezgripper'" in err


def test_internal_error_is_exit_1(capsys, monkeypatch):
    def boom(args):
        raise RuntimeError("synthetic failure")

    parser = cli.build_parser
    monkeypatch.setattr(cli, "build_parser", lambda: _patched(parser(), boom))
    rc, _, err = run_main(capsys, "hands")
    assert rc == 1 and "internal error" in err and "synthetic failure" in err and "Traceback" not in err


def test_ctrl_c_is_130(capsys, monkeypatch):
    def interrupt(args):
        raise KeyboardInterrupt

    parser = cli.build_parser
    monkeypatch.setattr(cli, "build_parser", lambda: _patched(parser(), interrupt))
    rc, _, err = run_main(capsys, "hands")
    assert rc == 130 and "interrupted" in err


def _patched(parser, func):
    _ = [p.set_defaults(func=func) for p in _commands_of(parser).values()]
    return parser


def _commands_of(parser):
    return next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction").choices


def test_json_outputs(capsys, tmp_path, monkeypatch):
    monkeypatch.setattr(wg, "list_hands", lambda: ["parallel_jaw", "ezgripper"])  # loading all 8 takes 10 s
    rc, out, _ = run_main(capsys, "hands", "--json")
    assert rc == 0
    rows = json.loads(out)
    assert [(r["name"], r["dof"]) for r in rows] == [("parallel_jaw", 1), ("ezgripper", 2)]

    rc, out, _ = run_main(capsys, "show-hand", "parallel_jaw", "--out", str(tmp_path / "pj.glb"), "--json")
    assert rc == 0 and json.loads(out)["dof"] == 1 and (tmp_path / "pj.glb").stat().st_size > 0

    grasps = tmp_path / "g.npz"
    rc, out, _ = run_main(capsys, "plan", "--hand", "parallel_jaw", "--object", "cube", "--num", "2", "--steps", "10",
                          "--seed", "0", "--device", "cpu", "--out", str(grasps), "--json")
    assert rc == 0, out
    summary = json.loads(out)
    assert summary["num_grasps"] == 2 and grasps.exists()

    rc, out, _ = run_main(capsys, "render", "--hand", "parallel_jaw", "--object", "cube", "--grasps", str(grasps),
                          "--top", "2", "--size", "64", "--out", str(tmp_path / "g.png"), "--json")
    assert rc == 0 and json.loads(out)["tiles"] == 2 and (tmp_path / "g.png").exists()

    rc, out, _ = run_main(capsys, "show", "--hand", "parallel_jaw", "--object", "cube", "--grasps", str(grasps),
                          "--out", str(tmp_path / "v.html"), "--json")
    assert rc == 0 and json.loads(out)["grasps"] == 2 and (tmp_path / "v.html").exists()


def test_plan_validate_marks_held_grasps_valid(capsys, tmp_path):
    out_file = tmp_path / "held.npz"
    rc, out, _ = run_main(capsys, "plan", "--hand", "parallel_jaw", "--object", "cube", "--num", "4", "--steps", "60",
                          "--seed", "0", "--device", "cpu", "--validate", "--out", str(out_file), "--json")
    assert rc == 0, out
    summary = json.loads(out)
    assert summary["valid_rule"] == "shake" and summary["validation"]["protocol"] == "dexgraspbench"
    g = wg.Grasps.load(str(out_file))
    assert summary["num_valid"] == int(g.valid.sum()) == summary["validation"]["num_held"]
    assert np.array_equal(g.valid, (g.terms["gate"] > 0) & (g.terms["held"] == 1.0))
    assert summary["validation"]["num_relaxed"] == int(np.sum(~g.valid | (g.terms["relaxed"] > 0)))  # second chance
    rc, out, _ = run_main(capsys, "plan", "--hand", "parallel_jaw", "--object", "cube", "--num", "4", "--steps", "60",
                          "--seed", "0", "--device", "cpu", "--validate", "--no-relax-failures",
                          "--out", str(out_file), "--json")
    assert rc == 0 and "num_relaxed" not in json.loads(out)["validation"]
    assert not (wg.Grasps.load(str(out_file)).terms["relaxed"] > 0).any()


def test_module_entry_point_from_checkout(tmp_path):
    env = dict(os.environ, PYTHONPATH=ROOT)
    r = subprocess.run([sys.executable, "-m", "warpgrasp.cli", "show-hand", "no_such_hand", "--out", "x.glb"],
                       capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120)
    assert r.returncode == 2 and r.stdout == ""
    assert len(_lines(r.stderr)) == 1 and "unknown hand" in r.stderr, r.stderr
