"""recompose engine: visual elements, the optimal crop (§5) and, later, the warp (§6).

Pure computation: arrays and dataclasses in, dataclasses out.
"""

from .crop import CropConfig, CropSolver, crop_energy, optimal_crop, parse_aspect
from .elements import Elements, ElementsError, FeatureLine, LineKind, SalientObject, line_kind
from .types import CropCandidate, CropResult, CropWindow, EngineWarning

__all__ = [
    "CropCandidate",
    "CropConfig",
    "CropResult",
    "CropSolver",
    "CropWindow",
    "Elements",
    "ElementsError",
    "EngineWarning",
    "FeatureLine",
    "LineKind",
    "SalientObject",
    "crop_energy",
    "line_kind",
    "optimal_crop",
    "parse_aspect",
]
