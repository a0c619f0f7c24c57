"""Warp device names: one place that turns a user's device argument into the name every model stores."""

from __future__ import annotations

import os

import warp as wp

from .errors import OptionsError

__all__ = ["resolve_device", "check_same_device", "cpu_workers"]


def resolve_device(device=None) -> str:
    """Warp device name; None -> Warp's default (the first CUDA device if there is one, else CPU)."""
    try:
        return str(wp.get_device(device))
    except Exception as e:
        raise OptionsError(f"unknown or unavailable Warp device {device!r} ({e}); use 'cpu' or 'cuda:N'") from e


def cpu_workers(device, threads: int = 0) -> int:
    """Threads for work split over a device's cores: 1 on CUDA (one stream does the work), else `threads`, else
    (0 or None) one per core."""
    if wp.get_device(device).is_cuda:
        return 1
    return max(1, int(threads) if threads else (os.cpu_count() or 1))


def check_same_device(hand, obj) -> None:
    """Raise OptionsError unless hand is a HandModel and obj an ObjectModel on one device."""
    from .types import HandModel, ObjectModel

    if not isinstance(hand, HandModel):
        raise OptionsError(f"hand must be a HandModel (wg.load_hand({hand!r}) loads one), got {type(hand).__name__}")
    if not isinstance(obj, ObjectModel):
        raise OptionsError(f"object must be an ObjectModel (wg.load_object(...) loads one), got {type(obj).__name__}")
    if hand.device != obj.device:
        raise OptionsError(f"hand is on '{hand.device}' but object on '{obj.device}'; load both on one device")
