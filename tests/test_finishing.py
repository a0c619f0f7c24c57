"""Finishing steps shared by planned and fitted grasps: which joints the squeeze and pregrasp move, the squeeze
refinement at the end of fit_contact_map, and the pregrasp relax chooses (issue 18)."""

import warnings

import numpy as np
import pytest

import warpgrasp as wg
from warpgrasp.checks import choose_pregrasps
from warpgrasp.gendex import FitOptions
from warpgrasp.gendex.fit import fit_check_options
from warpgrasp.pregrasp import closing_joints, pregrasp_poses, squeeze_poses


def _hand(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return wg.load_hand(name, device="cpu")


def _barrett_pose(spread=-2.75):
    hand = _hand("barrett")
    pose = np.zeros((1, 9 + hand.dof))
    pose[0, 3:9] = [1, 0, 0, 0, 1, 0]
    pose[0, 9:] = 0.5 * (hand.open_q + hand.closed_q)
    pose[0, 9] = spread  # finger 1's spread, far from the spec's open = closed value 0
    return hand, pose


@pytest.mark.parametrize("name, spread", [("barrett", [0, 3]), ("allegro", [0, 4, 8]), ("leap", [5, 13]), ("robotiq3f", [0, 4])])
def test_spread_and_abduction_joints_neither_open_nor_close(name, spread):
    hand = _hand(name)
    mask = closing_joints(hand)
    assert not mask[spread].any()
    assert mask.sum() == hand.dof - len(spread)  # the flexion joints close


def test_squeeze_and_pregrasp_keep_a_spread_joint_where_the_grasp_put_it():
    hand, pose = _barrett_pose()
    opt = wg.PlanOptions()
    sq, pre = squeeze_poses(hand, pose, opt), pregrasp_poses(hand, pose, opt)
    assert sq[0, 9] == pose[0, 9] and pre[0, 9] == pose[0, 9]
    mask = closing_joints(hand)
    # the closing joints still move: toward closed in the squeeze, toward open in the pregrasp
    dq = (hand.closed_q - pose[0, 9:])[mask]
    assert np.all((sq[0, 9:][mask] - pose[0, 9:][mask]) * dq > 0)
    assert np.all((pre[0, 9:][mask] - pose[0, 9:][mask]) * dq < 0)


def test_the_simulated_squeeze_leaves_the_spread_alone():
    pytest.importorskip("newton")
    from warpgrasp.sim import SimOptions
    from warpgrasp.sim.scene import get_scene, resolve_backend

    hand, pose = _barrett_pose()
    obj = wg.load_object("cube", device="cpu")
    for protocol in ("gendexgrasp", "dexgraspbench"):  # "step" squeeze, and "pose" without Grasps.squeeze
        opt = SimOptions(protocol=protocol)
        backend, dev = resolve_backend(opt, "cpu")
        scene = get_scene(hand, obj, opt, backend, dev)
        st = scene.setup(pose)
        changed = np.abs(st["ctrl_squeeze"][0] - st["ctrl_grasp"][0]) > 1e-9
        assert changed.any()  # the fingers close
        spread_coord = scene.indep[0][0]
        spread_act = scene.act_coord.index(spread_coord)
        assert not changed[spread_act], protocol


def test_fit_finishes_its_grasps_like_the_planner(jaw, cube):
    target = wg.contact_map(jaw, cube, wg.plan(jaw, cube, 2, seed=0, options=wg.PlanOptions(
        outer_steps=2, inner_steps=5)).pose[:1])
    opt = FitOptions(num_starts=4, steps=40)
    raw = wg.fit_contact_map(jaw, cube, target, seed=0, options=opt.replace(squeeze_refine_steps=0))
    done = wg.fit_contact_map(jaw, cube, target, seed=0, options=opt)
    # the same fitted start, then the jaw closes onto the cube: no farther from it, and touching
    popt = fit_check_options(opt)
    assert done.pose[0, 9] <= raw.pose[0, 9] + 1e-12
    assert done.contact_count[0] >= raw.contact_count[0]
    assert done.penetration_mm[0] <= max(raw.penetration_mm[0], popt.squeeze_refine_penetration_mm) + 1e-6
    np.testing.assert_array_equal(done.pose[:, :9], raw.pose[:, :9])
    # the pregrasp is the planner's choice, and its approach penetration is reported
    pre, pen = choose_pregrasps(jaw, cube, done.pose, popt)
    np.testing.assert_allclose(done.pregrasp, pre)
    np.testing.assert_allclose(done.terms["approach_penetration_mm"], pen)


def test_relax_chooses_the_pregrasp_of_the_relaxed_joints(jaw, cube):
    pytest.importorskip("newton")
    from warpgrasp.sim import relax

    g = wg.plan(jaw, cube, 2, seed=0, options=wg.PlanOptions(outer_steps=2, inner_steps=5))
    r = relax(jaw, cube, g)
    pre, pen = choose_pregrasps(jaw, cube, r.pose, wg.PlanOptions())
    np.testing.assert_allclose(r.pregrasp, pre)
    np.testing.assert_allclose(r.terms["approach_penetration_mm"], pen)
    np.testing.assert_allclose(r.squeeze, squeeze_poses(jaw, r.pose, wg.PlanOptions()))
