"""warpgrasp: grasp synthesis for any robot hand, heavy work in NVIDIA Warp kernels.

Public API (see README): load_hand, list_hands, load_object, ObjectModel.from_points, forward_kinematics,
hand_samples, Grasps.
"""

import os as _os

# In a source checkout kernels/ sits beside warpgrasp/; installed, it is warpgrasp/kernels. Either way the
# import name is warpgrasp.kernels.
_checkout = _os.path.dirname(_os.path.dirname(_os.path.abspath(__file__)))
if not _os.path.isdir(_os.path.join(_os.path.dirname(__file__), "kernels")) and _os.path.isfile(
        _os.path.join(_checkout, "kernels", "__init__.py")):
    __path__.append(_checkout)  # noqa: F821 (package __path__)

from .errors import (GraspFileError, HandDescriptionError, HandSpecError, ObjectError, OptionsError,  # noqa: E402
                     WarpGraspError)
from .grasps import Grasps  # noqa: E402
from .hand_model import list_hands, load_hand  # noqa: E402
from .kinematics import forward_kinematics, hand_samples, transform_samples  # noqa: E402
from .object_model import list_objects, load_object  # noqa: E402
from .types import HandModel, ObjectModel  # noqa: E402
from .options import PlanOptions  # noqa: E402
from .planner import plan, optimize, final_check, evaluate_energy  # noqa: E402
from ._version import __version__  # noqa: E402

# Heavier parts load on first use, so `import warpgrasp` stays quick and needs neither Newton nor torch.
_LAZY = {"validate": "warpgrasp.sim", "relax": "warpgrasp.sim", "SimOptions": "warpgrasp.sim",
         "ValidationReport": "warpgrasp.sim", "refine": "warpgrasp.scene", "plan_in_scene": "warpgrasp.scene",
         "contact_map": "warpgrasp.contact_maps", "fit_contact_map": "warpgrasp.gendex", "plan_held": "warpgrasp.held"}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'warpgrasp' has no attribute {name!r}")

__all__ = [
    "load_hand", "list_hands", "load_object", "list_objects", "HandModel", "ObjectModel", "Grasps",
    "forward_kinematics", "transform_samples", "hand_samples",
    "PlanOptions", "plan", "plan_held", "optimize", "final_check", "evaluate_energy",
    "validate", "relax", "SimOptions", "ValidationReport", "refine", "plan_in_scene", "contact_map", "fit_contact_map",
    "WarpGraspError", "HandDescriptionError", "HandSpecError", "ObjectError", "GraspFileError", "OptionsError",
]
