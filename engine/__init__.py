"""recompose engine: visual elements (§4.2), the optimal crop (§5) and the warp (§6).

Pure computation: arrays and dataclasses in, dataclasses out.
"""

from .crop import CropConfig, CropSolver, crop_energy, optimal_crop, parse_aspect
from .elements import Elements, ElementsError, FeatureLine, LineKind, SalientObject, line_kind
from .types import CropCandidate, CropResult, CropWindow
from .detect import DetectConfig, DetectResult, ElementDetector, detect_elements
from .mesh import Mesh, MeshConfig, MeshError, build_mesh
from .pipeline import Recomposer, RecomposeResult
from .render import WarpRenderer, inverse_map, render_warp
from .warp import WarpConfig, WarpError, WarpResult, WarpSolver, elements_in_window
from .stream import CameraHint, FrameResult, SmoothingConfig, StreamConfig, StreamEngine

__all__ = [
    "DetectConfig",
    "DetectResult",
    "ElementDetector",
    "Mesh",
    "MeshConfig",
    "MeshError",
    "RecomposeResult",
    "Recomposer",
    "WarpConfig",
    "WarpError",
    "WarpRenderer",
    "WarpResult",
    "WarpSolver",
    "build_mesh",
    "detect_elements",
    "elements_in_window",
    "inverse_map",
    "render_warp",
    "CropCandidate",
    "CropConfig",
    "CropResult",
    "CropSolver",
    "CropWindow",
    "Elements",
    "ElementsError",
    "FeatureLine",
    "LineKind",
    "SalientObject",
    "crop_energy",
    "line_kind",
    "optimal_crop",
    "parse_aspect",
    "CameraHint",
    "FrameResult",
    "SmoothingConfig",
    "StreamConfig",
    "StreamEngine",
]
