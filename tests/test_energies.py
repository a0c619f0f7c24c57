"""Energy kernels (kernels/energies.py, barriers.py, matching.py) against the numpy references in
warpgrasp/energy_reference.py: values on small random batches, and pose gradients through FK (wp.Tape) against
float64 central differences of the numpy pipeline with the matching constants held fixed."""

import os
import sys
import warnings

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import warp as wp  # noqa: E402

wp.config.quiet = True

import warpgrasp  # noqa: E402
from warpgrasp import energy_reference as ref  # noqa: E402
from warpgrasp.kernels import barriers as kb  # noqa: E402
from warpgrasp.kernels import contact_map as ck  # noqa: E402
from warpgrasp.kernels import energies as ke  # noqa: E402
from warpgrasp.kernels import geometry as kg  # noqa: E402
from warpgrasp.kernels import matching as km  # noqa: E402
from warpgrasp.kernels.hand_shapes import (HandShapes, grid_proves_outside, hand_box_kernel, mesh_closest_point,  # noqa: E402
                                          hand_shape_distance, link_spheres)
from warpgrasp.kinematics import forward_kinematics, transform_samples  # noqa: E402
from warpgrasp.rotations import matrix_to_r6, random_rotations  # noqa: E402
from conftest import panda_urdf  # noqa: E402

DEV = "cpu"
HAND_URDF = os.path.join(os.path.dirname(__file__), "data", "energy_hand", "hand.urdf")
PANDA_URDF = panda_urdf() or ""  # pybullet_data's, wherever it is installed
HAND_SPEC = dict(
    palm_link="palm", approach_axis=[0, 0, 1], palm_offset=[0.01, 0.05],
    contact_links=["palm", "finger_a", "finger_b", "finger_b_tip"],
    open_pose=dict(a_joint=0.0, b_joint=0.0, tip_joint=0.0, slide_joint=0.0),
    closed_pose=dict(a_joint=-0.4, b_joint=0.4, tip_joint=0.0, slide_joint=0.01),
    surface_samples_per_link=16, collision_samples_per_link=24,
)
B = 3
FD_EPS = 1e-6


@pytest.fixture(scope="module")
def hand():
    return warpgrasp.load_hand(HAND_URDF, spec=HAND_SPEC, device=DEV)


@pytest.fixture(scope="module")
def obj():
    return warpgrasp.load_object("box", device=DEV)


def random_poses(hand, rng, count=B, radius=(0.045, 0.06)):
    """Wrists on a shell around the object centre, random rotations, joints inside their limits."""
    d = rng.normal(size=(count, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    t = d * rng.uniform(*radius, size=(count, 1))
    r6 = matrix_to_r6(random_rotations(count, rng))
    lo = np.where(np.isfinite(hand.dof_lower), hand.dof_lower, -np.pi)
    hi = np.where(np.isfinite(hand.dof_upper), hand.dof_upper, np.pi)
    q = lo + (hi - lo) * rng.uniform(0.1, 0.9, size=(count, hand.dof))
    return np.concatenate([t, r6, q], axis=1).astype(np.float32).astype(np.float64)


def warp_pose(pose, grad=True):
    return wp.array(pose.astype(np.float32), dtype=float, device=DEV, requires_grad=grad)


def zeros(n, dtype=float, grad=True):
    return wp.zeros(n, dtype=dtype, device=DEV, requires_grad=grad)


def object_barrier(lr, lp, points, shapes, d_hat, w, e, boxes=True):
    """Launch the object -> hand barrier as the search does: hand boxes (grown by d_hat) first, off the tape; with
    boxes=False every point passes the box cull."""
    n = lr.shape[0]
    lo = wp.full(n, wp.vec3(-1.0e30), dtype=wp.vec3, device=DEV)
    hi = wp.full(n, wp.vec3(1.0e30), dtype=wp.vec3, device=DEV)
    if boxes:
        wp.launch(hand_box_kernel, dim=n, device=DEV, inputs=[lr, lp, shapes, d_hat], outputs=[lo, hi],
                  record_tape=False)
    wp.launch(ke.object_hand_barrier_kernel, dim=(n, points.shape[0]), device=DEV,
              inputs=[lr, lp, link_spheres(lr, lp, shapes), points, shapes, lo, hi, d_hat, w], outputs=[e])


def run_with_grad(hand, pose_np, energy_fn):
    """energy_fn(pose, link_rot, link_pos) launches energy kernels on the tape and returns energy [B].
    Returns (energy [B], d sum(energy) / d pose [B, D])."""
    pose = warp_pose(pose_np)
    tape = wp.Tape()
    with tape:
        link_rot, link_pos = forward_kinematics(hand, pose)
        energy = energy_fn(pose, link_rot, link_pos)
    tape.backward(grads={energy: wp.ones(energy.shape[0], dtype=float, device=DEV)})
    return energy.numpy().astype(np.float64), pose.grad.numpy().astype(np.float64)


def fd_grad(f, pose, eps=FD_EPS):
    """Central differences of f(pose [B, D]) -> [B] for each pose column (grasps are independent)."""
    g = np.zeros_like(pose)
    for j in range(pose.shape[1]):
        dp = np.zeros_like(pose)
        dp[:, j] = eps
        g[:, j] = (f(pose + dp) - f(pose - dp)) / (2 * eps)
    return g


def assert_grad_close(g_warp, g_fd, rtol=1e-3, what=""):
    assert np.all(np.isfinite(g_warp)), what
    for b in range(g_fd.shape[0]):
        scale = np.linalg.norm(g_fd[b])
        err = np.linalg.norm(g_warp[b] - g_fd[b])
        assert err <= rtol * scale + 1e-9, f"{what} grasp {b}: |g - g_fd| = {err:.3g}, |g_fd| = {scale:.3g}\n" \
                                           f"warp {g_warp[b]}\nfd   {g_fd[b]}"
    # at least one grasp must have a meaningful gradient, or the test proves nothing
    assert np.max(np.linalg.norm(g_fd, axis=1)) > 0.0, what


def ref_samples(hand, pose, which="surface"):
    R, t = ref.link_frames(hand, pose)
    return ref.world_samples(hand, R, t, which)


def match(obj, points, max_dist=1.0):
    """match_points_kernel off the tape: (closest, normal, dist) Warp arrays [B, P]."""
    shape = points.shape
    closest = wp.zeros(shape, dtype=wp.vec3, device=DEV)
    normal = wp.zeros(shape, dtype=wp.vec3, device=DEV)
    dist = wp.zeros(shape, dtype=float, device=DEV)
    wp.launch(km.match_points_kernel, dim=shape, device=DEV, record_tape=False,
              inputs=[obj.mesh.id, obj.sign_method, max_dist, points], outputs=[closest, normal, dist])
    return closest, normal, dist


SHAPE_FIELDS = ("shape_link", "shape_type", "shape_rot", "shape_pos", "shape_size", "shape_mesh", "shape_bound_radius",
                "link_shape_start", "link_bound_centre", "link_bound_radius")


def shapes_with(hand, mask=None, **arrays):
    """hand.shapes with some arrays (and the self-collision pair mask) replaced."""
    from warpgrasp.hand_model import hand_shapes

    fields = {name: arrays.get(name, getattr(hand, name)) for name in SHAPE_FIELDS}
    return hand_shapes(fields, hand.shapes.link_pair_mask if mask is None else mask)


# ------------------------------------------------------------------------------------------------ barrier


def test_barrier_values_and_gradient():
    d_hat = 0.005
    d = np.unique(np.concatenate([np.linspace(-0.02, 0.012, 161), [0.0, 0.1 * d_hat, d_hat, -1.0]]).astype(np.float32))
    da = wp.array(d, dtype=float, device=DEV, requires_grad=True)
    out = zeros(len(d))
    tape = wp.Tape()
    with tape:
        wp.launch(kb.barrier_kernel, dim=len(d), inputs=[da, d_hat], outputs=[out], device=DEV)
    tape.backward(grads={out: wp.ones(len(d), dtype=float, device=DEV)})
    v, g = out.numpy(), da.grad.numpy()
    assert np.all(np.isfinite(v)) and np.all(np.isfinite(g))
    np.testing.assert_allclose(v, ref.barrier(d.astype(np.float64), d_hat), rtol=1e-4, atol=1e-12)
    np.testing.assert_allclose(g, ref.barrier_grad(d.astype(np.float64), d_hat), rtol=1e-4, atol=1e-9)
    active = d < d_hat
    assert np.all(v[~active] == 0.0) and np.all(g[~active] == 0.0)  # zero at and beyond d_hat
    pen = d <= 0.0
    assert np.all(v[pen] > 0.0) and np.all(g[pen] < 0.0)  # penetrating: positive, moving outward lowers it
    assert np.all(g[active] < 0.0)
    # keeps growing as d decreases: strictly decreasing in d over the active range
    order = np.argsort(d[active])
    assert np.all(np.diff(v[active][order]) < 0.0)


def test_barrier_reference_is_c2_at_knee():
    d_hat = 0.01
    d0 = 0.1 * d_hat
    _, b0, b1, b2 = ref._knee(d_hat)
    # The Taylor polynomial of the knee, evaluated just inside the log branch, matches it to O(h^3): a jump in
    # value, slope or curvature would leave an O(1), O(h) or O(h^2) gap (h / d0 = 1e-2).
    for h in (1e-2 * d0, 2e-2 * d0):
        quad = b0 + b1 * h + 0.5 * b2 * h * h
        assert abs(quad - ref.barrier(d0 + h, d_hat)) < 1e-5 * abs(quad)
        assert abs(b1 + b2 * h - ref.barrier_grad(d0 + h, d_hat)) < 1e-3 * abs(b1)
    assert b1 < 0.0 and b2 > 0.0  # keeps growing below d0
    # barrier_grad is the derivative of barrier on both branches
    h = 1e-8
    for x in (-0.5 * d_hat, 0.05 * d_hat, 0.4 * d_hat, 0.9 * d_hat):
        fd = (ref.barrier(x + h, d_hat) - ref.barrier(x - h, d_hat)) / (2 * h)
        assert abs(fd - ref.barrier_grad(x, d_hat)) < 1e-5 * abs(fd)
    assert ref.barrier(d_hat, d_hat) == 0.0 and abs(ref.barrier_grad(d_hat - 1e-9, d_hat)) < 1e-6


# ------------------------------------------------------------------------------------------------ matching


def test_match_points_against_trimesh(hand, obj):
    rng = np.random.default_rng(0)
    pose = random_poses(hand, rng)
    pts, _ = transform_samples(hand, *forward_kinematics(hand, warp_pose(pose, False)))
    closest, normal, dist = match(obj, pts)
    x = pts.numpy().astype(np.float64)
    c_ref, n_ref, d_ref = ref.match_points(obj.vertices, obj.faces, x)
    np.testing.assert_allclose(dist.numpy(), d_ref, atol=2e-6)
    np.testing.assert_allclose(closest.numpy(), c_ref, atol=2e-6)
    far = np.abs(d_ref) > 1e-4  # normals of points on the surface are ill-defined
    np.testing.assert_allclose(normal.numpy()[far], n_ref[far], atol=1e-3)
    assert np.any(d_ref < 0) and np.any(d_ref > 0)  # the batch has penetrating and free points

    # nothing within max_dist: y = x, n = 0, d = max_dist
    c2, n2, d2 = match(obj, pts, max_dist=1e-4)
    unmatched = np.abs(d_ref) > 1e-4
    assert np.all(n2.numpy()[unmatched] == 0.0)
    np.testing.assert_array_equal(c2.numpy()[unmatched], x[unmatched].astype(np.float32))
    assert np.all(d2.numpy()[unmatched] == np.float32(1e-4))


@pytest.mark.parametrize("K,fraction", [(4, 0.2), (3, 0.5), (6, 0.01)])
def test_select_contacts(hand, obj, K, fraction):
    rng = np.random.default_rng(K)
    pose = random_poses(hand, rng, count=4)
    pts, _ = transform_samples(hand, *forward_kinematics(hand, warp_pose(pose, False)))
    _, _, dist = match(obj, pts)
    idx = wp.zeros((4, K), dtype=int, device=DEV)
    wp.launch(km.select_contacts_kernel, dim=4, device=DEV, record_tape=False, inputs=[pts, dist, fraction],
              outputs=[idx])
    got = idx.numpy()
    want = ref.select_contacts(pts.numpy(), dist.numpy(), K=K, fraction=fraction)
    np.testing.assert_array_equal(got, want)
    a = np.abs(dist.numpy())
    P = a.shape[1]
    m = max(int(np.ceil(fraction * P)), K)
    for b in range(4):
        assert len(set(got[b])) == K  # distinct contacts
        assert got[b, 0] == np.argmin(a[b])
        assert np.all(a[b, got[b]] <= np.sort(a[b])[m - 1])  # all among the nearest m


# ---------------------------------------------------------------------------------------- contact energies


def _contact_case(hand, obj, seed):
    rng = np.random.default_rng(seed)
    pose = random_poses(hand, rng)
    pts, nrm = transform_samples(hand, *forward_kinematics(hand, warp_pose(pose, False)))
    closest, normal, dist = match(obj, pts)
    return pose, closest, normal, dist


def test_point_to_plane_energy(hand, obj):
    pose, closest, normal, _ = _contact_case(hand, obj, 1)
    w = 3.0

    def energy_fn(p, lr, lp):
        pts, _ = transform_samples(hand, lr, lp)
        e = zeros(B)
        wp.launch(ke.point_to_plane_energy_kernel, dim=pts.shape, device=DEV, inputs=[pts, closest, normal, w],
                  outputs=[e])
        energy_fn.pts = pts.numpy()
        return e

    e, g = run_with_grad(hand, pose, energy_fn)
    c, n = closest.numpy().astype(np.float64), normal.numpy().astype(np.float64)
    np.testing.assert_allclose(e, ref.point_to_plane_energy(energy_fn.pts.astype(np.float64), c, n, w), rtol=1e-4)
    np.testing.assert_allclose(e, ref.point_to_plane_energy(ref_samples(hand, pose)[0], c, n, w), rtol=1e-4)
    g_fd = fd_grad(lambda p: ref.point_to_plane_energy(ref_samples(hand, p)[0], c, n, w), pose)
    assert_grad_close(g, g_fd, what="E_p")


def test_normal_alignment_energy(hand, obj):
    pose, _, normal, _ = _contact_case(hand, obj, 2)
    n = normal.numpy().astype(np.float64)
    n[0, :5] = 0.0  # unmatched points are skipped
    normal = wp.array(n.astype(np.float32), dtype=wp.vec3, device=DEV)
    w = 0.5

    def energy_fn(p, lr, lp):
        _, nrm = transform_samples(hand, lr, lp)
        e = zeros(B)
        wp.launch(ke.normal_alignment_energy_kernel, dim=nrm.shape, device=DEV, inputs=[nrm, normal, w],
                  outputs=[e])
        energy_fn.nrm = nrm.numpy()
        return e

    e, g = run_with_grad(hand, pose, energy_fn)
    np.testing.assert_allclose(e, ref.normal_alignment_energy(energy_fn.nrm.astype(np.float64), n, w), rtol=1e-4)
    g_fd = fd_grad(lambda p: ref.normal_alignment_energy(ref_samples(hand, p)[1], n, w), pose)
    assert_grad_close(g, g_fd, what="E_n")
    # an opposed normal pair costs nothing
    assert ref.normal_alignment_energy(-np.ones((1, 1, 3)) / np.sqrt(3), np.ones((1, 1, 3)) / np.sqrt(3))[0] < 1e-12


def test_force_closure_energy(hand, obj):
    pose, closest, normal, dist = _contact_case(hand, obj, 3)
    pts0, _ = transform_samples(hand, *forward_kinematics(hand, warp_pose(pose, False)))
    K = 4
    idx = wp.zeros((B, K), dtype=int, device=DEV)
    wp.launch(km.select_contacts_kernel, dim=B, device=DEV, record_tape=False, inputs=[pts0, dist, 0.2],
              outputs=[idx])
    com = np.array([0.002, -0.001, 0.003])
    w = 2.0

    def energy_fn(p, lr, lp):
        pts, _ = transform_samples(hand, lr, lp)
        wrench = zeros(B, dtype=wp.spatial_vector)
        e = zeros(B)
        wp.launch(ke.force_closure_wrench_kernel, dim=(B, K), device=DEV,
                  inputs=[pts, normal, idx, wp.vec3(*com)], outputs=[wrench])
        wp.launch(ke.force_closure_energy_kernel, dim=B, device=DEV, inputs=[wrench, w], outputs=[e])
        energy_fn.pts = pts.numpy()
        energy_fn.wrench = wrench.numpy()
        return e

    e, g = run_with_grad(hand, pose, energy_fn)
    n, ci = normal.numpy().astype(np.float64), idx.numpy()
    np.testing.assert_allclose(energy_fn.wrench, ref.force_closure_wrench(energy_fn.pts.astype(np.float64), n, ci, com),
                               rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(e, ref.force_closure_energy(energy_fn.pts.astype(np.float64), n, ci, com, w), rtol=1e-4)
    g_fd = fd_grad(lambda p: ref.force_closure_energy(ref_samples(hand, p)[0], n, ci, com, w), pose)
    assert_grad_close(g, g_fd, what="E_fc")

    # balanced contacts (antipodal pairs through the com): zero wrench, energy sqrt(eps), finite gradient
    x = np.array([[[0.03, 0, 0], [-0.03, 0, 0], [0, 0.03, 0], [0, -0.03, 0]]], dtype=np.float32)
    nn = -x / 0.03
    xa = wp.array(x, dtype=wp.vec3, device=DEV, requires_grad=True)
    wrench, e = zeros(1, dtype=wp.spatial_vector), zeros(1)
    tape = wp.Tape()
    with tape:
        wp.launch(ke.force_closure_wrench_kernel, dim=(1, 4), device=DEV,
                  inputs=[xa, wp.array(nn, dtype=wp.vec3, device=DEV), wp.array([[0, 1, 2, 3]], dtype=int, device=DEV),
                          wp.vec3(0.0)], outputs=[wrench])
        wp.launch(ke.force_closure_energy_kernel, dim=1, device=DEV, inputs=[wrench, 1.0], outputs=[e])
    tape.backward(grads={e: wp.ones(1, dtype=float, device=DEV)})
    assert e.numpy()[0] == pytest.approx(np.sqrt(ref.FORCE_CLOSURE_EPS), rel=1e-3)
    assert np.all(np.isfinite(xa.grad.numpy()))


# -------------------------------------------------------------------------------------- collision barriers


def test_hand_object_barrier(hand, obj):
    rng = np.random.default_rng(4)
    pose = random_poses(hand, rng, radius=(0.04, 0.05))
    d_hat, w = 0.02, 10.0
    z0, _ = transform_samples(hand, *forward_kinematics(hand, warp_pose(pose, False)), "collision")
    closest, normal, dist = match(obj, z0)
    c, n = closest.numpy().astype(np.float64), normal.numpy().astype(np.float64)
    assert np.any(dist.numpy() < 0.0)  # some points penetrate
    assert np.any((dist.numpy() > 0.0) & (dist.numpy() < d_hat))

    def energy_fn(p, lr, lp):
        z, _ = transform_samples(hand, lr, lp, "collision")
        e = zeros(B)
        wp.launch(ke.hand_object_barrier_kernel, dim=z.shape, device=DEV, inputs=[z, closest, normal, d_hat, w],
                  outputs=[e])
        energy_fn.z = z.numpy()
        return e

    e, g = run_with_grad(hand, pose, energy_fn)
    assert np.all(np.isfinite(e)) and np.all(e > 0)
    np.testing.assert_allclose(e, ref.hand_object_barrier(energy_fn.z.astype(np.float64), c, n, d_hat, w), rtol=1e-4)
    g_fd = fd_grad(lambda p: ref.hand_object_barrier(ref_samples(hand, p, "collision")[0], c, n, d_hat, w), pose)
    assert_grad_close(g, g_fd, what="hand->object barrier")


def test_hand_object_barrier_pushes_out(obj):
    """Penetrating points: finite positive energy, and moving each point along the outward normal lowers it."""
    rng = np.random.default_rng(5)
    z = rng.uniform(-0.02, 0.02, size=(2, 16, 3)).astype(np.float32)  # inside the 6 x 6 x 12 cm box
    z[1, :4] = 0.0  # the centre, deepest
    za = wp.array(z, dtype=wp.vec3, device=DEV, requires_grad=True)
    closest, normal, dist = match(obj, za)
    assert np.all(dist.numpy() < 0.0)
    e = zeros(2)
    d_hat = 0.005
    tape = wp.Tape()
    with tape:
        wp.launch(ke.hand_object_barrier_kernel, dim=(2, 16), device=DEV, inputs=[za, closest, normal, d_hat, 1.0],
                  outputs=[e])
    tape.backward(grads={e: wp.ones(2, dtype=float, device=DEV)})
    g, n = za.grad.numpy(), normal.numpy()
    assert np.all(np.isfinite(e.numpy())) and np.all(e.numpy() > 0.0)
    assert np.all(np.isfinite(g))
    assert np.all(np.sum(g * n, axis=-1) < 0.0)  # d energy / d (step along +n) < 0
    # deeper points cost more
    d = dist.numpy().ravel()
    per_point = ref.barrier(d.astype(np.float64), d_hat)
    order = np.argsort(d)
    assert np.all(np.diff(per_point[order]) <= 0.0)


def test_object_hand_barrier(hand, obj):
    rng = np.random.default_rng(6)
    pose = random_poses(hand, rng, radius=(0.04, 0.05))
    d_hat, w = 0.01, 100.0
    op = obj.surface_points.numpy()[rng.choice(obj.surface_count, 400, replace=False)]
    op_w = wp.array(op, dtype=wp.vec3, device=DEV)
    shapes = ref.hand_shape_arrays(hand)
    op64 = op.astype(np.float64)

    def energy_fn(p, lr, lp):
        e = zeros(B)
        object_barrier(lr, lp, op_w, hand.shapes, d_hat, w, e)
        energy_fn.frames = (lr.numpy(), lp.numpy())
        return e

    e, g = run_with_grad(hand, pose, energy_fn)
    R32, t32 = (a.astype(np.float64) for a in energy_fn.frames)
    e_ref = ref.object_hand_barrier(R32, t32, op64, shapes, d_hat, w)
    assert np.all(e_ref > 0.0)
    np.testing.assert_allclose(e, e_ref, rtol=1e-4)

    def f(p):
        R, t = ref.link_frames(hand, p)
        return ref.object_hand_barrier(R, t, op64, shapes, d_hat, w)

    assert_grad_close(g, fd_grad(f, pose), what="object->hand barrier")



def test_object_barrier_box_cull_changes_nothing(hand, obj):
    """The hand-box cull skips only points that add nothing: energies and gradients equal the uncut loop's."""
    rng = np.random.default_rng(16)
    pose = random_poses(hand, rng, radius=(0.04, 0.06))
    op_w = wp.array(obj.surface_points.numpy()[:512], dtype=wp.vec3, device=DEV)
    res = {}
    for boxes in (True, False):
        def energy_fn(p, lr, lp, boxes=boxes):
            e = zeros(B)
            object_barrier(lr, lp, op_w, hand.shapes, 0.01, 100.0, e, boxes=boxes)
            return e

        res[boxes] = run_with_grad(hand, pose, energy_fn)
    assert np.all(res[False][0] > 0.0)
    np.testing.assert_array_equal(res[True][0], res[False][0])
    np.testing.assert_array_equal(res[True][1], res[False][1])


def test_object_hand_barrier_every_shape_kind(hand):
    """One object point inside / near each shape (box, cylinder, sphere, mesh): value, and the gradient of the
    link position moves the shape away from the point."""
    pose = np.zeros((1, hand.pose_size))
    pose[0, 3], pose[0, 7] = 1.0, 1.0
    pose[0, 9:] = [0.3, -0.4, 0.5, 0.01]
    R, t = ref.link_frames(hand, pose)
    shapes = ref.hand_shape_arrays(hand)
    d_hat = 0.004
    kinds = shapes["type"]
    assert set(kinds) == {0, 1, 3, 4}
    for s in range(len(kinds)):
        link = shapes["link"][s]
        local = np.zeros(3) if shapes["meshes"][s] is None else shapes["meshes"][s][0].mean(axis=0)
        centre = R[0, link] @ (shapes["rot"][s] @ local + shapes["pos"][s]) + t[0, link]
        for offset in (0.0, 0.002):  # the centre of the shape (deep) and just off it
            o = (centre + offset).astype(np.float32)[None]
            lr = wp.array(R.astype(np.float32), dtype=wp.mat33, device=DEV, requires_grad=True)
            lp = wp.array(t.astype(np.float32), dtype=wp.vec3, device=DEV, requires_grad=True)
            one = {k: v[s:s + 1] for k, v in shapes.items()}  # this shape alone
            sub = {name: wp.array(getattr(hand, name).numpy()[s:s + 1], dtype=getattr(hand, name).dtype, device=DEV)
                   for name in SHAPE_FIELDS[:7]}
            L = hand.link_count  # link ranges and bounding spheres that hold this one shape only
            start = np.where(np.arange(L + 1) > link, 1, 0)
            centre_l = np.zeros((L, 3))
            centre_l[link] = shapes["pos"][s]
            radius_l = np.full(L, -1.0)
            radius_l[link] = shapes["bound"][s]
            sub.update(link_shape_start=wp.array(start.astype(np.int32), dtype=int, device=DEV),
                       link_bound_centre=wp.array(centre_l.astype(np.float32), dtype=wp.vec3, device=DEV),
                       link_bound_radius=wp.array(radius_l.astype(np.float32), dtype=float, device=DEV))
            e = zeros(1)
            tape = wp.Tape()
            with tape:
                object_barrier(lr, lp, wp.array(o, dtype=wp.vec3, device=DEV), shapes_with(hand, **sub), d_hat, 1.0,
                               e)
            tape.backward(grads={e: wp.ones(1, dtype=float, device=DEV)})
            val = e.numpy()[0]
            want = ref.object_hand_barrier(R, t, o.astype(np.float64), one, d_hat)[0]
            assert np.isfinite(val) and val > 0.0, (s, kinds[s])
            assert val == pytest.approx(want, rel=1e-4), (s, kinds[s])
            gt = lp.grad.numpy()[0, link]
            if offset:  # moving the shape (its link) from o toward its centre side lowers the energy
                assert np.dot(gt, centre - o[0]) < 0.0, (s, kinds[s])
            assert np.all(np.isfinite(lp.grad.numpy())) and np.all(np.isfinite(lr.grad.numpy()))


def self_pair_mask(hand):
    """1 for link pairs that are neither the same link nor parent / child."""
    L = hand.link_count
    mask = np.ones((L, L), dtype=np.int32)
    np.fill_diagonal(mask, 0)
    for c, p in enumerate(hand.link_parent):
        if p >= 0:
            mask[c, p] = mask[p, c] = 0
    return mask


def test_self_collision_barrier(hand):
    rng = np.random.default_rng(7)
    pose = random_poses(hand, rng)
    pose[:, 9] = rng.uniform(-0.5, -0.3, B)  # fingers bent toward each other
    pose[:, 10] = rng.uniform(0.3, 0.5, B)
    mask = self_pair_mask(hand)
    mask_w = wp.array(mask, dtype=int, device=DEV)
    d_hat, w = 0.02, 10.0
    shapes = ref.hand_shape_arrays(hand)
    zl = hand.collision_link.numpy()

    def energy_fn(p, lr, lp):
        z, _ = transform_samples(hand, lr, lp, "collision")
        e = zeros(B)
        masked = shapes_with(hand, mask_w)
        wp.launch(ke.self_collision_barrier_kernel, dim=z.shape, device=DEV,
                  inputs=[z, hand.collision_link, lr, lp, link_spheres(lr, lp, masked), masked, d_hat, w], outputs=[e])
        energy_fn.saved = (z.numpy(), lr.numpy(), lp.numpy())
        return e

    e, g = run_with_grad(hand, pose, energy_fn)
    z32, R32, t32 = (a.astype(np.float64) for a in energy_fn.saved)
    e_ref = ref.self_collision_barrier(z32, zl, R32, t32, mask, shapes, d_hat, w)
    assert np.all(e_ref > 0.0)
    np.testing.assert_allclose(e, e_ref, rtol=1e-4)

    def f(p):
        R, t = ref.link_frames(hand, p)
        z, _ = ref.world_samples(hand, R, t, "collision")
        return ref.self_collision_barrier(z, zl, R, t, mask, shapes, d_hat, w)

    assert_grad_close(g, fd_grad(f, pose), what="self-collision barrier")

    # an all-zero mask checks nothing
    e0 = zeros(B)
    lr, lp = forward_kinematics(hand, warp_pose(pose, False))
    z, _ = transform_samples(hand, lr, lp, "collision")
    unmasked = shapes_with(hand, wp.zeros_like(mask_w))
    wp.launch(ke.self_collision_barrier_kernel, dim=z.shape, device=DEV,
              inputs=[z, hand.collision_link, lr, lp, link_spheres(lr, lp, unmasked), unmasked, d_hat, w],
              outputs=[e0])
    assert np.all(e0.numpy() == 0.0)


# ------------------------------------------------------------------------------------------- joint limits


def _limits(hand):
    return (wp.array(hand.dof_lower.astype(np.float32), dtype=float, device=DEV),
            wp.array(hand.dof_upper.astype(np.float32), dtype=float, device=DEV))


def joint_energy(hand, pose_np, margin=0.2, w=1.0, grad=True):
    lower, upper = _limits(hand)
    pose = warp_pose(pose_np, grad)
    e = zeros(pose_np.shape[0], grad=grad)
    tape = wp.Tape()
    with tape:
        wp.launch(ke.joint_limit_barrier_kernel, dim=(pose_np.shape[0], hand.dof), device=DEV,
                  inputs=[pose, lower, upper, margin, w], outputs=[e])
    if grad:
        tape.backward(grads={e: wp.ones(e.shape[0], dtype=float, device=DEV)})
        return e.numpy().astype(np.float64), pose.grad.numpy().astype(np.float64)
    return e.numpy().astype(np.float64)


def test_joint_limit_barrier(hand):
    rng = np.random.default_rng(8)
    lo, hi = hand.dof_lower, hand.dof_upper
    finite = np.isfinite(lo) & np.isfinite(hi)
    assert not finite.all()  # the continuous tip joint is skipped
    pose = random_poses(hand, rng, count=4)
    # push every bounded joint near (or past) a limit
    span = np.where(finite, hi - lo, 1.0)
    frac = rng.choice([-0.05, 0.01, 0.05, 0.12, 0.9, 0.97, 1.02], size=(4, hand.dof))
    pose[:, 9:] = np.where(finite, lo + frac * span, pose[:, 9:])
    pose = pose.astype(np.float32).astype(np.float64)
    w = 2.0
    e, g = joint_energy(hand, pose, w=w)
    np.testing.assert_allclose(e, ref.joint_limit_barrier(pose, lo, hi, 0.2, w), rtol=1e-4)
    assert np.all(e > 0.0)
    g_fd = fd_grad(lambda p: ref.joint_limit_barrier(p, lo, hi, 0.2, w), pose, eps=1e-7)
    assert_grad_close(g, g_fd, rtol=1e-3, what="joint limits")
    assert np.all(g[:, :9] == 0.0) and np.all(g[:, 9:][:, ~finite] == 0.0)

    # zero in the middle of the range (continuous joint at any value)
    mid = pose[:1].copy()
    mid[0, 9:] = np.where(finite, 0.5 * (np.where(finite, lo, 0) + np.where(finite, hi, 0)), 123.0)
    assert joint_energy(hand, mid, grad=False)[0] == 0.0

    # growing toward each limit (and past it)
    for i in np.flatnonzero(finite):
        qs = np.linspace(lo[i] + 0.25 * span[i], lo[i] - 0.1 * span[i], 30)
        poses = np.repeat(mid, len(qs), axis=0)
        poses[:, 9 + i] = qs
        vals = joint_energy(hand, poses, grad=False)
        assert vals[0] == 0.0 and np.all(np.isfinite(vals))
        assert np.all(np.diff(vals[vals > 0]) > 0) and np.sum(vals > 0) > 20
        poses[:, 9 + i] = lo[i] + hi[i] - qs  # mirror toward the upper limit
        vals_up = joint_energy(hand, poses, grad=False)
        np.testing.assert_allclose(vals_up, vals, rtol=2e-3, atol=1e-9)


def test_reference_fk_matches_warp(hand):
    """The float64 reference pipeline used for the gradient checks follows the Warp FK."""
    pose = random_poses(hand, np.random.default_rng(9))
    for which in ("surface", "collision"):
        pts, nrm = transform_samples(hand, *forward_kinematics(hand, warp_pose(pose, False)), which)
        rp, rn = ref_samples(hand, pose, which)
        np.testing.assert_allclose(pts.numpy(), rp, atol=1e-6)
        np.testing.assert_allclose(nrm.numpy(), rn, atol=1e-5)


@pytest.mark.skipif(not os.path.isfile(PANDA_URDF), reason="pybullet_data panda not installed")
def test_panda_mesh_hand():
    """A real hand (11 mesh shapes, P = 96): contact selection and the object -> hand barrier against the
    reference, and the barrier's directional derivative along a random pose direction."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # no spec.yaml: inferred fields
        panda = warpgrasp.load_hand(PANDA_URDF, device=DEV, mesh_grids=False)  # exact, as the reference
    can = warpgrasp.load_object("can", device=DEV)
    rng = np.random.default_rng(10)
    pose = np.zeros((B, panda.pose_size))
    pose[:, 3], pose[:, 7] = 1.0, 1.0
    # a fixed arm configuration (the open pose inferred before the spec's extent counted only the links below the
    # palm): elsewhere the can can reach panda_link6, which is not watertight, so inside / outside differ between
    # Warp's sign query and trimesh's and the two barriers legitimately disagree there
    pose[:, 9:] = [2.37368, -1.46608, 2.37368, -0.31416, 2.37368, 3.43134, -2.37368, 0.036]
    R, t = ref.link_frames(panda, pose)
    pose[:, :3] = -t[:, panda.palm_link] + rng.normal(scale=0.03, size=(B, 3))  # palm at the can
    pose = pose.astype(np.float32).astype(np.float64)

    pts, _ = transform_samples(panda, *forward_kinematics(panda, warp_pose(pose, False)))
    _, _, dist = match(can, pts)
    idx = wp.zeros((B, 4), dtype=int, device=DEV)
    wp.launch(km.select_contacts_kernel, dim=B, device=DEV, record_tape=False, inputs=[pts, dist, 0.2],
              outputs=[idx])
    np.testing.assert_array_equal(idx.numpy(), ref.select_contacts(pts.numpy(), dist.numpy()))

    d_hat = 0.01
    op = can.surface_points.numpy()[::4]
    op_w = wp.array(op, dtype=wp.vec3, device=DEV)
    shapes = ref.hand_shape_arrays(panda)

    def energy_fn(p, lr, lp):
        e = zeros(B)
        object_barrier(lr, lp, op_w, panda.shapes, d_hat, 1.0, e)
        energy_fn.frames = (lr.numpy(), lp.numpy())
        return e

    e, g = run_with_grad(panda, pose, energy_fn)
    R32, t32 = (a.astype(np.float64) for a in energy_fn.frames)
    e_ref = ref.object_hand_barrier(R32, t32, op.astype(np.float64), shapes, d_hat)
    assert np.all(e_ref > 0.0)
    np.testing.assert_allclose(e, e_ref, rtol=1e-4)

    def f(p):
        R, t = ref.link_frames(panda, p)
        return ref.object_hand_barrier(R, t, op.astype(np.float64), shapes, d_hat)

    v = rng.normal(size=pose.shape)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    fd = (f(pose + FD_EPS * v) - f(pose - FD_EPS * v)) / (2 * FD_EPS)
    np.testing.assert_allclose(np.sum(g * v, axis=1), fd, rtol=1e-3, atol=1e-6 * np.abs(fd).max())


@wp.kernel
def _shape_distance_kernel(shapes: HandShapes, s: int, points: wp.array(dtype=wp.vec3), use_grid: int,
                           out: wp.array(dtype=float)):
    i = wp.tid()
    out[i] = hand_shape_distance(shapes, s, points[i], 1.0, use_grid != 0)


@wp.kernel
def _proves_outside_kernel(shapes: HandShapes, s: int, points: wp.array(dtype=wp.vec3), out: wp.array(dtype=int)):
    i = wp.tid()
    out[i] = wp.where(grid_proves_outside(shapes, s, points[i]), 1, 0)


@wp.kernel
def _mesh_sides_kernel(mesh: wp.uint64, closed: int, points: wp.array(dtype=wp.vec3), out: wp.array(dtype=wp.vec4)):
    i = wp.tid()
    out[i] = mesh_closest_point(mesh, points[i], 1.0, closed)


@pytest.mark.skipif(not os.path.isfile(PANDA_URDF), reason="pybullet_data panda not installed")
def test_closed_mesh_side_by_parity_equals_the_winding_number():
    """A closed hand mesh takes its side from ray parity (half the cost of the winding number): on every closed
    Panda mesh, at points inside, outside and within 0.5 mm of the surface, parity and winding number give the same
    closest point and side, and the side agrees with trimesh's containment away from the surface."""
    import trimesh

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        panda = warpgrasp.load_hand(PANDA_URDF, device=DEV)
    proof = panda.shapes.shape_grid_proof.numpy()
    ids = panda.shapes.shape_mesh.numpy()
    rng = np.random.default_rng(3)
    tested = 0
    for s, sh in enumerate(panda.description.shapes):
        if sh.kind != "mesh" or not proof[s]:
            continue
        m = trimesh.Trimesh(sh.vertices, sh.faces, process=True)
        near, face = trimesh.sample.sample_surface(m, 400, seed=s)
        near = near + rng.normal(scale=0.0005, size=near.shape)
        box = rng.uniform(m.bounds[0] - 0.01, m.bounds[1] + 0.01, size=(400, 3))
        pts = np.concatenate([near, box]).astype(np.float32)
        res = []
        for closed in (1, 0):
            out = wp.zeros(len(pts), dtype=wp.vec4, device=DEV)
            wp.launch(_mesh_sides_kernel, dim=len(pts), device=DEV,
                      inputs=[wp.uint64(int(ids[s])), closed, wp.array(pts, dtype=wp.vec3, device=DEV)], outputs=[out])
            res.append(out.numpy())
        parity, winding = res
        np.testing.assert_array_equal(parity[:, 3], winding[:, 3])
        np.testing.assert_allclose(parity[:, :3], winding[:, :3], atol=1e-6)
        dist = np.linalg.norm(pts - parity[:, :3], axis=1)
        clear = dist > 1e-3
        inside = m.contains(pts[clear])
        np.testing.assert_array_equal(parity[clear, 3] < 0, inside)
        assert inside.any() and (~inside).any()
        tested += 1
    assert tested >= 5


@pytest.mark.skipif(not os.path.isfile(PANDA_URDF), reason="pybullet_data panda not installed")
def test_mesh_grids_keep_check_depths_exact():
    """The checks' depths skip a mesh query only where the shape's grid proves the point outside (grid value >
    h sqrt(3) on a closed mesh): every point it skips lies outside the mesh by trimesh, it skips most points of the grid more than
    2 h sqrt(3) off the surface, never an open mesh's, and the planner's penetration and self-penetration depths are the same
    bit for bit with grids (closed meshes' sides by ray parity) and without (exact BVH queries, winding-number sides)."""
    import trimesh

    from warpgrasp.checks import measure

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        panda = warpgrasp.load_hand(PANDA_URDF, device=DEV)
        exact = warpgrasp.load_hand(PANDA_URDF, device=DEV, mesh_grids=False)
    proof = panda.shapes.shape_grid_proof.numpy()
    rng = np.random.default_rng(5)
    for s, sh in enumerate(panda.description.shapes):
        if sh.kind != "mesh":
            continue
        m = trimesh.Trimesh(sh.vertices, sh.faces, process=True)
        assert proof[s] == int(m.is_watertight), s
        pts, face = trimesh.sample.sample_surface(m, 300, seed=s)
        pts = pts + m.face_normals[face] * rng.uniform(-0.004, 0.02, size=(len(pts), 1))
        out = wp.zeros(len(pts), dtype=int, device=DEV)
        wp.launch(_proves_outside_kernel, dim=len(pts), device=DEV,
                  inputs=[panda.shapes, s, wp.array(pts.astype(np.float32), dtype=wp.vec3, device=DEV)], outputs=[out])
        skipped = out.numpy() > 0
        if not proof[s]:
            assert not skipped.any()
            continue
        assert not m.contains(pts[skipped]).any()
        h = 1.0 / panda.shapes.shape_grid_inv_h.numpy()[s]
        lo = panda.shapes.shape_grid_origin.numpy()[s]
        hi = lo + h * (panda.shapes.shape_grid_dims.numpy()[s] - 1)
        in_grid = np.all((pts > lo) & (pts < hi), axis=1)
        far = in_grid & (trimesh.proximity.signed_distance(m, pts) < -2 * np.sqrt(3) * h)  # trimesh: < 0 outside
        assert far.sum() > 20 and skipped[far].mean() > 0.9, (s, far.sum(), skipped[far].mean())

    can = warpgrasp.load_object("can", device=DEV)
    pose = np.zeros((24, panda.pose_size))
    pose[:, 3], pose[:, 7] = 1.0, 1.0
    pose[:12, 9:] = panda.open_q
    pose[12:, 9:] = [2.37368, -1.46608, 2.37368, -0.31416, 2.37368, 3.43134, -2.37368, 0.036]
    R, t = ref.link_frames(panda, pose)
    pose[:, :3] = -t[:, panda.palm_link] + rng.normal(scale=0.03, size=(24, 3))
    opt = warpgrasp.PlanOptions()
    a, b = measure(panda, can, pose, opt), measure(exact, can, pose, opt)
    assert np.sum(a["penetration_mm"] > 0) >= 6
    for key in ("penetration_mm", "self_penetration_mm"):
        np.testing.assert_array_equal(a[key], b[key])


@pytest.mark.skipif(not os.path.isfile(PANDA_URDF), reason="pybullet_data panda not installed")
def test_mesh_shape_grids_match_the_meshes():
    """Mesh hands (issue 17): the distance grids of the Panda's mesh shapes give the signed distance of the mesh's
    BVH query within 0.5 mm (p99) at points 3 mm inside to 12 mm outside the surface, and the object -> hand
    barrier with grids stays within 5% of the exact one with a gradient pointing the same way."""
    import trimesh

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        panda = warpgrasp.load_hand(PANDA_URDF, device=DEV)
        exact = warpgrasp.load_hand(PANDA_URDF, device=DEV, mesh_grids=False)
    starts = panda.shapes.shape_grid_start.numpy()
    mesh_shapes = [s for s, sh in enumerate(panda.description.shapes) if sh.kind == "mesh"]
    assert mesh_shapes and all(starts[s] >= 0 for s in mesh_shapes)
    assert np.all(exact.shapes.shape_grid_start.numpy() == -1)
    rng = np.random.default_rng(3)
    for s in mesh_shapes[:4]:
        sh = panda.description.shapes[s]
        m = trimesh.Trimesh(sh.vertices, sh.faces, process=False)
        pts, face = trimesh.sample.sample_surface(m, 400, seed=int(s))
        pts = pts + m.face_normals[face] * rng.uniform(-0.003, 0.012, size=(len(pts), 1))
        p = wp.array(pts.astype(np.float32), dtype=wp.vec3, device=DEV)
        d = {}
        for use in (0, 1):
            out = wp.zeros(len(pts), dtype=float, device=DEV)
            wp.launch(_shape_distance_kernel, dim=len(pts), device=DEV, inputs=[panda.shapes, s, p, use],
                      outputs=[out])
            d[use] = out.numpy()
        err = np.abs(d[1] - d[0])
        assert np.percentile(err, 99) < 5e-4 and err.max() < 2e-3, (s, np.percentile(err, 99), err.max())

    can = warpgrasp.load_object("can", device=DEV)
    pose = np.zeros((B, panda.pose_size))
    pose[:, 3], pose[:, 7] = 1.0, 1.0
    pose[:, 9:] = panda.open_q
    R, t = ref.link_frames(panda, pose)
    pose[:, :3] = -t[:, panda.palm_link] + rng.normal(scale=0.03, size=(B, 3))
    op_w = wp.array(can.surface_points.numpy()[::4], dtype=wp.vec3, device=DEV)
    res = {}
    for name, h in (("grid", panda), ("exact", exact)):
        def energy_fn(p, lr, lp, h=h):
            e = zeros(B)
            object_barrier(lr, lp, op_w, h.shapes, 0.01, 1.0, e)
            return e

        res[name] = run_with_grad(h, pose, energy_fn)
    (eg, gg), (ee, ge) = res["grid"], res["exact"]
    assert np.all(ee > 0)
    np.testing.assert_allclose(eg, ee, rtol=0.05)
    cos = np.sum(gg * ge, axis=1) / (np.linalg.norm(gg, axis=1) * np.linalg.norm(ge, axis=1))
    assert np.all(cos > 0.95), cos


# ----------------------------------------------- the shape barriers with their gradient written in the forward pass


@wp.kernel
def _barrier_slope_kernel(d: wp.array(dtype=float), d_hat: float, out: wp.array(dtype=float)):
    i = wp.tid()
    out[i] = kb.barrier_slope(d[i], d_hat)


def test_barrier_slope_is_the_barriers_derivative():
    """barrier_slope against central differences of the float64 reference barrier, on both pieces and past d_hat."""
    d_hat = 0.01
    d = np.array([-0.004, 0.0, 0.0005, 0.00099, 0.0011, 0.003, 0.0099, 0.01, 0.02])
    out = wp.zeros(len(d), dtype=float, device=DEV)
    wp.launch(_barrier_slope_kernel, dim=len(d), device=DEV,
              inputs=[wp.array(d.astype(np.float32), dtype=float, device=DEV), d_hat], outputs=[out])
    h = 1e-9
    fd = (ref.barrier(d + h, d_hat) - ref.barrier(d - h, d_hat)) / (2 * h)
    np.testing.assert_allclose(out.numpy(), fd, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(out.numpy(), ref.barrier_grad(d, d_hat), rtol=1e-4, atol=1e-7)
    assert out.numpy()[-2] == 0.0 and out.numpy()[-1] == 0.0


@wp.kernel
def _primitive_kernel(kind: int, size: wp.vec3, points: wp.array(dtype=wp.vec3), out: wp.array(dtype=wp.vec4),
                      plain: wp.array(dtype=float)):
    i = wp.tid()
    out[i] = kg.primitive_sdf_normal(kind, size, points[i])
    plain[i] = kg.shape_sdf(kind, size, wp.uint64(0), points[i], 1.0)


@pytest.mark.parametrize("kind, size", [(0, (0.02, 0.01, 0.03)), (1, (0.015, 0, 0)), (2, (0.01, 0.02, 0)),
                                        (3, (0.012, 0.025, 0))], ids=["box", "sphere", "capsule", "cylinder"])
def test_primitive_sdf_normal_is_the_sdf_gradient(kind, size):
    """Distance equal to shape_sdf's; gradient equal to central differences of the float64 reference SDF at points
    inside and outside (box: faces, edges and corners; cylinder: side, caps and rims)."""
    rng = np.random.default_rng(kind)
    p = rng.uniform(-0.035, 0.035, size=(400, 3))
    out = wp.zeros(len(p), dtype=wp.vec4, device=DEV)
    plain = wp.zeros(len(p), dtype=float, device=DEV)
    wp.launch(_primitive_kernel, dim=len(p), device=DEV,
              inputs=[kind, wp.vec3(*size), wp.array(p.astype(np.float32), dtype=wp.vec3, device=DEV)],
              outputs=[out, plain])
    got = out.numpy()
    np.testing.assert_array_equal(got[:, 0], plain.numpy())
    size64 = np.array(size, dtype=np.float64)
    h = 1e-7
    fd = np.stack([(ref._shape_sdf(kind, size64, None, p + h * e) - ref._shape_sdf(kind, size64, None, p - h * e))
                   / (2 * h) for e in np.eye(3)], axis=1)
    assert np.mean(got[:, 0] < 0) > 0.02  # some points inside
    np.testing.assert_allclose(got[:, 1:], fd, atol=2e-3)


def _barrier_pair(hand, pose, what, points=None, d_hat=0.01, w=50.0):
    """(energy, d energy / d pose) of one barrier through the taped kernel and through the one-pass launcher."""
    B_, L = pose.shape[0], hand.link_count
    res = []
    for fused in (False, True):
        def energy_fn(p, lr, lp, fused=fused):
            e = zeros(B_)
            if what in ("object", "penetration"):
                lo, hi = wp.zeros(B_, dtype=wp.vec3, device=DEV), wp.zeros(B_, dtype=wp.vec3, device=DEV)
                wp.launch(hand_box_kernel, dim=B_, device=DEV, inputs=[lr, lp, hand.shapes, d_hat], outputs=[lo, hi],
                          record_tape=False)
                launcher, kernel = ((ke.launch_object_hand_barrier, ke.object_hand_barrier_kernel) if what == "object"
                                    else (ck.launch_object_hand_penetration, ck.object_hand_penetration_kernel))
                if fused:
                    launcher(lr, lp, points, hand.shapes, lo, hi, d_hat, w, e, ke.barrier_scratch(B_, L, device=DEV))
                else:
                    wp.launch(kernel, dim=(B_, points.shape[0]), device=DEV,
                              inputs=[lr, lp, link_spheres(lr, lp, hand.shapes), points, hand.shapes, lo, hi, d_hat,
                                      w], outputs=[e])
            else:
                z, _ = transform_samples(hand, lr, lp, "collision")
                if fused:
                    ke.launch_self_collision_barrier(z, hand.collision_link, lr, lp, hand.shapes, d_hat, w, e,
                                                     ke.barrier_scratch(B_, L, z.shape[1], DEV))
                else:
                    wp.launch(ke.self_collision_barrier_kernel, dim=z.shape, device=DEV,
                              inputs=[z, hand.collision_link, lr, lp, link_spheres(lr, lp, hand.shapes), hand.shapes,
                                      d_hat, w], outputs=[e])
            return e

        res.append(run_with_grad(hand, pose, energy_fn))
    return res


@pytest.mark.parametrize("what", ["object", "self", "penetration"])
def test_one_pass_barriers_equal_the_taped_kernels(hand, obj, what):
    """The search's one-pass barriers and GenDexGrasp's E_pen (energy and gradient in the forward pass,
    kernels.energies.launch_*, kernels.contact_map.launch_object_hand_penetration) give the taped kernels' energies
    exactly and their gradients (checked against finite differences above) within float32
    rounding: the test hand (box, sphere, cylinder and mesh shapes) and the Panda's mesh hand with distance grids."""
    rng = np.random.default_rng(21)
    pose = random_poses(hand, rng, radius=(0.03, 0.05))
    if what == "self":
        pose[:, 9] = rng.uniform(-0.5, -0.3, B)  # fingers bent toward each other
        pose[:, 10] = rng.uniform(0.3, 0.5, B)
    pts = wp.array(obj.surface_points.numpy()[:400], dtype=wp.vec3, device=DEV)
    cases = [(hand, pose, 0.01 if what == "object" else 0.02)]
    if PANDA_URDF:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            panda = warpgrasp.load_hand(PANDA_URDF, device=DEV)
        can = warpgrasp.load_object("can", device=DEV)
        pp = np.zeros((B, panda.pose_size))
        pp[:, 3], pp[:, 7] = 1.0, 1.0
        pp[:, 9:] = panda.open_q
        R, t = ref.link_frames(panda, pp)
        pp[:, :3] = -t[:, panda.palm_link] + rng.normal(scale=0.03, size=(B, 3))
        cases.append((panda, pp.astype(np.float32).astype(np.float64), 0.01))
        pts_can = wp.array(can.surface_points.numpy()[::4], dtype=wp.vec3, device=DEV)
    for k, (h, p, d_hat) in enumerate(cases):
        (e0, g0), (e1, g1) = _barrier_pair(h, p, what, pts if k == 0 else pts_can, d_hat)
        if what != "self" or k == 0:
            assert np.all(e0 > 0.0), k
        np.testing.assert_array_equal(e1, e0)
        np.testing.assert_allclose(g1, g0, rtol=1e-4, atol=1e-5 * (1.0 + np.abs(g0).max()))
