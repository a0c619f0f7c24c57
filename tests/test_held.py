"""warpgrasp.held.plan_held: valid = the penetration gate + held in the shake test (MuJoCo C, default protocol).

Hand-built jaw grasps on the 5 cm cube as in tests/test_validate.py: centred on the +-y faces (holds), sunk 1 cm
(fails the gate, never simulated), 5 cm back with the fingers at the faces' width (passes the gate, held = no).
"""

import numpy as np
import pytest

import warpgrasp as wg
from warpgrasp import held as held_module
from warpgrasp.checks import assemble_grasps
from warpgrasp.held import SIM_ROW_FIELDS, geometric_gate, plan_held, plan_held_with_report, with_shake_verdict
from warpgrasp.sim import validate

TCP_Z = 0.1034
HALF = 0.025


def jaw_grasp(q=HALF, back=0.0):
    return np.array([0.0, 0.0, -TCP_Z - back, 1, 0, 0, 0, 1, 0, q])


@pytest.fixture(scope="module")
def crafted(jaw, cube):
    poses = np.stack([jaw_grasp(), jaw_grasp(q=HALF - 0.01), jaw_grasp(back=0.05)])
    return assemble_grasps(jaw, cube, poses, wg.PlanOptions())


def test_gate_rejects_the_sunk_grasp(crafted):
    assert crafted.penetration_mm[1] > 5.0
    assert geometric_gate(crafted, wg.PlanOptions()).tolist() == [True, False, True]
    # the limits are the caller's (the sunk pregrasp's approach sweeps through the cube too)
    loose = wg.PlanOptions(max_penetration_mm=20.0, max_approach_penetration_mm=float("inf"))
    assert geometric_gate(crafted, loose).tolist() == [True, True, True]


def test_valid_means_gate_and_held(jaw, cube, crafted, monkeypatch):
    monkeypatch.setattr(held_module, "plan", lambda *a, **k: crafted)
    g = plan_held(jaw, cube, 3, relax_failures=False)
    sunk = int(np.flatnonzero(g.pose[:, 9] < HALF - 0.005)[0])  # sorted: find each crafted grasp again
    far = int(np.flatnonzero(g.pose[:, 2] < -TCP_Z - 0.01)[0])
    ok = ({0, 1, 2} - {sunk, far}).pop()
    assert g.valid.tolist().count(True) == 1 and bool(g.valid[ok]) and ok == 0  # valid first
    assert g.terms["held"][ok] == 1.0 and g.terms["held"][far] == 0.0
    assert np.isnan(g.terms["held"][sunk]) and g.terms["gate"][sunk] == 0.0  # never simulated
    assert g.metadata["valid_rule"] == "shake"
    v = g.metadata["validation"]
    assert v["num_simulated"] == 2 and v["num_held"] == 1 and v["protocol"] == "dexgraspbench"
    assert set(g.terms) >= {"rule_valid", "gate", "held", "relaxed"} and not g.terms["relaxed"].any()


def test_second_chance_relaxes_the_sunk_grasp_out_of_the_cube(jaw, cube, crafted, monkeypatch):
    """The grasp sunk 1 cm fails the gate; relaxed against the collider its fingers are pushed back to the faces,
    and that relaxed grasp is gated, shake-tested and kept. The grasp 5 cm back touches nothing, and relaxing
    (wrist fixed) cannot make it hold."""
    monkeypatch.setattr(held_module, "plan", lambda *a, **k: crafted)
    g = plan_held(jaw, cube, 3)
    relaxed = np.flatnonzero(g.terms["relaxed"] > 0)
    assert len(relaxed) == 1
    r = int(relaxed[0])
    assert abs(g.pose[r, 9] - HALF) < 2e-3  # back at the face (it started 1 cm inside)
    assert g.penetration_mm[r] <= wg.PlanOptions().max_penetration_mm
    assert g.valid[r] and g.terms["gate"][r] == 1.0 and g.terms["held"][r] == 1.0
    rule = assemble_grasps(jaw, cube, g.pose[r:r + 1], wg.PlanOptions()).valid[0]  # the rule on the relaxed pose
    assert g.terms["rule_valid"][r] == float(rule)
    far = int(np.flatnonzero(g.pose[:, 2] < -TCP_Z - 0.01)[0])
    assert not g.valid[far] and g.terms["relaxed"][far] == 0.0 and g.terms["held"][far] == 0.0
    assert g.valid.sum() == 2
    v = g.metadata["validation"]
    assert v["num_relaxed"] == 2 and v["num_relaxed_held"] == 1 and v["num_held"] == 2
    again = validate(jaw, cube, g.subset(relaxed))  # the kept grasp is the one that was tested
    assert again.success.tolist() == [True]


def test_shake_verdict_is_gate_and_held(crafted):
    # held as plan_held gives it (NaN = never simulated) and as generate gives it (bool)
    for held in (np.array([1.0, np.nan, 0.0]), np.array([True, True, False])):
        g = with_shake_verdict(crafted, [True, False, True], held, metadata={"note": "x"}, relaxed=np.zeros(3))
        assert g.valid.tolist() == [True, False, False]
        assert g.terms["rule_valid"].tolist() == crafted.valid.astype(float).tolist()
        assert g.terms["gate"].tolist() == [1.0, 0.0, 1.0] and g.terms["held"][2] == 0.0
        assert g.metadata["valid_rule"] == "shake" and g.metadata["note"] == "x" and "relaxed" in g.terms
    assert crafted.metadata.get("valid_rule") is None  # the input is left as it was


def test_planned_valid_grasps_hold_when_tested_again(jaw, cube):
    opt = wg.PlanOptions(outer_steps=6, inner_steps=10)
    g = plan_held(jaw, cube, 6, seed=0, options=opt)
    gate, held = g.terms["gate"] > 0, g.terms["held"]
    assert np.array_equal(np.isnan(held), ~gate)
    assert np.array_equal(g.valid, gate & (held == 1.0))
    assert np.all(g.penetration_mm[g.valid] <= opt.max_penetration_mm)
    assert g.valid.any()
    again = validate(jaw, cube, g.subset(np.flatnonzero(gate)))
    assert np.array_equal(again.success, held[gate] == 1.0)  # the shake test is deterministic


def test_report_rows_are_the_tested_grasps_verdicts(jaw, cube, crafted, monkeypatch):
    """plan_held_with_report's per-grasp rows are what validate() says of the returned grasps (the relaxed one's
    from its second test), in the returned order; the grasp never simulated has none."""
    monkeypatch.setattr(held_module, "plan", lambda *a, **k: crafted)
    g, rows = plan_held_with_report(jaw, cube, 3)
    assert set(rows) == set(SIM_ROW_FIELDS) and rows["drift"].shape == (3, 6)
    assert np.array_equal(rows["success"], g.valid)
    again = validate(jaw, cube, g)  # every returned grasp passes the gate here (the sunk one was relaxed)
    assert g.terms["gate"].all()
    for f in ("drift", "rotation", "settle_drift", "penetration_mm"):
        assert np.allclose(rows[f], np.asarray(getattr(again, f)).reshape(rows[f].shape), atol=1e-9, equal_nan=True), f
    assert np.array_equal(rows["contact_count"], again.contact_count)
    assert np.array_equal(rows["success"], again.success)


def test_rows_of_grasps_not_simulated_are_empty(jaw, cube, crafted, monkeypatch):
    monkeypatch.setattr(held_module, "plan", lambda *a, **k: crafted)
    g, rows = plan_held_with_report(jaw, cube, 3, relax_failures=False)
    sunk = np.flatnonzero(g.terms["gate"] == 0.0)
    assert len(sunk) == 1
    assert np.isnan(rows["drift"][sunk]).all() and rows["contact_count"][sunk[0]] == -1 and not rows["success"][sunk[0]]
