"""The viewfinder in closed loop (issue 9): a small run of tools/eval_coach.py.

The simulator is checked on its own first, against answers known without it: the view
is the scene's crop, a photographer who follows an oracle pointing at a known window
comes to rest there, and a hint that never stops asking is never "at rest".

Then the engine's hints, 6 generated scenes × 120 frames, with issue 9's acceptance
criteria as assertions.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from engine import StreamConfig

pytestmark = pytest.mark.slow  # the whole module (pytest -m "not slow" leaves it out)


def _load_coach():
    path = Path(__file__).resolve().parents[1] / "tools" / "eval_coach.py"
    spec = importlib.util.spec_from_file_location("eval_coach", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("eval_coach", module)  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


coach = _load_coach()


@pytest.fixture(scope="module")
def scene():
    return coach.generated_scene(0, 0)


class Oracle:
    """A hint that points exactly at ``target`` (scene pixels), from the camera's true
    window: the move a perfect engine would ask. With ``target_state``, it also has
    issue 9's fields: ``state`` ('good' within 3% of the target), ``score`` and
    ``target`` (in frame pixels)."""

    config = StreamConfig(pan_deadzone=0.02, zoom_deadzone=1.02)

    def __init__(self, camera, target, *, target_state=False, always=None):
        self.camera, self.target = camera, np.asarray(target, float)
        self.target_state, self.always = target_state, always

    def update(self, frame):
        if self.always is not None:
            return SimpleNamespace(hint=self.always(frame))
        cx, cy, w = self.camera["window"]
        tx, ty, tw = self.target
        h = SimpleNamespace(pan=((tx - cx) / w, (ty - cy) / (coach.ASPECT * w)), zoom=w / tw, text="")
        if self.target_state:
            err = max(abs(tx - cx) / w, abs(ty - cy) / w, abs(math.log(tw / w)))
            h.state = "good" if err < 0.03 else "adjust"
            h.score = 100.0 * (1.0 - min(1.0, err))
            s = coach.VIEW_WH[0] / w  # frame pixels per scene pixel
            x0, y0, _, _ = coach.window_xywh((cx, cy, w))
            h.target = SimpleNamespace(x=(tx - tw / 2 - x0) * s, y=(ty - coach.ASPECT * tw / 2 - y0) * s,
                                       w=tw * s, h=coach.ASPECT * tw * s)
        return SimpleNamespace(hint=h)


def _power_point_window(scene, w):
    """The window of width ``w`` with the subject's centroid on its top-left power point."""
    cx, cy = scene.subject_centroid
    return coach.clamp_window(scene, (cx + w / 6, cy + coach.ASPECT * w / 6, w), 10.0)


# ----------------------------------------------------------------------------------
# The simulator
# ----------------------------------------------------------------------------------
def test_view_is_the_scene_crop(scene):
    img = scene.image
    view = coach.render_view(scene, (100 + 320, 50 + 240, 640))
    np.testing.assert_array_equal(view, img[50:530, 100:740])
    # twice as wide: the pyramid's next level, cropped
    view = coach.render_view(scene, (200 + 640, 100 + 480, 1280))
    np.testing.assert_array_equal(view, scene.pyramid[1][50:530, 100:740])


def test_clamp_keeps_the_window_in_the_scene(scene):
    W, H = scene.size_wh
    for win in [(-500, -500, 5000), (5000, 5000, 10), (800, 600, 700)]:
        cx, cy, w = coach.clamp_window(scene, win, 10.0)
        x, y, w, h = coach.window_xywh((cx, cy, w))
        assert 0 <= x and x + w <= W + 1e-9 and 0 <= y and y + h <= H + 1e-9
        assert W / 10 - 1e-9 <= w <= W


def test_composition_figures(scene):
    win = _power_point_window(scene, 900.0)
    c = coach.composition(scene, win)
    assert c["power_point"] < 1e-6 and c["whole"]
    # the horizon (at the view's centre column) on the lower thirds line
    (x0, y0), (x1, y1) = scene.horizon
    w = 900.0
    yc = y0 + (win[0] - x0) * (y1 - y0) / (x1 - x0)
    c = coach.composition(scene, (win[0], yc - coach.ASPECT * w / 6, w))
    assert c["horizon"] < 1e-6
    # a window beside the subject does not hold it whole
    bx0, by0, bx1, by1 = scene.subject_bbox
    c = coach.composition(scene, (bx1 + 50, (by0 + by1) / 2, 200.0))
    assert not c["whole"]


@pytest.mark.parametrize("f", [0.1, 0.5])
def test_oracle_photographer_comes_to_rest_at_the_target(scene, f):
    cfg = coach.LoopConfig(frames=120)
    target = _power_point_window(scene, 900.0)
    start = coach.start_window(scene, np.random.RandomState(1), cfg)
    camera = {}
    tr = coach.simulate(scene, Oracle(camera, target), start=start, follow_fraction=f,
                        rng=np.random.RandomState(2), cfg=cfg, camera=camera)
    m = coach.measure(scene, tr, cfg, None)
    end = np.asarray(tr["held"][-1])
    assert abs(end[0] - target[0]) < 0.03 * target[2] and abs(end[1] - target[1]) < 0.03 * target[2]
    assert abs(math.log(end[2] / target[2])) < 0.03
    assert m["at_rest"] and m["still"] and not m["blocked"]
    assert m["frames_to_rest"] <= 60
    assert m["reversals"]["total"] <= 1
    assert m["end"]["whole"] and m["end"]["power_point"] < 0.03
    assert m["end"]["power_point"] < m["start"]["power_point"] or m["start"]["power_point"] < 0.03


def test_a_camera_never_asked_to_move_is_unchanged_not_better(scene):
    """Shake is left out of the composition: a camera told "good" from the start holds
    its window, its E_cr ratio is exactly 1 (not better, not worse, whatever the hand
    did), and the acceptance counts it as never asked; one led to a power point moved."""
    cfg = coach.LoopConfig(frames=30)
    start = coach.start_window(scene, np.random.RandomState(1), cfg)
    quiet = Oracle({}, None, always=lambda frame: SimpleNamespace(pan=(0.0, 0.0), zoom=1.0, text="", state="good"))
    runs = []
    for seed in range(3):
        tr = coach.simulate(scene, quiet, start=start, follow_fraction=0.5, rng=np.random.RandomState(seed), cfg=cfg)
        assert not np.allclose(tr["shown"][0], tr["shown"][-1])  # the hand did shake
        runs.append(coach.measure(scene, tr, cfg, None) | {"target_check": {"available": False}})
    assert all(m["energy_ratio"] == 1.0 and not m["better"] and not m["clearly_worse"] and not m["moved"]
               for m in runs)
    camera = {}
    tr = coach.simulate(scene, Oracle(camera, _power_point_window(scene, 900.0)), start=start, follow_fraction=0.3,
                        rng=np.random.RandomState(2), cfg=cfg, camera=camera)
    led = coach.measure(scene, tr, cfg, None) | {"target_check": {"available": False}}
    assert led["moved"]
    s = coach.summarize(runs + [led], cfg)
    assert s["unasked"] == 3 and s["better_at_rest"] <= 0.25 and s["better_or_unasked_at_rest"] >= 0.75


def test_a_hint_that_never_stops_asking_is_not_at_rest(scene):
    cfg = coach.LoopConfig(frames=60)
    start = coach.start_window(scene, np.random.RandomState(3), cfg)
    zoom_in = Oracle({}, None, always=lambda frame: SimpleNamespace(pan=(0.0, 0.0), zoom=2.0, text="zoom in"))
    m = coach.measure(scene, coach.simulate(scene, zoom_in, start=start, follow_fraction=0.5,
                                            rng=np.random.RandomState(4), cfg=cfg), cfg, None)
    assert m["at_zoom_limit"] and m["still"] and m["blocked"] and not m["at_rest"]
    assert m["zoom_vs_full"] == pytest.approx(cfg.max_zoom)

    flip = iter(range(10**6))
    to_and_fro = Oracle({}, None, always=lambda frame: SimpleNamespace(
        pan=(0.1 if next(flip) % 2 else -0.1, 0.0), zoom=1.0, text=""))
    m = coach.measure(scene, coach.simulate(scene, to_and_fro, start=start, follow_fraction=0.3,
                                            rng=np.random.RandomState(5), cfg=cfg), cfg, None)
    assert m["reversals"]["pan_x"] == cfg.frames - 1 and m["reversals"]["zoom"] == 0
    assert not m["at_rest"]


def test_state_and_target_are_used_when_the_hint_has_them(scene):
    cfg = coach.LoopConfig(frames=60)
    target = _power_point_window(scene, 900.0)
    camera = {}
    run = coach.run_one(scene, seed=0, index=0, make_engine=lambda: Oracle(camera, target, target_state=True),
                        cfg=cfg, camera=camera)
    assert run["at_rest"] and run["state_end"] == "good" and run["good_share_last"] == 1.0
    check = run["target_check"]
    assert check["available"] and check["frames_to_good"] == 1
    np.testing.assert_allclose(check["window"], target, atol=1e-6 * target[2])
    s = coach.summarize([run], cfg)
    assert s["good_at_rest"] == 1.0 and s["good_within_5"] == 1.0


# ----------------------------------------------------------------------------------
# The engine's hints: issue 9's acceptance, small
# ----------------------------------------------------------------------------------
SEED, SCENES = 0, 6


@pytest.fixture(scope="module")
def engine_runs():
    cfg = coach.LoopConfig(frames=120)
    make_engine = coach.engine_factory(None)
    runs = [coach.run_one(coach.generated_scene(SEED, i), seed=SEED, index=i, make_engine=make_engine, cfg=cfg,
                          keep_trace=False) for i in range(SCENES)]
    return runs, coach.summarize(runs, cfg)


def test_the_loop_runs_and_reports(engine_runs):
    runs, s = engine_runs
    assert s["n"] == SCENES and all(r["start"]["whole"] for r in runs)
    assert all(math.isfinite(r["start"]["energy"]) and math.isfinite(r["end"]["energy"]) for r in runs)
    assert len(coach.acceptance(s)) == len(coach.ACCEPTANCE)


def test_following_the_hints_converges_to_a_better_framing(engine_runs):
    _, s = engine_runs
    failed = []
    if not (s["at_rest"] >= 0.95):
        failed.append(f"at rest {s['at_rest']:.0%} < 95%")
    if not (s["whole_at_rest"] is not None and s["whole_at_rest"] >= 0.98):
        failed.append(f"subject whole at rest {s['whole_at_rest']} < 98%")
    if not (s["better_or_unasked_at_rest"] is not None and s["better_or_unasked_at_rest"] >= 0.85):
        failed.append(f"E_cr better (or never asked) at rest {s['better_or_unasked_at_rest']} < 85%")
    if s["clearly_worse_at_rest"] != 0:
        failed.append(f"{s['clearly_worse_at_rest']} runs clearly worse at rest")
    if not (s["reversals_median"] <= 1):
        failed.append(f"median reversals {s['reversals_median']} > 1")
    assert not failed, "; ".join(failed)


# A target beyond the 1600x1200 scene's edge is no place a camera can be put: those
# checks are counted apart (the loop meets them as limits); every other one must hear
# "good" within 5 frames, and at least one of the 6 must be such a check.
def test_a_camera_at_the_target_hears_good_within_5_frames(engine_runs):
    _, s = engine_runs
    assert s["target_checks"] + s["target_beyond_scene"] == SCENES, "the hint has no state and target"
    assert s["target_checks"] >= 1
    assert s["good_within_5"] == 1.0
    assert s["good_at_rest"] is not None and s["good_at_rest"] >= 0.95
