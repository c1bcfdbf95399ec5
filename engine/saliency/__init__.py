"""Saliency backends: callables that map a BGR frame to a map in [0, 1].

- :class:`GBVS`: Harel, Koch and Perona's graph-based visual saliency, after Harel's code;
- :class:`OnnxSaliency`: any saliency or salient-object ONNX model (``OnnxSaliency.shipped()``
  is the small model recompose ships, distilled from GBVS);
- :class:`SpectralResidual`, :class:`FineGrained`: OpenCV's cheap baselines.

:func:`make_saliency` builds one by name (``'gbvs'``, ``'spectral'``, ``'finegrained'``,
``'onnx'``, ``'onnx:PATH'``).
"""

from .gbvs import GBVS, GBVSMaps, compute_gbvs
from .onnx import ModelError, OnnxSaliency, shipped_model_path
from .opencv import FineGrained, SpectralResidual
from .registry import BACKENDS, make_saliency

__all__ = ["BACKENDS", "FineGrained", "GBVS", "GBVSMaps", "ModelError", "OnnxSaliency", "SpectralResidual",
           "compute_gbvs", "make_saliency", "shipped_model_path"]
