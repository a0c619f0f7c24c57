"""The finishing step that fitted grasps share with planned ones: the squeeze refinement at the end of
fit_contact_map (issue 18)."""

import numpy as np
import pytest

import warpgrasp as wg
from warpgrasp.errors import OptionsError
from warpgrasp.gendex import FitOptions
from warpgrasp.gendex.fit import fit_check_options
from warpgrasp.pregrasp import pregrasp_poses, squeeze_poses
from warpgrasp.squeeze_force import squeeze_targets


@pytest.mark.parametrize("mode", ["fraction", "force"])
def test_fit_closes_a_hovering_jaw_onto_the_cube(jaw, cube, mode):
    grasp = wg.plan(jaw, cube, 4, seed=0)
    touching = grasp.pose[np.argmax(grasp.contact_count)][None]
    assert grasp.contact_count.max() >= 2
    target = wg.contact_map(jaw, cube, touching)
    hover = touching.copy()
    hover[0, 9] = min(hover[0, 9] + 0.008, jaw.dof_upper[0])  # 8 mm open: no finger within the fit's 5 mm
    opt = FitOptions(squeeze_mode=mode)
    kw = dict(start_poses=hover, num_starts=1, steps=0)  # the fit returns its start: only the finishing acts
    raw = wg.fit_contact_map(jaw, cube, target, options=opt.replace(squeeze_refine_steps=0), **kw)
    done = wg.fit_contact_map(jaw, cube, target, options=opt, **kw)
    popt = fit_check_options(opt)
    np.testing.assert_allclose(raw.pose, hover, atol=1e-6)  # (float32 on the device)
    assert raw.contact_count[0] <= 1  # at most the palm
    # the finishing squeeze closes the jaw until both fingers touch, without pushing in
    assert done.pose[0, 9] < hover[0, 9] - 0.002
    assert done.contact_count[0] >= raw.contact_count[0] + 2  # both fingers
    assert done.penetration_mm[0] <= popt.squeeze_refine_penetration_mm + 1e-6
    np.testing.assert_allclose(done.pose[:, :9], hover[:, :9], atol=1e-6)  # the wrist stays
    # pregrasp and squeeze poses belong to the finished pose
    np.testing.assert_allclose(done.pregrasp, pregrasp_poses(jaw, done.pose, popt))
    assert popt.squeeze_mode == mode
    np.testing.assert_allclose(done.squeeze, squeeze_targets(jaw, cube, done.pose, popt))
    fraction = squeeze_poses(jaw, done.pose, popt)
    if mode == "fraction":
        np.testing.assert_allclose(done.squeeze, fraction)
    else:  # both fingers touch: the target asks each for the balanced force, not 15% of the way to closed
        assert np.abs(done.squeeze[0, 9:] - fraction[0, 9:]).max() > 1e-4


def test_unknown_fit_squeeze_mode_is_refused():
    with pytest.raises(OptionsError, match="squeeze_mode"):
        FitOptions(squeeze_mode="tight")


@pytest.mark.parametrize("steps", [-1, 2.5])
def test_the_finishing_squeeze_takes_a_whole_number_of_steps(steps):
    with pytest.raises(OptionsError, match="squeeze_refine_steps"):
        FitOptions(squeeze_refine_steps=steps)
