"""Seed pre-shapes (PlanOptions.seed_preshape): joints start part of the way from open toward closed; 0 keeps the
open-hand seeds and the random stream of before."""

import os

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
    with pytest.raises(OptionsError, match="seed_narrow_roll"):
        wg.PlanOptions(seed_narrow_roll=1.5)


def test_seed_shares_default_to_the_hand_spec(tmp_path):
    """PlanOptions' seed_spread / seed_narrow_roll None take the hand spec's values (Barrett spread 1, Shadow narrow
    roll 1, others 0; a hand with no spec narrow roll 1); a number overrides the spec; a spec value outside [0, 1] is
    refused when loading."""
    import shutil

    from warpgrasp.errors import HandSpecError
    from warpgrasp.seeds import seed_options

    want = {"barrett": (1.0, 0.0), "shadow": (0.0, 1.0), "allegro": (0.0, 0.0), "leap": (0.0, 0.0)}
    for name, (spread, narrow) in want.items():
        hand = wg.load_hand(name, device="cpu")
        got = seed_options(hand, wg.PlanOptions())
        assert (got["spread"], got["narrow_roll"]) == (spread, narrow), name
        got = seed_options(hand, wg.PlanOptions(seed_spread=0.5, seed_narrow_roll=0.25))
        assert (got["spread"], got["narrow_roll"]) == (0.5, 0.25), name
    from conftest import panda_urdf

    if panda_urdf() is not None:  # a hand with no spec at all: every seed rolled (hand_spec.NO_SPEC_NARROW_ROLL)
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            panda = wg.load_hand(panda_urdf(), device="cpu")
        assert seed_options(panda, wg.PlanOptions())["narrow_roll"] == 1.0
        assert seed_options(panda, wg.PlanOptions(seed_narrow_roll=0.0))["narrow_roll"] == 0.0
    src = os.path.dirname(wg.load_hand("shadow", device="cpu").description_path)
    dst = tmp_path / "shadow"
    shutil.copytree(src, dst)
    spec = (dst / "spec.yaml").read_text().replace("seed_narrow_roll: 1.0", "seed_narrow_roll: 2.0")
    (dst / "spec.yaml").write_text(spec)
    with pytest.raises(HandSpecError, match="seed_narrow_roll"):
        wg.load_hand(str(dst), device="cpu")


def test_closing_axis_runs_across_the_palm_to_the_opposing_finger():
    """Barrett: finger 3 opposes fingers 1 and 2 along the palm's y; the parallel jaw's two fingers along y too;
    every hand's axis is a unit vector orthogonal to its approach axis."""
    from warpgrasp.seeds import closing_axis

    for name, want in (("barrett", [0, 1, 0]), ("parallel_jaw", [0, 1, 0])):
        axis = closing_axis(wg.load_hand(name, device="cpu"))
        assert abs(axis @ np.asarray(want, float)) > 0.99, (name, axis)
    for name in ("allegro", "shadow", "leap", "robotiq3f", "ezgripper"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            hand = wg.load_hand(name, device="cpu")
        axis = closing_axis(hand)
        assert axis is not None and abs(np.linalg.norm(axis) - 1) < 1e-9
        assert abs(axis @ np.asarray(hand.approach_axis)) < 1e-9


def test_narrow_roll_puts_the_closing_axis_across_the_narrow_side():
    """On a 6 x 16 x 21 cm box every seed's closing axis lies along the narrowest box edge orthogonal to its
    approach (within the 10-degree tilt and the 10-degree roll noise); a sphere has no narrow side, so its seeds
    keep their random rolls; narrow_roll 0 keeps the seeds bit for bit."""
    import trimesh

    from warpgrasp.rotations import r6_to_matrix
    from warpgrasp.seeds import closing_axis, palm_in_root

    hand = wg.load_hand("barrett", device="cpu")
    box = wg.load_object(trimesh.creation.box([0.06, 0.16, 0.21]), device="cpu")
    pts, nrm = box.numpy_surface()
    before = seed_poses(hand, pts, nrm, 64, np.random.default_rng(0))
    np.testing.assert_array_equal(seed_poses(hand, pts, nrm, 64, np.random.default_rng(0), narrow_roll=0.0), before)
    s = seed_poses(hand, pts, nrm, 64, np.random.default_rng(0), narrow_roll=1.0)
    R_pr, _ = palm_in_root(hand, hand.open_q)
    R = r6_to_matrix(s[:, 3:9]) @ R_pr
    approach = np.einsum("bij,j->bi", R, hand.approach_axis)
    closing = np.einsum("bij,j->bi", R, closing_axis(hand))
    dims = np.array([0.06, 0.16, 0.21])
    face = np.argmax(np.abs(approach), axis=1)  # the box axis the seed approaches along
    narrow = np.array([min((i for i in range(3) if i != f), key=lambda i: dims[i]) for f in face])
    cos = np.abs(closing[np.arange(64), narrow])
    assert np.mean(cos > np.cos(np.deg2rad(35))) > 0.9 and np.median(cos) > np.cos(np.deg2rad(15))
    ball = wg.load_object("sphere", device="cpu")
    bp, bn = ball.numpy_surface()
    np.testing.assert_allclose(seed_poses(hand, bp, bn, 32, np.random.default_rng(0), narrow_roll=1.0)[:, :9],
                               seed_poses(hand, bp, bn, 32, np.random.default_rng(0))[:, :9], atol=1e-12)
