"""The viewfinder coach: a camera move toward the best framing near the current one.

A hint is a *move from the current frame* (DESIGN.md, "Hints are a move from the current
frame"), so that a camera that follows it comes to rest:

1. **The target.** E_cr (eq. 5) depends only on the elements, so a window that reaches
   beyond the frame can still be scored. The frame is placed inside a *virtual frame*
   that extends it by ``reach`` of its width and height on every side, and the crop
   operator (§5, exact) finds the best window of the frame's aspect there, no narrower
   than ``1 / max_zoom`` of the frame and keeping every object ``keep_margin`` clear of
   its edges. The current frame is one of those windows, so the target's energy
   ``E_T <= E_0``, the frame's own. A target on a side of the virtual frame is searched
   again around itself (``searches``), so that it is the best window of its own
   neighbourhood: a camera brought there hears "good". The target is then kept
   (hysteresis between near-equal framings) and glided (One-Euro) in scene-locked
   coordinates by :class:`engine.motion.Framing`.
2. **The score** ``100·(E_T + ε) / (E_0 + ε)``: 100 at the target. ``ε`` (``energy_floor``
   times the frame's long side squared) keeps a frame that is already nearly perfect
   from being judged on noise: with the default 2e-3, a frame whose only fault is an
   object 14% of the long side off its power point (E_ob = ω_ob·d², ω_ob = 0.1) scores
   50. ``E_0`` is the least over the frame and the pans inside the dead zone. Both
   energies are averages over the areas the objects may truly have, from the detected
   one down to ``area_doubt`` less (``area_samples`` of them): E_sz jumps at a size
   plane, and one traced outline would put a frame near a plane on either side of it
   from one frame to the next.
3. **The state.**
   - ``'no subject'``: no object. Quiet: no move, no advice (the level is still measured).
   - ``'good'``: the score is at least ``good_enter``, and it stays good while it is at
     least ``good_leave`` (hysteresis, so it does not flicker).
   - ``'adjust'``: otherwise; the hint is the move that brings the target to the frame.
     It always asks something: a move inside the dead zones is made just large enough
     to be asked.
4. **Step back.** An object within ``edge_touch`` of a side of the frame (and not
   running from one side to the opposite one) may be cut by it: its outline there is not
   seen. The target is then widened to at least ``step_back`` times the frame about its
   own centre ("step back / zoom out"), and the state is ``'adjust'`` whatever the score
   (a frame that is ``'good'`` stays so until ``cut_frames`` frames in a row have the
   subject touching: one frame's outline is noise). No target pans away from a side that
   cuts an object: a person who cannot step back, and only pans, would cut it more.
5. **Limits.** A direction the camera does not follow becomes a scene-locked limit of
   the target (:meth:`Coach.move`).
6. **Windows are scored as pictures.** Eq. 5 is in the frame's pixels, where a window
   half as wide with the same composition has a quarter of the energy; the search
   scores each window as it looks shown at the frame's width (``CropConfig.view_width``),
   so that following a hint never zooms in to a framing worse in its own view.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .config import CoachConfig, aspect_in_limits
from .crop import CropConfig, CropSolver, crop_energies
from .elements import Elements, LineKind
from .motion import Framing, Motion, translate_elements
from .types import CropResult, CropWindow

__all__ = ["CameraHint", "CoachConfig", "Coach", "at_least_a_dead_zone", "camera_hint", "expected_energies"]

STATES = ("adjust", "good", "no subject")
_DIRECTIONS = ("left", "right", "up", "down", "in", "out")


@dataclass(frozen=True)
class CameraHint:
    """What to tell the photographer.

    Attributes
    ----------
    pan : tuple of float
        ``(dx, dy)`` as fractions of the frame's width and height: where to move the
        camera so that the target's centre comes to the frame's centre (+x right,
        +y down).
    pan_deg : tuple of float
        The same in degrees (pinhole camera with ``fov_deg`` horizontally; the vertical
        field of view follows from the aspect).
    zoom : float
        Frame width over target width: ``> 1`` zoom in, ``< 1`` step back / zoom out.
    tilt_deg : float or None
        The dominant horizon's tilt in image coordinates (positive: its right end is
        lower, it looks turned clockwise); level it by turning the camera clockwise
        by ``tilt_deg`` (the picture turns by ``-tilt_deg``). None without a horizon.
    text : str
        Short advice, e.g. ``"move left, zoom in 1.3x"``, ``"looks good"``; empty with
        no subject.
    state : {'adjust', 'good', 'no subject'}
    score : float or None
        0–100: the current frame's composition against the target's (100 at the
        target); None with no subject.
    target : CropWindow or None
        The target window in frame pixels; it may reach outside the frame (a zoom out).
    final : bool
        False when the target is a step toward a framing further away: it lies on the
        edge of what was searched (the zoom in of one hint is at most ``max_zoom``; a
        pan at most ``reach`` beyond the frame, searched again ``searches`` times), it
        steps back to see a cut subject whole, or more than ``unseen_share`` of it lies
        outside the frame (its score is a forecast from what is seen). A camera
        brought there looks again, and may be asked for more. True for a target that
        is the best framing of its own neighbourhood, when the state is ``'good'``, and
        with no subject.
    """

    pan: tuple[float, float]
    pan_deg: tuple[float, float]
    zoom: float
    tilt_deg: float | None
    text: str
    state: str = "adjust"
    score: float | None = None
    target: CropWindow | None = None
    final: bool = True

    def to_dict(self) -> dict:
        return {"pan": list(self.pan), "pan_deg": list(self.pan_deg), "zoom": self.zoom, "tilt_deg": self.tilt_deg,
                "text": self.text, "state": self.state, "score": self.score,
                "target": None if self.target is None else self.target.to_dict(), "final": self.final}


def _horizon_tilt(elements: Elements, min_weight: float) -> float | None:
    best, tilt = 0.0, None
    for ln in elements.lines:
        if ln.kind is not LineKind.HORIZONTAL or ln.weight < min_weight * elements.width:
            continue
        if ln.weight > best:
            (x0, y0), (x1, y1) = ln.p0, ln.p1
            if x1 < x0:
                x0, y0, x1, y1 = x1, y1, x0, y0
            best, tilt = ln.weight, math.degrees(math.atan2(y1 - y0, x1 - x0))
    return tilt


def _tilt_words(tilt: float | None, min_deg: float) -> list[str]:
    if tilt is None or abs(tilt) < min_deg:
        return []
    return [f"level the horizon {abs(tilt):.0f}° {'clockwise' if tilt > 0 else 'counter-clockwise'}"]


def camera_hint(window: CropWindow, elements: Elements, *, config=None) -> CameraHint:
    """The camera move that brings ``window`` (frame pixels, possibly reaching outside the
    frame) to the whole frame, and the horizon's tilt. ``config`` is a
    :class:`~engine.stream.StreamConfig` (dead zones, field of view).

    Examples
    --------
    >>> el = Elements(640, 480)
    >>> h = camera_hint(CropWindow(0, 60, 480, 360), el)
    >>> h.text, round(h.zoom, 3), h.pan[0] < 0
    ('move left, zoom in 1.3x', 1.333, True)
    >>> camera_hint(CropWindow(-80, -60, 800, 600), el).text
    'step back / zoom out 1.2x'
    """
    if config is None:
        from .stream import StreamConfig

        config = StreamConfig()
    cfg = config
    W, H = elements.width, elements.height
    cx, cy = window.center
    dx, dy = (cx - W / 2.0) / W, (cy - H / 2.0) / H
    f = (W / 2.0) / math.tan(math.radians(cfg.fov_deg) / 2.0)  # focal length in pixels
    pan_deg = (math.degrees(math.atan(dx * W / f)), math.degrees(math.atan(dy * H / f)))
    zoom = W / window.w
    tilt = _horizon_tilt(elements, cfg.horizon_weight)
    words = []
    moves = []
    if abs(dx) >= cfg.pan_deadzone:
        moves.append("left" if dx < 0 else "right")
    if abs(dy) >= cfg.pan_deadzone:
        moves.append("up" if dy < 0 else "down")
    if moves:
        words.append("move " + " and ".join(moves))
    if zoom >= cfg.zoom_deadzone:
        words.append(f"zoom in {zoom:.1f}x")
    elif zoom <= 1.0 / cfg.zoom_deadzone:
        words.append(f"step back / zoom out {1.0 / zoom:.1f}x")
    words += _tilt_words(tilt, cfg.tilt_min_deg)
    return CameraHint((float(dx), float(dy)), (float(pan_deg[0]), float(pan_deg[1])), float(zoom),
                      None if tilt is None else float(tilt), ", ".join(words) if words else "hold still")


def at_least_a_dead_zone(target: CropWindow, W: float, H: float, cfg) -> CropWindow:
    """``target``'s move from the frame, scaled so that its largest part (relative to
    its dead zone) just reaches the dead zone."""
    cx, cy = target.center
    dx, dy, lz = (cx - W / 2.0) / W, (cy - H / 2.0) / H, math.log(W / target.w)
    k = max(abs(dx) / max(cfg.pan_deadzone, 1e-9), abs(dy) / max(cfg.pan_deadzone, 1e-9),
            abs(lz) / max(math.log(cfg.zoom_deadzone), 1e-9))
    if k <= 0.0:
        return target
    g = 1.0001 / k
    w = W / math.exp(g * lz)
    h = w * target.h / target.w
    return CropWindow(W / 2.0 + g * dx * W - w / 2.0, H / 2.0 + g * dy * H - h / 2.0, w, h)


def expected_energies(elements: Elements, windows, *, config: CropConfig | None = None, doubt: float = 0.08,
                      samples: int = 4) -> np.ndarray:
    """E_cr of ``windows`` (``(n, 4)`` as ``x, y, w, h``), averaged over the objects'
    true areas: ``samples`` of them, evenly spread from the area as detected down to
    ``doubt`` less (both ends included).

    E_sz (eq. 4) jumps where an object's share of a window crosses a size plane, so
    E_cr at one area is a step function of that area: a frame a percent from a plane
    would be judged quite differently from one frame to the next, by the noise in a
    traced outline. Averaged over the areas it may truly have, a window's energy
    changes by at most ``1 / samples`` of such a jump between two areas that close.

    Examples
    --------
    >>> from engine.elements import SalientObject
    >>> el = Elements(640, 480, objects=(SalientObject.from_bbox((200, 128, 510, 448)),))
    >>> e1 = expected_energies(el, [(0, 0, 640, 480)], doubt=0.0, samples=2)
    >>> bool(np.allclose(e1, crop_energies(el, [(0, 0, 640, 480)])))
    True
    """
    # every area scaled alike moves E_sz only (E_ob, E_vb and E_ex weigh the objects by
    # their share of σ̄): one scene, its size term at each area
    return crop_energies(elements, windows, config=config,
                         area_scales=tuple(float(f) for f in np.linspace(1.0, 1.0 - doubt, samples)))


def _unseen_share(t: CropWindow, W: float, H: float) -> float:
    """The share of a window's area outside the frame ``W × H``."""
    ix = max(0.0, min(W, t.x + t.w) - max(0.0, t.x))
    iy = max(0.0, min(H, t.y + t.h) - max(0.0, t.y))
    return 1.0 - ix * iy / (t.w * t.h)


def _toward_the_cut_sides(t: CropWindow, elements: Elements, touch: float, bounds) -> CropWindow:
    """A target never pans away from a side that cuts an object: it reaches
    past each such side at least as far as a zoom out about the frame's centre would
    (a person who cannot step back, and only pans, then does not cut it more). An object
    that runs from one side to the opposite one pins neither of the two."""
    W, H = elements.width, elements.height
    x, y = t.x, t.y
    for o in elements.objects:
        left, right, top, bottom = _touched_sides(o, W, H, touch)
        if left != right:
            x = min(x, (W - t.w) / 2) if left else max(x, (W - t.w) / 2)
        if top != bottom:
            y = min(y, (H - t.h) / 2) if top else max(y, (H - t.h) / 2)
    bx0, by0, bx1, by1 = bounds[:4]
    x = min(max(x, bx0), bx1 - t.w)
    y = min(max(y, by0), by1 - t.h)
    return CropWindow(x, y, t.w, t.h)


def _touched_sides(o, W: float, H: float, touch: float) -> tuple[bool, bool, bool, bool]:
    """Whether an object's box lies within ``touch`` of the left, right, top and bottom
    sides of the frame ``W × H``."""
    x0, y0, x1, y1 = o.bbox
    return x0 <= touch, x1 >= W - touch, y0 <= touch, y1 >= H - touch


def _cut_by_the_frame(o, W: float, H: float, touch: float) -> bool:
    """An object the frame cuts, that stepping back would show whole: it touches a side
    but does not run from one side to the opposite one (a band of ground or sky)."""
    left, right, top, bottom = _touched_sides(o, W, H, touch)
    return (left or top or right or bottom) and not (left and right) and not (top and bottom)


def _asked_moves(h: CameraHint, cfg) -> dict[str, float]:
    """The directions a hint asks (outside the dead zones) and how far: pans in frame
    widths and heights, zooms in log scale."""
    out = {}
    if abs(h.pan[0]) >= cfg.pan_deadzone:
        out["left" if h.pan[0] < 0 else "right"] = abs(h.pan[0])
    if abs(h.pan[1]) >= cfg.pan_deadzone:
        out["up" if h.pan[1] < 0 else "down"] = abs(h.pan[1])
    if h.zoom >= cfg.zoom_deadzone or h.zoom <= 1.0 / cfg.zoom_deadzone:
        out["in" if h.zoom > 1 else "out"] = abs(math.log(h.zoom))
    return out


def _asks_a_move(h: CameraHint, cfg) -> bool:
    return (abs(h.pan[0]) >= cfg.pan_deadzone or abs(h.pan[1]) >= cfg.pan_deadzone
            or h.zoom >= cfg.zoom_deadzone or h.zoom <= 1.0 / cfg.zoom_deadzone)


class Coach:
    """The hint of each frame of a stream, with its state kept (see the module).

    Parameters
    ----------
    config : CoachConfig, optional
    stream : StreamConfig, optional
        Dead zones, field of view, horizon, smoothing, hysteresis and the crop's weights
        (its aspect is not used: a camera move keeps the frame's aspect).

    Examples
    --------
    >>> from engine.elements import SalientObject
    >>> el = Elements(640, 480, objects=(SalientObject.from_bbox((280, 200, 360, 280)),))
    >>> h = Coach().update(el)
    >>> h.state, h.pan[0] != 0.0, 0 < h.score < 100
    ('adjust', True, True)
    >>> Coach().update(Elements(640, 480)).state
    'no subject'
    """

    def __init__(self, config: CoachConfig | None = None, stream=None) -> None:
        from .stream import SmoothingConfig, StreamConfig

        self.config = config or CoachConfig()
        self.stream = stream or StreamConfig()
        base = self.stream.crop or CropConfig()
        c = self.config
        self._crop_base = dict(top_k=c.top_k, distinct_iou=base.distinct_iou, weights=base.weights,
                               size_peaks=base.size_peaks, shortcuts=base.shortcuts, exclusion=base.exclusion,
                               plane_margin=1.0 - math.sqrt(1.0 - c.area_doubt))
        self.solver = CropSolver(CropConfig(**self._crop_base))
        self.framing = Framing(self.stream.smoothing or SmoothingConfig(), hysteresis=self.stream.hysteresis,
                               match_iou=self.stream.match_iou)
        self.reset()

    def reset(self) -> None:
        """Forget the stream (after a scene cut)."""
        self.solver.reset()
        self.framing.clear()
        self.raw: CropResult | None = None
        self.good = False
        self.limits: dict[str, float] = {}  # blocked direction -> its limit (frame pixels, scene-locked)
        self._asked: dict[str, float] = {}  # last hint's move per direction
        self._follow = {d: [0, 0.0, 0.0] for d in _DIRECTIONS}  # frames asked, amount asked, amount moved
        self._cut_run = 0  # frames in a row with a subject cut by the frame

    def _debounced_cut(self, now: bool) -> bool:
        """Whether a subject is cut by the frame, for the step back. While the frame is
        'good', only ``cut_frames`` frames in a row of it (an outline that reaches the
        side on one frame in three does not break 'good'); otherwise at once."""
        self._cut_run = self._cut_run + 1 if now else 0
        return now and (not self.good or self._cut_run >= self.config.cut_frames)

    def move(self, motion: Motion, W: float, H: float) -> None:
        """Carry the kept target and the limits with the camera, and note how the camera
        followed the last hint.

        A direction asked on ``block_frames`` frames in a row, in which the camera moved
        less than ``block_share`` of what was asked, is *blocked* (a wall, the lens at its
        widest, a person who will not): the frame's edge on that side (or its width, for
        a zoom) becomes a limit, locked to the scene, that the target does not cross
        until the camera is seen moving that way again.
        """
        self.framing.move(motion, W)
        d = motion.displacement((W / 2.0, H / 2.0))
        moved = {"left": d[0] / W, "right": -d[0] / W, "up": d[1] / H, "down": -d[1] / H,
                 "in": math.log(max(motion.scale, 1e-9)), "out": -math.log(max(motion.scale, 1e-9))}
        lim = self.limits
        for k in ("left", "right"):
            if k in lim:
                lim[k] = float(motion.apply((lim[k], H / 2.0))[0, 0])
        for k in ("up", "down"):
            if k in lim:
                lim[k] = float(motion.apply((W / 2.0, lim[k]))[0, 1])
        for k in ("in", "out"):
            if k in lim:
                lim[k] *= motion.scale
        edge = {"left": 0.0, "right": W, "up": 0.0, "down": H, "in": W, "out": W}
        cfg = self.config
        for k in _DIRECTIONS:
            f = self._follow[k]
            if moved[k] > cfg.unblock_move:
                lim.pop(k, None)
            if k in self._asked:
                f[0] += 1
                f[1] += self._asked[k]
                f[2] += moved[k]
                if f[0] >= cfg.block_frames and f[2] < cfg.block_share * f[1]:
                    lim[k] = edge[k]
                    f[:] = [0, 0.0, 0.0]
            else:
                f[:] = [0, 0.0, 0.0]

    @property
    def blocked(self) -> set[str]:
        """The directions the camera was found not to follow."""
        return set(self.limits)

    def _bounds(self, W: float, H: float, around: CropWindow | None = None) -> tuple[float, ...]:
        """Where the target may lie when searched ``around`` a window (the frame by
        default), in frame pixels: ``x0, y0, x1, y1`` (always holding the frame, whose
        elements are all that is known) and the least and greatest width. At most
        ``reach`` of the window beyond each of its sides, never past a limit, and in
        all at most ``2·reach`` beyond the frame; the zoom in is ``max_zoom`` of the
        frame at most (a larger one is found, and asked, a step at a time: a subject
        seen from afar is seen coarsely)."""
        r, lim = self.config.reach, self.limits
        a = around or CropWindow(0.0, 0.0, W, H)
        x0 = min(0.0, max(a.x - r * a.w, lim.get("left", -math.inf), -2 * r * W))
        x1 = max(W, min(a.x + a.w + r * a.w, lim.get("right", math.inf), W + 2 * r * W))
        y0 = min(0.0, max(a.y - r * a.h, lim.get("up", -math.inf), -2 * r * H))
        y1 = max(H, min(a.y + a.h + r * a.h, lim.get("down", math.inf), H + 2 * r * H))
        w_hi = min(x1 - x0, (y1 - y0) * W / H, lim.get("out", math.inf), a.w * (1 + 2 * r))
        w_lo = min(w_hi, max(W / self.config.max_zoom, lim.get("in", 0.0)))
        return x0, y0, x1, y1, w_lo, max(w_hi, w_lo)

    def _near_frame(self, elements: Elements) -> np.ndarray:
        """The frame and the frames a pan dead zone away from it (``±pan_deadzone``) that
        hold every object, ``(n, 4)`` in frame pixels, the frame first: pans nobody is
        asked for. (Not zooms: E_sz jumps where an object's area fraction passes from
        one size peak to the next, and a frame just on the wrong side of such a jump is
        worse, however small the zoom that fixes it.)"""
        W, H, dz = elements.width, elements.height, self.stream.pan_deadzone
        boxes = np.array([o.bbox for o in elements.objects])
        x0, y0 = boxes[:, :2].min(0)
        x1, y1 = boxes[:, 2:].max(0)
        near = [(0.0, 0.0, W, H)]
        for fy in (-1.0, 0.0, 1.0):
            for fx in (-1.0, 0.0, 1.0):
                x, y = fx * dz * W, fy * dz * H
                if (fx or fy) and x <= x0 and y <= y0 and x + W >= x1 and y + H >= y1:
                    near.append((x, y, W, H))
        return np.array(near)

    def _search(self, elements: Elements, bounds) -> tuple[CropResult, Elements, CropConfig, tuple[float, float]]:
        """E_cr's optimum over the windows of the frame's aspect within ``bounds``
        (:meth:`_bounds`), in the virtual frame that the bounds span."""
        W, H = elements.width, elements.height
        bx0, by0, bx1, by1, w_lo, w_hi = bounds
        Wv, Hv = bx1 - bx0, by1 - by0
        virtual = translate_elements(elements, (-bx0, -by0), (Wv, Hv))
        w_max = min(Wv, Hv * W / H)  # the widest window of the frame's aspect
        crop_cfg = CropConfig(**self._crop_base, aspect_wh=(W, H), min_scale=min(1.0, w_lo / w_max),
                              max_scale=min(1.0, w_hi / w_max),
                              keep_margin=self.config.keep_margin * W / max(Wv, Hv),
                              exclusion_scale=max(W, H),  # leaving out costs what it costs in the frame
                              view_width=W)  # each window scored as the picture it makes: no bias to zoom in
        return self.solver.update(virtual, config=crop_cfg), virtual, crop_cfg, (-bx0, -by0)

    def _on_edge(self, t: CropWindow, bounds, W: float, zoom_in: bool = False) -> bool:
        """A window (frame pixels) on the edge of what ``bounds`` let the search reach: a
        side of the virtual frame or the widest window short of the farthest zoom out
        (and, with ``zoom_in``, the narrowest)."""
        bx0, by0, bx1, by1, w_lo, w_hi = bounds
        tol = 1e-6 * W
        return ((t.w >= w_hi - tol and w_hi < W * (1 + 4 * self.config.reach) - tol) or (zoom_in and t.w <= w_lo + tol)
                or t.x <= bx0 + tol or t.y <= by0 + tol or t.x + t.w >= bx1 - tol or t.y + t.h >= by1 - tol)

    def _solve(self, elements: Elements) -> tuple[CropResult, float, float, tuple]:
        """The best window near the frame (in frame pixels), E_T, E_0 and the bounds it
        was found in.

        When the optimum lies on the edge of what was searched (a side of the virtual
        frame, or its zoom out limit), the search is made again around it, up to
        ``searches`` times: the target is then the best window of its own
        neighbourhood, so that a camera brought there is told it is good.
        """
        cfg = self.config
        W, H = elements.width, elements.height
        bounds = self._bounds(W, H)
        raw, virtual, crop_cfg, (left, top) = self._search(elements, bounds)
        near = self._near_frame(elements)
        for _ in range(cfg.searches - 1):
            t = raw.window
            if not self._on_edge(CropWindow(t.x - left, t.y - top, t.w, t.h), bounds, W):
                break
            nxt = self._bounds(W, H, CropWindow(t.x - left, t.y - top, t.w, t.h))
            if np.allclose(nxt, bounds):
                break
            bounds = nxt
            raw, virtual, crop_cfg, (left, top) = self._search(elements, bounds)
        wins = np.vstack([near + [left, top, 0.0, 0.0], [raw.window.x, raw.window.y, raw.window.w, raw.window.h]])
        e = expected_energies(virtual, wins, config=crop_cfg, doubt=cfg.area_doubt, samples=cfg.area_samples)
        e0, et = float(e[:-1].min()), float(e[-1])

        def back(w: CropWindow) -> CropWindow:
            return CropWindow(w.x - left, w.y - top, w.w, w.h)

        raw = replace(raw, window=back(raw.window),
                      alternatives=tuple(replace(a, window=back(a.window)) for a in raw.alternatives))
        return raw, min(et, e0), e0, bounds

    def update(self, elements: Elements) -> CameraHint:
        """The hint for this frame's elements (call :meth:`move` first with the camera's
        motion since the last frame)."""
        cfg, scfg = self.config, self.stream
        W, H = elements.width, elements.height
        tilt = _horizon_tilt(elements, scfg.horizon_weight)
        # a frame more elongated than any window the crop takes (a 12 x 240 strip) has no
        # framing to search: it is treated as having no subject
        if not elements.objects or not aspect_in_limits((W, H)):
            self.framing.clear()
            self._cut_run = 0
            self.raw, self.good, self._asked = None, False, {}
            return CameraHint((0.0, 0.0), (0.0, 0.0), 1.0, None if tilt is None else float(tilt), "",
                              "no subject", None, None)
        raw, e_t, e_0, bounds = self._solve(elements)
        self.raw = raw
        eps = cfg.energy_floor * max(W, H) ** 2
        score = float(np.clip(100.0 * (e_t + eps) / (e_0 + eps), 0.0, 100.0))
        # the current frame is a candidate: when nothing near it is better, it is the target
        chosen = self.framing.choose(raw if e_t < e_0 else replace(raw, window=CropWindow(0.0, 0.0, W, H), energy=e_0))
        R = H / W
        bx0, by0, bx1, by1, w_lo, w_hi = bounds
        v = self.framing.smooth(chosen, W)
        w = float(np.clip(v[2] * W, w_lo, w_hi))
        cx = float(np.clip(v[0] * W, bx0 + w / 2, bx1 - w / 2))
        cy = float(np.clip(v[1] * W, by0 + R * w / 2, by1 - R * w / 2))
        self.framing.hold(np.array([cx, cy, w]) / W)
        touch = cfg.edge_touch * W
        cut = self._debounced_cut(w_hi >= W * scfg.zoom_deadzone
                                  and any(_cut_by_the_frame(o, W, H, touch) for o in elements.objects))
        if cut:
            w = max(w, min(cfg.step_back * W, w_hi))
        # never away from a side that cuts an object: its part beyond is not seen
        target = _toward_the_cut_sides(CropWindow(cx - w / 2, cy - R * w / 2, w, R * w), elements, touch, bounds)
        self.good = not cut and score >= (cfg.good_leave if self.good else cfg.good_enter)
        # (a good frame is where the advice ends: final)
        final = not (cut or (e_t < e_0 and self._on_edge(raw.window, bounds, W, zoom_in=True))
                     or _unseen_share(target, W, H) > cfg.unseen_share)
        hint = camera_hint(target, elements, config=scfg)
        if not self.good and not _asks_a_move(hint, scfg):
            # advice that asks nothing cannot be followed: the same move, made just large
            # enough to be asked (a person then overshoots it a little, and rests)
            target = at_least_a_dead_zone(target, W, H, scfg)
            hint = camera_hint(target, elements, config=scfg)
        self._asked = {} if self.good else _asked_moves(hint, scfg)
        if self.good:
            text = ", ".join(["looks good"] + _tilt_words(tilt, scfg.tilt_min_deg))
            return CameraHint(hint.pan, hint.pan_deg, hint.zoom, hint.tilt_deg, text, "good", score, target, True)
        return CameraHint(hint.pan, hint.pan_deg, hint.zoom, hint.tilt_deg, hint.text, "adjust", score, target, final)
