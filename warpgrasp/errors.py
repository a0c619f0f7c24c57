"""Error classes. Every message says what was wrong, which value or element, and what to do."""

__all__ = ["WarpGraspError", "HandDescriptionError", "HandSpecError", "ObjectError", "GraspFileError", "OptionsError"]


class WarpGraspError(ValueError):
    """Base class of every error warpgrasp raises on bad input."""


class HandDescriptionError(WarpGraspError):
    """A URDF / MJCF hand description cannot be used (missing file, bad joint, cycle, ...)."""


class HandSpecError(WarpGraspError):
    """A hand spec.yaml is malformed or names links / joints that do not exist."""


class ObjectError(WarpGraspError):
    """An object mesh or point cloud cannot be used (empty, NaN, degenerate, ...)."""


class FieldTooLargeError(ObjectError):
    """An object's distance field would exceed the memory limit (an object metres across, or a mesh in mm)."""


class GraspFileError(WarpGraspError):
    """A grasp file or array does not match the hand (wrong shape, other hand's DOF, ...)."""


class OptionsError(WarpGraspError):
    """An options value is out of its valid range."""
