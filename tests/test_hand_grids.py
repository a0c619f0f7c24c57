"""The distance grids of a hand's mesh shapes (warpgrasp.hand_grids) are cached on disk by mesh and settings: a
second load reads them instead of building, a damaged file is rebuilt, other settings get their own file, and the
threaded CPU build gives the values of one launch."""

import os

import numpy as np

import warpgrasp
from warpgrasp import hand_grids

HAND_URDF = os.path.join(os.path.dirname(__file__), "data", "energy_hand", "hand.urdf")  # one mesh shape (tip.obj)
SPEC = dict(palm_link="palm", approach_axis=[0, 0, 1], palm_offset=[0.01, 0.05],
            contact_links=["palm", "finger_a", "finger_b", "finger_b_tip"],
            open_pose=dict(a_joint=0.0, b_joint=0.0, tip_joint=0.0, slide_joint=0.0),
            closed_pose=dict(a_joint=-0.4, b_joint=0.4, tip_joint=0.0, slide_joint=0.01))


def _mesh_inputs(hand):
    shapes = hand.description.shapes
    return shapes, hand_grids.shape_meshes(shapes, "cpu")


def test_grids_are_cached_by_mesh_and_settings(tmp_path, monkeypatch):
    monkeypatch.setenv("WARPGRASP_FIELD_CACHE", str(tmp_path))
    hand = warpgrasp.load_hand(HAND_URDF, spec=SPEC, device="cpu")
    files = sorted(tmp_path.glob("hand-grid-*.npy"))
    assert len(files) == sum(s.kind == "mesh" for s in hand.description.shapes) == 1
    built = hand.shapes.grid_values.numpy()
    assert np.isfinite(built).all() and np.allclose(np.linalg.norm(built[:, 1:], axis=1), 1.0, atol=1e-4)
    np.testing.assert_array_equal(np.load(files[0]), built)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporaries left

    # a second load reads the file: a marked copy comes back as written
    marked = built.copy()
    marked[:, 0] += 1.0
    np.save(files[0], marked)
    again = warpgrasp.load_hand(HAND_URDF, spec=SPEC, device="cpu")
    np.testing.assert_array_equal(again.shapes.grid_values.numpy(), marked)

    # a damaged file is rebuilt and rewritten
    files[0].write_bytes(b"not a grid")
    rebuilt = warpgrasp.load_hand(HAND_URDF, spec=SPEC, device="cpu")
    np.testing.assert_array_equal(rebuilt.shapes.grid_values.numpy(), built)
    np.testing.assert_array_equal(np.load(files[0]), built)

    # other settings, another file; no cache, no file
    shapes, meshes = _mesh_inputs(hand)
    coarse = hand_grids.mesh_shape_grids(shapes, meshes, "cpu", spacing=0.004)
    assert len(list(tmp_path.glob("hand-grid-*.npy"))) == 2
    assert len(coarse["grid_values"]) < len(built)
    shifted = hand_grids.mesh_shape_grids(shapes, meshes, "cpu", band=0.0152)  # the origin moves by 0.2 mm
    assert len(list(tmp_path.glob("hand-grid-*.npy"))) == 3
    assert not np.allclose(shifted["shape_grid_origin"].numpy(), hand.shapes.shape_grid_origin.numpy())
    hand_grids.mesh_shape_grids(shapes, meshes, "cpu", spacing=0.003, cache=False)
    assert len(list(tmp_path.glob("hand-grid-*.npy"))) == 3


def test_threaded_build_equals_one_launch(tmp_path):
    hand = warpgrasp.load_hand(HAND_URDF, spec=SPEC, device="cpu", mesh_grids=False)
    shapes, meshes = _mesh_inputs(hand)
    one = hand_grids.mesh_shape_grids(shapes, meshes, "cpu", cache=False, threads=1)["grid_values"].numpy()
    three = hand_grids.mesh_shape_grids(shapes, meshes, "cpu", cache=False, threads=3)["grid_values"].numpy()
    np.testing.assert_array_equal(one, three)
    # and the grid holds the mesh's signed distance: nodes on the mesh's far side of the box are outside, > 0
    assert one[:, 0].max() > 0.01 and one[:, 0].min() < 0.0
