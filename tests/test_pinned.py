"""The search-engine refactor changed no result: the same seeds give the same grasps on CPU as the code before
it (commit 9e19c19, recorded by tests/data/make_pinned.py into tests/data/pinned.npz) for plan (a primitive hand,
a 22-DOF hand, a third-party mesh hand), refine, plan_in_scene, fit_contact_map, the MALA sampler,
evaluate_energy and final_check. A change that means to move results (a new term, new defaults) re-records the
file with make_pinned.py on the new code and says so in its commit."""

import importlib.util
import os
import warnings

import numpy as np
import pytest

from conftest import panda_urdf

HERE = os.path.dirname(os.path.abspath(__file__))


@pytest.fixture(scope="module")
def now():
    if panda_urdf() is None:
        pytest.skip("pybullet_data (panda URDF) not installed")
    spec = importlib.util.spec_from_file_location("make_pinned", os.path.join(HERE, "data", "make_pinned.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return module.record()


PINNED = np.load(os.path.join(HERE, "data", "pinned.npz"))


@pytest.mark.parametrize("key", sorted(PINNED.files))
def test_same_result_as_before_the_refactor(now, key):
    want = PINNED[key]
    got = np.asarray(now[key])
    assert got.shape == want.shape, key
    if want.dtype == bool or np.issubdtype(want.dtype, np.integer):
        np.testing.assert_array_equal(got, want, err_msg=key)
    else:
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6, err_msg=key)
