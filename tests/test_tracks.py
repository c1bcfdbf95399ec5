"""Tests for engine.tracks: element identities across frames."""

from contextlib import nullcontext

import numpy as np
import pytest

from engine import Elements, FeatureLine, SalientObject
from engine.stream import StreamConfig
from engine.tracks import Tracks

W, H = 200, 150
NOW = {"track_confirm": 1, "track_hold": 0}  # every element reported at once, a lost one dropped


def _objects(*boxes):
    return Elements(W, H, objects=tuple(SalientObject.from_bbox(b, 1.0) for b in boxes))


def _lines(*ends):
    return Elements(W, H, lines=tuple(FeatureLine(p0, p1, 1.0) for p0, p1 in ends))


def _ids(el):
    return [e.extra["id"] for e in (*el.objects, *el.lines)]


def test_an_object_keeps_its_id_when_the_camera_moves_it():
    tracks = Tracks()
    assert _ids(tracks.assign(_objects((20, 20, 60, 60)))) == [0]
    tracks.shift(np.array([30.0, 0.0]))  # no overlap with the old box, but it moved with the camera
    assert _ids(tracks.assign(_objects((50, 20, 90, 60)))) == [0]


@pytest.mark.parametrize("config, same", [
    (StreamConfig(**NOW), False),  # IoU 0.25, centroids 0.12 W apart: a new object
    (StreamConfig(**NOW, track_iou=0.2), True),
    (StreamConfig(**NOW, track_distance=0.13), True),
])
def test_the_object_thresholds_are_the_configs(config, same):
    tracks = Tracks(config)
    tracks.assign(_objects((20, 20, 60, 60)))
    got = _ids(tracks.assign(_objects((44, 20, 84, 60))))
    assert got == ([0] if same else [1])


@pytest.mark.parametrize("config, same", [
    (StreamConfig(**NOW), False),  # 10 degrees apart
    (StreamConfig(**NOW, track_angle_deg=12.0), True),
])
def test_the_line_angle_threshold_is_the_configs(config, same):
    tracks = Tracks(config)
    tracks.assign(_lines(((20.0, 75.0), (180.0, 75.0))))
    t = np.tan(np.radians(10.0)) * 80
    got = tracks.assign(_lines(((20.0, 75.0 - t), (180.0, 75.0 + t))))
    assert _ids(got) == ([0] if same else [1])


def test_a_line_offset_beyond_the_threshold_is_a_new_line():
    tracks = Tracks(StreamConfig(**NOW))
    tracks.assign(_lines(((20.0, 70.0), (180.0, 70.0))))
    assert _ids(tracks.assign(_lines(((20.0, 75.0), (180.0, 75.0))))) == [0]  # 0.025 W off
    assert _ids(tracks.assign(_lines(((20.0, 85.0), (180.0, 85.0))))) == [1]  # 0.05 W: a new line


def test_a_new_element_counts_once_confirmed_and_a_lost_one_is_held():
    tracks = Tracks(StreamConfig(track_confirm=2, track_hold=1))
    assert _ids(tracks.assign(_objects((20, 20, 60, 60)))) == [0]  # right after a reset: at once
    assert _ids(tracks.assign(_objects((20, 20, 60, 60), (120, 80, 160, 120)))) == [0]
    assert sorted(_ids(tracks.assign(_objects((20, 20, 60, 60), (120, 80, 160, 120))))) == [0, 1]
    assert sorted(_ids(tracks.assign(_objects((120, 80, 160, 120))))) == [0, 1]  # 0 held one detection
    assert _ids(tracks.assign(_objects((120, 80, 160, 120)))) == [1]


@pytest.mark.parametrize("field, value, expectation", [
    ("track_iou", 0.3, nullcontext()),
    ("track_iou", 0.0, pytest.raises(ValueError, match="track_iou")),
    ("track_iou", 1.5, pytest.raises(ValueError, match="track_iou")),
    ("track_distance", -0.1, pytest.raises(ValueError, match="track_distance")),
    ("track_angle_deg", 0.0, pytest.raises(ValueError, match="track_angle_deg")),
    ("track_angle_deg", float("nan"), pytest.raises(ValueError, match="track_angle_deg")),
    ("track_offset", "0.04", pytest.raises(ValueError, match="track_offset")),
    ("track_along", 2.0, pytest.raises(ValueError, match="track_along")),
])
def test_the_tracking_fields_are_checked(field, value, expectation):
    with expectation:
        StreamConfig(**{field: value})


def test_the_defaults_are_the_former_constants():
    c = StreamConfig()
    assert (c.track_iou, c.track_distance, c.track_angle_deg, c.track_offset, c.track_along) == (
        0.3, 0.06, 8.0, 0.04, 0.3)
