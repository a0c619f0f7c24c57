"""The shipped hand descriptions (hands/<name>/hand.urdf + spec.yaml), checked with yourdfpy only.

FK reference values come from tests/data/fk_checks/<name>.json, written by tools/make_hands.py from the
fact sheets (fingertip link origins in the URDF's root frame at three poses, computed by yourdfpy on the
source models).
"""

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
import yourdfpy

ROOT = Path(__file__).resolve().parents[1]
HANDS = ["parallel_jaw", "barrett", "schunk_svh", "allegro", "shadow", "robotiq3f", "ezgripper", "leap"]
SPEC_KEYS = {"description", "palm_link", "approach_axis", "palm_offset", "open_pose", "closed_pose",
             "contact_links", "surface_samples_per_link", "collision_exceptions", "barrier"}
OPTIONAL_SPEC_KEYS = {"seed_spread", "seed_narrow_roll"}  # only where measurement chose a value for that hand
FK_TOL = 1e-6  # m

# yourdfpy 0.0.60 calls trimesh's deprecated Scene.dump while building the scene graph
pytestmark = pytest.mark.filterwarnings("ignore:.*Scene.dump:DeprecationWarning")


def load_urdf(hand):
    return yourdfpy.URDF.load(str(ROOT / "hands" / hand / "hand.urdf"), build_scene_graph=True,
                              build_collision_scene_graph=True, load_meshes=False, load_collision_meshes=False)


def load_spec(hand):
    return yaml.safe_load((ROOT / "hands" / hand / "spec.yaml").read_text())


def load_checks(hand):
    return json.loads((ROOT / "tests" / "data" / "fk_checks" / f"{hand}.json").read_text())


def tip_positions(urdf, cfg, tips):
    urdf.update_cfg({k: float(v) for k, v in cfg.items()})
    return np.array([urdf.get_transform(t, urdf.base_link)[:3, 3] for t in tips])


@pytest.mark.parametrize("hand", HANDS)
def test_urdf_and_spec_agree(hand):
    urdf = load_urdf(hand)
    spec = load_spec(hand)
    assert SPEC_KEYS <= set(spec) <= SPEC_KEYS | OPTIONAL_SPEC_KEYS
    assert (ROOT / "hands" / hand / spec["description"]).resolve() == ROOT / "hands" / hand / "hand.urdf"

    links = set(urdf.link_map)
    with_geometry = {n for n, link in urdf.link_map.items() if link.collisions}
    assert spec["palm_link"] in with_geometry
    assert spec["contact_links"] and set(spec["contact_links"]) <= with_geometry
    assert spec["palm_link"] in spec["contact_links"]
    for pair in spec["collision_exceptions"]:
        assert len(pair) == 2 and set(pair) <= links, pair

    axis = np.asarray(spec["approach_axis"], float)
    assert axis.shape == (3,) and abs(np.linalg.norm(axis) - 1.0) < 1e-3
    lo, hi = spec["palm_offset"]
    assert 0.0 <= lo < hi <= 0.3
    assert 16 <= spec["surface_samples_per_link"] <= 64
    assert set(spec["barrier"]) == {"object_threshold", "self_threshold"}

    independent = set(urdf.actuated_joint_names)  # yourdfpy: non-fixed, non-mimic
    for key in ("open_pose", "closed_pose"):
        pose = spec[key]
        assert set(pose) == independent, f"{key} must list every independent joint"
        for name, value in pose.items():
            limit = urdf.joint_map[name].limit
            assert limit.lower <= value <= limit.upper, f"{key}[{name}] = {value} outside limits"

    for name, link in urdf.link_map.items():
        inertial = link.inertial
        assert inertial is not None and inertial.mass > 0, name
        assert np.all(np.linalg.eigvalsh(inertial.inertia) > 0), name


@pytest.mark.parametrize("hand", HANDS)
def test_fk_matches_fact_sheet(hand):
    urdf = load_urdf(hand)
    checks = load_checks(hand)
    assert urdf.base_link == checks["root_link"]
    for pose_name, pose in checks["poses"].items():
        assert set(pose["q"]) == set(urdf.actuated_joint_names), pose_name
        tips = list(pose["fingertip_pos"])
        got = tip_positions(urdf, pose["q"], tips)
        want = np.array([pose["fingertip_pos"][t] for t in tips])
        err = np.abs(got - want).max()
        assert err < FK_TOL, f"{hand} {pose_name}: fingertip error {err:.2e} m"


@pytest.mark.parametrize("hand", HANDS)
def test_closed_pose_closes(hand):
    urdf = load_urdf(hand)
    spec = load_spec(hand)
    tips = list(load_checks(hand)["poses"]["zero"]["fingertip_pos"])

    def spread(cfg):
        p = tip_positions(urdf, cfg, tips)
        return np.linalg.norm(p - p.mean(axis=0), axis=1).mean()

    opened, closed = spread(spec["open_pose"]), spread(spec["closed_pose"])
    assert closed < 0.75 * opened, f"{hand}: tip spread open {opened:.4f} m, closed {closed:.4f} m"
    if hand == "parallel_jaw":
        gap = lambda cfg: np.linalg.norm(np.subtract(*tip_positions(urdf, cfg, tips)))  # noqa: E731
        assert gap(spec["open_pose"]) > 0.07 and gap(spec["closed_pose"]) < 1e-6
