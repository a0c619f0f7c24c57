"""Forward kinematics against yourdfpy and mujoco, tape gradients against finite differences."""

import warnings

import numpy as np
import pytest
import warp as wp

import warpgrasp as wg
from warpgrasp.hand_geometry import shape_sdf_numpy
from warpgrasp.kinematics import to_pose_array
from warpgrasp.rotations import r6_to_matrix

from conftest import DEVICES, panda_urdf, random_poses, shadow_mjcf

SHIPPED = wg.list_hands()


def _fk(hand, pose):
    rot, pos = wg.forward_kinematics(hand, to_pose_array(hand, pose))
    return rot.numpy(), pos.numpy()


def _compare_with_yourdfpy(hand, urdf_path, rng, count=4):
    import yourdfpy

    robot = yourdfpy.URDF.load(urdf_path, build_scene_graph=True, load_meshes=False)
    pose = random_poses(hand, count, rng)
    rot, pos = _fk(hand, pose)
    R0, t0 = r6_to_matrix(pose[:, 3:9]), pose[:, :3]
    worst = 0.0
    for b in range(count):
        robot.update_cfg(dict(zip(hand.dof_names, pose[b, 9:])))
        for li, name in enumerate(hand.link_names):
            T = robot.get_transform(name, robot.base_link)
            worst = max(worst, np.abs(R0[b] @ T[:3, :3] - rot[b, li]).max(),
                        np.abs(R0[b] @ T[:3, 3] + t0[b] - pos[b, li]).max())
    return worst


@pytest.mark.parametrize("name", SHIPPED)
def test_fk_matches_yourdfpy_for_shipped_hands(name, rng):
    hand = wg.load_hand(name, device="cpu")
    assert _compare_with_yourdfpy(hand, hand.description_path, rng) < 1e-5


def test_fk_matches_yourdfpy_for_third_party_urdf(rng):
    path = panda_urdf()
    if path is None:
        pytest.skip("pybullet_data not installed")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        hand = wg.load_hand(path, device="cpu")
    assert hand.dof == 8
    assert _compare_with_yourdfpy(hand, path, rng) < 1e-5


def test_fk_matches_mujoco_for_third_party_mjcf(rng):
    import mujoco

    path = shadow_mjcf()
    if path is None:
        pytest.skip("gymnasium-robotics not installed")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        hand = wg.load_hand(path, device="cpu")
    m = mujoco.MjModel.from_xml_path(path)
    d = mujoco.MjData(m)
    assert hand.dof == m.njnt - sum(1 for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE)
    for _ in range(3):
        q = rng.uniform(hand.dof_lower, hand.dof_upper)
        for name, v in zip(hand.dof_names, q):
            d.qpos[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)]] = v
        mujoco.mj_kinematics(m, d)
        pose = np.concatenate([np.zeros(3), [1, 0, 0, 0, 1, 0], q])[None]
        rot, pos = _fk(hand, pose)
        for b in range(1, m.nbody):
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)
            li = hand.link_names.index(name)
            np.testing.assert_allclose(pos[0, li], d.xpos[b], atol=1e-5)
            np.testing.assert_allclose(rot[0, li], d.xmat[b].reshape(3, 3), atol=1e-5)


def test_mimic_joints_follow_their_leader(tmp_path):
    from conftest import write_urdf

    path = write_urdf(tmp_path / "m.urdf", ["a", "b", "c"], [
        {"name": "j1", "type": "prismatic", "parent": "a", "child": "b", "axis": "0 1 0", "lower": 0, "upper": 0.04},
        {"name": "j2", "type": "prismatic", "parent": "a", "child": "c", "axis": "0 -1 0", "lower": 0, "upper": 0.04,
         "mimic": "j1"},
    ])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        hand = wg.load_hand(path, device="cpu")
    assert hand.dof_names == ("j1",)
    _, pos = _fk(hand, np.array([[0, 0, 0, 1, 0, 0, 0, 1, 0, 0.03]]))
    np.testing.assert_allclose(pos[0, hand.link_names.index("b")], [0, 0.03, 0.04], atol=1e-6)
    np.testing.assert_allclose(pos[0, hand.link_names.index("c")], [0, -0.03, 0.04], atol=1e-6)


@pytest.mark.parametrize("device", DEVICES)
def test_tape_gradient_matches_finite_differences(device, rng):
    name = "allegro" if "allegro" in SHIPPED else None
    path = name or panda_urdf()
    if path is None:
        pytest.skip("no multi-joint hand available")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        hand = wg.load_hand(path, device=device)
    P = hand.surface_count
    weights = rng.normal(size=(P, 3)).astype(np.float32)
    w = wp.array(weights, dtype=wp.vec3, device=device)

    @wp.kernel
    def score_kernel(points: wp.array2d(dtype=wp.vec3), normals: wp.array2d(dtype=wp.vec3),
                     w: wp.array(dtype=wp.vec3), out: wp.array(dtype=float)):
        b, i = wp.tid()
        x = points[b, i]
        wp.atomic_add(out, b, wp.dot(w[i], x) + wp.dot(x, x) + 0.1 * wp.dot(w[i], normals[b, i]))

    def score(pose_np, grad=False):
        pose = wp.array(pose_np.astype(np.float32), dtype=float, device=device, requires_grad=grad)
        out = wp.zeros(len(pose_np), dtype=float, device=device, requires_grad=grad)
        tape = wp.Tape()
        with tape:
            rot, pos = wg.forward_kinematics(hand, pose)
            pts, nrm = wg.transform_samples(hand, rot, pos)
            wp.launch(score_kernel, dim=(len(pose_np), P), inputs=[pts, nrm, w], outputs=[out], device=device)
        if grad:
            tape.backward(grads={out: wp.ones(len(pose_np), dtype=float, device=device)})
            return out.numpy(), pose.grad.numpy()
        return out.numpy()

    pose = random_poses(hand, 2, rng)
    _, g = score(pose, grad=True)
    eps = 1e-3
    fd = np.zeros_like(pose)
    for k in range(pose.shape[1]):
        dp = np.zeros_like(pose)
        dp[:, k] = eps
        fd[:, k] = (score(pose + dp) - score(pose - dp)) / (2 * eps)
    scale = np.abs(fd).max()
    np.testing.assert_allclose(g, fd, atol=2e-3 * scale + 1e-3, rtol=2e-2)


def test_large_batch_matches_reference(rng):
    from warpgrasp.hand_geometry import link_fk_numpy

    name = "parallel_jaw" if "parallel_jaw" in SHIPPED else panda_urdf()
    if name is None:
        pytest.skip("no hand available")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        hand = wg.load_hand(name, device="cpu")
    pose = random_poses(hand, 100_000, rng)
    rot, pos = _fk(hand, pose)
    assert rot.shape == (100_000, hand.link_count, 3, 3)
    for b in rng.choice(100_000, size=5, replace=False):
        R, t = link_fk_numpy(hand.description, hand.dof_names, pose[b, 9:], r6_to_matrix(pose[b, 3:9]), pose[b, :3])
        np.testing.assert_allclose(pos[b], t, atol=1e-5)
        np.testing.assert_allclose(rot[b], R, atol=1e-5)


@pytest.mark.parametrize("name", SHIPPED or [None])
def test_surface_normals_point_outward(name):
    if name is None:
        pytest.skip("no shipped hands")
    hand = wg.load_hand(name, device="cpu")
    desc = hand.description
    link, pts, nrm = hand.numpy_samples("surface")
    np.testing.assert_allclose(np.linalg.norm(nrm, axis=1), 1.0, atol=1e-5)
    for li in np.unique(link):
        shapes = [s for s in desc.shapes if s.link == li and s.kind != "mesh"]
        if not shapes:
            continue
        sel = link == li
        def sdf(p):
            return np.min([shape_sdf_numpy(s, p) for s in shapes], axis=0)
        outside = sdf(pts[sel] + 4e-4 * nrm[sel])
        inside = sdf(pts[sel] - 4e-4 * nrm[sel])
        assert np.mean(outside > 0) > 0.95 and np.mean(inside < 0) > 0.95, desc.link_names[li]
