"""Checks at the engine's public boundary: one home for each.

:func:`check_frame` checks a picture's layout (array, shape, channels, sides, dtype) and
returns it as is; :func:`as_bgr8` checks one the same way and converts it to the
``(H, W, 3)`` uint8 BGR frame the stages work on; :func:`check_number`,
:func:`check_int`, :func:`check_bool` and :func:`check_numbers` check the configs' fields
(:mod:`engine.config`).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["as_bgr8", "check_bool", "check_frame", "check_int", "check_number", "check_numbers"]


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
    check_frame(a, name=name, channels=(3, 4))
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


def check_frame(frame, *, name: str = "frame", channels=(1, 2, 3, 4), dtypes=None, min_side: int = 1,
                max_side: int | None = None) -> np.ndarray:
    """Return ``frame`` as a C-contiguous array, unchanged, or raise ValueError saying why.

    Parameters
    ----------
    frame : ndarray of shape (H, W) or (H, W, C)
        Anything else (a list, another rank, ``C`` not in ``channels``) is an error.
    name : str
        The argument's name in the error.
    channels : tuple of int
        The channel counts allowed for a 3-D ``frame``.
    dtypes : tuple of dtype, optional
        The dtypes allowed; None allows any.
    min_side, max_side : int, optional
        Bounds on ``H`` and ``W``; ``min_side`` 1 rejects an empty frame.

    Examples
    --------
    >>> check_frame(np.zeros((2, 3, 4), np.uint16)).shape
    (2, 3, 4)
    >>> check_frame(np.zeros((0, 3), np.uint8))
    Traceback (most recent call last):
    ...
    ValueError: frame is empty, got shape (0, 3)
    """
    if not isinstance(frame, np.ndarray):
        raise ValueError(f"{name} must be a numpy array, got {type(frame).__name__}")
    if frame.ndim not in (2, 3) or (frame.ndim == 3 and frame.shape[2] not in channels):
        raise ValueError(f"{name} must be (H, W) or (H, W, C) with C in {_choices(channels)}, got shape {frame.shape}")
    if frame.shape[0] == 0 or frame.shape[1] == 0:
        raise ValueError(f"{name} is empty, got shape {frame.shape}")
    if frame.shape[0] < min_side or frame.shape[1] < min_side:
        raise ValueError(f"{name} sides must be >= {min_side} px, got shape {frame.shape}")
    if max_side is not None and (frame.shape[0] > max_side or frame.shape[1] > max_side):
        raise ValueError(f"{name} sides must be at most {max_side}, got shape {frame.shape}")
    if dtypes is not None and frame.dtype not in dtypes:
        names = ", ".join(np.dtype(d).name for d in dtypes)
        raise ValueError(f"{name} dtype must be one of {names}, got {frame.dtype}")
    return np.ascontiguousarray(frame)


def _choices(values) -> str:
    v = sorted(values)
    if len(v) > 2 and v == list(range(v[0], v[-1] + 1)):
        return f"{v[0]}..{v[-1]}"
    return " or ".join(str(x) for x in v)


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


def check_bool(obj, name: str) -> None:
    """Raise ValueError unless ``obj.name`` is a bool (numpy's included)."""
    v = getattr(obj, name)
    if not isinstance(v, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {v!r}")


def check_numbers(obj, name: str, count: int, lo: float, hi: float) -> None:
    """Raise ValueError unless ``obj.name`` is a sequence of ``count`` finite numbers,
    each in ``[lo, hi]``: the configs' check of a tuple field (weights, a pair of
    thresholds)."""
    v = getattr(obj, name)
    try:
        vals = tuple(v)
    except TypeError:
        vals = None
    if (vals is None or len(vals) != count
            or not all(not isinstance(x, bool) and isinstance(x, (int, float, np.integer, np.floating))
                       and math.isfinite(x) and lo <= x <= hi for x in vals)):
        raise ValueError(f"{name} must be {count} numbers in [{lo}, {hi}], got {v!r}")
