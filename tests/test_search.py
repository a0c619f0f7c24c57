"""The public search engine: its term registry, chunking to a memory budget, and the fit running through it."""

import warnings
from dataclasses import dataclass

import numpy as np
import pytest
import warp as wp

import warpgrasp as wg
from warpgrasp import search
from warpgrasp.contact_maps import contact_map
from warpgrasp.gendex import FitOptions, fit_contact_map


@pytest.fixture(scope="module")
def jaw_box():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return wg.load_hand("parallel_jaw", device="cpu"), wg.load_object("box", device="cpu")


@wp.kernel
def wrist_height_kernel(pose: wp.array2d(dtype=float), weight: float, energy_out: wp.array(dtype=float)):
    b = wp.tid()
    wp.atomic_add(energy_out, b, weight * pose[b, 2] * pose[b, 2])


@dataclass(frozen=True)
class HeightOptions:
    weight_wrist_height: float = 3.0


def test_a_registered_term_joins_the_energy_and_its_gradient(jaw_box):
    hand, obj = jaw_box

    def launch(s, out, w):
        wp.launch(wrist_height_kernel, dim=s.B, device=s.device, inputs=[s.pose, w], outputs=[out])

    search.register_term(search.Term("wrist_height", "weight_wrist_height", launch))
    try:
        opt = wg.PlanOptions()
        pose = np.zeros((3, hand.pose_size))
        pose[:, 2] = [0.1, -0.2, 0.3]
        pose[:, 3], pose[:, 7] = 1.0, 1.0
        pose[:, 9:] = hand.open_q
        base = search.Search(hand, obj, pose, opt, search.PLAN_TERMS)
        e0, g0 = base.energy_and_gradient(pose)

        class Both:  # the planner's options plus the new weight
            def __getattr__(self, name):
                return getattr(HeightOptions(), name) if name == "weight_wrist_height" else getattr(opt, name)

        more = search.Search(hand, obj, pose, Both(), search.PLAN_TERMS + ("wrist_height",))
        e1, g1 = more.energy_and_gradient(pose)
        np.testing.assert_allclose(e1 - e0, 3.0 * pose[:, 2] ** 2, rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(g1[:, 2] - g0[:, 2], 6.0 * pose[:, 2], rtol=1e-4, atol=1e-6)
        assert more.term_values()["wrist_height"] == pytest.approx(pose[:, 2] ** 2, rel=1e-5)
    finally:
        search.TERMS.pop("wrist_height")


def test_unknown_term_and_missing_arguments_are_refused(jaw_box):
    hand, obj = jaw_box
    pose = np.zeros((1, hand.pose_size))
    pose[0, 3], pose[0, 7] = 1.0, 1.0
    with pytest.raises(KeyError, match="unknown energy terms"):
        search.Search(hand, obj, pose, wg.PlanOptions(), ("point_plane", "no_such_term"))
    with pytest.raises(ValueError, match="obstacles"):
        search.Search(hand, obj, pose, wg.PlanOptions(), search.PLAN_TERMS + search.SCENE_TERMS)
    with pytest.raises(ValueError, match="ContactTarget"):
        search.Search(hand, obj, pose, FitOptions(), search.FIT_TERMS)


def test_chunks_hold_whole_maps():
    assert list(search.chunks(10, 4, multiple=3)) == [(0, 3), (3, 6), (6, 9), (9, 10)]
    assert list(search.chunks(5, 2)) == [(0, 2), (2, 4), (4, 5)]
    assert list(search.chunks(4, 1, multiple=2)) == [(0, 2), (2, 4)]  # a chunk never splits a map's starts


def test_fit_of_10000_starts_runs_in_memory_bounded_chunks(jaw_box, fit_chunk_sizes):
    """10,000 starts (2,500 maps x 4) under a 20 MB budget: every Search holds at most the chunk size, a whole
    number of maps, and together they cover every start once."""
    hand, obj = jaw_box
    rng = np.random.default_rng(0)
    idx = rng.choice(obj.surface_count, 48, replace=False)
    pts, nrm = (a[idx] for a in obj.numpy_surface())
    K, S = 2500, 4
    target = rng.uniform(0.0, 1.0, size=(K, len(pts)))
    opt = FitOptions(memory_budget_mb=20.0)
    limit = search.chunk_size(hand, opt, search.FIT_TERMS, map_points=len(pts))
    sizes = fit_chunk_sizes
    g = fit_contact_map(hand, obj, target, num_starts=S, steps=1, seed=0, points=pts, normals=nrm, options=opt)
    assert len(g.pose) == K and np.all(np.isfinite(g.energy))
    assert sum(sizes) == K * S and len(sizes) > 1
    assert max(sizes) <= limit and all(s % S == 0 for s in sizes)


def test_chunked_fit_equals_one_chunk(jaw_box):
    hand, obj = jaw_box
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        grasp = wg.plan(hand, obj, 2, seed=0, options=wg.PlanOptions(outer_steps=2, inner_steps=4))
    target = np.repeat(contact_map(hand, obj, grasp.pose[:1]), 4, axis=0)
    one = fit_contact_map(hand, obj, target, num_starts=3, steps=5, seed=0, return_all=True)
    many = fit_contact_map(hand, obj, target, num_starts=3, steps=5, seed=0, return_all=True,
                           options=FitOptions(memory_budget_mb=0.05))
    np.testing.assert_array_equal(one.pose, many.pose)
    np.testing.assert_array_equal(one.energy, many.energy)
