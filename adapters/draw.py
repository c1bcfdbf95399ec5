"""Pictures a person looks at: the crop overlay with its thirds grid and alternatives.

Every adapter draws through :func:`draw_crop_overlay`, so the demo, the image command
and (later) the viewfinder show the same thing.
"""

from __future__ import annotations

import cv2
import numpy as np

from engine import CropResult, CropWindow, Elements, LineKind

from ._common import bgr8_frame

__all__ = ["draw_crop_overlay", "draw_hint_overlay", "draw_mesh", "blank_canvas"]

# BGR
_CROP = (60, 220, 60)
_ALTS = ((0, 165, 255), (255, 170, 40), (200, 80, 220))
_OBJECT = (40, 40, 240)
_LEFT_OUT = (170, 170, 170)  # an object the crop leaves wholly out
_LINE = {LineKind.HORIZONTAL: (255, 255, 0), LineKind.VERTICAL: (255, 0, 255), LineKind.DIAGONAL: (0, 255, 255)}


def blank_canvas(width: int, height: int) -> np.ndarray:
    """A neutral grey frame with a faint grid, for elements that come without a picture."""
    img = np.full((height, width, 3), 72, np.uint8)
    step = max(16, min(width, height) // 12)
    img[::step, :] = 88
    img[:, ::step] = 88
    return img


def _dashed_rect(img, p0, p1, color, thickness, dash=12):
    (x0, y0), (x1, y1) = p0, p1
    for a, b in (((x0, y0), (x1, y0)), ((x1, y0), (x1, y1)), ((x1, y1), (x0, y1)), ((x0, y1), (x0, y0))):
        a, b = np.array(a, float), np.array(b, float)
        n = max(1, int(np.hypot(*(b - a)) // dash))
        for i in range(0, n, 2):
            s = a + (b - a) * i / n
            e = a + (b - a) * min(i + 1, n) / n
            cv2.line(img, tuple(int(round(v)) for v in s), tuple(int(round(v)) for v in e), color, thickness,
                     cv2.LINE_AA)


def _label(img, text, org, color, scale):
    x, y = org
    cv2.putText(img, text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), max(2, int(4 * scale)), cv2.LINE_AA)
    cv2.putText(img, text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, scale, color, max(1, int(1.5 * scale)), cv2.LINE_AA)


def _thirds(img, win: CropWindow, color, thickness):
    x, y, w, h = win.x, win.y, win.w, win.h
    for f in (1 / 3, 2 / 3):
        cv2.line(img, (int(x + f * w), int(y)), (int(x + f * w), int(y + h)), color, thickness, cv2.LINE_AA)
        cv2.line(img, (int(x), int(y + f * h)), (int(x + w), int(y + f * h)), color, thickness, cv2.LINE_AA)
    for fx in (1 / 3, 2 / 3):
        for fy in (1 / 3, 2 / 3):
            cv2.circle(img, (int(x + fx * w), int(y + fy * h)), max(3, thickness + 2), color, -1, cv2.LINE_AA)


def draw_crop_overlay(frame: np.ndarray, result: CropResult, elements: Elements | None = None, *,
                      alternatives: int = 2, dim_outside: bool = True) -> np.ndarray:
    """Draw a crop result over a frame.

    Parameters
    ----------
    frame : ndarray of shape (H, W, 3), uint8
        BGR picture the elements refer to.
    result : CropResult
        The crop; its window gets a solid rectangle, the thirds grid, the power points
        and the diagonals; the first ``alternatives`` framings get dashed rectangles.
    elements : Elements, optional
        Objects (outline, centroid, saliency) and lines (coloured by kind) to show.
    dim_outside : bool
        Darken what the crop throws away.

    Returns
    -------
    picture : ndarray of shape (H, W, 3), uint8
    """
    img = frame.copy()
    H, W = img.shape[:2]
    t = max(1, round(min(W, H) / 300))
    scale = max(0.4, min(W, H) / 900)
    win = result.window
    x0, y0, x1, y1 = (int(round(v)) for v in win.xyxy)
    if dim_outside:
        mask = np.ones((H, W), bool)
        mask[max(0, y0):max(0, y1), max(0, x0):max(0, x1)] = False
        img[mask] = (img[mask] * 0.45).astype(np.uint8)

    if elements is not None:
        left_out = set(getattr(result, "left_out", None) or ())
        for i, o in enumerate(elements.objects):
            if i in left_out:  # the crop leaves it wholly out: its box, dashed grey
                bx0, by0, bx1, by1 = (int(round(v)) for v in o.bbox)
                _dashed_rect(img, (bx0, by0), (bx1, by1), _LEFT_OUT, t)
                ly = by0 - 4 * t if by0 > 24 * scale else by1 + int(18 * scale) + 2 * t
                _label(img, f"left out {o.saliency:.2f}", (bx0 + 2 * t, ly), _LEFT_OUT, scale * 0.8)
                continue
            if o.polygon is not None:
                pts = np.round(o.polygon).astype(np.int32)
                cv2.polylines(img, [pts], True, _OBJECT, t, cv2.LINE_AA)
            elif o.mask is not None:
                m = np.zeros((H, W), np.uint8)
                ox, oy = o.mask_origin
                mh, mw = o.mask.shape
                m[oy:oy + mh, ox:ox + mw] = o.mask
                contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
                cv2.drawContours(img, contours, -1, _OBJECT, t, cv2.LINE_AA)
            else:
                bx0, by0, bx1, by1 = (int(round(v)) for v in o.bbox)
                cv2.rectangle(img, (bx0, by0), (bx1, by1), _OBJECT, t, cv2.LINE_AA)
            cx, cy = (int(round(v)) for v in o.centroid)
            cv2.drawMarker(img, (cx, cy), _OBJECT, cv2.MARKER_CROSS, 6 * t + 6, t, cv2.LINE_AA)
            _label(img, f"{o.saliency:.2f}", (cx + 4 * t, cy - 4 * t), _OBJECT, scale * 0.8)
        for ln in elements.lines:
            p0 = tuple(int(round(v)) for v in ln.p0)
            p1 = tuple(int(round(v)) for v in ln.p1)
            cv2.line(img, p0, p1, _LINE[ln.kind], t + 1, cv2.LINE_AA)

    for n, alt in enumerate(result.alternatives[:alternatives]):
        color = _ALTS[n % len(_ALTS)]
        a0, b0, a1, b1 = (int(round(v)) for v in alt.window.xyxy)
        _dashed_rect(img, (a0, b0), (a1 - 1, b1 - 1), color, t)
        _label(img, f"#{n + 2}  E={alt.energy:.0f}", (a0 + 4 * t, b1 - 6 * t), color, scale)

    _thirds(img, win, (230, 230, 230), max(1, t - 1))
    cv2.line(img, (x0, y0), (x1, y1), (150, 150, 150), 1, cv2.LINE_AA)
    cv2.line(img, (x0, y1), (x1, y0), (150, 150, 150), 1, cv2.LINE_AA)
    cv2.rectangle(img, (x0, y0), (x1 - 1, y1 - 1), _CROP, t + 1, cv2.LINE_AA)
    _label(img, f"#1  E={result.energy:.0f}", (x0 + 4 * t, y0 + int(22 * scale) + 4 * t), _CROP, scale)
    return img


def draw_mesh(image: np.ndarray, vertices: np.ndarray, triangles: np.ndarray, *, object_of: np.ndarray | None = None,
              line_edges=None, thirds: bool = True) -> np.ndarray:
    """A triangle mesh over a picture: object triangles tinted blue, line edges orange
    (the paper's Fig. 4), with the thirds grid of the frame."""
    img = image.copy()
    V = np.round(vertices * 16).astype(np.int32)
    if object_of is not None and (object_of >= 0).any():
        tint = img.copy()
        polys = [V[t] for t, o in zip(triangles, object_of) if o >= 0]
        cv2.fillPoly(tint, polys, (255, 140, 30), cv2.LINE_AA, shift=4)
        img = cv2.addWeighted(img, 0.55, tint, 0.45, 0)
    cv2.polylines(img, [V[t] for t in triangles], True, (235, 235, 235), 1, cv2.LINE_AA, shift=4)
    for edges in line_edges or []:
        for a, b in np.asarray(edges, dtype=np.int64).reshape(-1, 2):
            cv2.line(img, tuple(V[a]), tuple(V[b]), (0, 165, 255), 2, cv2.LINE_AA, shift=4)
    if thirds:
        H, W = img.shape[:2]
        _thirds(img, CropWindow(0, 0, W - 1, H - 1), (60, 220, 60), 1)
    return img


# The viewfinder's palette (BGR). Guidance is yellow, "good" and "level" are green, a
# tilted horizon is orange; everything drawn over the picture gets a dark shadow so it
# reads on sky and on shadow alike.
_GUIDE = (0, 215, 255)
_GOOD = (90, 215, 40)
_TILTED = (30, 90, 255)
_WHITE = (255, 255, 255)
_DIM = (200, 200, 200)
_DARK = (0, 0, 0)
_LEVEL_OK_DEG = 1.0  # the level turns green under this tilt, as the hint's tilt_min_deg
_ZOOM_CUE = 1.05  # no zoom ticks nearer 1 than this factor: they would flicker at rest
_PAN_CUE = 0.01  # ... nor a pan arrow under this fraction of the frame's width
_GRID_ALPHA = 0.45  # the frame's thirds
_TARGET_GRID_ALPHA = 0.25  # the target's thirds, fainter
_SHADE = 0.7  # what is left of the picture outside the target in "adjust"
_FONT = cv2.FONT_HERSHEY_SIMPLEX


def _finite(v) -> float | None:
    try:
        v = float(v)
    except (TypeError, ValueError):
        return None
    return v if np.isfinite(v) else None


def _pt(x: float, y: float) -> tuple[int, int]:
    # cv2 wants plain ints; far-off points are clamped so they stay representable
    big = 1 << 24
    return int(round(min(max(x, -big), big))), int(round(min(max(y, -big), big)))


def _line(img, p, q, color, th, *, dashed=False, dash=10, shadow=True):
    """A line with a dark shadow under it; dashed in ``dash``-pixel pieces."""
    p, q = np.asarray(p, float), np.asarray(q, float)
    if dashed:
        n = max(1, int(np.hypot(*(q - p)) // dash))
        pieces = [(p + (q - p) * i / n, p + (q - p) * min(i + 1, n) / n) for i in range(0, n, 2)]
    else:
        pieces = [(p, q)]
    for col, extra in (((_DARK, 2),) if shadow else ()) + ((color, 0),):
        for a, b in pieces:
            cv2.line(img, _pt(*a), _pt(*b), col, th + extra, cv2.LINE_AA)


def _thick(scale: float) -> int:
    return max(1, int(round(1.6 * scale)))


def _text_layout(text, scale):
    """Pieces of ``text`` with their x offsets, and its size ``(w, h), baseline``. A
    degree sign becomes a small ring (``None`` piece): OpenCV 4's Hershey fonts have
    none and would print "??"."""
    th = _thick(scale)
    (_, h0), base = cv2.getTextSize("0", _FONT, scale, th)
    r = max(1, int(round(0.14 * h0)))
    h = max([h0] + [cv2.getTextSize(p, _FONT, scale, th)[0][1] for p in text.split("°") if p])
    pieces, x = [], 0
    for i, part in enumerate(text.split("°")):
        if i:
            pieces.append((None, x + r))
            x += 2 * r + th + 1
        if part:
            pieces.append((part, x))
            x += cv2.getTextSize(part, _FONT, scale, th)[0][0]
    return pieces, r, (x, h), base


def _text(img, text, org, color, scale, *, box=False, box_alpha=0.55):
    """Text with a dark halo, on a dark translucent box when ``box``; ``org`` is the
    baseline's left end, as in cv2.putText. Returns the text's ``(w, h)``.

    The halo is the text's own mask, dilated: drawing the text again thicker, the usual
    trick, makes OpenCV 5's fonts bold and wider instead of outlining them."""
    H, W = img.shape[:2]
    th = _thick(scale)
    pieces, r, (tw, tht), base = _text_layout(text, scale)
    halo = max(1, int(round(1.5 * scale)))
    pad = halo + 2 + (max(1, int(round(6 * scale))) if box else 0)
    x, y = org
    rx0, ry0 = max(0, x - pad), max(0, y - tht - pad)
    rx1, ry1 = min(W, x + tw + pad), min(H, y + base + pad)
    if rx1 <= rx0 or ry1 <= ry0 or not pieces:
        return tw, tht
    roi = img[ry0:ry1, rx0:rx1]
    mask = np.zeros(roi.shape[:2], np.uint8)
    for part, dx in pieces:
        if part is None:
            cv2.circle(mask, (x - rx0 + dx, y - ry0 - tht + r), r, 255, th, cv2.LINE_AA)
        else:
            cv2.putText(mask, part, (x - rx0 + dx, y - ry0), _FONT, scale, 255, th, cv2.LINE_AA)
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * halo + 1, 2 * halo + 1))
    dark = cv2.dilate(mask, k).astype(np.float32) / 255.0 * 0.85
    if box:
        dark = np.maximum(dark, box_alpha)
    ink = mask.astype(np.float32)[..., None] / 255.0
    out = roi.astype(np.float32) * (1.0 - dark[..., None])
    out = out * (1.0 - ink) + np.array(color, np.float32) * ink
    roi[:] = np.clip(out + 0.5, 0, 255).astype(np.uint8)
    return tw, tht


def _blend_lines(img, segments, color, th, alpha):
    """Translucent lines, each drawn on a copy of its own strip of the picture and mixed
    back in (a copy of the whole frame per layer is what made 4000 x 3000 slow)."""
    H, W = img.shape[:2]
    for p, q in segments:
        (px, py), (qx, qy) = _pt(*p), _pt(*q)
        m = th + 1
        x0, x1 = max(0, min(px, qx) - m), min(W, max(px, qx) + m + 1)
        y0, y1 = max(0, min(py, qy) - m), min(H, max(py, qy) + m + 1)
        if x1 <= x0 or y1 <= y0:
            continue
        roi = img[y0:y1, x0:x1]
        layer = roi.copy()
        cv2.line(layer, (px - x0, py - y0), (qx - x0, qy - y0), color, th, cv2.LINE_AA)
        cv2.addWeighted(layer, alpha, roi, 1.0 - alpha, 0.0, dst=roi)


def _thirds_segments(x0, y0, x1, y1):
    w, h = x1 - x0, y1 - y0
    segs = []
    for f in (1 / 3, 2 / 3):
        segs.append(((x0 + f * w, y0), (x0 + f * w, y1)))
        segs.append(((x0, y0 + f * h), (x1, y0 + f * h)))
    return segs


def _target_box(target, W, H):
    """The target window as (x0, y0, x1, y1) in frame pixels, or None when it is missing
    or not a finite, non-empty window."""
    if target is None:
        return None
    vals = [_finite(getattr(target, k, None)) for k in ("x", "y", "w", "h")]
    if any(v is None for v in vals) or vals[2] <= 0 or vals[3] <= 0:
        return None
    x, y, w, h = vals
    return x, y, x + w, y + h


def _head_size(t):
    return 5 * t + 5  # the arrowheads on the frame's edge


def _draw_target(img, box, color, t):
    """The target's visible part; a side beyond the frame is drawn dashed along the
    frame's edge with small arrowheads pointing out. Returns the visible box drawn,
    ``(x0, y0, x1, y1)`` inclusive, or None when the target is wholly outside."""
    H, W = img.shape[:2]
    x0, y0, x1, y1 = box
    out = {"left": x0 < 0, "top": y0 < 0, "right": x1 > W, "bottom": y1 > H}
    inset = t  # a clipped side lies on the frame's edge, drawn fully inside it
    vx0 = inset if out["left"] else x0
    vy0 = inset if out["top"] else y0
    vx1 = W - 1 - inset if out["right"] else x1 - 1
    vy1 = H - 1 - inset if out["bottom"] else y1 - 1
    # a target wholly beyond one edge still gets its arrow on that edge
    vx0, vx1 = min(max(vx0, 0), W - 1), min(max(vx1, 0), W - 1)
    vy0, vy1 = min(max(vy0, 0), H - 1), min(max(vy1, 0), H - 1)
    dash = 6 * t + 4
    visible = x1 > 0 and x0 < W and y1 > 0 and y0 < H
    if visible:
        sides = {"top": ((vx0, vy0), (vx1, vy0)), "bottom": ((vx0, vy1), (vx1, vy1)),
                 "left": ((vx0, vy0), (vx0, vy1)), "right": ((vx1, vy0), (vx1, vy1))}
        for name, (p, q) in sides.items():
            _line(img, p, q, color, t, dashed=out[name], dash=dash)
    a = _head_size(t)
    heads = []
    my, mx = (vy0 + vy1) / 2, (vx0 + vx1) / 2
    if out["left"]:
        heads.append([(0, my), (a, my - a), (a, my + a)])
    if out["right"]:
        heads.append([(W - 1, my), (W - 1 - a, my - a), (W - 1 - a, my + a)])
    if out["top"]:
        heads.append([(mx, 0), (mx - a, a), (mx + a, a)])
    if out["bottom"]:
        heads.append([(mx, H - 1), (mx - a, H - 1 - a), (mx + a, H - 1 - a)])
    for tri in heads:
        pts = np.array([_pt(*p) for p in tri], np.int32)
        cv2.polylines(img, [pts], True, _DARK, 2, cv2.LINE_AA)
        cv2.fillPoly(img, [pts], color, cv2.LINE_AA)
    return (vx0, vy0, vx1, vy1) if visible else None


def _draw_zoom_cue(img, vis, zoom, t):
    """Diagonal ticks at the visible target's corners: pointing in to zoom in, out to
    zoom out."""
    vx0, vy0, vx1, vy1 = vis
    s = min(img.shape[:2])
    side = min(vx1 - vx0, vy1 - vy0)
    # off the very corner, which on a whole-frame target is the score's
    gap = max(2.0, 0.08 * side)
    size = max(3.0, min(0.035 * s, 0.15 * side))
    inward = zoom > 1
    cx, cy = (vx0 + vx1) / 2, (vy0 + vy1) / 2
    for px, py in ((vx0, vy0), (vx1, vy0), (vx0, vy1), (vx1, vy1)):
        ux, uy = np.sign(cx - px), np.sign(cy - py)  # unit steps toward the inside
        near = (px + ux * gap, py + uy * gap)
        far = (px + ux * (gap + size), py + uy * (gap + size))
        p, q = (near, far) if inward else (far, near)
        cv2.arrowedLine(img, _pt(*p), _pt(*q), _DARK, t + 2, cv2.LINE_AA, tipLength=0.45)
        cv2.arrowedLine(img, _pt(*p), _pt(*q), _GUIDE, t, cv2.LINE_AA, tipLength=0.45)


def _draw_level(img, tilt_deg, t, scale, *, hole=0.0):
    """A bar through the centre at the horizon's angle between two fixed level ticks;
    green when level within 1 degree, orange otherwise, with the angle beside it. The
    bar leaves a ``hole``-pixel radius free at the centre (for the pan arrow's ring)."""
    H, W = img.shape[:2]
    cx, cy = W / 2.0, H / 2.0
    half = 0.11 * W
    gap, stub = 0.015 * W + t, 0.05 * W
    color = _GOOD if abs(tilt_deg) < _LEVEL_OK_DEG else _TILTED
    for sgn in (-1, 1):
        _line(img, (cx + sgn * (half + gap), cy), (cx + sgn * (half + gap + stub), cy), _WHITE, t)
    a = np.radians(tilt_deg)  # image coordinates, y down: positive lowers the right end
    ux, uy = np.cos(a), np.sin(a)
    if hole > 0:
        for sgn in (-1, 1):
            _line(img, (cx + sgn * hole * ux, cy + sgn * hole * uy), (cx + sgn * half * ux, cy + sgn * half * uy),
                  color, t + 1)
    else:
        _line(img, (cx - half * ux, cy - half * uy), (cx + half * ux, cy + half * uy), color, t + 1)
    _, _, (_, tht), _ = _text_layout("0", scale * 0.8)
    _text(img, f"{abs(tilt_deg):.1f}°", _pt(cx + half + 2 * gap + stub, cy + tht / 2), color, scale * 0.8)


def _pan_px(pan, W, H):
    """The pan in pixels, or None when it is not finite or too small to show."""
    try:
        dx, dy = (_finite(v) for v in pan)
    except (TypeError, ValueError):
        return None
    if dx is None or dy is None or np.hypot(dx * W, dy * H) <= _PAN_CUE * W:
        return None
    return dx * W, dy * H


def _ring_radius(t):
    return 3 * t + 2  # the ring round the centre the pan arrow leaves from


def _draw_pan_arrow(img, pan_px, t):
    H, W = img.shape[:2]
    dx, dy = pan_px
    n = np.hypot(dx, dy)
    cx, cy = W / 2.0, H / 2.0
    r = _ring_radius(t)
    ux, uy = dx / n, dy / n
    p, q = _pt(cx + ux * r, cy + uy * r), _pt(cx + dx, cy + dy)
    tl = min(0.6, (5 * t + 6) / max(1.0, n - r))
    for col, th in ((_DARK, t + 4), (_GUIDE, t + 2)):
        cv2.circle(img, _pt(cx, cy), r, col, th - t, cv2.LINE_AA)
        if n > r:
            cv2.arrowedLine(img, p, q, col, th, cv2.LINE_AA, tipLength=tl)


def _draw_good(img, t, scale):
    """A green border round the frame and a "looks good" badge at the top."""
    H, W = img.shape[:2]
    b = max(1, 2 * t)
    img[:b] = _GOOD
    img[H - b:] = _GOOD
    img[:, :b] = _GOOD
    img[:, W - b:] = _GOOD
    label = "looks good"
    th = _thick(scale)
    _, _, (tw, tht), base = _text_layout(label, scale)
    pad = max(2, int(round(7 * scale)))
    mark = tht + pad  # room for the tick mark
    bw, bh = tw + mark + 2 * pad, tht + base + 2 * pad
    x0, y0 = int((W - bw) / 2), b + max(2, int(round(8 * scale)))
    cv2.rectangle(img, (x0, y0), (x0 + bw, y0 + bh), _GOOD, -1)
    # a tick mark, then the words, dark on the green
    mx, my = x0 + pad, y0 + pad
    pts = np.array([_pt(mx, my + 0.55 * tht), _pt(mx + 0.35 * tht, my + 0.95 * tht), _pt(mx + tht, my)], np.int32)
    cv2.polylines(img, [pts], False, _DARK, th + 1, cv2.LINE_AA)
    cv2.putText(img, label, (x0 + pad + mark, y0 + pad + tht), _FONT, scale, _DARK, th, cv2.LINE_AA)


def _draw_elements(img, elements):
    for o in elements.objects:
        bx0, by0, bx1, by1 = (_finite(v) or 0.0 for v in o.bbox)
        cv2.rectangle(img, _pt(bx0, by0), _pt(bx1, by1), _OBJECT, 1, cv2.LINE_AA)
    for ln in elements.lines:
        cv2.line(img, _pt(*ln.p0), _pt(*ln.p1), _LINE.get(ln.kind, _WHITE), 1, cv2.LINE_AA)


def draw_hint_overlay(frame: np.ndarray, result, *, elements: bool = True) -> np.ndarray:
    """The viewfinder overlay of one streamed frame.

    Always: the frame's thirds grid (thin, light) and, when the horizon is known, a
    level indicator (a bar through the centre at the horizon's angle between two fixed
    level ticks, green under 1 degree of tilt, orange above, with the angle).
    By ``hint.state``:

    - ``"adjust"``: the target window (yellow, its own faint thirds grid, the outside
      lightly shaded; a side beyond the frame is dashed along the frame's edge with an
      arrowhead pointing out), an arrow from the centre toward where to point the
      camera, zoom ticks at the target's corners (in: zoom in, out: zoom out), the
      hint's text at the bottom and the score in the top right corner.
    - ``"good"``: a green border, a "looks good" badge, the text and the score; no
      target (there is nothing to move to).
    - ``"no subject"``: only the grid, the level and a dim "no subject" label.

    Parameters
    ----------
    frame : ndarray of shape (H, W, 3), uint8
        BGR picture; not modified.
    result : engine.stream.FrameResult
        Anything with ``hint`` (``pan``, ``zoom``, ``tilt_deg``, ``text`` and, when
        present, ``state``, ``score``, ``target``), ``crop`` and ``elements``. A hint
        without a ``target`` attribute (before the coach) gets ``result.crop`` as its
        target; a target of None draws none.
    elements : bool
        Draw the detected objects' boxes and the lines.

    Returns
    -------
    picture : ndarray of shape (H, W, 3), uint8

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> hint = SimpleNamespace(pan=(0.1, 0.0), zoom=1.3, tilt_deg=2.0, text="move right", state="adjust",
    ...                        score=61.0, target=CropWindow(200, 90, 360, 270))
    >>> res = SimpleNamespace(crop=hint.target, hint=hint, elements=Elements(640, 480))
    >>> frame = np.full((480, 640, 3), 128, np.uint8)
    >>> out = draw_hint_overlay(frame, res)
    >>> out.shape, out.dtype, bool((frame == 128).all())
    ((480, 640, 3), dtype('uint8'), True)
    """
    img = bgr8_frame(frame, channels=(3,), convert=False).copy()
    H, W = img.shape[:2]
    s = min(W, H)
    t = max(1, round(s / 300))
    scale = max(0.35, s / 800)
    hint = result.hint
    state = getattr(hint, "state", "adjust")
    quiet = state == "no subject"
    good = state == "good"
    target = getattr(hint, "target", getattr(result, "crop", None))
    # "good" has nothing to move to: the border says so, a target would only clutter
    box = None if quiet or good else _target_box(target, W, H)

    if box is not None:
        _shade_outside(img, box)
    if elements and getattr(result, "elements", None) is not None:
        _draw_elements(img, result.elements)

    _blend_lines(img, _thirds_segments(0, 0, W - 1, H - 1), _WHITE, max(1, t // 2), _GRID_ALPHA)
    vis_box = None
    if box is not None:
        _blend_lines(img, _thirds_segments(*box), _WHITE, 1, _TARGET_GRID_ALPHA)
        vis_box = _draw_target(img, box, _GUIDE, t)

    pan = None if quiet or good else _pan_px(getattr(hint, "pan", (0.0, 0.0)), W, H)
    tilt = _finite(getattr(hint, "tilt_deg", None))
    if tilt is not None:
        _draw_level(img, tilt, t, scale, hole=0.0 if pan is None else _ring_radius(t) + 2 * t)

    if not quiet and not good:
        zoom = _finite(getattr(hint, "zoom", 1.0))
        if vis_box is not None and zoom is not None and zoom > 0 and max(zoom, 1 / zoom) >= _ZOOM_CUE:
            _draw_zoom_cue(img, vis_box, zoom, t)
    if pan is not None:
        _draw_pan_arrow(img, pan, t)
    if good:
        _draw_good(img, t, scale)

    margin = max(1, int(round(0.025 * s))) + (2 * t if good else 0)
    small = 0.8 * scale
    if quiet:
        _, _, (_, tht), _ = _text_layout("no subject", small)
        _text(img, "no subject", (margin, margin + tht), _DIM, small)
        return img

    text = " ".join(str(getattr(hint, "text", "") or "").split())
    if text:
        _draw_hint_text(img, text, t, scale, margin)
    score = _finite(getattr(hint, "score", None))
    if score is not None:
        _draw_score(img, score, margin, small, good)
    return img


def _shade_outside(img, box) -> None:
    """Darken ``img`` outside ``box`` (x0, y0, x1, y1), in place."""
    H, W = img.shape[:2]
    ix0, ix1 = (int(np.clip(round(v), 0, W)) for v in (box[0], box[2]))
    iy0, iy1 = (int(np.clip(round(v), 0, H)) for v in (box[1], box[3]))
    keep = img[iy0:iy1, ix0:ix1].copy()
    cv2.convertScaleAbs(img, dst=img, alpha=_SHADE)
    img[iy0:iy1, ix0:ix1] = keep


def _draw_hint_text(img, text: str, t: int, scale: float, margin: int) -> None:
    """The hint's words, centred at the bottom on a dark box."""
    H, W = img.shape[:2]
    sc = scale
    tw = _text_layout(text, sc)[2][0]
    if tw > 0.92 * W:  # a long hint shrinks to fit rather than run off the frame
        sc = max(0.3, sc * 0.92 * W / tw)
    _, _, (tw, _), base = _text_layout(text, sc)
    # above the arrowhead a target beyond the bottom edge puts there
    bottom = max(margin, _head_size(t) + 2) + base + int(round(4 * sc))
    _text(img, text, (int((W - tw) / 2), H - bottom), _WHITE, sc, box=True)


def _draw_score(img, score: float, margin: int, small: float, good: bool) -> None:
    """The score in the top right corner, green when the framing is good."""
    W = img.shape[1]
    label = f"{score:.0f}"
    _, _, (tw, tht), _ = _text_layout(label, small)
    _text(img, label, (W - margin - tw, margin + tht), _GOOD if good else _WHITE, small, box=True)
