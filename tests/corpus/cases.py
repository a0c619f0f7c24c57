"""The bad-input corpus table: every case, the action it runs and the outcome it must have.

Outcomes:
  error  - the action raises exactly `error` (a warpgrasp.WarpGraspError subclass) whose message matches `match`;
  repair - the action succeeds and the warnings it emits match `match` (the documented repair, `repair` says what);
  ok     - the action succeeds (valid input kept in the corpus as a control, or an accepted edge case).
Anything else is a mismatch; an exception that is not a WarpGraspError is a crash (an unhandled bug), and so is a
dead worker process; running past `timeout` seconds is a hang.

Run as a worker (used by tests/test_corpus.py, one process for many cases, results as JSON lines on stdout):
    python tests/corpus/cases.py CORPUS_DIR CASE [CASE ...]
"""

from __future__ import annotations

import json
import os
import sys
import time
import traceback
import warnings
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Case:
    name: str
    action: str  # key of ACTIONS
    arg: object  # file name in the corpus folder, or a value
    outcome: str  # "error", "repair" or "ok"
    error: str | None = None  # error class name for outcome "error"
    match: str = ""  # regex: the error message (error) or the joined warnings (repair)
    repair: str = ""  # what the documented repair is (outcome "repair")
    slow: bool = False  # only with WARPGRASP_SLOW=1
    timeout: float = 90.0  # s, per case (generous: CI machines are shared)


E, R, OK = "error", "repair", "ok"
HDE, HSE, OBE, GFE, OPE = "HandDescriptionError", "HandSpecError", "ObjectError", "GraspFileError", "OptionsError"

CASES = [
    # ---------------------------------------------------------------------------------------------- meshes
    Case("empty_mesh", "object", "empty_mesh.obj", E, OBE, r"empty_mesh\.obj.*empty"),
    Case("vertices_only", "object", "vertices_only.obj", E, OBE, r"vertices_only\.obj.*empty"),
    Case("single_triangle", "object", "single_triangle.obj", E, OBE, r"single_triangle\.obj.*flat.*no volume"),
    Case("flat_square", "object", "flat_square.obj", E, OBE, r"flat_square\.obj.*flat.*no volume"),
    Case("nan_vertex", "object", "nan_vertex.obj", E, OBE, r"nan_vertex\.obj: vertex 3 is NaN or infinite"),
    Case("inf_vertex", "object", "inf_vertex.obj", E, OBE, r"inf_vertex\.obj: vertex 5 is NaN or infinite"),
    Case("duplicate_faces", "object", "duplicate_faces.obj", R, match=r"removed 3 duplicate faces",
         repair="duplicate faces dropped"),
    Case("zero_area_faces", "object", "zero_area_faces.obj", R, match=r"removed 3 zero-area faces",
         repair="zero-area faces dropped"),
    Case("all_zero_area", "object", "all_zero_area.obj", E, OBE, r"all_zero_area\.obj: every face has zero area"),
    Case("inverted_normals", "object", "inverted_normals.obj", R, match=r"inverted inward-facing normals",
         repair="all faces flipped outward"),
    Case("mixed_winding", "object", "mixed_winding.obj", R, match=r"made the winding of \d+ faces consistent",
         repair="winding made consistent and outward"),
    Case("open_box", "object", "open_box.obj", R, match=r"filled holes to close the mesh", repair="hole filled"),
    Case("open_tube", "object", "open_tube.obj", R, match=r"mesh is open: inside/outside by winding number",
         repair="kept open; winding-number sign, hull mass"),
    Case("nonmanifold_edge", "object", "nonmanifold_edge.obj", R, match=r"mesh is open|not manifold",
         repair="accepted as a non-watertight mesh (winding-number sign)"),
    Case("nonmanifold_fin", "object", "nonmanifold_fin.obj", R, match=r"mesh is open|not manifold",
         repair="accepted as a non-watertight mesh (winding-number sign)"),
    Case("bad_face_index", "object", "bad_face_index.obj", E, OBE, r"bad_face_index\.obj.*(face|index)"),
    Case("box_1km", "object", "box_1km.stl", R, match=r"is 1000\.0 m across; if the file is in millimetres",
         repair="loaded; unit warning"),
    Case("box_1um", "object", "box_1um.stl", R, match=r"only 0\.001 mm across; check the units",
         repair="loaded; unit warning"),
    Case("garbage_stl", "object", "garbage.stl", E, OBE, r"garbage\.stl"),
    Case("missing_file", "object", "no_such_object.stl", E, OBE, r"object file not found"),
    Case("scale_zero", "object_scale", 0.0, E, OBE, r"scale must be a finite number > 0"),
    Case("scale_nan", "object_scale", float("nan"), E, OBE, r"scale must be a finite number > 0"),
    # loads within 60 s (measured 23-27 s on 2 shared cores); the search then runs on a 4,000-face decimated copy
    Case("torus_2m", "object_big", "torus_2m.ply", OK, slow=True, timeout=240),
    # ----------------------------------------------------------------------------------------- point clouds
    Case("cloud_0", "cloud", "cloud_0.npy", E, OBE, r"empty \(0 points\)"),
    Case("cloud_1", "cloud", "cloud_1.npy", E, OBE, r"at least 4 points.*got 1"),
    Case("cloud_nan", "cloud", "cloud_nan.npy", E, OBE, r"1 NaN / infinite points \(first at index 17\)"),
    Case("cloud_wrong_shape", "cloud", "cloud_wrong_shape.npy", E, OBE, r"shape \[N, 3\], got \(200, 2\)"),
    Case("cloud_coincident", "cloud", "cloud_coincident.npy", E, OBE, r"all points coincide|no extent"),
    Case("cloud_collinear", "cloud", "cloud_collinear.npy", E, OBE, r"collinear|on one line"),
    Case("cloud_zero_normals", "cloud_normals", "cloud_zero_normals.npy", E, OBE, r"zero-length"),
    Case("cloud_sphere", "cloud", "cloud_sphere.npy", OK),
    # ------------------------------------------------------------------------------------------------ URDF
    Case("urdf_ok", "hand", "urdf_ok.urdf", R, match=r"inferred palm_link", repair="spec inferred (control case)"),
    Case("urdf_missing_mesh", "hand", "urdf_missing_mesh.urdf", E, HDE, r"link 'm'.*finger\.stl' not found"),
    Case("urdf_empty_mesh", "hand", "urdf_empty_mesh.urdf", E, HDE, r"link 'm'.*(holds no triangles|cannot read)"),
    Case("urdf_nan_mesh", "hand", "urdf_nan_mesh.urdf", E, HDE, r"link 'm'.*NaN or infinite vertices"),
    Case("urdf_unknown_joint_type", "hand", "urdf_unknown_joint_type.urdf", E, HDE, r"joint 'j1'.*unsupported type 'planar'"),
    Case("urdf_floating_joint", "hand", "urdf_floating_joint.urdf", E, HDE, r"joint 'j1'.*unsupported type 'floating'"),
    Case("urdf_cycle", "hand", "urdf_cycle.urdf", E, HDE, r"cycle|child of two joints"),
    Case("urdf_self_loop", "hand", "urdf_self_loop.urdf", E, HDE, r"link 'f2' is the child of two joints \('j2' and 'j3'\)"),
    Case("urdf_two_parents", "hand", "urdf_two_parents.urdf", E, HDE, r"link 'f1' is the child of two joints"),
    Case("urdf_disconnected", "hand", "urdf_disconnected.urdf", E, HDE, r"not connected.*roots found: palm, loose"),
    Case("urdf_zero_axis", "hand", "urdf_zero_axis.urdf", E, HDE, r"joint 'j1' has a zero-length or invalid axis"),
    Case("urdf_nan_axis", "hand", "urdf_nan_axis.urdf", E, HDE, r"joint 'j1' has a zero-length or invalid axis"),
    Case("urdf_short_axis", "hand", "urdf_short_axis.urdf", E, HDE, r"joint 'j1' has a zero-length or invalid axis"),
    Case("urdf_limits_inverted", "hand", "urdf_limits_inverted.urdf", E, HDE, r"joint 'j1' has limits lower=1\.0 > upper=-1\.0"),
    Case("urdf_limits_equal", "hand", "urdf_limits_equal.urdf", R,
         match=r"joint 'j1' has lower == upper = 0.3: locked there as a fixed joint", repair="joint made fixed"),
    Case("urdf_limits_equal_leader", "hand", "urdf_limits_equal_leader.urdf", E, HDE,
         r"joint 'j1' has lower == upper = 0.3, so it cannot move, but \['j2'\] mimic it"),
    Case("urdf_mesh_scale_zero", "hand", "urdf_mesh_scale_zero.urdf", E, HDE,
         r"link 'm'.*mesh scale \[1.0, 0.0, 1.0\] must be finite and non-zero"),
    Case("urdf_limits_missing", "hand", "urdf_limits_missing.urdf", E, HDE, r"revolute joint 'j1' needs <limit"),
    Case("urdf_limits_not_numbers", "hand", "urdf_limits_not_numbers.urdf", E, HDE, r"joint 'j1' has limits lower='abc'.*must be a finite number"),
    Case("urdf_limits_infinite", "hand", "urdf_limits_infinite.urdf", E, HDE, r"joint 'j1'.*limits.*-inf"),
    Case("urdf_nan_origin", "hand", "urdf_nan_origin.urdf", E, HDE, r"joint 'j1'.*origin.*(NaN|finite)"),
    Case("urdf_mimic_loop", "hand", "urdf_mimic_loop.urdf", E, HDE, r"mimic joints form a loop"),
    Case("urdf_mimic_self", "hand", "urdf_mimic_self.urdf", E, HDE, r"mimic joints form a loop|mimics itself"),
    Case("urdf_mimic_missing_leader", "hand", "urdf_mimic_missing_leader.urdf", E, HDE, r"joint 'j1' mimics 'nope', which does not exist"),
    Case("urdf_mimic_fixed_leader", "hand", "urdf_mimic_fixed_leader.urdf", E, HDE, r"mimics the fixed joint 'j2'"),
    Case("urdf_only_fixed", "hand", "urdf_only_fixed.urdf", E, HDE, r"no movable joints"),
    Case("urdf_no_links", "hand", "urdf_no_links.urdf", E, HDE, r"has no links"),
    Case("urdf_no_geometry", "hand", "urdf_no_geometry.urdf", E, HSE, r"no surface points|no collision geometry"),
    Case("urdf_negative_box", "hand", "urdf_negative_box.urdf", E, HDE, r"link 'palm'.*box has a non-positive"),
    Case("urdf_truncated", "hand", "urdf_truncated.urdf", E, HDE, r"urdf_truncated\.urdf: not valid XML"),
    Case("urdf_wrong_root", "hand", "urdf_wrong_root.urdf", E, HDE, r"must have a <robot> root element"),
    Case("urdf_joint_unknown_link", "hand", "urdf_joint_unknown_link.urdf", E, HDE, r"joint 'j2' refers to link 'ghost'"),
    Case("hand_missing_file", "hand", "no_such_hand.urdf", E, HDE, r"not found"),
    # ------------------------------------------------------------------------------------------------ MJCF
    Case("mjcf_ok", "hand", "mjcf_ok.xml", R, match=r"inferred palm_link", repair="spec inferred (control case)"),
    Case("mjcf_ball_joint", "hand", "mjcf_ball_joint.xml", E, HDE, r"joint 'j1' is a ball joint; supported: hinge, slide"),
    Case("mjcf_free_root", "hand", "mjcf_free_root.xml", R, match=r"free joint 'root' dropped",
         repair="root free joint dropped (the wrist pose places the hand)"),
    Case("mjcf_ellipsoid", "hand", "mjcf_ellipsoid.xml", R, match=r"ellipsoid tessellated into a mesh",
         repair="ellipsoid geom tessellated"),
    Case("mjcf_world_plane", "hand", "mjcf_world_plane.xml", R, match=r"inferred palm_link",
         repair="world geoms (floors, tables) are not part of the hand: ignored"),
    Case("mjcf_visual_only_geom", "hand_links", "mjcf_visual_only_geom.xml", OK),
    Case("mjcf_tendon_actuator", "hand", "mjcf_tendon_actuator.xml", R, match=r"inferred palm_link",
         repair="tendons, actuators and sensors are ignored (kinematics only)"),
    Case("mjcf_equality_coupling", "hand_dof", "mjcf_equality_coupling.xml", OK),
    Case("mjcf_compile_error", "hand", "mjcf_compile_error.xml", E, HDE, r"mujoco could not compile the MJCF"),
    Case("mjcf_missing_mesh", "hand", "mjcf_missing_mesh.xml", E, HDE, r"mujoco could not compile.*no_such_finger"),
    # ----------------------------------------------------------------------------------------- grasp files
    Case("grasps_ok", "grasps", "grasps_ok_parallel_jaw.npz", OK),
    Case("grasps_wrong_columns", "grasps", "grasps_wrong_columns.npz", E, GFE, r"grasps have 12 columns, hand 'parallel_jaw' needs 10"),
    Case("grasps_1d", "grasps", "grasps_1d.npz", E, GFE, r"grasps_1d\.npz: .*shape \(10,\)"),
    Case("grasps_3d", "grasps", "grasps_3d.npz", E, GFE, r"grasps_3d\.npz: .*shape \(1, 3, 10\)"),
    Case("grasps_other_hand_dof", "grasps", "grasps_barrett.npz", E, GFE, r"needs 10; the file is for hand 'barrett'"),
    Case("grasps_other_joint_names", "grasps", "grasps_other_joint_names.npz", E, GFE, r"joint names differ.*'other'"),
    Case("grasps_nan", "grasps", "grasps_nan.npz", E, GFE, r"row 1 contains NaN"),
    Case("grasps_degenerate_rotation", "grasps", "grasps_degenerate_rotation.npz", E, GFE, r"row 0: the rotation part"),
    Case("grasps_parallel_rotation", "grasps", "grasps_parallel_rotation.npz", E, GFE, r"row 2: the rotation part"),
    Case("grasps_energy_mismatch", "grasps", "grasps_energy_mismatch.npz", E, GFE, r"'energy' has shape \(5,\).*one number row per grasp \(3\)"),
    Case("grasps_no_metadata", "grasps", "grasps_no_metadata.npz", E, GFE, r"not a warpgrasp grasp file"),
    Case("grasps_bad_metadata", "grasps", "grasps_bad_metadata.npz", E, GFE, r"not a warpgrasp grasp file"),
    Case("grasps_string_pose", "grasps", "grasps_string_pose.npz", E, GFE, r"grasps_string_pose\.npz: .*numbers"),
    Case("grasps_not_npz", "grasps", "grasps_not_npz.npz", E, GFE, r"not a warpgrasp grasp file"),
    Case("grasps_missing_file", "grasps", "no_such_grasps.npz", E, GFE, r"grasp file not found"),
    # ----------------------------------------------------------------------------------------- planner input
    Case("num_grasps_0", "plan", 0, OK),
    Case("num_grasps_1e7", "plan", 10**7, E, OPE, r"num_grasps=10000000 exceeds PlanOptions\.max_grasps=1000000.*GB"),
    Case("num_grasps_negative", "plan", -1, E, OPE, r"num_grasps must be >= 0"),
    Case("num_grasps_nan", "plan", float("nan"), E, OPE, r"num_grasps must be a whole number"),
    Case("num_grasps_fraction", "plan", 2.5, E, OPE, r"num_grasps must be a whole number"),
    Case("num_grasps_string", "plan", "many", E, OPE, r"num_grasps must be a whole number"),
    Case("optimize_other_hand_pose", "optimize", "barrett", E, GFE, r"needs \[B, 10\].*another hand"),
    Case("optimize_negative_steps", "optimize", "steps", E, OPE, r"steps must be >= 0"),
    Case("plan_bad_options", "plan_options", "dict", E, OPE, r"options must be a PlanOptions"),
]

BY_NAME = {c.name: c for c in CASES}
assert len(BY_NAME) == len(CASES), "case names must be unique"

# ------------------------------------------------------------------------------------------------- actions

_cache: dict = {}


def _shipped(kind: str, name: str):
    import warpgrasp as wg

    key = (kind, name)
    if key not in _cache:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _cache[key] = (wg.load_hand(name, device="cpu") if kind == "hand" else wg.load_object(name, device="cpu"))
    return _cache[key]


def _act_object(d, arg):
    import warpgrasp as wg

    o = wg.load_object(os.path.join(d, arg), device="cpu", num_samples=256)  # fewer samples: FPS dominates the cost
    return f"{len(o.faces)} faces, watertight={o.watertight}"


def _act_object_scale(d, arg):
    import warpgrasp as wg

    return repr(wg.load_object("cube", scale=arg, device="cpu", num_samples=256))


def _act_object_big(d, arg):
    import warpgrasp as wg
    from warpgrasp.planner import search_object

    t = time.perf_counter()
    o = wg.load_object(os.path.join(d, arg), device="cpu")
    load = time.perf_counter() - t
    t = time.perf_counter()
    s = search_object(o)
    if load > 60 or len(s.faces) > 4000:
        raise RuntimeError(f"loading took {load:.1f} s (limit 60 s); search mesh {len(s.faces)} faces (limit 4000)")
    return f"{len(o.faces)} faces loaded in {load:.1f} s; decimated to {len(s.faces)} in {time.perf_counter() - t:.1f} s"


def _act_cloud(d, arg):
    import warpgrasp as wg

    o = wg.ObjectModel.from_points(np.load(os.path.join(d, arg)), device="cpu")
    return repr(o)


def _act_cloud_normals(d, arg):
    import warpgrasp as wg

    pts = np.load(os.path.join(d, "cloud_sphere.npy"))
    return repr(wg.ObjectModel.from_points(pts, normals=np.load(os.path.join(d, arg)), device="cpu"))


def _act_hand(d, arg):
    import warpgrasp as wg

    h = wg.load_hand(os.path.join(d, arg), device="cpu")
    return f"{h.name}: dof {h.dof}, links {h.link_count}"


def _act_hand_dof(d, arg):
    import warpgrasp as wg

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        h = wg.load_hand(os.path.join(d, arg), device="cpu")
    if h.dof != 1:
        raise AssertionError(f"coupled joint j2 should follow j1: dof {h.dof}, expected 1")
    return f"dof {h.dof}"


def _act_hand_links(d, arg):
    import warpgrasp as wg

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        h = wg.load_hand(os.path.join(d, arg), device="cpu")
    if len(h.description.shapes) != 3:
        raise AssertionError(f"the visual-only geom must not become a collision shape: {len(h.description.shapes)} shapes")
    return f"{len(h.description.shapes)} shapes"


def _act_grasps(d, arg):
    import warpgrasp as wg
    from warpgrasp.kinematics import check_pose

    hand = _shipped("hand", "parallel_jaw")
    g = wg.Grasps.load(os.path.join(d, arg), hand=hand)
    check_pose(hand, g.pose, what=os.path.basename(arg))
    return f"{len(g)} grasps"


def _act_plan(d, arg):
    import warpgrasp as wg

    g = wg.plan(_shipped("hand", "parallel_jaw"), _shipped("object", "cube"), arg, seed=0,
                options=wg.PlanOptions(outer_steps=1, inner_steps=2))
    return f"{len(g)} grasps"


def _act_optimize(d, arg):
    import warpgrasp as wg

    hand, obj = _shipped("hand", "parallel_jaw"), _shipped("object", "cube")
    pose = np.tile([0, 0, 0.1, 1, 0, 0, 0, 1, 0] + [0.0] * (8 if arg == "barrett" else 1), (2, 1))
    out = wg.optimize(hand, obj, pose, steps=-3 if arg == "steps" else 1)
    return f"{len(out)} poses"


def _act_plan_options(d, arg):
    import warpgrasp as wg

    return len(wg.plan(_shipped("hand", "parallel_jaw"), _shipped("object", "cube"), 2, options={"outer_steps": 1}))


ACTIONS = {"object": _act_object, "object_scale": _act_object_scale, "object_big": _act_object_big,
           "cloud": _act_cloud, "cloud_normals": _act_cloud_normals, "hand": _act_hand, "hand_dof": _act_hand_dof, "hand_links": _act_hand_links,
           "grasps": _act_grasps, "plan": _act_plan, "optimize": _act_optimize, "plan_options": _act_plan_options}
assert all(c.action in ACTIONS for c in CASES)


def run_case(case: Case, corpus_dir: str) -> dict:
    """Run one case in this process: {name, status: 'raised' | 'returned' | 'crash', error_class, message,
    warnings, result, seconds}. 'crash' is an exception that is not a WarpGraspError."""
    from warpgrasp.errors import WarpGraspError

    out = {"name": case.name, "error_class": None, "message": "", "warnings": [], "result": None}
    t = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            out["result"] = str(ACTIONS[case.action](corpus_dir, case.arg))
            out["status"] = "returned"
        except WarpGraspError as e:
            out.update(status="raised", error_class=type(e).__name__, message=str(e))
        except Exception as e:  # an unhandled bug
            out.update(status="crash", error_class=type(e).__name__, message=str(e),
                       traceback=traceback.format_exc(limit=-4))
    out["warnings"] = [str(w.message) for w in caught if not str(w.message).startswith("Warp CUDA")]
    out["seconds"] = round(time.perf_counter() - t, 3)
    return out


def judge(case: Case, result: dict) -> tuple[str, str]:
    """(category, why): category is 'clear error', 'repair', 'ok', 'crash', 'hang' or 'mismatch'."""
    import re

    status = result["status"]
    if status in ("crash", "hang"):
        return status, f"{result.get('error_class') or ''}: {result.get('message', '')}".strip(": ")
    if case.outcome == E:
        if status != "raised":
            return "mismatch", f"expected {case.error}, but it returned ({result.get('result')}); warnings {result['warnings']}"
        if result["error_class"] != case.error:
            return "mismatch", f"expected {case.error}, got {result['error_class']}: {result['message']}"
        if not re.search(case.match, result["message"], re.S):
            return "mismatch", f"message does not match /{case.match}/: {result['message']}"
        return "clear error", result["message"]
    if status != "returned":
        return "mismatch", f"expected it to load, got {result['error_class']}: {result['message']}"
    if case.outcome == R:
        text = "\n".join(result["warnings"])
        if not re.search(case.match, text, re.S):
            return "mismatch", f"warnings do not match /{case.match}/: {result['warnings']}"
        return "repair", text
    return "ok", str(result.get("result"))


def _worker(corpus_dir: str, names: list[str]) -> None:
    import warp as wp

    wp.config.quiet = True
    for name in names:
        print(f"@@START {name}", flush=True)
        res = run_case(BY_NAME[name], corpus_dir)
        print("@@RESULT " + json.dumps(res), flush=True)


if __name__ == "__main__":
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
    _worker(sys.argv[1], sys.argv[2:])
