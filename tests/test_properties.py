"""Property tests (hypothesis): FK of random kinematic trees, finite energies, barrier slopes, joint limits.

Example counts are small (the CPU is shared); each property still sees a spread of trees / poses / seeds, and
hypothesis keeps the failing examples it finds in .hypothesis/ for the next run.
"""

import functools
import warnings

import numpy as np
import pytest
import warp as wp
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import warpgrasp as wg
from warpgrasp.hand_geometry import link_fk_numpy
from warpgrasp.rotations import r6_to_matrix

SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
                derandomize=False)

finite = functools.partial(st.floats, allow_nan=False, allow_infinity=False)


@functools.lru_cache(maxsize=None)
def shipped(hand_name, obj_name="cube"):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return wg.load_hand(hand_name, device="cpu"), wg.load_object(obj_name, device="cpu")


# ------------------------------------------------------------------------------------------- random trees

def _vec(lo, hi):
    return st.tuples(finite(lo, hi), finite(lo, hi), finite(lo, hi))


@st.composite
def kinematic_trees(draw):
    """(urdf text, number of links): a random tree of 2-6 box links; revolute, continuous, prismatic, fixed
    joints with random origins and axes, some of them mimicking an earlier independent joint."""
    n = draw(st.integers(2, 6))
    joints, independent = [], []
    for i in range(1, n):
        parent = draw(st.integers(0, i - 1))
        kind = draw(st.sampled_from(["revolute", "continuous", "prismatic", "fixed"]))
        if i == n - 1 and not independent and kind == "fixed":
            kind = "revolute"  # a hand needs a movable joint
        axis = draw(_vec(-1, 1).filter(lambda a: np.linalg.norm(a) > 0.1))
        lo = draw(finite(-2.5, 1.0))
        hi = lo + draw(finite(0.05, 2.5))
        if kind == "prismatic":
            lo, hi = 0.02 * lo, 0.02 * hi
        j = {"name": f"j{i}", "type": kind, "parent": f"l{parent}", "child": f"l{i}", "xyz": draw(_vec(-0.08, 0.08)),
             "rpy": draw(_vec(-np.pi, np.pi)), "axis": axis, "lower": lo, "upper": hi}
        if kind != "fixed" and independent and draw(st.booleans()):
            j["mimic"] = (draw(st.sampled_from(independent)), draw(finite(-2, 2)), draw(finite(-0.2, 0.2)))
        elif kind != "fixed":
            independent.append(j["name"])
        joints.append(j)
    assume(independent)
    f = lambda v: " ".join(f"{x:.9g}" for x in v)  # noqa: E731
    body = [f'<link name="l{i}"><collision><geometry><box size="0.02 0.015 0.03"/></geometry></collision></link>'
            for i in range(n)]
    for j in joints:
        limit = "" if j["type"] in ("fixed", "continuous") else (
            f'<limit lower="{j["lower"]:.9g}" upper="{j["upper"]:.9g}" effort="1" velocity="1"/>')
        mimic = "" if "mimic" not in j else (
            f'<mimic joint="{j["mimic"][0]}" multiplier="{j["mimic"][1]:.9g}" offset="{j["mimic"][2]:.9g}"/>')
        body.append(f'<joint name="{j["name"]}" type="{j["type"]}"><parent link="{j["parent"]}"/>'
                    f'<child link="{j["child"]}"/><origin xyz="{f(j["xyz"])}" rpy="{f(j["rpy"])}"/>'
                    f'<axis xyz="{f(j["axis"])}"/>{limit}{mimic}</joint>')
    return f'<robot name="random">{"".join(body)}</robot>', n


@settings(max_examples=25, **SETTINGS)
@given(tree=kinematic_trees(), data=st.data())
def test_fk_of_random_trees_matches_numpy_reference(tmp_path, tree, data):
    text, n = tree
    path = tmp_path / "random.urdf"
    path.write_text(text)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        hand = wg.load_hand(str(path), device="cpu")
    assert hand.link_count == n
    lo = np.where(np.isfinite(hand.dof_lower), hand.dof_lower, -np.pi)
    hi = np.where(np.isfinite(hand.dof_upper), hand.dof_upper, np.pi)
    u = np.array(data.draw(st.lists(finite(0, 1), min_size=hand.dof, max_size=hand.dof)))
    q = lo + u * (hi - lo)
    r6 = np.array(data.draw(st.tuples(*[finite(-1, 1)] * 6)))
    assume(np.linalg.norm(np.cross(r6[:3], r6[3:])) > 0.05 and np.linalg.norm(r6[:3]) > 0.05)
    t = np.array(data.draw(_vec(-0.5, 0.5)))
    pose = np.concatenate([t, r6, q])[None]
    link_rot, link_pos = wg.forward_kinematics(hand, wp.array(pose.astype(np.float32), dtype=float, device="cpu"))
    R_ref, t_ref = link_fk_numpy(hand.description, hand.dof_names, q, r6_to_matrix(r6[None])[0], t)
    np.testing.assert_allclose(link_rot.numpy()[0], R_ref, atol=2e-5)
    np.testing.assert_allclose(link_pos.numpy()[0], t_ref, atol=2e-5)


# ----------------------------------------------------------------------------------------------- energies

def _poses(dof, lo, hi):
    """Any finite pose: wrist anywhere within 2 m (deep inside the object included), any non-degenerate r6,
    joints up to 0.5 past their limits."""
    row = st.tuples(_vec(-2.0, 2.0), st.tuples(*[finite(-3, 3)] * 6),
                    st.tuples(*[finite(float(a) - 0.5, float(b) + 0.5) for a, b in zip(lo, hi)]))
    return st.lists(row, min_size=1, max_size=4)


@pytest.mark.parametrize("hand_name", ["parallel_jaw", "barrett"])
def test_energies_are_finite_for_any_finite_pose(hand_name):
    hand, obj = shipped(hand_name)
    lo = np.where(np.isfinite(hand.dof_lower), hand.dof_lower, -np.pi)
    hi = np.where(np.isfinite(hand.dof_upper), hand.dof_upper, np.pi)

    @settings(max_examples=20, **SETTINGS)
    @given(rows=_poses(hand.dof, lo, hi), near=st.booleans())
    def check(rows, near):
        pose = np.array([np.concatenate([np.asarray(t) * (0.05 if near else 1.0), r6, q]) for t, r6, q in rows])
        r6 = pose[:, 3:9]
        n1, n2 = np.linalg.norm(r6[:, :3], axis=1), np.linalg.norm(r6[:, 3:], axis=1)
        cross = np.linalg.norm(np.cross(r6[:, :3], r6[:, 3:]), axis=1)
        assume(np.all(n1 > 1e-3) and np.all(n2 > 1e-3) and np.all(cross > 1e-3 * n1 * n2))  # else check_pose refuses
        total, terms = wg.evaluate_energy(hand, obj, pose)
        assert np.all(np.isfinite(total)), (pose, total)
        for name, v in terms.items():
            assert np.all(np.isfinite(v)), (name, pose, v)
            assert np.all(v >= 0), (name, v)

    check()


# ------------------------------------------------------------------------------------------------ barrier

@settings(max_examples=30, **SETTINGS)
@given(d_hat=finite(1e-4, 0.05), fractions=st.lists(finite(-200.0, 0.999), min_size=1, max_size=32))
def test_barrier_gradient_points_out_of_penetration(d_hat, fractions):
    """For any d < d_hat (penetration d < 0 included) the barrier is finite, positive and its slope negative:
    descending it increases d, i.e. pushes the point out of (or away from) the object."""
    from warpgrasp.kernels.barriers import barrier_kernel

    d = wp.array(np.asarray(fractions, dtype=np.float32) * np.float32(d_hat), dtype=float, device="cpu",
                 requires_grad=True)
    out = wp.zeros(len(fractions), dtype=float, device="cpu", requires_grad=True)
    tape = wp.Tape()
    with tape:
        wp.launch(barrier_kernel, dim=len(fractions), inputs=[d, float(d_hat)], outputs=[out], device="cpu")
    tape.backward(grads={out: wp.ones(len(fractions), dtype=float, device="cpu")})
    value, slope = out.numpy(), d.grad.numpy()
    assert np.all(np.isfinite(value)) and np.all(np.isfinite(slope))
    assert np.all(value > 0), value
    assert np.all(slope < 0), list(zip(d.numpy(), slope))
    # monotone: deeper is never cheaper
    order = np.argsort(d.numpy())
    assert np.all(np.diff(value[order]) <= 1e-6 * np.maximum(value[order][:-1], 1e-12))


# ------------------------------------------------------------------------------------------ planner limits

@settings(max_examples=6, **SETTINGS)
@given(seed=st.integers(0, 2**31 - 1), num=st.integers(1, 3), hand_name=st.sampled_from(["parallel_jaw", "barrett"]),
       obj_name=st.sampled_from(["cube", "can"]))
def test_planner_output_within_joint_limits(seed, num, hand_name, obj_name):
    hand, obj = shipped(hand_name, obj_name)
    g = wg.plan(hand, obj, num, seed=seed, options=wg.PlanOptions(outer_steps=2, inner_steps=3, lr_joint=0.5))
    lo, hi = hand.dof_lower - 1e-6, hand.dof_upper + 1e-6
    for name, arr in (("pose", g.pose), ("squeeze", g.squeeze), ("pregrasp", g.pregrasp)):
        assert np.all(np.isfinite(arr)), name
        assert np.all(arr[:, 9:] >= lo) and np.all(arr[:, 9:] <= hi), (name, arr[:, 9:], hand.dof_lower, hand.dof_upper)
    R = r6_to_matrix(g.pose[:, 3:9])
    np.testing.assert_allclose(np.einsum("bji,bjk->bik", R, R), np.broadcast_to(np.eye(3), R.shape), atol=1e-4)
