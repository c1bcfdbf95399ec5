"""engine.config: one frozen dataclass per concern; defaults as before the move; every
field refuses a bad value with a message that names it; the old import paths work."""

import dataclasses
import math
import re
from contextlib import nullcontext

import pytest

from engine.config import CoachConfig, CropConfig, DetectConfig, HeadShouldersConfig, WarpConfig
from engine.stream import SmoothingConfig, StreamConfig

# today's defaults, field by field (the values the engine ran with before engine.config)
DEFAULTS = {
    DetectConfig: dict(
        max_side=1024, object_side=128, min_object_area=0.003, opening=0.015, backdrop_share=0.05, levels=4,
        keep_ratio=0.25, enclosed_grow=False, max_objects=4, elongation=3.0, line_object_span=0.5,
        outline_tolerance=0.004, min_contrast=4, faces=True, face_side=320, face_min_side=28, face_saliency=0.95,
        head_share=0.5, shoulder_cover=0.3, lines=True, line_side=224, line_canny=(100.0, 200.0),
        min_line_length=0.15, max_lines=3),
    CropConfig: dict(
        min_scale=None, aspect_wh=None, top_k=2, distinct_iou=0.8, weights=(0.1, 0.1, 0.03, 0.01),
        size_peaks=(0.1, 0.56, 0.82), shortcuts=True, keep_margin=0.0, plane_margin=0.0, max_scale=1.0,
        exclusion=0.02, exclusion_scale=None, default_min_scale=0.5, view_width=None),
    WarpConfig: dict(
        edge_length=None, target_vertices=350, weights=(0.1, 0.1, 0.01), lam=1.0, mu=5.0, gain=60.0,
        background_saliency=0.1, object_stiffness=2000.0, mesh_reuse=0.03, rigid_objects=True, canny=True,
        max_anisotropy=1.19, scale_range=(0.8, 1.25), max_rotation=0.05, max_retarget=1.5, beta_weight=1.0,
        boundary_stiffness=1.0, protect_margin=0.02, protect_faces=True, straight_edges=12,
        max_object_anisotropy=1.05, min_gain=0.05, eps=1e-3, bound_margin=0.1, max_iter=4000),
    CoachConfig: dict(
        reach=0.25, max_zoom=1.5, keep_margin=0.05, area_doubt=0.08, area_samples=4, good_enter=85.0, good_leave=75.0,
        energy_floor=2e-3, edge_touch=0.01, step_back=1.2, searches=3, block_frames=15, block_share=0.05,
        unblock_move=0.03, top_k=2, unseen_share=0.15, cut_frames=3),
    HeadShouldersConfig: dict(
        head_side=0.25, head_top=0.8, chin=0.15, neck=0.25, shoulder_drop=0.3, shoulder_side=1.5, body_depth=1.5),
}

NAN, INF = float("nan"), float("inf")

# (config, field, bad value): each must raise ValueError naming the field
BAD = [
    *[(DetectConfig, f, v) for f in ("max_side", "object_side", "face_side", "line_side")
      for v in (15, 64.0, True, "x")],
    *[(DetectConfig, f, v) for f in ("max_objects", "max_lines") for v in (-1, 2.0, None)],
    (DetectConfig, "levels", 0), (DetectConfig, "levels", 2.5),
    *[(DetectConfig, "backdrop_share", v) for v in (0.0, 1.5, NAN, "0.1")],
    *[(DetectConfig, "keep_ratio", v) for v in (-0.1, 1.1, NAN)],
    *[(DetectConfig, "min_object_area", v) for v in (-0.01, 1.5, INF, None)],
    *[(DetectConfig, "opening", v) for v in (-0.01, 0.6, NAN)],
    *[(DetectConfig, "elongation", v) for v in (0.5, INF, "3")],
    *[(DetectConfig, "line_object_span", v) for v in (-0.1, 2.5, NAN)],
    *[(DetectConfig, "outline_tolerance", v) for v in (-0.001, 0.2, NAN)],
    *[(DetectConfig, "min_contrast", v) for v in (-1, 256, 4.0)],
    *[(DetectConfig, "face_min_side", v) for v in (0, 28.0, None)],
    *[(DetectConfig, "face_saliency", v) for v in (-0.1, 1.5, NAN)],
    *[(DetectConfig, "head_share", v) for v in (0.0, 1.5, NAN)],
    *[(DetectConfig, "shoulder_cover", v) for v in (0.0, 1.5, NAN)],
    *[(DetectConfig, "line_canny", v) for v in ((100.0,), (100.0, 200.0, 300.0), (-1.0, 200.0), (100.0, NAN), 100.0,
                                                 ("a", "b"))],
    *[(DetectConfig, "min_line_length", v) for v in (-0.1, 1.5, NAN)],
    *[(DetectConfig, f, v) for f in ("enclosed_grow", "faces", "lines") for v in (1, "yes", None)],
    *[(CropConfig, "min_scale", v) for v in (0.0, 1.5, NAN, "0.5")],
    *[(CropConfig, "default_min_scale", v) for v in (0.0, 1.5, NAN, None)],
    *[(CropConfig, "max_scale", v) for v in (0.0, 1.01, NAN, None)],
    *[(CropConfig, "aspect_wh", v) for v in ((16,), (16, 0), (16, NAN), (100, 1), ("16", "9"))],
    *[(CropConfig, "top_k", v) for v in (-1, 2.0, True)],
    *[(CropConfig, "distinct_iou", v) for v in (0.0, 1.5, NAN, "0.8")],
    *[(CropConfig, "weights", v) for v in ((0.1, 0.1, 0.03), (0.1, 0.1, 0.03, -0.01), (0.1, 0.1, 0.03, NAN),
                                           (0.1, 0.1, 0.03, "x"))],
    *[(CropConfig, "size_peaks", v) for v in ((0.1, 0.5), (0.5, 0.4, 0.8), (0.0, 0.5, 0.8), (0.1, 0.5, 1.5))],
    *[(CropConfig, "keep_margin", v) for v in (-0.01, 0.5, NAN, "0.1")],
    *[(CropConfig, "plane_margin", v) for v in (-0.01, 0.5, NAN)],
    *[(CropConfig, "exclusion", v) for v in (-0.01, NAN, "0.02")],
    *[(CropConfig, "exclusion_scale", v) for v in (0.0, -1.0, INF)],
    *[(CropConfig, "shortcuts", v) for v in (1, None)],
    *[(CropConfig, "view_width", v) for v in (0.0, -1.0, INF, NAN, "640")],
    *[(WarpConfig, f, v) for f in ("lam", "mu", "gain", "beta_weight", "boundary_stiffness", "eps")
      for v in (0.0, -1.0, NAN, INF)],
    *[(WarpConfig, "background_saliency", v) for v in (-0.1, 1.5)],
    *[(WarpConfig, "target_vertices", v) for v in (15, 200_000, NAN)],
    *[(WarpConfig, "weights", v) for v in ((0.1, 0.1), (0.1, -0.1, 0.01), (0.1, NAN, 0.01))],
    *[(WarpConfig, "object_stiffness", v) for v in (-1.0, NAN)],
    *[(WarpConfig, "mesh_reuse", v) for v in (-0.01, 1.5)],
    *[(WarpConfig, "max_anisotropy", v) for v in (1.0, 2.5)],
    *[(WarpConfig, "scale_range", v) for v in ((0.8,), (1.0, 1.25), (0.8, 1.0), (NAN, 1.25))],
    *[(WarpConfig, f, v) for f in ("max_rotation", "protect_margin") for v in (-0.01, 0.5)],
    (WarpConfig, "min_gain", 1.0), *[(WarpConfig, "max_object_anisotropy", v) for v in (0.99, 2.5)], (WarpConfig, "max_retarget", 0.5), (WarpConfig, "bound_margin", 0.95),
    *[(WarpConfig, "straight_edges", v) for v in (-1, 12.0)],
    *[(WarpConfig, "max_iter", v) for v in (0, 4000.0)],
    *[(WarpConfig, f, v) for f in ("rigid_objects", "canny", "protect_faces") for v in (1, None)],
    *[(CoachConfig, "reach", v) for v in (-0.1, 2.5, NAN)],
    *[(CoachConfig, "max_zoom", v) for v in (0.5, 11.0)],
    *[(CoachConfig, "keep_margin", v) for v in (-0.01, 0.3)],
    *[(CoachConfig, "area_doubt", v) for v in (-0.01, 0.9)],
    *[(CoachConfig, "area_samples", v) for v in (1, 8.0, True)],
    *[(CoachConfig, f, v) for f in ("good_enter", "good_leave") for v in (-1.0, 101.0)],
    (CoachConfig, "energy_floor", 2.0), (CoachConfig, "edge_touch", 0.3), (CoachConfig, "step_back", 3.0),
    (CoachConfig, "block_share", 1.5), (CoachConfig, "unblock_move", 1.5),
    *[(CoachConfig, f, v) for f in ("searches", "block_frames") for v in (0, 2.0)],
    *[(CoachConfig, "top_k", v) for v in (-1, 2.0)],
    *[(CoachConfig, "unseen_share", v) for v in (-0.1, 1.5, NAN)],
    *[(CoachConfig, "cut_frames", v) for v in (0, 2.0, True)],
    *[(HeadShouldersConfig, f, v) for f in ("head_side", "head_top", "neck", "shoulder_drop")
      for v in (-0.1, 2.5, NAN, "0.3")],
    *[(HeadShouldersConfig, "chin", v) for v in (-0.1, 1.5, NAN)],
    *[(HeadShouldersConfig, "shoulder_side", v) for v in (0.7, 11.0, NAN)],  # narrower than the head
    *[(HeadShouldersConfig, "body_depth", v) for v in (0.5, 11.0, NAN)],  # above the shoulders' corners
    *[(StreamConfig, "warp_reuse_iou", v) for v in (0.0, 1.1, NAN, "0.9")],
    *[(SmoothingConfig, "min_width", v) for v in (0.0, 1.5, NAN, None)],
]


@pytest.mark.parametrize("cls", list(DEFAULTS), ids=lambda c: c.__name__)
def test_defaults_are_todays(cls):
    got = {f.name: getattr(cls(), f.name) for f in dataclasses.fields(cls)}
    assert got == DEFAULTS[cls]
    assert [type(v) for v in got.values()] == [type(v) for v in DEFAULTS[cls].values()]


@pytest.mark.parametrize("cls", list(DEFAULTS), ids=lambda c: c.__name__)
def test_every_field_is_documented(cls):
    doc = cls.__doc__
    params = doc[doc.index("Parameters\n    ----------"):]
    named = {n.strip() for line in re.findall(r"^    (\w[\w, ]*) : ", params, re.M) for n in line.split(",")}
    assert {f.name for f in dataclasses.fields(cls)} <= named


@pytest.mark.parametrize("cls", list(DEFAULTS), ids=lambda c: c.__name__)
def test_configs_are_frozen_and_refuse_unknown_keys(cls):
    cfg = cls()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.top_k = 1
    with pytest.raises(TypeError):
        cls(no_such_field=1)


@pytest.mark.parametrize("cls, name, value", BAD, ids=lambda v: repr(v) if not isinstance(v, type) else v.__name__)
def test_a_bad_value_is_refused_naming_its_field(cls, name, value):
    with pytest.raises(ValueError, match=name):
        cls(**{name: value})


@pytest.mark.parametrize("cls, options, expectation", [
    (DetectConfig, dict(faces=False, lines=False, face_saliency=1.0, min_contrast=0), nullcontext()),
    (DetectConfig, dict(line_canny=(50, 150), elongation=1.0), nullcontext()),
    (CropConfig, dict(min_scale=1.0, aspect_wh=(16, 9), top_k=0, exclusion=None), nullcontext()),
    (CropConfig, dict(default_min_scale=0.3, exclusion_scale=1000.0), nullcontext()),
    (WarpConfig, dict(edge_length=28, max_iter=1, straight_edges=0), nullcontext()),
    (WarpConfig, dict(edge_length=0.5), pytest.raises(ValueError, match="edge_length")),
    (CoachConfig, dict(good_enter=50, good_leave=60), pytest.raises(ValueError, match="good_leave")),
    (CoachConfig, dict(reach=0.5, step_back=2.0, top_k=0), nullcontext()),
    (HeadShouldersConfig, dict(head_side=0.5, shoulder_side=1.0, neck=1.0, shoulder_drop=0.5, body_depth=1.5),
     nullcontext()),
    (HeadShouldersConfig, dict(head_side=0.6, shoulder_side=1.0), pytest.raises(ValueError, match="shoulder_side")),
    (StreamConfig, dict(warp_reuse_iou=1.0), nullcontext()),
    (SmoothingConfig, dict(min_width=1.0), nullcontext()),
])
def test_edge_values(cls, options, expectation):
    with expectation:
        cfg = cls(**options)
        assert all(getattr(cfg, k) == v for k, v in options.items())


def test_the_old_import_paths_give_the_same_classes():
    import engine
    import engine.coach
    import engine.crop
    import engine.detect
    import engine.warp

    assert engine.detect.DetectConfig is engine.DetectConfig is DetectConfig
    assert engine.crop.CropConfig is engine.CropConfig is CropConfig
    assert engine.warp.WarpConfig is engine.WarpConfig is WarpConfig
    assert engine.coach.CoachConfig is CoachConfig
    assert engine.crop.MAX_ASPECT == 20.0
    assert {"DetectConfig", "CropConfig", "WarpConfig"} <= set(engine.__all__)


def test_tunables_reach_the_stages():
    """A moved threshold is read from the config: a stricter contrast floor calls a
    low-contrast frame uniform, and a larger default min_scale widens the narrowest
    window."""
    import numpy as np

    from engine.crop import effective_min_scale
    from engine.detect import ElementDetector
    from engine.elements import Elements

    frame = np.full((60, 80, 3), 100, np.uint8)
    frame[20:40, 30:50] = 110
    res = ElementDetector(lambda f: np.zeros(f.shape[:2], np.float32), DetectConfig(min_contrast=20)).detect(frame)
    assert res.reason == "the frame is uniform: nothing stands out"
    el = Elements(640, 480)
    assert effective_min_scale(el, CropConfig()) == 0.5
    assert effective_min_scale(el, CropConfig(default_min_scale=0.8)) == 0.8
    assert effective_min_scale(el, CropConfig(min_scale=0.3, default_min_scale=0.8)) == 0.3
    assert WarpConfig().edge_for(640, 480) == math.sqrt(640 * 480 / (0.866 * 350))  # about 32 px


def test_the_head_and_shoulders_are_the_configs():
    """The element stage, the crop and the warp share one model of a person, and its
    proportions shape the region."""
    import numpy as np

    from engine.config import HEAD_SHOULDERS
    from engine.warp_inputs import head_and_shoulders, head_box

    face = (100, 60, 140, 110)  # 40 x 50
    assert head_and_shoulders.__defaults__ == (HEAD_SHOULDERS,) and head_box.__defaults__ == (HEAD_SHOULDERS,)
    poly = head_and_shoulders(face, (400, 400))
    assert poly[:, 1].max() == 110 + 0.15 * 50 + 1.5 * 50 and poly[:, 0].max() == 120 + 1.5 * 40
    deep = head_and_shoulders(face, (400, 400), HeadShouldersConfig(body_depth=2.5, shoulder_side=2.0))
    assert deep[:, 1].max() == 110 + 0.15 * 50 + 2.5 * 50 and deep[:, 0].max() == 120 + 2.0 * 40
    assert np.array_equal(deep[:2], poly[:2])  # the same head
    assert head_box(face, HeadShouldersConfig(head_top=1.0, chin=0.0)) == (90.0, 10.0, 150.0, 110.0)
