"""Shake-test protocols (warpgrasp.sim.protocols) and tests that can fail, under the default protocol
("dexgraspbench", BODex's MuJoCo benchmark), CPU backend (MuJoCo C).

Grasps are built by hand for the shipped parallel jaw (tests/test_validate.py explains the frame): fingers slide
along the wrist's y axis, q = half opening (m), closed at 0; with the identity rotation and the wrist at
(0, 0, -0.1034) the pads are centred on the origin of the object.
"""

import json
import math

import numpy as np
import pytest

import warpgrasp as wg
from warpgrasp.errors import OptionsError
from warpgrasp.grasps import Grasps
from warpgrasp.sim import PROTOCOLS, SimOptions, validate
from warpgrasp.sim.drift import SteadyExit, WorstDrift
from warpgrasp.sim.protocols import PROTOCOL_FIELDS

TCP_Z = 0.1034
HALF = 0.025  # cube half size


def jaw_grasp(q=HALF, back=0.0, z=0.0):
    return np.array([0.0, 0.0, -TCP_Z - back + z, 1, 0, 0, 0, 1, 0, q])


# ------------------------------------------------------------------------------------------------ protocols as data
def test_default_protocol_is_dexgraspbench():
    o = SimOptions()
    assert o.protocol == "dexgraspbench"
    assert (o.push_accel, o.push_time, o.max_drift, o.object_mass) == (10.0, 2.0, 0.05, 0.1)
    assert o.max_rotation == pytest.approx(math.radians(15))
    assert (o.friction, o.mu_torsional, o.ke_revolute, o.max_start_penetration) == (0.6, 0.02, 5.0, 0.01)
    assert o.drift_reference == "start" and o.approach_time > 0


def test_protocol_values_and_overrides():
    g = SimOptions(protocol="gendexgrasp")
    assert (g.push_accel, g.max_drift, g.push_time, g.drift_reference) == (0.5, 0.02, 0.5, "settled")
    assert SimOptions(protocol="gendexgrasp", push_accel=2.0).push_accel == 2.0  # an explicit value wins
    back = SimOptions(push_accel=3.0).replace(protocol="gendexgrasp")  # a new protocol re-derives its fields
    assert back.push_accel == 0.5 and back.dt == PROTOCOLS["gendexgrasp"]["dt"]
    assert SimOptions().replace(protocol="gendexgrasp", dt=0.001).dt == 0.001
    assert set(SimOptions().to_dict()) >= set(PROTOCOL_FIELDS)
    json.dumps(SimOptions().to_dict())
    with pytest.raises(OptionsError, match="protocol"):
        SimOptions(protocol="bodex")
    with pytest.raises(OptionsError):
        SimOptions(squeeze="hard")


# ------------------------------------------------------------------------------------------ tests that can fail
@pytest.fixture(scope="module")
def cube_report(jaw, cube):
    """[held, sunk 1.5 cm, 5 mm off with the fingers open]; default protocol."""
    poses = np.stack([jaw_grasp(), jaw_grasp(q=HALF - 0.015), jaw_grasp(q=HALF + 0.005)])
    return validate(jaw, cube, poses, device="cpu")


def test_sunk_grasp_fails(cube_report):
    assert cube_report.protocol == "dexgraspbench"
    assert not cube_report.success[1] and cube_report.failure[1] == "penetration"
    assert cube_report.start_penetration_mm[1] == pytest.approx(15.0, abs=1.0)
    assert cube_report.penetration_mm[1] > 10.0  # deeper than the protocol's 1 cm


def test_hand_5mm_off_with_open_fingers_fails(cube_report):
    # pads 5 mm outside the faces; the squeeze pose (15% toward closed) stops 0.5 mm short: nothing touches
    assert not cube_report.success[2] and cube_report.failure[2] == "no contact"
    assert cube_report.contact_count[2] == 0 and cube_report.penetration_mm[2] == 0.0


def test_held_grasp_touches_and_stays(cube_report):
    assert cube_report.success[0] and cube_report.failure[0] == ""
    assert cube_report.contact_count[0] >= 2
    assert np.all(cube_report.drift[0] < 0.005) and np.all(cube_report.rotation[0] < 0.05)


def test_caging_hand_without_squeeze_fails_for_lack_of_contact(jaw, cube):
    # the fingers 1.5 cm outside both faces and no squeeze: the object is caged, never touched
    r = validate(jaw, cube, jaw_grasp(q=HALF + 0.015)[None], device="cpu", options=SimOptions(squeeze="off"))
    assert not r.success[0] and r.failure[0] == "no contact" and r.contact_count[0] == 0
    # the same cage without early exit: the pushes carry the object out of the cage (the contact rule is not
    # the only thing that would catch it, but it decides first)
    r = validate(jaw, cube, jaw_grasp(q=HALF + 0.015)[None], device="cpu",
                 options=SimOptions(squeeze="off", early_exit=False, push_time=0.2))
    assert r.failure[0] == "no contact" and np.nanmax(r.drift[0]) > 0.01


def test_firm_antipodal_pinch_on_a_box_passes(jaw):
    box = wg.load_object("box", device="cpu")  # 6 x 6 x 12 cm; pads across the +-y faces near the bottom
    pose = np.array([0.0, 0.0, -0.06 - TCP_Z + 0.015, 1, 0, 0, 0, 1, 0, 0.03])
    g = Grasps(jaw.name, jaw.dof_names, pose[None])
    r = validate(jaw, box, g, device="cpu")
    assert r.success[0], (r.failure, r.drift, r.rotation)
    assert r.object_mass == pytest.approx(0.1)  # the protocol's 100 g, not the box's own 216 g
    assert np.all(np.isfinite(r.drift[0])) and np.all(r.drift[0] < 0.01)


def test_planner_pregrasp_is_the_approach_start(jaw, cube):
    # a pregrasp 3 cm back along the approach with open fingers: the wrist travels in and the grasp still holds
    pose = jaw_grasp()
    pre = jaw_grasp(q=0.04, back=0.03)
    g = Grasps(jaw.name, jaw.dof_names, pose[None], pregrasp=pre[None], squeeze=jaw_grasp(q=0.8 * HALF)[None])
    r = validate(jaw, cube, g, device="cpu")
    assert r.success[0], (r.failure, r.drift)
    # a pregrasp that starts inside the object fails on penetration
    bad = Grasps(jaw.name, jaw.dof_names, pose[None], pregrasp=jaw_grasp(q=HALF - 0.012)[None])
    assert validate(jaw, cube, bad, device="cpu").failure[0] == "penetration"


# ------------------------------------------------------------------------------------------------- worst drift
def test_worst_drift_catches_out_and_back():
    """An object pushed 6 cm out and back to 1 mm within a window fails: the worst sample counts, not the last."""
    t = WorstDrift(np.zeros(3), np.array([1.0, 0, 0, 0]), max_drift=0.05, max_rotation=math.radians(15))
    for x in (0.01, 0.03, 0.06, 0.03, 0.001):
        t.update(np.array([x, 0.0, 0.0]), np.array([1.0, 0, 0, 0]))
    assert t.drift[0] == pytest.approx(0.06) and t.failed[0]
    last = np.linalg.norm(np.array([0.001, 0, 0]))
    assert last < 0.05  # the last sample alone would have passed
    # rotation: out to 20 deg and back
    t = WorstDrift(np.zeros(3), np.array([1.0, 0, 0, 0]), 0.05, math.radians(15))
    for deg in (5, 20, 2):
        h = math.radians(deg) / 2
        t.update(np.zeros(3), np.array([math.cos(h), 0, 0, math.sin(h)]))
    assert t.rotation[0] == pytest.approx(math.radians(20)) and t.failed[0]
    # NaN sticks
    t = WorstDrift(np.zeros((2, 3)), np.tile([1.0, 0, 0, 0], (2, 1)), 0.05, 1.0)
    t.update(np.array([[np.nan, 0, 0], [0.01, 0, 0]]), np.tile([1.0, 0, 0, 0], (2, 1)))
    t.update(np.array([[0.0, 0, 0], [0.0, 0, 0]]), np.tile([1.0, 0, 0, 0], (2, 1)))
    assert list(t.failed) == [True, False]
    # the single-object fast path (MuJoCo C backend) keeps the same books
    for nan_first in (False, True):
        a = WorstDrift(np.zeros(3), np.array([1.0, 0, 0, 0]), 0.05, math.radians(15))
        b = WorstDrift(np.zeros(3), np.array([1.0, 0, 0, 0]), 0.05, math.radians(15))
        xs = [np.nan, 0.06, 0.001] if nan_first else [0.01, 0.06, 0.03, 0.001]
        for x in xs:
            h = math.radians(10 * x / 0.06) / 2
            qpos = np.array([0.0, x, 0.0, 0.0, math.cos(h), 0, math.sin(h), 0])
            fa = a.update_qpos(qpos, 1)
            b.update(qpos[1:4], qpos[4:8])
        assert fa == bool(b.failed[0]) and fa
        np.testing.assert_allclose([a.drift[0], a.rotation[0]], [b.drift[0], b.rotation[0]], equal_nan=True)


def test_steady_exit_needs_rest_and_room_to_the_limits():
    ident = np.array([1.0, 0, 0, 0])

    def run(xs, rot_deg=0.0, dt=0.02, window=2.0):
        """Samples every dt of an object at x = xs[k] (m), turned rot_deg about z; the time steady fired, or None."""
        track = WorstDrift(np.zeros(3), ident, 0.05, math.radians(15))
        steady = SteadyExit(span=0.2, speed=0.005, rate=0.05, window=window, margin=2.0)
        h = math.radians(rot_deg) / 2
        for k, x in enumerate(xs):
            qpos = np.array([x, 0.0, 0.0, math.cos(h), 0, 0, math.sin(h)])
            if track.update_qpos(qpos, 0):
                return "failed"
            if steady.update((k + 1) * dt, qpos, 0, track):
                return round((k + 1) * dt, 3)
        return None

    assert run([0.002] * 100) == 0.22  # at rest: stops after one span of samples past the first
    assert run([0.002 + 0.01 * 0.02 * k for k in range(100)]) is None  # moving at 1 cm/s: never steady
    assert run([0.0499] * 100) == 0.22  # at rest just under the limit: the verdict cannot change any more
    assert run([0.002] * 100, rot_deg=14.9) == 0.22
    # creeping at 2 mm/s (under the speed bar): steady only where twice that for the rest of the window stays
    # under 5 cm: x0 + 0.002 (t - 0.02) + 2 x 0.002 (2 - t) < 0.05 from t = 0.22 s for x0 = 4.2 cm, 0.24 s for 4.25
    assert run([0.0420 + 0.002 * 0.02 * k for k in range(100)]) == 0.22
    assert run([0.0425 + 0.002 * 0.02 * k for k in range(100)]) == 0.24
    assert run([0.0470 + 0.002 * 0.02 * k for k in range(100)]) == "failed"  # it crosses 5 cm, as the full window
    assert run([float("nan")] * 20) == "failed"


def test_steady_exit_keeps_the_verdicts_of_the_cube(jaw, cube, monkeypatch):
    """The held jaw grasp, the 5 mm-off one and the cage: the same verdicts with push windows cut at rest; all six
    windows of the held grasp stop well before 2 s (the drift recorded so far is within a millimetre of the full
    windows')."""
    import importlib

    sim_validate = importlib.import_module("warpgrasp.sim.validate")  # the module (the package exports the function)

    stops = []

    class Recorded(SteadyExit):
        def update(self, t, qpos, adr, track):
            steady = super().update(t, qpos, adr, track)
            if steady:
                stops.append(t)
            return steady

    poses = np.stack([jaw_grasp(), jaw_grasp(q=HALF + 0.005), jaw_grasp(q=HALF + 0.015)])
    full = validate(jaw, cube, poses, device="cpu", options=SimOptions(steady_exit=False))
    monkeypatch.setattr(sim_validate, "SteadyExit", Recorded)
    fast = validate(jaw, cube, poses, device="cpu")  # the default
    assert list(fast.failure) == list(full.failure) and full.success[0]
    np.testing.assert_allclose(fast.drift[0], full.drift[0], atol=1e-3)
    assert len(stops) == 6 and max(stops) < 1.0, stops  # only the held grasp pushes; each window ends at rest


def test_device_drift_kernel_matches_host_rule():
    import warp as wp

    from warpgrasp.kernels.sim import track_object

    rng = np.random.default_rng(0)
    W, nq, qadr = 5, 9, 2
    ref = np.concatenate([rng.normal(size=(W, 3)) * 0.01, np.tile([1.0, 0, 0, 0], (W, 1))], axis=1)
    host = WorstDrift(ref[:, :3], ref[:, 3:], 0.05, 0.3)
    qpos = wp.zeros((W, nq), dtype=float, device="cpu")
    dref = wp.array(ref.astype(np.float32), dtype=float, device="cpu")
    drift = wp.zeros(W, dtype=float, device="cpu")
    rot = wp.zeros(W, dtype=float, device="cpu")
    for _ in range(4):
        q = np.zeros((W, nq))
        q[:, qadr:qadr + 3] = ref[:, :3] + rng.normal(size=(W, 3)) * 0.03
        quat = rng.normal(size=(W, 4)) * 0.1 + np.array([1.0, 0, 0, 0])
        q[:, qadr + 3:qadr + 7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
        qpos.assign(q.astype(np.float32))
        track_object(qpos, qadr, dref, drift, rot, device="cpu")
        host.update(q[:, qadr:qadr + 3], q[:, qadr + 3:qadr + 7])
    np.testing.assert_allclose(drift.numpy(), host.drift, atol=1e-5)
    np.testing.assert_allclose(rot.numpy(), host.rotation, atol=2e-3)


def test_warp_steppers_per_scene_are_bounded(monkeypatch):
    """A scene keeps its STEPPERS_PER_SCENE most recently used world counts (each holds the contact and constraint
    buffers of its worlds), so validating many batch sizes does not grow device memory without bound."""
    from warpgrasp.sim import steppers

    made = []

    class Fake:
        def __init__(self, scene, worlds):
            made.append(worlds)

    monkeypatch.setattr(steppers, "WarpStepper", Fake)
    scene = type("S", (), {})()
    scene.steppers = {}
    a = steppers.warp_stepper(scene, 60)
    steppers.warp_stepper(scene, 120)
    assert steppers.warp_stepper(scene, 60) is a  # reused, and now the most recent
    steppers.warp_stepper(scene, 180)  # evicts 120, the least recently used
    assert list(scene.steppers) == [60, 180] and made == [60, 120, 180]
    steppers.warp_stepper(scene, 120)
    assert made == [60, 120, 180, 120] and len(scene.steppers) == steppers.STEPPERS_PER_SCENE
