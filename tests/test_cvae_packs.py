"""Contact-map packs: several training sets merge by object name, a pack round-trips (maps to float16 precision),
and a conflicting object or a foreign file is a clear error."""

import numpy as np
import pytest

pytest.importorskip("torch")

from warpgrasp.cvae.data import ContactMapData  # noqa: E402
from warpgrasp.cvae.model import CVAEError  # noqa: E402
from warpgrasp.cvae.packs import load_pack, load_training_data, merge_data, save_pack  # noqa: E402


def _data(rng, names, k, hand, width):
    M, N = len(names), 64
    pts = np.stack([rng.normal(size=(N, 3)) * 0.03 + i for i in range(M)])
    nrm = rng.normal(size=(M, N, 3))
    nrm /= np.linalg.norm(nrm, axis=-1, keepdims=True)
    idx = rng.integers(0, M, k)
    return ContactMapData.from_arrays(pts, nrm, rng.random((k, N)), idx, names, [hand] * k,
                                      rng.normal(size=(k, width)))


def test_merge_save_load(tmp_path, rng):
    a = _data(rng, ["o0", "o1"], 5, "barrett", 13)
    b = _data(np.random.default_rng(1234), ["o0", "o1"], 3, "shadow", 31)  # same seed: the same object samples
    b = ContactMapData.from_arrays(b.points[[1]], b.normals[[1]], b.maps, np.zeros(3, int), ["o1"], b.hands, b.poses)
    b.points[0] = a.points[1]
    b.normals[0] = a.normals[1]
    m = merge_data([a, b])
    assert m.object_names == ["o0", "o1"] and len(m) == 8
    assert [m.object_names[i] for i in m.object_index[5:]] == ["o1"] * 3
    assert m.poses.shape == (8, 31) and np.isnan(m.poses[:5, 13:]).all() and np.array_equal(m.poses[5:], b.poses)
    path = str(tmp_path / "maps.npz")
    save_pack(m, path)
    back = load_pack(path)
    assert np.abs(back.maps - m.maps).max() < 5e-4
    assert back.hands == m.hands and np.array_equal(back.object_index, m.object_index)
    assert np.array_equal(back.points, m.points)
    both = load_training_data(f"{path},{path}")
    assert len(both) == 16 and both.num_objects == 2


def test_conflicts_are_errors(tmp_path, rng):
    a = _data(rng, ["o0"], 2, "barrett", 13)
    b = _data(rng, ["o0"], 2, "barrett", 13)  # other samples under the same name
    with pytest.raises(CVAEError, match="different surface samples"):
        merge_data([a, b])
    bad = tmp_path / "x.npz"
    np.savez(bad, maps=np.zeros((1, 3)))
    with pytest.raises(CVAEError, match="not a contact-map pack"):
        load_pack(str(bad))
    with pytest.raises(CVAEError, match="does not exist"):
        load_pack(str(tmp_path / "missing.npz"))
