"""The warp of 'recompose' mode over frame sequences (issue 10, items 3-5 for video):
a new warp is blended in, a reused warp is valid for the frame's content, and a failed
warp or render costs that frame its warp only, never the frame.

The elements are given (a detector that hands them out frame by frame) and the crop is
the whole frame (``min_scale=1``), so I_S is the frame and the elements are known
exactly in it. Frames are 320x240 and all the same picture: no camera motion.
"""

from __future__ import annotations

import json
from contextlib import nullcontext
from dataclasses import replace

import cv2
import numpy as np
import pytest

import adapters.stream_cli as stream_cli
from adapters.cli import main
from conftest import GivenElements
from engine import CropConfig, Elements, SalientObject
from engine.mesh import locate
from engine.pipeline import crop_alone, output_size, source_size
from engine.render import WarpRenderer
from engine.stream import SmoothingConfig, StreamConfig, StreamEngine
from engine.warp import WarpSolver

pytestmark = pytest.mark.slow  # the whole module (pytest -m "not slow" leaves it out)

W, H = 320, 240
WARP_KEYS = {"fallback", "state", "max_anisotropy", "stretched_share", "blend"}
STATES = {"computed", "warm", "reused", "blend", "failed"}


def _frame() -> np.ndarray:
    rng = np.random.RandomState(2376609660)
    return cv2.GaussianBlur(rng.randint(0, 256, (H, W, 3)).astype(np.uint8), (0, 0), 2)


def _objects(*boxes) -> Elements:
    return Elements(W, H, objects=tuple(SalientObject.from_bbox(b, 0.9) for b in boxes))


def _engine(sets, **kwargs) -> StreamEngine:
    # detect_reuse=0: the detector runs on every frame; min_scale=1: the crop is the frame
    cfg = StreamConfig(mode="recompose", crop=CropConfig(min_scale=1.0, top_k=2), detect_reuse=0.0, **kwargs)
    return StreamEngine(cfg, detector=GivenElements(sets))


def _run(sets, n=None, **kwargs) -> list:
    engine = _engine(sets, **kwargs)
    frame = _frame()
    return [engine.update(frame) for _ in range(n or len(sets))]


_GRID = np.stack(np.meshgrid(np.linspace(0, W, 33), np.linspace(0, H, 25)), -1).reshape(-1, 2)


def _samples(warp) -> np.ndarray:
    """Where the rendered picture samples I_S at a grid of output points (I_S px): the
    backward map, whatever mesh the warp is given on."""
    dst = np.asarray(warp.target_vertices, float) * [W / warp.size_wh[0], H / warp.size_wh[1]]
    tri, bary = locate(dst, np.asarray(warp.triangles), _GRID)
    return np.einsum("pk,pkd->pd", bary, np.asarray(warp.source_vertices, float)[warp.triangles[tri]])


def _steps(results) -> np.ndarray:
    """Largest move of a sample between consecutive frames (I_S px)."""
    s = [_samples(r.warp) for r in results]
    return np.array([np.abs(b - a).max() for a, b in zip(s, s[1:])])


# ----------------------------------------------------------------------------------
# a new warp is blended in
# ----------------------------------------------------------------------------------
A, B = (100, 80, 180, 140), (135, 80, 215, 140)  # left of centre, then right: the warp turns over
JUMP = 5  # the frame where the object jumps


@pytest.mark.parametrize("fps, n_blend", [(30.0, 12), (15.0, 6)])
def test_a_new_warp_is_blended_in_over_0_4_s(fps, n_blend):
    sets = [_objects(A)] * JUMP + [_objects(B)] * (JUMP + n_blend + 4)
    smoothing = SmoothingConfig(fps=fps)
    jump = _run(sets, warp_blend_s=0.0, smoothing=smoothing)
    blend = _run(sets, smoothing=smoothing)
    assert jump[JUMP].stats["warp"] in ("computed", "warm") and blend[JUMP].stats["warp"] in ("computed", "warm")
    # without the blend the picture jumps; D is the jump
    D = _steps(jump)[JUMP - 1]
    assert D > 10.0, D
    # with it, no frame moves a sample by more than a smoothstep's steepest step of D (1.5·D/N)
    steps = _steps(blend)
    bound = 1.5 * D / n_blend + 0.5
    assert steps.max() <= bound < D / 3, (steps.round(2), bound)
    alphas = [r.stats["warp_blend"] for r in blend]
    assert all(a is None for a in alphas[:JUMP])
    ramp = alphas[JUMP:JUMP + n_blend]
    assert all(a is not None for a in ramp) and np.all(np.diff(ramp) > 0) and 0 < ramp[0] < 0.1
    assert ramp[-1] == 1.0 and all(a is None for a in alphas[JUMP + n_blend:])  # 1 after 0.4 s of frames
    # the blend ends on the new warp itself
    assert np.abs(_samples(blend[-1].warp) - _samples(jump[-1].warp)).max() < 1e-6
    records = [stream_cli.frame_record(r)["warp"] for r in blend]
    assert [w["state"] == "blend" for w in records] == [a is not None for a in alphas]
    assert [w["blend"] for w in records] == alphas


def test_no_blend_without_a_new_warp_and_none_after_a_reset():
    results = _run([_objects(A)] * 6)
    assert all(r.stats["warp_blend"] is None for r in results)
    assert results[0].stats["warp"] == "computed" and results[1].stats["warp"] == "reused"


@pytest.mark.parametrize("value, expectation", [(0.4, nullcontext()), (0.0, nullcontext()),
                                                (-0.1, pytest.raises(ValueError, match="warp_blend_s")),
                                                (float("nan"), pytest.raises(ValueError, match="warp_blend_s")),
                                                ("0.4", pytest.raises(ValueError, match="warp_blend_s"))])
def test_warp_blend_s_is_checked(value, expectation):
    with expectation:
        StreamConfig(mode="recompose", warp_blend_s=value)


def test_a_blend_that_distorts_more_than_both_ends_is_not_shown(monkeypatch):
    import engine.stream as stream

    real = stream.flipped
    calls = {"n": 0}

    def folds_on_the_third_blend_frame(src, dst, triangles):
        calls["n"] += 1
        return True if calls["n"] == 3 else real(src, dst, triangles)

    monkeypatch.setattr(stream, "flipped", folds_on_the_third_blend_frame)
    results = _run([_objects(A)] * JUMP + [_objects(B)] * 12)
    alphas = [r.stats["warp_blend"] for r in results]
    assert alphas[JUMP] is not None and alphas[JUMP + 1] is not None
    # refused: the new warp at once, and the blend is over
    assert all(a is None for a in alphas[JUMP + 2:]), alphas
    assert "warp_blend_refused" in results[JUMP + 2].stats
    assert np.abs(_samples(results[JUMP + 2].warp) - _samples(results[-1].warp)).max() < 1e-6


# ----------------------------------------------------------------------------------
# a reused warp is valid for the frame's content
# ----------------------------------------------------------------------------------
SMALL = (100.0, 100.0, 120.0, 120.0)  # 20 px: a 3 px move keeps every edge within 1% of 320 px


@pytest.mark.parametrize("move, reused", [(0.5, True), (3.0, False)])
def test_a_reused_warp_is_refused_when_the_object_moved(move, reused):
    moved = tuple(v + move for v in SMALL)  # IoU 0.91 for 0.5 px, 0.57 for 3 px; centroid 0.7 / 4.2 px
    results = _run([_objects(SMALL)] * 2 + [_objects(moved)] * 2)
    kinds = [r.stats["warp"] for r in results]
    assert kinds[0] == "computed" and kinds[1] == "reused"
    assert (kinds[2] == "reused") == reused, kinds
    assert kinds[3] == "reused"  # the new warp, solved for the moved object, is kept again
    if not reused:  # the warp shown was solved for where the object is now
        assert results[2].warp is not results[1].warp


def test_a_warp_is_not_reused_for_another_set_of_objects():
    results = _run([_objects(A)] * 2 + [_objects(A, (250, 150, 290, 200))] * 4)
    kinds = [r.stats["warp"] for r in results]
    # the second object counts from its second detection (track_confirm=2)
    assert kinds[:2] == ["computed", "reused"] and kinds[3] != "reused", kinds


# ----------------------------------------------------------------------------------
# a failed warp or render: the crop alone, and the stream goes on
# ----------------------------------------------------------------------------------
def _failing_update(how: str, on_calls: set):
    real = WarpSolver.update
    calls = {"n": 0}

    def update(self, el_s, size_u, **kwargs):
        calls["n"] += 1
        if calls["n"] not in on_calls:
            return real(self, el_s, size_u, **kwargs)
        if how == "ok=False":
            res = real(self, el_s, size_u, **kwargs)
            why = "the warp failed on this frame (test); the crop is shown alone"
            return replace(res, ok=False, reason=why, fallback=why)
        raise {"LinAlgError": np.linalg.LinAlgError, "ValueError": ValueError,
               "ZeroDivisionError": ZeroDivisionError}[how]("boom in the test")

    return update


@pytest.mark.parametrize("how", ["ok=False", "LinAlgError", "ValueError", "ZeroDivisionError", "render"])
def test_a_failed_warp_gives_the_crop_and_the_stream_goes_on(monkeypatch, how):
    if how == "render":
        real_render = WarpRenderer.render
        calls = {"n": 0}

        def render(self, *args, **kwargs):
            calls["n"] += 1
            if calls["n"] in (3, 5):
                raise ValueError("dst: boom in the test")
            return real_render(self, *args, **kwargs)

        monkeypatch.setattr(WarpRenderer, "render", render)
    else:
        monkeypatch.setattr(WarpSolver, "update", _failing_update(how, {3, 5}))
    frame = _frame()
    engine = _engine([_objects(A)] * 8, warp_reuse=0.0)  # a solve (and a render) per frame
    results = [engine.update(frame) for _ in range(8)]
    assert len(results) == 8
    for k, r in enumerate(results):
        rec = stream_cli.frame_record(r)
        json.dumps(rec, allow_nan=False)
        assert r.image is not None and r.image.shape == (H, W, 3) and r.image.dtype == np.uint8
        if k in (2, 4):
            assert r.warp is None and r.stats["warp"] == "failed"
            assert np.array_equal(r.image, crop_alone(frame, r.crop, output_size(source_size((W, H), r.crop))))
            assert rec["warp"]["state"] == "failed" and rec["warp"]["fallback"] == rec["warp_failed"]
            assert "the crop is shown alone" in rec["warp_failed"] and rec["reason"] == rec["warp_failed"]
            assert rec["warp"]["max_anisotropy"] == 1.0 and rec["warp"]["stretched_share"] == 0.0
        else:
            assert r.warp is not None and r.stats["warp"] != "failed"
            assert rec["warp_failed"] is None and rec["reason"] is None and rec["warp"]["state"] != "failed"
    counts = [r.stats["warp_fallbacks"] for r in results]
    assert counts[2] == counts[1] + 1 and counts[4] == counts[3] + 1


def test_a_warp_after_a_failure_blends_in_from_the_crop(monkeypatch):
    monkeypatch.setattr(WarpSolver, "update", _failing_update("LinAlgError", {2}))
    results = _run([_objects(A)] * 6, warp_reuse=0.0)
    assert results[1].stats["warp"] == "failed"
    assert results[2].stats["warp"] == "computed" and results[2].stats["warp_blend"] is not None
    # the first blended frame is close to the crop alone: every sample near its place
    assert np.abs(_samples(results[2].warp) - _GRID).max() < 0.1 * np.abs(_samples(results[-1].warp) - _GRID).max()


# ----------------------------------------------------------------------------------
# the JSON lines and the summary
# ----------------------------------------------------------------------------------
def test_frame_record_has_a_warp_object_in_recompose_mode_and_null_in_hints_mode():
    results = _run([_objects(A)] * JUMP + [_objects(B)] * 4)
    for r in results:
        rec = stream_cli.frame_record(r)
        json.dumps(rec, allow_nan=False)
        w = rec["warp"]
        assert set(w) == WARP_KEYS and w["state"] in STATES and "warp_failed" in rec
        assert w["fallback"] is None or isinstance(w["fallback"], str)
        assert w["max_anisotropy"] is None or w["max_anisotropy"] >= 1.0 - 1e-9
        assert 0.0 <= w["stretched_share"] <= 1.0
        assert w["blend"] is None or 0.0 < w["blend"] <= 1.0
        d = r.warp.distortion
        assert w["max_anisotropy"] == pytest.approx(d.max_anisotropy) and w["stretched_share"] == d.stretched_share
    assert stream_cli.frame_record(results[JUMP])["warp"]["state"] == "blend"
    hints = StreamEngine(StreamConfig(crop=CropConfig(min_scale=1.0, top_k=2)),
                         detector=GivenElements([_objects(A)])).update(_frame())
    rec = stream_cli.frame_record(hints)
    assert rec["warp"] is None and rec["warp_failed"] is None and hints.warp is None


def test_video_summary_counts_the_fallbacks(tmp_path, capsys, monkeypatch):
    clip = tmp_path / "in.avi"
    w = cv2.VideoWriter(str(clip), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (W, H))
    frame = _frame()
    for _ in range(6):
        w.write(frame)
    w.release()
    monkeypatch.setattr(WarpSolver, "update", _failing_update("LinAlgError", {1, 2}))  # frames 0 and 1
    out, jl = tmp_path / "o.avi", tmp_path / "o.jsonl"
    code = main(["video", str(clip), "-o", str(out), "--mode", "recompose", "--jsonl", str(jl),
                 "--saliency", "spectral"])
    err = capsys.readouterr().err
    recs = [json.loads(line) for line in jl.read_text().splitlines()]
    assert code == 0 and len(recs) == 6
    n = sum(r["warp"]["fallback"] is not None for r in recs)
    assert n >= 2 and sum(r["warp"]["state"] == "failed" for r in recs) == 2
    assert f"{n} frames fell back to the crop alone" in err.splitlines()[-1], err


def test_a_warp_that_gives_way_to_the_crop_alone_blends_out():
    """When the next warp is not worth showing (its elements sit on their targets) the
    picture does not jump back to the crop alone: the shown warp blends out into it.
    (``min_gain`` 0.2: A's warp gains about 37 %, the object near its power point 9 %.)"""
    from engine.warp import WarpConfig

    on_target = (W / 3 - 12, H / 3 - 12, W / 3 + 12, H / 3 + 12)
    sets = [_objects(A)] * JUMP + [_objects(on_target)] * (JUMP + 16)
    res = _run(sets, warp=WarpConfig(min_gain=0.2))
    assert res[JUMP - 1].warp is not None and res[JUMP - 1].stats["warp_fallback"] is None  # warped before
    # while it blends out the picture is still warped: no fallback is reported until it ends
    partway = [r for r in res if r.stats["warp_blend"] is not None and r.stats["warp_blend"] < 1.0]
    assert len(partway) >= 6 and all(r.stats["warp_fallback"] is None for r in partway)
    assert all(r.stats["warp_fallback"] is not None for r in res[-5:])
    D = np.abs(_samples(res[JUMP - 1].warp) - _GRID * [1.0, 1.0]).max()  # how far the warp was from the crop
    assert D > 5.0, D
    steps = _steps(res)
    assert steps.max() <= 1.5 * D / 12 + 0.5, (steps.round(2), D)
    # it ends on the crop alone: every output point samples I_S where the crop alone does
    assert np.abs(_samples(res[-1].warp) - _GRID).max() < 1e-6
    assert np.array_equal(res[-1].image, crop_alone(_frame(), res[-1].crop, res[-1].image.shape[1::-1]))


def test_a_window_a_hair_outside_the_frame_is_warped_from_its_pixels():
    """A window at y = -3e-14 (floating arithmetic) covers rows 0.., not the last row:
    it once made an empty picture to resize, and the frame lost its warp."""
    from engine.pipeline import pixel_cover
    from engine.types import CropWindow

    assert pixel_cover(CropWindow(0.0, -2.8e-14, 300.0, 225.0), (W, H)) == (0, 0, 300, 225)
    assert pixel_cover(CropWindow(-1e-9, 10.0, W + 1e-9, 200.0), (W, H)) == (0, 10, W, 210)
    engine = _engine([_objects(A)])  # the stream's own solve, on that window
    out = engine.solve_warp(_frame(), _objects(A), CropWindow(0.0, -2.8e-14, 320.0, 240.0), (W, H), (W, H))
    assert out.ok and out.fallback is None


def test_solve_warp_needs_recompose_mode():
    from engine.types import CropWindow

    engine = StreamEngine(StreamConfig(mode="hints"), detector=GivenElements([_objects(A)]))
    with pytest.raises(ValueError, match="solve_warp needs mode='recompose'"):
        engine.solve_warp(_frame(), _objects(A), CropWindow(0.0, 0.0, 320.0, 240.0), (W, H), (W, H))


def test_the_reuse_overlap_is_the_configs():
    """warp_reuse_iou is the overlap a reused warp's objects need: the 0.5 px move
    (IoU 0.91) that keeps the warp at 0.9 is refused at 0.95."""
    moved = tuple(v + 0.5 for v in SMALL)
    for iou, reused in ((0.9, True), (0.95, False)):
        kinds = [r.stats["warp"] for r in _run([_objects(SMALL)] * 2 + [_objects(moved)] * 2, warp_reuse_iou=iou)]
        assert kinds[1] == "reused" and (kinds[2] == "reused") == reused, (iou, kinds)


def test_a_reused_warp_is_refused_when_the_object_grew_in_place():
    """Same centre, every side within the reuse tolerance, but the box grew (IoU 0.76):
    the warp solved for the smaller object does not fit this one."""
    cx, cy = (SMALL[0] + SMALL[2]) / 2, (SMALL[1] + SMALL[3]) / 2
    half = (SMALL[2] - SMALL[0]) / 2 * 1.15, (SMALL[3] - SMALL[1]) / 2 * 1.15
    grown = (cx - half[0], cy - half[1], cx + half[0], cy + half[1])
    results = _run([_objects(SMALL)] * 2 + [_objects(grown)] * 2)
    kinds = [r.stats["warp"] for r in results]
    assert kinds[1] == "reused" and kinds[2] != "reused", kinds
