"""Options: the shared base of warpgrasp's frozen options dataclasses (PlanOptions, FitOptions, TrainOptions, ...).

A subclass is a `@dataclass(frozen=True)` that inherits `Options` and validates its fields in `__post_init__`,
with the `check_*` helpers below for the common rules, so every options class words its errors the same way:
"<Class>.<field> must be ..., got <value>".

    @dataclass(frozen=True)
    class StepOptions(Options):
        steps: int = 10
        lr: float = 0.01

        def __post_init__(self):
            check_numbers(self)
            check_positive(self, ["steps", "lr"])
"""

from __future__ import annotations

import dataclasses
import math
from typing import TypeVar

import numpy as np

from .errors import OptionsError

__all__ = ["Options", "check_numbers", "check_positive", "check_nonnegative", "check_within", "whole_number",
           "is_number"]

T = TypeVar("T", bound="Options")


class Options:
    """Mixin of frozen options dataclasses: `to_dict()` and `replace(**changes)` that names unknown fields."""

    __slots__ = ()

    def to_dict(self) -> dict:
        """Every field by name (nested options dataclasses become dicts too); JSON-ready for plain field types."""
        return dataclasses.asdict(self)

    def replace(self: T, **changes) -> T:
        """A copy with `changes` applied (validated again); unknown field names raise OptionsError."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise OptionsError(f"unknown {type(self).__name__} fields {sorted(unknown)}")
        return dataclasses.replace(self, **changes)


def check_numbers(opts, skip=(), allow_bool: bool = True, allow_inf=()) -> None:
    """Every field of `opts` except those in `skip` is an int or float, not NaN, and finite unless it is named in
    `allow_inf` (where inf means "no limit"): an infinite step size or weight would fill a search with NaNs.

    allow_bool=False also refuses True / False (bool is an int in Python) in every field checked.
    """
    cls = type(opts).__name__
    for f in dataclasses.fields(opts):
        if f.name in skip:
            continue
        v = getattr(opts, f.name)
        if (not allow_bool and isinstance(v, bool)) or not isinstance(v, (int, float)) or v != v:
            raise OptionsError(f"{cls}.{f.name} must be a number, got {v!r}")
        if not math.isfinite(v) and f.name not in allow_inf and f.type not in ("int", int):
            raise OptionsError(f"{cls}.{f.name} must be finite, got {v!r}")
        if f.type in ("int", int) and not isinstance(v, bool) and not (math.isfinite(v) and v == int(v)):
            raise OptionsError(f"{cls}.{f.name} must be a whole number, got {v!r}")
        if f.type in ("int", int) and not isinstance(v, (bool, int)):
            object.__setattr__(opts, f.name, int(v))  # 3.0 -> 3: counts feed range() and array shapes


def check_positive(opts, names) -> None:
    """Each named field is > 0."""
    for name in names:
        if getattr(opts, name) <= 0:
            raise OptionsError(f"{type(opts).__name__}.{name} must be > 0, got {getattr(opts, name)}")


def check_nonnegative(opts, names) -> None:
    """Each named field is >= 0."""
    for name in names:
        if getattr(opts, name) < 0:
            raise OptionsError(f"{type(opts).__name__}.{name} must be >= 0, got {getattr(opts, name)}")


def check_within(opts, names, low: float = 0.0, high: float = 1.0) -> None:
    """Each named field is within [low, high] (default: a fraction, [0, 1])."""
    for name in names:
        if not low <= getattr(opts, name) <= high:
            raise OptionsError(f"{type(opts).__name__}.{name} must be within [{low:g}, {high:g}], "
                               f"got {getattr(opts, name)}")


def is_number(value) -> bool:
    """value is a real number (int, float or numpy scalar; not a bool, a string or an array). NaN passes: range
    tests (`low <= value <= high`) refuse it."""
    return not isinstance(value, bool) and isinstance(value, (int, float, np.integer, np.floating))


def whole_number(value, name: str, minimum: int = 0, error=OptionsError) -> int:
    """A count or seed given by the caller: an int (or a float / numpy number with no fraction) >= minimum."""
    try:
        ok = not isinstance(value, bool) and float(value) == int(value)
    except (TypeError, ValueError, OverflowError):
        ok = False
    if not ok:
        raise error(f"{name} must be a whole number, got {value!r}")
    if int(value) < minimum:
        raise error(f"{name} must be >= {minimum}, got {int(value)}")
    return int(value)
