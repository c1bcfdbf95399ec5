"""The streaming engine: one frame after another, with the state that carries over.

:class:`StreamEngine` runs saliency, elements, the crop (§5) and a camera hint on each
frame of a stream (``mode='hints'``), or the whole chain with the warp (§6) and the
rendered picture (``mode='recompose'``). Pure computation: frames in, dataclasses out.

What is kept from frame to frame (DESIGN.md, "What persists from frame to frame")
----------------------------------------------------------------------------------
- the :class:`~engine.crop.CropSolver`: one OSQP object, warm starts, the last winning
  region solved first and pruning (never reset between frames of one stream, so the
  answer is still the global optimum, only found faster);
- the element detector with the saliency backend's constant parts (GBVS caches them
  per size);
- a grey thumbnail of the last frame: the global camera motion between two frames is
  measured on it by phase correlation, and the change of the picture *after* that
  motion (mean absolute grey-level difference) decides what may be reused:

  * the last saliency map, moved with the camera, while the change stays under
    ``saliency_reuse`` (and it is at most ``saliency_every - 1`` frames old);
  * the last objects and lines, moved with the camera, while the change stays under
    ``detect_reuse`` (re-detected at least every ``detect_every`` frames);
  * face boxes, moved with the camera, between runs of the face detector (every
    ``face_every`` frames);

- element tracks: objects matched by box overlap or centroid distance, lines by angle
  and offset, after the camera motion; every object and line carries a stable integer
  ``extra["id"]`` (a new one for a new element; a lost track is remembered for a few
  frames);
- the shown framing and a One-Euro filter on its window ``(cx, cy, w)``, in
  content-locked coordinates (the filter's state moves with the camera), with
  hysteresis: a framing of another region replaces the shown one only when its energy
  is lower by the relative margin ``hysteresis``; in ``'recompose'`` mode the window
  also moves relative to the scene no more than the camera did (at most ``follow`` of
  the camera's motion for its own reframing: :meth:`~engine.motion.Framing.follow`),
  so the video is a steady virtual camera that stops when the camera stops; and where
  that window would cut an object, the best window that cuts none in a box within the
  camera's motion of it is shown (the crop solved exactly in that box), else the window
  moves toward one by ``follow`` of the camera's motion (:meth:`StreamEngine._whole`;
  issue 11);
- in ``'recompose'`` mode the :class:`~engine.warp.WarpSolver` and the
  :class:`~engine.render.WarpRenderer`; the last warp is reused (only re-rendered
  through the new window) while it is valid for the frame's content: the elements,
  seen in the cropped picture I_S, have moved less than ``warp_reuse`` of its width
  since it was solved and each object's box still overlaps its old one (IoU >=
  ``warp_reuse_iou``, 0.9);
- the picture shown on the last frame: a newly solved warp is blended in from it over
  ``warp_blend_s`` seconds (the picture never jumps from one warp to the next).

A colour-histogram distance above ``scene_cut`` or a change of frame size resets all of
it (``FrameResult.reset`` says why).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import cv2
import numpy as np
from scipy.spatial import cKDTree

from .validate import as_bgr8, check_int, check_number
from .coach import CameraHint, Coach, CoachConfig, camera_hint
from .config import aspect_in_limits
from .crop import CropConfig, CropSolver
from .detect import DetectConfig, ElementDetector, resize_long, detect_faces
from .elements import Elements, SalientObject
from .geometry import box_cut, box_iou
from .motion import EDGE_SCALE, Framing, Motion, MotionEstimator, shift_elements, window_inside
from .distortion import distortion, flipped
from .mesh import locate
from .pipeline import aspect_changes, crop_alone, output_size, pixel_cover, render_or_crop, source_size
from .tracks import Tracks
from .types import CropResult, CropWindow
from .warp import NUMERICAL_ERRORS, WarpConfig, WarpResult, WarpSolver, elements_in_window

__all__ = ["CameraHint", "FaceSchedule", "FrameResult", "SaliencyReuse", "SmoothingConfig", "StreamConfig",
           "StreamEngine", "camera_hint"]

_MODES = ("hints", "recompose")
_FARTHER = (4.0, 16.0)  # recompose: the boxes a whole window is looked for in, times the camera's motion
_WIDTH_REACH = 0.5  # ... and how far each may widen or narrow (each side), as a share of its edges' reach
_THUMB_SIDE = 160  # long side of the thumbnail used for motion, change and scene cuts
_MIN_MOTION_SIDE = 8  # phase correlation needs a thumbnail at least this wide and high
_STAGES = ("saliency", "objects", "faces", "lines", "crop", "filter", "hint", "warp", "render", "total")


# ----------------------------------------------------------------------------------
# Configuration
# ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class SmoothingConfig:
    """The One-Euro filter (Casiez, Roussel and Vogel, CHI 2012) on the window.

    The window's centre ``(cx, cy)`` and width ``w`` are filtered, in fractions of the
    frame width. A first-order low-pass whose cut-off rises with the speed:
    ``cutoff = min_cutoff + beta·|speed|`` (speed in frame widths per second, itself
    low-passed at ``d_cutoff``). At rest the window hardly moves (the hand-shake and
    the detection noise are filtered at ``min_cutoff``); a real change of framing is
    followed quickly.

    Parameters
    ----------
    fps : float
        The stream's frame rate (the filter's time step is ``1 / fps``).
    min_cutoff : float
        Cut-off at rest, in Hz.
    beta : float
        How much the cut-off rises with the speed, in Hz per (frame width / s).
    d_cutoff : float
        Cut-off of the speed estimate, in Hz.
    max_speed : float
        The filtered window moves (relative to the scene) by at most this many frame
        widths per second, in each of cx, cy and w: a change of framing is a glide,
        never a jump. 0 leaves the speed free.
    follow : float
        ``'recompose'`` mode (:meth:`engine.motion.Framing.follow`): the window's own
        motion relative to the scene is at most this share of the camera's motion on
        the frame (the smaller of this frame's and its low-pass at ``d_cutoff``), and
        never more than the camera's motion, unless the frame's edges push it; there
        ``max_speed`` does not apply. A steady virtual camera that never moves more
        than the real one did, and stops when it stops. In [0, 1]. (On a frame where
        that window would cut an object, :meth:`StreamEngine._whole` may add this share
        once more to get to one that cuts none.)
    rest_speed : float
        ``'recompose'`` mode: frame widths per second the window may still move toward
        its target on top of that, e.g. on a locked-off camera (0: it holds still).
    min_width : float
        The filtered (or followed) window is never narrower than the narrowest framing
        the crop proposed, or than this share of the frame's width where that is
        narrower; in (0, 1].
    """

    fps: float = 30.0
    min_cutoff: float = 0.3
    beta: float = 1.0
    d_cutoff: float = 1.0
    max_speed: float = 0.2
    follow: float = 0.5
    rest_speed: float = 0.0
    min_width: float = 0.5

    def __post_init__(self) -> None:
        for name in ("fps", "min_cutoff", "d_cutoff"):
            check_number(self, name, 0.0, math.inf, lo_open=True)
        for name in ("beta", "max_speed", "rest_speed"):
            check_number(self, name, 0.0, math.inf)
        check_number(self, "follow", 0.0, 1.0)
        check_number(self, "min_width", 0.0, 1.0, lo_open=True)


@dataclass(frozen=True)
class StreamConfig:
    """Parameters of the streaming engine.

    Parameters
    ----------
    mode : {'hints', 'recompose'}
        ``'hints'``: saliency, elements, the crop and the camera hint, no warp.
        ``'recompose'``: also the warp and the rendered picture.
    crop : CropConfig, optional
        The crop operator's parameters. ``top_k`` (default 2) alternatives are what the
        hysteresis compares the shown framing against.
    warp : WarpConfig, optional
        The warp operator's parameters (``'recompose'`` mode).
    smoothing : SmoothingConfig, optional
        The temporal filter on the window.
    hysteresis : float
        Relative energy margin: a framing of another region replaces the shown one only
        when ``E_new < (1 - hysteresis)·E_shown``.
    match_iou : float
        A candidate whose window overlaps the shown one by this IoU is the same framing.
    scene_cut : float
        Bhattacharyya distance between the colour histograms of two consecutive frames
        above which the state is reset (0 = same colours, 1 = disjoint).
    fov_deg : float
        Horizontal field of view, for the pan in degrees.
    face_every : int
        Run the face detector every N frames and move its boxes with the camera in
        between; 0 turns faces off. Used when the engine builds its own detector.
    saliency_reuse : float
        Mean absolute grey-level change (0–255, after the camera motion) under which
        the last saliency map, moved with the camera, is reused; 0 never reuses.
    saliency_every : int
        Compute the saliency map at least every N frames.
    detect_reuse : float
        Change under which the last objects and lines, moved with the camera, are
        reused; 0 detects on every frame.
    detect_every : int
        Detect the objects and lines at least every N frames.
    warp_reuse : float
        ``'recompose'``: the last warp is reused (re-rendered through the new window)
        while no element of I_S has moved by more than this fraction of I_S's width
        since it was solved (0.01: 6 px at 640 px), every object's box still overlaps
        the one it was solved for by IoU >= ``warp_reuse_iou``, and I_S and the output
        have the same size; else a new warp is solved. 0 solves every frame.
    warp_reuse_iou : float
        ``'recompose'``: the box overlap (IoU) with the one it was solved for that each
        object needs for the last warp to be reused; in (0, 1].
    warp_blend_s : float
        ``'recompose'``: a newly solved warp is not shown at once but blended in from
        the picture shown before over this many seconds (at the smoothing's ``fps``,
        30 by default); 0 switches at once.
    width_scale, out_size_wh : optional
        Output size in ``'recompose'`` mode (see :func:`engine.pipeline.output_size`);
        by default the input's. A stream that changes the aspect chooses its window at
        the output's aspect and scales it uniformly (:func:`stream_output_size`): on the
        hand-held pans of ``tools/eval_warp.py`` the bounded warp kept the objects'
        shapes while retargeting on a quarter of the frames only, and the others were the
        crop squeezed, every subject stretched by the change of aspect.
    track_confirm : int
        Detections a new object or line needs before it counts (at once right after
        a reset).
    track_hold : int
        Detections a lost object or line is still reported, moved with the camera.
    track_memory : int
        Detections a lost track's id is remembered (so that it comes back).
    track_iou : float
        A detected object continues a track whose box (moved with the camera) it
        overlaps by at least this IoU ...
    track_distance : float
        ... or whose centroid is nearer than this fraction of the frame width (the
        nearer, the better the match).
    track_angle_deg : float
        A detected line continues a track (moved with the camera) whose direction
        differs by less than this many degrees, ...
    track_offset : float
        ... whose line its midpoint lies off by less than this fraction of the frame
        width ...
    track_along : float
        ... and whose midpoint is nearer than this fraction of the frame width.
    pan_deadzone : float
        The hint says nothing about a pan under this fraction of the frame.
    zoom_deadzone : float
        ... nor about a zoom factor under this.
    tilt_min_deg : float
        ... nor about a horizon tilted by less than this.
    horizon_weight : float
        A horizontal line is a horizon when its saliency times its length is at least
        this fraction of the frame width.
    coach : CoachConfig, optional
        The viewfinder coach that makes each frame's hint (:mod:`engine.coach`).
    """

    mode: str = "hints"
    crop: CropConfig | None = None
    warp: WarpConfig | None = None
    smoothing: SmoothingConfig | None = None
    hysteresis: float = 0.15
    match_iou: float = 0.6
    scene_cut: float = 0.5
    fov_deg: float = 66.0
    face_every: int = 10
    saliency_reuse: float = 6.0
    saliency_every: int = 5
    detect_reuse: float = 4.0
    detect_every: int = 3
    warp_reuse: float = 0.01
    warp_reuse_iou: float = 0.9
    warp_blend_s: float = 0.4
    width_scale: float | None = None
    out_size_wh: tuple[int, int] | None = None
    track_confirm: int = 2
    track_hold: int = 2
    track_memory: int = 6
    track_iou: float = 0.3
    track_distance: float = 0.06
    track_angle_deg: float = 8.0
    track_offset: float = 0.04
    track_along: float = 0.3
    pan_deadzone: float = 0.02
    zoom_deadzone: float = 1.03
    tilt_min_deg: float = 1.0
    horizon_weight: float = 0.3
    coach: CoachConfig | None = None

    def __post_init__(self) -> None:
        if self.mode not in _MODES:
            raise ValueError(f"mode must be one of {_MODES}, got {self.mode!r}")
        if self.crop is not None and not isinstance(self.crop, CropConfig):
            raise ValueError(f"crop must be a CropConfig or None, got {type(self.crop).__name__}")
        if self.warp is not None and not isinstance(self.warp, WarpConfig):
            raise ValueError(f"warp must be a WarpConfig or None, got {type(self.warp).__name__}")
        if self.coach is not None and not isinstance(self.coach, CoachConfig):
            raise ValueError(f"coach must be a CoachConfig or None, got {type(self.coach).__name__}")
        if self.smoothing is not None and not isinstance(self.smoothing, SmoothingConfig):
            raise ValueError(f"smoothing must be a SmoothingConfig or None, got {type(self.smoothing).__name__}")

        check_number(self, "hysteresis", 0.0, 0.99)
        check_number(self, "match_iou", 0.0, 1.0, lo_open=True)
        check_number(self, "scene_cut", 0.0, 1.0, lo_open=True)
        check_number(self, "fov_deg", 0.0, 179.0, lo_open=True)
        check_number(self, "saliency_reuse", 0.0, 255.0)
        check_number(self, "detect_reuse", 0.0, 255.0)
        check_number(self, "warp_reuse", 0.0, 1.0)
        check_number(self, "warp_reuse_iou", 0.0, 1.0, lo_open=True)
        check_number(self, "warp_blend_s", 0.0, 60.0)
        check_number(self, "pan_deadzone", 0.0, 1.0)
        check_number(self, "zoom_deadzone", 1.0, 1e3)
        check_number(self, "tilt_min_deg", 0.0, 90.0)
        check_number(self, "horizon_weight", 0.0, 1e3)
        check_number(self, "track_iou", 0.0, 1.0, lo_open=True)
        check_number(self, "track_angle_deg", 0.0, 90.0, lo_open=True)
        for name in ("track_distance", "track_offset", "track_along"):
            check_number(self, name, 0.0, 1.0, lo_open=True)
        for name, lo in (("face_every", 0), ("saliency_every", 1), ("detect_every", 1),
                        ("track_confirm", 1), ("track_hold", 0), ("track_memory", 0)):
            check_int(self, name, lo)
        if self.width_scale is not None and self.out_size_wh is not None:
            raise ValueError("give width_scale or out_size_wh, not both")
        if self.width_scale is not None:
            check_number(self, "width_scale", 0.0, 100.0, lo_open=True)
        if self.out_size_wh is not None:
            s = self.out_size_wh
            if len(s) != 2 or not all(isinstance(v, (int, np.integer)) and v >= 1 for v in s):
                raise ValueError(f"out_size_wh must be two positive ints, got {s!r}")


# ----------------------------------------------------------------------------------
# Results
# ----------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class FrameResult:
    """What one frame of the stream gave.

    Attributes
    ----------
    index : int
        The frame's index in the stream (0 after :meth:`StreamEngine.reset`).
    elements : Elements
        The frame's elements; each object's and line's ``extra["id"]`` is its track.
    crop : CropWindow
        The temporally filtered window, in frame pixels.
    raw : CropResult
        This frame's exact optimum (and its alternatives).
    region : int
        A stable id of the framing shown; it changes only with the hysteresis.
    hint : CameraHint
    image : ndarray of shape (H_U, W_U, 3), uint8, or None
        The recomposed frame in ``'recompose'`` mode.
    reset : str or None
        Why the state was reset on this frame: ``'first frame'``, ``'scene cut'`` or
        ``'frame size changed'``.
    timings_ms : dict
        Milliseconds per stage: saliency, objects, faces, lines, crop, filter, warp,
        render and total (0 for a stage skipped or reused).
    stats : dict
        What was reused (``saliency``, ``elements``, ``faces``, ``warp``: ``'computed'``
        or ``'reused'``; ``warp`` is ``'warm'`` for a solve on the kept mesh, ``'failed'``
        when the warp or its render failed, with ``warp_failed`` saying why), the camera
        motion ``motion_px`` and the picture ``change``. In ``'recompose'`` mode also
        ``warp_blend`` (the α of the blend shown, or None), ``warp_fallback`` (why the
        warp shown is the crop alone, or None), ``warp_fallbacks`` (how many frames
        fell back since the reset), ``warp_distortion`` (``max_anisotropy`` and
        ``stretched_share`` of what was rendered), ``cut`` on a frame where the followed
        window would have cut an object (``'avoided'``: the window shown cuts none;
        ``'approach'``: it is on its way to one; ``'kept'``: no whole window was found;
        :meth:`StreamEngine._whole`) and, on a
        frame whose blend distorted more than both of its ends (so the new warp was
        shown), ``warp_blend_refused``.
    reason : str or None
        Why this frame's result is special: a frame too small to measure motion on
        (every such frame is analysed afresh), or a warp that failed (``'recompose'``
        mode: ``image`` is then the crop alone and the next frame solves anew).
    warp : WarpResult or None
        ``'recompose'``: the warp rendered into ``image`` (while a new warp is blended
        in, the blend: the new M_U with source positions between the old picture's and
        the new M_S); None when ``image`` is the crop alone for a failure, and in
        ``'hints'`` mode.
    """

    index: int
    elements: Elements
    crop: CropWindow
    raw: CropResult
    region: int
    hint: CameraHint
    image: np.ndarray | None = None
    reset: str | None = None
    timings_ms: dict = field(default_factory=dict)
    stats: dict = field(default_factory=dict)
    reason: str | None = None
    warp: WarpResult | None = None


# ----------------------------------------------------------------------------------
# Pieces of state
# ----------------------------------------------------------------------------------
def _merge_faces(el: Elements, faces: np.ndarray, max_objects: int, *, face_saliency: float) -> Elements:
    """Faces into the objects, as :class:`ElementDetector` does (a face inside an object
    raises its saliency to at least ``face_saliency``, its detector config's; elsewhere it is an object of its
    own)."""
    if len(faces) == 0:
        return el
    objects = list(el.objects)
    W, H = el.width, el.height
    for box in faces:
        box = np.clip(box, 0, [W, H, W, H])
        if box[2] - box[0] < 1 or box[3] - box[1] < 1:
            continue
        c = ((box[0] + box[2]) / 2, (box[1] + box[3]) / 2)
        hit = None
        for k, o in enumerate(objects):
            if o.polygon is not None:
                inside = cv2.pointPolygonTest(o.polygon.astype(np.float32), c, False) >= 0
            else:
                inside = o.bbox[0] <= c[0] <= o.bbox[2] and o.bbox[1] <= c[1] <= o.bbox[3]
            if inside:
                hit = k
                break
        face = {"face": True, "face_box": [float(v) for v in box]}  # the warp protects its head and shoulders
        if hit is not None:
            o = objects[hit]
            objects[hit] = replace(o, saliency=max(o.saliency, face_saliency), extra={**o.extra, **face})
        else:
            objects.insert(0, SalientObject.from_bbox(tuple(box), 1.0, extra=face))
    objects = sorted(objects, key=lambda o: -o.weight)[:max_objects]
    return Elements(W, H, objects=tuple(objects), lines=el.lines, min_scale=el.min_scale, extra=el.extra)


def _base_aspect(config: StreamConfig, frame_wh: tuple[int, int]) -> tuple[float, float]:
    """The aspect (w, h) of the stream's crop window before any change of aspect: its
    crop config's, else the frame's."""
    c = config.crop
    return tuple(float(v) for v in (c.aspect_wh if c is not None and c.aspect_wh is not None else frame_wh))


def stream_output_size(config: StreamConfig, frame_wh: tuple[int, int]) -> tuple[int, int]:
    """I_U's size on a ``W × H`` frame: :func:`engine.pipeline.output_size` of the I_S of a
    window of the crop's own aspect; the same on every frame of that size, whatever
    aspect the window takes (:func:`stream_output_aspect`).

    Examples
    --------
    >>> stream_output_size(StreamConfig(mode="recompose", width_scale=0.8), (640, 480))
    (512, 480)
    """
    size_s = source_size(frame_wh, CropWindow(0.0, 0.0, *_base_aspect(config, frame_wh)))
    return output_size(size_s, width_scale=config.width_scale, size_wh=config.out_size_wh)


def stream_output_aspect(config: StreamConfig, frame_wh: tuple[int, int]) -> tuple[float, float] | None:
    """The aspect (w, h) a ``'recompose'`` stream's window takes when its output
    (:func:`stream_output_size`) changes the aspect: the output's own; None when it does
    not, or when that aspect is beyond the crop's limits (a frame a few pixels thin:
    then the window keeps its own aspect and the picture is squeezed to the output).

    Examples
    --------
    >>> stream_output_aspect(StreamConfig(mode="recompose", width_scale=0.8), (640, 480))
    (512.0, 480.0)
    >>> stream_output_aspect(StreamConfig(mode="recompose"), (640, 480)) is None
    True
    """
    if config.mode != "recompose":
        return None
    size_s = source_size(frame_wh, CropWindow(0.0, 0.0, *_base_aspect(config, frame_wh)))
    size_u = output_size(size_s, width_scale=config.width_scale, size_wh=config.out_size_wh)
    if not aspect_changes(size_s, size_u) or not aspect_in_limits(size_u):
        return None
    return float(size_u[0]), float(size_u[1])


def _timed(timings: dict, stage: str, fn, *args):
    """``fn(*args)``, its milliseconds in ``timings[stage]``."""
    t0 = time.perf_counter()
    out = fn(*args)
    timings[stage] = (time.perf_counter() - t0) * 1e3
    return out


def _cuts(elements: Elements, win: CropWindow, tol: float = 1e-6) -> bool:
    """Whether ``win`` cuts one of the objects' boxes: overlaps it by more than ``tol``
    px without holding it whole (to ``tol``)."""
    xyxy = (win.x, win.y, win.x + win.w, win.y + win.h)
    return any(box_cut(o.bbox, xyxy, tol) for o in elements.objects)


def _within_reach(carried: np.ndarray, v: np.ndarray, cap: float, W: float, H: float, R: float,
                  w_min: float) -> np.ndarray:
    """The window on the way from ``carried`` to ``v`` (both ``(cx, cy, w)``, frame px),
    moved inside the frame, as far along as keeps its motion from ``carried``,
    ``|(Δcx, Δcy, Δw/2)|``, within ``cap`` (at ``carried`` itself moved inside, when even
    that moves farther: the frame's edges push it)."""
    def at(t: float) -> np.ndarray:
        return window_inside(carried + t * (v - carried), W, H, R, w_min)

    def moved(u: np.ndarray) -> float:
        return float(np.linalg.norm((u - carried) * EDGE_SCALE))

    if moved(at(1.0)) <= cap:
        return at(1.0)
    if moved(at(0.0)) > cap:
        return at(0.0)
    lo, hi = 0.0, 1.0
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if moved(at(mid)) <= cap else (lo, mid)
    return at(lo)


def _clamp_window(v: np.ndarray, W: float, H: float, R: float, w_min: float) -> CropWindow:
    w_max = min(W, H / R)
    w = float(np.clip(v[2] * W, min(w_min, w_max), w_max))
    h = R * w
    x = float(np.clip(v[0] * W - w / 2, 0.0, W - w))
    y = float(np.clip(v[1] * W - h / 2, 0.0, H - h))
    return CropWindow(x, y, w, h)


class SaliencyReuse:
    """The stream's last saliency map (the detector's working size), moved with the
    camera: reused while the picture changes under ``saliency_reuse`` and the map is
    under ``saliency_every`` frames old. The camera's motion on frames whose elements
    are carried is kept pending (work pixels) and applied when the map is used again.

    One part of :class:`StreamEngine`'s state, which holds one; on its own for tests.

    Parameters
    ----------
    config : StreamConfig
        Its ``saliency_reuse`` and ``saliency_every``.
    """

    def __init__(self, config: StreamConfig) -> None:
        self.config = config
        self.clear()

    def clear(self) -> None:
        """Forget the kept map (a scene cut, a reset)."""
        self.map = None  # last saliency map (detector's working size), moved with the camera
        self.age = 0
        self.scale = 1.0  # work pixels per frame pixel
        self.pending = np.zeros(2)  # camera motion not yet applied to it (work pixels)

    @staticmethod
    def moved(sal: np.ndarray, d: np.ndarray) -> np.ndarray:
        """``sal`` shifted by ``d`` = (dx, dy) working pixels, bilinear, edges replicated;
        ``sal`` itself when ``d`` is zero."""
        if not np.any(d):
            return sal
        h, w = sal.shape
        return cv2.warpAffine(sal, np.float32([[1, 0, d[0]], [0, 1, d[1]]]), (w, h), flags=cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_REPLICATE)

    def carry(self, d: np.ndarray) -> None:
        """A frame whose elements are carried by ``d`` (frame px): the map ages, and is
        moved lazily, when it is used again."""
        if self.map is not None:
            self.age += 1
            self.pending = self.pending + d * self.scale

    def for_detection(self, backend, work: np.ndarray, ws: float, d: np.ndarray, change: float,
                      stats: dict) -> np.ndarray | None:
        """The map to detect on at the working size ``work`` (``ws`` times the frame):
        the kept one moved by the camera (``d``, frame px, and what is pending) while it
        may be reused, else ``backend``'s; None without a backend or on a uniform or
        tiny frame."""
        self.scale = ws
        sal = self._map(backend, work, self.pending + d * ws, change, stats)
        self.pending = np.zeros(2)
        return sal

    def _map(self, backend, work: np.ndarray, d_work: np.ndarray, change: float, stats: dict) -> np.ndarray | None:
        cfg = self.config
        if backend is None:
            return None
        if (self.map is not None and self.map.shape == work.shape[:2] and change < cfg.saliency_reuse
                and self.age + 1 < cfg.saliency_every):
            self.map = self.moved(self.map, d_work)
            self.age += 1
            stats["saliency"] = "reused"
            return self.map
        if int(work.max()) - int(work.min()) < 4 or min(work.shape[:2]) < _MIN_MOTION_SIDE:
            return None  # the detector gives up on a uniform frame, and on one under 8 px
        self.map = np.clip(np.asarray(backend(work), dtype=np.float32), 0.0, 1.0)
        if self.map.shape != work.shape[:2]:
            self.map = cv2.resize(self.map, (work.shape[1], work.shape[0]), interpolation=cv2.INTER_LINEAR)
        self.age = 0
        stats["saliency"] = "computed"
        return self.map

    def detected(self, backend, sal, det_saliency, work_shape) -> None:
        """After the detection on ``sal`` (None: on the detector's own map,
        ``det_saliency``): without a map of its own the stream keeps the detector's."""
        if sal is None and backend is not None:
            self.map = None
        if det_saliency is not None and det_saliency.shape == work_shape and backend is None:
            self.map = det_saliency

    def now(self) -> np.ndarray | None:
        """The last saliency map, moved with the camera up to this frame (None if none
        is kept): what a new warp mesh is weighted by."""
        if self.map is None:
            return None
        self.map = self.moved(self.map, self.pending)
        self.pending = np.zeros(2)
        return self.map


class FaceSchedule:
    """The stream's own face detector (when the engine built its detector, and
    ``face_every`` > 0): run every ``face_every`` frames, on a frame whose elements are
    detected; its boxes (frame px) are moved with the camera on every frame.

    One part of :class:`StreamEngine`'s state, which holds one; on its own for tests.

    Parameters
    ----------
    config : StreamConfig
        Its ``face_every``.
    own : bool
        Whether the engine built its detector (else the given detector finds the faces
        and this gives none).
    """

    def __init__(self, config: StreamConfig, own: bool) -> None:
        self.config = config
        self.own = own
        self.clear()

    def clear(self) -> None:
        """Forget the boxes; the detector runs on the next frame."""
        self.boxes = np.zeros((0, 4))
        self.age = None  # frames since the face detector ran

    def move(self, d: np.ndarray) -> None:
        """Carry the boxes by the camera's shift ``d`` (frame pixels), one frame older."""
        self.boxes = self.boxes + np.tile(d, 2)
        if self.age is not None:
            self.age += 1

    def now(self, img: np.ndarray, detector, stats: dict) -> np.ndarray:
        """Face boxes: detected when ``face_every`` frames have passed since the last
        run, else the last ones moved with the camera."""
        cfg = self.config
        if not self.own or cfg.face_every == 0:
            return np.zeros((0, 4))
        if self.age is None or self.age >= cfg.face_every:
            gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
            fg, fs = resize_long(gray, detector.config.face_side)
            self.boxes = detect_faces(fg, min_side=detector.config.face_min_side) / fs
            self.age = 0
            stats["faces"] = "computed"
        else:
            stats["faces"] = "reused"
        return self.boxes


# ----------------------------------------------------------------------------------
# The engine
# ----------------------------------------------------------------------------------
class StreamEngine:
    """Camera-assist hints (or recomposed frames) for a stream of frames.

    Parameters
    ----------
    config : StreamConfig, optional
    detector : ElementDetector, optional
        Used as given (faces included, if its config runs them). By default the engine
        builds one without faces and runs the face detector itself every
        ``face_every`` frames.
    saliency : callable or str, optional
        Frame -> map backend, or a name for :func:`engine.saliency.make_saliency`
        (``'gbvs'``, ``'onnx'`` …). Default: the detector's (GBVS).

    Examples
    --------
    >>> frame = np.full((120, 160, 3), 40, np.uint8); frame[40:80, 20:60] = (40, 40, 230)
    >>> engine = StreamEngine()
    >>> results = [engine.update(frame) for _ in range(3)]
    >>> results[0].reset, results[1].reset, results[2].region == results[0].region
    ('first frame', None, True)
    """

    def __init__(self, config: StreamConfig | None = None, *, detector=None, saliency=None) -> None:
        self.config = config or StreamConfig()
        if isinstance(saliency, str):
            from .saliency import make_saliency

            saliency = make_saliency(saliency)
        if saliency is not None and not callable(saliency):
            raise ValueError(f"saliency must be a callable or a backend name, got {type(saliency).__name__}")
        own_faces = detector is None
        if detector is None:
            # the viewfinder groups a plain subject's inside with its outline, at any zoom
            detector = ElementDetector(saliency, DetectConfig(faces=False,
                                                              enclosed_grow=self.config.mode == "hints"))
        elif not hasattr(detector, "detect"):
            raise ValueError(f"detector must have a detect(frame) method, got {type(detector).__name__}")
        self.detector = detector
        self.saliency = saliency if saliency is not None else getattr(detector, "saliency", None)
        self.crop_solver = CropSolver(self.config.crop or CropConfig(top_k=2))
        self._whole_solver = CropSolver(self.crop_solver.config)  # recompose: the windows near the shown one
        self._sized = None  # the frame size the solvers' aspect was chosen for
        self._recomposition = _Recomposition(self.config) if self.config.mode == "recompose" else None
        c = self.config
        self._tracks = Tracks(c)
        self._framing = Framing(c.smoothing or SmoothingConfig(), hysteresis=c.hysteresis, match_iou=c.match_iou)
        self.coach = Coach(c.coach, c)
        self._camera = MotionEstimator(_THUMB_SIDE)
        self._saliency = SaliencyReuse(c)
        self._faces = FaceSchedule(c, own_faces)
        self._index = 0
        self._clear()

    @property
    def warp_solver(self) -> WarpSolver | None:
        """The :class:`~engine.warp.WarpSolver` (``'recompose'`` mode; else None)."""
        return self._recomposition.warp_solver if self._recomposition is not None else None

    @property
    def renderer(self):
        """The :class:`~engine.render.WarpRenderer` (``'recompose'`` mode; else None)."""
        return self._recomposition.renderer if self._recomposition is not None else None

    def _window_aspect(self, W: int, H: int) -> None:
        """The crop solvers' aspect for this frame size: the output's when the stream
        changes the aspect (:func:`stream_output_aspect`), else the crop's own. Looked at
        when the frame size changes (a first frame, a new size: the state is reset then
        anyway), and new solvers made only when the aspect changes."""
        if self._sized == (W, H):
            return
        self._sized = (W, H)
        aspect = stream_output_aspect(self.config, (W, H))
        if aspect is None:  # the crop's own (also after frames of another size)
            aspect = self.config.crop.aspect_wh if self.config.crop is not None else None
        if self.crop_solver.config.aspect_wh == aspect:
            return
        cfg = replace(self.crop_solver.config, aspect_wh=aspect)
        self.crop_solver, self._whole_solver = CropSolver(cfg), CropSolver(cfg)

    # -- state -----------------------------------------------------------------------
    def reset(self) -> None:
        """Forget everything about the stream (the next frame is a first frame)."""
        self._index = 0
        if self._recomposition is not None:
            self._recomposition.fallbacks = 0
        self._framing.region = -1
        self._clear()

    def _clear(self) -> None:
        self.crop_solver.reset()
        self._whole_solver.reset()
        if self._recomposition is not None:
            self._recomposition.clear()
        self._tracks.reset()
        self._framing.clear()
        self.coach.reset()
        self._camera.clear()
        self._saliency.clear()
        self._elements = None  # last frame's elements (with ids)
        self._el_age = 0
        self._faces.clear()
        self._pending_reset = "first frame"

    # -- the frame -----------------------------------------------------------------------
    def update(self, frame: np.ndarray) -> FrameResult:
        """Process the next frame of the stream.

        Parameters
        ----------
        frame : ndarray
            (H, W, 3) BGR, grey or BGRA; uint8, uint16 or float in [0, 1].

        Returns
        -------
        result : FrameResult

        Raises
        ------
        ValueError
            On a malformed frame (wrong shape or dtype, NaN or infinite values).
        """
        t_all = time.perf_counter()
        img = as_bgr8(frame)
        H, W = img.shape[:2]
        timings = dict.fromkeys(_STAGES, 0.0)
        stats: dict = {}
        self._window_aspect(W, H)
        reset, reason, motion, change = self._observe(img, stats)
        d = self._move(motion, W, H, stats)
        elements = self._elements_now(img, d, change, timings, stats)
        raw = _timed(timings, "crop", self.crop_solver.update, elements)
        crop = _timed(timings, "filter", self._window, raw, elements, W, H, stats)
        hint = _timed(timings, "hint", self.coach.update, elements)
        image, warp = None, None
        if self.config.mode == "recompose":
            image, failed, warp = self._recomposition.update(img, elements, crop, timings, stats, self._saliency.now)
            if failed:
                reason = f"{reason}; {failed}" if reason else failed
        index = self._index
        self._index += 1
        timings["total"] = (time.perf_counter() - t_all) * 1e3
        return FrameResult(index, elements, crop, raw, self._framing.region, hint, image, reset, timings, stats, reason,
                           warp)

    # -- the frame's steps -------------------------------------------------------------
    def _observe(self, img: np.ndarray, stats: dict):
        """This frame against the last: why the state is reset (a new size, a scene cut,
        the first frame; None), why nothing can be measured (None), the camera's motion
        and the change of the picture after it (inf when not measured)."""
        H, W = img.shape[:2]
        cam = self._camera
        grey, hist, ts = cam.thumbnail(img)
        reset = None
        if cam.size is not None and cam.size != (W, H):
            self._clear()
            reset = "frame size changed"
        elif cam.hist is not None:
            dist = float(cv2.compareHist(cam.hist, hist, cv2.HISTCMP_BHATTACHARYYA))
            stats["scene_distance"] = dist
            if dist > self.config.scene_cut:
                self._clear()
                reset = "scene cut"
        if self._pending_reset is not None:
            reset = reset or self._pending_reset
            self._pending_reset = None
        reason = None
        if min(grey.shape) < _MIN_MOTION_SIDE:
            # the same on every such frame: nothing is measured, so nothing is reused
            reason = (f"the frame is too small to analyse ({W}x{H}, under {_MIN_MOTION_SIDE} px across at "
                      f"{_THUMB_SIDE} px long at most): no camera motion is measured and nothing is reused")
            stats["motion"] = "not measured"
        if cam.grey is not None and reason is None:
            motion, change = cam.measure(grey, ts)
        else:
            motion, change = Motion(), math.inf
        cam.keep((W, H), grey, hist)
        return reset, reason, motion, change

    def _move(self, motion: Motion, W: int, H: int, stats: dict) -> np.ndarray:
        """Move what is kept with the camera; returns the displacement at the frame's
        centre, by which elements, faces and maps move (the framings, scene-locked
        windows, move by the whole similarity)."""
        d = motion.displacement((W / 2.0, H / 2.0))
        stats["motion_px"] = (float(d[0]), float(d[1]))
        stats["motion_scale"] = motion.scale
        stats["motion_method"] = motion.method
        self._tracks.shift(d)
        self._faces.move(d)
        self._framing.move(motion, W)
        self.coach.move(motion, W, H)
        return d

    def _elements_now(self, img: np.ndarray, d: np.ndarray, change: float, timings: dict, stats: dict) -> Elements:
        """The frame's tracked elements: the last ones carried with the camera while the
        picture changes little (``detect_reuse``, ``detect_every``), else detected."""
        cfg = self.config
        stats["change"] = change
        if self._elements is not None and change < cfg.detect_reuse and self._el_age + 1 < cfg.detect_every:
            elements = shift_elements(self._elements, d)
            self._el_age += 1
            stats["elements"] = "reused"
            self._saliency.carry(d)
        else:
            elements = self._tracks.assign(self._detect(img, d, change, timings, stats))
        self._elements = elements
        return elements

    def _detect(self, img: np.ndarray, d: np.ndarray, change: float, timings: dict, stats: dict) -> Elements:
        """The elements detected on this frame (on a reused or new saliency map), the
        stream's own faces merged in."""
        det_cfg = getattr(self.detector, "config", None)
        max_side = det_cfg.max_side if det_cfg is not None else 1024
        work, ws = resize_long(img, max_side)
        t0 = time.perf_counter()
        sal = self._saliency.for_detection(self.saliency, work, ws, d, change, stats)
        timings["saliency"] = (time.perf_counter() - t0) * 1e3
        det = self.detector.detect(img, saliency_map=sal) if sal is not None else self.detector.detect(img)
        for k in ("objects", "faces", "lines"):
            timings[k] = float(det.timings_ms.get(k, 0.0))
        elements = det.elements
        self._el_age = 0
        stats["elements"] = "computed"
        self._saliency.detected(self.saliency, sal, det.saliency, work.shape[:2])
        t0 = time.perf_counter()
        faces = self._faces.now(img, self.detector, stats)
        if len(faces):
            max_obj = det_cfg.max_objects if det_cfg is not None else 4
            elements = _merge_faces(elements, faces, max_obj, face_saliency=det_cfg.face_saliency)
        timings["faces"] += (time.perf_counter() - t0) * 1e3
        return elements

    def _window(self, raw: CropResult, elements: Elements, W: int, H: int, stats: dict) -> CropWindow:
        """The window shown: the framing chosen with the hysteresis, then in
        ``'recompose'`` mode moved no more than the camera did (a video) and kept from
        cutting an object (:meth:`_whole`), else locked to the scene and glided (the
        viewfinder's proposal)."""
        target = self._framing.choose(raw)
        R = raw.window.h / raw.window.w
        w_min = min(raw.window.w, *(c.window.w for c in raw.alternatives)) if raw.alternatives else raw.window.w
        w_min = min(w_min, self._framing.smoothing.min_width * W)
        if self.config.mode == "recompose":
            win = self._framing.follow(target, W, H, R, w_min)
            return self._whole(win, raw, elements, W, H, R, w_min, stats)
        return _clamp_window(self._framing.smooth(target, W), W, H, R, w_min)

    def _whole(self, win: CropWindow, raw: CropResult, elements: Elements, W: int, H: int, R: float,
               w_min: float, stats: dict) -> CropWindow:
        """``win`` (the followed window), or, when it cuts an object, a window that cuts
        fewer: no object of the crop is cut by the window shown while the camera lets
        the window get there (issue 11).

        Let ``m`` be the camera's motion at the window (:meth:`~engine.motion.Framing.follow`'s,
        in its measure ``|(Δcx, Δcy, Δw/2)|``) and ``carried`` the window before this
        frame, moved with the scene.

        1. **Avoided.** The best window (E_cr + E_ex, exact: whole objects by
           construction) in a box of windows inside the ball of radius ``m`` around
           ``carried`` (:meth:`_near`: the box's farthest corner is ``m`` away, so a
           window that only a longer slide along one axis reaches is left to step 2):
           an object's edge pushes the window as the frame's edges do, never by more
           than the camera moved.
        2. **Approach.** Else the target is the best whole window 4 or 16 times as
           far (the nearest such box that has one), else the frame's own optimum. The
           window moves toward it from the point between ``carried`` and where it was
           in the frame (moved with the frame) nearest to it, by ``follow·m`` (the
           share of the camera's motion that the window may reframe by): an object
           that the frame's edge clips (its box ends at the edge) moves with the frame,
           not the scene. In all at most ``(1 + follow)`` times the camera's motion at
           the window on this frame (:func:`_within_reach`). (Limiting that start and
           cap by ``m`` instead, so that hand-shake alone would buy nothing here,
           raised the cut frames of ``tools/eval_warp.py --no-photos`` from 61 to 86
           and its worst change ratio from 1.58 to 1.72.)

        Nothing moves while the camera does not (``m = 0``). ``stats['cut']`` is
        ``'avoided'`` or ``'approach'`` on a frame where ``win`` cut an object, or
        ``'kept'`` when no whole window was found at all (``win`` is shown).
        Counted as :func:`_cuts` does, on the objects' boxes (a face's head and
        shoulders, which the crop also keeps, are not tested).
        """
        f = self._framing
        if f.carried is None or f.moved_by <= 0 or not _cuts(elements, win):
            return win
        m = f.moved_by
        carried = f.carried
        z = self._near(elements, carried, m, W, H, R, w_min)
        if z is not None:
            stats["cut"] = "avoided"
            return f.place(z, W, H, R)
        for grow in _FARTHER:
            z = self._near(elements, carried, grow * m, W, H, R, w_min)
            if z is not None:
                break
        else:
            c = raw.window  # the frame's optimum: whole by construction, unless it failed
            if not raw.ok or _cuts(elements, c):
                stats["cut"] = "kept"
                return win
            z = np.array([*c.center, c.w])
        start = carried
        if f.held is not None:  # between moving with the scene and with the frame, the nearest to z
            seg = (f.held - carried) * EDGE_SCALE
            ss = float(seg @ seg)
            t = 0.0 if ss <= 1e-18 else float(np.clip(((z - carried) * EDGE_SCALE) @ seg / ss, 0.0, 1.0))
            start = carried + t * (f.held - carried)
        d = float(np.linalg.norm((z - start) * EDGE_SCALE))
        v = start + min(1.0, f.smoothing.follow * m / max(d, 1e-12)) * (z - start)
        stats["cut"] = "approach"
        cap = (1.0 + f.smoothing.follow) * float(np.linalg.norm(f.camera))
        return f.place(_within_reach(carried, v, cap, W, H, R, w_min), W, H, R)

    def _near(self, elements: Elements, carried: np.ndarray, r: float, W: int, H: int, R: float,
              w_min: float) -> np.ndarray | None:
        """The best window ``(cx, cy, w)`` (frame px) that cuts no object among those
        within ``r`` of ``carried`` (``|(Δcx, Δcy, Δw/2)| <= r``) and inside the frame,
        or None. Exact over a box inside that ball (:meth:`CropSolver.update`'s
        ``within``, and its width range): the window inside ``carried`` grown by ``g``
        on each side, its width within ``±g`` of ``carried``'s, ``g`` such that the
        box's farthest corner is ``r`` away."""
        cx, cy, w = (float(v) for v in carried)
        h = R * w
        # the farthest corner: narrowed by 2kg and against a grown edge in x and in y,
        # |Δcx| = (1 + k)g, |Δcy| = (1 + Rk)g, |Δw/2| = kg
        k = _WIDTH_REACH
        g = r / math.sqrt((1 + k) ** 2 + (1 + R * k) ** 2 + k * k)
        w_max = min(W, H / R)
        lo, hi = max(w - 2 * k * g, w_min, 1e-6 * w_max), min(w + 2 * k * g, w_max)
        if lo > hi:
            return None
        within = (cx - w / 2 - g, cy - h / 2 - g, cx + w / 2 + g, cy + h / 2 + g)
        cfg = replace(self.crop_solver.config, top_k=0, min_scale=lo / w_max, max_scale=hi / w_max)
        res = self._whole_solver.update(elements, config=cfg, within=within)
        if not res.ok or _cuts(elements, res.window):
            return None
        c = res.window
        return np.array([*c.center, c.w])

    # -- 'recompose' mode --------------------------------------------------------------
    def solve_warp(self, frame: np.ndarray, elements: Elements, window: CropWindow, size_s, size_u) -> WarpResult:
        """The warp ``update`` solves in ``'recompose'`` mode, for a window of your choosing.

        The warp solver's kept mesh and QP are used and updated, as on a frame of
        ``update`` (the next frame may start warm from this solve, or cold if it failed),
        and the kept saliency map is moved to this frame to weight a new mesh. The frame
        count, framing, tracks and shown picture are not advanced. For callers (and
        tests) that choose the window themselves.

        Parameters
        ----------
        frame : ndarray of shape (H, W, 3), uint8
            BGR, the frame the window is cut from.
        elements : Elements
            The elements in I_S, the window's picture at ``size_s``.
        window : CropWindow
            In frame pixels; one a hair outside the frame is cut from its pixels.
        size_s, size_u : (int, int)
            I_S's and the output's (W, H).

        Returns
        -------
        result : WarpResult

        Raises
        ------
        ValueError
            Outside ``'recompose'`` mode (there is no warp solver).
        """
        if self._recomposition is None:
            raise ValueError(f"solve_warp needs mode='recompose', got mode={self.config.mode!r}")
        return self._recomposition.solve(as_bgr8(frame), elements, window, size_s, size_u, self._saliency.now)


# ----------------------------------------------------------------------------------
# 'recompose' mode: the picture shown, and blends between warps
# ----------------------------------------------------------------------------------
_BLEND_MIN_PX = 0.5  # a new warp that moves no sample by more than this (I_S px) is shown at once
_BLEND_SLACK = 0.02  # a blend may be this much more anisotropic than the worse of its ends
_NO_DISTORTION = distortion(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 3), int))  # the crop alone
# a failure of one frame's warp or render, whatever raised it, costs that frame's warp only
_FRAME_ERRORS = (*NUMERICAL_ERRORS, ValueError, IndexError, RuntimeError, cv2.error)


def _failure(stage: str, e: BaseException) -> str:
    why = (str(e).strip().splitlines() or [""])[0][:200]
    return f"the {stage} failed on this frame ({type(e).__name__}: {why}); the crop is shown alone"


def _smoothstep(t: float) -> float:
    t = min(max(float(t), 0.0), 1.0)
    return t * t * (3.0 - 2.0 * t)


def _locate(V: np.ndarray, T: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`engine.mesh.locate`, testing only the triangles of the 8 nearest centroids
    (the exact search, over all triangles, for the few points that none holds)."""
    pts = np.asarray(points, np.float64).reshape(-1, 2)
    a, b, c = V[T[:, 0]], V[T[:, 1]], V[T[:, 2]]
    k = min(8, len(T))
    _, cand = cKDTree((a + b + c) / 3.0).query(pts, k=k)
    cand = np.asarray(cand).reshape(len(pts), k)
    with np.errstate(divide="ignore", invalid="ignore"):
        v0, v1, d = b[cand] - a[cand], c[cand] - a[cand], pts[:, None, :] - a[cand]
        det = v0[..., 0] * v1[..., 1] - v0[..., 1] * v1[..., 0]
        l1 = (d[..., 0] * v1[..., 1] - d[..., 1] * v1[..., 0]) / det
        l2 = (v0[..., 0] * d[..., 1] - v0[..., 1] * d[..., 0]) / det
        l0 = 1.0 - l1 - l2
        worst = np.nan_to_num(np.minimum(np.minimum(l0, l1), l2), nan=-np.inf)
    j = np.argmax(worst, axis=1)
    idx = np.arange(len(pts))
    tri = cand[idx, j]
    bary = np.stack([l0[idx, j], l1[idx, j], l2[idx, j]], 1)
    miss = worst[idx, j] < -1e-9
    if miss.any():
        with np.errstate(divide="ignore", invalid="ignore"):
            tri[miss], bary[miss] = locate(V, T, pts[miss])
    return tri, bary


def _crop_alone_on(shown: "_Shown", result):
    """``result`` (the crop alone) on the mesh of the picture shown: every output vertex
    samples I_S where the crop alone does, so rendered it is the crop alone, and a blend
    from the shown picture to it is a blend from that warp to the crop."""
    W_S, H_S = result.source_size_wh
    W_U, H_U = result.size_wh
    return replace(result, source_vertices=shown.dst * [W_S, H_S], target_vertices=shown.dst * [W_U, H_U],
                   triangles=shown.triangles.astype(np.int32), object_of=np.full(len(shown.triangles), -1),
                   rigid=None)


class _Recomposition:
    """``'recompose'`` mode's state and steps: the :class:`~engine.warp.WarpSolver`, the
    :class:`~engine.render.WarpRenderer`, the kept warp, the picture shown on the last
    frame, the blend running from it and the count of frames that fell back to the crop
    alone. :class:`StreamEngine` holds one and gives it each frame's window.
    """

    def __init__(self, config: StreamConfig) -> None:
        from .render import WarpRenderer

        self.config = config
        self.warp_solver = WarpSolver(config.warp)
        self.renderer = WarpRenderer()
        self.fallbacks = 0  # frames whose warp fell back to the crop alone, since the stream's reset
        self._warp = None  # (WarpResult, signature of I_S elements it was solved for, (I_S size, out size))
        self._shown = None  # _Shown: the last frame's picture, None since the reset
        self._blend = None  # the blend running from it to the last solved warp, or None

    def clear(self) -> None:
        """Forget the warp, the picture shown and the blend (a reset of the stream; the
        count of fallbacks is the stream's to reset)."""
        self.warp_solver.reset()
        self.renderer.reset()
        self._warp, self._shown, self._blend = None, None, None

    def update(self, img, elements, win: CropWindow, timings, stats, saliency):
        """I_U of this frame, why it is the crop alone (None when it is warped), and the
        warp rendered (None for the crop alone).

        A warp or render that fails on this frame, by its numbers or by raising, gives
        the crop alone for this frame and forgets the kept warp, so that the next frame
        solves afresh (and blends in from the crop). A newly solved warp is blended in
        from the picture shown before (:meth:`_blended`). ``saliency()`` gives the
        stream's saliency map moved to this frame, or None (:meth:`solve`).
        """
        cfg = self.config
        H, W = img.shape[:2]
        size_s = source_size((W, H), win)
        sizes = (size_s, stream_output_size(cfg, (W, H)))  # the window has the output's aspect (mostly)
        t0 = time.perf_counter()
        result, failed = self._warp_now(img, elements, win, sizes, stats, saliency)
        timings["warp"] = (time.perf_counter() - t0) * 1e3
        t0 = time.perf_counter()
        out, failed, shown = self._render(img, result, failed, win, sizes, stats)
        timings["render"] = (time.perf_counter() - t0) * 1e3
        return out, failed, shown

    def _warp_now(self, img, elements, win: CropWindow, sizes, stats: dict, saliency):
        """This frame's warp (the kept one while :meth:`_reusable`, else solved; None
        when the solve raised) and why it failed (None); kept for the next frames
        unless it failed."""
        size_s, size_u = sizes
        el_s = elements_in_window(elements, win, size_s)
        sig = self._signature(el_s)
        if self._reusable(sig, sizes):
            stats["warp"] = "reused"
            return self._warp[0], None
        result, failed = None, None
        try:
            result = self.solve(img, el_s, win, size_s, size_u, saliency)
        except _FRAME_ERRORS as e:  # the solver's own guard missed it: still one frame only
            failed = _failure("warp", e)
        else:
            stats["warp"] = "warm" if result.stats.get("warm") else "computed"
            if not result.ok:
                failed = result.reason or "the warp failed on this frame; the crop is shown alone"
            elif result.fallback is not None and self._shown is not None and len(self._shown.triangles) > 2:
                # the crop alone after a warp: as the uniform map on the shown mesh, so
                # that the warp blends out instead of jumping
                result = _crop_alone_on(self._shown, result)
        self._warp = (result, sig, sizes) if failed is None else None
        return result, failed

    def _render(self, img, result, failed, win: CropWindow, sizes, stats: dict):
        """The picture of this frame (the warp, blended in, or the crop alone), why it
        is the crop alone (None) and the warp rendered (None); the picture is kept as
        what the next new warp blends in from, and ``stats`` say what was shown."""
        size_s, size_u = sizes
        shown, alpha = None, None
        if failed is None:
            shown, alpha = self._blended(result, stats["warp"] != "reused", stats)
            try:
                out, failed = render_or_crop(self.renderer, img, shown, win, size_u, size_s)
            except _FRAME_ERRORS as e:
                failed = _failure("render", e)
        if failed is not None:
            out = crop_alone(img, win, size_u)
            self._warp, self._blend, shown, alpha = None, None, None, None
            self.warp_solver.reset()
            self.renderer.reset()
            stats["warp"] = "failed"
            stats["warp_failed"] = failed
        # what the next new warp blends in from: this frame's picture
        self._shown = _Shown.of(shown) if shown is not None else _Shown.crop()
        # a blend out toward the crop alone is still a warp on screen: not a fallback yet
        fallback = failed or (result.fallback if result is not None and shown is result else None)
        self.fallbacks += fallback is not None
        d = shown.distortion if shown is not None else _NO_DISTORTION
        stats["warp_blend"] = alpha
        stats["warp_fallback"] = fallback
        stats["warp_fallbacks"] = self.fallbacks
        stats["warp_distortion"] = {"max_anisotropy": d.to_dict()["max_anisotropy"],
                                    "stretched_share": float(d.stretched_share)}
        return out, failed, shown


    @staticmethod
    def _signature(el_s: Elements) -> dict:
        """What a warp was solved for: each object's box and centroid, each line's ends (I_S px)."""
        sig = {}
        for o in el_s.objects:
            sig[("o", o.extra.get("id"))] = np.array([*o.bbox, *o.centroid], float)
        for ln in el_s.lines:
            sig[("l", ln.extra.get("id"))] = np.concatenate([ln.p0, ln.p1]).astype(float)
        return sig

    def _reusable(self, sig: dict, sizes) -> bool:
        """Whether the kept warp is valid for this frame's content: the same I_S and output
        sizes, the same elements, and each still where the warp was solved for it (no
        coordinate moved by more than ``warp_reuse``·W_S, every object's box overlapping
        its old one by IoU >= ``warp_reuse_iou`` and its centroid within ``warp_reuse``·W_S). A warp
        solved for other content is never rendered."""
        cfg = self.config
        if self._warp is None or cfg.warp_reuse <= 0:
            return False
        _, last_sig, last_sizes = self._warp
        if last_sizes != sizes or last_sig.keys() != sig.keys():
            return False
        tol = cfg.warp_reuse * sizes[0][0]
        for k, v in sig.items():
            u = last_sig[k]
            if not np.abs(v - u).max() <= tol:
                return False
            if k[0] == "o" and (box_iou(v[:4], u[:4]) < cfg.warp_reuse_iou or math.hypot(*(v[4:6] - u[4:6])) > tol):
                return False
        return True

    def solve(self, img, el_s, win: CropWindow, size_s, size_u, saliency):
        """The warp of I_S's elements ``el_s`` into the output, warm on the kept mesh and
        QP when the solver keeps them; a new mesh is weighted by ``saliency()`` (the
        stream's map moved to this frame, or None), cut to the window."""
        H, W = img.shape[:2]
        x0, y0, x1, y1 = pixel_cover(win, (W, H))
        gray = None  # I_S in grey, for a new mesh only (Canny points, straight edges)
        if not self.warp_solver.keeps(el_s, size_u):
            gray = cv2.cvtColor(cv2.resize(img[y0:y1, x0:x1], size_s, interpolation=cv2.INTER_AREA),
                                cv2.COLOR_BGR2GRAY)
        sal_s = None
        sal = saliency() if gray is not None else None  # the kept QP keeps its weights too
        if sal is not None:
            sh, sw = sal.shape
            kx, ky = sw / W, sh / H
            sal_s = sal[int(y0 * ky):max(int(y0 * ky) + 1, int(np.ceil(y1 * ky))),
                        int(x0 * kx):max(int(x0 * kx) + 1, int(np.ceil(x1 * kx)))]
        # warm: the last mesh and QP kept (OSQP's factorisation, only the targets move)
        return self.warp_solver.update(el_s, size_u, gray=gray, saliency=sal_s, warm=True)

    @property
    def _blend_frames(self) -> int:
        fps = (self.config.smoothing or SmoothingConfig()).fps
        return max(1, int(round(self.config.warp_blend_s * fps)))

    def _blended(self, result, solved: bool, stats: dict):
        """The warp to render on this frame, and the blend's α (None when not blending).

        A newly solved warp is blended in from the picture shown on the last frame (the
        blend's origin): the origin's backward map, sampled at the new mesh's output
        vertices, gives each vertex's source position at α = 0 (``src0``), the new M_S
        is that at α = 1; the output mesh is the new M_U throughout (the renderer keeps
        its rasterisation). α = smoothstep(k / N) on the k-th frame of the blend, N =
        ``warp_blend_s``·fps; α = 1 on the N-th frame.

        A warp solved while a blend runs, close to the blend's target, becomes its
        target (same origin, same clock): the blend still ends within N frames, however
        often the warp is solved again. One far from it starts a new blend from the
        picture shown. A blend more anisotropic than both of its ends (by more than
        0.02), or one that folds, is not rendered: the new warp is, and the blend ends.
        """
        n = self._blend_frames
        if solved:
            self._blend = self._retarget(result, n) if n > 1 else None
        b = self._blend
        if b is None or b["target"] is not result:
            self._blend = None
            return result, None
        b["k"] += 1
        if b["k"] >= n:
            self._blend = None
            return result, 1.0
        a = _smoothstep(b["k"] / n)
        src = (1.0 - a) * b["src0"] + a * result.source_vertices
        blended = replace(result, source_vertices=src, stats={**result.stats, "blend": a})
        d = blended.distortion
        limit = max(b["anisotropy0"], result.distortion.max_anisotropy) + _BLEND_SLACK
        if d.foldovers or flipped(src, result.target_vertices, result.triangles) or not d.max_anisotropy <= limit:
            stats["warp_blend_refused"] = (f"the blend at alpha {a:.2f} distorts more than both its ends "
                                           f"(max anisotropy {d.max_anisotropy:.3f} > {limit:.3f}, "
                                           f"{d.foldovers} fold-overs): the new warp is shown")
            self._blend = None
            return result, None
        return blended, a

    def _retarget(self, result, n: int) -> dict | None:
        """The blend that brings in the newly solved ``result``: the running one with
        ``result`` as its target when that moves no sample of the running blend's next
        frame by more than one of its own steps, else a new one from the picture shown;
        None when there is nothing to blend from (nothing shown since the reset) or no
        sample would move by half a pixel."""
        b = self._blend
        if b is not None and (b["target"].source_size_wh, b["target"].size_wh) == (result.source_size_wh,
                                                                                     result.size_wh):
            try:
                old = self._blend_from(_Shown.of(b["target"]), result)
                # retargeted, the blend's next frame moves each sample by up to α·(new − old target) more
                if old is not None and _smoothstep((b["k"] + 1) / n) * old[1] <= max(1.0, 1.5 * b["span"] / n):
                    got = self._blend_from(b["origin"], result)
                    if got is not None:
                        return {**b, "target": result, "src0": got[0], "span": got[1],
                                "anisotropy0": self._anisotropy(got[0], result)}
            except _FRAME_ERRORS:
                pass
        if self._shown is None:
            return None
        try:
            got = self._blend_from(self._shown, result)
        except _FRAME_ERRORS:
            return None
        if got is None or got[1] <= _BLEND_MIN_PX:
            return None
        return {"origin": self._shown, "target": result, "src0": got[0], "span": got[1], "k": 0,
                "anisotropy0": self._anisotropy(got[0], result)}

    @staticmethod
    def _blend_from(picture: "_Shown", result):
        """Where ``picture`` samples I_S at ``result``'s output vertices (I_S px), and the
        largest distance from there to ``result``'s own M_S; None if not finite."""
        W_S, H_S = result.source_size_wh
        W_U, H_U = result.size_wh
        src0 = picture.sample(np.asarray(result.target_vertices, np.float64) / [W_U, H_U]) * [W_S, H_S]
        if not np.isfinite(src0).all():
            return None
        return src0, float(np.abs(src0 - result.source_vertices).max())

    @staticmethod
    def _anisotropy(src0, result) -> float:
        W_S, H_S = result.source_size_wh
        W_U, H_U = result.size_wh
        return distortion(src0, result.target_vertices, result.triangles, (W_U / W_S, H_U / H_S)).max_anisotropy


@dataclass(frozen=True, eq=False)
class _Shown:
    """A picture as rendered, as its backward map: a mesh whose vertices are given in
    the output (``dst``) and in I_S (``src``), both normalised to [0, 1]²."""

    src: np.ndarray
    dst: np.ndarray
    triangles: np.ndarray

    @classmethod
    def of(cls, warp) -> "_Shown":
        return cls(np.asarray(warp.source_vertices, np.float64) / np.asarray(warp.source_size_wh, np.float64),
                   np.asarray(warp.target_vertices, np.float64) / np.asarray(warp.size_wh, np.float64),
                   np.asarray(warp.triangles, np.int64))

    @classmethod
    def crop(cls) -> "_Shown":
        """The crop alone: every output point samples I_S at the same place."""
        unit = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
        return cls(unit, unit, np.array([[0, 1, 2], [0, 2, 3]]))

    def sample(self, points: np.ndarray) -> np.ndarray:
        """Where the picture samples I_S at the output ``points`` (normalised, (P, 2))."""
        tri, bary = _locate(self.dst, self.triangles, points)
        return np.einsum("pk,pkd->pd", bary, self.src[self.triangles[tri]])
