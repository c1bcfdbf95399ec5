"""adapters/draw.py: the crop overlay, the mesh drawing and the blank canvas change the
picture only where they draw (the hint overlay is tested in test_draw_hint.py)."""

from __future__ import annotations

import numpy as np
import pytest

from adapters.draw import blank_canvas, draw_crop_overlay, draw_mesh
from engine import CropWindow
from engine.types import CropCandidate, CropResult

W, H = 600, 450
GREY = 200


def _near_segments(segments, pad: float) -> np.ndarray:
    """Pixels within ``pad`` of any segment ((x0, y0), (x1, y1)), by brute force."""
    yy, xx = np.mgrid[0:H, 0:W]
    P = np.stack([xx, yy], -1).astype(np.float64)
    near = np.zeros((H, W), bool)
    for a, b in segments:
        a, b = np.asarray(a, float), np.asarray(b, float)
        d = b - a
        t = np.clip(((P - a) @ d) / max(d @ d, 1e-12), 0, 1)
        near |= np.hypot(*(P - a - t[..., None] * d).transpose(2, 0, 1)) <= pad
    return near


def _window_segments(win: CropWindow):
    x0, y0, x1, y1 = win.xyxy
    segs = [((x0, y0), (x1, y0)), ((x1, y0), (x1, y1)), ((x1, y1), (x0, y1)), ((x0, y1), (x0, y0)),
            ((x0, y0), (x1, y1)), ((x0, y1), (x1, y0))]  # the frame and the diagonals
    for f in (1 / 3, 2 / 3):
        segs += [((x0 + f * win.w, y0), (x0 + f * win.w, y1)), ((x0, y0 + f * win.h), (x1, y0 + f * win.h))]
    return segs


WIN = CropWindow(120, 90, 360, 270)
RESULT = CropResult(WIN, 1234.0)


def test_crop_overlay_draws_only_the_window_its_grid_and_its_label():
    frame = np.full((H, W, 3), GREY, np.uint8)
    out = draw_crop_overlay(frame, RESULT, dim_outside=False)
    assert (frame == GREY).all()  # the input is left alone
    changed = (out != frame).any(-1)
    label = np.zeros((H, W), bool)
    label[90:140, 120:300] = True  # '#1  E=1234' at the window's top left
    allowed = _near_segments(_window_segments(WIN), 5.0) | label
    assert changed.any() and not (changed & ~allowed).any()


def test_crop_overlay_thirds_lines_are_at_one_and_two_thirds_of_the_window():
    frame = np.full((H, W, 3), GREY, np.uint8)
    out = draw_crop_overlay(frame, RESULT, dim_outside=False)
    changed = (out != frame).any(-1)
    rows = slice(int(WIN.y) + 60, int(WIN.y + WIN.h) - 60)  # away from the label and the other lines
    cols_changed = changed[rows].mean(0)
    for f in (1 / 3, 2 / 3):
        c = int(WIN.x + f * WIN.w)
        assert cols_changed[c - 1:c + 2].max() == 1.0  # a whole column drawn there
    # away from the grid, the diagonals and the frame, nothing is drawn in between
    between = int(WIN.x + WIN.w / 2)
    assert cols_changed[between - 3:between + 4].max() < 0.1  # only where the diagonals cross it
    cols = slice(int(WIN.x) + 50, int(WIN.x + WIN.w) - 50)
    rows_changed = changed[:, cols].mean(1)
    for f in (1 / 3, 2 / 3):
        r = int(WIN.y + f * WIN.h)
        assert rows_changed[r - 1:r + 2].max() == 1.0


def test_crop_overlay_dims_only_what_the_crop_throws_away():
    frame = np.full((H, W, 3), GREY, np.uint8)
    out = draw_crop_overlay(frame, RESULT)
    drawn = _near_segments(_window_segments(WIN), 5.0)
    outside = np.ones((H, W), bool)
    outside[90:360, 120:480] = False
    assert (out[outside & ~drawn] == int(GREY * 0.45)).all()
    inside = ~outside & ~drawn
    inside[90:140, 120:300] = False  # the label
    assert (out[inside] == GREY).all()


def test_crop_overlay_alternatives_are_drawn_dashed_on_their_windows():
    frame = np.full((H, W, 3), GREY, np.uint8)
    alt = CropWindow(20, 20, 200, 150)
    res = CropResult(WIN, 1234.0, alternatives=(CropCandidate(alt, 2000.0, (0, 0, 0)),))
    out = draw_crop_overlay(frame, res, dim_outside=False)
    base = draw_crop_overlay(frame, RESULT, dim_outside=False)
    extra = (out != base).any(-1)
    x0, y0, x1, y1 = alt.xyxy
    rect = [((x0, y0), (x1, y0)), ((x1, y0), (x1, y1)), ((x1, y1), (x0, y1)), ((x0, y1), (x0, y0))]
    label = np.zeros((H, W), bool)
    label[120:175, 20:220] = True  # '#2  E=2000' at its bottom left
    assert extra.any() and not (extra & ~(_near_segments(rect, 4.0) | label)).any()
    top = extra[18:23, 20:220].any(0)  # the top side: dashes, so drawn and gapped
    assert 0.3 < top.mean() < 0.8


def test_draw_mesh_draws_edges_and_the_frame_thirds_only():
    V = np.array([[0, 0], [W - 1, 0], [W - 1, H - 1], [0, H - 1], [300, 200]], float)
    T = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]])
    img = np.full((H, W, 3), 40, np.uint8)
    bare = draw_mesh(img, V, T, thirds=False)
    edges = [(V[a], V[b]) for a, b in ((0, 1), (1, 2), (2, 3), (3, 0), (0, 4), (1, 4), (2, 4), (3, 4))]
    changed = (bare != img).any(-1)
    assert changed.any() and not (changed & ~_near_segments(edges, 2.0)).any()
    with_grid = draw_mesh(img, V, T)
    extra = (with_grid != bare).any(-1)
    grid = []
    for f in (1 / 3, 2 / 3):
        grid += [((f * (W - 1), 0), (f * (W - 1), H - 1)), ((0, f * (H - 1)), (W - 1, f * (H - 1)))]
    assert extra.any() and not (extra & ~_near_segments(grid, 6.0)).any()
    for f in (1 / 3, 2 / 3):  # green lines through the whole frame at a third and two thirds
        c, r = int(f * (W - 1)), int(f * (H - 1))
        assert extra[:, c - 1:c + 2].any(1).mean() > 0.9 and extra[r - 1:r + 2].any(0).mean() > 0.9
        g = with_grid[H // 5, c]
        assert g[1] > g[0] and g[1] > g[2]


def test_draw_mesh_tints_only_the_object_triangles():
    V = np.array([[0, 0], [W, 0], [W, H], [0, H]], float)
    T = np.array([[0, 1, 2], [0, 2, 3]])  # upper-right and lower-left halves
    img = np.full((H, W, 3), 40, np.uint8)
    out = draw_mesh(img, V, T, object_of=np.array([0, -1]), thirds=False)
    away = ~_near_segments([(V[0], V[2]), (V[0], V[1]), (V[1], V[2]), (V[2], V[3]), (V[3], V[0])], 3.0)
    yy, xx = np.mgrid[0:H, 0:W]
    upper = xx * H > yy * W  # above the diagonal from (0, 0) to (W, H)
    tinted = np.round(0.55 * 40 + 0.45 * np.array([255, 140, 30])).astype(int)
    assert (np.abs(out[upper & away].astype(int) - tinted) <= 1).all()
    assert (out[~upper & away] == 40).all()


@pytest.mark.parametrize("wh", [(64, 48), (640, 480), (100, 300)])
def test_blank_canvas_is_grey_with_a_faint_grid(wh):
    w, h = wh
    img = blank_canvas(w, h)
    assert img.shape == (h, w, 3) and img.dtype == np.uint8
    step = max(16, min(w, h) // 12)
    grid = np.zeros((h, w), bool)
    grid[::step] = True
    grid[:, ::step] = True
    assert (img[grid] == 88).all() and (img[~grid] == 72).all()
