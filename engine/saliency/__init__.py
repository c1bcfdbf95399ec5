"""Saliency backends: callables that map a BGR frame to a map in [0, 1]."""

from .gbvs import GBVS, GBVSMaps, compute_gbvs

__all__ = ["GBVS", "GBVSMaps", "compute_gbvs"]
