#!/usr/bin/env python3
"""Generate warpgrasp's shipped hand URDFs from the kinematic fact sheets.

    python tools/make_hands.py [FACTS_DIR]      # default: ../shared/hands

For every hand in HANDS this writes

* hands/<name>/hand.urdf: kinematics copied exactly from the fact sheet's joint
  table (names, types, origins, axes, limits, mimic); geometry is our own set of
  primitives (the sheet's ``collision_primitives`` where listed, else one box
  matching ``collision_bbox``), used for both <collision> and <visual>; a box
  inertia of the link bbox.
* tests/data/fk_checks/<name>.json: the sheet's three FK check poses (the
  independent joint values and the fingertip positions in our root frame), so
  the tests need no access to the fact sheets.

The hands' spec.yaml files are authored by hand; they are not generated here.
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

REPO = Path(__file__).resolve().parents[1]
HANDS = ["parallel_jaw", "barrett", "schunk_svh", "allegro", "shadow",
         "robotiq3f", "ezgripper", "leap"]

DEFAULT_MASS = 0.05         # kg, links with geometry but no mass in the facts
FRAME_MASS = 0.001          # kg, geometry-less frames (tips, TCPs) without a mass
FRAME_INERTIA_SIZE = 0.01   # m, box size used for the inertia of geometry-less links
EFFORT = {"revolute": 10.0, "prismatic": 20.0}      # N·m / N
VELOCITY = {"revolute": 2.0, "prismatic": 0.2}      # rad/s / m/s

# Re-rooting: hand -> (new root link, links dropped). Shadow ships rooted at the
# palm (22 DOF, as in DexGraspNet): world, forearm and the wrist go, and so do
# the fixed palm leaves ee_link and imu. FK checks are re-expressed in the palm.
REROOT = {
    "shadow": ("palm", {"world", "forearm", "wrist", "ee_link", "imu"}),
}

# Our own stand-ins for collision *meshes* on links that also list primitives
# (the primitives alone would leave out the mesh part). Sizes are read off the
# link's collision_bbox beyond what its primitives cover. Same string format as
# the fact sheets.
EXTRA_PRIMITIVES = {
    "barrett": {
        # base_link_cylinder.obj: the round palm body (r 45 mm, up to the finger
        # 1/2 prox joints at z 41.5 mm) and finger 3's fixed knuckle post and
        # barrel around its med joint axis (x), reaching z 91 mm.
        "base_link": ["cylinder r=0.045 length=0.0415 xyz=[0.0, 0.0, 0.02075] rpy=[0.0, 0.0, 0.0]",
                      "box size=[0.024, 0.03, 0.034] xyz=[0.0, -0.05, 0.058] rpy=[0.0, 0.0, 0.0]",
                      "cylinder r=0.015 length=0.026 xyz=[0.0, -0.05, 0.0754] rpy=[0.0, 1.5708, 0.0]"],
        # prox_link_cylinder.obj: knuckle barrel around the med joint axis.
        "finger_1_prox_link": ["cylinder r=0.014 length=0.026 xyz=[-0.05, 0.0, 0.034] rpy=[1.5708, 0.0, 0.0]"],
        "finger_2_prox_link": ["cylinder r=0.014 length=0.026 xyz=[-0.05, 0.0, 0.034] rpy=[1.5708, 0.0, 0.0]"],
    },
    "leap": {
        # white_tip.obj / white_tip_thumb.obj: the soft fingertip pads.
        **{f"fingertip{s}": ["box size=[0.0213, 0.036, 0.032] xyz=[-0.00063, -0.0321, 0.015] rpy=[0.0, 0.0, 0.0]"]
           for s in ("", "_2", "_3")},
        "thumb_fingertip": ["box size=[0.0213, 0.035, 0.03] xyz=[-0.00063, -0.0446, -0.014] rpy=[0.0, 0.0, 0.0]"],
    },
}

# Links whose geometry replaces the sheet's box entirely.
REPLACE_PRIMITIVES = {
    "robotiq3f": {
        # The source's link_0 collision origin repeats the palm joint origin (see
        # the sheet's notes) and floats the box ~6 cm off the link; we use the box
        # the sheet gives for the visual origin instead.
        f"finger_{f}_link_0": ["box size=[0.0431, 0.0445, 0.0308] xyz=[0.00475, 0.00795, 0.0] rpy=[0.0, 0.0, 0.0]"]
        for f in ("1", "2", "middle")
    },
}

COLOURS = {"palm": "0.35 0.35 0.38 1", "finger": "0.20 0.45 0.80 1",
           "tip": "0.95 0.55 0.15 1"}


# ----------------------------------------------------------------------------- maths
def rpy_matrix(rpy) -> np.ndarray:
    """URDF fixed-axis roll/pitch/yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def axis_angle(axis, q) -> np.ndarray:
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(q) * k + (1 - np.cos(q)) * k @ k


def joint_transform(j: dict, q: float) -> np.ndarray:
    """T_parent_child = Trans(xyz) R(rpy) M(q)."""
    t = np.eye(4)
    t[:3, :3] = rpy_matrix(j["origin_rpy"])
    t[:3, 3] = j["origin_xyz"]
    m = np.eye(4)
    if j["type"] in ("revolute", "continuous"):
        m[:3, :3] = axis_angle(j["axis"], q)
    elif j["type"] == "prismatic":
        m[:3, 3] = q * np.asarray(j["axis"], float)
    return t @ m


def link_pose(joints: list, link: str, q: dict) -> np.ndarray:
    """Pose of `link` in the sheet's root frame; q holds every non-fixed joint."""
    by_child = {j["child"]: j for j in joints}
    t = np.eye(4)
    while link in by_child:
        j = by_child[link]
        t = joint_transform(j, q.get(j["name"], 0.0)) @ t
        link = j["parent"]
    return t


# ------------------------------------------------------------------------ geometry
_PRIM = re.compile(r"^(box|cylinder|sphere)\s+(.*?)\s*xyz=\[(.*?)\]\s*rpy=\[(.*?)\]$")


def parse_primitive(text: str) -> dict:
    """'box size=[a, b, c] xyz=[..] rpy=[..]' (or cylinder r= length=, sphere r=)."""
    text = text.replace("(axis local z)", "")
    m = _PRIM.match(" ".join(text.split()))
    if not m:
        raise ValueError(f"unparsed primitive {text!r}")
    kind, params, xyz, rpy = m.groups()
    prim = {"kind": kind, "xyz": [float(v) for v in xyz.split(",")],
            "rpy": [float(v) for v in rpy.split(",")]}
    if kind == "box":
        prim["size"] = [float(v) for v in re.search(r"size=\[(.*?)\]", params).group(1).split(",")]
    else:
        prim["radius"] = float(re.search(r"r=([-\d.eE]+)", params).group(1))
        if kind == "cylinder":
            prim["length"] = float(re.search(r"length=([-\d.eE]+)", params).group(1))
    return prim


def bbox_box(bbox) -> dict:
    lo, hi = np.asarray(bbox[0]), np.asarray(bbox[1])
    return {"kind": "box", "size": list(hi - lo), "xyz": list((hi + lo) / 2), "rpy": [0.0, 0.0, 0.0]}


def primitive_bbox(prims: list) -> np.ndarray:
    """Axis-aligned bbox (2x3) of primitives (cylinders/spheres via their boxes)."""
    pts = []
    for p in prims:
        if p["kind"] == "box":
            half = np.asarray(p["size"]) / 2
        elif p["kind"] == "sphere":
            half = np.full(3, p["radius"])
        else:
            half = np.array([p["radius"], p["radius"], p["length"] / 2])
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
        pts.append(corners @ rpy_matrix(p["rpy"]).T + p["xyz"])
    pts = np.concatenate(pts)
    return np.array([pts.min(0), pts.max(0)])


def link_geometry(hand: str, name: str, facts: dict) -> tuple[list, object]:
    """(primitives, bbox for the inertia) of one link; ([], None) if geometry-less."""
    if name in REPLACE_PRIMITIVES.get(hand, {}):
        prims = [parse_primitive(s) for s in REPLACE_PRIMITIVES[hand][name]]
        return prims, primitive_bbox(prims)
    if facts.get("collision_bbox") is None:
        return [], None
    if facts.get("collision_primitives"):
        texts = facts["collision_primitives"] + EXTRA_PRIMITIVES.get(hand, {}).get(name, [])
        prims = [parse_primitive(s) for s in texts]
    else:
        prims = [bbox_box(facts["collision_bbox"])]
    return prims, np.asarray(facts["collision_bbox"])


# ----------------------------------------------------------------------------- URDF
def fmt(values) -> str:
    return " ".join(repr(float(v)) for v in values)


def geometry_xml(p: dict) -> str:
    if p["kind"] == "box":
        return f'<box size="{fmt(p["size"])}"/>'
    if p["kind"] == "sphere":
        return f'<sphere radius="{p["radius"]!r}"/>'
    return f'<cylinder radius="{p["radius"]!r}" length="{p["length"]!r}"/>'


def link_xml(name: str, prims: list, bbox, mass: float, colour: str) -> list[str]:
    out = [f"  <link name={quoteattr(name)}>"]
    if bbox is None:
        centre, size = np.zeros(3), np.full(3, FRAME_INERTIA_SIZE)
    else:
        centre, size = (bbox[0] + bbox[1]) / 2, np.maximum(bbox[1] - bbox[0], 1e-3)
    sx, sy, sz = size ** 2
    ixx, iyy, izz = mass / 12 * (sy + sz), mass / 12 * (sx + sz), mass / 12 * (sx + sy)
    out += ["    <inertial>",
            f'      <origin xyz="{fmt(np.round(centre, 9))}" rpy="0 0 0"/>',
            f'      <mass value="{mass!r}"/>',
            f'      <inertia ixx="{ixx:.6e}" ixy="0" ixz="0" iyy="{iyy:.6e}" iyz="0" izz="{izz:.6e}"/>',
            "    </inertial>"]
    for p in prims:
        origin = f'<origin xyz="{fmt(p["xyz"])}" rpy="{fmt(p["rpy"])}"/>'
        out += ["    <visual>", f"      {origin}", f"      <geometry>{geometry_xml(p)}</geometry>",
                f'      <material name="{colour}"/>', "    </visual>",
                "    <collision>", f"      {origin}", f"      <geometry>{geometry_xml(p)}</geometry>",
                "    </collision>"]
    out.append("  </link>")
    return out


def joint_xml(j: dict) -> list[str]:
    out = [f"  <joint name={quoteattr(j['name'])} type=\"{j['type']}\">",
           f"    <parent link={quoteattr(j['parent'])}/>",
           f"    <child link={quoteattr(j['child'])}/>",
           f'    <origin xyz="{fmt(j["origin_xyz"])}" rpy="{fmt(j["origin_rpy"])}"/>']
    if j["type"] != "fixed":
        out.append(f'    <axis xyz="{fmt(j["axis"])}"/>')
        out.append(f'    <limit lower="{j["lower"]!r}" upper="{j["upper"]!r}" '
                   f'effort="{EFFORT[j["type"]]}" velocity="{VELOCITY[j["type"]]}"/>')
    if j["mimic"]:
        m = j["mimic"]
        out.append(f"    <mimic joint={quoteattr(m['joint'])} multiplier=\"{m['multiplier']!r}\" "
                   f"offset=\"{m['offset']!r}\"/>")
    out.append("  </joint>")
    return out


def role(name: str, facts: dict, root: str) -> str:
    if name in (root, facts["palm_link"]):
        return "palm"
    return "tip" if name in facts["fingertip_links"] else "finger"


def kept(hand: str, facts: dict) -> tuple[str, list, list, list]:
    """(root link, kept link names, kept joints, dropped joints) after any re-rooting."""
    root, dropped = REROOT.get(hand, (facts["root_link"], set()))
    links = [n for n in facts["links"] if n not in dropped]
    joints = [j for j in facts["joints"] if j["parent"] not in dropped and j["child"] not in dropped]
    gone = [j["name"] for j in facts["joints"] if j not in joints]
    return root, links, joints, gone


def make_urdf(hand: str, facts: dict) -> str:
    root, links, joints, gone = kept(hand, facts)
    src = facts["source"]
    head = [f"{facts['title']}: warpgrasp's own description, generated by tools/make_hands.py.",
            f"Kinematics (joint names, origins, axes, limits, mimic) copied from {src['repo']}",
            f"{src['path']} @ {src['commit']} via the warpgrasp fact sheet.",
            "Geometry is ours: the sheet's collision primitives where it lists them, else one box of",
            "the source's collision bbox per link."]
    standins = sorted(EXTRA_PRIMITIVES.get(hand, {})) + sorted(REPLACE_PRIMITIVES.get(hand, {}))
    if standins:
        head.append(f"Own stand-ins for source mesh parts (tools/make_hands.py): {', '.join(standins)}.")
    if gone:
        dof = sum(j["type"] != "fixed" and not j["mimic"] for j in joints)
        head.append(f"Re-rooted at '{root}' ({dof} DOF): dropped links "
                    f"{', '.join(sorted(set(facts['links']) - set(links)))} and joints {', '.join(gone)}.")
    out = ['<?xml version="1.0"?>', "<!--"] + [f"  {h}" for h in head] + ["-->",
           f"<robot name={quoteattr(hand)}>"]
    out += [f'  <material name="{k}"><color rgba="{v}"/></material>' for k, v in COLOURS.items()]
    for name in links:
        prims, bbox = link_geometry(hand, name, facts["links"][name])
        mass = facts["links"][name].get("mass") or (DEFAULT_MASS if bbox is not None else FRAME_MASS)
        out += link_xml(name, prims, bbox, float(mass), role(name, facts, root))
    for j in joints:
        out += joint_xml(j)
    out.append("</robot>")
    return "\n".join(out) + "\n"


# ------------------------------------------------------------------------ FK checks
def fk_checks(hand: str, facts: dict) -> dict:
    """The sheet's check poses, fingertips re-expressed in our root frame (differs for shadow)."""
    root, _, joints, _ = kept(hand, facts)
    moving = {j["name"] for j in joints}
    out = {"hand": hand, "root_link": root,
           "source": "fact sheet fk_check (yourdfpy 0.0.60 on the source model), re-expressed in root_link",
           "poses": {}}
    for pose in ("zero", "mid_range", "random_seed12345"):
        check = facts["fk_check"][pose]
        # pose of our root in the sheet's root frame, with any dropped joints at their check values
        inv_root = np.linalg.inv(link_pose(facts["joints"], root, check["q"]))
        tips = {tip: [round(float(v), 12) for v in (inv_root @ np.append(pos, 1.0))[:3]]
                for tip, pos in check["fingertip_pos"].items()}
        q = {n: check["q"][n] for n in facts["independent_joints"] if n in moving}
        out["poses"][pose] = {"q": q, "fingertip_pos": tips}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("facts_dir", nargs="?", default=str(REPO.parent / "shared" / "hands"))
    args = parser.parse_args()
    check_dir = REPO / "tests" / "data" / "fk_checks"
    check_dir.mkdir(parents=True, exist_ok=True)
    for hand in HANDS:
        facts = json.loads((Path(args.facts_dir) / f"{hand}.json").read_text())
        out_dir = REPO / "hands" / hand
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "hand.urdf").write_text(make_urdf(hand, facts))
        (check_dir / f"{hand}.json").write_text(json.dumps(fk_checks(hand, facts), indent=1) + "\n")
        print(f"wrote hands/{hand}/hand.urdf and tests/data/fk_checks/{hand}.json")


if __name__ == "__main__":
    main()
