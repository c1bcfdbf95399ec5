"""The viewfinder overlay (issue 9, point 5): pixels of draw_hint_overlay over a grey frame."""

from contextlib import nullcontext
from types import SimpleNamespace

import numpy as np
import pytest

from adapters.draw import draw_hint_overlay
from engine import CropWindow, Elements, FeatureLine, SalientObject

W, H = 640, 480
GREY = 128
STATES = ["adjust", "good", "no subject"]


def _result(size_wh=(W, H), elements=None, **hint):
    w, h = size_wh
    fields = dict(pan=(0.0, 0.0), pan_deg=(0.0, 0.0), zoom=1.0, tilt_deg=None, text="", state="adjust", score=None,
                  target=None)
    fields.update(hint)
    return SimpleNamespace(crop=CropWindow(0, 0, w, h), hint=SimpleNamespace(**fields),
                           elements=elements if elements is not None else Elements(w, h))


def _grey(size_wh=(W, H)):
    return np.full((size_wh[1], size_wh[0], 3), GREY, np.uint8)


def _draw(result, size_wh=(W, H), **kw):
    return draw_hint_overlay(_grey(size_wh), result, **kw).astype(int)


def _yellow(px):
    """The guide colour: red and green high, blue low."""
    b, g, r = np.moveaxis(np.asarray(px), -1, 0)
    return (r > 200) & (g > 150) & (b < 90)


def _green(px):
    b, g, r = np.moveaxis(np.asarray(px), -1, 0)
    return (g > r + 60) & (g > b + 60)


def _saturated(region):
    return region.max(axis=-1) - region.min(axis=-1) > 100


@pytest.mark.parametrize("state", STATES)
def test_frame_thirds_drawn_in_every_state(state):
    img = _draw(_result(state=state))
    for x in (W / 3, 2 * W / 3):
        col = img[200, int(x) - 2:int(x) + 3]
        assert col.max() > GREY + 30, (state, x)  # light line over the grey
    for y in (H / 3, 2 * H / 3):
        row = img[int(y) - 2:int(y) + 3, 100]
        assert row.max() > GREY + 30, (state, y)
    # between the lines the picture is left alone
    assert (img[200, 100] == GREY).all() and (img[100, 300] == GREY).all()


def test_target_edges_are_drawn_at_their_pixels_and_outside_is_shaded():
    tgt = CropWindow(200, 120, 240, 180)  # x 200..440, y 120..300
    img = _draw(_result(target=tgt))
    assert _yellow(img[150, 199:202]).any()  # left edge
    assert _yellow(img[150, 438:441]).any()  # right edge
    assert _yellow(img[119:122, 250]).any()  # top edge
    assert _yellow(img[298:301, 250]).any()  # bottom edge
    assert not _yellow(img[150, 230:260]).any()  # no fill inside
    assert (img[140, 230] == GREY).all()  # inside is left as it was
    assert (img[60, 60] < GREY - 20).all()  # outside is shaded in "adjust"
    # the target's own thirds grid, faint: at x = 200 + 240 / 3 = 280, where the frame has none
    assert GREY < img[140, 278:283].max() < img[100, 211:216].max()


def test_good_state_does_not_shade_and_shows_no_target():
    tgt = CropWindow(200, 120, 240, 180)
    img = _draw(_result(state="good", target=tgt))
    assert (img[60, 60] == GREY).all()
    assert not _yellow(img[150, 195:205]).any()


def test_target_reaching_outside_draws_its_visible_part():
    tgt = CropWindow(-100, 60, 500, 300)  # x -100..400: the left side is beyond the frame
    img = _draw(_result(target=tgt, zoom=W / 500))
    assert _yellow(img[58:63, 300]).any()  # top edge, visible
    assert _yellow(img[200, 397:402]).any()  # right edge, visible
    # the clipped left side lies dashed along the frame's left edge, between y 60 and 360
    col = _yellow(img[70:350, 0:6]).any(axis=1)
    assert 0.2 < col.mean() < 0.9
    # ... and the right edge of the frame, where the target does not go, has none
    assert not _yellow(img[70:350, W - 6:]).any()


@pytest.mark.parametrize("target", [
    CropWindow(2 * W, 0, W, H),  # wholly to the right
    CropWindow(-3 * W, -3 * H, 7 * W, 7 * H),  # far bigger than the frame
    CropWindow(-1e30, 0, 1e31, 1e30),
    CropWindow(float("nan"), 0, 10, 10),
    CropWindow(10, 10, 0, 0),  # empty
])
def test_odd_targets_do_not_raise(target):
    img = _draw(_result(target=target, zoom=0.5, pan=(0.3, 0.1)))
    assert img.shape == (H, W, 3)


def test_target_wholly_outside_points_at_it_from_the_edge():
    img = _draw(_result(target=CropWindow(2 * W, 100, W, 200)))
    assert _yellow(img[:, W - 12:]).any()
    assert not _yellow(img[:, :W - 40]).any()


def _level_region(img):
    # right half of the bar, clear of the centre, the fixed ticks and the thirds lines
    return img[215:266, 335:388]


@pytest.mark.parametrize("state", STATES)
def test_level_indicator_colour_tells_level_from_tilted(state):
    level = _level_region(_draw(_result(state=state, tilt_deg=0.5)))
    tilted = _level_region(_draw(_result(state=state, tilt_deg=3.0)))
    c_level = level[_saturated(level)].mean(axis=0)
    c_tilted = tilted[_saturated(tilted)].mean(axis=0)
    b, g, r = c_level
    assert g > r + 40 and g > b + 40  # green at 0.5 degrees
    assert np.abs(c_level - c_tilted).max() > 60
    assert c_tilted[2] > c_tilted[1]  # red over green when tilted


def test_level_bar_follows_the_horizon_and_is_absent_without_one():
    # positive tilt: the horizon's right end is lower in the picture, so is the bar's
    img = _draw(_result(tilt_deg=8.0))
    mask = _saturated(img[180:300])
    ys, xs = np.nonzero(mask)
    left = ys[(xs > 255) & (xs < 290)].mean()
    right = ys[(xs > 350) & (xs < 385)].mean()
    assert right > left + 5
    assert (_level_region(_draw(_result(tilt_deg=None))) == GREY).all()


def test_good_state_puts_the_good_colour_on_the_border():
    good = _draw(_result(state="good", target=CropWindow(0, 0, W, H)))
    adjust = _draw(_result(state="adjust", target=CropWindow(0, 0, W, H)))
    border = [(1, 100), (H - 2, 100), (200, 1), (200, W - 2)]
    for y, x in border:
        assert _green(good[y, x]), (y, x, good[y, x])
        assert not _green(adjust[y, x]), (y, x, adjust[y, x])
    # the "looks good" badge at the top
    assert _green(good[8:50, W // 2 - 60:W // 2 + 60]).mean() > 0.3
    assert not _green(adjust[8:50, W // 2 - 60:W // 2 + 60]).any()


def test_no_subject_is_quiet():
    busy = _draw(_result(state="no subject", target=CropWindow(100, 100, 200, 150), pan=(0.2, 0.1), zoom=2.0,
                         score=80.0, text="move right"))
    bare = _draw(_result(state="no subject"))
    np.testing.assert_array_equal(busy, bare)  # no target, no arrow, no zoom ticks, no text, no score
    assert not _yellow(busy).any()
    # the dim label in the top left corner; the level stays
    assert (bare[5:40, 5:120] != GREY).any()
    with_level = _level_region(_draw(_result(state="no subject", tilt_deg=0.3)))
    assert _saturated(with_level).any()


@pytest.mark.parametrize("pan, side", [((0.25, 0.0), "right"), ((-0.25, 0.0), "left")])
def test_pan_arrow_points_where_to_move(pan, side):
    img = _draw(_result(pan=pan))
    right = _yellow(img[230:251, 350:470]).sum()
    left = _yellow(img[230:251, 170:290]).sum()
    assert (right > 50 and left == 0) if side == "right" else (left > 50 and right == 0)
    assert not _yellow(_draw(_result(pan=(0.001, 0.0)))).any()  # nothing for a negligible pan


def _tick_centroid_distance(img, corner_xy):
    # the zoom tick at the target's top left corner: its yellow pixels, clear of the edges
    cx, cy = corner_xy
    region = _yellow(img[cy + 5:cy + 40, cx + 5:cx + 40])
    ys, xs = np.nonzero(region)
    assert len(ys) > 10
    return np.hypot(xs + 5, ys + 5).mean()


def test_zoom_ticks_point_in_to_zoom_in_and_out_to_zoom_out():
    tgt = CropWindow(160, 120, 320, 240)
    d_in = _tick_centroid_distance(_draw(_result(target=tgt, zoom=2.0)), (160, 120))
    d_out = _tick_centroid_distance(_draw(_result(target=tgt, zoom=0.5)), (160, 120))
    # the arrowhead carries most of the ink: away from the corner to zoom in, at it to zoom out
    assert d_in > d_out + 2
    assert not _yellow(_draw(_result(target=tgt, zoom=1.0))[125:160, 165:200]).any()


def test_hint_text_sits_at_the_bottom_on_a_dark_box():
    band = slice(H - 50, H), slice(225, 415)  # between the thirds lines
    plain = _draw(_result(text=""))[band]
    assert (plain == GREY).all()
    img = _draw(_result(text="move left, zoom in 1.3x"))[band]
    assert (img < 80).all(axis=-1).mean() > 0.2  # the box
    assert (img > 230).all(axis=-1).any()  # white letters


def test_score_readout_in_the_corner():
    corner = slice(0, 45), slice(W - 80, W)
    assert (_draw(_result(score=None))[corner] == GREY).all()
    img = _draw(_result(score=82.0))[corner]
    assert (img > 230).all(axis=-1).any() and (img < 80).all(axis=-1).any()


def test_elements_drawn_only_when_asked():
    el = Elements(W, H, objects=(SalientObject.from_bbox((60, 60, 150, 140)),),
                  lines=(FeatureLine.from_points((20, 400), (600, 410)),))
    res = _result(elements=el)
    on, off = _draw(res), _draw(res, elements=False)
    np.testing.assert_array_equal(off, _draw(_result()))
    b, g, r = on[100, 60]
    assert r > 180 and g < 100 and b < 100  # the object's box edge
    assert (on[398:404, 50] != GREY).any()  # the line, at y = 400.5 there


def test_hint_from_before_the_coach_falls_back_to_the_crop():
    # a CameraHint without state, score and target: "adjust", with result.crop as the target
    hint = SimpleNamespace(pan=(0.1, 0.0), pan_deg=(5.0, 0.0), zoom=1.33, tilt_deg=None, text="move right")
    res = SimpleNamespace(crop=CropWindow(120, 60, 480, 360), hint=hint, elements=Elements(W, H))
    img = _draw(res)
    assert _yellow(img[200, 118:123]).any()
    assert (img[20, 20] < GREY).all()


@pytest.mark.parametrize("state", STATES)
def test_input_frame_is_not_modified(state):
    rng = np.random.RandomState(2376609660)
    frame = rng.randint(0, 256, (H, W, 3)).astype(np.uint8)
    before = frame.copy()
    el = Elements(W, H, objects=(SalientObject.from_bbox((60, 60, 150, 140)),))
    out = draw_hint_overlay(frame, _result(elements=el, state=state, target=CropWindow(-50, 30, 500, 400),
                                           pan=(0.2, 0.1), zoom=0.8, tilt_deg=4.0, text="step back", score=40.0))
    np.testing.assert_array_equal(frame, before)
    assert not np.shares_memory(out, frame) and (out != frame).any()


@pytest.mark.parametrize("size_wh", [(1, 1), (2, 1), (16, 12), (3, 400), (4000, 3000)])
@pytest.mark.parametrize("state", STATES)
def test_tiny_and_huge_frames(size_wh, state):
    w, h = size_wh
    res = _result(size_wh, state=state, target=CropWindow(-0.2 * w, 0.1 * h, 1.1 * w, 0.7 * h), pan=(0.3, -0.2),
                  zoom=0.8, tilt_deg=-2.5, text="level the horizon 2° counter-clockwise", score=55.0)
    out = draw_hint_overlay(_grey(size_wh), res)
    assert out.shape == (h, w, 3) and out.dtype == np.uint8


def test_line_width_scales_with_the_frame():
    small = _draw(_result(target=CropWindow(200, 120, 240, 180)))
    big = _draw(_result((3 * W, 3 * H), target=CropWindow(600, 360, 720, 540)), size_wh=(3 * W, 3 * H))
    width_small = _yellow(small[200, 190:215]).sum()
    width_big = _yellow(big[600, 570:645]).sum()
    assert width_big >= 2 * width_small


@pytest.mark.parametrize("frame, expectation", [
    (np.zeros((48, 64, 3), np.uint8), nullcontext()),
    (np.zeros((48, 64), np.uint8), pytest.raises(ValueError, match="frame")),  # grayscale
    (np.zeros((48, 64, 3), np.float32), pytest.raises(ValueError, match="frame")),
    (np.zeros((0, 64, 3), np.uint8), pytest.raises(ValueError, match="frame")),
])
def test_bad_frames_are_rejected(frame, expectation):
    with expectation:
        draw_hint_overlay(frame, _result((64, 48)))
