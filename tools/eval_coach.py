"""Closed-loop evaluation of the viewfinder hints (issue 9): does following them converge?

    python tools/eval_coach.py [--scenes 100] [--seed 0] [--frames 120] [--photos]
                               [--saliency gbvs|spectral|onnx] [--jobs 2] [--json PATH]

A simulated photographer holds a virtual camera over a large scene and follows the hints
of :class:`engine.stream.StreamEngine` (mode ``'hints'``), one frame after another.

The scene and the camera
------------------------
- Generated scenes: ``engine.synthetic.make_scene(rng, size_wh=(1600, 1200))``, one
  subject (its mask and box are the truth) over a (tilted) horizon. With ``--photos``
  also the photographs of ``sample_frames/`` and ``../shared/photos/``, resized so that
  the widest 4:3 window inside is 1600 px wide; their "truth" is the engine's own
  detector run once on the whole photograph (the subject is its most salient object,
  the horizon its dominant horizontal line, if any): those figures say whether the
  advice agrees with itself, not whether it finds the right subject.
- The view is a 640×480 picture of a 4:3 window of the scene, ``(cx, cy, w)``: centre
  and width in scene pixels, height ``0.75·w``. It is rendered with ``cv2.warpAffine``
  (bilinear) from a Gaussian pyramid level of the scene, so a zoomed-out view is
  low-passed, not aliased; at scale 1 and integer position it is the scene's crop
  exactly.
- The camera cannot leave the scene, cannot zoom out beyond the widest 4:3 window of
  the scene, and cannot zoom in beyond ``--max-zoom`` (10) times that widest window.

The start
---------
Width uniform between the smallest window that holds the subject's box with 15% to
spare (and the zoom limit) and the widest window; position uniform among those that
hold the whole box with a margin of 2% of the width.

The photographer (the exact move model)
---------------------------------------
Each user has a follow fraction ``f ~ U(0.10, 0.50)``, drawn once per run. Every frame,
from the hint of the frame just seen (read with ``getattr`` and defaults, so that the
fields issue 9 adds — ``state``, ``score``, ``target`` — are used when present):

- ``state`` ``'good'`` or ``'no subject'``: hold still (nothing is asked);
- else each part that the hint asks, i.e. outside the engine's own dead zones
  (``|pan_x| >= pan_deadzone``, ``|pan_y| >= pan_deadzone``, ``zoom >= zoom_deadzone``
  or ``zoom <= 1 / zoom_deadzone``; the parts the hint's text names), is followed by
  the fraction ``f``; the tilt is not followed (the window never rotates):

      cx ← cx + f·pan_x·w,   cy ← cy + f·pan_y·h,   w ← w / zoom**f   (h = 0.75·w)

  i.e. the move to the proposed crop (its centre to the frame's centre, its width to the
  frame's width), a fraction ``f`` of the way (geometrically in scale). The result is
  clamped to the scene and the zoom limits: that is the *held* window.
- The picture is taken through the held window plus hand shake, new each frame and not
  accumulated: the centre moves by ``N(0, shake_px)`` view pixels on each axis (1.5 px)
  and the width is multiplied by ``exp(N(0, scale_jitter))`` (0.2%), clamped again.

What is measured
----------------
- *At rest*: over the last ``rest_frames`` (15) frames, the move the hint made the
  photographer command (before the clamps, without the shake) stays under ``rest_step``
  (0.5%) of the width per frame, in position and in log-scale, and its path over those
  frames under ``rest_path`` (2%): a slow user creeping after a hint just beyond the dead
  zone, or one pushed to and fro, is not at rest. *Still* is the same on the held
  window after the clamps: a camera pinned at the zoom limit or the scene's edge while
  the hint still asks is still but *blocked*, not at rest. *Frames to rest*: the
  first frame after which every commanded step stays under ``rest_step``.
- *Direction reversals*: sign changes of the commanded pan x, pan y and zoom (log),
  counting only the frames where the part is asked (outside the dead zones); per axis
  and their sum.
- *Subject whole*: the subject's box inside the view.
- *Composition*, at the start and at the end: of the window held for the first and
  for the last frame, without the hand's shake (noise on both ends, unrelated to the
  advice: a camera never asked to move would otherwise end "better" or "worse" by it):
  (a) the subject centroid's distance to the nearest power point, over the view's
  diagonal; (b) the horizon's distance (at the view's centre column) to the nearest
  horizontal thirds line, over the view's height; (c) E_cr of the view,
  ``engine.crop_energy(elements, (0, 0, 640, 480))``, with the truth elements mapped
  into the view (the subject's mask as seen, the horizon clipped to the view). Lower is
  better; *clearly worse* is an E_cr more than ``clearly_worse`` (10%) higher.
- *Better*: E_cr lower at the end than at the start. A camera that was never asked to
  move (its start already ``'good'``) cannot end better; the acceptance figure counts it
  as unchanged ("better, or never asked"), and the strict share and the share among the
  runs that moved are printed beside it.
- The hint's ``state`` at rest (share ``'good'``), its ``score`` at the end, and the
  "already at target" check: the camera is put at the engine's own ``target`` (first
  frame of a fresh engine at the start framing), a fresh engine follows from there, and
  the frames until ``state == 'good'`` are counted. A target the hint marks as a step
  (``final`` False: one hint zooms in ``max_zoom`` = 1.5x at most, so a subject seen
  from afar is approached in steps) is not where the advice ends, and a camera there is
  rightly asked for more: the camera is then put exactly at it (no shake, a fresh
  engine, one frame) and at the next target, up to ``max_hops`` (6) times, until the
  target is final; the check starts there. A target (or a step) that lies beyond the
  scene's edge or the zoom limits by more than 1% of its width is not a place a camera
  can be put: such checks are counted apart (``target_beyond_scene``; the loop meets
  them as limits, blocked directions) and the share over every check is printed too
  (``good_within_5_all``). n/a while the hint has no ``state`` or ``target``.
- The zoom at the end, against the start (``w_start / w_end``) and against the widest
  window.

The acceptance targets of issue 9 are printed beside the figures (generated scenes).

100 scenes × 120 frames take about 95 s with GBVS on 2 cores (``--jobs 2``, one process
per core); ``--photos`` adds 33 views, about 30 s.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np

from adapters.files import IMAGE_SUFFIXES
from engine import CropConfig, Elements, FeatureLine, SalientObject, StreamConfig, StreamEngine, crop_energy
from engine.mesh import clip_segment
from engine.synthetic import make_scene
from engine.validate import check_int, check_number

REPO = Path(__file__).resolve().parents[1]
PHOTO_DIRS = (REPO / "sample_frames", REPO.parent / "shared" / "photos")
VIEW_WH = (640, 480)
SCENE_WH = (1600, 1200)
ASPECT = VIEW_WH[1] / VIEW_WH[0]  # window height over width

#: Issue 9's acceptance targets: (key, label, comparison, value).
ACCEPTANCE = (
    ("at_rest", "at rest within the frames", ">=", 0.95),
    ("whole_at_rest", "subject whole at rest", ">=", 0.98),
    # a camera never asked to move (its start already 'good') cannot end better: it
    # counts as unchanged, and the strict share is printed beside it
    ("better_or_unasked_at_rest", "E_cr at rest better (or never asked)", ">=", 0.85),
    ("clearly_worse_at_rest", "E_cr at rest clearly worse (count)", "<=", 0),
    ("reversals_median", "median direction reversals", "<=", 1),  # an int: printed as a count
    ("good_within_5", "at target: 'good' within 5 frames", ">=", 1.0),
)


# ----------------------------------------------------------------------------------
# Configuration
# ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class LoopConfig:
    """The simulated photographer and the rest criteria (see the module's docstring)."""

    frames: int = 120
    follow: tuple[float, float] = (0.10, 0.50)
    shake_px: float = 1.5
    scale_jitter: float = 0.002
    max_zoom: float = 10.0
    rest_frames: int = 15
    rest_step: float = 0.005
    rest_path: float = 0.02
    clearly_worse: float = 0.10
    good_within: int = 5
    target_frames: int = 30
    max_hops: int = 6

    def __post_init__(self) -> None:
        lo, hi = self.follow
        if not 0.0 < lo <= hi <= 1.0:
            raise ValueError(f"follow must satisfy 0 < lo <= hi <= 1, got {self.follow}")
        check_int(self, "frames", 1)
        check_int(self, "rest_frames", 1)
        check_int(self, "max_hops", 0)
        check_number(self, "max_zoom", 1.0, math.inf)


# ----------------------------------------------------------------------------------
# The scene and the virtual camera
# ----------------------------------------------------------------------------------
@dataclass
class Scene:
    """A large picture with its truth, in scene pixels.

    ``objects`` are ``(mask, saliency)`` pairs (full-scene boolean masks), the subject is
    ``objects[0]``; ``lines`` are ``(p0, p1, saliency)``; ``horizon`` is ``(p0, p1)`` of
    the dominant horizon or None.
    """

    name: str
    image: np.ndarray
    objects: list
    lines: list
    horizon: tuple | None
    kind: str = "scene"
    pyramid: list = field(default_factory=list, repr=False)

    def __post_init__(self) -> None:
        if not self.pyramid:
            self.pyramid = [self.image]
            while len(self.pyramid) < 4 and min(self.pyramid[-1].shape[:2]) >= 2 * VIEW_WH[1]:
                self.pyramid.append(cv2.pyrDown(self.pyramid[-1]))
        m = self.objects[0][0] if self.objects else None
        if m is not None and m.any():
            ys, xs = np.nonzero(m)
            self.subject_bbox = (float(xs.min()), float(ys.min()), float(xs.max() + 1), float(ys.max() + 1))
            self.subject_centroid = (float(xs.mean() + 0.5), float(ys.mean() + 0.5))
        else:
            self.subject_bbox = self.subject_centroid = None

    @property
    def size_wh(self) -> tuple[int, int]:
        return self.image.shape[1], self.image.shape[0]

    @property
    def w_full(self) -> float:
        """The widest 4:3 window inside the scene."""
        W, H = self.size_wh
        return float(min(W, H / ASPECT))


def clamp_window(scene: Scene, win, max_zoom: float) -> np.ndarray:
    """``(cx, cy, w)`` kept inside the scene and the zoom limits."""
    W, H = scene.size_wh
    w = float(np.clip(win[2], scene.w_full / max_zoom, scene.w_full))
    h = ASPECT * w
    cx = float(np.clip(win[0], w / 2, W - w / 2))
    cy = float(np.clip(win[1], h / 2, H - h / 2))
    return np.array([cx, cy, w])


def window_xywh(win) -> tuple[float, float, float, float]:
    """``(cx, cy, w)`` as ``(x, y, w, h)``, top-left corner."""
    cx, cy, w = (float(v) for v in win)
    h = ASPECT * w
    return cx - w / 2, cy - h / 2, w, h


def render_view(scene: Scene, win, size_wh: tuple[int, int] = VIEW_WH) -> np.ndarray:
    """The camera's picture of the window ``(cx, cy, w)``: ``size_wh`` pixels, BGR.

    View pixel ``(u, v)`` (its centre at ``u + 0.5``) shows scene point
    ``(x + (u + 0.5)·s, y + (v + 0.5)·s)`` with ``s = w / view width``, read from the
    pyramid level ``k`` with ``2**k <= s`` (bilinear there), so that a zoomed-out view
    is low-passed. At ``s = 1`` and an integer corner it is ``scene[y:y+h, x:x+w]``.
    """
    x, y, w, _ = window_xywh(win)
    s = w / size_wh[0]
    k = 0
    while k + 1 < len(scene.pyramid) and 2 ** (k + 1) <= s + 1e-9:
        k += 1
    a = s / 2**k
    M = np.float32([[a, 0, (x + 0.5 * s) / 2**k - 0.5], [0, a, (y + 0.5 * s) / 2**k - 0.5]])
    return cv2.warpAffine(scene.pyramid[k], M, size_wh, flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                          borderMode=cv2.BORDER_REPLICATE)


def _to_view(win, pts, size_wh=VIEW_WH) -> np.ndarray:
    x, y, w, _ = window_xywh(win)
    s = w / size_wh[0]
    return (np.asarray(pts, dtype=np.float64) - [x, y]) / s


def view_elements(scene: Scene, win, size_wh: tuple[int, int] = VIEW_WH) -> Elements:
    """The truth elements as the view sees them: masks cut to the view, lines clipped."""
    x, y, w, _ = window_xywh(win)
    s = w / size_wh[0]
    M = np.float32([[s, 0, x + 0.5 * s - 0.5], [0, s, y + 0.5 * s - 0.5]])
    objects = []
    for mask, sal in scene.objects:
        m = cv2.warpAffine(mask.view(np.uint8), M, size_wh, flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
                           borderMode=cv2.BORDER_CONSTANT, borderValue=0) > 0
        if np.count_nonzero(m) >= 4:
            objects.append(SalientObject.from_mask(m, sal))
    lines = []
    for p0, p1, sal in scene.lines:
        q0, q1 = _to_view(win, [p0, p1], size_wh)
        c = clip_segment(q0, q1, *size_wh)
        if c is not None and np.hypot(*(c[1] - c[0])) >= 2.0:
            lines.append(FeatureLine.from_points(np.clip(c[0], 0, size_wh), np.clip(c[1], 0, size_wh), sal))
    return Elements(size_wh[0], size_wh[1], objects=tuple(objects), lines=tuple(lines))


def composition(scene: Scene, win, *, crop_config: CropConfig | None = None,
                size_wh: tuple[int, int] = VIEW_WH) -> dict:
    """The composition figures of the view of ``win`` (see the module's docstring)."""
    Wv, Hv = size_wh
    out = {"window": [float(v) for v in win], "power_point": None, "horizon": None, "whole": None}
    if scene.subject_centroid is not None:
        c = _to_view(win, scene.subject_centroid, size_wh)
        pp = np.array([[Wv / 3, Hv / 3], [2 * Wv / 3, Hv / 3], [Wv / 3, 2 * Hv / 3], [2 * Wv / 3, 2 * Hv / 3]])
        out["power_point"] = float(np.min(np.hypot(*(pp - c).T)) / math.hypot(Wv, Hv))
        x, y, w, h = window_xywh(win)
        b = scene.subject_bbox
        tol = 1e-6 * w
        out["whole"] = bool(b[0] >= x - tol and b[1] >= y - tol and b[2] <= x + w + tol and b[3] <= y + h + tol)
    if scene.horizon is not None:
        (x0, y0), (x1, y1) = scene.horizon
        xc = float(win[0])
        yc = y0 + (xc - x0) * (y1 - y0) / (x1 - x0) if x1 != x0 else 0.5 * (y0 + y1)
        yv = float(_to_view(win, (xc, yc), size_wh)[1])
        out["horizon"] = float(min(abs(yv - Hv / 3), abs(yv - 2 * Hv / 3)) / Hv)
    el = view_elements(scene, win, size_wh)
    out["energy"] = float(crop_energy(el, (0, 0, Wv, Hv), config=crop_config))
    return out


def generated_scene(seed: int, index: int, size_wh: tuple[int, int] = SCENE_WH) -> Scene:
    """Generated scene number ``index`` of the run seeded ``seed``."""
    frame, truth = make_scene(np.random.RandomState([seed, index, 0]), size_wh=size_wh)
    W, _ = size_wh
    slope = math.tan(math.radians(truth.horizon_angle_deg))
    p0 = (0.0, truth.horizon_y - W / 2 * slope)
    p1 = (float(W), truth.horizon_y + W / 2 * slope)
    return Scene(f"scene {index}", frame, [(truth.subject_mask, 1.0)], [(p0, p1, 1.0)], (p0, p1))


def photo_paths() -> list[Path]:
    paths = []
    for d in PHOTO_DIRS:
        if d.is_dir():
            paths += sorted(p for p in d.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    return paths


def photo_scene(path: Path, detector, horizon_weight: float = 0.3) -> Scene | None:
    """A photograph as a scene; its truth is ``detector``'s elements of the whole photo."""
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        return None
    h, w = img.shape[:2]
    k = SCENE_WH[0] / min(w, h / ASPECT)
    size = (max(1, round(w * k)), max(1, round(h * k)))
    img = cv2.resize(img, size, interpolation=cv2.INTER_AREA if k < 1 else cv2.INTER_CUBIC)
    el = detector.detect(img).elements
    W, H = size
    objects = []
    for o in sorted(el.objects, key=lambda o: -o.weight):
        m = np.zeros((H, W), np.uint8)
        if o.mask is not None:
            ox, oy = (int(v) for v in o.mask_origin)
            mh, mw = o.mask.shape
            m[oy:oy + mh, ox:ox + mw] = o.mask.astype(np.uint8)[:H - oy, :W - ox]
        elif o.polygon is not None:
            cv2.fillPoly(m, [np.round(o.polygon).astype(np.int32)], 1)
        else:
            x0, y0, x1, y1 = (int(round(v)) for v in o.bbox)
            m[y0:y1, x0:x1] = 1
        if m.any():
            objects.append((m.astype(bool), float(o.saliency)))
    if not objects:
        return None
    lines = [(tuple(ln.p0), tuple(ln.p1), float(ln.saliency)) for ln in el.lines]
    horizon = None
    best = horizon_weight * W
    for ln in el.lines:
        if ln.kind.value == "horizontal" and ln.weight >= best:
            best, horizon = ln.weight, (tuple(ln.p0), tuple(ln.p1))
    return Scene(path.name, img, objects, lines, horizon, kind="photo")


def start_window(scene: Scene, rng: np.random.RandomState, cfg: LoopConfig) -> np.ndarray:
    """A random framing that holds the whole subject (see the module's docstring)."""
    W, H = scene.size_wh
    bx0, by0, bx1, by1 = scene.subject_bbox
    w_lo = max(1.15 * (bx1 - bx0), 1.15 * (by1 - by0) / ASPECT, scene.w_full / cfg.max_zoom)
    w = float(rng.uniform(min(w_lo, scene.w_full), scene.w_full))
    h = ASPECT * w
    m = 0.02 * w

    def pick(lo_obj, hi_obj, size, extent):
        lo, hi = max(0.0, hi_obj + m - size), min(lo_obj - m, extent - size)
        if lo > hi:  # the subject does not fit with the margin: centre it
            return float(np.clip((lo_obj + hi_obj) / 2 - size / 2, 0.0, extent - size))
        return float(rng.uniform(lo, hi))

    x, y = pick(bx0, bx1, w, W), pick(by0, by1, h, H)
    return clamp_window(scene, (x + w / 2, y + h / 2, w), cfg.max_zoom)


# ----------------------------------------------------------------------------------
# The photographer and the loop
# ----------------------------------------------------------------------------------
def read_hint(hint) -> dict:
    """The hint's fields, with defaults for those it does not have (yet)."""
    pan = getattr(hint, "pan", (0.0, 0.0)) or (0.0, 0.0)
    target = getattr(hint, "target", None)
    return {"pan": (float(pan[0]), float(pan[1])), "zoom": float(getattr(hint, "zoom", 1.0) or 1.0),
            "state": getattr(hint, "state", None), "score": getattr(hint, "score", None),
            "target": _target_xywh(target), "text": getattr(hint, "text", ""),
            "final": bool(getattr(hint, "final", True))}


def _target_xywh(t):
    """A target window given as a CropWindow-like object, a dict or (x, y, w[, h])."""
    if t is None:
        return None
    if all(hasattr(t, k) for k in ("x", "y", "w")):
        return (float(t.x), float(t.y), float(t.w), float(getattr(t, "h", ASPECT * t.w)))
    if isinstance(t, dict) and all(k in t for k in ("x", "y", "w")):
        return (float(t["x"]), float(t["y"]), float(t["w"]), float(t.get("h", ASPECT * t["w"])))
    try:
        v = [float(a) for a in t]
    except TypeError:
        return None
    if len(v) == 3:
        v.append(ASPECT * v[2])
    return tuple(v) if len(v) == 4 else None


def asked(h: dict, config: StreamConfig) -> tuple[float, float, float]:
    """What the hint asks, per part: ``(pan_x, pan_y, log zoom)``, 0 for a part not asked."""
    if h["state"] in ("good", "no subject"):
        return 0.0, 0.0, 0.0
    dx, dy = h["pan"]
    z = h["zoom"] if h["zoom"] > 0 and math.isfinite(h["zoom"]) else 1.0
    dz = config.zoom_deadzone
    return (dx if abs(dx) >= config.pan_deadzone else 0.0, dy if abs(dy) >= config.pan_deadzone else 0.0,
            math.log(z) if (z >= dz or z <= 1.0 / dz) else 0.0)


def follow(win, ask: tuple[float, float, float], f: float) -> np.ndarray:
    """The window after moving a fraction ``f`` of the asked move (before any clamp)."""
    cx, cy, w = (float(v) for v in win)
    dx, dy, lz = ask
    return np.array([cx + f * dx * w, cy + f * dy * ASPECT * w, w * math.exp(-f * lz)])


def _step(a, b) -> tuple[float, float]:
    """Position and log-scale change from window ``a`` to ``b``, as fractions of a's width."""
    return float(math.hypot(b[0] - a[0], b[1] - a[1]) / a[2]), float(abs(math.log(b[2] / a[2])))


def _rest(steps: np.ndarray, cfg: LoopConfig) -> tuple[bool, int | None]:
    """At rest over the last frames, and the first frame after which every step is small."""
    small = (steps[:, 0] < cfg.rest_step) & (steps[:, 1] < cfg.rest_step)
    n = len(steps)
    first = n
    while first > 0 and small[first - 1]:
        first -= 1
    tail = steps[-cfg.rest_frames:]
    at_rest = bool(n >= cfg.rest_frames and first <= n - cfg.rest_frames
                   and tail[:, 0].sum() < cfg.rest_path and tail[:, 1].sum() < cfg.rest_path)
    return at_rest, (first if first < n else None)


def _reversals(values: np.ndarray) -> int:
    s = np.sign(values[values != 0])
    return int(np.count_nonzero(s[1:] != s[:-1]))


def simulate(scene: Scene, engine, *, start, follow_fraction: float, rng: np.random.RandomState,
             cfg: LoopConfig | None = None, frames: int | None = None, stop_when_good: bool = False,
             camera: dict | None = None) -> dict:
    """Run one photographer over ``scene`` from ``start`` for ``frames`` frames.

    ``engine`` is anything with ``update(frame)`` returning an object with a ``hint``
    (and a ``config`` with the dead zones, else StreamConfig's). ``camera``, when given,
    is a dict whose ``"window"`` is set to the rendered ``(cx, cy, w)`` before each
    ``update`` (a test's oracle reads it). Returns the traces: ``held`` (the window held
    before frame t), ``shown`` (the one rendered), ``commanded`` (the move asked after
    frame t, unclamped), ``asked`` and the hint's fields.
    """
    cfg = cfg or LoopConfig()
    frames = cfg.frames if frames is None else frames
    config = getattr(engine, "config", None) or StreamConfig()
    held = clamp_window(scene, start, cfg.max_zoom)
    tr = {"held": [], "shown": [], "commanded": [], "asked": [], "state": [], "score": [], "text": [],
          "target": [], "final": []}
    for _ in range(frames):
        shake = rng.normal(0.0, 1.0, 3)
        s = held[2] / VIEW_WH[0]
        shown = clamp_window(scene, (held[0] + cfg.shake_px * s * shake[0], held[1] + cfg.shake_px * s * shake[1],
                                     held[2] * math.exp(cfg.scale_jitter * shake[2])), cfg.max_zoom)
        if camera is not None:
            camera["window"] = shown.copy()
        h = read_hint(engine.update(render_view(scene, shown)).hint)
        a = asked(h, config)
        want = follow(held, a, follow_fraction)
        tr["held"].append(held.tolist())
        tr["shown"].append(shown.tolist())
        tr["commanded"].append(list(_step(held, want)))
        tr["asked"].append(list(a))
        for k in ("state", "score", "text", "target", "final"):
            tr[k].append(h[k])
        if stop_when_good and h["state"] == "good":
            break
        held = clamp_window(scene, want, cfg.max_zoom)
    tr["held"].append(held.tolist())
    return tr


def measure(scene: Scene, tr: dict, cfg: LoopConfig, crop_config: CropConfig | None) -> dict:
    """The figures of one run from its traces."""
    held = np.asarray(tr["held"])
    commanded = np.asarray(tr["commanded"])
    moved = np.array([_step(a, b) for a, b in zip(held[:-1], held[1:])])
    at_rest, to_rest = _rest(commanded, cfg)
    still, _ = _rest(moved, cfg)
    asked_ = np.asarray(tr["asked"])
    rev = {k: _reversals(asked_[:, i]) for i, k in enumerate(("pan_x", "pan_y", "zoom"))}
    rev["total"] = sum(rev.values())
    # the windows the photographer held for the first and the last frame, without the
    # hand's shake (which is noise on both ends, unrelated to the advice)
    start = composition(scene, tr["held"][0], crop_config=crop_config)
    end = composition(scene, tr["held"][-2], crop_config=crop_config)
    e0, e1 = start["energy"], end["energy"]
    tail = slice(-cfg.rest_frames, None)
    states = tr["state"][tail]
    out = {
        "at_rest": at_rest, "still": still, "blocked": bool(still and not at_rest),
        "frames_to_rest": to_rest if at_rest else None, "reversals": rev,
        "start": start, "end": end,
        "better": bool(e1 < e0), "clearly_worse": bool(e1 > (1.0 + cfg.clearly_worse) * e0),
        "moved": bool(np.abs(held - held[0]).max() > 1e-9),
        "energy_ratio": float(e1 / e0) if e0 > 0 else None,
        "pp_better": None if start["power_point"] is None else bool(end["power_point"] < start["power_point"]),
        "horizon_better": None if start["horizon"] is None else bool(end["horizon"] < start["horizon"]),
        "zoom_vs_start": float(held[0][2] / held[-1][2]),
        "zoom_vs_full": float(scene.w_full / held[-1][2]),
        "at_zoom_limit": bool(held[-1][2] <= scene.w_full / cfg.max_zoom * (1 + 1e-9)),
        "state_end": tr["state"][-1],
        "good_share_last": (float(np.mean([s == "good" for s in states])) if any(s is not None for s in states)
                            else None),
        "score_end": tr["score"][-1],
        "text_end": tr["text"][-1],
    }
    return out


def target_window(scene: Scene, shown, target, cfg: LoopConfig, *, clamped: list | None = None) -> np.ndarray:
    """The scene window ``(cx, cy, w)`` of a hint's ``target`` (view pixels) seen from the
    window ``shown``, clamped to the scene and the zoom limits. ``clamped``, when given,
    gets True appended if that moved the window by more than 1% of its width (a camera
    cannot be put there: the scene ends, or the lens)."""
    x0, y0, w0, _ = window_xywh(shown)
    s = w0 / VIEW_WH[0]
    tx, ty, tw, th = target
    raw = np.array([x0 + (tx + tw / 2) * s, y0 + (ty + th / 2) * s, tw * s])
    out = clamp_window(scene, raw, cfg.max_zoom)
    if clamped is not None:
        clamped.append(bool(np.abs(out - raw).max() > 0.01 * raw[2]))
    return out


def run_one(scene: Scene, *, seed: int, index: int, make_engine, cfg: LoopConfig, keep_trace: bool = True,
            camera: dict | None = None) -> dict:
    """One run: the loop from a random start, and the "already at target" check.

    ``make_engine()`` gives a fresh engine; ``camera`` is passed to :func:`simulate`.
    """
    rng = np.random.RandomState([seed, index, 1])
    f = float(rng.uniform(*cfg.follow))
    start = start_window(scene, rng, cfg)
    engine = make_engine()
    crop_config = (getattr(engine, "config", None) or StreamConfig()).crop
    tr = simulate(scene, engine, start=start, follow_fraction=f, rng=np.random.RandomState([seed, index, 2]),
                  cfg=cfg, camera=camera)
    res = {"name": scene.name, "kind": scene.kind, "index": index, "follow": f, "frames": cfg.frames}
    res.update(measure(scene, tr, cfg, crop_config))
    # the camera already at the engine's own target: frames until it says "good". A
    # target that is a step (hint.final False: the zoom of one hint is bounded) is not
    # where the advice ends: the camera is put there, exactly, until a final one
    check = {"available": False, "frames_to_good": None}
    t0, shown, final = tr["target"][0], tr["shown"][0], tr["final"][0]
    if t0 is not None and tr["state"][0] is not None:
        hops, clamped = 0, []
        at = target_window(scene, shown, t0, cfg, clamped=clamped)
        while not final and hops < cfg.max_hops:
            hops += 1
            hop = simulate(scene, make_engine(), start=at, follow_fraction=f, rng=np.random.RandomState([seed, index, 4]),
                           cfg=replace(cfg, shake_px=0.0, scale_jitter=0.0), frames=1)
            if hop["target"][0] is None:
                break
            at, final = target_window(scene, hop["shown"][0], hop["target"][0], cfg, clamped=clamped), hop["final"][0]
        t2 = simulate(scene, make_engine(), start=at, follow_fraction=f, rng=np.random.RandomState([seed, index, 3]),
                      cfg=cfg, frames=cfg.target_frames, stop_when_good=True, camera=camera)
        good = [i for i, st in enumerate(t2["state"]) if st == "good"]
        check = {"available": True, "frames_to_good": (good[0] + 1) if good else None, "window": at.tolist(),
                 "hops": hops, "final": bool(final), "beyond_scene": any(clamped)}
    res["target_check"] = check
    if keep_trace:
        res["trace"] = {k: tr[k] for k in ("held", "commanded", "asked", "state", "score", "text")}
    return res


# ----------------------------------------------------------------------------------
# Aggregates
# ----------------------------------------------------------------------------------
def _share(flags) -> float | None:
    flags = [bool(v) for v in flags if v is not None]
    return float(np.mean(flags)) if flags else None


def _pct(vals, q) -> float | None:
    vals = [v for v in vals if v is not None]
    return float(np.percentile(vals, q)) if vals else None


def summarize(runs: list[dict], cfg: LoopConfig) -> dict:
    """The aggregate figures of a set of runs."""
    rest = [r for r in runs if r["at_rest"]]
    every_check = [r["target_check"] for r in runs if r["target_check"]["available"]]
    # a target beyond the scene's edge (or the zoom limits) is not a place a camera can
    # be put: those checks are counted apart (the loop meets such targets as limits)
    checks = [c for c in every_check if not c.get("beyond_scene", False)]
    has_state = any(r["state_end"] is not None for r in runs)
    out = {
        "n": len(runs), "n_at_rest": len(rest),
        "at_rest": _share(r["at_rest"] for r in runs),
        "still": _share(r["still"] for r in runs),
        "blocked": _share(r["blocked"] for r in runs),
        "frames_to_rest_median": _pct([r["frames_to_rest"] for r in rest], 50),
        "frames_to_rest_p90": _pct([r["frames_to_rest"] for r in rest], 90),
        "reversals_median": _pct([r["reversals"]["total"] for r in runs], 50),
        "reversals_p90": _pct([r["reversals"]["total"] for r in runs], 90),
        "reversals_median_axes": {k: _pct([r["reversals"][k] for r in runs], 50) for k in ("pan_x", "pan_y", "zoom")},
        "whole_start": _share(r["start"]["whole"] for r in runs),
        "whole_at_rest": _share(r["end"]["whole"] for r in rest),
        "whole_end": _share(r["end"]["whole"] for r in runs),
        "better_at_rest": _share(r["better"] for r in rest),
        "unasked": sum(not r.get("moved", True) for r in runs),
        "better_or_unasked_at_rest": _share(r["better"] or not r.get("moved", True) for r in rest),
        "better_at_rest_moved": _share(r["better"] for r in rest if r.get("moved", True)),
        "clearly_worse_at_rest": sum(r["clearly_worse"] for r in rest) if rest else None,
        "better_end": _share(r["better"] for r in runs),
        "clearly_worse_end": sum(r["clearly_worse"] for r in runs),
        "energy_ratio_median": _pct([r["energy_ratio"] for r in runs], 50),
        "pp_better_end": _share(r["pp_better"] for r in runs),
        "pp_start_median": _pct([r["start"]["power_point"] for r in runs], 50),
        "pp_end_median": _pct([r["end"]["power_point"] for r in runs], 50),
        "horizon_better_end": _share(r["horizon_better"] for r in runs),
        "horizon_start_median": _pct([r["start"]["horizon"] for r in runs], 50),
        "horizon_end_median": _pct([r["end"]["horizon"] for r in runs], 50),
        "zoom_vs_start_median": _pct([r["zoom_vs_start"] for r in runs], 50),
        "zoom_vs_start_p90": _pct([r["zoom_vs_start"] for r in runs], 90),
        "zoom_vs_full_median": _pct([r["zoom_vs_full"] for r in runs], 50),
        "zoom_at_rest_median": _pct([r["zoom_vs_start"] for r in rest], 50),
        "at_zoom_limit": _share(r["at_zoom_limit"] for r in runs),
        "good_at_rest": _share(r["state_end"] == "good" for r in rest) if has_state and rest else None,
        "score_end_median": _pct([r["score_end"] for r in runs if isinstance(r["score_end"], (int, float))], 50),
        "target_checks": len(checks),
        "target_beyond_scene": len(every_check) - len(checks),
        "good_within_5_all": (_share(c["frames_to_good"] is not None and c["frames_to_good"] <= cfg.good_within
                                     for c in every_check) if every_check else None),
        "good_within_5": (_share(c["frames_to_good"] is not None and c["frames_to_good"] <= cfg.good_within
                                 for c in checks) if checks else None),
        "frames_to_good_median": _pct([c["frames_to_good"] for c in checks], 50) if checks else None,
        "target_steps": int(sum(c.get("hops", 0) > 0 for c in checks)),
        "target_not_final": int(sum(not c.get("final", True) for c in checks)),
        "texts_end": _top_texts(r["text_end"] for r in runs),
    }
    return out


def _top_texts(texts, k=3) -> list:
    """The most common advice, its numbers left out ("zoom in 1.7x" -> "zoom in")."""
    counts: dict = {}
    for t in texts:
        key = ", ".join(re.sub(r"\s*[\d.]+(x|°)?", "", part).strip() for part in str(t).split(","))
        counts[key] = counts.get(key, 0) + 1
    return sorted(counts.items(), key=lambda kv: -kv[1])[:k]


def acceptance(summary: dict) -> list[tuple[str, str, object, bool | None]]:
    """Issue 9's targets against ``summary``: (label, target, measured, passed or None)."""
    rows = []
    for key, label, op, value in ACCEPTANCE:
        v = summary.get(key)
        if v is None:
            ok = None if key == "good_within_5" else False
        else:
            ok = v >= value if op == ">=" else v <= value
        rows.append((label, f"{op} {value:.0%}" if isinstance(value, float) else f"{op} {value}", v, ok))
    return rows


def _fmt(v, pct=False) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if pct:
        return f"{100 * v:.0f}%"
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def report(summary: dict, title: str, *, with_acceptance: bool) -> str:
    s = summary
    P = lambda k: _fmt(s[k], pct=True)  # noqa: E731
    lines = [f"== {title}: {s['n']} runs, {s['n_at_rest']} at rest =="]
    rows = [
        ("at rest (commanded move < step, path < limit, last frames)", P("at_rest")),
        ("still (held window, clamps included) / blocked by a clamp", f"{P('still')} / {P('blocked')}"),
        ("frames to rest, median / p90 (runs at rest)",
         f"{_fmt(s['frames_to_rest_median'])} / {_fmt(s['frames_to_rest_p90'])}"),
        ("direction reversals, median / p90 (sum of 3 axes)",
         f"{_fmt(s['reversals_median'])} / {_fmt(s['reversals_p90'])}"),
        ("  median per axis: pan x, pan y, zoom",
         ", ".join(_fmt(s['reversals_median_axes'][k]) for k in ("pan_x", "pan_y", "zoom"))),
        ("subject whole: start / at rest / end (all runs)",
         f"{P('whole_start')} / {P('whole_at_rest')} / {P('whole_end')}"),
        ("E_cr better than start: at rest / end (all runs)", f"{P('better_at_rest')} / {P('better_end')}"),
        ("  runs never asked to move (start 'good'); better of the others at rest",
         f"{s['unasked']}; {P('better_at_rest_moved')}"),
        ("E_cr clearly worse (>10%): at rest / end (counts)",
         f"{_fmt(s['clearly_worse_at_rest'])} / {_fmt(s['clearly_worse_end'])}"),
        ("E_cr end / start, median", _fmt(s["energy_ratio_median"])),
        ("subject to power point / diag: start -> end (median), better",
         f"{_fmt(s['pp_start_median'])} -> {_fmt(s['pp_end_median'])}, {P('pp_better_end')}"),
        ("horizon to thirds line / height: start -> end (median), better",
         f"{_fmt(s['horizon_start_median'])} -> {_fmt(s['horizon_end_median'])}, {P('horizon_better_end')}"),
        ("zoom end vs start: median / p90; at rest median",
         f"{_fmt(s['zoom_vs_start_median'])} / {_fmt(s['zoom_vs_start_p90'])}; {_fmt(s['zoom_at_rest_median'])}"),
        ("zoom end vs widest window, median; at the zoom limit",
         f"{_fmt(s['zoom_vs_full_median'])}; {P('at_zoom_limit')}"),
        ("state 'good' at rest; score at end (median)", f"{P('good_at_rest')}; {_fmt(s['score_end_median'])}"),
        ("at target: 'good' within 5 frames; frames to good (median)",
         f"{P('good_within_5')}; {_fmt(s['frames_to_good_median'])} ({s['target_checks']} checks)"),
        ("  targets beyond the scene (not counted); all checks counted", f"{s['target_beyond_scene']}; {P('good_within_5_all')}"),
        ("  first target a step (hops to a final one) / still not final", f"{s['target_steps']} / {s['target_not_final']}"),
        ("last hint's text (most common)", "; ".join(f"{t!r} x{n}" for t, n in s["texts_end"])),
    ]
    width = max(len(r[0]) for r in rows)
    lines += [f"  {a:<{width}}  {b}" for a, b in rows]
    if with_acceptance:
        lines.append("  acceptance (issue 9)        target    measured  verdict")
        for label, target, v, ok in acceptance(s):
            pct = isinstance(v, float) and "%" in target
            verdict = "n/a" if ok is None else ("pass" if ok else "FAIL")
            lines.append(f"    {label:<36} {target:>7}  {_fmt(v, pct=pct):>8}  {verdict}")
    return "\n".join(lines)


# ----------------------------------------------------------------------------------
# Driver
# ----------------------------------------------------------------------------------
_WORKER: dict = {}


def engine_factory(saliency: str | None):
    """A maker of fresh engines sharing one saliency backend (its caches) per process."""
    if saliency not in _WORKER:
        from engine.saliency import make_saliency

        _WORKER[saliency] = make_saliency(saliency or "gbvs")  # the engine's default is GBVS
    backend = _WORKER[saliency]
    return lambda: StreamEngine(StreamConfig(mode="hints"), saliency=backend)


def _init_worker() -> None:
    cv2.setNumThreads(1)


def _job(args: tuple) -> dict:
    kind, key, seed, saliency, cfg, keep_trace = args
    make_engine = engine_factory(saliency)
    if kind == "scene":
        scene = generated_scene(seed, key)
        index = key
    else:
        scene = photo_scene(Path(key), make_engine().detector)
        index = _stable_index(Path(key).name)
        if scene is None:
            return {"name": Path(key).name, "kind": "photo", "skipped": "no element detected"}
    return run_one(scene, seed=seed, index=index, make_engine=make_engine, cfg=cfg, keep_trace=keep_trace)


def _stable_index(name: str) -> int:
    return 100000 + sum((i + 1) * ord(c) for i, c in enumerate(name)) % 100000


def run_all(jobs_list: list, *, jobs: int, progress=True) -> list[dict]:
    out = []
    t0 = time.perf_counter()
    if jobs > 1:
        import multiprocessing as mp

        with mp.get_context("fork").Pool(jobs, initializer=_init_worker) as pool:
            for i, r in enumerate(pool.imap(_job, jobs_list)):
                out.append(r)
                if progress:
                    _progress(i + 1, len(jobs_list), r, t0)
    else:
        for i, a in enumerate(jobs_list):
            out.append(_job(a))
            if progress:
                _progress(i + 1, len(jobs_list), out[-1], t0)
    return out


def _progress(i: int, n: int, r: dict, t0: float) -> None:
    el = time.perf_counter() - t0
    what = r.get("skipped") or (f"rest={'y' if r['at_rest'] else 'n'} whole={'y' if r['end']['whole'] else 'n'} "
                                f"zoom={r['zoom_vs_start']:.2f} rev={r['reversals']['total']}")
    print(f"[{i}/{n}] {r['name']}: {what}  ({el:.0f} s, eta {el / i * (n - i):.0f} s)", file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenes", type=int, default=100, help="generated scenes (default 100)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--frames", type=int, default=120, help="frames per run (default 120: 4 s at 30 fps)")
    p.add_argument("--photos", action="store_true", help="also the photographs of sample_frames/ and ../shared/photos/")
    p.add_argument("--saliency", default=None, help="gbvs (the engine's default), spectral or onnx")
    p.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1), help="processes (default 2)")
    p.add_argument("--json", type=Path, default=None, help="write every run's figures and traces here")
    p.add_argument("--no-trace", action="store_true", help="leave the per-frame traces out of the JSON")
    a = p.parse_args(argv)
    if a.scenes < 0 or a.frames < 1:
        p.error("--scenes must be >= 0 and --frames >= 1")
    cfg = LoopConfig(frames=a.frames)
    work = [("scene", i, a.seed, a.saliency, cfg, not a.no_trace) for i in range(a.scenes)]
    if a.photos:
        work += [("photo", str(path), a.seed, a.saliency, cfg, not a.no_trace) for path in photo_paths()]
    t0 = time.perf_counter()
    runs = run_all(work, jobs=max(1, a.jobs))
    elapsed = time.perf_counter() - t0
    scenes = [r for r in runs if r.get("kind") == "scene" and "skipped" not in r]
    photos = [r for r in runs if r.get("kind") == "photo" and "skipped" not in r]
    skipped = [r["name"] for r in runs if "skipped" in r]
    doc = {"schema": 1, "command": " ".join(["python", "tools/eval_coach.py", *(argv or sys.argv[1:])]),
           "seed": a.seed, "saliency": a.saliency or "gbvs", "config": asdict(cfg), "elapsed_s": elapsed,
           "summary": {}, "skipped": skipped, "runs": runs}
    print(f"eval_coach: seed {a.seed}, {a.frames} frames, saliency {a.saliency or 'gbvs (default)'}, "
          f"{elapsed:.0f} s on {a.jobs} process(es)")
    if scenes:
        sm = doc["summary"]["scenes"] = summarize(scenes, cfg)
        sm["acceptance"] = [{"target": lab, "goal": tgt, "measured": v, "pass": ok}
                            for lab, tgt, v, ok in acceptance(sm)]
        print(report(sm, "generated scenes (truth known)", with_acceptance=True))
    if photos:
        doc["summary"]["photos"] = summarize(photos, cfg)
        print(report(doc["summary"]["photos"], "photo views (truth = the engine's detection of the whole photo)",
                     with_acceptance=False))
    if skipped:
        print(f"skipped (nothing detected): {', '.join(skipped)}")
    if a.json is not None:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(doc, default=_json_default))
        print(f"wrote {a.json}")
    return 0


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


if __name__ == "__main__":
    sys.exit(main())
