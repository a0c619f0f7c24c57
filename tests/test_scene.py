"""Applications: synthetic segmented scenes, mask-conditioned planning, refinement of perturbed grasps."""

import warnings

import numpy as np
import pytest

import warpgrasp as wg
from warpgrasp.errors import ObjectError
from warpgrasp.options import LEGACY_CHECK
from warpgrasp.rotations import axis_angle_to_matrix, matrix_to_r6, r6_to_matrix
from warpgrasp.scene import load_cloud, make_scene, plan_in_scene, refine

# plan_in_scene keeps its own check (contacts within contact_distance, opposition); it has no squeeze refinement
# yet, so its fingers are judged at the 5 mm of the rule before issue 16 (warpgrasp.options.LEGACY_CHECK).
FAST = wg.PlanOptions(outer_steps=12, inner_steps=10, **LEGACY_CHECK)
OBJECTS = ("can", "box", "cube")  # shipped primitives: no optional assets needed


@pytest.fixture(scope="module")
def scene():
    return make_scene(OBJECTS, seed=0)


@pytest.fixture(scope="module")
def scene_grasps(scene, jaw):
    return plan_in_scene(jaw, scene.points, scene.normals, scene.labels, target=1, num_grasps=32, seed=0,
                         options=FAST, viewpoint=scene.camera_position)


def test_scene_has_labelled_partial_cloud_facing_the_camera(scene):
    assert scene.labels.shape == (len(scene.points),)
    assert set(np.unique(scene.labels)) == {0, 1, 2, 3}
    to_cam = scene.camera_position - scene.points
    assert np.all(np.sum(scene.normals * to_cam, axis=1) > 0)  # normals turned toward the camera
    assert scene.points[scene.labels == 0, 2] == pytest.approx(0.0, abs=1e-5)  # table plane z = 0
    meshes = scene.true_meshes()
    for k, m in enumerate(meshes, start=1):  # every object point lies on its own true mesh, objects rest on z = 0
        p = scene.points[scene.labels == k][::20]
        _, dist, _ = __import__("trimesh").proximity.closest_point(m, p)
        assert dist.max() < 1e-4
        assert m.bounds[0, 2] == pytest.approx(0.0, abs=1e-9)
    c = [m.bounds.mean(0)[:2] for m in meshes]  # non-overlapping footprints
    r = [0.5 * np.linalg.norm(m.extents[:2]) for m in meshes]
    for i in range(3):
        for j in range(i + 1, 3):
            assert np.linalg.norm(c[i] - c[j]) > 0.5 * (r[i] + r[j])


def test_noise_and_mask_knobs():
    clean = make_scene(OBJECTS, seed=2, width=160, height=120)
    noisy = make_scene(OBJECTS, seed=2, width=160, height=120, noise_mm=2.0)
    moved = np.linalg.norm(noisy.points - clean.points, axis=1)
    assert 0.5e-3 < np.median(moved) < 4e-3
    eroded = make_scene(OBJECTS, seed=2, width=160, height=120, erode_px=2)
    dilated = make_scene(OBJECTS, seed=2, width=160, height=120, dilate_px=2)
    for k in (1, 2, 3):
        n = (clean.labels == k).sum()
        assert (eroded.labels == k).sum() < n < (dilated.labels == k).sum()
    assert len(eroded) == len(clean) and np.allclose(eroded.points, clean.points)


@pytest.mark.parametrize("ext", [".npz", ".ply"])
def test_scene_file_roundtrip(tmp_path, ext):
    cloud = make_scene(OBJECTS, seed=1, width=96, height=72)
    path = tmp_path / f"scene{ext}"
    cloud.save(path)
    back = load_cloud(path)
    assert np.allclose(back.points, cloud.points, atol=1e-6 if ext == ".ply" else 0)
    assert np.allclose(back.normals, cloud.normals, atol=1e-6 if ext == ".ply" else 0)
    assert np.array_equal(back.labels, cloud.labels)
    assert np.allclose(back.camera_K, cloud.camera_K) and np.allclose(back.camera_pose, cloud.camera_pose)
    assert back.names == cloud.names and np.allclose(back.object_poses, cloud.object_poses)
    assert np.allclose(back.table_plane, [0, 0, 1, 0])


def test_grasps_touch_only_the_target_and_avoid_neighbours_and_table(scene, jaw, scene_grasps):
    valid = scene_grasps.valid_only()
    assert len(valid) >= 1, "no valid scene grasp"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        true = [wg.load_object(m, device="cpu") for m in scene.true_meshes()]
    target = wg.final_check(jaw, true[0], valid.pose, FAST)
    assert np.all(target["penetration_mm"] <= 1.0)
    assert np.all(target["contact_count"] >= 1)  # touches the target (within contact_distance, 5 mm, of the mesh)
    near = FAST.replace(contact_distance=0.002)
    for neighbour in true[1:]:
        chk = wg.final_check(jaw, neighbour, valid.pose, near)
        assert np.all(chk["penetration_mm"] <= 1.0)
        assert np.all(chk["contact_count"] == 0)  # and nothing else
    pts, _ = wg.hand_samples(jaw, valid.pose, "check")
    assert pts[..., 2].min() >= -1e-3  # no hand sample more than 1 mm below the table
    assert scene_grasps.metadata["frame"] == "scene" and scene_grasps.metadata["target_label"] == 1


def test_bad_scene_inputs_give_clear_errors(scene, jaw):
    p, n, lab = scene.points, scene.normals, scene.labels
    with pytest.raises(ObjectError, match="no points carry the target label 7"):
        plan_in_scene(jaw, p, n, lab, target=7, num_grasps=1)
    with pytest.raises(ObjectError, match="one entry per point"):
        plan_in_scene(jaw, p, n, lab[:-5], target=1, num_grasps=1)
    bad = p.copy()
    bad[10] = np.nan
    with pytest.raises(ObjectError, match="NaN"):
        plan_in_scene(jaw, bad, n, lab, target=1, num_grasps=1)


def _perturb(hand, pose, rng):
    B = len(pose)
    out = pose.copy()
    d = rng.normal(size=(B, 3))
    out[:, :3] += d / np.linalg.norm(d, axis=1, keepdims=True) * rng.uniform(0.01, 0.02, size=(B, 1))
    axis = rng.normal(size=(B, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    out[:, 3:9] = matrix_to_r6(axis_angle_to_matrix(axis, np.full(B, np.deg2rad(10.0))) @ r6_to_matrix(pose[:, 3:9]))
    out[:, 9:] = np.clip(out[:, 9:] + rng.choice([-0.2, 0.2], size=(B, hand.dof)), hand.dof_lower, hand.dof_upper)
    return out


def test_refine_recovers_perturbed_grasps_in_13_steps():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        hand, obj = wg.load_hand("barrett", device="cpu"), wg.load_object("can", device="cpu")
    planned = wg.plan(hand, obj, 12, seed=0, options=FAST).valid_only()
    assert len(planned) >= 4
    coarse = _perturb(hand, planned.pose, np.random.default_rng(0))
    out = refine(hand, obj, coarse, steps=13)
    before, after = np.array(out.metadata["energy_before"]), np.array(out.metadata["energy_after"])
    assert np.allclose(after, out.energy)
    # tolerance: the median grasp ends within 3x its planned energy (measured ~1.4x), and the batch loses
    # more than 75% of the energy the perturbation added (measured ~90%)
    assert np.median(after / planned.energy) <= 3.0
    assert after.mean() <= 0.25 * before.mean()
    assert before.mean() >= 5 * planned.energy.mean()  # the perturbation was real
    assert out.metadata["refine_steps"] == 13 and out.metadata["refine_options"]["inner_steps"] == 1


def test_scene_finishing_adds_contacts_and_never_loses_a_valid_grasp(scene, jaw):
    """plan_in_scene ends with the planner's depenetrate + squeeze on the target (the default 1 mm contact rule); a
    finished pose that fails the scene check replaces a search pose that passed it nowhere, so the same search
    gives at least as many valid grasps, with more contacts."""
    opt = wg.PlanOptions(outer_steps=12, inner_steps=10)

    def run(options):
        return plan_in_scene(jaw, scene.points, scene.normals, scene.labels, target=1, num_grasps=32, seed=0,
                             options=options, viewpoint=scene.camera_position)

    finished, search_only = run(opt), run(opt.replace(depenetrate_steps=0, squeeze_refine_steps=0))
    assert len(search_only) == len(finished)
    assert finished.valid.sum() >= search_only.valid.sum()
    assert finished.contact_count.mean() > search_only.contact_count.mean()


def test_refine_finishes_its_grasps_and_never_makes_a_valid_one_invalid():
    """refine ends with the planner's finishing steps, so the fingers that the descent leaves hovering close onto the
    object again (before: refined grasps kept 0.1-0.6 contacts on average and none was valid); a grasp valid as
    given comes back valid, refined or as given."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        hand, obj = wg.load_hand("barrett", device="cpu"), wg.load_object("can", device="cpu")
    planned = wg.plan(hand, obj, 24, seed=0)
    assert 2 <= planned.valid.sum() < len(planned)
    again = refine(hand, obj, planned, steps=13)
    assert np.all(again.valid[planned.valid])
    assert again.metadata["refine_kept_input"] <= planned.valid.sum()
    coarse = _perturb(hand, planned.pose, np.random.default_rng(0))
    finished = refine(hand, obj, coarse, steps=13)
    lifted = refine(hand, obj, coarse, steps=13, options=wg.PlanOptions(
        inner_steps=1, lr_decay=0.9, beta1=0.5, depenetrate_steps=0, squeeze_refine_steps=0))
    assert lifted.contact_count.mean() < 1.0  # the descent alone leaves the fingers off the surface
    assert finished.contact_count.mean() >= lifted.contact_count.mean() + 0.5
