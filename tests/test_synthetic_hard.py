"""The harder scene generator (issue 11): its truth checked against its pixels.

Each generated scene is rendered twice from the same seed, with and without its
subjects (``subjects=False``): the truth masks must be exactly where the two differ.
The traits the generator claims are measured on the pictures, not taken from it.
"""

from __future__ import annotations

import math
from contextlib import nullcontext
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from conftest import PHOTOS_DIR, load_tool
from engine.synthetic import HARD_FRAME_SIZES, SceneTruth, make_hard_scene, make_scene, paste_subjects

pytestmark = pytest.mark.slow  # the whole module (pytest -m "not slow" leaves it out)

PHOTOS = sorted(PHOTOS_DIR.glob("*.jpg"))
_ev = load_tool("eval_elements")
measure, evaluate_pasted, horizon_error = _ev.measure, _ev.evaluate_pasted, _ev.horizon_error

SEEDS = range(40)
SIZE_WH = (320, 240)


@pytest.fixture(scope="module")
def scenes():
    """(seed, frame, truth, the same frame without subjects) for 40 seeds."""
    out = []
    for seed in SEEDS:
        frame, truth = make_hard_scene(np.random.RandomState(seed), size_wh=SIZE_WH)
        bare, _ = make_hard_scene(np.random.RandomState(seed), size_wh=SIZE_WH, subjects=False)
        out.append((seed, frame, truth, bare))
    return out


def _extent(mask: np.ndarray) -> tuple[float, float, float, float]:
    ys, xs = np.nonzero(mask)
    return float(xs.min()), float(ys.min()), float(xs.max() + 1), float(ys.max() + 1)


def _difference(frame: np.ndarray, bare: np.ndarray) -> np.ndarray:
    """Per-pixel colour distance (RGB Euclidean) between two renders."""
    return np.linalg.norm(frame.astype(np.float64) - bare.astype(np.float64), axis=2)


def _touches_border(mask: np.ndarray) -> bool:
    return bool(mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())


def _check_masks_are_the_painted_pixels(frame, bare, truth, *, changed: float = 0.99) -> None:
    union = np.zeros(frame.shape[:2], bool)
    for m in truth.subject_masks:
        assert not (union & m).any(), "subject masks overlap"
        union |= m
    differs = (frame != bare).any(axis=2)
    assert not differs[~union].any(), "pixels outside every mask changed"
    for m in truth.subject_masks:
        assert differs[m].mean() >= changed, differs[m].mean()


def test_masks_are_exactly_the_painted_pixels(scenes):
    for seed, frame, truth, bare in scenes:
        _check_masks_are_the_painted_pixels(frame, bare, truth)


def test_boxes_are_the_masks_extents_and_the_main_one_comes_first(scenes):
    for seed, frame, truth, bare in scenes:
        assert truth.subject_bbox == truth.subject_boxes[0]
        assert truth.subject_mask is truth.subject_masks[0]
        assert len(truth.subject_boxes) == len(truth.subject_masks) in (1, 2, 3)
        for box, mask in zip(truth.subject_boxes, truth.subject_masks):
            assert mask.shape == frame.shape[:2] and mask.dtype == bool
            assert box == _extent(mask), seed


def test_main_subject_is_the_largest_and_the_most_visible(scenes):
    """Larger than twice any other, and its 75th-percentile colour difference from the
    background beats every other subject's."""
    for seed, frame, truth, bare in scenes:
        d = _difference(frame, bare)
        main_area = truth.subject_mask.sum()
        main_vis = np.percentile(d[truth.subject_mask], 75)
        assert main_area >= 0.02 * frame.shape[0] * frame.shape[1], seed
        for m in truth.subject_masks[1:]:
            assert m.sum() * 2 <= main_area, seed
            assert np.percentile(d[m], 75) < main_vis, seed


def test_same_seed_same_scene_other_seed_other_scene():
    a, ta = make_hard_scene(np.random.RandomState(5), size_wh=SIZE_WH)
    b, tb = make_hard_scene(np.random.RandomState(5), size_wh=SIZE_WH)
    c, _ = make_hard_scene(np.random.RandomState(6), size_wh=SIZE_WH)
    assert np.array_equal(a, b) and ta.subject_boxes == tb.subject_boxes and ta.traits == tb.traits
    assert all(np.array_equal(p, q) for p, q in zip(ta.subject_masks, tb.subject_masks))
    assert not np.array_equal(a, c)


def test_the_variety_knobs_all_occur(scenes):
    traits = [t.traits for _, _, t, _ in scenes]
    for name in ("striped", "textured", "shaded", "several", "touches_border", "touches_horizon", "low_contrast",
                 "person", "busy_background"):
        assert sum(name in t for t in traits) >= 2, name
    assert sum(len(t.subject_boxes) == 3 for _, _, t, _ in scenes) >= 2
    assert sum(len(t.subject_boxes) == 1 for _, _, t, _ in scenes) >= 5


def test_border_trait_is_the_mask_touching_the_frame(scenes):
    for seed, frame, truth, bare in scenes:
        assert ("touches_border" in truth.traits) == _touches_border(truth.subject_mask), seed


def test_horizon_trait_is_the_mask_meeting_the_horizon_line(scenes):
    """Touching: mask pixels on both sides of the true horizon line, or one within 1.5
    pixels of it; otherwise all on one side."""
    for seed, frame, truth, bare in scenes:
        H, W = truth.subject_mask.shape
        ys, xs = np.nonzero(truth.subject_mask)
        line = truth.horizon_y + (xs - W / 2) * math.tan(math.radians(truth.horizon_angle_deg))
        gap = ys - line
        if "touches_horizon" in truth.traits:
            assert (gap.min() < 0 < gap.max()) or np.abs(gap).min() <= 1.5, seed
        else:
            assert gap.min() > 0 or gap.max() <= 0, seed


def test_low_contrast_subjects_are_faint_but_visible_and_others_strong(scenes):
    """Median colour difference from the background under it: 20–65 when faint; the
    75th percentile at least 100 otherwise."""
    for seed, frame, truth, bare in scenes:
        d = _difference(frame, bare)[truth.subject_mask]
        if "low_contrast" in truth.traits:
            assert 20 <= np.median(d) <= 65, (seed, np.median(d))
        else:
            assert np.percentile(d, 75) >= 100, (seed, np.percentile(d, 75))


def test_low_contrast_subject_lies_on_one_side_of_a_calm_background(scenes):
    for seed, frame, truth, bare in scenes:
        if "low_contrast" not in truth.traits:
            continue
        assert "touches_horizon" not in truth.traits
        assert "busy_background" not in truth.traits


def _two_means(values: np.ndarray) -> tuple[float, float, float]:
    """1-D 2-means: (low centre, high centre, share of the smaller cluster)."""
    lo, hi = np.percentile(values, [10, 90])
    for _ in range(20):
        split = values > (lo + hi) / 2
        if split.all() or not split.any():
            break
        lo, hi = values[~split].mean(), values[split].mean()
    share = min(split.mean(), 1 - split.mean())
    return float(lo), float(hi), float(share)


def test_striped_subjects_hold_two_distinct_colours(scenes):
    """A strong striped subject (not a person, whose head and legs add colours) splits
    into two colour clusters at least 50 apart, the smaller holding a fifth of it."""
    checked = 0
    for seed, frame, truth, bare in scenes:
        if "striped" not in truth.traits or "low_contrast" in truth.traits or "person" in truth.traits:
            continue
        px = cv2.GaussianBlur(frame, (3, 3), 0)[truth.subject_mask].astype(np.float64)  # less noise
        px -= px.mean(0)
        axis = np.linalg.svd(px, full_matrices=False)[2][0]
        lo, hi, share = _two_means(px @ axis)
        assert hi - lo >= 50 and share >= 0.2, (seed, hi - lo, share)
        checked += 1
    assert checked >= 3


def test_frame_sizes_vary_and_include_640_by_480():
    assert (640, 480) in HARD_FRAME_SIZES
    shapes = {make_hard_scene(np.random.RandomState(s))[0].shape for s in range(10)}
    assert len(shapes) >= 3
    assert all((w, h) in HARD_FRAME_SIZES for h, w, _ in shapes)


def test_make_scene_truth_fills_the_subject_lists():
    """make_scene is unchanged; its truth lists its one subject and names no trait."""
    frame, truth = make_scene(np.random.RandomState(0), size_wh=(320, 240))
    assert truth.subject_boxes == (truth.subject_bbox,) and truth.subject_masks[0] is truth.subject_mask
    assert truth.traits == frozenset() and truth.horizon_y is not None


# ----------------------------------------------------------------------------------
# Subjects pasted on a photograph
# ----------------------------------------------------------------------------------

def _backdrop(seed: int, size_wh=(320, 240)) -> np.ndarray:
    """A photo stand-in: smooth colour gradients with grain."""
    W, H = size_wh
    rng = np.random.RandomState(seed)
    yy, xx = np.mgrid[0:H, 0:W] / max(W, H)
    img = np.stack([60 + 120 * xx, 90 + 80 * yy, 140 - 60 * xx * yy], -1) + rng.normal(0, 4, (H, W, 3))
    return np.clip(img, 0, 255).astype(np.uint8)


@pytest.mark.parametrize("seed", range(12))
def test_pasted_masks_are_exactly_the_changed_pixels(seed):
    photo = _backdrop(seed)
    frame, truth = paste_subjects(photo, np.random.RandomState(seed))
    assert frame.shape == photo.shape and truth.horizon_y is None and truth.horizon_angle_deg is None
    _check_masks_are_the_painted_pixels(frame, photo, truth)
    for box, mask in zip(truth.subject_boxes, truth.subject_masks):
        assert box == _extent(mask)
    for m in truth.subject_masks[1:]:
        assert m.sum() * 2 <= truth.subject_mask.sum()
    assert ("touches_border" in truth.traits) == _touches_border(truth.subject_mask)
    assert "pasted" in truth.traits


@pytest.mark.parametrize("seed", range(6))
def test_pasted_subject_is_fully_opaque_beyond_the_feather_band(seed):
    """The feather band is the outer 3 · feather pixels of each mask: deeper in, the
    feathered frame equals the hard-edged one (within a grey level)."""
    photo = _backdrop(100 + seed)
    feather = 1.5
    soft, truth = paste_subjects(photo, np.random.RandomState(seed), feather=feather)
    hard, truth0 = paste_subjects(photo, np.random.RandomState(seed), feather=0)
    assert truth.subject_boxes == truth0.subject_boxes
    r = math.ceil(3 * feather) + 1
    disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    for m in truth.subject_masks:
        deep = cv2.erode(m.astype(np.uint8), disk) > 0
        diff = np.abs(soft.astype(int) - hard.astype(int))
        assert diff[deep].max() <= 1
        band = m & ~deep
        assert diff[band].max() > 1  # the band really is blended


def test_pasted_frame_size_is_a_crop_of_the_photo():
    photo = _backdrop(7, (400, 300))
    frame, truth = paste_subjects(photo, np.random.RandomState(7), size_wh=(160, 200))
    bare, _ = paste_subjects(photo, np.random.RandomState(7), size_wh=(160, 200), subjects=False)
    assert frame.shape == (200, 160, 3) and truth.subject_mask.shape == (200, 160)
    _check_masks_are_the_painted_pixels(frame, bare, truth)


@pytest.mark.parametrize("kwargs, expectation", [
    (dict(), nullcontext()),
    (dict(background=np.zeros((40, 50), np.uint8)), nullcontext()),  # grey is accepted
    (dict(background=np.zeros((40, 50, 2), np.uint8)), pytest.raises(ValueError, match="background")),
    (dict(n_subjects=3), pytest.raises(ValueError, match="n_subjects")),
    (dict(feather=-1.0), pytest.raises(ValueError, match="feather")),
])
def test_paste_subjects_checks_its_arguments(kwargs, expectation):
    args = dict(background=_backdrop(0, (100, 80)))
    args.update(kwargs)
    with expectation:
        frame, truth = paste_subjects(args.pop("background"), np.random.RandomState(0), **args)
        assert frame.shape[:2] == truth.subject_mask.shape


@pytest.mark.skipif(not PHOTOS, reason="../shared/photos is not here")
@pytest.mark.parametrize("k", range(4))
def test_pasted_on_real_photos(k):
    """On the shared photos: only the masks change, and the main subject stands out
    (75th-percentile colour difference from the photo under it at least 60)."""
    photo = cv2.imread(str(PHOTOS[(5 * k) % len(PHOTOS)]))
    frame, truth = paste_subjects(photo, np.random.RandomState(k), size_wh=(320, 240))
    bare, _ = paste_subjects(photo, np.random.RandomState(k), size_wh=(320, 240), subjects=False)
    _check_masks_are_the_painted_pixels(frame, bare, truth, changed=0.98)
    assert np.percentile(_difference(frame, bare)[truth.subject_mask], 75) >= 60


# ----------------------------------------------------------------------------------
# The evaluation tool on scenes without a horizon
# ----------------------------------------------------------------------------------

def _fake_detector(boxes):
    objects = [SimpleNamespace(bbox=b) for b in boxes]
    elements = SimpleNamespace(objects=objects, lines=[])
    return SimpleNamespace(detect=lambda frame: SimpleNamespace(elements=elements))


def test_eval_skips_the_horizon_where_there_is_none():
    mask = np.zeros((20, 30), bool)
    mask[5:10, 4:12] = True
    truth = SceneTruth((4.0, 5.0, 12.0, 10.0), mask, None, None)
    assert horizon_error(SimpleNamespace(lines=[]), truth, 30, 20) is None
    frame = np.zeros((20, 30, 3), np.uint8)
    rows = measure(_fake_detector([(0.0, 0.0, 2.0, 2.0), (4.0, 5.0, 12.0, 10.0)]), [(frame, truth)])
    assert rows[0]["horizon"] is None and rows[0]["top"] == 0.0 and rows[0]["best"] == 1.0


def test_eval_pasted_without_photos_is_skipped(tmp_path):
    assert evaluate_pasted(3, photos_dir=tmp_path) is None


def test_eval_collects_the_misses_and_draws_each_on_a_sheet(tmp_path):
    """``--failures``: ``measure`` keeps exactly the scenes whose most salient object
    misses (IoU under 0.6), and each set with misses gets one sheet drawing them (the
    most salient object's outline cyan over the truth), a set without none."""
    mask = np.zeros((60, 80), bool)
    mask[10:40, 20:50] = True
    truth = SceneTruth((20.0, 10.0, 50.0, 40.0), mask, None, None)
    frame = np.full((60, 80, 3), 128, np.uint8)
    hit, miss = (20.0, 10.0, 50.0, 40.0), (60.0, 45.0, 78.0, 58.0)
    failures: list = []
    for box in (hit, miss, hit):
        det = _fake_detector([box])
        det.detect(frame).elements.objects[0].polygon = None  # drawn as its box
        measure(det, [(frame, truth)], failures)
    assert len(failures) == 1 and failures[0][2][0].bbox == miss
    written = _ev.write_failure_sheets({"hard": failures, "pasted": []}, tmp_path)
    assert written == [tmp_path / "hard_failures.png"] and not (tmp_path / "pasted_failures.png").exists()
    sheet = cv2.imread(str(written[0]))
    tile_w = 320
    assert sheet.shape == (tile_w + 40, 6 * (tile_w + 4), 3)  # one row of six tiles
    cyan = np.all(sheet == (255, 255, 0), axis=2)
    ys, xs = np.nonzero(cyan)
    k = tile_w / 80  # the miss's box, scaled to the tile
    assert xs.min() >= 60 * k - 2 and xs.max() <= 78 * k + 2 and ys.min() >= 45 * k - 2
