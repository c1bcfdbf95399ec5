"""What the warp is given, in the pixels of I_S: the elements, the regions it must not
deform, and the straight edges it must keep straight (issue 10, item 2).

- :func:`elements_in_window`: the input frame's elements seen in I_S (the crop window
  resampled). Masks and face boxes come along.
- :func:`protected_elements`: each object's protected region, the region the warp moves
  as a similarity: its mask (or polygon) dilated by a margin, and for a face the
  estimated head and shoulders as well. A person is more than a face.
- :func:`straight_edges`: strong straight edges of I_S (FastLineDetector segments above a
  length and a contrast) that are not feature lines. The warp keeps them straight
  (eq. 12) without pulling them anywhere: planks, horizons and door frames stay straight.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from .config import HEAD_SHOULDERS, HeadShouldersConfig
from .elements import Elements, FeatureLine, SalientObject
from .mesh import clip_segment, clip_segments
from .types import CropWindow

__all__ = ["elements_in_window", "head_and_shoulders", "head_box", "protected_elements", "straight_edges"]


def _to_window(p, window: CropWindow, kx: float, ky: float) -> np.ndarray:
    p = np.asarray(p, dtype=np.float64)
    return np.stack([(p[..., 0] - window.x) * kx, (p[..., 1] - window.y) * ky], -1)


def _mask_in_window(o: SalientObject, window: CropWindow, size_wh, kx, ky) -> SalientObject | None:
    """A mask object resampled into I_S (nearest pixel centres), None if nothing is left."""
    W, H = size_wh
    ox, oy = o.mask_origin
    mh, mw = o.mask.shape
    x0, y0 = _to_window((ox, oy), window, kx, ky)
    x1, y1 = _to_window((ox + mw, oy + mh), window, kx, ky)
    c0, r0 = max(0, int(math.floor(x0))), max(0, int(math.floor(y0)))
    c1, r1 = min(W, int(math.ceil(x1))), min(H, int(math.ceil(y1)))
    if c1 <= c0 or r1 <= r0:
        return None
    # the source pixel under each I_S pixel centre
    cs = np.clip(((np.arange(c0, c1) + 0.5) / kx + window.x - ox).astype(int), 0, mw - 1)
    rs = np.clip(((np.arange(r0, r1) + 0.5) / ky + window.y - oy).astype(int), 0, mh - 1)
    sub = o.mask[np.ix_(rs, cs)]
    if not sub.any():
        return None
    return SalientObject.from_mask(sub, o.saliency, origin_xy=(c0, r0), extra=dict(o.extra))


def elements_in_window(elements: Elements, window: CropWindow, size_wh: tuple[int, int]) -> Elements:
    """The elements of the input frame, in the pixels of I_S (the window resampled).

    Objects are clipped to the window (masks are resampled, polygons and boxes clipped);
    a face box in ``extra['face_box']`` is mapped too. Lines are clipped, and dropped if
    nothing (or under 2 px) of them is left.
    """
    W, H = size_wh
    kx, ky = W / window.w, H / window.h
    objects = []
    for o in elements.objects:
        extra = dict(o.extra)
        if "face_box" in extra:
            fb = _to_window(np.reshape(extra["face_box"], (2, 2)), window, kx, ky)
            extra["face_box"] = [float(v) for v in fb.ravel()]
        if o.mask is not None:
            got = _mask_in_window(o, window, (W, H), kx, ky)
            if got is not None:
                objects.append(SalientObject.from_mask(got.mask, o.saliency, origin_xy=got.mask_origin, extra=extra))
            continue
        if o.polygon is not None:
            poly = np.clip(_to_window(o.polygon, window, kx, ky), 0, [W, H])
        else:
            x0, y0, x1, y1 = o.bbox
            poly = np.clip(_to_window(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]), window, kx, ky), 0, [W, H])
        try:  # clipped to the window, a simple polygon may touch itself along the border
            objects.append(SalientObject.from_polygon(poly, o.saliency, extra=extra, check_simple=False))
        except ValueError:
            continue
    lines = []
    for ln in elements.lines:
        c = clip_segment(_to_window(ln.p0, window, kx, ky), _to_window(ln.p1, window, kx, ky), W, H)
        if c is None or np.hypot(*(c[1] - c[0])) < 2.0:
            continue
        lines.append(FeatureLine.from_points(c[0], c[1], ln.saliency, extra=dict(ln.extra)))
    return Elements(W, H, objects=tuple(objects), lines=tuple(lines))


def head_box(face_box, shape: HeadShouldersConfig = HEAD_SHOULDERS) -> tuple[float, float, float, float]:
    """The head of a frontal face ``(x0, y0, x1, y1)``: the face box widened by
    ``shape.head_side`` face widths on each side, from ``shape.head_top`` face heights
    above it (hair) to ``shape.chin`` below (the chin). Not clipped.

    Examples
    --------
    >>> head_box((100, 60, 140, 110))
    (90.0, 20.0, 150.0, 117.5)
    """
    x0, y0, x1, y1 = (float(v) for v in face_box)
    w, h = x1 - x0, y1 - y0
    return (x0 - shape.head_side * w, y0 - shape.head_top * h, x1 + shape.head_side * w, y1 + shape.chin * h)


def head_and_shoulders(face_box, size_wh: tuple[int, int], shape: HeadShouldersConfig = HEAD_SHOULDERS) -> np.ndarray:
    """The estimated head-and-shoulders region of a frontal face ``(x0, y0, x1, y1)``, as
    a polygon clipped to the frame.

    The head is :func:`head_box`. The shoulders begin ``shape.neck`` face heights below
    the chin, slope down by ``shape.shoulder_drop``, span ``2 * shape.shoulder_side``
    face widths (three by default) and reach ``shape.body_depth`` face heights under the
    chin (1.5), about where a portrait's chest begins (see :class:`HeadShouldersConfig`).
    """
    x0, y0, x1, y1 = (float(v) for v in face_box)
    w, h = x1 - x0, y1 - y0
    cx = (x0 + x1) / 2
    hx0, top, hx1, chin = head_box(face_box, shape)
    neck = chin + shape.neck * h
    low = chin + shape.body_depth * h
    side, drop = shape.shoulder_side * w, neck + shape.shoulder_drop * h
    poly = np.array([[hx0, top], [hx1, top], [hx1, neck], [cx + side, drop],
                     [cx + side, low], [cx - side, low], [cx - side, drop], [hx0, neck]])
    W, H = size_wh
    return np.clip(poly, 0, [W, H])


def protected_elements(elements: Elements, margin: float, *, faces: bool = True) -> Elements:
    """The elements with every object replaced by its protected region (same order).

    The region is the object's mask (or polygon, or box) dilated by ``margin`` pixels,
    joined, for an object marked ``face`` with a ``face_box``, with
    :func:`head_and_shoulders`. Saliency and ``extra`` are kept, so that a triangle of
    the region counts as the object's. Lines are kept as they are.
    """
    W, H = int(round(elements.width)), int(round(elements.height))
    r = max(0, int(round(margin)))
    # a square margin: separable, so cheap at any size (an ellipse costs ~10x)
    kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * r + 1, 2 * r + 1)) if r else None
    out = []
    for o in elements.objects:
        x0, y0, x1, y1 = o.bbox
        extra_box = o.extra.get("face_box") if faces and o.extra.get("face") else None
        hs = head_and_shoulders(extra_box, (W, H)) if extra_box is not None else None
        lo = np.floor(np.array([x0, y0]) - r - 1).astype(int)
        hi = np.ceil(np.array([x1, y1]) + r + 1).astype(int)
        if hs is not None:
            lo, hi = np.minimum(lo, np.floor(hs.min(0)).astype(int)), np.maximum(hi, np.ceil(hs.max(0)).astype(int))
        lo, hi = np.maximum(lo, 0), np.minimum(hi, [W, H])
        if (hi <= lo).any():
            out.append(o)
            continue
        m = np.zeros((hi[1] - lo[1], hi[0] - lo[0]), np.uint8)
        if o.mask is not None:
            ox, oy = o.mask_origin
            mh, mw = o.mask.shape
            ys, xs = slice(max(oy, lo[1]), min(oy + mh, hi[1])), slice(max(ox, lo[0]), min(ox + mw, hi[0]))
            m[ys.start - lo[1]:ys.stop - lo[1], xs.start - lo[0]:xs.stop - lo[0]] = \
                o.mask[ys.start - oy:ys.stop - oy, xs.start - ox:xs.stop - ox]
        else:
            poly = o.polygon if o.polygon is not None else np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
            cv2.fillPoly(m, [np.round((poly - lo) * 16).astype(np.int32)], 1, cv2.LINE_8, shift=4)
        if kernel is not None:
            m = cv2.dilate(m, kernel)
        if hs is not None:
            cv2.fillPoly(m, [np.round((hs - lo) * 16).astype(np.int32)], 1, cv2.LINE_8, shift=4)
        if not m.any():
            out.append(o)
            continue
        out.append(SalientObject.from_mask(m.astype(bool), o.saliency, origin_xy=(int(lo[0]), int(lo[1])),
                                           extra=dict(o.extra)))
    return Elements(elements.width, elements.height, objects=tuple(out), lines=elements.lines)


def _contrast(gray: np.ndarray, p0: np.ndarray, p1: np.ndarray, offset: float = 2.5, samples: int = 24) -> np.ndarray:
    """Mean absolute grey difference across each segment ``p0[s]–p1[s]`` (S, 2), sampled
    ``offset`` px to each side; (S,) float32."""
    d = p1 - p0
    n = np.stack([-d[:, 1], d[:, 0]], 1) / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)[:, None]
    t = np.linspace(0.1, 0.9, samples)[None, :, None]
    pts = p0[:, None] + t * d[:, None]
    h, w = gray.shape
    a = pts + (offset * n)[:, None]
    b = pts - (offset * n)[:, None]
    ai = np.clip(np.round(a).astype(int), 0, [w - 1, h - 1])
    bi = np.clip(np.round(b).astype(int), 0, [w - 1, h - 1])
    ga = gray[ai[..., 1], ai[..., 0]].astype(np.float32)  # only the samples, not the picture
    return np.abs(ga - gray[bi[..., 1], bi[..., 0]].astype(np.float32)).mean(1)


_FLD = {}


def _fld(min_length: int):
    if min_length not in _FLD:
        _FLD[min_length] = cv2.ximgproc.createFastLineDetector(min_length, 1.414, 50.0, 50.0, 3, True)
    return _FLD[min_length]


def straight_edges(gray: np.ndarray, lines=(), *, min_length: float = 0.1, min_contrast: float = 24.0,
                   max_count: int = 12, spacing: float = 12.0) -> list[FeatureLine]:
    """Strong straight edges of I_S, longest first, that the warp keeps straight.

    Parameters
    ----------
    gray : ndarray (H, W) uint8
        I_S in grey.
    lines : sequence of FeatureLine
        The feature lines, already kept straight: an edge running along one is dropped.
    min_length : float
        Shortest edge, as a fraction of I_S's longer side.
    min_contrast : float
        Least mean grey difference across the edge (2.5 px to each side).
    max_count : int
        At most this many edges (each adds mesh constraints).
    spacing : float
        An edge within this many pixels of a longer kept one, and nearly parallel
        (within 10°), is dropped: one edge of a plank is enough, and near-parallel
        constraints close together only make thin triangles.
    """
    g = np.asarray(gray)
    if g.ndim != 2 or g.size == 0 or max_count <= 0:
        return []
    H, W = g.shape
    L = max(8, int(round(min_length * max(W, H))))
    if min(W, H) < max(16, L):  # nothing that long fits (and FLD fails on tiny pictures)
        return []
    # long edges only: found on the picture at most 320 px wide (4x faster at 640 px)
    k = min(1.0, 320.0 / max(W, H))
    small = g if k == 1.0 else cv2.resize(g, (max(1, round(W * k)), max(1, round(H * k))), interpolation=cv2.INTER_AREA)
    segs = _fld(max(8, int(round(L * k)))).detect(np.ascontiguousarray(small, dtype=np.uint8))
    if segs is None:
        return []
    segs = segs.reshape(-1, 4).astype(np.float64) / k
    segs = segs[np.argsort(-np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]))]
    a, b, ok = clip_segments(segs[:, :2], segs[:, 2:], W, H)
    ok &= ~(np.hypot(b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]) < L)
    a, b = a[ok], b[ok]
    strong = _contrast(g, a, b) >= min_contrast
    kept = [(np.asarray(ln.p0, float), np.asarray(ln.p1, float)) for ln in lines]
    n_given = len(kept)
    for p0, p1 in zip(a[strong], b[strong]):
        if len(kept) - n_given >= max_count:
            break
        if not (kept and _near_any(p0, p1, kept, spacing)):
            kept.append((p0, p1))
    return [FeatureLine.from_points(a, b, 1.0, extra={"straight_edge": True}) for a, b in kept[n_given:]]


def _near_any(p0, p1, kept: list, spacing: float) -> bool:
    """Whether segment p0p1 runs along any of the segments ``kept``: :func:`_near` on
    all of them at once."""
    a = np.array([k[0] for k in kept], np.float64)
    e = np.array([k[1] for k in kept], np.float64) - a
    d = p1 - p0
    le = np.hypot(e[:, 0], e[:, 1])
    cos = np.abs(e @ d) / np.maximum(np.hypot(*d) * le, 1e-12)
    n = np.stack([-e[:, 1], e[:, 0]], 1) / np.maximum(le, 1e-12)[:, None]
    off = np.maximum(np.abs(((p0 - a) * n).sum(1)), np.abs(((p1 - a) * n).sum(1)))
    u = e / np.maximum(le, 1e-12)[:, None]
    s0, s1 = ((p0 - a) * u).sum(1), ((p1 - a) * u).sum(1)
    s0, s1 = np.minimum(s0, s1), np.maximum(s0, s1)
    near = (cos >= math.cos(math.radians(10.0))) & (off <= spacing) & (s1 > -spacing) & (s0 < le + spacing)
    return bool(near.any())

