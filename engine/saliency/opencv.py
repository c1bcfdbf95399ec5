"""OpenCV's static saliency maps: cheap baselines to compare GBVS against."""

from __future__ import annotations

import cv2
import numpy as np

from ..validate import as_bgr8

__all__ = ["SpectralResidual", "FineGrained"]


def _rescale(m: np.ndarray) -> np.ndarray:
    m = np.asarray(m, dtype=np.float32)
    lo, hi = float(m.min()), float(m.max())
    if not hi > lo:
        return np.zeros_like(m)
    return (m - lo) / (hi - lo)


class SpectralResidual:
    """Hou & Zhang's spectral residual (``cv2.saliency``), computed on a 64-px copy.

    Examples
    --------
    >>> m = SpectralResidual()(np.zeros((48, 64, 3), np.uint8))
    >>> m.shape, m.dtype.name
    ((48, 64), 'float32')
    """

    name = "spectral"

    def __init__(self) -> None:
        self._impl = cv2.saliency.StaticSaliencySpectralResidual_create()

    def __call__(self, frame: np.ndarray) -> np.ndarray:
        img = as_bgr8(frame)
        ok, m = self._impl.computeSaliency(img)
        if not ok:
            return np.zeros(img.shape[:2], np.float32)
        return _rescale(cv2.resize(m, (img.shape[1], img.shape[0])))


class FineGrained:
    """Montabone & Soto's fine-grained saliency (``cv2.saliency``), on a ≤ 320-px copy."""

    name = "finegrained"

    def __init__(self, max_side: int = 320) -> None:
        self._impl = cv2.saliency.StaticSaliencyFineGrained_create()
        self.max_side = max_side

    def __call__(self, frame: np.ndarray) -> np.ndarray:
        img = as_bgr8(frame)
        h, w = img.shape[:2]
        s = min(1.0, self.max_side / max(h, w))
        small = cv2.resize(img, (max(1, round(w * s)), max(1, round(h * s))), interpolation=cv2.INTER_AREA)
        ok, m = self._impl.computeSaliency(small)
        if not ok:
            return np.zeros((h, w), np.float32)
        return _rescale(cv2.resize(np.asarray(m, np.float32), (w, h)))
