"""Salient objects as whole subjects (paper §4.2; issue 11, item 1).

The saliency map says *where* to look; it is coarse (GBVS lights a plain subject along
its outline, spreads a halo over the background around it and glows along a horizon), so
it cannot say where a subject ends. Colour can: a subject is a patch of colours that the
rest of the picture does not have. The rules below tie the two together, each as a person
would put it. All of it runs on a copy whose long side is ``object_side`` (128) pixels.

1. **Colour saliency.** A colour's saliency is the mean saliency of all the pixels of that
   colour (a histogram in CIELAB, 8 × 10 × 10 bins, smoothed over neighbouring bins). The
   inside of a plain subject takes its outline's colour saliency, so the whole subject
   lights up; the halo around it does not, because its colour (the sky, the ground) is
   everywhere else too, with low saliency. A small blur (0.8 px) keeps a stripe's edge
   from breaking a subject in two.
2. **The backdrop.** A colour that runs along both the left and the right side of the
   frame is the sky, the ground, a wall: the backdrop, not a subject. Its colour saliency
   is damped, to nothing once it holds ``backdrop_share`` (5 %) of both sides. This is
   also what keeps a horizon's glow off the sky and the ground.
3. **Candidates** are the connected regions of colour saliency above Otsu's threshold,
   above ``levels - 1`` higher levels between it and the peak, and above half of it (a
   second subject that the map lights less than the first), after an opening (thin
   strips of glow are cut off) and with their holes filled. Two kinds are ground, never
   objects: a band running from the left side of the frame to the right one (the sky, the
   ground, a strip along the horizon), and a region that spans the whole frame (95 % of
   its width and height, 60 % of its area): the picture itself.
4. **Figure score.** How much a candidate stands out: its mean colour saliency minus that
   of its surroundings (the rest of its box widened by a quarter of its size; where the
   frame leaves too little of that, the rest of the frame), times its area to the 1/4 (a
   large subject over a small spot of glare on it), times the square root of its
   outline's sharpness (the gradient along its outline: a subject in focus has a crisp
   outline; bokeh, clouds and glow do not). Of candidates that overlap (nested levels of
   one subject), the best-scoring one stays, or the larger one when it scores at least
   0.8 times as much (a whole subject over its most salient part: a cup with its
   saucer, not the cup alone; and a choice that does not flip from frame to frame when
   the two score about the same). Candidates under ``keep_ratio`` (a quarter) of the
   best one's score are too weak to be subjects.
5. **Whole subjects.** Parts of a subject less salient than its core (a person's head and
   legs next to a bright shirt) join it when they touch it and stand out from what
   surrounds it: colour saliency a quarter of the way from the surroundings' level to the
   object's (hysteresis). Parts whose colour is not the backdrop's join it too, while they
   at most double it. A part joins only within the object's reach (no farther from it
   than its own width and height), and nothing joins that runs on into the ground or
   leaves the object's box much emptier: the grown object must fill at least 0.7 times
   the share of its box that the core filled of its own. A strip running past the
   object (along the horizon, the edge of a sky) widens its box and adds little; a
   person's head and legs fill about as much of the grown box as the shirt did of its
   own. The outline then lies where the colour saliency is half-way from the
   surroundings' level to the object's (its edge pixels below that are mostly
   background).
6. **No fragments.** An object lying within a larger object's outline (80 % of it inside
   that object's convex hull: an eye in a face, a spot on a wing) is part of it, not an
   object of its own.
7. **The sky is not a subject.** Pixels that are smooth (the gradient about them under
   0.6 of the frame's mean), light (at least the frame's 60th percentile of lightness)
   and neither warm nor green (CIELAB a within ±15 and b at most 8 of neutral), joined to
   the top side of the frame along a tenth of its width or more, are the sky. A
   candidate lying 60 % or more in it is the sky between two houses or two trees,
   which rule 2 misses because the sky does not reach the frame's sides: not an object.
   But a figure on the sky (a white balloon cut by the top of the frame, smooth and
   light itself) is kept: one whose surroundings are mostly smooth, cool pixels (the sky,
   however dark it gets lower down) of another colour (CIELAB ΔE of 15 or more in 8-bit
   units).
8. **Subjects are compact.** A subject fills most of its convex hull; what stands out
   as much but wraps around other things (the sky between a rocket's towers, a wall
   around a doorway, a curved strip of leaf, a ragged run of clouds) does not. Each
   object's σ is multiplied by its solidity (its area over its filled convex hull's, in
   (0, 1]) cubed, so such a region no longer outranks the compact subject beside it.
   (Not the candidates' score: the choice among nested candidates then dropped what
   runs through a picture, a forest path, for a patch of sky.)

An object's saliency σ is how much it stands out: its colour-saliency contrast (rule 4)
times the square root of its outline's sharpness, times its solidity cubed (rule 8), in
[0, 1]. Objects come most salient first by σ·A (the paper's area-weighted saliency).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import cv2
import numpy as np

__all__ = ["colour_saliency", "find_objects", "hull_mask", "reduced_frame", "sky_mask", "working_size"]

_BINS = (8, 10, 10)  # L, a, b
_AB_WIDTH = 12  # a and b bins of 12 levels around the neutral 128: ±60 covers natural colours
_EDGE_STRIP = 0.03  # the frame's left and right sides, as a share of its width
_CS_BLUR = 0.8  # px at object_side
_RING = 0.25  # a candidate's surroundings: its box widened by this share of the root of its area
_OVERLAP = 0.3  # candidates sharing this share of the smaller one are one subject
_SAME = 0.05  # regions whose area and box differ by at most this are the same candidate
_WHOLE_BIAS = 0.8  # of two such, the larger stays unless the smaller scores 1/0.8 times more
_HYSTERESIS = 0.25  # rule 5: from the surroundings' level towards the object's
_NON_BACKDROP_GAIN = 2.0  # rule 5: non-backdrop parts may at most double an object
_NON_BACKDROP_LEVEL = 0.05  # ... and must stand out a little from the surroundings
_GROWTH_CAP = 4.0  # hysteresis may at most quadruple an object
_REACH = 1.0  # ... and grows no farther from it than its own width and height
_FILL_KEPT = 0.7  # ... and keeps at least this share of the core's fill of its box
_WITHIN = 0.8  # rule 6: an object with this share of it within a larger one's outline is part of it
_COMPACTNESS = 3.0  # rule 8: σ is multiplied by the object's solidity to this power
_SKY_SMOOTH = 0.6  # rule 7: the sky's gradient (5 × 5 mean) is under this share of the frame's mean
_SKY_LIGHT = 60  # ... its lightness at least this percentile of the frame's
_SKY_WARM, _SKY_RED = 8, 15  # ... CIELAB b at most this, |a| at most that, off neutral
_SKY_TOP = 0.1  # ... and it joins the top side along this share of the width
_SKY_SHARE = 0.6  # a candidate with this share of it in the sky is the sky ...
_SKY_FIGURE = 15.0  # ... unless sky around it differs in colour by this much (CIELAB, 8-bit units)


def _smooth_bins(h: np.ndarray) -> np.ndarray:
    """Histograms over ``_BINS`` (the last axis, flat) smoothed by [1, 2, 1] / 4 along each
    colour axis (zero outside)."""
    h = np.asarray(h, np.float64)
    lead = h.shape[:-1]
    h = h.reshape(lead + _BINS)
    for ax in range(len(lead), len(lead) + 3):
        at = (slice(None),) * ax
        out = 0.5 * h
        out[at + (slice(1, None),)] += 0.25 * h[at + (slice(None, -1),)]
        out[at + (slice(None, -1),)] += 0.25 * h[at + (slice(1, None),)]
        h = out
    return h.reshape(lead + (-1,))


def _reduce(img: np.ndarray, side: int) -> np.ndarray:
    """``img`` with its long side brought to ``side`` (if longer): halved while it stays
    twice as long, then scaled by the remaining factor (under 2), all by INTER_LINEAR. At
    exactly half that is the 2 × 2 box average; INTER_AREA, for the same, costs several
    times more (at 640 × 480: 0.3 ms against 0.1)."""
    h, w = img.shape[:2]
    while max(h, w) >= 2 * side:
        h, w = max(1, h // 2), max(1, w // 2)
        img = cv2.resize(img, (w, h), interpolation=cv2.INTER_LINEAR)
    s = side / max(h, w)
    if s < 1.0:
        img = cv2.resize(img, (max(1, round(w * s)), max(1, round(h * s))), interpolation=cv2.INTER_LINEAR)
    return img


def working_size(shape, side: int) -> tuple[int, int]:
    """(h, w) of the object stage's copy of a picture of ``shape`` (:func:`_reduce`)."""
    h, w = shape[:2]
    while max(h, w) >= 2 * side:
        h, w = max(1, h // 2), max(1, w // 2)
    s = side / max(h, w)
    return (max(1, round(h * s)), max(1, round(w * s))) if s < 1.0 else (h, w)


def _bin_tables() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each L, a and b level (0–255), its share of the flat bin index."""
    nl, na, nb = _BINS
    v = np.arange(256, dtype=np.intp)
    lo = 128 - na * _AB_WIDTH // 2
    return (((v * nl) >> 8) * (na * nb), np.clip((v - lo) // _AB_WIDTH, 0, na - 1) * nb,
            np.clip((v - lo) // _AB_WIDTH, 0, nb - 1))


_BIN_L, _BIN_A, _BIN_B = _bin_tables()


def _colour_index(lab: np.ndarray) -> np.ndarray:
    """Each pixel's colour bin (flat), from an (h, w, 3) uint8 CIELAB picture: L in 8
    equal bins, a and b in bins of ``_AB_WIDTH`` levels around the neutral 128 (by table)."""
    lab = lab.reshape(-1, 3)
    return _BIN_L.take(lab[:, 0]) + _BIN_A.take(lab[:, 1]) + _BIN_B.take(lab[:, 2])


def colour_saliency(small: np.ndarray, saliency: np.ndarray, *, backdrop_share: float = 0.05,
                    lab: np.ndarray | None = None):
    """Rules 1 and 2: each pixel's colour saliency, and whether its colour is the backdrop's.

    Parameters
    ----------
    small : ndarray of shape (h, w, 3), uint8
        BGR picture.
    saliency : ndarray of shape (h, w), float
        In [0, 1].
    backdrop_share : float, optional
        A colour holding this share of both the left and the right side is backdrop.
    lab : ndarray of shape (h, w, 3), uint8, optional
        ``small`` in CIELAB (``cv2.COLOR_BGR2LAB``), if the caller has it already.

    Returns
    -------
    cs : ndarray of shape (h, w), float32
        Colour saliency, blurred, divided by its peak: in [0, 1].
    backdrop : ndarray of shape (h, w), float32
        1 where the colour is wholly the backdrop's, 0 where not at all.

    Examples
    --------
    >>> small = np.zeros((40, 60, 3), np.uint8); small[:20] = (230, 180, 120); small[20:] = (40, 90, 50)
    >>> small[10:30, 20:40] = (40, 40, 220)  # a red square over sky and ground
    >>> sal = np.zeros((40, 60), np.float32); sal[10:30, 20] = sal[10:30, 39] = 1.0  # lit at its sides
    >>> cs, backdrop = colour_saliency(small, sal)
    >>> bool(cs[20, 30] > 0.9 and cs[5, 5] < 0.1 and backdrop[5, 5] == 1 and backdrop[20, 30] == 0)
    True
    """
    h, w = saliency.shape
    q = _colour_index(cv2.cvtColor(small, cv2.COLOR_BGR2LAB) if lab is None else lab)
    n = int(np.prod(_BINS))
    k = max(1, int(round(_EDGE_STRIP * w)))
    qq = q.reshape(h, w)
    num, den, left, right = _smooth_bins(np.stack([
        np.bincount(q, saliency.ravel().astype(np.float64), n), np.bincount(q, minlength=n),
        np.bincount(qq[:, :k].ravel(), minlength=n), np.bincount(qq[:, -k:].ravel(), minlength=n)]))
    mean = num / np.maximum(den, 1e-9)
    back = np.clip(np.minimum(left, right) / (h * k * backdrop_share), 0.0, 1.0)
    cs = (mean * (1.0 - back))[q].reshape(h, w).astype(np.float32)
    cs = cv2.GaussianBlur(cs, (0, 0), _CS_BLUR)
    cs /= max(1e-6, float(cs.max()))
    return cs, back[q].reshape(h, w).astype(np.float32)


def _disk(r: float) -> np.ndarray:
    r = max(1, int(round(r)))
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))


def _filled(part: np.ndarray) -> np.ndarray:
    """A uint8 mask with its holes filled (its outer contours' inside)."""
    contours, _ = cv2.findContours(part, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    out = np.zeros_like(part)
    cv2.drawContours(out, contours, -1, 1, -1)
    return out


def _is_ground(box, area: float, h: int, w: int) -> bool:
    """Rule 3's ground: a band from the left side to the right one along the top or the
    bottom, or the whole frame. ``box`` is (x0, y0, x1, y1) in pixels, exclusive."""
    x0, y0, x1, y1 = box
    if x0 == 0 and x1 == w:
        return True
    return x1 - x0 >= 0.95 * w and y1 - y0 >= 0.95 * h and area >= 0.6 * h * w


def _box(m: np.ndarray):
    """(x0, y0, x1, y1) of a non-empty bool or uint8 mask, exclusive."""
    x, y, bw, bh = cv2.boundingRect(m.view(np.uint8) if m.dtype == bool else m)
    if bw == 0:
        raise ValueError("an empty mask has no box")
    return x, y, x + bw, y + bh


def _overlap(a: np.ndarray, box_a, b: np.ndarray, box_b) -> int:
    """Pixels two full-frame masks share, counted over their boxes' intersection only."""
    x0, y0 = max(box_a[0], box_b[0]), max(box_a[1], box_b[1])
    x1, y1 = min(box_a[2], box_b[2]), min(box_a[3], box_b[3])
    if x1 <= x0 or y1 <= y0:
        return 0
    return int(np.count_nonzero(a[y0:y1, x0:x1] & b[y0:y1, x0:x1]))


def _grow(core: np.ndarray, allowed: np.ndarray, kernel, cap: float, connectivity: int):
    """``core`` joined with the regions of ``allowed`` that touch it, as far as its reach
    (its box widened by ``_REACH`` of its size on every side), opened and filled; None if
    those regions are ground (however far they reach: what runs on into the backdrop is
    the backdrop), the result is more than ``cap`` times the core, or it fills under
    ``_FILL_KEPT`` times the share of its box that the core fills of its own."""
    h, w = core.shape
    # the labels alone (per-component statistics would cost more than the labelling):
    # the union of the components it touches gives their box and area at once
    n_cc, cc = cv2.connectedComponents(np.bitwise_or(allowed, core).view(np.uint8), connectivity=connectivity)
    hit = np.zeros(n_cc, np.uint8)
    hit[cc[core]] = 1
    hit[0] = 0
    region = hit.take(cc)
    if _is_ground(_box(region), float(cv2.countNonZero(region)), h, w):
        return None
    x0, y0, x1, y1 = _box(core)
    rx, ry = int(np.ceil(_REACH * (x1 - x0))), int(np.ceil(_REACH * (y1 - y0)))
    X0, Y0, X1, Y1 = max(0, x0 - rx), max(0, y0 - ry), min(w, x1 + rx), min(h, y1 + ry)
    c = core[Y0:Y1, X0:X1]
    g = _filled(np.ascontiguousarray(region[Y0:Y1, X0:X1]))
    g = cv2.morphologyEx(g, cv2.MORPH_OPEN, kernel).view(bool) | c
    area = float(np.count_nonzero(g))
    if area > cap * np.count_nonzero(c):
        return None
    gx0, gy0, gx1, gy1 = _box(g)
    if _is_ground((gx0 + X0, gy0 + Y0, gx1 + X0, gy1 + Y0), area, h, w):
        return None
    # a part that leaves the object's box much emptier than the core's is a strip running
    # past it (along the horizon, the edge of a sky), not a part of the subject: a
    # person's head and legs fill about as much of the grown box as the shirt did of its own
    n_core = np.count_nonzero(c)
    cx0, cy0, cx1, cy1 = _box(c)
    if area * (cx1 - cx0) * (cy1 - cy0) < _FILL_KEPT * n_core * (gx1 - gx0) * (gy1 - gy0):
        return None
    out = np.zeros((h, w), bool)
    out[Y0:Y1, X0:X1] = g
    return out


def reduced_frame(frame: np.ndarray, config=None) -> np.ndarray:
    """The copy of ``frame`` that :func:`find_objects` works on (its long side brought to
    ``config.object_side``); a caller may make it early, while the frame is still in the
    processor's cache, and hand it over as ``small``."""
    from .detect import DetectConfig

    return _reduce(frame, (config or DetectConfig()).object_side)


def find_objects(frame: np.ndarray, saliency: np.ndarray, *, config=None,
                 small: np.ndarray | None = None) -> list[tuple[np.ndarray, float]]:
    """Salient objects as masks, whole subjects, by rules 1–8 of the module docstring.

    Parameters
    ----------
    frame : ndarray of shape (H, W, 3), uint8
        BGR picture.
    saliency : ndarray of shape (H', W'), float
        In [0, 1]; resized to the working size.
    config : DetectConfig, optional
    small : ndarray, optional
        :func:`reduced_frame` of ``frame``, if the caller has made it already.

    Returns
    -------
    objects : list of (mask, saliency)
        Boolean masks at the working size (:func:`working_size`: the frame's long side
        brought to ``config.object_side``) and σ in [0, 1], most salient (σ·A) first.

    Examples
    --------
    >>> frame = np.full((120, 160, 3), (230, 190, 150), np.uint8); frame[70:] = (50, 100, 60)
    >>> cv2.ellipse(frame, (80, 60), (30, 22), 0, 0, 360, (40, 40, 220), -1)  # doctest: +ELLIPSIS
    array(...)
    >>> sal = np.zeros((120, 160), np.float32)
    >>> cv2.ellipse(sal, (80, 60), (30, 22), 0, 0, 360, 1.0, 3)  # lit along its outline  # doctest: +ELLIPSIS
    array(...)
    >>> objs = find_objects(frame, sal)
    >>> len(objs), objs[0][0].shape
    (1, (96, 128))
    """
    from .detect import DetectConfig

    cfg = config or DetectConfig()
    if small is None:
        small = _reduce(frame, cfg.object_side)
    elif small.shape[:2] != working_size(frame.shape, cfg.object_side):
        want = working_size(frame.shape, cfg.object_side)
        raise ValueError(f"small is {small.shape[:2]}, not the working size {want}")
    h, w = small.shape[:2]
    sal = np.asarray(saliency, np.float32)
    if sal.shape != frame.shape[:2]:
        sal = cv2.resize(sal, (frame.shape[1], frame.shape[0]), interpolation=cv2.INTER_LINEAR)
    sal = _reduce(sal, cfg.object_side).copy()
    peak = float(sal.max())
    if not peak > 1e-6 or float(sal.min()) > 0.98 * peak:
        return []
    sal /= peak
    lab = cv2.cvtColor(small, cv2.COLOR_BGR2LAB)
    cs, back = colour_saliency(small, sal, backdrop_share=cfg.backdrop_share, lab=lab)

    kernel = _disk(cfg.opening * min(h, w))
    grad = _sharpness_map(small)
    cands = _candidates(cs, grad, cfg, kernel)
    if cands:  # rule 7
        sky_like = _sky_like(lab, grad)
        sky = sky_mask(lab, grad, sky_like=sky_like)
        if sky is not None:
            cands = [c for c in cands if not _is_sky(c, sky, sky_like[0], lab)]
    if not cands:
        return []
    return _no_fragments(_whole(_select(cands, cfg.keep_ratio), cs, back, kernel))


def _is_sky(cand: "_Candidate", sky: np.ndarray, smooth_cool: np.ndarray, lab: np.ndarray) -> bool:
    """Rule 7 for one candidate of :func:`_candidates`: ``_SKY_SHARE`` of it lies in the
    sky, and it is not a figure on the sky (a white balloon cut by the top of the frame):
    what surrounds it is not mostly smooth and cool (the sky, however dark it gets) of
    another colour."""
    h, w = sky.shape
    m, box, area = cand.mask, cand.box, cand.area
    if _overlap(m, box, sky, (0, 0, w, h)) < _SKY_SHARE * area:
        return False
    X0, Y0, X1, Y1 = _around(box, area, w, h)
    ring = ~m[Y0:Y1, X0:X1]
    around = ring & smooth_cool[Y0:Y1, X0:X1]
    n_around = int(np.count_nonzero(around))
    if n_around < 0.5 * np.count_nonzero(ring):
        return True
    part = lab[Y0:Y1, X0:X1].astype(np.float32)
    gap = part[m[Y0:Y1, X0:X1]].mean(0) - part[around].mean(0)
    return float(np.sqrt(gap @ gap)) < _SKY_FIGURE


def _sky_like(lab: np.ndarray, grad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rule 7's pixels that are smooth and neither warm nor green, and those that are
    light: two bool masks."""
    L, a, b = lab[..., 0], lab[..., 1], lab[..., 2]
    smooth = cv2.blur(grad, (5, 5)) < _SKY_SMOOTH * float(grad.mean())
    cool = (b <= 128 + _SKY_WARM) & (a >= 128 - _SKY_RED) & (a <= 128 + _SKY_RED)
    # the lightness at the percentile, from the histogram (np.percentile's linear
    # interpolation between the two values about it, as uint8 values come)
    k = _SKY_LIGHT / 100 * (L.size - 1)
    cum = np.cumsum(np.bincount(L.ravel(), minlength=256))
    lo, hi = int(np.searchsorted(cum, int(k), "right")), int(np.searchsorted(cum, int(k) + 1, "right"))
    return smooth & cool, L >= lo + (k - int(k)) * (hi - lo)


def sky_mask(lab: np.ndarray, grad: np.ndarray, *, sky_like=None) -> np.ndarray | None:
    """Rule 7's sky: a bool mask, or None where there is none.

    Parameters
    ----------
    lab : ndarray of shape (h, w, 3), uint8
        The picture in CIELAB (``cv2.COLOR_BGR2LAB``).
    grad : ndarray of shape (h, w), float
        Its gradient magnitude (:func:`_sharpness_map`).
    sky_like : tuple of ndarray, optional
        :func:`_sky_like` of them, if the caller has it already.

    Examples
    --------
    >>> lab = np.full((40, 60, 3), 128, np.uint8); lab[:20, :, 0] = 230  # light neutral above
    >>> lab[20:, :, 0] = 60; lab[:20, :10] = (60, 150, 160)  # dark ground; a warm wall at the left
    >>> grad = np.zeros((40, 60), np.float32); grad[20, :] = grad[:20, 10] = 1.0; grad[30:] = 0.5
    >>> sky = sky_mask(lab, grad)
    >>> bool(sky[5, 30]), bool(sky[5, 5]), bool(sky[35, 30])
    (True, False, False)
    """
    h, w = grad.shape
    smooth_cool, light = _sky_like(lab, grad) if sky_like is None else sky_like
    n, cc = cv2.connectedComponents((smooth_cool & light).view(np.uint8), connectivity=4)
    on_top = np.bincount(cc[0], minlength=n) >= _SKY_TOP * w
    on_top[0] = False
    if not on_top.any():
        return None
    return on_top[cc]


class _Candidate(NamedTuple):
    """A candidate region of rules 3 and 4 (:func:`_scored`)."""

    score: float  # rule 4's figure score
    mask: np.ndarray  # (h, w) bool, holes filled
    inside: float  # its mean colour saliency
    around: float  # its surroundings'
    sharp: float  # its outline's sharpness (the root of the gradient along it)
    box: tuple  # (x0, y0, x1, y1), exclusive ends
    area: float  # pixels


def _around(box, area: float, w: int, h: int) -> tuple[int, int, int, int]:
    """A region's surroundings (rule 4): its box widened by ``_RING`` of the root of its
    area on every side (at least 2 px), within the frame."""
    r = max(2, int(round(_RING * math.sqrt(area))))
    return max(0, box[0] - r), max(0, box[1] - r), min(w, box[2] + r), min(h, box[3] + r)


def _scored(cc: np.ndarray, c: int, stats_row, cs: np.ndarray, ii: np.ndarray, total: float,
            grad: np.ndarray) -> _Candidate | None:
    """Rule 4 for component ``c`` of ``cc`` (its holes filled), or None when it is ground
    or does not stand out."""
    h, w = cs.shape
    x, y, bw, bh, area0 = stats_row.tolist()
    if x == 0 and x + bw == w:
        return None  # a band from side to side: ground, whatever its area (_is_ground)
    X0, Y0, X1, Y1 = _around((x, y, x + bw, y + bh), area0, w, h)
    contours, _ = cv2.findContours(np.equal(cc[Y0:Y1, X0:X1], c).view(np.uint8), cv2.RETR_EXTERNAL,
                                   cv2.CHAIN_APPROX_NONE)
    part = np.zeros((Y1 - Y0, X1 - X0), np.uint8)
    cv2.drawContours(part, contours, -1, 1, -1)
    m = part.view(bool)
    area = float(np.count_nonzero(m))
    if _is_ground((x, y, x + bw, y + bh), area, h, w):
        return None
    inside_sum = float(cs[Y0:Y1, X0:X1][m].sum())
    inside = inside_sum / area
    # around: the rest of its box widened by r on every side (from the integral
    # image); where the frame leaves too little of that, the rest of the frame
    ring_n = (X1 - X0) * (Y1 - Y0) - area
    if ring_n >= 0.5 * area:
        around = (float(ii[Y1, X1] - ii[Y0, X1] - ii[Y1, X0] + ii[Y0, X0]) - inside_sum) / ring_n
    else:
        around = (total - inside_sum) / max(1.0, h * w - area)
    if not inside > around:
        return None  # does not stand out: its score is not positive, whatever its outline
    # sharpness: the gradient on the outline (not on the frame's sides)
    pts = (contours[0].reshape(-1, 2) if len(contours) == 1
           else np.concatenate([k.reshape(-1, 2) for k in contours])) + (X0, Y0)
    if not (X0 > 0 and Y0 > 0 and X1 < w and Y1 < h):  # else every outline point is inside
        pts = pts[(pts[:, 0] > 0) & (pts[:, 1] > 0) & (pts[:, 0] < w - 1) & (pts[:, 1] < h - 1)]
    g = grad[pts[:, 1], pts[:, 0]]
    sharp = float(np.sqrt(np.partition(g, (3 * len(g)) // 4)[(3 * len(g)) // 4])) if len(g) else 1.0
    score = (inside - around) * (area / (h * w)) ** 0.25 * sharp
    if not score > 0:
        return None
    full = np.zeros((h, w), bool)
    full[Y0:Y1, X0:X1] = m
    return _Candidate(score, full, inside, around, sharp, (x, y, x + bw, y + bh), area)


def _sharpness_map(small: np.ndarray) -> np.ndarray:
    """The grey gradient's magnitude over its 99th percentile, at most 1 (rule 4)."""
    gray = cv2.cvtColor(small, cv2.COLOR_BGR2GRAY).astype(np.float32)
    gx, gy = cv2.Sobel(gray, cv2.CV_32F, 1, 0, ksize=3), cv2.Sobel(gray, cv2.CV_32F, 0, 1, ksize=3)
    # not cv2.magnitude: its last bits depend on where the arrays lie in memory, so the
    # same frame could give objects whose σ differs in the 8th digit from call to call
    grad = np.sqrt(gx * gx + gy * gy)
    top = grad.ravel()
    top = float(np.partition(top, int(0.99 * (len(top) - 1)))[int(0.99 * (len(top) - 1))])
    return np.minimum(grad / max(1e-6, top), 1.0)


def _candidates(cs: np.ndarray, grad: np.ndarray, cfg, kernel) -> list[_Candidate]:
    """Rules 3 and 4: the regions of ``cs`` over each level, not ground, scored by
    :func:`_scored`; best first."""
    h, w = cs.shape
    ii = cv2.integral(cs, sdepth=cv2.CV_64F)
    total = float(ii[-1, -1])

    u8 = (cs * 255).astype(np.uint8)
    t0, _ = cv2.threshold(u8, 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    # half Otsu's threshold catches a second subject that the map lights less than the first
    levels = [t0 / 2] + [t0 + k * (255 - t0) / (cfg.levels + 1) for k in range(cfg.levels)]
    min_area = cfg.min_object_area * h * w
    cands = []
    seen = []  # (box, area) of regions scored: one about the same as one of them is not again
    for t in levels:
        # u8 > t (for uint8, OpenCV compares with the threshold's floor: the same)
        fig = cv2.morphologyEx(cv2.threshold(u8, t, 1, cv2.THRESH_BINARY)[1], cv2.MORPH_OPEN, kernel)
        n_cc, cc, stats, _ = cv2.connectedComponentsWithStats(fig, connectivity=8)
        for c in np.flatnonzero(stats[:, cv2.CC_STAT_AREA] >= min_area).tolist():
            if c == 0:
                continue
            x, y, bw, bh, area0 = stats[c].tolist()
            if any(abs(a - area0) <= _SAME * area0 and abs(bx - x) + abs(by - y) + abs(bx1 - x - bw) + abs(by1 - y - bh)
                   <= _SAME * (bw + bh) for (bx, by, bx1, by1), a in seen):
                continue
            seen.append(((x, y, x + bw, y + bh), area0))
            cand = _scored(cc, c, stats[c], cs, ii, total, grad)
            if cand is not None:
                cands.append(cand)
    cands.sort(key=lambda c: -c.score)
    return cands


def _select(cands: list[_Candidate], keep_ratio: float) -> list[_Candidate]:
    """Rule 4's choice among overlapping candidates (``cands`` best first), and the weak
    ones dropped."""
    best = cands[0].score
    taken: list[_Candidate] = []
    for cand in cands:
        if cand.score < keep_ratio * best:
            break
        hit = [i for i, t in enumerate(taken)
               if _overlap(cand.mask, cand.box, t.mask, t.box) > _OVERLAP * min(cand.area, t.area)]
        if not hit:
            taken.append(cand)
        elif len(hit) == 1 and cand.area > taken[hit[0]].area and cand.score >= _WHOLE_BIAS * taken[hit[0]].score:
            taken[hit[0]] = cand  # the whole subject, not its most salient part
    return taken


def _whole(taken: list[_Candidate], cs: np.ndarray, back: np.ndarray, kernel) -> list[tuple[np.ndarray, float]]:
    """Rule 5: each chosen candidate grown into the whole subject, its outline set
    half-way; ``(mask, σ)`` each."""
    k3 = np.ones((3, 3), np.uint8)
    figure = cv2.medianBlur(((1.0 - back) * 255).astype(np.uint8), 3) >= 128
    out = []
    for cand in taken:
        m, inside, around = cand.mask, cand.inside, cand.around
        g = _grow(m, cs >= around + _HYSTERESIS * (inside - around), kernel, _GROWTH_CAP, 8)
        if g is not None:
            m = g
        g = _grow(m, figure & (cs >= around + _NON_BACKDROP_LEVEL * (inside - around)), kernel, _NON_BACKDROP_GAIN, 4)
        if g is not None:
            m = g
        # the outline lies where the colour saliency is half-way from the surroundings' to
        # the object's: pixels on the mask's edge below that are mostly background
        edge = m & ~cv2.erode(m.view(np.uint8), k3).view(bool)
        m = m & ~(edge & (cs < around + 0.5 * (inside - around)))
        out.append((m, float(np.clip(inside - around, 0.0, 1.0) * cand.sharp)))
    return out


def _no_fragments(out: list[tuple[np.ndarray, float]]) -> list[tuple[np.ndarray, float]]:
    """Rule 6: an object lying within a larger one's outline (its convex hull) is part
    of it; and rule 8: each σ times the object's solidity (its share of its convex hull)
    to the power ``_COMPACTNESS``. The rest most salient (σ·A) first."""
    if not out:
        return out
    boxes = [_box(m) for m, _ in out]
    areas = [int(np.count_nonzero(m)) for m, _ in out]
    hulls = [hull_mask(m) for m, _ in out]

    def within(i: int, j: int) -> bool:
        bi, bj = boxes[i], boxes[j]
        if areas[j] <= areas[i] or bi[0] >= bj[2] or bj[0] >= bi[2] or bi[1] >= bj[3] or bj[1] >= bi[3]:
            return False
        return _overlap(out[i][0], bi, hulls[j], bj) >= _WITHIN * areas[i]

    keep = [i for i in range(len(out)) if not any(j != i and within(i, j) for j in range(len(out)))]
    # the hull holds the whole mask (it is drawn through the outline's pixels, filled)
    sigma = [out[i][1] * (areas[i] / max(1, int(np.count_nonzero(hulls[i])))) ** _COMPACTNESS for i in keep]
    order = sorted(range(len(keep)), key=lambda k: -sigma[k] * areas[keep[k]])
    return [(out[keep[k]][0], sigma[k]) for k in order]


def hull_mask(m: np.ndarray) -> np.ndarray:
    """The filled convex hull of a mask's pixels (bool or 0/1 uint8), a bool mask
    holding every pixel of ``m``: the hull of its outer outlines' points (a pixel off the
    outer outline is not extreme), from far fewer points."""
    outlines, _ = cv2.findContours(m.view(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    hull = np.zeros(m.shape, np.uint8)
    if outlines:
        cv2.fillConvexPoly(hull, cv2.convexHull(np.concatenate(outlines)), 1)
    return hull.view(bool)
