"""Feature lines (paper §4.2): FastLineDetector segments, fragments dropped, collinear
pieces merged, each scored by the saliency along it and the contrast across it."""

from __future__ import annotations

import math

import cv2
import numpy as np

from .elements import FeatureLine

__all__ = ["detect_lines", "edge_strength", "line_detector", "merge_collinear", "scene_lines"]


def merge_collinear(segs: np.ndarray, *, angle_tol_deg: float, dist_tol: float, gap_tol: float) -> np.ndarray:
    """Merge segments (N, 4) that lie on one line and overlap or nearly touch.

    Longest first, each segment joins the first merged line it is parallel to (within
    ``angle_tol_deg``), near (both ends within ``dist_tol``) and close along
    (within ``gap_tol``), extending it; otherwise it starts a line of its own.
    """
    if len(segs) == 0:
        return segs.reshape(0, 4)
    lengths = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1])
    order = np.argsort(-lengths)
    cos_tol = math.cos(math.radians(angle_tol_deg))
    lines = np.zeros((len(segs), 4))  # x0, y0, x1, y1 of the merged lines
    n = 0
    for i in order:
        s = segs[i]
        if n:
            m = lines[:n]
            d = m[:, 2:] - m[:, :2]
            L = np.hypot(d[:, 0], d[:, 1])
            d = d / L[:, None]
            e = s[2:] - s[:2]
            cosang = np.abs(d @ e) / lengths[i]
            r0, r1 = s[:2] - m[:, :2], s[2:] - m[:, :2]
            off = np.maximum(np.abs(r0[:, 0] * -d[:, 1] + r0[:, 1] * d[:, 0]),
                             np.abs(r1[:, 0] * -d[:, 1] + r1[:, 1] * d[:, 0]))
            t0, t1 = (r0 * d).sum(1), (r1 * d).sum(1)
            lo, hi = np.minimum(t0, t1), np.maximum(t0, t1)
            ok = (cosang >= cos_tol) & (off <= dist_tol) & (lo <= L + gap_tol) & (hi >= -gap_tol)
            hit = np.flatnonzero(ok)
            if len(hit):
                k = hit[0]
                a, b = min(0.0, lo[k]), max(L[k], hi[k])
                p, dk = lines[k, :2].copy(), d[k]
                lines[k] = [p[0] + a * dk[0], p[1] + a * dk[1], p[0] + b * dk[0], p[1] + b * dk[1]]
                continue
        lines[n] = s
        n += 1
    return lines[:n].copy()


def edge_strength(gray: np.ndarray, seg: np.ndarray, offset: float = 3.0, samples: int = 64) -> float:
    """Mean absolute contrast between the two sides of a segment, in [0, 1]."""
    x0, y0, x1, y1 = seg
    t = np.linspace(0.05, 0.95, samples)
    px = x0 + t * (x1 - x0)
    py = y0 + t * (y1 - y0)
    L = math.hypot(x1 - x0, y1 - y0)
    nx, ny = -(y1 - y0) / L, (x1 - x0) / L
    h, w = gray.shape
    a = cv2.remap(gray, (px + offset * nx).astype(np.float32)[None], (py + offset * ny).astype(np.float32)[None],
                  cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    b = cv2.remap(gray, (px - offset * nx).astype(np.float32)[None], (py - offset * ny).astype(np.float32)[None],
                  cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return float(np.abs(a.astype(np.float32) - b.astype(np.float32)).mean() / 255.0)


def _sample_along(img: np.ndarray, seg: np.ndarray, samples: int = 64) -> float:
    x0, y0, x1, y1 = seg
    t = np.linspace(0.0, 1.0, samples)
    px = (x0 + t * (x1 - x0)).astype(np.float32)[None]
    py = (y0 + t * (y1 - y0)).astype(np.float32)[None]
    return float(cv2.remap(img, px, py, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).mean())


def detect_lines(gray: np.ndarray, saliency: np.ndarray | None = None, *, min_length: float = 0.15,
                 max_lines: int = 3, detector=None) -> list[tuple[np.ndarray, float]]:
    """Feature lines: detected segments, fragments dropped, collinear pieces merged.

    Parameters
    ----------
    gray : ndarray of shape (H, W), uint8
    saliency : ndarray of shape (H, W), float, optional
        In [0, 1]; when given, a line's saliency mixes the mean saliency along it with
        its edge strength.
    min_length : float
        Fraction of the long side under which a merged line is dropped.

    Returns
    -------
    lines : list of (segment, saliency)
        ``segment`` is ``[x0, y0, x1, y1]`` in ``gray``'s pixels; most salient first.

    Examples
    --------
    >>> g = np.zeros((120, 160), np.uint8); g[70:] = 200
    >>> (seg, s), = detect_lines(g)
    >>> abs(seg[1] - 70) < 2 and abs(seg[3] - 70) < 2 and s > 0.5
    True
    """
    H, W = gray.shape
    if detector is None:
        detector = cv2.ximgproc.createFastLineDetector(length_threshold=max(8, int(0.03 * max(H, W))))
    raw = detector.detect(gray)
    if raw is None or len(raw) == 0:
        return []
    segs = raw.reshape(-1, 4).astype(np.float64)
    lengths = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1])
    keep_short = lengths >= 0.03 * max(H, W)
    segs, lengths = segs[keep_short], lengths[keep_short]
    segs = segs[np.argsort(-lengths)[:80]]  # texture makes many fragments: merge the longest
    # the two edges of a thin bar lie a few pixels apart: one feature line
    merged = merge_collinear(segs, angle_tol_deg=2.5, dist_tol=max(2.0, 0.02 * max(H, W)),
                              gap_tol=0.06 * max(H, W))
    lengths = np.hypot(merged[:, 2] - merged[:, 0], merged[:, 3] - merged[:, 1])
    keep = merged[lengths >= min_length * max(H, W)]
    out = []
    sal = None if saliency is None else cv2.resize(saliency.astype(np.float32), (W, H), interpolation=cv2.INTER_AREA)
    for seg in keep:
        edge = min(1.0, edge_strength(gray, seg) / 0.2)
        along = 0.0 if sal is None else _sample_along(sal, seg)
        s = 1.0 - (1.0 - along) * (1.0 - edge)
        out.append((seg, float(np.clip(s, 0.0, 1.0))))
    out.sort(key=lambda t: -t[1] * math.hypot(t[0][2] - t[0][0], t[0][3] - t[0][1]))
    return out[:max_lines]


def line_detector(side: int, canny: tuple[float, float] = (100.0, 200.0)):
    """OpenCV's FastLineDetector for a picture whose long side is ``side``.

    Canny thresholds well above FLD's 50/50 default: texture gives hundreds of fragments
    there (4 ms at 640 px), while real feature lines survive.
    """
    lo, hi = canny
    return cv2.ximgproc.createFastLineDetector(max(8, int(0.03 * side)), 1.414, lo, hi, 3, False)


def scene_lines(gray: np.ndarray, saliency: np.ndarray, masks, *, to_input, to_frame: float, size_wh,
                min_length: float, max_lines: int, detector=None) -> list[FeatureLine]:
    """The scene's feature lines in input pixels, leaving out the objects' own edges.

    Parameters
    ----------
    gray : ndarray (h, w), uint8
        The picture lines are detected on; ``to_frame`` takes its pixels to the input's.
    masks : sequence of ndarray (mh, mw), bool
        The objects' masks; ``to_input`` (2,) takes mask pixels to input pixels. A line
        lying mostly on an object (inside or along its outline, two cells out) is that
        object's own edge, not a line of the scene.
    """
    W0, H0 = size_wh
    mh, mw = masks[0].shape if len(masks) else (1, 1)
    union = np.zeros((mh, mw), np.uint8)
    for m in masks:
        union |= m.astype(np.uint8)
    union = cv2.dilate(union, np.ones((5, 5), np.uint8)).astype(bool)
    t = np.linspace(0.0, 1.0, 32)[:, None]
    lines: list[FeatureLine] = []
    for seg, sl in detect_lines(gray, saliency, min_length=min_length, max_lines=max_lines + 2, detector=detector):
        p = np.clip(seg * to_frame, 0, [W0, H0, W0, H0])
        pts = (p[:2] + t * (p[2:] - p[:2])) / to_input
        inside = union[np.clip(pts[:, 1].astype(int), 0, mh - 1), np.clip(pts[:, 0].astype(int), 0, mw - 1)]
        if inside.mean() > 0.5 or len(lines) >= max_lines:
            continue
        try:
            lines.append(FeatureLine.from_points(p[:2], p[2:], sl))
        except ValueError:
            continue
    return lines
