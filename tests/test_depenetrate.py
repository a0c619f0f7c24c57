"""warpgrasp.depenetrate on hand-built jaw grasps on the 5 cm cube (layout as in tests/test_validate.py): pads sunk
3 mm into the +-y faces open just enough; a palm pressed 2 mm into the cube with the fingers wide open (opening
cannot help) retreats against the approach axis; grasps within the limits stay bit for bit."""

import numpy as np
import pytest

import warpgrasp as wg
from warpgrasp.checks import measure
from warpgrasp.depenetrate import depenetrate, violation

TCP_Z = 0.1034
HALF = 0.025
PALM_DZ = 0.0142  # wrist moved this far along +z (approach) from the centred grasp: palm ~2 mm into the cube


def pose(q=HALF, dz=0.0):
    return np.array([0.0, 0.0, -TCP_Z + dz, 1, 0, 0, 0, 1, 0, q])


@pytest.fixture(scope="module")
def cases(jaw, cube):
    P = np.stack([pose(), pose(q=HALF - 0.003), pose(q=0.04, dz=PALM_DZ)])
    opt = wg.PlanOptions()
    return P, depenetrate(jaw, cube, P, opt), opt


def test_grasps_over_the_limit_are_backed_out(jaw, cube, cases):
    P, Q, opt = cases
    before, after = measure(jaw, cube, P, opt), measure(jaw, cube, Q, opt)
    assert before["penetration_mm"][1] == pytest.approx(3.0, abs=0.1)
    assert 1.5 < before["penetration_mm"][2] < 2.5
    assert np.all(after["penetration_mm"] <= opt.max_penetration_mm)
    assert np.array_equal(Q[0], P[0])  # within the limits: untouched


def test_smallest_step_that_fits(jaw, cube, cases):
    P, Q, opt = cases
    # sunk pads: the finger opened (wrist unchanged) by one of the 5 steps of 15% toward open, and the step before
    # it would still be over the limit
    assert np.array_equal(Q[1, :9], P[1, :9])
    frac = (Q[1, 9] - P[1, 9]) / (jaw.open_q[0] - P[1, 9])
    k = int(round(frac / 0.03))
    assert frac == pytest.approx(0.03 * k) and 1 <= k <= 5
    smaller = P[1:2].copy()
    smaller[0, 9] += 0.03 * (k - 1) * (jaw.open_q[0] - P[1, 9])
    assert violation(measure(jaw, cube, smaller, opt), opt)[0] > 1.0
    # palm: fingers already open, so the wrist retreated along -z (the approach axis) by at most 3 mm
    assert Q[2, 9] == P[2, 9] and np.array_equal(Q[2, 3:9], P[2, 3:9])
    back = P[2, 2] - Q[2, 2]
    assert 0 < back <= 0.003 + 1e-9 and np.allclose(Q[2, :2], P[2, :2])


def test_off_means_unchanged(jaw, cube, cases):
    P, _, opt = cases
    assert np.array_equal(depenetrate(jaw, cube, P, opt.replace(depenetrate_steps=0)), P)
