"""ObjectModel: closest points against trimesh, outward normals, point clouds, mass properties."""

import warnings

import numpy as np
import pytest
import trimesh
import warp as wp

import warpgrasp as wg
from warpgrasp.kernels.geometry import object_closest_kernel

from conftest import DEVICES, ycb_mesh


def closest(obj, queries, max_dist=1.0):
    n = len(queries)
    q = wp.array(queries.astype(np.float32), dtype=wp.vec3, device=obj.device)
    c = wp.zeros(n, dtype=wp.vec3, device=obj.device)
    nrm = wp.zeros(n, dtype=wp.vec3, device=obj.device)
    d = wp.zeros(n, dtype=float, device=obj.device)
    wp.launch(object_closest_kernel, dim=n, inputs=[obj.mesh.id, obj.sign_method, max_dist, q], outputs=[c, nrm, d],
              device=obj.device)
    return c.numpy(), nrm.numpy(), d.numpy()


def _objects():
    out = ["can", "box"]
    if ycb_mesh("011_banana"):
        out.append(ycb_mesh("011_banana"))
    return out


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("source", _objects())
def test_closest_points_match_trimesh(source, device, rng):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        obj = wg.load_object(source, device=device)
    tm = trimesh.Trimesh(obj.vertices, obj.faces, process=False)
    pts, nrm = obj.numpy_surface()
    queries = pts[:300] + rng.normal(scale=0.01, size=(300, 3))
    c, _, d = closest(obj, queries)
    ref_c, ref_d, _ = trimesh.proximity.closest_point(tm, queries)
    np.testing.assert_allclose(np.abs(d), ref_d, atol=2e-5)
    np.testing.assert_allclose(np.linalg.norm(c - queries, axis=1), ref_d, atol=2e-5)
    inside = tm.contains(queries)
    agree = (d < 0) == inside
    assert agree.mean() > 0.99


@pytest.mark.parametrize("source", _objects())
def test_surface_samples_have_outward_normals(source):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        obj = wg.load_object(source, device="cpu")
    pts, nrm = obj.numpy_surface()
    assert pts.shape == (2048, 3)
    tm = trimesh.Trimesh(obj.vertices, obj.faces, process=False)
    assert tm.contains(pts - 1e-3 * nrm).mean() > 0.97
    assert (~tm.contains(pts + 1e-3 * nrm)).mean() > 0.97


def test_mass_properties_of_a_box():
    obj = wg.load_object("box", device="cpu", density=1000.0)
    assert obj.mass == pytest.approx(1000 * 0.06 * 0.06 * 0.12, rel=1e-6)
    np.testing.assert_allclose(obj.center_of_mass, 0, atol=1e-9)
    np.testing.assert_allclose(obj.bbox_max - obj.bbox_min, [0.06, 0.06, 0.12], atol=1e-9)
    ixx = obj.mass / 12 * (0.06 ** 2 + 0.12 ** 2)
    assert obj.inertia[0, 0] == pytest.approx(ixx, rel=1e-6)


def test_scale_applies_to_geometry_and_mass():
    mm = trimesh.creation.box(extents=[60.0, 60.0, 120.0])
    obj = wg.load_object(mm, scale=0.001, device="cpu")
    np.testing.assert_allclose(obj.bbox_max - obj.bbox_min, [0.06, 0.06, 0.12], atol=1e-9)


def test_point_cloud_without_normals_gets_outward_normals(rng):
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.04)
    pts = np.asarray(sphere.sample(3000, seed=1)) if "seed" in trimesh.sample.sample_surface.__code__.co_varnames \
        else np.asarray(sphere.sample(3000))
    obj = wg.ObjectModel.from_points(pts, device="cpu")
    p, n = obj.numpy_surface()
    radial = p / np.linalg.norm(p, axis=1, keepdims=True)
    assert np.mean(np.sum(radial * n, axis=1) > 0.9) > 0.97
    queries = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.035], [0.0, 0.0, 0.05], [0.06, 0.0, 0.0]])
    _, _, d = closest(obj, queries)
    assert d[0] < 0 and d[1] < 0 and d[2] > 0 and d[3] > 0
    np.testing.assert_allclose(d[2:], [0.01, 0.02], atol=2e-3)


def test_open_mesh_is_accepted_with_winding_number_sign():
    box = trimesh.creation.box(extents=[0.05, 0.05, 0.05])
    keep = np.ones(len(box.faces), dtype=bool)
    keep[:2] = False  # remove one side: an open box
    open_box = trimesh.Trimesh(box.vertices, box.faces[keep], process=False)
    with pytest.warns(UserWarning):
        obj = wg.load_object(open_box, device="cpu")
    _, _, d = closest(obj, np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.05]]))
    assert d[0] < 0 < d[1]
