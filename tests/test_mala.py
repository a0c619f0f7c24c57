"""warpgrasp.datasets.mala: the dfc-style MALA sampler. Tiny settings (parallel_jaw / barrett, 4-6 chains, <= 40
steps) so it runs in seconds on a CPU."""

import warnings

import numpy as np
import pytest

import warpgrasp as wg
from warpgrasp.datasets.mala import MalaOptions, mala_sample
from warpgrasp.errors import OptionsError
from warpgrasp.rotations import r6_to_matrix


@pytest.fixture(scope="module")
def models():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return wg.load_hand("barrett", device="cpu"), wg.load_object("sphere", device="cpu")


def test_options_are_checked():
    with pytest.raises(OptionsError):
        MalaOptions(temperature=0)
    with pytest.raises(OptionsError):
        MalaOptions(temperature_decay=1.5)
    with pytest.raises(OptionsError):
        MalaOptions(rms_decay=1.0)
    with pytest.raises(OptionsError):
        MalaOptions().replace(nope=1)
    assert MalaOptions().replace(steps=3).steps == 3


def test_samples_are_grasps_within_limits_and_reproducible(models):
    hand, obj = models
    opt = MalaOptions(steps=10)
    g, stats = mala_sample(hand, obj, 4, seed=3, options=opt, return_stats=True)
    assert g.pose.shape == (len(g), hand.pose_size) and 1 <= len(g) <= 4
    assert np.all(np.isfinite(g.pose)) and g.valid is not None and g.penetration_mm is not None
    R = r6_to_matrix(g.pose[:, 3:9])
    assert np.allclose(np.einsum("bji,bjk->bik", R, R), np.eye(3), atol=1e-5)
    q = g.joints
    lo, hi = hand.dof_lower, hand.dof_upper
    assert np.all(q >= np.where(np.isfinite(lo), lo, -np.inf) - 1e-6)
    assert np.all(q <= np.where(np.isfinite(hi), hi, np.inf) + 1e-6)
    assert len(stats["acceptance"]) == 10 and all(0.0 <= a <= 1.0 for a in stats["acceptance"])
    assert stats["temperature"][0] == pytest.approx(opt.temperature)
    assert g.metadata["method"] == "mala"
    g2 = mala_sample(hand, obj, 4, seed=3, options=opt)
    assert np.allclose(np.sort(g.energy), np.sort(g2.energy))


def test_energy_gradient_matches_finite_differences(models):
    """The sampler's E / grad E (the search engine's Search.energy_and_gradient) agree along a wrist translation, up to the
    re-matching (the gradient holds the nearest points fixed; E re-matches them) and float32 noise."""
    from warpgrasp.object_model import search_object
    from warpgrasp.planner import collision_free_seeds
    from warpgrasp.search import Search

    hand, obj = models
    rng = np.random.default_rng(0)
    # open-hand seeds (spread 0): Barrett's default spread seeds put one of these two where E re-matches (jumps
    # by ~0.05) within +-2e-4 m, which no finite difference can follow
    x = collision_free_seeds(hand, obj, 2, rng, wg.PlanOptions(seed_spread=0.0))
    f = Search(hand, search_object(obj), x, wg.PlanOptions()).energy_and_gradient
    e, g = f(x)
    assert e.shape == (len(x),) and g.shape == x.shape and np.all(np.isfinite(e))
    h = 1e-4
    d = np.zeros_like(x)
    d[:, 0] = h
    fd = (f(x + d)[0] - f(x - d)[0]) / (2 * h)
    assert np.all(np.sign(fd) == np.sign(g[:, 0]))
    assert np.allclose(fd, g[:, 0], rtol=0.3, atol=0.05 * (1 + np.abs(g[:, 0]).max()))


def test_annealed_chains_lower_the_energy(models):
    hand, obj = models
    start = mala_sample(hand, obj, 6, seed=1, options=MalaOptions(steps=1))
    end, stats = mala_sample(hand, obj, 6, seed=1, options=MalaOptions(steps=40), return_stats=True)
    assert np.median(end.energy) < np.median(start.energy)
    assert np.mean(stats["acceptance"]) > 0.05


def test_zero_grasps(models):
    hand, obj = models
    g = mala_sample(hand, obj, 0)
    assert len(g) == 0
