"""SimOptions: every parameter of the shake-test validator and the physics relaxation.

Sources: "GenDexGrasp eval" = the simulation test of GenDexGrasp (Li et al., ICRA 2023): wrist fixed, gravity off,
the object pushed along +-x, +-y, +-z one after another at 0.5 m/s^2, success when it moves less than 2 cm.
"measured" = chosen and checked here on the shipped parallel_jaw / barrett hands with the MuJoCo C and mujoco_warp
backends (the prototype study that preceded warpgrasp.sim).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace

from ..errors import OptionsError

__all__ = ["SimOptions", "BACKENDS", "COLLISIONS"]

BACKENDS = ("auto", "mujoco_cpu", "mujoco_warp")
COLLISIONS = ("auto", "hull", "decomposition")


@dataclass(frozen=True)
class SimOptions:
    # --- backend -------------------------------------------------------------------------------------------------
    backend: str = "auto"  # "auto": MuJoCo C on CPU devices, mujoco_warp on CUDA. measured: C is fastest on CPU
    worlds: int = 384  # mujoco_warp worlds per call (6 per grasp, one push direction each). measured: fills a GPU
    threads: int = 0  # MuJoCo C: grasps simulated in this many threads (mj_step releases the GIL); 0 = CPU count
    # --- time ------------------------------------------------------------------------------------------------------
    dt: float = 0.002  # s, MuJoCo timestep. measured: stable for the shipped hands with implicitfast
    settle_time: float = 0.3  # s of squeezing before the pushes. measured: contacts settle in 0.2-0.3 s
    push_time: float = 0.5  # s each push lasts. GenDexGrasp eval (force applied over a short window)
    # --- shake test ----------------------------------------------------------------------------------------------
    push_accel: float = 0.5  # m/s^2; push force = push_accel * object mass. GenDexGrasp eval
    max_drift: float = 0.02  # m; object displacement limit in every direction. GenDexGrasp eval (2 cm)
    max_rotation: float = 0.5  # rad; object rotation limit in every direction. measured (catches pivoting grasps)
    max_settle_drift: float = 0.02  # m; more motion while squeezing = the object was ejected (initial penetration); the
    # same 2 cm as the push limit: multi-finger squeezes legitimately shift the object by ~1 cm (measured, Allegro)
    # --- squeeze (closing target during the test) ----------------------------------------------------------------
    squeeze_prismatic: float = 0.005  # m toward the closed pose for prismatic joints. measured
    squeeze_revolute: float = 0.1  # rad toward the closed pose for revolute joints (~5 mm at a 5 cm lever). measured
    preopen: float = 0.0  # start each joint this many squeeze steps away from closed (0 = at the grasp's q)
    # --- object ----------------------------------------------------------------------------------------------------
    object_density: float | None = None  # kg/m^3; None = use ObjectModel.mass / inertia (load_object's density)
    friction: float = 1.0  # sliding friction of hand and object (MuJoCo takes the max of a pair). measured
    condim: int = 3  # MuJoCo contact dimensions on the object: 3 sliding, 4 +torsional, 6 +rolling. measured
    mu_torsional: float = 0.005  # used when condim >= 4
    mu_rolling: float = 0.0001  # used when condim == 6
    collision: str = "auto"  # "auto": convex hull if the mesh is (nearly) convex, else convex decomposition; "hull";
    # "decomposition". MuJoCo collides meshes as their convex hull, so non-convex objects need parts
    convex_tolerance: float = 0.002  # m: a mesh whose surface lies within this of its hull collides as the hull
    decomposition_max_parts: int = 16  # V-HACD maxConvexHulls. measured: 2-3 s per YCB object
    decomposition_resolution: int = 100000  # V-HACD voxel resolution. measured (400k default: 4x slower)
    maxhullvert: int = -1  # vertices per collision hull, -1 = no limit. measured: Newton's 64 shrinks round objects
    # --- hand drives -----------------------------------------------------------------------------------------------
    ke_prismatic: float = 2000.0  # N/m position gain of prismatic joints. measured
    kd_prismatic: float = 20.0  # N s/m
    ke_revolute: float = 10.0  # N m/rad position gain of revolute joints. measured
    kd_revolute: float = 0.2  # N m s/rad
    armature: float = 1e-3  # joint armature (kg m^2 or kg), keeps light finger links stable. measured
    hand_density: float | None = None  # kg/m^3 for hand links; None = keep the URDF inertials
    # --- MuJoCo solver -------------------------------------------------------------------------------------------
    solver: str = "newton"  # MuJoCo constraint solver. measured: best per-step cost / accuracy
    integrator: str = "implicitfast"  # measured: stable with stiff drives at dt = 2 ms
    cone: str = "elliptic"  # friction cone. measured: pyramidal lets objects creep under push
    impratio: float = 10.0  # friction-to-normal impedance ratio; stops slip under sustained push. measured
    iterations: int = 50
    ls_iterations: int = 20
    multiccd: bool = True  # several contacts per convex pair (face-face patches resist pivoting). measured
    contact_margin: float = 0.0  # m
    contact_distance: float = 1e-4  # m; a sim contact counts in contact_count when its distance is <= this
    # --- physics relaxation (warpgrasp.sim.relax) ----------------------------------------------------------------
    relax_time: float = 0.3  # s of simulation with the wrist and object fixed. measured
    relax_gain_scale: float = 0.05  # drive gains times this during relax: soft drives let contacts push fingers out
    relax_object_mass_scale: float = 1e4  # object mass x this (the object stays put). measured

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in ("backend", "collision", "solver", "integrator", "cone"):
                if not isinstance(v, str):
                    raise OptionsError(f"SimOptions.{f.name} must be a string, got {v!r}")
                continue
            if v is None and f.name in ("object_density", "hand_density"):
                continue
            if isinstance(v, bool) and f.name != "multiccd":
                raise OptionsError(f"SimOptions.{f.name} must be a number, got {v!r}")
            if not isinstance(v, (int, float)) or v != v:
                raise OptionsError(f"SimOptions.{f.name} must be a number, got {v!r}")
        if self.backend not in BACKENDS:
            raise OptionsError(f"SimOptions.backend must be one of {BACKENDS}, got {self.backend!r}")
        if self.collision not in COLLISIONS:
            raise OptionsError(f"SimOptions.collision must be one of {COLLISIONS}, got {self.collision!r}")
        if self.cone not in ("elliptic", "pyramidal"):
            raise OptionsError(f"SimOptions.cone must be 'elliptic' or 'pyramidal', got {self.cone!r}")
        if self.condim not in (1, 3, 4, 6):
            raise OptionsError(f"SimOptions.condim must be 1, 3, 4 or 6, got {self.condim}")
        positive = ["dt", "settle_time", "push_time", "max_drift", "max_rotation", "max_settle_drift", "worlds",
                    "iterations", "ls_iterations", "relax_time", "relax_gain_scale", "relax_object_mass_scale",
                    "decomposition_max_parts", "decomposition_resolution"]
        for name in positive:
            if getattr(self, name) <= 0:
                raise OptionsError(f"SimOptions.{name} must be > 0, got {getattr(self, name)}")
        nonneg = ["threads", "push_accel", "squeeze_prismatic", "squeeze_revolute", "preopen", "friction",
                  "ke_prismatic", "kd_prismatic", "ke_revolute", "kd_revolute", "armature", "contact_margin",
                  "contact_distance", "mu_torsional", "mu_rolling", "impratio"]
        for name in nonneg:
            if getattr(self, name) < 0:
                raise OptionsError(f"SimOptions.{name} must be >= 0, got {getattr(self, name)}")
        for name in ("object_density", "hand_density"):
            v = getattr(self, name)
            if v is not None and v <= 0:
                raise OptionsError(f"SimOptions.{name} must be > 0 or None, got {v}")
        if self.dt > min(self.settle_time, self.push_time):
            raise OptionsError(f"SimOptions.dt ({self.dt}) must not exceed settle_time and push_time")

    @property
    def settle_steps(self) -> int:
        return max(1, int(round(self.settle_time / self.dt)))

    @property
    def push_steps(self) -> int:
        return max(1, int(round(self.push_time / self.dt)))

    @property
    def relax_steps(self) -> int:
        return max(1, int(round(self.relax_time / self.dt)))

    def to_dict(self) -> dict:
        return asdict(self)

    def replace(self, **changes) -> "SimOptions":
        unknown = set(changes) - {f.name for f in fields(self)}
        if unknown:
            raise OptionsError(f"unknown SimOptions fields {sorted(unknown)}")
        return replace(self, **changes)
