"""Shake-test protocols as data: every value a protocol sets, with its source.

`SimOptions(protocol=NAME)` takes these values for every field the caller leaves unset (None); a field given
explicitly wins. The report names the protocol (`ValidationReport.protocol`, and `"protocol"` in its JSON).

Sources:
- DGB = DexGraspBench (JYChen18/DexGraspBench, main branch), the MuJoCo benchmark of BODex (Chen et al., ICRA 2025):
  `src/util/hand_util.py` (MjHO: timestep 0.004, implicitfast, gravity off, elliptic cone, impratio 10,
  noslip_iterations 2, condim 4, hand geoms solimp [0.5, 0.99, 0.0001] / solref [0.005, 1]),
  `src/task/eval_func/fc_mocap.py` (per direction: pregrasp -> grasp and grasp -> squeeze, each 10 x 10 steps;
  force 10 x obj_mass along -x, +x, -y, +y, -z, +z; up to 10 x 50 steps = 2 s, checked every 50 steps, stop at the
  first failure), `config/task/eval.yaml` (obj_mass 0.1 kg, miu_coef [0.6, 0.02], max_pene 0.01 m, trans_thre
  0.05 m, angle_thre 15 deg), `src/task/eval_func/base.py` (drift measured from the object pose at the start;
  a start with a hand-object contact deeper than max_pene fails; ho_pene = deepest hand-object contact),
  README changelog (hand kp raised from 1 to 5, object mass from 30 g to 100 g). MuJoCo defaults where DGB sets
  nothing: iterations 100, ls_iterations 50, tolerance 1e-8, no multiccd.
- GenDex = the simulation test of GenDexGrasp (Li et al., ICRA 2023): wrist fixed, gravity off, the object pushed
  along +-x, +-y, +-z at 0.5 m/s^2, success when it moves less than 2 cm.
- measured = chosen and checked here on the shipped hands (the prototype study that preceded warpgrasp.sim).
"""

from __future__ import annotations

import math

__all__ = ["PROTOCOLS", "PROTOCOL_FIELDS", "DEFAULT_PROTOCOL", "describe"]

DEFAULT_PROTOCOL = "dexgraspbench"

PROTOCOLS: dict[str, dict] = {
    "dexgraspbench": {
        # --- sequence ---
        "dt": 0.004,  # s. DGB MjHO: spec.option.timestep = 0.004
        "approach_time": 0.4,  # s pregrasp -> grasp. DGB fc_mocap: 10 targets x 10 steps
        "approach_segments": 10,  # piecewise-constant targets per phase. DGB control_hand_with_interp(step_outer=10)
        "settle_time": 0.4,  # s grasp -> squeeze. DGB fc_mocap: 10 targets x 10 steps
        "squeeze": "pose",  # the grasp's squeeze pose (Grasps.squeeze). DGB squeeze_qpos
        "push_time": 2.0,  # s per direction. DGB fc_mocap: 10 x 50 steps of 4 ms
        "push_accel": 10.0,  # m/s^2; force = push_accel x object mass. DGB fc_mocap: 10 * obj_mass
        "object_mass": 0.1,  # kg; inertia scaled with it. DGB eval.yaml obj_mass
        # --- verdict ---
        "max_drift": 0.05,  # m from the START pose, worst over the window. DGB eval.yaml trans_thre
        "max_rotation": math.radians(15.0),  # rad. DGB eval.yaml angle_thre 15 (deg)
        "drift_reference": "start",  # DGB base.py: pre_obj_qpos recorded before the hand moves
        "max_settle_drift": 0.05,  # m; the same limit as the pushes (the reference is the start pose anyway)
        "max_start_penetration": 0.01,  # m; deeper hand-object contact at the start fails. DGB eval.yaml max_pene
        # --- contact ---
        "friction": 0.6,  # sliding. DGB eval.yaml miu_coef[0]
        "mu_torsional": 0.02,  # DGB eval.yaml miu_coef[1]
        "condim": 4,  # DGB MjHO._set_friction: condim 4
        "hand_solref": (0.005, 1.0),  # DGB MjHO._add_hand (taken from the Shadow hand xml: stiffer contacts)
        "hand_solimp": (0.5, 0.99, 0.0001),  # DGB MjHO._add_hand
        "multiccd": False,  # DGB enables native CCD only
        # --- drives ---
        "ke_revolute": 5.0,  # N m/rad. DGB README changelog: hand kp 5
        "kd_revolute": 0.1,  # N m s/rad. DGB Allegro xml (MuJoCo Menagerie): joint damping 0.1
        "ke_prismatic": 2000.0,  # N/m: kp 5 N m/rad at a 5 cm lever (5 / 0.05^2); DGB has no prismatic hands
        "kd_prismatic": 20.0,  # N s/m. measured (damping ratio ~1 on the parallel jaw's 0.02 kg fingers)
        # --- solver ---
        "iterations": 100,  # MuJoCo default (DGB sets none)
        "ls_iterations": 50,  # MuJoCo default
        "tolerance": 1e-8,  # MuJoCo default
        "noslip_iterations": 2,  # DGB MjHO._set_friction
        "impratio": 10.0,  # DGB MjHO._set_friction
        "cone": "elliptic",  # DGB MjHO._set_friction
    },
    "gendexgrasp": {
        "dt": 0.002,  # s. measured: stable for the shipped hands with implicitfast
        "approach_time": 0.0,  # starts at the grasp (GenDex: the hand is placed, then closes)
        "approach_segments": 1,
        "settle_time": 0.3,  # s of squeezing before the pushes. measured: contacts settle in 0.2-0.3 s
        "squeeze": "step",  # joints driven squeeze_prismatic / squeeze_revolute past the grasp toward closed
        "push_time": 0.5,  # s each push lasts. GenDex (force applied over a short window)
        "push_accel": 0.5,  # m/s^2. GenDex
        "object_mass": 0.0,  # 0 = the ObjectModel's mass (load_object's density)
        "max_drift": 0.02,  # m from the settled pose. GenDex (2 cm)
        "max_rotation": 0.5,  # rad. measured (catches pivoting grasps)
        "drift_reference": "settled",
        "max_settle_drift": 0.02,  # m; more motion while squeezing = ejected (initial penetration). measured
        "max_start_penetration": 0.0,  # 0 = no gate (GenDex judges only the pushes)
        "friction": 1.0,  # measured
        "mu_torsional": 0.005,  # used when condim >= 4
        "condim": 3,  # measured
        "hand_solref": (0.02, 1.0),  # MuJoCo default
        "hand_solimp": (0.9, 0.95, 0.001),  # MuJoCo default
        "multiccd": True,  # several contacts per convex pair (face-face patches resist pivoting). measured
        "ke_revolute": 10.0,  # N m/rad. measured
        "kd_revolute": 0.2,  # N m s/rad. measured
        "ke_prismatic": 2000.0,  # N/m. measured
        "kd_prismatic": 20.0,  # N s/m. measured
        "iterations": 50,  # measured
        "ls_iterations": 20,  # measured
        "tolerance": 1e-8,  # MuJoCo default
        "noslip_iterations": 0,  # MuJoCo default
        "impratio": 10.0,  # measured: stops slip under sustained push
        "cone": "elliptic",  # measured: pyramidal lets objects creep under push
    },
}

PROTOCOL_FIELDS = tuple(PROTOCOLS[DEFAULT_PROTOCOL])
assert all(set(p) == set(PROTOCOL_FIELDS) for p in PROTOCOLS.values())

_SUMMARY = {
    "dexgraspbench": ("BODex's MuJoCo benchmark (DexGraspBench): pregrasp -> grasp -> squeeze (0.4 s each), then "
                      "10 m/s^2 x 0.1 kg along +-x, +-y, +-z for up to 2 s each, stop at the first failure; holds "
                      "when the object stays within 5 cm and 15 deg of its start; start penetration > 1 cm fails"),
    "gendexgrasp": ("GenDexGrasp's weak test: squeeze 0.3 s from the grasp, then 0.5 m/s^2 x mass along +-x, "
                    "+-y, +-z for 0.5 s each; holds when the object stays within 2 cm of its settled pose"),
}


def describe(name: str) -> str:
    """One line on what the protocol does."""
    return _SUMMARY[name]
