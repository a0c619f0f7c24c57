"""Seed pre-shapes (PlanOptions.seed_preshape): joints start part of the way from open toward closed; 0 keeps the
open-hand seeds and the random stream of before."""

import numpy as np
import pytest

import warpgrasp as wg
from warpgrasp.errors import OptionsError
from warpgrasp.seeds import seed_poses


def _seeds(hand, obj, preshape, count=16):
    pts, nrm = obj.numpy_surface()
    return seed_poses(hand, pts, nrm, count, np.random.default_rng(3), preshape=preshape)


def test_zero_preshape_is_the_open_hand_bit_for_bit(cube):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        hand = wg.load_hand("allegro", device="cpu")
    pts, nrm = cube.numpy_surface()
    before = seed_poses(hand, pts, nrm, 16, np.random.default_rng(3))
    np.testing.assert_array_equal(_seeds(hand, cube, 0.0), before)
    np.testing.assert_array_equal(before[:, 9:], np.broadcast_to(hand.open_q, (16, hand.dof)))


def test_preshape_spreads_joints_between_open_and_the_fraction_toward_closed(cube):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        hand = wg.load_hand("allegro", device="cpu")
    s = _seeds(hand, cube, 0.5)
    frac = (s[:, 9:] - hand.open_q) / np.where(hand.closed_q != hand.open_q, hand.closed_q - hand.open_q, np.inf)
    moving = hand.closed_q != hand.open_q
    assert np.all(frac[:, moving] >= 0) and np.all(frac[:, moving] < 0.5)
    assert frac[:, moving].std() > 0.1  # spread, not one pose
    np.testing.assert_array_equal(s[:, :9], _seeds(hand, cube, 0.0)[:, :9])  # wrists unchanged


def test_preshape_outside_zero_one_is_refused():
    with pytest.raises(OptionsError, match="seed_preshape"):
        wg.PlanOptions(seed_preshape=1.5)


def test_spread_draws_only_spread_joints_across_their_range(cube):
    """seed_spread = 1: Barrett's two finger-spread joints start anywhere in their limits (uniform), every other
    joint and the wrists stay as the open seeds; spread 0 keeps the stream."""
    from warpgrasp.seeds import spread_joints

    hand = wg.load_hand("barrett", device="cpu")
    pts, nrm = cube.numpy_surface()
    open_seeds = seed_poses(hand, pts, nrm, 256, np.random.default_rng(3))
    np.testing.assert_array_equal(seed_poses(hand, pts, nrm, 256, np.random.default_rng(3), spread=0.0), open_seeds)
    s = seed_poses(hand, pts, nrm, 256, np.random.default_rng(3), spread=1.0)
    mask = spread_joints(hand)
    assert [n for n, m in zip(hand.dof_names, mask) if m] == ["finger_1_prox_joint", "finger_2_prox_joint"]
    np.testing.assert_array_equal(s[:, :9], open_seeds[:, :9])
    np.testing.assert_array_equal(s[:, 9:][:, ~mask], open_seeds[:, 9:][:, ~mask])
    q = s[:, 9:][:, mask]
    lo, hi = hand.dof_lower[mask], hand.dof_upper[mask]
    assert np.all(q >= lo) and np.all(q <= hi)
    # uniform over [-pi, 0] / [0, pi]: mean at mid-range, std pi / sqrt(12) = 0.91 (256 draws: +-0.1 / +-0.05)
    np.testing.assert_allclose(q.mean(axis=0), (lo + hi) / 2, atol=0.25)
    np.testing.assert_allclose(q.std(axis=0), (hi - lo) / np.sqrt(12), atol=0.12)
    half = seed_poses(hand, pts, nrm, 256, np.random.default_rng(3), spread=0.5)[:, 9:][:, mask]
    assert np.all(np.abs(half - hand.open_q[mask]) <= 0.5 * (hi - lo) + 1e-12)


def test_spread_outside_zero_one_is_refused():
    with pytest.raises(OptionsError, match="seed_spread"):
        wg.PlanOptions(seed_spread=-0.1)
