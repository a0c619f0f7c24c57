"""SimOptions: every parameter of the shake-test validator and the physics relaxation.

`protocol` picks a shake test (warpgrasp.sim.protocols, where each value is given with its source):
"dexgraspbench" (default, BODex's MuJoCo benchmark) or "gendexgrasp" (GenDexGrasp's weaker test). Every field
marked "protocol" below defaults to None and takes the protocol's value; a value given explicitly wins.
`replace(protocol=...)` re-derives the protocol fields that are not also given.
"measured" = chosen and checked here on the shipped hands with the MuJoCo C and mujoco_warp backends.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, fields

from ..errors import OptionsError
from ..option_base import Options, check_nonnegative, check_positive
from .protocols import DEFAULT_PROTOCOL, PROTOCOL_FIELDS, PROTOCOLS

__all__ = ["SimOptions", "BACKENDS", "COLLISIONS", "PROTOCOLS"]

BACKENDS = ("auto", "mujoco_cpu", "mujoco_warp")
COLLISIONS = ("auto", "hull", "decomposition")
DECOMPOSITIONS = ("vhacd", "coacd")
SQUEEZE = ("pose", "step", "off")
# limits where inf means "no limit"; any other infinite time, force or count would never end or fill with NaNs
_INFINITE_OK = ("max_drift", "max_rotation", "max_settle_drift", "max_start_penetration")
_STRINGS = ("protocol", "warp_schedule", "backend", "collision", "decomposition", "solver", "integrator", "cone",
            "squeeze", "drift_reference", "pregrasp")
_TUPLES = ("hand_solref", "hand_solimp")


@dataclass(frozen=True)
class SimOptions(Options):
    protocol: str = DEFAULT_PROTOCOL  # "dexgraspbench" | "gendexgrasp" (warpgrasp.sim.protocols)
    # --- backend -------------------------------------------------------------------------------------------------
    backend: str = "auto"  # "auto": MuJoCo C on CPU devices, mujoco_warp on CUDA. measured: C is fastest on CPU
    worlds: int = 3072  # mujoco_warp worlds per launch
    warp_schedule: str = "directions"  # mujoco_warp: "directions" = six worlds per grasp, one push direction each;
    # "queue" = one world per grasp, the directions in turn, a finished world takes the next grasp (warp_queue.py)
    threads: int = 0  # MuJoCo C: grasps simulated in this many threads (mj_step releases the GIL); 0 = CPU count
    early_exit: bool = True  # stop a grasp at its first failure (the verdict is the same; skipped drifts are NaN)
    steady_exit: bool = True  # end a push window once the object is at rest (drift.SteadyExit) where directions
    # run one after another (MuJoCo C; mujoco_warp's "queue"; "directions" runs every window in full). The window's
    # worst drift / rotation are those up to that time. measured: the full windows' verdict on 768 of 768 planned
    # grasps (4 hands x 4 untuned YCB objects), 2.6-8.4x faster (bench/validate.py --levers "steady exit")
    steady_time: float = 0.2  # s over which steady_exit measures the object's motion
    steady_speed: float = 0.005  # m/s: slower than this (and steady_rate) counts as at rest
    steady_rate: float = 0.05  # rad/s
    steady_margin: float = 2.0  # the rates, times this, kept up to the window's end must stay under the limits
    # --- sequence (protocol) ---------------------------------------------------------------------------------------
    dt: float | None = None  # s, MuJoCo timestep
    approach_time: float | None = None  # s pregrasp -> grasp (0: start at the grasp)
    approach_segments: int | None = None  # piecewise-constant targets per phase (approach and squeeze)
    settle_time: float | None = None  # s grasp -> squeeze
    squeeze: str | None = None  # "pose": Grasps.squeeze (else squeeze_fraction); "step": squeeze_* past q; "off"
    pregrasp: str = "grasps"  # approach start: "grasps" = Grasps.pregrasp when present (DGB: the data's pregrasp);
    # "open" = the grasp's wrist with the joints pregrasp_open_fraction toward open (no wrist travel)
    push_time: float | None = None  # s each push lasts at most
    push_accel: float | None = None  # m/s^2; push force = push_accel * object mass
    object_mass: float | None = None  # kg of the simulated object (inertia scaled); 0 = ObjectModel.mass
    check_interval: float = 0.02  # s between drift samples in a window (DGB samples every 0.2 s). measured
    # --- verdict (protocol) ----------------------------------------------------------------------------------------
    max_drift: float | None = None  # m; worst object displacement over a window, from drift_reference
    max_rotation: float | None = None  # rad; worst object rotation over a window
    drift_reference: str | None = None  # "start": pose before the hand moves; "settled": pose after squeezing
    max_settle_drift: float | None = None  # m; object motion while squeezing (start -> settled)
    max_start_penetration: float | None = None  # m; deeper hand-object contact at the grasp / start fails; 0 = off
    min_contacts: int = 1  # hand-object contacts needed at the end of settling (every protocol)
    # --- squeeze details -------------------------------------------------------------------------------------------
    squeeze_fraction: float = 0.15  # "pose" without Grasps.squeeze: joints this far toward closed (PlanOptions')
    pregrasp_open_fraction: float = 0.1  # no Grasps.pregrasp: grasp wrist, joints this far toward open (DGB's
    # DexGraspNet conversion: pregrasp = 0.9 q at the grasp wrist)
    squeeze_prismatic: float = 0.005  # "step": m toward the closed pose for prismatic joints. measured
    squeeze_revolute: float = 0.1  # "step": rad toward closed for revolute joints (~5 mm at a 5 cm lever). measured
    preopen: float = 0.0  # "step": start each joint this many squeeze steps away from closed (0 = at the grasp's q)
    # --- object ----------------------------------------------------------------------------------------------------
    object_density: float | None = None  # kg/m^3 (used when object_mass is 0); None = ObjectModel.mass / inertia
    friction: float | None = None  # sliding friction of hand and object (MuJoCo takes the max of a pair)
    condim: int | None = None  # MuJoCo contact dimensions: 3 sliding, 4 +torsional, 6 +rolling
    mu_torsional: float | None = None  # used when condim >= 4
    mu_rolling: float = 0.0001  # used when condim == 6
    hand_solref: tuple | None = None  # MuJoCo solref of the hand's geoms (timeconst s, damping ratio)
    hand_solimp: tuple | None = None  # MuJoCo solimp of the hand's geoms (dmin, dmax, width m)
    collision: str = "auto"  # "auto": convex hull if the mesh is (nearly) convex, else convex decomposition; "hull";
    # "decomposition". MuJoCo collides meshes as their convex hull, so non-convex objects need parts
    convex_tolerance: float = 0.002  # m: a mesh whose surface lies within this of its hull collides as the hull
    decomposition: str = "vhacd"  # "vhacd" (vhacdx, 2-3 s per YCB object) or "coacd" (the coacd package, as BODex's
    # assets; 11-55 s per YCB object, cached on disk). measured (bench/collision_geometry.py): CoACD stands less
    # proud on some scans, not all, and the strict verdicts of planned grasps barely change (101 vs 96 of 192)
    decomposition_max_parts: int = 32  # V-HACD maxConvexHulls. measured on 4 non-convex YCB scans x 4 hands, 512
    # planned grasps (bench/results/collision-geometry-reference-cpu-2026-12-17.json), verdicts equal to a fine
    # reference's (128 parts, 400k voxels): 8 / 16 / 32 / 64 parts 90.4 / 91.6 / 93.4 / 93.8%, shake test 0.76 /
    # 1.00 / 1.19 / 1.69x the time of 16 on the CPU; 1-2 s to decompose
    decomposition_resolution: int = 100000  # V-HACD voxel resolution. measured (400k default: 4x slower)
    coacd_threshold: float = 0.05  # CoACD concavity threshold (its default; BODex's assets)
    coacd_max_parts: int = 0  # CoACD max_convex_hull (parts merged down to this many); 0 = no limit
    maxhullvert: int = -1  # vertices per collision hull, -1 = no limit. measured: Newton's 64 shrinks round objects
    # --- hand drives -----------------------------------------------------------------------------------------------
    ke_prismatic: float | None = None  # N/m position gain of prismatic joints
    kd_prismatic: float | None = None  # N s/m
    ke_revolute: float | None = None  # N m/rad position gain of revolute joints
    kd_revolute: float | None = None  # N m s/rad
    ke_wrist: float = 20000.0  # N/m: the wrist's translation drive during the approach (a stiff mocap). measured
    kd_wrist: float = 400.0  # N s/m
    armature: float = 1e-3  # joint armature (kg m^2 or kg), keeps light finger links stable. measured
    hand_density: float | None = None  # kg/m^3 for hand links; None = keep the URDF inertials
    # --- MuJoCo solver ---------------------------------------------------------------------------------------------
    solver: str = "newton"  # MuJoCo constraint solver. measured: best per-step cost / accuracy
    integrator: str = "implicitfast"  # DGB; measured: stable with stiff drives
    cone: str | None = None  # friction cone
    impratio: float | None = None  # friction-to-normal impedance ratio
    iterations: int | None = None
    ls_iterations: int | None = None
    tolerance: float | None = None
    noslip_iterations: int | None = None  # MuJoCo's noslip solver passes (both backends)
    multiccd: bool | None = None  # several contacts per convex pair
    contact_margin: float = 0.0  # m
    contact_distance: float = 1e-4  # m; a sim contact counts in contact_count when its distance is <= this
    # --- physics relaxation (warpgrasp.sim.relax) ----------------------------------------------------------------
    relax_time: float = 0.3  # s of simulation with the wrist and object fixed. measured
    relax_gain_scale: float = 0.05  # drive gains times this during relax: soft drives let contacts push fingers out
    relax_object_mass_scale: float = 1e4  # object mass x this (the object stays put). measured

    def __post_init__(self):
        if not isinstance(self.protocol, str) or self.protocol not in PROTOCOLS:
            raise OptionsError(f"SimOptions.protocol must be one of {sorted(PROTOCOLS)}, got {self.protocol!r}")
        for name, value in PROTOCOLS[self.protocol].items():
            if getattr(self, name) is None:
                object.__setattr__(self, name, value)
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in _STRINGS:
                if not isinstance(v, str):
                    raise OptionsError(f"SimOptions.{f.name} must be a string, got {v!r}")
                continue
            if f.name in _TUPLES:
                if not (isinstance(v, (tuple, list)) and all(isinstance(x, (int, float)) and x == x for x in v)):
                    raise OptionsError(f"SimOptions.{f.name} must be a tuple of numbers, got {v!r}")
                object.__setattr__(self, f.name, tuple(float(x) for x in v))
                continue
            if v is None and f.name in ("object_density", "hand_density"):
                continue
            if isinstance(v, bool) and f.name not in ("multiccd", "early_exit", "steady_exit"):
                raise OptionsError(f"SimOptions.{f.name} must be a number, got {v!r}")
            if not isinstance(v, (int, float)) or v != v:
                raise OptionsError(f"SimOptions.{f.name} must be a number, got {v!r}")
            if v in (float("inf"), float("-inf")) and f.name not in _INFINITE_OK:
                raise OptionsError(f"SimOptions.{f.name} must be finite, got {v!r}")
            if "int" in str(f.type).split(" | ") and not isinstance(v, bool):
                if v != int(v):
                    raise OptionsError(f"SimOptions.{f.name} must be a whole number, got {v!r}")
                object.__setattr__(self, f.name, int(v))  # 3.0 -> 3: counts feed range() and array shapes
        choices = {"backend": BACKENDS, "collision": COLLISIONS, "decomposition": DECOMPOSITIONS,
                   "squeeze": SQUEEZE, "cone": ("elliptic", "pyramidal"),
                   "drift_reference": ("start", "settled"), "pregrasp": ("grasps", "open"),
                   "warp_schedule": ("directions", "queue")}
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise OptionsError(f"SimOptions.{name} must be one of {allowed}, got {getattr(self, name)!r}")
        if self.condim not in (1, 3, 4, 6):
            raise OptionsError(f"SimOptions.condim must be 1, 3, 4 or 6, got {self.condim}")
        if len(self.hand_solref) != 2 or len(self.hand_solimp) != 3:
            raise OptionsError("SimOptions.hand_solref needs 2 numbers and hand_solimp 3")
        check_positive(self, ["dt", "settle_time", "push_time", "max_drift", "max_rotation", "max_settle_drift",
                              "worlds", "iterations", "ls_iterations", "relax_time", "relax_gain_scale",
                              "relax_object_mass_scale", "decomposition_max_parts", "decomposition_resolution",
                              "coacd_threshold",
                              "approach_segments", "check_interval", "tolerance", "steady_time", "steady_speed",
                              "steady_rate", "steady_margin"])
        check_nonnegative(self, ["threads", "push_accel", "squeeze_prismatic", "squeeze_revolute", "preopen",
                                 "friction", "ke_prismatic", "kd_prismatic", "ke_revolute", "kd_revolute", "armature",
                                 "contact_margin", "contact_distance", "mu_torsional", "mu_rolling", "impratio",
                                 "approach_time", "object_mass", "max_start_penetration", "min_contacts",
                                 "noslip_iterations", "coacd_max_parts", "ke_wrist", "kd_wrist", "squeeze_fraction",
                                 "pregrasp_open_fraction"])
        for name in ("object_density", "hand_density"):
            v = getattr(self, name)
            if v is not None and v <= 0:
                raise OptionsError(f"SimOptions.{name} must be > 0 or None, got {v}")
        if self.dt > min(self.settle_time, self.push_time, self.check_interval):
            raise OptionsError(f"SimOptions.dt ({self.dt}) must not exceed settle_time, push_time and "
                               "check_interval")

    # -- steps ------------------------------------------------------------------------------------------------------
    def _steps(self, seconds: float) -> int:
        return max(1, int(round(seconds / self.dt)))

    @property
    def approach_steps(self) -> int:
        """Steps of the pregrasp -> grasp phase (0 without an approach)."""
        return 0 if self.approach_time <= 0 else self._steps(self.approach_time)

    @property
    def settle_steps(self) -> int:
        return self._steps(self.settle_time)

    @property
    def push_steps(self) -> int:
        return self._steps(self.push_time)

    @property
    def check_steps(self) -> int:
        """Steps between two drift samples in a push window."""
        return min(self._steps(self.check_interval), self.push_steps)

    @property
    def relax_steps(self) -> int:
        return self._steps(self.relax_time)

    @property
    def sim_seconds_per_grasp(self) -> float:
        """Simulated seconds of one grasp that holds (approach + squeeze + six full pushes)."""
        return self.approach_steps * self.dt + self.settle_steps * self.dt + 6 * self.push_steps * self.dt

    def replace(self, **changes) -> "SimOptions":
        """A copy with `changes`; a new `protocol` re-derives the protocol fields that `changes` does not set."""
        unknown = set(changes) - {f.name for f in fields(self)}
        if unknown:
            raise OptionsError(f"unknown SimOptions fields {sorted(unknown)}")
        if "protocol" in changes and changes["protocol"] != self.protocol:
            changes = {**{n: None for n in PROTOCOL_FIELDS if n not in changes}, **changes}
        return dataclasses.replace(self, **changes)
