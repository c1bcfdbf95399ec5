"""An independent restatement of E_cr (DESIGN.md, paper eqs. 1–5) for the tests.

Written from the text, not from engine/crop.py: nearest power points and lines are found
by comparing distances, the size peak by the nearest fraction, and point-to-line
distances by the cross product. Pixels throughout, vectorised over windows.
"""

from __future__ import annotations

import math

import numpy as np

PEAKS = (0.1, 0.56, 0.82)
WEIGHTS = (0.1, 0.1, 0.03, 0.01)


def reference_energy(el, X, Y, Wd, R: float) -> np.ndarray:
    """E_cr of windows (X, Y, Wd) with height R·Wd; arrays of one shape."""
    X, Y, Wd = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (X, Y, Wd)))
    Hd = R * Wd
    w_ob, w_li, w_vb, w_sz = WEIGHTS
    total = np.zeros(X.shape)
    objs = el.objects
    if objs:
        sig = np.array([o.saliency * o.area for o in objs])
        e_ob = np.zeros(X.shape)
        e_sz = np.zeros(X.shape)
        for o, s in zip(objs, sig):
            cx, cy = o.centroid
            dx = np.minimum(np.abs(cx - (X + Wd / 3)), np.abs(cx - (X + 2 * Wd / 3)))
            dy = np.minimum(np.abs(cy - (Y + Hd / 3)), np.abs(cy - (Y + 2 * Hd / 3)))
            e_ob += s * (dx**2 + dy**2)
            f = o.area / (Wd * Hd)
            nearest = np.argmin(np.abs(f[..., None] - np.array(PEAKS)), axis=-1)
            F = np.array(PEAKS)[nearest]
            e_sz += s * (Wd - np.sqrt(o.area / (R * F))) ** 2
        if sig.sum() > 0:
            total += w_ob * e_ob / sig.sum() + w_sz * e_sz / sig.sum()
        areas = np.array([o.area for o in objs])
        cents = np.array([o.centroid for o in objs])
        mx, my = (areas[:, None] * cents).sum(0) / areas.sum()
        total += w_vb * ((mx - (X + Wd / 2)) ** 2 + (my - (Y + Hd / 2)) ** 2)
    if el.lines:
        sig = np.array([ln.saliency * ln.length for ln in el.lines])
        e_li = np.zeros(X.shape)
        for ln, s in zip(el.lines, sig):
            (x0, y0), (x1, y1) = ln.p0, ln.p1
            px, py = (x0 + x1) / 2, (y0 + y1) / 2
            angle = math.degrees(math.atan2(abs(y1 - y0), abs(x1 - x0)))
            if angle < 15:
                d = np.minimum(np.abs(py - (Y + Hd / 3)), np.abs(py - (Y + 2 * Hd / 3)))
            elif angle > 75:
                d = np.minimum(np.abs(px - (X + Wd / 3)), np.abs(px - (X + 2 * Wd / 3)))
            else:
                if (x1 - x0) * (y1 - y0) > 0:  # top-left to bottom-right
                    ax, ay, bx, by = X, Y, X + Wd, Y + Hd
                else:
                    ax, ay, bx, by = X, Y + Hd, X + Wd, Y
                d = np.abs((bx - ax) * (ay - py) - (ax - px) * (by - ay)) / np.hypot(bx - ax, by - ay)
            e_li += s * d**2
        total += w_li * e_li / sig.sum()
    return total


def feasible_ranges(el, R: float, min_scale: float):
    """w-range and, per w, x- and y-ranges of the windows that obey eq. 7 and min_scale."""
    W, H = el.width, el.height
    w_max = min(W, H / R)
    if el.objects:
        b = np.array([o.bbox for o in el.objects])
        bx0, by0, bx1, by1 = b[:, 0].min(), b[:, 1].min(), b[:, 2].max(), b[:, 3].max()
    else:
        bx0, by0, bx1, by1 = np.inf, np.inf, -np.inf, -np.inf
    w_lo = max(min_scale * w_max, bx1 - bx0 if el.objects else 0.0, (by1 - by0) / R if el.objects else 0.0)

    def xr(w):
        return np.maximum(0.0, bx1 - w), np.minimum(bx0, W - w)

    def yr(w):
        return np.maximum(0.0, by1 - R * w), np.minimum(by0, H - R * w)

    return w_lo, w_max, xr, yr
