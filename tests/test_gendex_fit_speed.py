"""The CPU speed-ups of contact-map fitting (issue 18) change no result: the grouped arg-min finds the brute force's
index, the box cull of E_pen's matches leaves the energy as it was, and the fit gives bit-identical grasps on one and
on two worker threads (with and without the object field and a re-match interval)."""

import warnings

import numpy as np
import pytest
import warp as wp

import warpgrasp as wg
from warpgrasp import search
from warpgrasp.contact_maps import GAMMA, contact_map, point_groups
from warpgrasp.errors import OptionsError
from warpgrasp.gendex import FitOptions, fit_contact_map
from warpgrasp.kernels import contact_map as ck
from warpgrasp.kernels import matching
from warpgrasp.kernels.hand_shapes import hand_box_kernel, link_spheres
from warpgrasp.kinematics import forward_kinematics, to_pose_array, transform_samples

from conftest import random_poses


@pytest.fixture(scope="module")
def jaw_box():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return wg.load_hand("parallel_jaw", device="cpu"), wg.load_object("box", device="cpu")


@pytest.fixture(scope="module")
def allegro_can():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return wg.load_hand("allegro", device="cpu"), wg.load_object("can", device="cpu")


def _surface(hand, pose):
    link_rot, link_pos = forward_kinematics(hand, to_pose_array(hand, pose))
    return transform_samples(hand, link_rot, link_pos, "surface")[0]


def _argmins(points, obj, groups=None, warm_from=None):
    B, N = points.shape[0], obj.surface_count
    index = wp.array(np.zeros((B, N), np.int32) if warm_from is None else warm_from, dtype=int, device="cpu")
    ck.contact_argmin(points, obj.surface_points, obj.surface_normals, GAMMA, index, groups,
                      warm=warm_from is not None)
    return index.numpy()


def test_grouped_argmin_is_the_brute_force_index(allegro_can):
    hand, obj = allegro_can
    rng = np.random.default_rng(0)
    pose = random_poses(hand, 12, rng, spread=0.06)  # hands around, on and inside the can
    surf = _surface(hand, pose)
    brute = _argmins(surf, obj)
    assert hand.surface_groups.shape[0] - 1 > 1
    np.testing.assert_array_equal(_argmins(surf, obj, hand.surface_groups), brute)
    # any start gives the same index: the previous arg-min only speeds the search up
    warm = rng.integers(0, hand.surface_count, size=brute.shape).astype(np.int32)
    np.testing.assert_array_equal(_argmins(surf, obj, hand.surface_groups, warm), brute)
    # groups need not follow links: blocks of consecutive points, and one group of all points
    np.testing.assert_array_equal(_argmins(surf, obj, point_groups(hand.surface_count, device="cpu")), brute)
    one = wp.array(np.array([0, hand.surface_count], np.int32), dtype=int, device="cpu")
    np.testing.assert_array_equal(_argmins(surf, obj, one), brute)


def test_grouped_argmin_with_ties_takes_the_first_index(jaw_box):
    """Duplicated hand points tie exactly: the grouped search must pick the lower index, as the brute force."""
    hand, obj = jaw_box
    pts = np.random.default_rng(1).normal(scale=0.05, size=(3, 40, 3)).astype(np.float32)
    pts[:, 30:] = pts[:, :10]  # points 30..39 repeat 0..9, in a later group
    points = wp.array(pts, dtype=wp.vec3, device="cpu")
    groups = wp.array(np.array([0, 13, 26, 40], np.int32), dtype=int, device="cpu")
    brute = _argmins(points, obj)
    np.testing.assert_array_equal(_argmins(points, obj, groups), brute)
    warm = np.full(brute.shape, 35, np.int32)  # start from a duplicate: must still end on the first copy
    np.testing.assert_array_equal(_argmins(points, obj, groups, warm), brute)


def test_contact_map_matches_reference_with_groups(allegro_can):
    from warpgrasp.contact_maps import contact_map_reference

    hand, obj = allegro_can
    pose = random_poses(hand, 3, np.random.default_rng(2), spread=0.05)
    got = contact_map(hand, obj, pose)
    pts, nrm = obj.numpy_surface()
    ref = contact_map_reference(_surface(hand, pose).numpy(), pts, nrm)
    np.testing.assert_allclose(got, ref, atol=2e-5)


def test_penetration_box_cull_keeps_the_energy(allegro_can):
    """E_pen's hand -> object matches skip samples outside the object's box + margin: the same energy as matching
    every sample against the mesh."""
    hand, obj = allegro_can
    pose = random_poses(hand, 16, np.random.default_rng(3), spread=0.05)
    target = contact_map(hand, obj, pose[:1])
    pts, nrm = obj.surface_points, obj.surface_normals
    maps = wp.array(target.astype(np.float32), dtype=float, device="cpu")
    opt = FitOptions()
    s = search.Search(hand, obj, pose, opt, ["penetration"], target=search.ContactTarget(pts, nrm, maps, 16, 1))
    culled = s.term_values()["penetration"]
    s.kinematics()
    matching.match_all(obj, float(max(0.2, 2.0 * obj.extent)), s.col, s.col_c, s.col_cn, s.col_d)
    full = wp.zeros(s.B, dtype=float, device="cpu")
    search.TERMS["penetration"].launch(s, full, 1.0)
    assert np.any(culled > 0) and np.any(culled == 0)
    np.testing.assert_array_equal(culled, full.numpy().astype(np.float64))


def test_object_penetration_hand_box_cull_keeps_the_energy(allegro_can):
    """E_pen's object -> hand part skips object points outside each posed hand's box: the same sums as without."""
    hand, obj = allegro_can
    pose = random_poses(hand, 24, np.random.default_rng(4), spread=0.04)
    link_rot, link_pos = forward_kinematics(hand, to_pose_array(hand, pose))
    pts = obj.surface_points
    B, margin = len(pose), 0.002

    def energy(lo, hi):
        out = wp.zeros(B, dtype=float, device="cpu")
        wp.launch(ck.object_hand_penetration_kernel, dim=(B, pts.shape[0]), device="cpu",
                  inputs=[link_rot, link_pos, link_spheres(link_rot, link_pos, hand.shapes), pts, hand.shapes, lo, hi,
                          margin, 1.0], outputs=[out])
        return out.numpy()

    lo, hi = wp.zeros(B, dtype=wp.vec3, device="cpu"), wp.zeros(B, dtype=wp.vec3, device="cpu")
    wp.launch(hand_box_kernel, dim=B, device="cpu", inputs=[link_rot, link_pos, hand.shapes, margin],
              outputs=[lo, hi])
    everywhere = (wp.array(np.full((B, 3), -1e9, np.float32), dtype=wp.vec3, device="cpu"),
                  wp.array(np.full((B, 3), 1e9, np.float32), dtype=wp.vec3, device="cpu"))
    culled, full = energy(lo, hi), energy(*everywhere)
    assert np.any(full > 0)
    np.testing.assert_array_equal(culled, full)


@pytest.mark.parametrize("changes", [{}, {"object_field": True}, {"contact_rematch_every": 3}])
def test_fit_is_the_same_on_one_and_two_threads(jaw_box, fit_chunk_sizes, changes):
    hand, obj = jaw_box
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        grasp = wg.plan(hand, obj, 2, seed=0, options=wg.PlanOptions(outer_steps=2, inner_steps=4))
    target = contact_map(hand, obj, grasp.pose)  # 2 maps
    S = search.MIN_GRASPS_PER_THREAD  # 2 maps x S starts: one chunk of whole maps per thread
    sizes = fit_chunk_sizes
    runs = {}
    for threads in (1, 2):
        opt = FitOptions(threads=threads, **changes)
        runs[threads] = fit_contact_map(hand, obj, target, num_starts=S, steps=6, seed=0, options=opt, return_all=True)
    assert sizes == [2 * S, S, S]  # one chunk, then two chunks side by side
    one, two = runs[1], runs[2]
    assert not np.array_equal(one.pose[:, :3], np.zeros_like(one.pose[:, :3]))
    np.testing.assert_array_equal(one.pose, two.pose)
    np.testing.assert_array_equal(one.energy, two.energy)
    for name in one.terms:
        np.testing.assert_array_equal(one.terms[name], two.terms[name], err_msg=name)
    np.testing.assert_array_equal(one.valid, two.valid)
    np.testing.assert_array_equal(one.penetration_mm, two.penetration_mm)


def test_fit_options_refuse_bad_counts():
    with pytest.raises(OptionsError, match="threads"):
        FitOptions(threads=-1)
    with pytest.raises(OptionsError, match="contact_rematch_every"):
        FitOptions(contact_rematch_every=0)
    with pytest.raises(OptionsError, match="object_field"):
        FitOptions(object_field=1)
