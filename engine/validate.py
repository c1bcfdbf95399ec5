"""Checks at the engine's public boundary."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["as_bgr8", "check_int", "check_number"]


def as_bgr8(frame, *, name: str = "frame") -> np.ndarray:
    """Return ``frame`` as an (H, W, 3) uint8 BGR array, or raise ValueError saying why.

    Accepted: (H, W) grey, (H, W, 1), (H, W, 3) BGR and (H, W, 4) BGRA, as uint8,
    uint16 (scaled by 1/257), bool, or float in [0, 1]. NaN or infinite values,
    other shapes and empty arrays are errors.

    Examples
    --------
    >>> as_bgr8(np.zeros((2, 3), np.uint16)).shape
    (2, 3, 3)
    """
    a = np.asarray(frame)
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[..., 0]
    if a.ndim not in (2, 3) or (a.ndim == 3 and a.shape[2] not in (3, 4)):
        raise ValueError(f"{name} must be (H, W), (H, W, 3) or (H, W, 4), got shape {a.shape}")
    if a.shape[0] == 0 or a.shape[1] == 0:
        raise ValueError(f"{name} is empty, got shape {a.shape}")
    if a.dtype == np.uint8:
        pass
    elif a.dtype == np.uint16:
        a = (a.astype(np.uint32) * 255 + 32767) // 65535
        a = a.astype(np.uint8)
    elif a.dtype == bool:
        a = a.astype(np.uint8) * 255
    elif np.issubdtype(a.dtype, np.floating):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} has NaN or infinite values")
        if a.min() < 0 or a.max() > 1:
            raise ValueError(f"{name} as floats must lie in [0, 1], got [{a.min():g}, {a.max():g}]")
        a = np.round(a * 255).astype(np.uint8)
    else:
        raise ValueError(f"{name} must be uint8, uint16, bool or float, got {a.dtype}")
    if a.ndim == 2:
        a = np.repeat(a[..., None], 3, axis=2)
    elif a.shape[2] == 4:
        a = a[..., :3]
    return np.ascontiguousarray(a)


def check_number(obj, name: str, lo: float, hi: float, *, lo_open: bool = False) -> None:
    """Raise ValueError unless ``obj.name`` is a finite number in ``[lo, hi]`` (``(lo, hi]``
    with ``lo_open``): the configs' field check."""
    v = getattr(obj, name)
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(v):
        raise ValueError(f"{name} must be a number, got {v!r}")
    if v < lo or v > hi or (lo_open and v == lo):
        raise ValueError(f"{name} must lie in {'(' if lo_open else '['}{lo}, {hi}], got {v}")


def check_int(obj, name: str, lo: int) -> None:
    """Raise ValueError unless ``obj.name`` is an int (not a bool) of at least ``lo``."""
    v = getattr(obj, name)
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
        raise ValueError(f"{name} must be an int >= {lo}, got {v!r}")
