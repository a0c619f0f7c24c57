"""The force squeeze (warpgrasp.squeeze_force, BODex's squeeze pose): contact forces that cancel, turned into drive
targets through the contact Jacobians and the drives' stiffness."""

import numpy as np
import pytest
from scipy.optimize import nnls

import warpgrasp as wg
from warpgrasp.errors import OptionsError
from warpgrasp.pregrasp import squeeze_poses
from warpgrasp.squeeze_force import (dof_stiffness, force_squeeze_poses, internal_forces, link_contacts,
                                     squeeze_targets)


def test_an_antipodal_pair_gets_equal_and_opposite_forces():
    points = np.array([[[0.03, 0, 0], [-0.03, 0, 0]]])
    normals = np.array([[[1.0, 0, 0], [-1.0, 0, 0]]])
    f, net = internal_forces(points, normals, np.ones((1, 2), bool), np.zeros(3), force=5.0, friction=0.3)
    np.testing.assert_allclose(f[0, 0], [-5.0, 0, 0], atol=0.05)  # presses into the object
    np.testing.assert_allclose(f[0, 1], [5.0, 0, 0], atol=0.05)
    assert net[0] < 0.05


def test_contacts_on_one_side_cannot_cancel():
    points = np.array([[[0.03, 0.01, 0], [0.03, -0.01, 0]]])
    normals = np.array([[[1.0, 0, 0], [1.0, 0, 0]]])
    f, net = internal_forces(points, normals, np.ones((1, 2), bool), np.zeros(3), force=5.0, friction=0.3)
    assert net[0] > 9.0  # both push along -x: nothing balances them


def _reference_net_wrench(P, N, mask, force, friction, edges=4, length=0.05, eps=1e-3, rho=10.0):
    """The same least-squares problem solved exactly by scipy's NNLS, one grasp."""
    P, N = P[mask], N[mask]
    C = len(P)
    ref = np.where(np.abs(N[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    t1 = np.cross(N, ref)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(N, t1)
    a = 2 * np.pi * np.arange(edges) / edges
    d = -N[:, None] + friction * (np.cos(a)[None, :, None] * t1[:, None] + np.sin(a)[None, :, None] * t2[:, None])
    G = np.concatenate([d, np.cross(P[:, None], d) / length], axis=2).reshape(-1, 6).T
    A = np.concatenate([G, np.full((1, C * edges), np.sqrt(rho)), np.sqrt(eps) * np.eye(C * edges)])
    b = np.concatenate([np.zeros(6), [np.sqrt(rho) * force * C], np.zeros(C * edges)])
    w, _ = nnls(A, b, maxiter=1000)
    return np.linalg.norm(G @ w)  # the net wrench left


def test_the_batched_solver_reaches_the_nnls_optimum():
    rng = np.random.default_rng(3)
    B, C = 12, 5
    P = rng.normal(size=(B, C, 3)) * 0.04
    N = P / np.linalg.norm(P, axis=2, keepdims=True)  # a sphere's normals
    mask = rng.random((B, C)) < 0.8
    mask[:, :2] = True
    f, net = internal_forces(P, N, mask, np.zeros(3), force=4.0, friction=0.3, iterations=2000)
    for b in range(B):
        total = 4.0 * mask[b].sum()
        normal = -(f[b] * N[b]).sum(axis=1)[mask[b]]
        wrench = np.hypot(net[b], np.linalg.norm(np.cross(P[b], f[b]).sum(axis=0) / 0.05))
        assert abs(wrench - _reference_net_wrench(P[b], N[b], mask[b], 4.0, 0.3)) < 0.02 * total, b
        assert abs(normal.sum() - total) < 0.02 * total  # the mean normal force asked for
        assert np.all(normal >= -1e-9)  # no contact pulls


def test_a_mimic_jaw_dof_feels_both_drives(jaw):
    opt = wg.PlanOptions()
    k = dof_stiffness(jaw, opt)
    scale = jaw.joint_scale.numpy()[jaw.joint_dof.numpy() == 0]
    assert len(scale) == 2  # the leader finger and its mimic
    np.testing.assert_allclose(k[0], opt.prismatic_stiffness * np.sum(scale ** 2))


def test_the_force_squeeze_of_a_pinch_asks_each_finger_for_its_force(jaw, cube):
    g = wg.plan(jaw, cube, 4, seed=0, options=wg.PlanOptions(squeeze_mode="fraction"))
    i = int(np.argmax(g.contact_count))
    pose = g.pose[i:i + 1]
    opt = wg.PlanOptions(squeeze_force=6.0)
    sq, used = force_squeeze_poses(jaw, cube, pose, opt)
    assert used[0]
    # a jaw closes by lowering its finger joint. Its finger dof moves each finger one metre per metre, so the force
    # it must exert, k x (q - q_s), is the sum of the finger contacts' forces along the closing direction: at least
    # one finger's share of the 6 N asked per contact, at most all the contact forces together
    touching, points, normals = link_contacts(jaw, cube, pose, opt)
    links = np.flatnonzero(touching[0])
    f, _ = internal_forces(points[:, links], normals[:, links], touching[:, links], cube.center_of_mass, 6.0,
                           opt.squeeze_friction_share * opt.friction, length=max(0.5 * cube.extent, 0.01))
    drive = (pose[0, 9] - sq[0, 9]) * dof_stiffness(jaw, opt)[0]
    assert 4.0 < drive <= np.linalg.norm(f[0], axis=1).sum() + 1e-6
    np.testing.assert_allclose(sq[:, :9], pose[:, :9])
    # the planner's Grasps carry it by default; "fraction" keeps the old target
    planned = wg.plan(jaw, cube, 4, seed=0)
    np.testing.assert_allclose(planned.squeeze, squeeze_targets(jaw, cube, planned.pose, wg.PlanOptions()))
    np.testing.assert_allclose(g.squeeze, squeeze_poses(jaw, g.pose, opt))


def test_a_grasp_with_one_touching_link_keeps_the_fraction_squeeze(jaw, cube):
    g = wg.plan(jaw, cube, 4, seed=0)
    far = g.pose.copy()
    far[:, 2] += 0.5  # half a metre away: nothing touches
    sq, used = force_squeeze_poses(jaw, cube, far, wg.PlanOptions())
    assert not used.any()
    np.testing.assert_allclose(sq, squeeze_poses(jaw, far, wg.PlanOptions()))


def test_unknown_squeeze_mode_is_refused():
    with pytest.raises(OptionsError, match="squeeze_mode"):
        wg.PlanOptions(squeeze_mode="hard")
