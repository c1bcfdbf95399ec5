"""Pictures a person looks at: the crop overlay with its thirds grid and alternatives.

Every adapter draws through :func:`draw_crop_overlay`, so the demo, the image command
and (later) the viewfinder show the same thing.
"""

from __future__ import annotations

import cv2
import numpy as np

from engine import CropResult, CropWindow, Elements, LineKind

__all__ = ["draw_crop_overlay", "draw_hint_overlay", "draw_mesh", "blank_canvas"]

# BGR
_CROP = (60, 220, 60)
_ALTS = ((0, 165, 255), (255, 170, 40), (200, 80, 220))
_OBJECT = (40, 40, 240)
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
        for o in elements.objects:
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


def draw_hint_overlay(frame: np.ndarray, result, *, elements: bool = True) -> np.ndarray:
    """The viewfinder overlay of one streamed frame: the proposed crop with its thirds
    grid, an arrow from the frame centre toward where the camera should point, a level
    line when the horizon is tilted, and the hint's text.

    Parameters
    ----------
    frame : ndarray of shape (H, W, 3), uint8
    result : engine.stream.FrameResult
        Anything with ``crop`` (a CropWindow), ``hint`` (pan, zoom, tilt_deg, text) and
        ``elements``.
    """
    img = frame.copy()
    H, W = img.shape[:2]
    t = max(1, round(min(W, H) / 300))
    scale = max(0.45, min(W, H) / 800)
    win = result.crop
    x0, y0, x1, y1 = (int(round(v)) for v in win.xyxy)
    shade = img.copy()
    mask = np.ones((H, W), bool)
    mask[max(0, y0):max(0, y1), max(0, x0):max(0, x1)] = False
    shade[mask] = (shade[mask] * 0.55).astype(np.uint8)
    img = shade
    if elements and getattr(result, "elements", None) is not None:
        for o in result.elements.objects:
            bx0, by0, bx1, by1 = (int(round(v)) for v in o.bbox)
            cv2.rectangle(img, (bx0, by0), (bx1, by1), _OBJECT, 1, cv2.LINE_AA)
        for ln in result.elements.lines:
            cv2.line(img, tuple(int(round(v)) for v in ln.p0), tuple(int(round(v)) for v in ln.p1), _LINE[ln.kind],
                     1, cv2.LINE_AA)
    _thirds(img, win, (230, 230, 230), max(1, t - 1))
    cv2.rectangle(img, (x0, y0), (x1 - 1, y1 - 1), _CROP, t + 1, cv2.LINE_AA)
    hint = result.hint
    cx, cy = W / 2.0, H / 2.0
    dx, dy = hint.pan[0] * W, hint.pan[1] * H
    if np.hypot(dx, dy) > 0.01 * W:
        cv2.arrowedLine(img, (int(cx), int(cy)), (int(cx + dx), int(cy + dy)), (0, 220, 255), t + 1, cv2.LINE_AA,
                        tipLength=0.2)
    if hint.tilt_deg is not None and abs(hint.tilt_deg) >= 1.0:
        a = np.radians(-hint.tilt_deg)
        L = 0.3 * W
        p0 = (int(cx - L * np.cos(a)), int(cy - L * np.sin(a)))
        p1 = (int(cx + L * np.cos(a)), int(cy + L * np.sin(a)))
        cv2.line(img, p0, p1, (255, 255, 0), t, cv2.LINE_AA)
    _label(img, hint.text, (int(10 * scale), H - int(14 * scale)), (255, 255, 255), scale)
    return img
