"""`warpgrasp generate --validate` reports success under both shake-test protocols, diversity, penetration and
seconds per usable grasp, and every aggregate agrees with the per-grasp verdicts it was computed from."""

import json
import os
import warnings
from types import SimpleNamespace

import numpy as np
import pytest

import warpgrasp as wg
from warpgrasp.contact_maps import contact_map
from warpgrasp.gendex.report import STRICT_PROTOCOL, USABLE_SECONDS, diversity, format_report, generate_report


def _fake_report(success, failure=None, pen=None):
    success = np.asarray(success, dtype=bool)
    failure = np.array(["" if s else "drift" for s in success] if failure is None else failure, dtype=object)
    return SimpleNamespace(success=success, failure=failure,
                           penetration_mm=np.arange(len(success), dtype=float) if pen is None else pen)


def test_report_numbers_from_known_verdicts():
    rng = np.random.default_rng(0)
    pose = np.concatenate([np.zeros((6, 9)), rng.uniform(0, 1, size=(6, 4))], axis=1)
    valid = np.array([True, True, False, True, True, False])
    g = wg.Grasps("hand", ("a", "b", "c", "d"), pose, valid=valid, penetration_mm=np.array([0.1, 0.5, 3, 0, 0.2, 1]))
    strict = _fake_report([True, False, True, True, True, False],
                          ["", "drift", "", "", "", "no contact"])
    weak = _fake_report([True, True, True, True, False, False])
    seconds = {"load": 1.0, "sample": 2.0, "fit": 10.0, "relax": 3.0, "validate_dexgraspbench": 4.0,
               "validate_gendexgrasp": 5.0}
    r = generate_report(g, {STRICT_PROTOCOL: strict, "gendexgrasp": weak}, seconds)
    usable = np.array([True, False, False, True, True, False])
    assert r["usable"] == usable.tolist() and r["num_usable"] == 3 and r["num_valid"] == 4
    assert r["usable_rule"] == "fit" and r["num_valid_and_held"] == 3
    assert r["protocols"][STRICT_PROTOCOL]["success_rate"] == pytest.approx(4 / 6)
    assert r["protocols"][STRICT_PROTOCOL]["failures"] == {"drift": 1, "no contact": 1}
    assert r["protocols"]["gendexgrasp"]["num_success"] == 4
    assert r["diversity_rad"] == pytest.approx(float(np.mean(np.std(pose[usable, 9:], axis=0))))
    assert r["penetration_mm_mean"] == pytest.approx(np.mean(g.penetration_mm))
    assert r["penetration_mm_max"] == 3.0
    assert r["seconds_per_usable"] == pytest.approx((1 + 2 + 10 + 3 + 4) / 3, abs=1e-3)  # not the second protocol
    assert "validate_gendexgrasp" not in USABLE_SECONDS
    assert "usable" in format_report(r) and "gendexgrasp" in format_report(r)
    # nothing usable: no diversity, no seconds per usable grasp
    none = generate_report(g, {STRICT_PROTOCOL: _fake_report([False] * 6), "gendexgrasp": weak}, seconds)
    assert none["num_usable"] == 0 and none["diversity_rad"] is None and none["seconds_per_usable"] is None
    json.dumps(none)
    with pytest.raises(ValueError, match="strict"):
        generate_report(g, {"gendexgrasp": weak}, seconds)
    assert diversity(np.zeros((1, 3))) is None
    # plan_held's rule: usable = within the penetration limits (gate) and held, whatever the fit's rule said
    gate = np.array([True, True, True, False, True, True])
    shake = generate_report(g, {STRICT_PROTOCOL: strict, "gendexgrasp": weak}, seconds, gate=gate)
    assert shake["usable_rule"] == "shake"
    assert shake["usable"] == [True, False, True, False, True, False] and shake["num_usable"] == 3
    assert shake["num_valid"] == 4 and shake["num_valid_and_held"] == 3  # the fit's rule, still reported
    assert "penetration limits" in format_report(shake)
    with pytest.raises(ValueError, match="gate"):
        generate_report(g, {STRICT_PROTOCOL: strict}, seconds, gate=gate[:3])


def _generate(tmp, *extra):
    from warpgrasp.cli import main

    out = tmp / "g.npz"
    code = main(["generate", "--hand", "parallel_jaw", "--object", "cube", "--contact-map", str(tmp / "maps.npy"),
                 "--starts", "4", "--steps", "30", "--threads", "2", "--device", "cpu", "--validate",
                 "--out", str(out), "--json", *extra])
    assert code == 0
    return wg.Grasps.load(str(out)), out


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    """Parallel-jaw grasps of the cube and their contact maps: some hold under one protocol only (the pregrasp
    backed off 5 cm with the jaw half open, which the strict protocol's approach makes harder than the default's)."""
    tmp = tmp_path_factory.mktemp("generate")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        hand, obj = wg.load_hand("parallel_jaw", device="cpu"), wg.load_object("cube", device="cpu")
        old_pregrasp = wg.PlanOptions(pregrasp_backoff=0.05, pregrasp_open_fraction=0.5)
        grasps = wg.plan(hand, obj, 8, seed=0, options=old_pregrasp)
    np.save(tmp / "maps.npy", contact_map(hand, obj, grasps.pose))
    return tmp, grasps


def _check_consistent(g, out):
    rep = g.metadata["validation"]
    assert rep["num_grasps"] == len(g)
    verdicts = {}
    for name in (STRICT_PROTOCOL, "gendexgrasp"):
        p = rep["protocols"][name]
        success = np.asarray(p["success"], dtype=bool)
        assert len(success) == len(g)
        assert p["success_rate"] == pytest.approx(success.mean())
        assert p["num_success"] == int(success.sum())
        assert sum(p["failures"].values()) == len(g) - p["num_success"]
        with open(rep["reports"][name]) as f:  # the per-protocol report file holds the same verdicts
            saved = json.load(f)
        assert saved["protocol"] == name
        assert [x["success"] for x in saved["grasps"]] == success.tolist()
        verdicts[name] = success
    held = verdicts[STRICT_PROTOCOL]
    if rep["usable_rule"] == "shake":  # valid = gate and held; the fit's verdict kept in terms
        from warpgrasp.gendex import FitOptions
        from warpgrasp.gendex.fit import fit_check_options
        from warpgrasp.held import geometric_gate

        assert g.metadata["valid_rule"] == "shake"
        rule_valid, gate = g.terms["rule_valid"] == 1.0, g.terms["gate"] == 1.0
        np.testing.assert_array_equal(g.terms["held"] == 1.0, held)
        np.testing.assert_array_equal(gate, geometric_gate(g, fit_check_options(FitOptions())))
        usable = gate & held
        np.testing.assert_array_equal(np.asarray(g.valid, dtype=bool), usable)
        assert np.all(np.asarray(g.penetration_mm)[usable] <= FitOptions().max_penetration_mm)
    else:
        assert "valid_rule" not in g.metadata and "gate" not in g.terms
        rule_valid = np.asarray(g.valid, dtype=bool)
        usable = rule_valid & held
    assert rep["usable"] == usable.tolist() and rep["num_usable"] == int(usable.sum())
    assert rep["num_valid"] == int(rule_valid.sum())
    assert rep["num_valid_and_held"] == int(np.sum(rule_valid & held))
    if usable.sum() >= 2:
        assert rep["diversity_rad"] == pytest.approx(float(np.mean(np.std(g.pose[usable, 9:], axis=0))))
    else:
        assert rep["diversity_rad"] is None
    assert rep["penetration_mm_mean"] == pytest.approx(float(np.mean(g.penetration_mm)))
    assert rep["penetration_mm_max"] == pytest.approx(float(np.max(g.penetration_mm)))
    phases = rep["seconds"]
    assert {"load", "fit", "validate_" + STRICT_PROTOCOL, "validate_gendexgrasp"} <= set(phases)
    assert ("relax" in phases) == rep["relaxed"]
    spent = sum(phases.get(k, 0.0) for k in USABLE_SECONDS)
    if rep["num_usable"]:
        assert rep["seconds_per_usable"] == pytest.approx(spent / rep["num_usable"], abs=1e-2)
    else:
        assert rep["seconds_per_usable"] is None
    assert os.path.isfile(str(out).replace(".npz", ".validate.json"))
    return verdicts, usable


def test_generate_report_agrees_with_its_verdicts(planned):
    """The real pipeline: fit (few starts and steps), relax, both shake tests."""
    tmp, _ = planned
    g, out = _generate(tmp)
    _check_consistent(g, out)
    assert g.metadata["validation"]["relaxed"] is True
    assert g.metadata["seconds"]["fit"] > 0 and g.metadata["seconds_split"]["search"] > 0


def test_generate_report_with_mixed_verdicts(planned, monkeypatch):
    """The same report over grasps that hold under one protocol and not the other (the planner's, put in place of
    the fit), so usable, success and diversity are checked on more than zeros."""
    import warpgrasp.gendex.fit as fit

    tmp, grasps = planned
    monkeypatch.setattr(fit, "fit_contact_map", lambda *a, **k: wg.Grasps(
        grasps.hand_name, grasps.dof_names, grasps.pose, grasps.energy, dict(grasps.terms), grasps.penetration_mm,
        grasps.contact_count, grasps.valid, grasps.pregrasp, grasps.squeeze, {}))
    g, out = _generate(tmp, "--no-relax")
    verdicts, usable = _check_consistent(g, out)
    assert g.metadata["validation"]["relaxed"] is False
    assert verdicts[STRICT_PROTOCOL].any() and not np.array_equal(verdicts[STRICT_PROTOCOL], verdicts["gendexgrasp"])
    assert usable.any()
    # the fit's rule on the same grasps: the same verdicts, usable only where the planner's rule also said valid
    g_fit, out_fit = _generate(tmp, "--no-relax", "--usable", "fit")
    verdicts_fit, usable_fit = _check_consistent(g_fit, out_fit)
    np.testing.assert_array_equal(verdicts_fit[STRICT_PROTOCOL], verdicts[STRICT_PROTOCOL])
    np.testing.assert_array_equal(usable_fit, usable & np.asarray(grasps.valid, dtype=bool))


def test_generate_prints_the_report(planned, capsys, tmp_path):
    from warpgrasp.cli import main

    tmp, _ = planned
    np.save(tmp_path / "two.npy", np.load(tmp / "maps.npy")[:2])
    assert main(["generate", "--hand", "parallel_jaw", "--object", "cube", "--contact-map", str(tmp_path / "two.npy"),
                 "--starts", "2", "--steps", "5", "--validate", "--no-relax", "--out", str(tmp_path / "t.npz")]) == 0
    text = capsys.readouterr().out
    assert "dexgraspbench (strict)" in text and "gendexgrasp" in text and "s per usable grasp" in text


def test_generate_takes_a_cuda_device(planned, tmp_path):
    """--device cuda:0 reaches the models: without a GPU it is a clean user error (exit 2), not a parse error."""
    import warp as wp

    from warpgrasp.cli import main

    if wp.get_cuda_device_count() > 0:
        pytest.skip("a GPU is present: the GPU run is the GPU session's test")
    tmp, _ = planned
    assert main(["generate", "--hand", "parallel_jaw", "--object", "cube", "--contact-map", str(tmp / "maps.npy"),
                 "--device", "cuda:0", "--validate", "--out", str(tmp_path / "g.npz")]) == 2
