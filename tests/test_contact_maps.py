"""GenDexGrasp contact maps (kernels/contact_map.py), fitting (warpgrasp.gendex) and torch interop (warpgrasp.torch)."""

import os
import subprocess
import sys

import numpy as np
import pytest
import warp as wp

import warpgrasp as wg
from warpgrasp.contact_maps import contact_map, contact_map_device, contact_map_reference
from warpgrasp.errors import OptionsError
from warpgrasp.gendex import FitOptions, fit_contact_map, random_starts
from warpgrasp.gendex.fit import map_directions
from warpgrasp.hand_geometry import link_fk_numpy
from warpgrasp.rotations import axis_angle_to_matrix, matrix_to_r6, r6_to_matrix
from warpgrasp.seeds import palm_in_root

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module")
def box():
    return wg.load_object("box", device="cpu")


def jaw_grasp(offset=(0.0, 0.0, 0.0), q=0.031):
    """Hand-made parallel-jaw grasp of the shipped box (60 x 60 x 120 mm): approach +z from below, fingers 1 mm
    outside the y faces."""
    return np.concatenate([np.array([0.0, 0.0, -0.13]) + offset, matrix_to_r6(np.eye(3)[None])[0], [q]])[None]


def hand_points64(hand, pose):
    """Float64 world surface samples [B, P, 3] (numpy FK), the reference the float32 kernels are checked against."""
    link, local, _ = hand.numpy_samples("surface")
    out = []
    for p in np.atleast_2d(pose):
        R, t = link_fk_numpy(hand.description, hand.dof_names, p[9:], r6_to_matrix(p[None, 3:9])[0], p[:3])
        out.append(t[link] + np.einsum("pij,pj->pi", R[link], local.astype(np.float64)))
    return np.stack(out)


def near_poses(rng, count=3):
    pose = np.repeat(jaw_grasp(), count, axis=0)
    pose[:, :3] += rng.normal(size=(count, 3)) * 0.01
    axis = rng.normal(size=(count, 3))
    pose[:, 3:9] = matrix_to_r6(axis_angle_to_matrix(axis / np.linalg.norm(axis, axis=1, keepdims=True),
                                                     np.deg2rad(10) * np.ones(count)) @ np.eye(3))
    pose[:, 9] = rng.uniform(0.025, 0.04, size=count)
    return pose


def test_contact_map_matches_numpy_reference(jaw, box, rng):
    pose = near_poses(rng, 3)
    pts, nrm = box.numpy_surface()
    got = contact_map(jaw, box, pose)
    ref = contact_map_reference(hand_points64(jaw, pose), pts, nrm)
    assert got.shape == (3, box.surface_count)
    assert np.all((got > 0) & (got <= 1))
    assert np.max(np.abs(got - ref)) < 1e-4
    assert got.max() > 0.5  # near-contact poses: the map is not trivially zero
    # custom points / normals, and the numpy-array-free path agrees
    sub = contact_map(jaw, box, pose, pts[:100], nrm[:100])
    np.testing.assert_allclose(sub, got[:, :100], atol=1e-6)
    with pytest.raises(OptionsError):
        contact_map(jaw, box, pose, pts[:100])


def _warp_grad(hand, pose, pts, nrm, W):
    pw = wp.array(pose.astype(np.float32), dtype=float, device="cpu", requires_grad=True)
    p_wp = wp.array(pts.astype(np.float32), dtype=wp.vec3, device="cpu")
    n_wp = wp.array(nrm.astype(np.float32), dtype=wp.vec3, device="cpu")
    tape = wp.Tape()
    with tape:
        out = contact_map_device(hand, pw, p_wp, n_wp)
    tape.backward(grads={out: wp.array(W.astype(np.float32), dtype=float, device="cpu")})
    return pw.grad.numpy().astype(np.float64)


def test_gradient_matches_finite_differences(jaw, box, rng):
    """d(sum W * C)/d pose (wrist translation, r6, joint) from the Warp tape through FK vs central differences of
    the float64 numpy reference (step 1e-6: the map is steep near contact, 1e-3 steps are too coarse)."""
    pose = near_poses(rng, 2)
    pts, nrm = box.numpy_surface()
    pts, nrm = pts[:512], nrm[:512]
    W = rng.normal(size=(2, 512))
    g = _warp_grad(jaw, pose, pts, nrm, W)

    for b in range(2):
        fd = np.zeros(pose.shape[1])
        for k in range(pose.shape[1]):
            e = 1e-6
            pp, pm = pose[b:b + 1].copy(), pose[b:b + 1].copy()
            pp[0, k] += e
            pm[0, k] -= e
            Wb = W[b:b + 1]
            fd[k] = (np.sum(contact_map_reference(hand_points64(jaw, pp), pts, nrm) * Wb)
                     - np.sum(contact_map_reference(hand_points64(jaw, pm), pts, nrm) * Wb)) / (2 * e)
        assert np.linalg.norm(g[b] - fd) < 0.03 * np.linalg.norm(fd), (b, g[b], fd)


def test_zero_distance_is_finite(jaw, box):
    """Object points placed exactly on hand samples (d = 0): C ~ 1 there and the gradient stays finite."""
    pose = jaw_grasp()
    hp = hand_points64(jaw, pose)[0]
    pts = hp[:20]
    nrm = np.tile([0.0, 0.0, 1.0], (20, 1))
    c = contact_map(jaw, box, pose, pts, nrm)
    assert np.all(c > 0.99)
    g = _warp_grad(jaw, pose, pts, nrm, np.ones((1, 20)))
    assert np.all(np.isfinite(g))


def test_fit_recovers_a_known_contact_map(jaw, box):
    """Fit the jaw to the map of a hand-made grasp from 16 random starts (300 steps, first 512 FPS samples):
    the best fit's map is within 0.03 mean absolute error (starts: >= 0.10) and its pose is near the grasp."""
    pts, nrm = box.numpy_surface()
    pts, nrm = pts[:512], nrm[:512]
    target = contact_map(jaw, box, jaw_grasp(), pts, nrm)[0]
    starts = random_starts(jaw, box, 16, np.random.default_rng(0), FitOptions(), pts)
    start_mae = np.abs(contact_map(jaw, box, starts, pts, nrm) - target).mean(axis=1)
    g = fit_contact_map(jaw, box, target, num_starts=16, steps=300, seed=0, points=pts, normals=nrm)
    assert len(g) == 1 and g.pose.shape == (1, jaw.pose_size)
    for key in ("contact_error", "penetration", "joint_limit", "contact_mae"):
        assert key in g.terms and np.isfinite(g.terms[key][0])
    fitted = np.abs(contact_map(jaw, box, g.pose, pts, nrm)[0] - target).mean()
    assert fitted == pytest.approx(g.terms["contact_mae"][0], abs=1e-4)
    assert fitted < 0.03 and fitted < start_mae.min()
    assert g.penetration_mm.shape == (1,) and g.contact_count.shape == (1,) and g.valid.dtype == bool
    assert g.metadata["target_index"] == [0]


def test_start_joints_cover_the_scaled_range(box):
    """joint_init_scale S draws start joints uniformly in [lower, lower + S x range]: the default (1.0) spans the
    whole range, GenDexGrasp's 0.5 only its lower half."""
    hand = wg.load_hand("allegro")
    lo, hi = hand.dof_lower, hand.dof_upper
    for scale in (0.5, 1.0):
        q = random_starts(hand, box, 4000, np.random.default_rng(1), FitOptions(joint_init_scale=scale))[:, 9:]
        frac = (q - lo) / (hi - lo)  # position within each joint's range, 0 = lower
        assert frac.min() >= 0.0 and frac.max() <= scale + 1e-9
        np.testing.assert_allclose(frac.mean(axis=0), scale / 2, atol=0.02)  # uniform over [0, S]
    assert FitOptions().joint_init_scale == 1.0


def test_finger_barrier_pulls_crossed_starts_apart(box):
    """Starts over the whole joint range cross fingers; 100 fit steps with the default barrier (weight 10) leave them
    apart, the same steps without it (GenDexGrasp's code) leave them crossed."""
    hand = wg.load_hand("allegro")
    starts = random_starts(hand, box, 64, np.random.default_rng(0), FitOptions())
    no_map = np.zeros(box.numpy_surface()[0].shape[0])

    def self_collision(weight, steps):
        opt = FitOptions(weight_self_collision=weight, squeeze_refine_steps=0)
        return fit_contact_map(hand, box, no_map, num_starts=64, steps=steps, start_poses=starts, return_all=True,
                               options=opt).terms["self_collision"]

    crossed = self_collision(10.0, 0) > 0
    assert crossed.sum() >= 8
    off, on = self_collision(0.0, 100)[crossed], self_collision(FitOptions().weight_self_collision, 100)[crossed]
    assert off.mean() > 1e-3 and on.mean() < 0.01 * off.mean()


def test_generate_passes_the_joint_init_scale(jaw, box, tmp_path):
    from warpgrasp.cli import main

    np.save(tmp_path / "map.npy", contact_map(jaw, box, jaw_grasp()))
    out = tmp_path / "g.npz"
    assert main(["generate", "--hand", "parallel_jaw", "--object", "box", "--contact-map", str(tmp_path / "map.npy"),
                 "--starts", "2", "--steps", "1", "--joint-init-scale", "0.25", "--out", str(out)]) == 0
    assert wg.Grasps.load(str(out), hand=jaw).metadata["options"]["joint_init_scale"] == 0.25


def palm_positions(hand, poses):
    """World palm origins [B, 3] of root poses [B, 9 + dof] at the open joints."""
    _, t_pr = palm_in_root(hand, hand.open_q)
    return poses[:, :3] + np.einsum("bij,j->bi", r6_to_matrix(poses[:, 3:9]), t_pr)


def test_map_starts_face_the_map(jaw, box):
    """start_direction "map": the starts of a map lit on the +x face start on that side (palm facing -x), those
    of a map lit on -x on the other; random starts spread over both; a map-guided start without maps is refused."""
    pts, _ = box.numpy_surface()
    c = 0.5 * (box.bbox_min + box.bbox_max)
    maps = np.stack([(pts[:, 0] > c[0] + 0.8 * (box.bbox_max[0] - c[0])).astype(float),
                     (pts[:, 0] < c[0] - 0.8 * (c[0] - box.bbox_min[0])).astype(float)])
    opt = FitOptions(start_direction="map")
    u = map_directions(pts, c, maps, 64, np.random.default_rng(0), opt)
    assert np.allclose(np.linalg.norm(u, axis=1), 1.0)
    assert np.mean(u[:32, 0] > 0) > 0.95 and np.mean(u[32:, 0] < 0) > 0.95
    starts = random_starts(jaw, box, 64, np.random.default_rng(0), opt, pts, maps)
    palm = palm_positions(jaw, starts)
    assert np.mean(palm[:32, 0] > c[0]) > 0.9 and np.mean(palm[32:, 0] < c[0]) > 0.9
    plain = random_starts(jaw, box, 64, np.random.default_rng(0), FitOptions(), pts)
    assert 0.2 < np.mean(palm_positions(jaw, plain)[:, 0] > c[0]) < 0.8
    with pytest.raises(OptionsError):
        random_starts(jaw, box, 4, np.random.default_rng(0), opt, pts)
    with pytest.raises(OptionsError):
        FitOptions(start_direction="up")


def test_fit_batches_maps_and_checks_input(jaw, box):
    pts, nrm = box.numpy_surface()
    maps = contact_map(jaw, box, np.concatenate([jaw_grasp(), jaw_grasp((0.0, 0.0, -0.02))]), pts[:64], nrm[:64])
    g = fit_contact_map(jaw, box, maps, num_starts=3, steps=3, points=pts[:64], normals=nrm[:64], return_all=True)
    assert len(g) == 6 and g.metadata["target_index"] == [0, 0, 0, 1, 1, 1]
    with pytest.raises(OptionsError):
        fit_contact_map(jaw, box, np.zeros(10), num_starts=2, steps=1)
    with pytest.raises(OptionsError):
        FitOptions(contact_loss="l3")
    with pytest.raises(OptionsError):
        FitOptions(steps=0)


def test_import_warpgrasp_does_not_import_torch():
    code = ("import sys; sys.path.insert(0, %r); import warpgrasp, warpgrasp.gendex, warpgrasp.contact_maps, "
            "warpgrasp.torch; assert 'torch' not in sys.modules, 'torch imported'" % ROOT)
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, timeout=60)


def test_torch_contact_map_gradcheck(jaw, box):
    """torch.autograd.gradcheck on float64 inputs. The Warp kernels run in float32 (the input is cast, the
    gradient cast back), so the check uses eps = 1e-4 and loose tolerances (atol 5e-3, rtol 5e-2) instead of
    gradcheck's float64 defaults."""
    torch = pytest.importorskip("torch")
    from warpgrasp.torch import ContactMap

    pts, nrm = box.numpy_surface()
    module = ContactMap(jaw, box, pts[:48], nrm[:48])
    pose = jaw_grasp().repeat(2, axis=0)
    pose[1, :3] += 0.005  # (at +4 mm one point sits within 1e-4 of an arg-min tie, a kink of the min)
    x = torch.tensor(pose, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(module, (x,), eps=1e-4, atol=5e-3, rtol=5e-2)


def test_torch_training_loop_lowers_the_loss(jaw, box):
    torch = pytest.importorskip("torch")
    from warpgrasp.torch import ContactMap, HandEnergy

    pts, nrm = box.numpy_surface()
    module = ContactMap(jaw, box, pts[:256], nrm[:256])
    target = torch.tensor(contact_map(jaw, box, jaw_grasp(), pts[:256], nrm[:256]), dtype=torch.float32)
    pose = torch.tensor(jaw_grasp((0.01, -0.005, -0.01), 0.035), dtype=torch.float32, requires_grad=True)
    opt = torch.optim.Adam([pose], lr=2e-3)
    losses = []
    for _ in range(3):
        opt.zero_grad()
        loss = ((module(pose) - target) ** 2).sum()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < losses[0]
    # .sum() hands backward a stride-0 expanded gradient; it must be accepted
    p2 = torch.tensor(jaw_grasp(), dtype=torch.float32, requires_grad=True)
    module(p2).sum().backward()
    assert torch.all(torch.isfinite(p2.grad)) and float(p2.grad.abs().sum()) > 0
    # DiPGrasp energy through the planner's wiring
    energy = HandEnergy(jaw, box)
    p3 = torch.tensor(np.concatenate([jaw_grasp(), jaw_grasp((0.0, 0.0, 0.01))]), dtype=torch.float32,
                      requires_grad=True)
    e = energy(p3)
    assert e.shape == (2,) and torch.all(torch.isfinite(e))
    e.sum().backward()
    assert torch.all(torch.isfinite(p3.grad)) and float(p3.grad.abs().sum()) > 0
    ref, _ = wg.evaluate_energy(jaw, box, p3.detach().numpy().astype(np.float64))
    np.testing.assert_allclose(e.detach().numpy(), ref, rtol=1e-3, atol=1e-5)


def test_generate_cli_with_contact_map_file(jaw, box, tmp_path):
    from warpgrasp.cli import main

    pts, nrm = box.numpy_surface()
    np.save(tmp_path / "map.npy", contact_map(jaw, box, jaw_grasp()))
    out = tmp_path / "g.npz"
    assert main(["generate", "--hand", "parallel_jaw", "--object", "box", "--contact-map", str(tmp_path / "map.npy"),
                 "--starts", "2", "--steps", "3", "--out", str(out), "--json"]) == 0
    g = wg.Grasps.load(str(out), hand=jaw)
    assert len(g) == 1
    np.save(tmp_path / "bad.npy", np.zeros((2, 7)))
    assert main(["generate", "--hand", "parallel_jaw", "--object", "box", "--contact-map", str(tmp_path / "bad.npy"),
                 "--out", str(out)]) == 2
    assert main(["generate", "--hand", "parallel_jaw", "--object", "box", "--model", str(tmp_path / "none.pt"),
                 "--out", str(out)]) == 2
