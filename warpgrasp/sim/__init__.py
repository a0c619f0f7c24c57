"""Physics for warpgrasp grasps (Newton + MuJoCo): the six-direction shake-test validator and the joint relaxation.

    report = warpgrasp.sim.validate(hand, obj, grasps)      # ValidationReport
    relaxed = warpgrasp.sim.relax(hand, obj, grasps)        # Grasps with contact-corrected joints
"""

from .options import SimOptions
from .relax import relax
from .validate import ValidationReport, validate

__all__ = ["validate", "relax", "SimOptions", "ValidationReport"]
