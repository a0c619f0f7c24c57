"""Physics for warpgrasp grasps (Newton + MuJoCo): the six-direction shake-test validator and the joint relaxation.

    report = warpgrasp.sim.validate(hand, obj, grasps)      # ValidationReport, protocol "dexgraspbench"
    report = warpgrasp.sim.validate(hand, obj, grasps, options=SimOptions(protocol="gendexgrasp"))
    relaxed = warpgrasp.sim.relax(hand, obj, grasps, check_options=plan_options)   # contact-corrected joints

Modules: protocols (the shake tests as data), options (SimOptions), scene (the compiled hand + object model),
steppers (MuJoCo C threads, mujoco_warp worlds), drift (worst-drift rule), validate, relax, cli.
sim never imports the planner: thresholds come from the caller.
"""

from .options import SimOptions
from .protocols import DEFAULT_PROTOCOL, PROTOCOLS
from .relax import relax
from .validate import ValidationReport, validate

__all__ = ["validate", "relax", "SimOptions", "ValidationReport", "PROTOCOLS", "DEFAULT_PROTOCOL"]
