"""The validity rule (issue 16): the wrench test against analytic contact sets and a reference LP, finger
membership from the kinematic tree, and the legacy rule reproducible through options."""

import warnings

import numpy as np
import pytest

import warpgrasp as wg
from warpgrasp.checks import contact_wrench_resistance, is_valid, joint_chains
from warpgrasp.options import LEGACY_CHECK

R = 0.03  # m, contact radius of the analytic cases
X = np.array([1.0, 0.0, 0.0])
Y = np.array([0.0, 1.0, 0.0])
Z = np.array([0.0, 0.0, 1.0])


def resistance(points, normals, **kw):
    return float(contact_wrench_resistance(np.asarray(points, float), np.asarray(normals, float), **kw)[0])


def test_an_antipodal_pinch_resists_all_six_pushes():
    assert resistance([-R * X, R * X], [-X, X]) == pytest.approx(1.0, abs=1e-3)


def test_one_contact_or_two_on_one_side_resist_nothing_fully():
    assert resistance([-R * X], [-X]) < 0.5
    assert resistance([-R * X + 0.01 * Y, -R * X - 0.01 * Y], [-X, -X]) < 0.5


def test_a_four_contact_cage_resists_all_six():
    tetra = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]) / np.sqrt(3)
    assert resistance(R * tetra, tetra) == pytest.approx(1.0, abs=1e-3)
    square = np.array([X, -X, Y, -Y])  # in one plane: the out-of-plane pushes are held by friction
    assert resistance(R * square, square) == pytest.approx(1.0, abs=1e-3)


def test_torsional_friction_holds_an_off_centre_pinch():
    # the pinch axis misses the centre of mass by 2 cm: a push along y twists the object about the axis
    pts = [-R * X + 0.02 * Z, R * X + 0.02 * Z]
    assert resistance(pts, [-X, X], torsional_friction=0.02) == pytest.approx(1.0, abs=1e-3)
    assert resistance(pts, [-X, X], torsional_friction=0.0) < 0.9


def test_friction_below_the_cone_angle_drops_a_wedge():
    # two contacts whose normals lean 40 deg off the line between them: outside mu = 0.6's cone (31 deg), the
    # pinch squeezes the object out; inside mu = 1.0's (45 deg) it holds
    a = np.deg2rad(40.0)
    n1, n2 = np.array([-np.cos(a), 0.0, np.sin(a)]), np.array([np.cos(a), 0.0, np.sin(a)])
    assert resistance([-R * X, R * X], [n1, n2], friction=0.6) < 0.95
    assert resistance([-R * X, R * X], [n1, n2], friction=1.0, sweeps=300) == pytest.approx(1.0, abs=1e-2)


def _lp_resists(points, normals, mu, mu_t, edges=8):
    """Reference: scipy's LP says whether a non-negative mix of the same linearised cones balances each push."""
    from scipy.optimize import linprog

    cols = []
    for p, n in zip(points, normals):
        u = np.cross(n, X if abs(n[0]) < 0.9 else Y)
        u /= np.linalg.norm(u)
        v = np.cross(n, u)
        for k in range(edges):
            t = 2 * np.pi * k / edges
            f = -n + mu * (np.cos(t) * u + np.sin(t) * v)
            cols.append(np.concatenate([f, np.cross(p, f)]))
        for s in (1.0, -1.0):
            cols.append(np.concatenate([-n, np.cross(p, -n) - s * mu_t * n]))
    G = np.array(cols).T
    out = []
    for d in np.concatenate([np.eye(3), -np.eye(3)]):
        w = np.concatenate([d, np.zeros(3)])
        res = linprog(np.zeros(G.shape[1]), A_eq=G, b_eq=-w, bounds=(0, None), method="highs")
        out.append(res.status == 0)
    return all(out)


def test_verdicts_match_a_reference_lp_on_random_contact_sets():
    pytest.importorskip("scipy")
    rng = np.random.default_rng(0)
    agree, false_accepts, cases = 0, 0, 60
    for _ in range(cases):
        c = rng.integers(2, 5)
        n = rng.normal(size=(c, 3))
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        p = R * n + rng.normal(scale=0.005, size=(c, 3))
        ours = resistance(p, n, length=0.05, sweeps=300) >= 0.95
        lp = _lp_resists(p, n, 0.6, 0.02)
        agree += ours == lp
        false_accepts += ours and not lp
    # measured: 55/60 at 300 sweeps; every disagreement is a set the LP can hold only with large internal forces
    # that coordinate descent has not reached (conservative), none the other way
    assert false_accepts == 0
    assert agree >= 0.9 * cases, f"{agree}/{cases}"


def _load(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return wg.load_hand(name, device="cpu")


@pytest.mark.parametrize("name,fingers", [("parallel_jaw", 2), ("barrett", 3), ("allegro", 4), ("shadow", 5),
                                          ("leap", 4), ("schunk_svh", 5)])
def test_fingers_are_the_branches_below_the_palm(name, fingers):
    hand = _load(name)
    assert hand.finger_count == fingers
    assert hand.link_finger[hand.palm_link] == -1
    for link, f in enumerate(hand.link_finger):  # a finger's links form one chain below the palm
        if f >= 0 and hand.link_parent[link] >= 0 and hand.link_finger[hand.link_parent[link]] >= 0:
            assert hand.link_finger[hand.link_parent[link]] == f


def test_joint_chains_walk_to_the_root():
    hand = _load("barrett")
    chains = joint_chains(hand)
    tip = hand.link_names.index("finger_1_dist_link")
    joints = [hand.joint_names[j] for j in chains[tip] if j >= 0]
    assert joints == ["finger_1_dist_joint", "finger_1_med_joint", "finger_1_prox_joint"]
    assert np.all(chains[hand.palm_link] == -1)


def test_the_legacy_rule_is_reproducible_through_options():
    opt = wg.PlanOptions(**LEGACY_CHECK)
    chk = {"penetration_mm": np.array([0.5, 0.5]), "self_penetration_mm": np.zeros(2),
           "contact_count": np.array([2, 1]), "opposition": np.array([0.9, 0.9]),
           "contact_fingers": np.array([0, 0]), "hand_fingers": np.array([3, 3]),
           "wrench_resistance": np.zeros(2), "approach_penetration_mm": np.array([50.0, 50.0])}
    np.testing.assert_array_equal(is_valid(chk, opt), [True, False])
    assert not is_valid(chk, wg.PlanOptions()).any()  # no fingers, no wrench resistance


def test_a_planned_jaw_grasp_is_judged_by_the_wrench_test():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        hand, obj = wg.load_hand("parallel_jaw", device="cpu"), wg.load_object("box", device="cpu")
    g = wg.plan(hand, obj, 12, seed=0, options=wg.PlanOptions(outer_steps=12, inner_steps=10))
    w = g.terms["wrench_resistance"]
    assert np.all((w >= 0) & (w <= 1))
    assert g.valid.any()
    assert np.all(w[g.valid] >= wg.PlanOptions().min_wrench_resistance)
    assert np.all(g.terms["contact_fingers"][g.valid] == 2)  # both fingers touch the box


def test_measure_without_depths_keeps_the_contacts():
    """measure(depths=False), as the squeeze refinement's scan calls it: the same contacts as with the penetration
    queries, and NaN penetrations and wrench scores (never a made-up 0); measure(contacts=False), as depenetration
    calls it: the same depths, NaN / -1 contact fields."""
    from warpgrasp.checks import measure

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        hand = wg.load_hand("parallel_jaw", device="cpu")
        cube = wg.load_object("cube", device="cpu")
    q = [0.025, 0.030, 0.010]  # touching, 5 mm off, sunk 1.5 cm
    pose = np.array([[0.0, 0.0, -0.1034, 1, 0, 0, 0, 1, 0, x] for x in q])
    opt = wg.PlanOptions()
    full, fast = measure(hand, cube, pose, opt), measure(hand, cube, pose, opt, depths=False)
    for k in ("contact_count", "contact_fingers", "touching_fingers", "opposition"):
        np.testing.assert_array_equal(full[k], fast[k], err_msg=k)
    for k in ("penetration_mm", "self_penetration_mm", "wrench_resistance"):
        assert np.all(np.isnan(fast[k])), k
    depths = measure(hand, cube, pose, opt, contacts=False)
    for k in ("penetration_mm", "self_penetration_mm"):
        np.testing.assert_array_equal(full[k], depths[k], err_msg=k)
    assert np.all(np.isnan(depths["opposition"])) and np.all(np.isnan(depths["wrench_resistance"]))
    assert np.all(depths["contact_count"] == -1) and np.all(depths["touching_fingers"] == -1)
    assert full["wrench_resistance"][0] > 0.5 and full["contact_count"][0] == 2
    assert full["penetration_mm"][2] > 10.0 and full["penetration_mm"][1] == 0.0
