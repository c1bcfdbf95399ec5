"""Saliency backends by name: ``gbvs``, ``spectral``, ``finegrained``, ``onnx:PATH``."""

from __future__ import annotations

from typing import Callable

import numpy as np

__all__ = ["make_saliency", "BACKENDS"]

BACKENDS = ("gbvs", "spectral", "finegrained", "onnx:PATH")


def make_saliency(spec: str = "gbvs") -> Callable[[np.ndarray], np.ndarray]:
    """Build a saliency backend from its name.

    Every backend is a callable: frame (H, W, 3) uint8 BGR -> map (H, W) float32 in [0, 1].

    Parameters
    ----------
    spec : str
        ``'gbvs'`` (the default, Harel et al.), ``'spectral'`` or ``'finegrained'``
        (OpenCV's baselines), ``'onnx'`` (the model shipped with recompose) or
        ``'onnx:PATH'`` (any saliency or salient-object ONNX model).

    Examples
    --------
    >>> make_saliency("spectral")(np.zeros((32, 32, 3), np.uint8)).shape
    (32, 32)
    """
    name, _, arg = str(spec).partition(":")
    name = name.strip().lower()
    if name == "gbvs" and not arg:
        from .gbvs import GBVS

        return GBVS()
    if name == "spectral" and not arg:
        from .opencv import SpectralResidual

        return SpectralResidual()
    if name == "finegrained" and not arg:
        from .opencv import FineGrained

        return FineGrained()
    if name == "onnx":
        from .onnx import OnnxSaliency

        return OnnxSaliency(arg) if arg else OnnxSaliency.shipped()
    raise ValueError(f"saliency must be one of {', '.join(BACKENDS)}, got {spec!r}")
