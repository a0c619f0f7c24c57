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
