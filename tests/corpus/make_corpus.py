"""Generate the bad-input corpus: meshes, point clouds, URDFs, MJCFs and grasp files that each break one rule.

    python tests/corpus/make_corpus.py [--out DIR] [--slow]

Writes into tests/corpus/generated/ by default (git-ignored); `cases.py` lists what every file must do.
Everything is made procedurally (numpy / trimesh / plain text), deterministically, in a second or two;
--slow (or WARPGRASP_SLOW=1) adds the 2M-triangle mesh (~40 MB of binary PLY).
"""

from __future__ import annotations

import argparse
import json
import os

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT_OUT = os.path.join(HERE, "generated")

# ------------------------------------------------------------------------------------------------ meshes


def _write_obj(path, vertices, faces, raw_vertex_lines=None):
    with open(path, "w") as f:
        if raw_vertex_lines is not None:
            f.writelines(raw_vertex_lines)
        else:
            f.writelines(f"v {a:.17g} {b:.17g} {c:.17g}\n" for a, b, c in np.asarray(vertices, dtype=float).tolist())
        f.writelines(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in np.asarray(faces, dtype=int))


def _box(extent=0.05):
    import trimesh

    m = trimesh.creation.box(extents=[extent] * 3)
    return np.asarray(m.vertices), np.asarray(m.faces)


def torus(n: int, R: float = 0.05, r: float = 0.02):
    """Watertight torus with 2 n^2 triangles (n = 1000: 2M)."""
    u = np.linspace(0, 2 * np.pi, n, endpoint=False)
    U, V = np.meshgrid(u, u, indexing="ij")
    verts = np.stack([(R + r * np.cos(V)) * np.cos(U), (R + r * np.cos(V)) * np.sin(U), r * np.sin(V)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    a, b = i * n + j, ((i + 1) % n) * n + j
    c, d = ((i + 1) % n) * n + (j + 1) % n, i * n + (j + 1) % n
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return verts, faces


def make_meshes(out: str, slow: bool) -> None:
    import trimesh

    v, f = _box()
    with open(os.path.join(out, "empty_mesh.obj"), "w") as fh:
        fh.write("# no vertices, no faces\n")
    _write_obj(os.path.join(out, "vertices_only.obj"), v, np.zeros((0, 3)))
    _write_obj(os.path.join(out, "single_triangle.obj"), [[0, 0, 0], [0.05, 0, 0], [0, 0.05, 0]], [[0, 1, 2]])
    _write_obj(os.path.join(out, "flat_square.obj"), [[0, 0, 0], [0.05, 0, 0], [0.05, 0.05, 0], [0, 0.05, 0]],
               [[0, 1, 2], [0, 2, 3]])
    lines = [f"v {a:.17g} {b:.17g} {c:.17g}\n" for a, b, c in v.tolist()]
    lines[3] = "v nan 0.0 0.0\n"
    _write_obj(os.path.join(out, "nan_vertex.obj"), None, f, lines)
    lines = [f"v {a:.17g} {b:.17g} {c:.17g}\n" for a, b, c in v.tolist()]
    lines[5] = "v 0.0 inf 0.0\n"
    _write_obj(os.path.join(out, "inf_vertex.obj"), None, f, lines)
    _write_obj(os.path.join(out, "duplicate_faces.obj"), v, np.concatenate([f, f[:3]]))
    _write_obj(os.path.join(out, "zero_area_faces.obj"), v, np.concatenate([f, [[0, 0, 1], [2, 2, 2], [4, 4, 5]]]))
    # every face degenerate: three collinear points
    _write_obj(os.path.join(out, "all_zero_area.obj"), [[0, 0, 0], [0.05, 0, 0], [0.1, 0, 0]], [[0, 1, 2], [0, 2, 1]])
    _write_obj(os.path.join(out, "inverted_normals.obj"), v, f[:, ::-1])
    # half the faces flipped: inconsistent winding
    ff = f.copy()
    ff[::2] = ff[::2, ::-1]
    _write_obj(os.path.join(out, "mixed_winding.obj"), v, ff)
    # open: box with one face (2 triangles) missing -> fillable; tube without caps -> stays open
    _write_obj(os.path.join(out, "open_box.obj"), v, f[2:])
    tube = trimesh.creation.cylinder(radius=0.03, height=0.1, sections=32)
    keep = np.abs(tube.face_normals[:, 2]) < 0.5
    _write_obj(os.path.join(out, "open_tube.obj"), tube.vertices, tube.faces[keep])
    # non-manifold: two boxes sharing one edge, and a fin (a third triangle on an edge of a closed box)
    v2 = v + np.array([0.05, 0.05, 0.0])
    _write_obj(os.path.join(out, "nonmanifold_edge.obj"), np.concatenate([v, v2]), np.concatenate([f, f + len(v)]))
    fin_v = np.concatenate([v, [[0.0, 0.0, 0.1]]])
    e = f[0]
    _write_obj(os.path.join(out, "nonmanifold_fin.obj"), fin_v, np.concatenate([f, [[e[0], e[1], len(v)]]]))
    # out-of-range face index
    _write_obj(os.path.join(out, "bad_face_index.obj"), v, np.concatenate([f, [[0, 1, 99]]]))
    # units: a 1 km box and a 1 micron box (binary STL, the common CAD export)
    trimesh.creation.box(extents=[1000.0] * 3).export(os.path.join(out, "box_1km.stl"))
    trimesh.creation.box(extents=[1e-6] * 3).export(os.path.join(out, "box_1um.stl"))
    with open(os.path.join(out, "garbage.stl"), "wb") as fh:
        fh.write(b"solid \x00\x01\x02 not really an stl\n" + bytes(range(256)) * 4)
    if slow:
        tv, tf = torus(1000)
        trimesh.Trimesh(tv, tf, process=False).export(os.path.join(out, "torus_2m.ply"))


# ------------------------------------------------------------------------------------------- point clouds


def make_clouds(out: str) -> None:
    rng = np.random.default_rng(0)
    sphere = rng.normal(size=(200, 3))
    sphere = 0.04 * sphere / np.linalg.norm(sphere, axis=1, keepdims=True)
    np.save(os.path.join(out, "cloud_0.npy"), np.zeros((0, 3)))
    np.save(os.path.join(out, "cloud_1.npy"), np.array([[0.0, 0.0, 0.0]]))
    nan = sphere.copy()
    nan[17] = np.nan
    np.save(os.path.join(out, "cloud_nan.npy"), nan)
    np.save(os.path.join(out, "cloud_wrong_shape.npy"), sphere[:, :2])
    np.save(os.path.join(out, "cloud_coincident.npy"), np.zeros((50, 3)))
    np.save(os.path.join(out, "cloud_collinear.npy"), np.stack([np.linspace(0, 0.1, 50), np.zeros(50), np.zeros(50)], 1))
    np.save(os.path.join(out, "cloud_sphere.npy"), sphere)
    np.save(os.path.join(out, "cloud_zero_normals.npy"), np.zeros_like(sphere))


# -------------------------------------------------------------------------------------------------- URDFs

LINK = ('<link name="{n}"><collision><geometry><box size="0.02 0.02 0.04"/></geometry></collision>'
        '<visual><geometry><box size="0.02 0.02 0.04"/></geometry></visual></link>')


def urdf(links, joints, extra="", name="corpus"):
    """links: names (each a small box); joints: dicts name, type, parent, child, optional axis, lower, upper,
    mimic, xyz, rpy."""
    body = [LINK.format(n=n) for n in links]
    for j in joints:
        axis = j.get("axis", "0 0 1")
        lim = "" if j["type"] in ("fixed", "continuous") or j.get("no_limit") else (
            f'<limit lower="{j.get("lower", -1)}" upper="{j.get("upper", 1)}" effort="1" velocity="1"/>')
        mimic = f'<mimic joint="{j["mimic"]}" multiplier="{j.get("multiplier", 1)}" offset="{j.get("offset", 0)}"/>' \
            if "mimic" in j else ""
        body.append(f'<joint name="{j["name"]}" type="{j["type"]}"><parent link="{j["parent"]}"/>'
                    f'<child link="{j["child"]}"/><origin xyz="{j.get("xyz", "0 0 0.04")}" rpy="{j.get("rpy", "0 0 0")}"/>'
                    f'<axis xyz="{axis}"/>{lim}{mimic}</joint>')
    return f'<?xml version="1.0"?>\n<robot name="{name}">{"".join(body)}{extra}</robot>\n'


J1 = {"name": "j1", "type": "revolute", "parent": "palm", "child": "f1"}
J2 = {"name": "j2", "type": "revolute", "parent": "palm", "child": "f2", "xyz": "0.03 0 0.04"}


def make_urdfs(out: str) -> None:
    def w(name, text):
        with open(os.path.join(out, name), "w") as fh:
            fh.write(text)

    two = ["palm", "f1", "f2"]
    w("urdf_ok.urdf", urdf(two, [J1, J2]))
    mesh_link = ('<link name="m"><collision><geometry><mesh filename="package://corpus_hand/meshes/finger.stl"/>'
                 '</geometry></collision></link><joint name="jm" type="fixed"><parent link="f1"/><child link="m"/>'
                 '</joint>')
    w("urdf_missing_mesh.urdf", urdf(two, [J1, J2], mesh_link))
    empty_mesh = mesh_link.replace("package://corpus_hand/meshes/finger.stl", "empty_mesh.obj")
    w("urdf_empty_mesh.urdf", urdf(two, [J1, J2], empty_mesh))
    w("urdf_nan_mesh.urdf", urdf(two, [J1, J2], mesh_link.replace("package://corpus_hand/meshes/finger.stl",
                                                                    "nan_vertex.obj")))
    w("urdf_unknown_joint_type.urdf", urdf(two, [{**J1, "type": "planar"}, J2]))
    w("urdf_floating_joint.urdf", urdf(two, [{**J1, "type": "floating"}, J2]))
    w("urdf_cycle.urdf", urdf(two, [J1, J2, {"name": "j3", "type": "fixed", "parent": "f2", "child": "palm"}]))
    w("urdf_self_loop.urdf", urdf(two, [J1, J2, {"name": "j3", "type": "fixed", "parent": "f2", "child": "f2"}]))
    w("urdf_two_parents.urdf", urdf(two, [J1, {**J2, "child": "f1"}]))
    w("urdf_disconnected.urdf", urdf(two + ["loose"], [J1, J2]))
    w("urdf_zero_axis.urdf", urdf(two, [{**J1, "axis": "0 0 0"}, J2]))
    w("urdf_nan_axis.urdf", urdf(two, [{**J1, "axis": "nan 0 1"}, J2]))
    w("urdf_short_axis.urdf", urdf(two, [{**J1, "axis": "0 1"}, J2]))
    w("urdf_limits_inverted.urdf", urdf(two, [{**J1, "lower": 1, "upper": -1}, J2]))
    w("urdf_limits_missing.urdf", urdf(two, [{**J1, "no_limit": True}, J2]))
    w("urdf_limits_equal.urdf", urdf(two, [{**J1, "lower": 0.3, "upper": 0.3}, J2]))
    w("urdf_limits_equal_leader.urdf", urdf(two, [{**J1, "lower": 0.3, "upper": 0.3}, {**J2, "mimic": "j1"},
                                                  {"name": "j3", "type": "revolute", "parent": "palm", "child": "f3"}]
                                            ).replace('<link name="f2">', LINK.format(n="f3") + '<link name="f2">'))
    w("urdf_mesh_scale_zero.urdf", urdf(two, [J1, J2], mesh_link.replace(
        'filename="package://corpus_hand/meshes/finger.stl"', 'filename="duplicate_faces.obj" scale="1 0 1"')))
    w("urdf_limits_not_numbers.urdf", urdf(two, [{**J1, "lower": "abc"}, J2]))
    w("urdf_limits_infinite.urdf", urdf(two, [{**J1, "lower": "-inf"}, J2]))
    w("urdf_nan_origin.urdf", urdf(two, [{**J1, "xyz": "nan 0 0.04"}, J2]))
    w("urdf_mimic_loop.urdf", urdf(two, [{**J1, "mimic": "j2"}, {**J2, "mimic": "j1"}]))
    w("urdf_mimic_self.urdf", urdf(two, [{**J1, "mimic": "j1"}, J2]))
    w("urdf_mimic_missing_leader.urdf", urdf(two, [{**J1, "mimic": "nope"}, J2]))
    w("urdf_mimic_fixed_leader.urdf", urdf(two + ["f3"], [J1, {**J2, "type": "fixed"},
                                                          {**J1, "name": "j3", "child": "f3", "mimic": "j2"}]))
    w("urdf_only_fixed.urdf", urdf(two, [{**J1, "type": "fixed"}, {**J2, "type": "fixed"}]))
    w("urdf_no_links.urdf", '<?xml version="1.0"?>\n<robot name="empty"></robot>\n')
    w("urdf_no_geometry.urdf", '<?xml version="1.0"?>\n<robot name="bare"><link name="palm"/><link name="f1"/>'
      '<joint name="j1" type="revolute"><parent link="palm"/><child link="f1"/><axis xyz="0 0 1"/>'
      '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>\n')
    w("urdf_negative_box.urdf", urdf(two, [J1, J2]).replace('<box size="0.02 0.02 0.04"/></geometry></collision>',
                                                           '<box size="0.02 -0.02 0.04"/></geometry></collision>', 1))
    w("urdf_truncated.urdf", urdf(two, [J1, J2])[:150])
    w("urdf_wrong_root.urdf", '<?xml version="1.0"?>\n<mujoco model="x"><worldbody/></mujoco>\n'.replace(
        "mujoco", "robotx"))
    w("urdf_joint_unknown_link.urdf", urdf(two, [J1, {**J2, "child": "ghost"}]))


# -------------------------------------------------------------------------------------------------- MJCF

MJCF_OK = """<mujoco model="{name}">
  <worldbody>
    <body name="palm">{root_joint}
      <geom type="box" size="0.03 0.03 0.01"/>
      <body name="f1" pos="0.02 0 0.02">
        <joint name="j1" type="{jtype}" axis="0 1 0" range="-1 1" limited="true"/>
        <geom type="capsule" size="0.008 0.02" pos="0 0 0.02"/>
      </body>
      <body name="f2" pos="-0.02 0 0.02">
        <joint name="j2" type="hinge" axis="0 1 0" range="-1 1" limited="true"/>
        <geom type="{geom2}" size="{size2}" pos="0 0 0.02"/>
      </body>
    </body>
  </worldbody>{extra}
</mujoco>
"""


def mjcf(name="corpus", jtype="hinge", root_joint="", geom2="capsule", size2="0.008 0.02", extra=""):
    return MJCF_OK.format(name=name, jtype=jtype, root_joint=root_joint, geom2=geom2, size2=size2, extra=extra)


def make_mjcfs(out: str) -> None:
    def w(name, text):
        with open(os.path.join(out, name), "w") as fh:
            fh.write(text)

    w("mjcf_ok.xml", mjcf())
    w("mjcf_ball_joint.xml", mjcf(jtype="ball").replace(' axis="0 1 0" range="-1 1" limited="true"', ""))
    w("mjcf_free_root.xml", mjcf(root_joint='\n      <freejoint name="root"/>'))
    w("mjcf_ellipsoid.xml", mjcf(geom2="ellipsoid", size2="0.008 0.01 0.02"))
    w("mjcf_world_plane.xml", mjcf().replace("<worldbody>", '<worldbody>\n    <geom name="floor" type="plane" size="1 1 0.1"/>'))
    w("mjcf_visual_only_geom.xml", mjcf().replace('<geom type="box" size="0.03 0.03 0.01"/>',
      '<geom type="box" size="0.03 0.03 0.01"/><geom type="sphere" size="0.05" contype="0" conaffinity="0"/>'))
    w("mjcf_tendon_actuator.xml", mjcf(extra="""
  <tendon><fixed name="t"><joint joint="j1" coef="1"/><joint joint="j2" coef="-1"/></fixed></tendon>
  <actuator><position joint="j1" kp="10"/><motor tendon="t"/></actuator>
  <sensor><jointpos joint="j1"/></sensor>"""))
    w("mjcf_equality_coupling.xml", mjcf(extra='\n  <equality><joint joint1="j2" joint2="j1" polycoef="0 1 0 0 0"/></equality>'))
    w("mjcf_compile_error.xml", mjcf().replace('type="hinge"', 'type="hinge_typo"', 1))
    w("mjcf_missing_mesh.xml", mjcf(geom2="mesh", size2="0.01").replace(
        'size="0.01" pos="0 0 0.02"', 'mesh="finger" pos="0 0 0.02"').replace(
        "<worldbody>", '<asset><mesh name="finger" file="no_such_finger.stl"/></asset>\n  <worldbody>'))


# ------------------------------------------------------------------------------------------- grasp files


def _grasp_file(path, pose, meta, **arrays):
    np.savez_compressed(path, pose=pose, metadata=np.array(json.dumps(meta)), **arrays)


def make_grasp_files(out: str) -> None:
    eye = [0, 0, 0.1, 1, 0, 0, 0, 1, 0]
    jaw = np.tile(eye + [0.02], (3, 1)).astype(float)  # parallel_jaw: 1 DOF
    jaw_meta = {"format_version": 1, "hand_name": "parallel_jaw", "dof_names": ["panda_finger_joint1"]}
    _grasp_file(os.path.join(out, "grasps_ok_parallel_jaw.npz"), jaw, jaw_meta)
    _grasp_file(os.path.join(out, "grasps_wrong_columns.npz"), np.zeros((3, 12)), jaw_meta)
    _grasp_file(os.path.join(out, "grasps_1d.npz"), jaw[0], jaw_meta)
    _grasp_file(os.path.join(out, "grasps_3d.npz"), jaw[None], jaw_meta)
    barrett = np.tile(eye + [0.0] * 8, (2, 1)).astype(float)
    _grasp_file(os.path.join(out, "grasps_barrett.npz"), barrett,
                {"format_version": 1, "hand_name": "barrett", "dof_names": [f"j{i}" for i in range(8)]})
    # same column count as the jaw, other joint names
    _grasp_file(os.path.join(out, "grasps_other_joint_names.npz"), jaw,
                {"format_version": 1, "hand_name": "other", "dof_names": ["some_joint"]})
    nan = jaw.copy()
    nan[1, 2] = np.nan
    _grasp_file(os.path.join(out, "grasps_nan.npz"), nan, jaw_meta)
    degenerate = jaw.copy()
    degenerate[0, 3:9] = 0.0
    _grasp_file(os.path.join(out, "grasps_degenerate_rotation.npz"), degenerate, jaw_meta)
    parallel = jaw.copy()  # long, nearly parallel r6 columns: degenerate relative to their length
    parallel[2, 3:9] = [1e3, 0, 0, 1e3, 1e-9, 0]
    _grasp_file(os.path.join(out, "grasps_parallel_rotation.npz"), parallel, jaw_meta)
    _grasp_file(os.path.join(out, "grasps_energy_mismatch.npz"), jaw, jaw_meta, energy=np.zeros(5))
    np.savez_compressed(os.path.join(out, "grasps_no_metadata.npz"), pose=jaw)
    np.savez_compressed(os.path.join(out, "grasps_bad_metadata.npz"), pose=jaw, metadata=np.array("{not json"))
    np.savez_compressed(os.path.join(out, "grasps_string_pose.npz"), pose=np.array(["a", "b"]),
                        metadata=np.array(json.dumps(jaw_meta)))
    with open(os.path.join(out, "grasps_not_npz.npz"), "w") as fh:
        fh.write("this is not a zip file\n")


def generate(out: str = DEFAULT_OUT, slow: bool | None = None) -> str:
    """Write the whole corpus into `out`; returns out. slow: also the 2M-triangle mesh (default WARPGRASP_SLOW)."""
    if slow is None:
        slow = os.environ.get("WARPGRASP_SLOW", "") not in ("", "0")
    os.makedirs(out, exist_ok=True)
    make_meshes(out, slow)
    make_clouds(out)
    make_urdfs(out)
    make_mjcfs(out)
    make_grasp_files(out)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    p.add_argument("--slow", action="store_true", help="also the 2M-triangle mesh")
    args = p.parse_args(argv)
    out = generate(args.out, args.slow or None)
    print(f"wrote {len(os.listdir(out))} files to {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
