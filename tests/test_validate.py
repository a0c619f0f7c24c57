"""Shake-test validator, physics relaxation and `warpgrasp validate` (CPU, MuJoCo C backend), default protocol
("dexgraspbench") unless a test names another; tests/test_sim_protocols.py holds the protocol rules.

Grasps are built by hand for the shipped parallel jaw (Panda gripper, hands/parallel_jaw/hand.urdf): fingers slide
along the wrist's y axis, q = panda_finger_joint1 = half opening (m; the inner pad faces sit at y = +-q), closed at
q = 0; the pads span z = 0.094..0.113 m in the wrist frame and the TCP is at z = 0.1034 m. With the identity
rotation and the wrist at (0, 0, -0.1034) the pads are centred on the 5 cm cube (faces at y = +-0.025).
"""

import argparse
import json
import os

import numpy as np
import pytest

import warpgrasp as wg
from warpgrasp.errors import GraspFileError, OptionsError
from warpgrasp.grasps import Grasps
from warpgrasp.sim import SimOptions, ValidationReport, relax, validate
from warpgrasp.sim.scene import object_collision_parts

TCP_Z = 0.1034
HALF = 0.025  # cube half size


def jaw_grasp(q=HALF, back=0.0):
    """Jaw centred on the cube, fingers across the +-y faces at half opening q; `back` m along -approach."""
    return np.array([0.0, 0.0, -TCP_Z - back, 1, 0, 0, 0, 1, 0, q])


@pytest.fixture(scope="module")
def report(jaw, cube):
    """One run for several tests: [held, 5 cm away, sunk 1 cm]."""
    poses = np.stack([jaw_grasp(), jaw_grasp(back=0.05), jaw_grasp(q=HALF - 0.01)])
    return validate(jaw, cube, poses, device="cpu")


def test_jaw_grasp_holds_in_all_six_directions(report):
    assert isinstance(report, ValidationReport)
    assert report.backend == "mujoco_cpu" and report.device == "cpu"
    assert report.object_collision == "convex hull"  # the cube is convex
    assert bool(report.success[0])
    assert np.all(report.drift[0] < 0.002), report.drift[0]  # far below the 2 cm limit
    assert np.all(report.rotation[0] < 0.05)
    assert report.settle_drift[0] < 1e-3
    assert report.contact_count[0] >= 2  # both pads touch
    # squeezed: the fingers ended at or a little inside the faces (MuJoCo's soft contacts)
    assert HALF - 0.004 < report.settled_q[0, 0] <= HALF + 1e-4


def test_jaw_far_from_box_fails(report, jaw, cube):
    assert not bool(report.success[1])
    assert report.contact_count[1] == 0 and report.failure[1] == "no contact"
    # the pushes themselves, run without early exit under the GenDexGrasp protocol: nothing holds the object,
    # so a 0.5 m/s^2 push for 0.5 s moves it 6.25 cm
    far = validate(jaw, cube, jaw_grasp(back=0.05)[None], device="cpu",
                   options=SimOptions(protocol="gendexgrasp", early_exit=False))
    assert far.protocol == "gendexgrasp" and not far.success[0]
    assert np.max(far.drift[0]) == pytest.approx(0.0625, abs=0.003)


def test_penetration_of_sunk_grasp(report):
    # the deepest hand-object contact of MuJoCo at the grasp pose
    assert report.penetration_mm[0] < 0.5
    assert report.penetration_mm[1] == pytest.approx(0.0, abs=1e-6)
    assert report.penetration_mm[2] == pytest.approx(10.0, abs=1.5)
    assert report.max_penetration_mm == pytest.approx(report.penetration_mm[2])
    assert report.num_grasps == 3 and report.num_success == int(report.success.sum())
    assert report.success_rate == pytest.approx(report.num_success / 3)


def test_same_inputs_same_report(jaw, cube):
    poses = np.stack([jaw_grasp(), jaw_grasp(q=HALF - 0.003), jaw_grasp(back=0.05)])
    g = Grasps(jaw.name, jaw.dof_names, poses)
    a = validate(jaw, cube, g, device="cpu").to_dict()
    b = validate(jaw, cube, poses, device="cpu", options=SimOptions(threads=1)).to_dict()
    for d in (a, b):
        d.pop("seconds"), d.pop("grasps_per_second"), d["options"].pop("threads")
    assert a == b


def test_relax_reduces_penetration(jaw, cube):
    poses = np.stack([jaw_grasp(q=HALF - 0.003), jaw_grasp(q=HALF - 0.01)])
    before = validate(jaw, cube, poses, device="cpu").penetration_mm
    out = relax(jaw, cube, Grasps(jaw.name, jaw.dof_names, poses))
    assert isinstance(out, Grasps) and out.pose.shape == poses.shape
    np.testing.assert_array_equal(out.pose[:, :9], poses[:, :9])  # the wrist stays
    assert np.all(out.pose[:, 9] > poses[:, 9])  # fingers opened
    assert np.all(out.penetration_mm < 0.25 * before), (before, out.penetration_mm)
    assert out.metadata["relax"]["max_object_motion_m"] < 1e-4  # the object is fixed
    assert out.contact_count is not None and len(out.valid) == 2


def test_report_json_has_required_keys(report, tmp_path):
    path = tmp_path / "sub" / "report.json"
    report.save_json(str(path))
    d = json.loads(path.read_text())
    assert d["protocol"] == "dexgraspbench" and d["options"]["protocol"] == "dexgraspbench"
    for key in ("success_rate", "num_grasps", "num_success", "mean_penetration_mm", "max_penetration_mm",
                "diversity_rad", "seconds", "grasps_per_second", "device", "grasps"):
        assert key in d, key
    assert len(d["grasps"]) == 3
    g0 = d["grasps"][0]
    assert g0["success"] is True and len(g0["drift"]) == 6 and len(g0["rotation"]) == 6
    assert set(g0) >= {"settle_drift", "contact_count", "penetration_mm", "settled_q", "failure"}
    assert g0["failure"] == "" and d["grasps"][1]["failure"] == "no contact"
    assert not [f for f in os.listdir(path.parent) if f.endswith(".tmp.json")]  # atomic write left nothing


def test_bad_inputs(jaw, cube):
    with pytest.raises(GraspFileError):
        validate(jaw, cube, np.zeros((2, 7)))
    with pytest.raises(OptionsError):
        SimOptions(backend="bullet")
    with pytest.raises(OptionsError):
        SimOptions(max_drift=0)
    empty = validate(jaw, cube, np.zeros((0, jaw.pose_size)))
    assert empty.num_grasps == 0 and empty.to_dict()["grasps"] == []


def test_nonconvex_object_is_decomposed():
    import trimesh

    ring = wg.load_object(trimesh.creation.annulus(r_min=0.02, r_max=0.04, height=0.02, sections=24),
                          device="cpu")
    parts, what = object_collision_parts(ring, SimOptions(decomposition_resolution=20000))
    assert what.startswith("convex decomposition (") and len(parts) > 1
    assert what == f"convex decomposition ({len(parts)} parts)"


def test_cli_validate_end_to_end(jaw, tmp_path, capsys):
    from warpgrasp import cli

    grasp_file = str(tmp_path / "grasps.npz")
    Grasps(jaw.name, jaw.dof_names, np.stack([jaw_grasp(), jaw_grasp(back=0.05)])).save(grasp_file)
    report_file = str(tmp_path / "report.json")
    rc = cli.main(["validate", "--hand", "parallel_jaw", "--object", "cube", "--grasps", grasp_file,
                   "--report", report_file, "--device", "cpu", "--json"])
    assert rc == 0
    line = capsys.readouterr().out.strip()
    assert "\n" not in line
    summary = json.loads(line)
    assert summary["num_grasps"] == 2 and summary["num_success"] == 1
    assert summary["protocol"] == "dexgraspbench"
    d = json.loads(open(report_file).read())
    assert [g["success"] for g in d["grasps"]] == [True, False]
    # a grasp file of another hand: one line on stderr, exit status 2
    rc = cli.main(["validate", "--hand", "barrett", "--object", "cube", "--grasps", grasp_file,
                   "--report", report_file])
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("warpgrasp validate: error:") and "\n" not in err

    from warpgrasp.sim.cli import register

    p = argparse.ArgumentParser()
    register(p.add_subparsers(dest="command"))
    args = p.parse_args(["validate", "--hand", "parallel_jaw", "--object", "cube", "--grasps", grasp_file,
                         "--report", report_file, "--protocol", "gendexgrasp"])
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert "1/2 grasps hold" in out and "gendexgrasp" in out
    assert json.loads(open(report_file).read())["protocol"] == "gendexgrasp"
    # --push-time shortens every push window; the same firm grasp still holds, the report records the window
    args = p.parse_args(["validate", "--hand", "parallel_jaw", "--object", "cube", "--grasps", grasp_file,
                         "--report", report_file, "--push-time", "1.0"])
    assert args.func(args) == 0
    d = json.loads(open(report_file).read())
    assert d["options"]["push_time"] == 1.0 and [g["success"] for g in d["grasps"]] == [True, False]
    assert d["options"]["steady_exit"] is True  # the default
    # --full-windows: every window runs to its end; the same verdicts
    args = p.parse_args(["validate", "--hand", "parallel_jaw", "--object", "cube", "--grasps", grasp_file,
                         "--report", report_file, "--full-windows"])
    assert args.func(args) == 0
    d = json.loads(open(report_file).read())
    assert d["options"]["steady_exit"] is False and [g["success"] for g in d["grasps"]] == [True, False]


@pytest.mark.skipif(not (os.environ.get("WARPGRASP_SLOW") or __import__("warp").get_cuda_device_count() > 0),
                    reason="mujoco_warp on the Warp CPU device compiles for minutes; set WARPGRASP_SLOW=1")
def test_mujoco_warp_agrees_with_c(jaw, cube):
    """The same verdict, failure and settled joints from MuJoCo C and mujoco_warp (Warp's CPU device without a
    GPU) on held, empty, sunk, caging and loose grasps under the default protocol."""
    import warp as wp

    dev = "cuda:0" if wp.get_cuda_device_count() > 0 else "cpu"
    poses = np.stack([jaw_grasp(), jaw_grasp(back=0.05), jaw_grasp(q=HALF - 0.015), jaw_grasp(q=HALF + 0.005),
                      jaw_grasp(q=HALF - 0.002)])
    opt = SimOptions(push_time=0.4)  # shorter windows keep the Warp CPU run short; both backends use them
    c = validate(jaw, cube, poses, device="cpu", options=opt)
    w = validate(jaw, cube, poses, device=dev, options=opt.replace(backend="mujoco_warp", worlds=30))
    assert w.backend == "mujoco_warp" and c.backend == "mujoco_cpu"
    np.testing.assert_array_equal(c.success, w.success)
    assert list(c.failure) == list(w.failure)
    np.testing.assert_allclose(c.penetration_mm, w.penetration_mm, atol=0.05)
    ok = np.isfinite(c.settled_q[:, 0])
    np.testing.assert_allclose(c.settled_q[ok], w.settled_q[ok], atol=5e-4)
    np.testing.assert_array_equal(c.contact_count > 0, w.contact_count > 0)


def test_warp_queue_schedule_matches_c(jaw, cube):
    """One world per grasp, the directions in turn and finished worlds refilled (warp_schedule="queue", Warp's CPU
    device without a GPU), with 3 worlds for 5 grasps so that worlds take a second grasp: the same failures,
    contacts, settled joints and push drifts as MuJoCo C, under the default protocol with steady exit (both
    backends) and under the GenDexGrasp protocol with full windows."""
    poses = np.stack([jaw_grasp(), jaw_grasp(q=HALF - 0.015), jaw_grasp(q=HALF + 0.005), jaw_grasp(q=HALF - 0.002),
                      jaw_grasp(q=HALF + 0.015)])
    for opt in (SimOptions(), SimOptions(protocol="gendexgrasp", push_time=0.05, steady_exit=False)):
        c = validate(jaw, cube, poses, device="cpu", options=opt)
        w = validate(jaw, cube, poses, device="cpu",
                     options=opt.replace(backend="mujoco_warp", warp_schedule="queue", worlds=3))
        assert w.backend == "mujoco_warp" and list(c.failure) == list(w.failure)
        assert c.success[0] and c.success[3] and not c.success[4]
        np.testing.assert_array_equal(c.contact_count, w.contact_count)
        ok = np.isfinite(c.settled_q[:, 0])
        np.testing.assert_allclose(c.settled_q[ok], w.settled_q[ok], atol=5e-4)
        np.testing.assert_allclose(c.drift[c.success], w.drift[w.success], atol=1e-3)
        np.testing.assert_array_equal(np.isnan(c.drift), np.isnan(w.drift))


def test_warp_stepper_buffers_outlive_calls():
    """Arrays an `after` callback writes come from the stepper (a captured CUDA graph keeps their addresses): the
    same array on every call, and the graphs recorded again when one must be remade."""
    import warp as wp

    from warpgrasp.sim.steppers import WarpStepper

    s = object.__new__(WarpStepper)  # no model needed for the buffers
    s.wp, s.scene, s.graphs, s.buffers = wp, type("S", (), {"device": "cpu"})(), {(1, "track"): "graph"}, {}
    a = s.buffer("drift", 12)
    assert s.buffer("drift", 12) is a and s.buffer("drift", (12,)) is a and s.graphs
    assert s.buffer("ref", (12, 7)).shape == (12, 7) and s.graphs  # a new name keeps the graphs
    b = s.buffer("drift", 18)
    assert b is not a and b.shape == (18,) and not s.graphs  # remade: the old graphs would write the old array


@pytest.mark.skipif(not (os.environ.get("WARPGRASP_SLOW") or __import__("warp").get_cuda_device_count() > 0),
                    reason="mujoco_warp on the Warp CPU device compiles for minutes; set WARPGRASP_SLOW=1")
def test_mujoco_warp_second_call_replays_the_same_arrays(jaw, cube, monkeypatch):
    """A second validate() on the cached scene replays the graphs the first call captured; on CUDA those hold the
    first call's array addresses. Emulated on the CPU device (the first call's `after` replayed for each key): the
    second call must still track the object (it read zero drift, so every push held, before the stepper owned the
    tracking arrays)."""
    import warp as wp

    from warpgrasp.sim import steppers

    dev = "cuda:0" if wp.get_cuda_device_count() > 0 else "cpu"
    steps = steppers.WarpStepper.steps

    def replay(self, n, after=None, key=None):  # what a captured graph does: the first recording, again
        first = self.__dict__.setdefault("_recorded", {}).setdefault((n, key), after)
        return steps(self, n, first if not self.cuda else after, key)

    monkeypatch.setattr(steppers.WarpStepper, "steps", replay)
    poses = np.stack([jaw_grasp(), jaw_grasp(q=HALF - 0.002)])
    opt = SimOptions(push_time=0.1, backend="mujoco_warp", worlds=12)
    w1 = validate(jaw, cube, poses, device=dev, options=opt)
    w2 = validate(jaw, cube, poses, device=dev, options=opt)
    ok = np.isfinite(w1.drift)
    assert ok.any() and np.all(w1.drift[ok] > 0)
    np.testing.assert_allclose(w2.drift[ok], w1.drift[ok], rtol=1e-4, atol=1e-7)
    np.testing.assert_allclose(w2.rotation[ok], w1.rotation[ok], rtol=1e-4, atol=1e-6)
    assert list(w2.failure) == list(w1.failure)
