"""The viewfinder coach (engine/coach.py) on exact elements, without pictures.

A scene is known exactly: a subject (a box) and a horizon, in scene coordinates. A
virtual camera sees a 640×480 view of a 4:3 window of it; the view's elements are the
scene's, mapped into the view (the box clipped by the view's sides, as a detector would
see it). The camera's motion between two views is known exactly too, so the coach is
told it as a similarity. A photographer follows a fraction of each hint. With no
detector in the loop, the coach's own logic is what is tested:

- following the hints comes to rest, at a framing that the engine calls good, whose
  E_cr is no worse than the start's, with the subject whole;
- a camera put at the target hears "good" at once;
- no subject is quiet; a subject at the frame's edge asks to step back; a direction the
  camera does not follow becomes a limit the target keeps to; the score is 100 at the
  target and the state has hysteresis.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from engine import CropWindow, Elements, FeatureLine, SalientObject, crop_energy
from engine.coach import CameraHint, Coach, CoachConfig, at_least_a_dead_zone, camera_hint, expected_energies
from engine.crop import crop_energies
from engine.motion import Motion
from engine.stream import StreamConfig

pytestmark = pytest.mark.slow  # the whole module (pytest -m "not slow" leaves it out)

VIEW = (640, 480)
R = 0.75


def _scene(rng):
    """A subject box and a horizon in a 1600×1200 scene, and a start window holding the box."""
    bw, bh = rng.uniform(120, 320), rng.uniform(120, 320)
    x0, y0 = rng.uniform(300, 1300 - bw), rng.uniform(300, 900 - bh)
    box = np.array([x0, y0, x0 + bw, y0 + bh])
    hy = rng.uniform(400, 800)
    tilt = math.radians(rng.uniform(-3, 3))
    horizon = (np.array([0.0, hy]), np.array([1600.0, hy + 1600 * math.tan(tilt)]))
    w_lo, w_hi = max(bw, bh / R) * 1.25, min(1600.0, 1200 / R) * 0.9
    w = rng.uniform(w_lo, max(w_lo, min(w_hi, 3.0 * w_lo)))
    cx = rng.uniform(box[2] - w / 2 + 0.03 * w, box[0] + w / 2 - 0.03 * w)
    cy = rng.uniform(box[3] - R * w / 2 + 0.03 * w, box[1] + R * w / 2 - 0.03 * w)
    return box, horizon, np.array([cx, cy, w])


def _view_elements(box, horizon, win) -> Elements:
    cx, cy, w = win
    k = VIEW[0] / w
    x0, y0 = cx - w / 2, cy - R * w / 2
    b = (box - [x0, y0, x0, y0]) * k
    objects = ()
    c = np.clip(b, 0, [VIEW[0], VIEW[1], VIEW[0], VIEW[1]])
    if c[2] - c[0] > 2 and c[3] - c[1] > 2:
        objects = (SalientObject.from_bbox(tuple(c), 0.8),)
    p0, p1 = ((p - [x0, y0]) * k for p in horizon)
    lines = ()
    # the horizon across the view (clipped to its sides), if the view holds it
    t = np.array([0.0, VIEW[0]])
    ys = p0[1] + (t - p0[0]) * (p1[1] - p0[1]) / (p1[0] - p0[0])
    if (0 < ys).all() and (ys < VIEW[1]).all():
        lines = (FeatureLine.from_points((0.0, ys[0]), (VIEW[0], ys[1]), 0.9),)
    return Elements(*VIEW, objects=objects, lines=lines)


def _motion(a, b) -> Motion:
    """The content's similarity from the view of window ``a`` to that of ``b``."""
    s = a[2] / b[2]
    # scene point p: view_a = (p - tl_a)·ka, view_b = (p - tl_b)·kb
    ka, kb = VIEW[0] / a[2], VIEW[0] / b[2]
    tla = np.array([a[0] - a[2] / 2, a[1] - R * a[2] / 2])
    tlb = np.array([b[0] - b[2] / 2, b[1] - R * b[2] / 2])
    t = (tla - tlb) * kb  # view_b = s·view_a + t
    return Motion([[s, 0.0, t[0]], [0.0, s, t[1]]], "features", 99)


def _follow(win, h: CameraHint, f, cfg: StreamConfig):
    if h.state != "adjust":
        return win.copy()
    cx, cy, w = win
    dx = h.pan[0] if abs(h.pan[0]) >= cfg.pan_deadzone else 0.0
    dy = h.pan[1] if abs(h.pan[1]) >= cfg.pan_deadzone else 0.0
    z = h.zoom if (h.zoom >= cfg.zoom_deadzone or h.zoom <= 1 / cfg.zoom_deadzone) else 1.0
    return np.array([cx + f * dx * w, cy + f * dy * R * w, w / z**f])


def _run(box, horizon, start, f, frames=120, coach=None):
    coach = coach or Coach()
    cfg = coach.stream
    win, prev = start.copy(), None
    trace = []
    for _ in range(frames):
        if prev is not None:
            coach.move(_motion(prev, win), *VIEW)
        h = coach.update(_view_elements(box, horizon, win))
        trace.append((win.copy(), h))
        prev, win = win, _follow(win, h, f, cfg)
    return trace


def _energy(box, horizon, win) -> float:
    return crop_energy(_view_elements(box, horizon, win), (0, 0, *VIEW))


def _whole(box, win) -> bool:
    cx, cy, w = win
    return bool(box[0] >= cx - w / 2 - 1e-6 and box[2] <= cx + w / 2 + 1e-6 and box[1] >= cy - R * w / 2 - 1e-6
                and box[3] <= cy + R * w / 2 + 1e-6)


@pytest.fixture(scope="module")
def runs():
    rng = np.random.RandomState(2026)
    out = []
    for _ in range(24):
        box, horizon, start = _scene(rng)
        f = rng.uniform(0.1, 0.5)
        out.append((box, horizon, start, f, _run(box, horizon, start, f)))
    return out


def test_following_the_hints_comes_to_rest_at_a_good_framing(runs):
    rested = 0
    for box, horizon, start, f, trace in runs:
        last = trace[-15:]
        still = all(np.allclose(w, last[0][0]) for w, _ in last)
        good = all(h.state == "good" for _, h in last)
        rested += still and good
    assert rested >= 0.95 * len(runs), rested


def test_the_framing_at_rest_is_no_worse_and_keeps_the_subject(runs):
    for box, horizon, start, f, trace in runs:
        end = trace[-1][0]
        assert _whole(box, end)
        e0, e1 = _energy(box, horizon, start), _energy(box, horizon, end)
        assert e1 <= 1.02 * e0 + 1.0, (e0, e1)
    # better, unless the start was already good (then the camera was asked nothing)
    better = sum(_energy(box, horizon, tr[-1][0]) < _energy(box, horizon, s) or tr[0][1].state == "good"
                 for box, horizon, s, _, tr in runs)
    assert better >= 0.95 * len(runs), better


def test_a_camera_at_the_target_hears_good_at_once(runs):
    """The first frame's target, taken as the camera's window: the coach says good on
    its first frame there (with the elements exact, the target is a fixed point) in
    nearly every scene, and within 5 frames of following in all."""
    at_once = 0
    for box, horizon, start, f, trace in runs:
        t = trace[0][1].target
        cx, cy, w = start
        k = w / VIEW[0]
        x0, y0 = cx - w / 2, cy - R * w / 2
        at = np.array([x0 + (t.x + t.w / 2) * k, y0 + (t.y + t.h / 2) * k, t.w * k])
        check = _run(box, horizon, at, f, frames=5)
        states = [h.state for _, h in check]
        at_once += states[0] == "good"
        assert "good" in states, states
    assert at_once >= 0.9 * len(runs), at_once


def test_no_subject_is_quiet():
    el = Elements(*VIEW, lines=(FeatureLine.from_points((0, 200), (640, 215), 0.9),))
    h = Coach().update(el)
    assert h.state == "no subject" and h.text == "" and h.target is None and h.score is None
    assert h.pan == (0.0, 0.0) and h.zoom == 1.0
    assert h.tilt_deg == pytest.approx(math.degrees(math.atan2(15, 640)))  # the level is still measured
    assert h.to_dict()["target"] is None


def test_a_subject_at_the_frame_edge_asks_to_step_back():
    el = Elements(*VIEW, objects=(SalientObject.from_bbox((0, 150, 200, 330), 0.8),))
    h = Coach().update(el)
    assert h.state == "adjust" and h.zoom <= 1 / CoachConfig().step_back + 1e-9
    assert "step back / zoom out" in h.text and h.target.x < 0  # the target reaches past the cut side


def test_the_target_keeps_the_subject_and_the_frames_aspect():
    rng = np.random.RandomState(5)
    for _ in range(30):
        x0, y0 = rng.uniform(40, 400), rng.uniform(40, 280)
        box = (x0, y0, x0 + rng.uniform(40, 200), y0 + rng.uniform(40, 160))
        el = Elements(*VIEW, objects=(SalientObject.from_bbox(box, 0.8),))
        h = Coach().update(el)
        t = h.target
        assert t.h == pytest.approx(R * t.w)
        m = CoachConfig().keep_margin * t.w
        assert t.x <= box[0] - m + 1e-6 and box[2] + m <= t.x + t.w + 1e-6
        assert t.y <= box[1] - m + 1e-6 and box[3] + m <= t.y + t.h + 1e-6
        assert VIEW[0] / 1.5 - 1e-6 <= t.w <= 1.5 * VIEW[0] + 1e-6  # max_zoom, 1 + 2·reach
        # the hint is the move that brings the target to the frame
        assert h.pan[0] == pytest.approx((t.x + t.w / 2 - 320) / 640) and h.zoom == pytest.approx(640 / t.w)
        assert 0.0 <= h.score <= 100.0


def test_score_is_100_at_the_target_and_good_has_hysteresis():
    box, horizon = np.array([700.0, 500.0, 900.0, 700.0]), (np.array([0.0, 640.0]), np.array([1600.0, 640.0]))
    coach = Coach()
    trace = _run(box, horizon, np.array([800.0, 600.0, 1000.0]), 0.4, coach=coach)
    final, h = trace[-1]
    assert h.state == "good" and h.score >= CoachConfig().good_enter
    fresh = Coach().update(_view_elements(box, horizon, final))
    assert fresh.score == pytest.approx(100.0, abs=CoachConfig().good_enter * 0 + 15)
    # hysteresis: a kept "good" survives a score between good_leave and good_enter
    cfg = CoachConfig(good_enter=99.9, good_leave=1.0)
    c = Coach(cfg)
    el = _view_elements(box, horizon, final)
    c.good = True
    assert c.update(el).state == "good"
    c2 = Coach(cfg)
    h2 = c2.update(_view_elements(box, horizon, np.array([760.0, 560.0, 1200.0])))
    assert h2.state == "adjust" and h2.score < 99.9


def test_a_direction_the_camera_does_not_follow_becomes_a_limit():
    """A subject near the left of the view asks to move left; the camera cannot (a wall):
    after ``block_frames`` frames the target keeps to the frame's left edge, locked to
    the scene, and the coach stops asking to go left."""
    el = Elements(*VIEW, objects=(SalientObject.from_bbox((30, 170, 150, 330), 0.8),))
    coach = Coach()
    first = coach.update(el)
    assert first.pan[0] < -0.02 and first.target.x < 0
    for _ in range(CoachConfig().block_frames + 1):
        coach.move(Motion(), *VIEW)  # the camera does not move
        h = coach.update(el)
    assert "left" in coach.blocked
    assert h.target.x >= -1e-6 and "left" not in h.text
    # the limit moves with the camera: after a zoom in about the centre by 1.1, the
    # frame's left edge of then lies 32 px outside the view
    coach.move(Motion([[1.1, 0, -32.0], [0, 1.1, -24.0]]), *VIEW)
    assert coach.limits["left"] == pytest.approx(-32.0)
    # and a camera seen moving left clears it
    coach.move(Motion([[1.0, 0, 40.0], [0, 1.0, 0.0]]), *VIEW)
    assert "left" not in coach.blocked


def test_a_move_inside_the_dead_zones_is_made_just_large_enough_to_be_asked():
    cfg = StreamConfig()
    t = CropWindow(6.4, 0.0, 640.0, 480.0)  # 1% right: inside the 2% dead zone
    b = at_least_a_dead_zone(t, 640.0, 480.0, cfg)
    h = camera_hint(b, Elements(*VIEW), config=cfg)
    assert h.pan[0] == pytest.approx(cfg.pan_deadzone, rel=1e-3) and h.text == "move right"
    z = CropWindow(320 - 320 / 1.01, 240 - 240 / 1.01, 640 / 1.01, 480 / 1.01)  # zoom in 1.01x
    hz = camera_hint(at_least_a_dead_zone(z, 640.0, 480.0, cfg), Elements(*VIEW), config=cfg)
    assert hz.zoom == pytest.approx(cfg.zoom_deadzone, rel=1e-3) and hz.text.startswith("zoom in")


@pytest.mark.parametrize("bad", [dict(reach=-0.1), dict(max_zoom=0.5), dict(good_enter=50, good_leave=60),
                                 dict(step_back=3.0), dict(block_frames=0), dict(area_doubt=0.9)])
def test_config_refuses_bad_values(bad):
    with pytest.raises(ValueError):
        CoachConfig(**bad)


def test_a_frame_more_elongated_than_any_window_has_no_subject_to_frame():
    """A 12 x 300 strip (over the crop's 1:20) asks for nothing instead of failing."""
    from engine.coach import Coach
    from engine.elements import Elements, SalientObject

    el = Elements(12, 300, objects=(SalientObject.from_bbox((2, 100, 10, 140)),))
    hint = Coach().update(el)
    assert hint.state == "no subject" and hint.pan == (0.0, 0.0) and hint.zoom == 1.0


def test_the_energy_averaged_over_the_true_areas_has_no_full_jump_at_a_size_plane():
    # one object whose share of the frame sweeps across the F1/F2 plane (share 0.33):
    # E_cr of the frame at one area jumps there; averaged over 8 areas within 8 % of it,
    # no step between two areas 0.1 % apart is more than an eighth of that jump (plus
    # the smooth change between them)
    base = SalientObject.from_bbox((150, 100, 490, 420))
    frame = [(0.0, 0.0, 640.0, 480.0)]
    shares = np.linspace(0.30, 0.40, 201)
    one, avg = [], []
    for a in shares:
        el = Elements(640, 480, objects=(replace(base, area=a * 640 * 480),))
        one.append(crop_energies(el, frame)[0])
        avg.append(expected_energies(el, frame, doubt=0.08, samples=8)[0])
    jump_one, jump_avg = np.abs(np.diff(one)).max(), np.abs(np.diff(avg)).max()
    smooth = np.median(np.abs(np.diff(one)))
    assert jump_one > 50 * smooth  # the sweep does cross a plane
    assert jump_avg <= jump_one / 8 + 4 * smooth
    # and the average is the mean of the energies at those areas, computed one by one
    el = Elements(640, 480, objects=(replace(base, area=0.33 * 640 * 480),))
    ref = np.mean([crop_energies(Elements(640, 480, objects=(replace(base, area=0.33 * 640 * 480 * f),)), frame)[0]
                   for f in np.linspace(1.0, 0.92, 8)])
    assert expected_energies(el, frame, doubt=0.08, samples=8)[0] == pytest.approx(ref, rel=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_the_energy_over_the_true_areas_is_the_mean_of_the_energies_at_each(seed):
    # several objects, lines, windows that hold, miss or cut each object (every kept set
    # of E_ex): one scene with its size term at each area is the mean of the elements'
    # energies with every area so scaled, computed one by one
    from engine import CropConfig

    rng = np.random.default_rng(seed)
    objs = []
    for _ in range(4):
        x0, y0 = rng.uniform(0, 500), rng.uniform(0, 380)
        objs.append(SalientObject.from_bbox((x0, y0, x0 + rng.uniform(10, 140), y0 + rng.uniform(10, 100)),
                                            float(rng.uniform(0.1, 1.0))))
    lines = (FeatureLine.from_points((0, 300), (640, 330), 0.7), FeatureLine.from_points((100, 0), (500, 480), 0.4))
    el = Elements(640, 480, objects=tuple(objs), lines=lines)
    w = rng.uniform(100, 640, 200)
    wins = np.column_stack([rng.uniform(-50, 300, 200), rng.uniform(-50, 200, 200), w, 0.75 * w])
    for cfg in (CropConfig(), CropConfig(exclusion=None)):
        ref = np.mean([crop_energies(replace(el, objects=tuple(replace(o, area=o.area * f) for o in objs)), wins,
                                     config=cfg) for f in np.linspace(1.0, 0.92, 4)], axis=0)
        np.testing.assert_allclose(expected_energies(el, wins, config=cfg, doubt=0.08, samples=4), ref, rtol=1e-12)


def test_a_target_at_the_zoom_limit_is_a_step_and_says_so():
    # a 30 px subject wants a window of about 110 px (its share at F1 = 0.1): one hint
    # zooms in 1.5x at most, so its target is the narrowest window and not final
    far = Elements(640, 480, objects=(SalientObject.from_bbox((300, 220, 330, 250)),))
    h = Coach().update(far)
    assert h.state == "adjust" and h.final is False
    assert h.target.w == pytest.approx(640 / CoachConfig().max_zoom, rel=1e-6)
    assert h.to_dict()["final"] is False
    # a subject cut by the frame's edge: the step back is not final either
    cut = Elements(640, 480, objects=(SalientObject.from_bbox((0, 150, 200, 350)),))
    assert Coach().update(cut).final is False
    # with the zoom limit out of the way, the same subject's target is final, and no
    # narrower than that limit allows
    h = Coach(CoachConfig(max_zoom=10.0)).update(far)
    assert h.final is True and h.target.w > 640 / 10.0
    assert Coach().update(Elements(640, 480)).final is True  # no subject
    # a frame called good is where the advice ends, whatever its search found: good
    # enough (good_enter 0) for the far subject, the state is good and the target final
    h = Coach(CoachConfig(good_enter=0.0, good_leave=0.0)).update(far)
    assert h.state == "good" and h.final is True


def test_a_target_pinned_by_a_limit_moves_at_once_when_the_scene_asks():
    """Anti-windup: a large subject asks for a zoom out (the target glides out past the
    frame); once the lens is at its widest (the 'out' limit), the target is pinned to the
    frame, and when the subject then wants a zoom in, the target starts toward it on the
    next frame instead of first gliding back from where the filter had run off to."""
    c = Coach()
    big = Elements(640, 480, objects=(SalientObject.from_bbox((40, 30, 600, 450)),))
    small = Elements(640, 480, objects=(SalientObject.from_bbox((300, 220, 340, 260)),))
    for _ in range(30):
        h = c.update(big)
    assert h.target.w > 1.2 * 640
    c.limits["out"] = 640.0
    widths = [c.update(small).target.w for _ in range(5)]
    assert widths[0] <= 640.0 + 1e-9
    assert all(b < a for a, b in zip(widths, widths[1:])), widths  # toward the zoom in from the first frame


def test_an_outline_that_touches_the_side_on_one_frame_does_not_break_good():
    """Every frame whose subject is not cut is 'good' here (good_enter 0). The outline
    reaching the side (5 px, inside edge_touch) on one frame in three (a detector's
    noise) keeps it 'good'; on cut_frames frames in a row it asks to step back; a coach
    that is not at 'good' asks at once."""
    inside = Elements(*VIEW, objects=(SalientObject.from_bbox((10, 200, 200, 330), 0.8),))
    touching = Elements(*VIEW, objects=(SalientObject.from_bbox((5, 200, 200, 330), 0.8),))
    cfg = CoachConfig(good_enter=0.0, good_leave=0.0)
    step = cfg.step_back * VIEW[0]
    c = Coach(cfg)
    hints = [c.update(el) for el in [inside] * 3 + [touching, inside, inside] * 4]
    assert all(h.state == "good" for h in hints), [h.text for h in hints]
    hints = [c.update(touching) for _ in range(cfg.cut_frames)]
    assert hints[-2].state == "good" and hints[-1].state == "adjust" and hints[-1].target.w >= step - 1e-9
    h = Coach(cfg).update(touching)
    assert h.state == "adjust" and h.target.w >= step - 1e-9 and "step back" in h.text


def test_a_step_back_never_pans_away_from_the_side_that_cuts_the_subject():
    """A subject cut by the left side and wanting to sit further right: the step back's
    target still reaches past the left side at least as far as a plain zoom out about the
    frame's centre (panning right alone, when the person cannot step back, would cut it
    more); likewise for the bottom."""
    for box, side in (((0, 120, 300, 360), "left"), ((200, 150, 420, 480), "bottom")):
        h = Coach().update(Elements(*VIEW, objects=(SalientObject.from_bbox(box, 0.8),)))
        t = h.target
        assert "step back" in h.text and t.w >= CoachConfig().step_back * VIEW[0] - 1e-9
        if side == "left":
            assert t.x <= (VIEW[0] - t.w) / 2 + 1e-9 and h.pan[0] <= 1e-9, (t, h.text)
        else:
            assert t.y + t.h >= VIEW[1] + (t.h - VIEW[1]) / 2 - 1e-9 and h.pan[1] >= -1e-9, (t, h.text)
