"""Bad hands, specs, objects and grasp arrays raise a clear error that names the file and element."""

import os
import warnings

import numpy as np
import pytest
import trimesh

import warpgrasp as wg
from warpgrasp.errors import GraspFileError, HandDescriptionError, HandSpecError, ObjectError

from conftest import write_urdf

J = {"name": "j1", "type": "revolute", "parent": "a", "child": "b"}


def load(path, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return wg.load_hand(path, device="cpu", **kw)


def test_missing_mesh_file_is_named(tmp_path):
    extra = ('<link name="m"><collision><geometry><mesh filename="package://hand/meshes/finger.stl"/></geometry>'
             '</collision></link><joint name="jm" type="fixed"><parent link="a"/><child link="m"/></joint>')
    path = write_urdf(tmp_path / "h.urdf", ["a", "b"], [J], extra)
    with pytest.raises(HandDescriptionError, match=r"link 'm'.*finger\.stl.*not found"):
        load(path)


def test_unknown_joint_type_is_named(tmp_path):
    path = write_urdf(tmp_path / "h.urdf", ["a", "b"], [{**J, "type": "spherical"}])
    with pytest.raises(HandDescriptionError, match=r"joint 'j1'.*unsupported type 'spherical'"):
        load(path)


def test_cycle_is_refused(tmp_path):
    path = write_urdf(tmp_path / "h.urdf", ["a", "b"], [J, {**J, "name": "j2", "parent": "b", "child": "a"}])
    with pytest.raises(HandDescriptionError, match="cycle"):
        load(path)


def test_disconnected_tree_is_refused(tmp_path):
    path = write_urdf(tmp_path / "h.urdf", ["a", "b", "c"], [J])
    with pytest.raises(HandDescriptionError, match=r"not connected.*roots found: a, c"):
        load(path)


def test_link_with_two_parents_is_refused(tmp_path):
    path = write_urdf(tmp_path / "h.urdf", ["a", "b", "c"], [J, {**J, "name": "j2", "parent": "c"}])
    with pytest.raises(HandDescriptionError, match="child of two joints"):
        load(path)


def test_zero_axis_and_inverted_limits(tmp_path):
    path = write_urdf(tmp_path / "h.urdf", ["a", "b"], [{**J, "axis": "0 0 0"}])
    with pytest.raises(HandDescriptionError, match=r"joint 'j1'.*zero-length"):
        load(path)
    path = write_urdf(tmp_path / "h2.urdf", ["a", "b"], [{**J, "lower": 1, "upper": -1}])
    with pytest.raises(HandDescriptionError, match=r"joint 'j1'.*lower=1.0 > upper=-1.0"):
        load(path)


def test_mimic_loop_is_refused(tmp_path):
    path = write_urdf(tmp_path / "h.urdf", ["a", "b", "c"], [
        {**J, "mimic": "j2"}, {**J, "name": "j2", "child": "c", "mimic": "j1"}])
    with pytest.raises(HandDescriptionError, match="mimic joints form a loop"):
        load(path)


def test_spec_naming_missing_link(tmp_path):
    path = write_urdf(tmp_path / "h.urdf", ["a", "b"], [J])
    with pytest.raises(HandSpecError, match=r"palm_link 'palm'.*not a link"):
        load(path, spec={"palm_link": "palm"})
    with pytest.raises(HandSpecError, match=r"contact_links names 'tip'"):
        load(path, spec={"contact_links": ["b", "tip"]})
    with pytest.raises(HandSpecError, match=r"open_pose\['j1'\] = 5"):
        load(path, spec={"open_pose": {"j1": 5}})
    (tmp_path / "spec.yaml").write_text("palm_lnk: a\n")
    with pytest.raises(HandSpecError, match="unknown keys"):
        load(path)


def test_unknown_hand_name_lists_shipped_hands():
    with pytest.raises(HandDescriptionError, match="unknown hand 'no_such_hand'"):
        wg.load_hand("no_such_hand", device="cpu")


def test_missing_description_file():
    with pytest.raises(HandDescriptionError, match="not found"):
        wg.load_hand("/nonexistent/hand.urdf", device="cpu")


def test_spec_without_inference_warns(tmp_path):
    path = write_urdf(tmp_path / "h.urdf", ["a", "b"], [J])
    with pytest.warns(UserWarning, match="inferred palm_link"):
        wg.load_hand(path, device="cpu")


def test_empty_mesh():
    with pytest.raises(ObjectError, match="empty"):
        wg.load_object(trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=int)), device="cpu")


def test_nan_vertices(tmp_path):
    box = trimesh.creation.box(extents=[0.05, 0.05, 0.05])
    v = box.vertices.copy()
    v[3] = np.nan
    path = tmp_path / "nan.obj"
    with open(path, "w") as f:
        f.writelines(f"v {a} {b} {c}\n" for a, b, c in v)
        f.writelines(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in box.faces)
    with pytest.raises(ObjectError, match=r"nan\.obj: vertex 3 is NaN"):
        wg.load_object(str(path), device="cpu")


def test_zero_area_faces_are_removed_with_a_warning_or_refused():
    box = trimesh.creation.box(extents=[0.05, 0.05, 0.05])
    faces = np.concatenate([box.faces, [[0, 0, 1], [2, 2, 2]]])
    with pytest.warns(UserWarning, match="removed 2 zero-area faces"):
        obj = wg.load_object(trimesh.Trimesh(box.vertices, faces, process=False), device="cpu")
    assert len(obj.faces) == 12
    flat = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1, 2]], process=False)
    with pytest.raises(ObjectError, match="zero area|empty"):
        wg.load_object(flat, device="cpu")


def test_missing_object_file():
    with pytest.raises(ObjectError, match="object file not found"):
        wg.load_object("/nonexistent/mug.stl", device="cpu")


def test_point_clouds_empty_and_nan():
    with pytest.raises(ObjectError, match="empty"):
        wg.ObjectModel.from_points(np.zeros((0, 3)), device="cpu")
    pts = np.random.default_rng(0).normal(size=(50, 3))
    pts[7] = np.nan
    with pytest.raises(ObjectError, match="index 7"):
        wg.ObjectModel.from_points(pts, device="cpu")


def test_pose_of_wrong_shape_or_nan(tmp_path):
    from warpgrasp.kinematics import check_pose

    path = write_urdf(tmp_path / "h.urdf", ["a", "b"], [J])
    hand = load(path)
    with pytest.raises(GraspFileError, match=r"needs \[B, 10\]"):
        check_pose(hand, np.zeros((3, 12)))
    bad = np.tile([0, 0, 0, 1, 0, 0, 0, 1, 0, 0.0], (2, 1))
    bad[1, 2] = np.nan
    with pytest.raises(GraspFileError, match="row 1"):
        check_pose(hand, bad)


def test_grasp_file_of_another_hand(tmp_path):
    path = write_urdf(tmp_path / "h.urdf", ["a", "b"], [J])
    hand = load(path)
    g = wg.Grasps("other", ("x", "y"), np.tile([0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0.0], (2, 1)))
    g.save(tmp_path / "g.npz")
    with pytest.raises(GraspFileError, match="file is for hand 'other'"):
        wg.Grasps.load(tmp_path / "g.npz", hand=hand)
    assert not any(f.endswith(".tmp.npz") for f in os.listdir(tmp_path))


def test_grasp_file_of_a_newer_format_or_with_bad_arrays(tmp_path):
    import json

    g = wg.Grasps("jaw", ("x",), np.tile([0, 0, 0, 1, 0, 0, 0, 1, 0, 0.0], (3, 1)), energy=np.arange(3.0))
    g.save(tmp_path / "g.npz")
    data = dict(np.load(tmp_path / "g.npz"))
    meta = json.loads(str(data["metadata"]))

    def write(name, **change):
        np.savez(tmp_path / name, **{**data, **change})
        return tmp_path / name

    newer = write("newer.npz", metadata=np.array(json.dumps({**meta, "format_version": 99})))
    with pytest.raises(GraspFileError, match="format 99; this warpgrasp reads format 1"):
        wg.Grasps.load(newer)
    with pytest.raises(GraspFileError, match=r"'energy' has shape \(1,\).*one number row per grasp \(3\)"):
        wg.Grasps.load(write("short.npz", energy=np.zeros(1)))
    with pytest.raises(GraspFileError, match="not a warpgrasp grasp file"):
        wg.Grasps.load(write("objects.npz", energy=np.array([None, 1, "a"], dtype=object)))
    assert np.allclose(wg.Grasps.load(tmp_path / "g.npz").energy, [0, 1, 2])


def test_counts_and_seeds_must_be_whole_numbers(jaw):
    from warpgrasp.errors import OptionsError

    for bad in (dict(outer_steps=2.5), dict(inner_steps=1.5), dict(fc_contacts=2.5), dict(squeeze_refine_steps=0.5)):
        with pytest.raises(OptionsError, match=f"PlanOptions.{next(iter(bad))} must be a whole number"):
            wg.PlanOptions(**bad)
    assert type(wg.PlanOptions(outer_steps=3.0).outer_steps) is int
    cube = wg.load_object("cube", device="cpu")
    for seed in (-1, 1.5, "a", None):
        with pytest.raises(OptionsError, match="seed must be"):
            wg.plan(jaw, cube, 1, seed=seed)


def test_object_too_large_for_a_field_falls_back_to_the_bvh(jaw):
    """A 1 m box's field would take 5.5 GB: the search warns and queries the BVH instead of allocating it."""
    from warpgrasp.errors import FieldTooLargeError
    from warpgrasp.object_field import object_field

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        big = wg.load_object(trimesh.creation.box((1.0, 1.0, 1.0)), device="cpu", name="crate")
    with pytest.raises(FieldTooLargeError, match=r"'crate' is 1 x 1 x 1 m across: .* 5,470 MB \(limit 512 MB"):
        object_field(big, cache=False)
    with pytest.warns(UserWarning, match="queries the mesh's BVH instead"):
        g = wg.plan(jaw, big, 2, seed=0, options=wg.PlanOptions(outer_steps=1, inner_steps=3))
    assert len(g) == 2 and np.all(np.isfinite(g.energy))


def test_spec_dict_with_a_typo_is_refused(tmp_path):
    path = write_urdf(tmp_path / "h.urdf", ["a", "b"], [J])
    with pytest.raises(HandSpecError, match=r"unknown keys \['palm_lnk'\]"):
        load(path, spec={"palm_lnk": "a"})


def test_joint_with_equal_limits_is_locked_in_the_planner_and_the_simulator(tmp_path):
    """lower == upper: the joint becomes fixed at that value (a warning says so); MuJoCo, which refuses a zero
    range, holds it there, so the simulated link sits where the planner's kinematics put it."""
    import mujoco

    from warpgrasp.sim import SimOptions
    from warpgrasp.sim.scene import get_scene, resolve_backend

    joints = [{**J, "lower": 0.3, "upper": 0.3}, {**J, "name": "j2", "parent": "a", "child": "c"}]
    path = write_urdf(tmp_path / "h.urdf", ["a", "b", "c"], joints)
    with pytest.warns(UserWarning, match=r"joint 'j1' has lower == upper = 0.3: locked there as a fixed joint"):
        hand = wg.load_hand(path, device="cpu")
    assert hand.dof_names == ("j2",)
    pose = np.array([[0, 0, 0, 1, 0, 0, 0, 1, 0, 0.2]], dtype=np.float32)
    rot, pos = (a.numpy()[0] for a in wg.forward_kinematics(hand, pose))
    c, s = np.cos(0.3), np.sin(0.3)
    b = hand.link_names.index("b")
    np.testing.assert_allclose(rot[b], [[c, -s, 0], [s, c, 0], [0, 0, 1]], atol=1e-6)
    np.testing.assert_allclose(pos[b], [0, 0, 0.04], atol=1e-6)

    opt = SimOptions()
    scene = get_scene(hand, wg.load_object("cube", device="cpu"), opt, *resolve_backend(opt, "cpu"))
    m, d = scene.mj_model, mujoco.MjData(scene.mj_model)
    ctrl = np.zeros(m.nu)
    scene._qpos_ctrl(scene._joint_vector(np.array([0.2])), None, d.qpos, ctrl)
    mujoco.mj_kinematics(m, d)
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, i) or "" for i in range(m.nbody)]
    body_b = next(i for i, n in enumerate(names) if n.endswith("b"))
    body_c = next(i for i, n in enumerate(names) if n.endswith("c"))
    world_b = d.xmat[body_b].reshape(3, 3)
    world_c = d.xmat[body_c].reshape(3, 3)
    np.testing.assert_allclose(world_c.T @ world_b, rot[hand.link_names.index("c")].T @ rot[b], atol=1e-5)


def test_joint_with_equal_limits_that_others_mimic_is_refused(tmp_path):
    joints = [{**J, "lower": 0.3, "upper": 0.3}, {**J, "name": "j2", "parent": "a", "child": "c", "mimic": "j1"},
              {**J, "name": "j3", "parent": "a", "child": "d"}]
    path = write_urdf(tmp_path / "h.urdf", ["a", "b", "c", "d"], joints)
    with pytest.raises(HandDescriptionError, match=r"joint 'j1' has lower == upper = 0.3.*\['j2'\] mimic it"):
        load(path)


def test_mesh_scale_of_zero_is_refused(tmp_path):
    trimesh.creation.box((0.01, 0.01, 0.01)).export(tmp_path / "tip.stl")
    extra = ('<link name="m"><collision><geometry><mesh filename="tip.stl" scale="1 0 1"/></geometry></collision>'
             '</link><joint name="jm" type="fixed"><parent link="b"/><child link="m"/></joint>')
    path = write_urdf(tmp_path / "h.urdf", ["a", "b"], [J], extra)
    with pytest.raises(HandDescriptionError, match=r"link 'm'.*mesh scale \[1.0, 0.0, 1.0\] must be finite and "
                                                   r"non-zero"):
        load(path)


@pytest.mark.parametrize("spec, message", [
    ({"barrier": {"object_threshold": "abc"}}, r"barrier.object_threshold must be a number; got 'abc'"),
    ({"barrier": {"object_threshold": -0.01}}, r"barrier.object_threshold must be within \(0, 0.1\] m; got -0.01"),
    ({"barrier": 0.005}, r"barrier must be a mapping"),
    ({"surface_samples_per_link": "many"}, r"surface_samples_per_link must be a whole number; got 'many'"),
    ({"palm_offset": "x"}, r"palm_offset must be 2 numbers; got 'x'"),
    ({"approach_axis": [0, 1]}, r"approach_axis must be 3 numbers; got \[0, 1\]"),
    ({"open_pose": {"j1": "x"}}, r"open_pose\['j1'\] must be a number; got 'x'"),
    ({"open_pose": "open"}, r"open_pose must be a mapping of joint name -> value"),
    ({"contact_links": "b"}, r"contact_links must be a list of link names; got 'b'"),
])
def test_spec_values_of_the_wrong_type_name_the_key(tmp_path, spec, message):
    path = write_urdf(tmp_path / "h.urdf", ["a", "b"], [J])
    with pytest.raises(HandSpecError, match=message):
        load(path, spec=spec)


@pytest.mark.parametrize("bad, message", [
    (dict(weight_collision=-1.0), "weight_collision must be >= 0"),
    (dict(weight_point_plane=float("inf")), "weight_point_plane must be finite"),
    (dict(lr_joint=float("inf")), "lr_joint must be finite"),
    (dict(seed_retries=-1), "seed_retries must be >= 0"),
    (dict(seed_tilt_deg=float("inf")), "seed_tilt_deg must be finite"),
    (dict(seed_tilt_deg=120.0), r"seed_tilt_deg must be within \[0, 90\]"),
    (dict(fc_contacts=10**6), "fc_contacts must be at most 64"),
])
def test_plan_options_out_of_range_are_refused(bad, message):
    from warpgrasp.errors import OptionsError

    with pytest.raises(OptionsError, match=f"PlanOptions.{message}"):
        wg.PlanOptions(**bad)
    assert wg.PlanOptions(max_approach_penetration_mm=float("inf")).max_approach_penetration_mm == float("inf")


def test_point_cloud_counts_and_radii_are_checked():
    pts = np.random.default_rng(0).normal(size=(200, 3)) * 0.03
    for kw, message in ((dict(num_samples=-5), "num_samples must be a whole number >= 1, got -5"),
                        (dict(surfel_radius=float("nan")), "surfel_radius must be a finite number > 0, got nan"),
                        (dict(density=0.0), "density must be a finite number > 0, got 0.0")):
        with pytest.raises(ObjectError, match=message):
            wg.ObjectModel.from_points(pts, device="cpu", **kw)
    with pytest.raises(ObjectError, match="density must be a finite number > 0, got -1"):
        wg.load_object("cube", device="cpu", density=-1)


def test_contact_map_outside_zero_one_is_refused(jaw):
    from warpgrasp.errors import OptionsError

    cube = wg.load_object("cube", device="cpu")
    target = np.full(len(cube.surface_points.numpy()), 0.5)
    target[7] = 255.0
    with pytest.raises(OptionsError, match=r"target_map row 0 has values in \[0.5, 255\]; contact values must lie "
                                           r"within \[0, 1\]"):
        wg.fit_contact_map(jaw, cube, target, num_starts=1, steps=1)


def test_steps_flag_runs_exactly_the_steps_asked_or_refuses():
    from warpgrasp.errors import OptionsError
    from warpgrasp.options import options_for_steps

    assert options_for_steps(None) == wg.PlanOptions()
    assert [options_for_steps(n).total_steps for n in (1, 7, 10, 60)] == [1, 7, 10, 60]
    with pytest.raises(OptionsError, match=r"--steps must be at most 10 or a multiple of 10 .* got 25; e.g. 20 or 30"):
        options_for_steps(25)
    with pytest.raises(OptionsError, match="--steps must be a whole number >= 1, got 0"):
        options_for_steps(0)


def test_sim_options_refuse_infinite_times_and_fractional_counts():
    from warpgrasp.errors import OptionsError
    from warpgrasp.sim import SimOptions

    for bad, message in ((dict(settle_time=float("inf")), "settle_time must be finite"),
                         (dict(push_accel=float("inf")), "push_accel must be finite"),
                         (dict(worlds=2.5), "worlds must be a whole number, got 2.5")):
        with pytest.raises(OptionsError, match=f"SimOptions.{message}"):
            SimOptions(**bad)
    assert type(SimOptions(worlds=8.0).worlds) is int
    assert SimOptions(max_drift=float("inf")).max_drift == float("inf")  # a limit: inf turns it off


def test_torch_interop_refuses_integer_tensors_numpy_and_nan_poses(jaw):
    torch = pytest.importorskip("torch")
    import warpgrasp.torch as wt
    from warpgrasp.errors import OptionsError

    cube = wg.load_object("cube", device="cpu")
    good = torch.tensor([[0, 0, 0.1, 1, 0, 0, 0, 1, 0] + [0.0] * jaw.dof])
    with pytest.raises(OptionsError, match="pose has dtype torch.int64; it must be a floating-point tensor"):
        wt.contact_map_torch(jaw, cube, good.long())
    with pytest.raises(OptionsError, match="pose must be a torch tensor, got ndarray"):
        wt.contact_map_torch(jaw, cube, good.numpy())
    for bad in (good.clone().fill_(float("nan")), torch.zeros_like(good)):
        with pytest.raises(OptionsError, match="pose row 0 has NaN / infinite values or a degenerate rotation"):
            wt.contact_map_torch(jaw, cube, bad)
    with pytest.raises(OptionsError, match="contact_map has dtype torch.int32"):
        wt.contact_map_error_torch(torch.zeros((2, 10), dtype=torch.int32), torch.zeros((2, 10)))
    with pytest.raises(OptionsError, match="pose has no rows"):
        wt.hand_energy_torch(jaw, cube, good[:0])
    assert wt.contact_map_torch(jaw, cube, good).shape == (1, 2048)


def test_counts_and_seeds_outside_plan_are_checked(jaw):
    from warpgrasp.errors import OptionsError
    from warpgrasp.scene import make_scene, refine

    cube = wg.load_object("cube", device="cpu")
    pose = wg.plan(jaw, cube, 1, seed=0, options=wg.PlanOptions(outer_steps=1, inner_steps=2)).pose
    for bad in (float("nan"), "x", 2.7, -1):
        with pytest.raises(OptionsError, match="steps must be"):
            refine(jaw, cube, pose, steps=bad)
    target = np.full(len(cube.surface_points.numpy()), 0.5)
    for kw, message in ((dict(num_starts=1.5), "num_starts must be a whole number"),
                        (dict(num_starts=0), "num_starts must be >= 1"), (dict(seed=-1), "seed must be >= 0")):
        with pytest.raises(OptionsError, match=message):
            wg.fit_contact_map(jaw, cube, target, steps=1, **{"num_starts": 1, **kw})
    for kw, message in ((dict(seed=-1), "seed must be >= 0"), (dict(width=0), "width must be >= 8"),
                        (dict(fov_deg=180.0), r"make_scene fov_deg must be a number within \[1, 170\]"),
                        (dict(noise_mm=float("nan")), "make_scene noise_mm must be a number"),
                        (dict(objects=[3]), "objects must be names or mesh paths")):
        with pytest.raises(OptionsError, match=message):
            make_scene(**{"objects": ["cube"], **kw})


def test_cvae_sampling_refuses_empty_chunks():
    pytest.importorskip("torch")
    from warpgrasp.cvae import SHIPPED_WEIGHTS, load_model, sample_contact_maps
    from warpgrasp.cvae.model import CVAEError

    model = load_model(SHIPPED_WEIGHTS, device="cpu")
    cube = wg.load_object("cube", device="cpu")
    for kw, message in ((dict(chunk=0), r"chunk \(maps per batch\) must be >= 1"),
                        (dict(seed=1.5), "seed must be a whole number")):
        with pytest.raises(CVAEError, match=message):
            sample_contact_maps(model, cube, 2, **kw)


def test_grasps_refuse_rows_that_would_not_load_back(tmp_path):
    from warpgrasp.io import atomic_write

    pose = np.zeros((2, 10))
    for kw, message in ((dict(pregrasp=np.zeros((3, 4))), r"'pregrasp' has shape \(3, 4\); it must match"),
                        (dict(terms={"e": np.zeros(5)}), r"term 'e' has shape \(5,\); it needs one entry per grasp")):
        with pytest.raises(GraspFileError, match=message):
            wg.Grasps("x", ("a",), pose, **kw)
    with pytest.raises(GraspFileError, match=r"grasp poses have shape \(2, 2, 10\)"):
        wg.Grasps("x", ("a",), np.zeros((2, 2, 10)))
    wg.Grasps("x", ("a",), pose).save(tmp_path / "g.npz")
    with pytest.raises(GraspFileError, match="hand must be a HandModel"):
        wg.Grasps.load(tmp_path / "g.npz", hand="barrett")
    with pytest.raises(IsADirectoryError, match="is a folder; give the path of a file"):
        atomic_write(tmp_path, lambda tmp: None)


def test_loaders_and_planner_name_wrong_argument_types(jaw, tmp_path):
    from warpgrasp.errors import OptionsError

    cube = wg.load_object("cube", device="cpu")
    with pytest.raises(OptionsError, match=r"hand must be a HandModel \(wg.load_hand\('parallel_jaw'\)"):
        wg.plan("parallel_jaw", cube, 2)
    with pytest.raises(OptionsError, match="hand must be a HandModel"):
        wg.plan(cube, jaw, 2)
    with pytest.raises(HandSpecError, match="hand spec file not found"):
        wg.load_hand("parallel_jaw", spec=str(tmp_path / "nope.yaml"), device="cpu")
    with pytest.raises(ObjectError, match="scale must be a finite number > 0"):
        wg.load_object("cube", scale=[1, 2, 3], device="cpu")
    with pytest.raises(ObjectError, match="load_object takes a mesh file path.*got PointCloud"):
        wg.load_object(trimesh.PointCloud(np.random.default_rng(0).normal(size=(50, 3))), device="cpu")
    with pytest.raises(ObjectError, match="num_samples must be at most 16,384"):
        wg.load_object("cube", num_samples=10**7, device="cpu")
    pts = np.random.default_rng(0).normal(size=(200, 3)) * 0.03
    with pytest.raises(ObjectError, match="viewpoint must be 3 finite numbers"):
        wg.ObjectModel.from_points(pts, viewpoint=(0, 0), device="cpu")
    with pytest.raises(OptionsError, match="sharpness must be a finite number > 0"):
        wg.contact_map(jaw, cube, np.array([[0, 0, 0.1, 1, 0, 0, 0, 1, 0, 0.0]]), sharpness=float("nan"))
    g = wg.plan(jaw, cube, 1, seed=0, options=wg.PlanOptions(outer_steps=1, inner_steps=2))
    np.testing.assert_allclose(wg.contact_map(jaw, cube, g), wg.contact_map(jaw, cube, g.pose))


def test_grasps_of_other_joints_are_refused_alike(jaw):
    """validate, relax and contact_map share one rule: a Grasps must name the hand's joints (its label may differ)."""
    cube = wg.load_object("cube", device="cpu")
    g = wg.plan(jaw, cube, 1, seed=0, options=wg.PlanOptions(outer_steps=1, inner_steps=2))
    other = wg.Grasps("other", tuple(f"x{i}" for i in range(jaw.dof)), g.pose)
    for call in (lambda: wg.validate(jaw, cube, other), lambda: wg.relax(jaw, cube, other),
                 lambda: wg.contact_map(jaw, cube, other)):
        with pytest.raises(GraspFileError, match="the grasps are for hand 'other' \\(joints differ"):
            call()
    renamed = wg.Grasps("renamed", tuple(jaw.dof_names), g.pose)
    assert wg.contact_map(jaw, cube, renamed).shape == (1, 2048)
