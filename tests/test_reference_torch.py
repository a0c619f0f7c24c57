"""The torch DiPGrasp reference (bench/reference_torch.py, the benchmark baseline) against the Warp planner's
kernels, on the same point-cloud object (ObjectModel.from_points of the can's 2048 samples).

Exact (float32 round-off): FK link frames; every term and the pose gradient when Warp's kernels are fed torch's
correspondences; with each side matching by itself, the terms without matching (object -> hand barrier, joint
limits, self-collision). Different by construction with own matching (surfel-disc closest point and direction
normal in Warp vs nearest sample centre and its stored normal in torch): point_plane agrees to 25% on average over planned
grasps,
normal / force_closure / collision_hand are only checked to be finite (see compare_with_warp's docstring).
"""

import os
import sys
import warnings

import numpy as np
import pytest

torch = pytest.importorskip("torch")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "bench"))

import warp as wp  # noqa: E402

wp.config.quiet = True

import warpgrasp as wg  # noqa: E402
from reference_torch import (OWN_MATCH_EXACT, SAME_MATCH_TOL, GRAD_RTOL, TERMS, TorchReference,  # noqa: E402
                             compare_with_warp)
from warpgrasp.rotations import matrix_to_r6, random_rotations  # noqa: E402

DEV = "cpu"


@pytest.fixture(scope="module")
def can():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return wg.load_object("can", device=DEV)


def _poses(hand, obj, rng, planned=4, shell=4):
    """Planned grasps (contacts, light penetration) and random poses on a shell hugging the can (deep
    penetration, joint barriers active)."""
    g = wg.plan(hand, obj, planned, seed=0, options=wg.PlanOptions(outer_steps=2, inner_steps=5))
    d = rng.normal(size=(shell, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    t = d * rng.uniform(0.03, 0.07, size=(shell, 1))
    lo = np.where(np.isfinite(hand.dof_lower), hand.dof_lower, -np.pi)
    hi = np.where(np.isfinite(hand.dof_upper), hand.dof_upper, np.pi)
    q = lo + (hi - lo) * rng.uniform(0.02, 0.98, size=(shell, hand.dof))
    rand = np.concatenate([t, matrix_to_r6(random_rotations(shell, rng)), q], axis=1)
    return np.concatenate([g.pose[:planned], rand]).astype(np.float32).astype(np.float64)


@pytest.mark.parametrize("name", ["barrett", "parallel_jaw", "schunk_svh"])  # independent / prismatic+mimic / mimic
def test_torch_reference_agrees_with_warp(name, can):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        hand = wg.load_hand(name, device=DEV)
    pose = _poses(hand, can, np.random.default_rng(7))

    # FK: torch R/t chain vs the Warp kernel
    ref = TorchReference(hand, can, dtype=torch.float64)
    R, t = ref.forward_kinematics(torch.as_tensor(pose))
    wR, wt = wg.forward_kinematics(hand, wp.array(pose.astype(np.float32), dtype=float, device=DEV))
    np.testing.assert_allclose(R.numpy(), wR.numpy(), atol=2e-5)
    np.testing.assert_allclose(t.numpy(), wt.numpy(), atol=2e-6)

    r = compare_with_warp(hand, can, pose)
    for term in TERMS:
        rtol = SAME_MATCH_TOL[term][0]
        assert r["same_matching"][term] <= rtol, (term, r["same_matching"][term])
        assert np.all(np.isfinite(r["torch"][term])) and np.all(np.isfinite(r["warp"][term]))
    assert r["grad"] <= GRAD_RTOL, r["grad"]
    for term in OWN_MATCH_EXACT:
        rtol, atol = SAME_MATCH_TOL[term]
        np.testing.assert_allclose(r["warp"][term], r["torch"][term], rtol=rtol, atol=atol, err_msg=term)
    # point-to-plane residuals are the same plane distance wherever the query projects inside its surfel:
    # close on the planned grasps (hand on the surface), not on the deeply penetrating shell poses
    w, tt = r["warp"]["point_plane"][:4].mean(), r["torch"]["point_plane"][:4].mean()
    assert abs(w - tt) <= 0.25 * max(abs(tt), 1e-9), (w, tt)
    # the energies are active: the shell poses penetrate and sit near the joint limits
    assert r["torch"]["collision_object"].max() > 0 and r["torch"]["joint_limit"].max() > 0


def test_torch_reference_gradient_matches_finite_differences(can):
    """Autograd of the torch energy (matching held fixed) against float64 central differences."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        hand = wg.load_hand("barrett", device=DEV)
    pose = torch.as_tensor(_poses(hand, can, np.random.default_rng(3), planned=0, shell=2))
    ref = TorchReference(hand, can, dtype=torch.float64)
    _, _, state = ref.energy(pose, return_state=True)
    m = state["match"]
    _, _, g = ref.energy_and_grad(pose, correspondences=m)
    eps = 1e-6
    for j in [0, 2, 4, 8, 9, 12]:
        dp = torch.zeros_like(pose)
        dp[:, j] = eps
        fd = (ref.energy(pose + dp, m)[0] - ref.energy(pose - dp, m)[0]) / (2 * eps)
        np.testing.assert_allclose(g[:, j].numpy(), fd.numpy(), rtol=2e-4, atol=1e-4 * float(g.abs().max()))
