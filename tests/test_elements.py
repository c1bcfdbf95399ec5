"""Visual elements (§4.2–4.3) against independent references: the JSON schema and its
exact round trip, shape moments (OpenCV's moments, a point-in-polygon raster, pixel
counts), the 15° rule, and bad input naming its field.

No expected value here is produced by the code under test: moments come from
``cv2.moments``, a raster written below or closed forms; kinds come from the angle a
line was built at.
"""

from __future__ import annotations

import json
import math
from contextlib import contextmanager, nullcontext

import cv2
import numpy as np
import pytest

from engine import Elements, ElementsError, FeatureLine, LineKind, SalientObject, line_kind
from engine.synthetic import random_elements

SEED = 2376609660


def _json_trip(d: dict) -> dict:
    # allow_nan=False: the schema must never need JSON's non-standard NaN/Infinity
    return json.loads(json.dumps(d, allow_nan=False))


def _random_mask(rng: np.random.RandomState) -> tuple[np.ndarray, tuple[int, int]]:
    """A random mask of one of four kinds, and an origin; never empty."""
    h, w = (int(v) for v in rng.randint(1, 60, 2))
    kind = rng.randint(4)
    if kind == 0:  # salt: scattered pixels
        m = rng.rand(h, w) < rng.uniform(0.02, 0.6)
    elif kind == 1:  # an ellipse blob
        yy, xx = np.mgrid[:h, :w]
        cy, cx = rng.uniform(0, h), rng.uniform(0, w)
        m = ((yy + 0.5 - cy) / max(h / 3, 1)) ** 2 + ((xx + 0.5 - cx) / max(w / 3, 1)) ** 2 <= 1
    elif kind == 2:  # full: its run-length code starts with an empty run of zeros
        m = np.ones((h, w), bool)
    else:  # one pixel
        m = np.zeros((h, w), bool)
        m[rng.randint(h), rng.randint(w)] = True
    if not m.any():
        m[rng.randint(h), rng.randint(w)] = True
    origin = (int(rng.randint(0, 40)), int(rng.randint(0, 40)))
    return m, origin


def _star_polygon(rng: np.random.RandomState, center, radius, n) -> np.ndarray:
    """A simple (star-shaped) polygon; vertices are float32-exact so OpenCV sees them unrounded."""
    angles = np.sort(rng.uniform(0, 2 * np.pi, n))
    while np.diff(np.concatenate([angles, [angles[0] + 2 * np.pi]])).max() >= np.pi:
        angles = np.sort(rng.uniform(0, 2 * np.pi, n))  # keep the centre inside
    r = radius * rng.uniform(0.4, 1.0, n)
    pts = np.stack([center[0] + r * np.cos(angles), center[1] + r * np.sin(angles)], -1)
    return pts.astype(np.float32).astype(np.float64)


def _inside_even_odd(points_xy: np.ndarray, qx: np.ndarray, qy: np.ndarray) -> np.ndarray:
    """Crossing-number point-in-polygon test (independent of the shoelace formula)."""
    inside = np.zeros(qx.shape, bool)
    n = len(points_xy)
    for i in range(n):
        x0, y0 = points_xy[i]
        x1, y1 = points_xy[(i + 1) % n]
        if y0 == y1:
            continue
        straddle = (y0 > qy) != (y1 > qy)
        x_cross = x0 + (qy - y0) * (x1 - x0) / (y1 - y0)
        inside ^= straddle & (qx < x_cross)
    return inside


# ----------------------------------------------------------------------------------
# JSON round trip
# ----------------------------------------------------------------------------------
def _assert_same_elements(a: Elements, b: Elements) -> None:
    assert (a.width, a.height, a.min_scale) == (b.width, b.height, b.min_scale)
    assert len(a.objects) == len(b.objects) and len(a.lines) == len(b.lines)
    for oa, ob in zip(a.objects, b.objects):
        assert oa.shape == ob.shape
        assert oa.area == ob.area
        assert oa.centroid == ob.centroid
        assert oa.bbox == ob.bbox
        assert oa.saliency == ob.saliency
    for la, lb in zip(a.lines, b.lines):
        assert (la.p0, la.p1, la.saliency, la.kind) == (lb.p0, lb.p1, lb.saliency, lb.kind)


@pytest.mark.parametrize("seed", range(60))
def test_json_round_trip_random_elements(seed):
    el = random_elements(np.random.RandomState(seed))
    d = el.to_dict()
    back = Elements.from_dict(_json_trip(d))
    assert back.to_dict() == d
    _assert_same_elements(el, back)
    # and a second trip changes nothing either
    assert Elements.from_dict(_json_trip(back.to_dict())).to_dict() == d


@pytest.mark.parametrize("seed", range(20))
def test_json_round_trip_mask_objects(seed):
    """Masks keep their pixels, origin, box, area and saliency through JSON.

    The centroid is compared to 1e-12 here; exact equality is
    test_json_round_trip_mask_centroid_exact (a known bug).
    """
    rng = np.random.RandomState(SEED + seed)
    objects, masks = [], []
    for _ in range(5):
        m, origin = _random_mask(rng)
        masks.append((m, origin))
        objects.append(SalientObject.from_mask(m, float(rng.uniform(0, 1)), origin_xy=origin))
    el = Elements(120, 110, objects=tuple(objects))
    d = el.to_dict()
    back = Elements.from_dict(_json_trip(d))
    for (m, (ox, oy)), o, ob, od in zip(masks, el.objects, back.objects, d["objects"]):
        # decode the run lengths here, independently of the reader
        runs = od["mask"]["rle"]
        w, h = od["mask"]["size"]
        flat = np.concatenate([np.full(r, i % 2 == 1) for i, r in enumerate(runs)]) if runs else np.zeros(0, bool)
        decoded = flat.reshape(h, w)
        rows, cols = np.nonzero(m)
        tight = m[rows.min():rows.max() + 1, cols.min():cols.max() + 1]
        np.testing.assert_array_equal(decoded, tight)
        assert od["mask"]["origin"] == [ox + cols.min(), oy + rows.min()]
        np.testing.assert_array_equal(ob.mask, tight)
        assert (ob.shape, ob.area, ob.bbox, ob.saliency) == (o.shape, o.area, o.bbox, o.saliency)
        np.testing.assert_allclose(ob.centroid, o.centroid, rtol=0, atol=1e-12)
    # after one trip the form is canonical: every further trip is exact
    d1 = back.to_dict()
    assert Elements.from_dict(_json_trip(d1)).to_dict() == d1


def test_json_round_trip_mask_centroid_exact():
    cases = [(np.array([[0, 1, 0, 1, 1]], bool), (0, 0)),
             (np.array([[0, 1, 1], [0, 0, 1]], bool), (5, 6))]  # the mask of test_hand_written_schema
    rng = np.random.RandomState(SEED)
    cases += [_random_mask(rng) for _ in range(300)]
    for m, origin in cases:
        el = Elements(120, 110, objects=(SalientObject.from_mask(m, origin_xy=origin),))
        d = el.to_dict()
        assert Elements.from_dict(_json_trip(d)).to_dict() == d, (m.astype(int).tolist(), origin)


def test_hand_written_schema_reads_back():
    text = """
    {"width": 640, "height": 480, "min_scale": 0.5, "label": "street",
     "objects": [
        {"bbox": [10, 20, 110, 220]},
        {"polygon": [[300, 100], [400, 100], [350, 200]], "saliency": 0.25, "label": "roof"},
        {"mask": {"origin": [5, 6], "size": [3, 2], "rle": [1, 2, 2, 1]}, "saliency": 0}
     ],
     "lines": [{"p0": [0, 400], "p1": [640, 410]},
               {"p0": [100, 0], "p1": [110, 300], "saliency": 0.5}]}
    """
    el = Elements.from_dict(json.loads(text))
    assert (el.width, el.height, el.min_scale) == (640.0, 480.0, 0.5)
    box, tri, mobj = el.objects
    assert box.shape == "bbox" and box.saliency == 1.0
    assert box.area == 100 * 200 and box.centroid == (60.0, 120.0) and box.bbox == (10, 20, 110, 220)
    assert tri.shape == "polygon" and tri.saliency == 0.25
    assert tri.area == pytest.approx(0.5 * 100 * 100)
    assert tri.centroid == pytest.approx((350.0, 400.0 / 3.0))
    assert tri.bbox == (300, 100, 400, 200)
    # rle [1, 2, 2, 1] over 3x2, row-major from a run of zeros: [[0, 1, 1], [0, 0, 1]]
    assert mobj.shape == "mask" and mobj.saliency == 0.0 and mobj.area == 3.0
    assert mobj.centroid == pytest.approx((5 + (1.5 + 2.5 + 2.5) / 3, 6 + (0.5 + 0.5 + 1.5) / 3))
    assert mobj.bbox == (6.0, 6.0, 8.0, 8.0)
    h, v = el.lines
    assert h.saliency == 1.0 and h.kind is LineKind.HORIZONTAL
    assert h.midpoint == (320.0, 405.0) and h.length == pytest.approx(math.hypot(640, 10))
    assert v.saliency == 0.5 and v.kind is LineKind.VERTICAL
    # unknown fields survive, on the frame and on an object
    d = el.to_dict()
    assert d["label"] == "street" and d["objects"][1]["label"] == "roof"
    # what is written reads back to the same thing (the mask's centroid only to 1e-12:
    # see test_json_round_trip_mask_centroid_exact)
    d2 = Elements.from_dict(_json_trip(d)).to_dict()
    assert d2["objects"][2].pop("centroid") == pytest.approx(d["objects"][2].pop("centroid"), abs=1e-12)
    assert d2 == d
    assert d["objects"][0]["bbox"] == [10, 20, 110, 220] and d["objects"][0]["saliency"] == 1.0
    assert d["lines"][0]["kind"] == "horizontal" and d["lines"][1]["kind"] == "vertical"


def test_reader_recomputes_derived_fields():
    """``area`` and ``centroid`` in the input are derived: wrong values are not trusted."""
    d = {"width": 100, "height": 100,
         "objects": [{"bbox": [0, 0, 10, 20], "area": 5, "centroid": [90, 90]}]}
    o = Elements.from_dict(d).objects[0]
    assert o.area == 200.0 and o.centroid == (5.0, 10.0)


# ----------------------------------------------------------------------------------
# Geometry
# ----------------------------------------------------------------------------------
@pytest.mark.parametrize("seed", range(10))
def test_rectangle_polygon_equals_bbox_object(seed):
    rng = np.random.RandomState(SEED + seed)
    x0, y0 = rng.uniform(0, 300, 2)
    x1, y1 = x0 + rng.uniform(0.5, 200), y0 + rng.uniform(0.5, 200)
    box = SalientObject.from_bbox((x0, y0, x1, y1))
    for start in range(4):  # any starting vertex, either orientation
        corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
        corners = corners[start:] + corners[:start]
        for pts in (corners, corners[::-1]):
            poly = SalientObject.from_polygon(pts)
            assert poly.area == pytest.approx((x1 - x0) * (y1 - y0), rel=1e-12)
            assert poly.centroid == pytest.approx(box.centroid, rel=1e-12)
            assert poly.bbox == box.bbox


@pytest.mark.parametrize("seed", range(10))
def test_triangle_centroid_is_vertex_mean(seed):
    rng = np.random.RandomState(SEED + seed)
    pts = rng.uniform(0, 500, (3, 2))
    (ax, ay), (bx, by), (cx, cy) = pts
    area = abs((bx - ax) * (cy - ay) - (cx - ax) * (by - ay)) / 2
    o = SalientObject.from_polygon(pts)
    assert o.area == pytest.approx(area, rel=1e-9)
    assert o.centroid == pytest.approx(tuple(pts.mean(0)), rel=1e-9)
    assert o.bbox == (pts[:, 0].min(), pts[:, 1].min(), pts[:, 0].max(), pts[:, 1].max())


@pytest.mark.parametrize("seed", range(12))
def test_random_polygon_against_opencv_moments(seed):
    rng = np.random.RandomState(SEED + seed)
    pts = _star_polygon(rng, rng.uniform(100, 400, 2), rng.uniform(5, 90), rng.randint(3, 15))
    m = cv2.moments(pts.astype(np.float32))
    o = SalientObject.from_polygon(pts)
    assert o.area == pytest.approx(m["m00"], rel=1e-9)
    assert o.centroid == pytest.approx((m["m10"] / m["m00"], m["m01"] / m["m00"]), rel=1e-9)
    assert o.area == pytest.approx(abs(cv2.contourArea(pts.astype(np.float32))), rel=1e-6)


@pytest.mark.parametrize("seed", range(5))
def test_random_polygon_against_raster(seed):
    """Area and mass centre of the set of sample points inside the polygon."""
    rng = np.random.RandomState(SEED + 100 + seed)
    pts = _star_polygon(rng, (60.0, 50.0), rng.uniform(15, 40), rng.randint(3, 12))
    step = 0.125
    xs = np.arange(pts[:, 0].min() - 1, pts[:, 0].max() + 1, step) + step / 2
    ys = np.arange(pts[:, 1].min() - 1, pts[:, 1].max() + 1, step) + step / 2
    qx, qy = np.meshgrid(xs, ys)
    inside = _inside_even_odd(pts, qx, qy)
    area = inside.sum() * step * step
    perimeter = np.linalg.norm(pts - np.roll(pts, -1, 0), axis=1).sum()
    o = SalientObject.from_polygon(pts)
    assert abs(o.area - area) <= perimeter * step  # the boundary band bounds the error
    assert o.centroid == pytest.approx((qx[inside].mean(), qy[inside].mean()), abs=step)


@pytest.mark.parametrize("seed", range(10))
def test_polygon_orientation_and_start_do_not_matter(seed):
    rng = np.random.RandomState(SEED + 200 + seed)
    pts = _star_polygon(rng, (200.0, 200.0), 80.0, rng.randint(3, 12))
    poly = SalientObject.from_polygon(pts)  # angles rising: clockwise on screen (y down)
    reverse = SalientObject.from_polygon(pts[::-1])
    shifted = SalientObject.from_polygon(np.roll(pts, rng.randint(1, len(pts)), 0))
    for other in (reverse, shifted):
        assert other.area == pytest.approx(poly.area, rel=1e-12)
        assert other.centroid == pytest.approx(poly.centroid, rel=1e-12)
        assert other.bbox == poly.bbox
    assert poly.area > 0


@pytest.mark.parametrize("seed", range(20))
def test_mask_moments(seed):
    rng = np.random.RandomState(SEED + 300 + seed)
    m, (ox, oy) = _random_mask(rng)
    o = SalientObject.from_mask(m, origin_xy=(ox, oy))
    centres = [(c + 0.5 + ox, r + 0.5 + oy) for r in range(m.shape[0]) for c in range(m.shape[1]) if m[r, c]]
    assert o.area == len(centres)
    assert o.centroid == pytest.approx(tuple(np.mean(centres, axis=0)), rel=1e-12)
    rs = [r for r in range(m.shape[0]) if m[r].any()]
    cs = [c for c in range(m.shape[1]) if m[:, c].any()]
    assert o.bbox == (ox + cs[0], oy + rs[0], ox + cs[-1] + 1, oy + rs[-1] + 1)


def test_filled_rectangle_mask_equals_bbox_object():
    m = np.zeros((30, 40), np.uint8)  # any dtype: non-zero is inside
    m[7:19, 11:36] = 255
    o = SalientObject.from_mask(m, origin_xy=(100, 50))
    box = SalientObject.from_bbox((111, 57, 136, 69))
    assert (o.area, o.bbox) == (box.area, box.bbox)
    assert o.centroid == pytest.approx(box.centroid, rel=1e-12)


# ----------------------------------------------------------------------------------
# The 15° rule
# ----------------------------------------------------------------------------------
def _expected_kind(angle_deg: float) -> LineKind:
    """The rule, from the angle a line was built at (any direction)."""
    a = abs(math.remainder(angle_deg, 180.0))  # angle to the x-axis in [0, 90]
    if a < 15.0:
        return LineKind.HORIZONTAL
    if 90.0 - a < 15.0:
        return LineKind.VERTICAL
    return LineKind.DIAGONAL


def _segment(angle_deg, p0=(320.0, 240.0), length=200.0):
    t = math.radians(angle_deg)
    return p0, (p0[0] + length * math.cos(t), p0[1] + length * math.sin(t))


# directions that fold onto the same angle to the axes: negative, mirrored, reversed
_DIRECTIONS = {"as is": lambda a: a, "negative": lambda a: -a, "mirrored": lambda a: 180.0 - a,
               "reversed": lambda a: 180.0 + a}


@pytest.mark.parametrize("direction", list(_DIRECTIONS))
@pytest.mark.parametrize("angle, kind", [
    (0.0, LineKind.HORIZONTAL),
    (14.9, LineKind.HORIZONTAL),
    (15.1, LineKind.DIAGONAL),
    (30.0, LineKind.DIAGONAL),
    (45.0, LineKind.DIAGONAL),
    (60.0, LineKind.DIAGONAL),
    (74.9, LineKind.DIAGONAL),
    (75.1, LineKind.VERTICAL),
    (90.0, LineKind.VERTICAL),
])
def test_line_kind_15_degree_rule(angle, kind, direction):
    assert _expected_kind(angle) is kind  # the table agrees with the rule
    p0, p1 = _segment(_DIRECTIONS[direction](angle))
    assert line_kind(p0, p1) is kind
    assert line_kind(p1, p0) is kind  # end points swapped
    ln = FeatureLine.from_points(p0, p1)
    assert ln.kind is kind and ln.to_dict()["kind"] == kind.value


@pytest.mark.parametrize("p0, p1, kind", [
    # tan 15° = 0.26795: 267/1000 is under 15°, 268/1000 over it
    ((0, 0), (1000, 267), LineKind.HORIZONTAL),
    ((0, 0), (1000, 268), LineKind.DIAGONAL),
    ((1000, 267), (0, 0), LineKind.HORIZONTAL),
    ((0, 267), (1000, 0), LineKind.HORIZONTAL),
    ((0, 0), (267, 1000), LineKind.VERTICAL),
    ((0, 0), (268, 1000), LineKind.DIAGONAL),
    ((267, 0), (0, 1000), LineKind.VERTICAL),
    ((0, 0), (5, 0), LineKind.HORIZONTAL),
    ((0, 5), (0, 0), LineKind.VERTICAL),
])
def test_line_kind_either_side_of_15_degrees_exact_coordinates(p0, p1, kind):
    assert line_kind(p0, p1) is kind


@pytest.mark.parametrize("seed", range(5))
def test_line_kind_symmetries(seed):
    """Mirroring keeps the kind; swapping x and y swaps horizontal and vertical."""
    rng = np.random.RandomState(SEED + 400 + seed)
    swap = {LineKind.HORIZONTAL: LineKind.VERTICAL, LineKind.VERTICAL: LineKind.HORIZONTAL,
            LineKind.DIAGONAL: LineKind.DIAGONAL}
    for _ in range(200):
        angle = rng.uniform(0, 360)
        if min(abs(math.remainder(angle - b, 180.0)) for b in (15, 75, 105, 165)) < 1e-6:
            continue  # the exact boundary is test_line_kind_exactly_15_degrees_is_diagonal
        (x0, y0), (x1, y1) = _segment(angle, length=rng.uniform(2, 500))
        k = line_kind((x0, y0), (x1, y1))
        assert k is _expected_kind(angle)
        assert line_kind((-x0, y0), (-x1, y1)) is k
        assert line_kind((x0, -y0), (x1, -y1)) is k
        assert line_kind((y0, x0), (y1, x1)) is swap[k]


@pytest.mark.parametrize("angle", [15.0, 75.0])
def test_line_kind_exactly_15_degrees_is_diagonal(angle):
    got = {}
    for name, fold in _DIRECTIONS.items():
        for length in (1.0, 10.0, 100.0, 200.0):
            p0, p1 = _segment(fold(angle), p0=(0.0, 0.0), length=length)
            got[(name, length)] = line_kind(p0, p1)
            got[(name + ", x and y swapped", length)] = line_kind(p0[::-1], p1[::-1])
    wrong = {k: v.value for k, v in got.items() if v is not LineKind.DIAGONAL}
    assert not wrong


@pytest.mark.parametrize("p0, p1, sign", [
    ((10, 10), (110, 90), +1),  # top-left to bottom-right (y down)
    ((110, 90), (10, 10), +1),  # the same segment, reversed
    ((10, 90), (110, 10), -1),  # bottom-left to top-right
    ((110, 10), (10, 90), -1),
    ((300, 400), (340, 460), +1),  # steeper, still dy/dx > 0
    ((300, 460), (340, 400), -1),
])
def test_slope_sign_in_image_coordinates(p0, p1, sign):
    ln = FeatureLine.from_points(p0, p1)
    assert ln.slope_sign == sign
    assert ln.kind is LineKind.DIAGONAL


# ----------------------------------------------------------------------------------
# Bad input names its field
# ----------------------------------------------------------------------------------
@contextmanager
def raises_field(*fields):
    """Expect ElementsError whose ``field`` is one of ``fields``."""
    with pytest.raises(ElementsError) as info:
        yield info
    assert info.value.field in fields, f"field {info.value.field!r}, expected one of {fields}"
    assert isinstance(info.value, ValueError)


def _doc(**changes):
    """A valid document with some keys replaced (None removes a key)."""
    d = {"width": 640, "height": 480, "min_scale": 0.5,
         "objects": [{"bbox": [100, 100, 200, 180], "saliency": 0.8},
                     {"polygon": [[300, 200], [400, 220], [350, 300]], "saliency": 0.5}],
         "lines": [{"p0": [0, 400], "p1": [640, 410], "saliency": 0.7}]}
    for key, value in changes.items():
        if value is None:
            d.pop(key)
        else:
            d[key] = value
    return d


def _obj(**o):
    return _doc(objects=[o])


def _line(**ln):
    return _doc(lines=[ln])


_NAN = json.loads("NaN")
_INF = json.loads("Infinity")


@pytest.mark.parametrize("doc, expectation", [
    # valid documents, including values on the edges of their ranges
    (_doc(), nullcontext()),
    (_doc(min_scale=None, lines=None), nullcontext()),
    (_obj(bbox=[0, 0, 640, 480]), nullcontext()),  # the whole frame
    (_obj(bbox=[1, 2, 3, 4], saliency=0), nullcontext()),
    (_obj(bbox=[1, 2, 3, 4], saliency=1), nullcontext()),
    (_obj(polygon=[[0, 0], [640, 0], [640, 480]]), nullcontext()),
    (_obj(mask={"origin": [637, 478], "size": [3, 2], "rle": [0, 6]}), nullcontext()),
    (_line(p0=[0, 480], p1=[640, 480]), nullcontext()),  # along the bottom edge
    (_doc(min_scale=1), nullcontext()),
    # frame
    (_doc(width=None), raises_field("width")),
    (_doc(height=None), raises_field("height")),
    (_doc(width="640"), raises_field("width")),
    (_doc(width=True), raises_field("width")),
    (_doc(width=0), raises_field("width")),
    (_doc(height=-480), raises_field("height")),
    (_doc(width=_NAN), raises_field("width")),
    (_doc(height=_INF), raises_field("height")),
    (json.loads('{"width": NaN, "height": 480}'), raises_field("width")),
    (_doc(min_scale=0), raises_field("min_scale")),
    (_doc(min_scale=1.5), raises_field("min_scale")),
    (_doc(min_scale=_NAN), raises_field("min_scale")),
    (_doc(min_scale="0.5"), raises_field("min_scale")),
    (_doc(objects={"bbox": [1, 2, 3, 4]}), raises_field("objects")),
    (_doc(objects="none"), raises_field("objects")),
    (_doc(lines={}), raises_field("lines")),
    (_doc(objects=[[1, 2, 3, 4]]), raises_field("objects[0]")),
    (_doc(objects=[{"saliency": 1}]), raises_field("objects[0]")),  # no shape
    # saliency
    (_obj(bbox=[1, 2, 3, 4], saliency=True), raises_field("objects[0].saliency")),
    (_obj(bbox=[1, 2, 3, 4], saliency="0.5"), raises_field("objects[0].saliency")),
    (_obj(bbox=[1, 2, 3, 4], saliency=None), raises_field("objects[0].saliency")),
    (_obj(bbox=[1, 2, 3, 4], saliency=-0.01), raises_field("objects[0].saliency")),
    (_obj(bbox=[1, 2, 3, 4], saliency=1.01), raises_field("objects[0].saliency")),
    (_obj(bbox=[1, 2, 3, 4], saliency=_NAN), raises_field("objects[0].saliency")),
    (_obj(bbox=[1, 2, 3, 4], saliency=_INF), raises_field("objects[0].saliency")),
    (_line(p0=[0, 0], p1=[10, 10], saliency=False), raises_field("lines[0].saliency")),
    (_line(p0=[0, 0], p1=[10, 10], saliency=2), raises_field("lines[0].saliency")),
    # boxes
    (_obj(bbox=[100, 100, 100, 200]), raises_field("objects[0].bbox")),  # x1 == x0
    (_obj(bbox=[100, 100, 90, 200]), raises_field("objects[0].bbox")),  # x1 < x0
    (_obj(bbox=[100, 200, 150, 200]), raises_field("objects[0].bbox")),  # y1 == y0
    (_obj(bbox=[1, 2, 3]), raises_field("objects[0].bbox")),
    (_obj(bbox="1 2 3 4"), raises_field("objects[0].bbox")),
    (_obj(bbox=[1, 2, _NAN, 4]), raises_field("objects[0].bbox", "objects[0].bbox[2]")),
    (_obj(bbox=[1, 2, 3, _INF]), raises_field("objects[0].bbox", "objects[0].bbox[3]")),
    (_obj(bbox=[1, "2", 3, 4]), raises_field("objects[0].bbox", "objects[0].bbox[1]")),
    # polygons
    (_obj(polygon=[[0, 0], [10, 10], [20, 20]]), raises_field("objects[0].polygon")),  # collinear
    (_obj(polygon=[[0, 0], [10, 10], [20, 20], [5, 5]]), raises_field("objects[0].polygon")),
    (_obj(polygon=[[5, 5], [5, 5], [5, 5]]), raises_field("objects[0].polygon")),
    (_obj(polygon=[[0, 0], [10, 10]]), raises_field("objects[0].polygon")),  # < 3 points
    (_obj(polygon=[[0, 0]]), raises_field("objects[0].polygon")),
    (_obj(polygon=[]), raises_field("objects[0].polygon")),
    (_obj(polygon="0,0 1,0 1,1"), raises_field("objects[0].polygon")),
    (_obj(polygon=[[0, 0], [10, 0, 1], [10, 10]]), raises_field("objects[0].polygon", "objects[0].polygon[1]")),
    (_obj(polygon=[[0, 0], [_NAN, 0], [10, 10]]),
     raises_field("objects[0].polygon", "objects[0].polygon[1]", "objects[0].polygon[1][0]")),
    (_obj(polygon=[[0, 0], [10, 0], [10, _INF]]),
     raises_field("objects[0].polygon", "objects[0].polygon[2]", "objects[0].polygon[2][1]")),
    # outside the frame [0, 640] x [0, 480]; the second object is the bad one
    (_doc(objects=[{"bbox": [1, 2, 3, 4]}, {"bbox": [600, 10, 650, 50]}]),
     raises_field("objects[1]", "objects[1].bbox")),
    (_obj(bbox=[-1, 10, 50, 50]), raises_field("objects[0]", "objects[0].bbox")),
    (_obj(bbox=[10, 10, 50, 480.5]), raises_field("objects[0]", "objects[0].bbox")),
    (_obj(polygon=[[10, 10], [50, 10], [30, 481]]), raises_field("objects[0]", "objects[0].polygon")),
    (_obj(mask={"origin": [638, 0], "size": [3, 1], "rle": [0, 3]}), raises_field("objects[0]", "objects[0].mask")),
    (_line(p0=[10, 10], p1=[641, 10]), raises_field("lines[0].p1", "lines[0]")),
    (_line(p0=[10, -0.5], p1=[100, 10]), raises_field("lines[0].p0", "lines[0]")),
    # lines
    (_line(p0=[10, 10], p1=[10, 10]), raises_field("lines[0].p1", "lines[0]")),  # zero length
    (_line(p1=[10, 10]), raises_field("lines[0].p0")),
    (_line(p0=[10, 10]), raises_field("lines[0].p1")),
    (_doc(lines=[[0, 0, 10, 10]]), raises_field("lines[0]")),
    pytest.param(_line(p0=[_NAN, 10], p1=[100, 10]), raises_field("lines[0].p0", "lines[0].p0[0]"),
                 id="line-p0-nan"),
    pytest.param(_line(p0=[0, 10], p1=[100, _INF]), raises_field("lines[0].p1", "lines[0].p1[1]"),
                 id="line-p1-inf"),
    pytest.param(_line(p0=[1, 2, 3], p1=[100, 10]), raises_field("lines[0].p0"),
                 id="line-p0-three-coordinates"),
    pytest.param(_line(p0="1,2", p1=[100, 10]), raises_field("lines[0].p0"),
                 id="line-p0-string"),
    # masks
    (_obj(mask={"origin": [0, 0], "size": [2, 2], "rle": [1, 2]}), raises_field("objects[0].mask.rle")),  # 3 != 4
    (_obj(mask={"origin": [0, 0], "size": [2, 2], "rle": [1, 2, 2]}), raises_field("objects[0].mask.rle")),  # 5 != 4
    (_obj(mask={"origin": [0, 0], "size": [2, 2], "rle": [2, -1, 3]}), raises_field("objects[0].mask.rle")),
    (_obj(mask={"origin": [0, 0], "size": [2, 2], "rle": [1.5, 2.5]}), raises_field("objects[0].mask.rle")),
    (_obj(mask={"origin": [0, 0], "size": [2, 2], "rle": [4]}), raises_field("objects[0].mask")),  # empty
    (_obj(mask={"origin": [0, 0], "size": [2, 2]}), raises_field("objects[0].mask")),
    (_obj(mask={"origin": [0, 0], "size": [0, 2], "rle": []}), raises_field("objects[0].mask", "objects[0].mask.size")),
    (_obj(mask={"origin": [0.5, 0], "size": [2, 2], "rle": [0, 4]}),
     raises_field("objects[0].mask", "objects[0].mask.origin")),
    pytest.param(_obj(mask={"origin": [0, 0], "size": [_NAN, 2], "rle": [0, 4]}),
                 raises_field("objects[0].mask", "objects[0].mask.size", "objects[0].mask.size[0]"),
                 id="mask-size-nan"),
])
def test_from_dict_bad_input_names_field(doc, expectation):
    with expectation:
        el = Elements.from_dict(doc)
        assert isinstance(el, Elements)


@pytest.mark.parametrize("make, expectation", [
    (lambda: SalientObject.from_bbox((1, 2, 3, 4)), nullcontext()),
    (lambda: SalientObject.from_bbox((3, 2, 1, 4)), raises_field("bbox")),
    pytest.param(lambda: SalientObject.from_bbox((1, 2, 3)), raises_field("bbox"), id="bbox-three-values"),
    (lambda: SalientObject.from_bbox((1, 2, 3, 4), saliency=True), raises_field("saliency")),
    (lambda: SalientObject.from_polygon([(0, 0), (1, 1), (2, 2)]), raises_field("polygon")),
    (lambda: SalientObject.from_polygon(np.zeros((2, 2))), raises_field("polygon")),
    (lambda: SalientObject.from_mask(np.zeros((4, 4), bool)), raises_field("mask")),
    (lambda: SalientObject.from_mask(np.ones((2, 2, 2), bool)), raises_field("mask")),
    (lambda: FeatureLine.from_points((5, 5), (5, 5)), raises_field("p1")),
    (lambda: FeatureLine.from_points((0, 0), (5, 5), saliency=1.5), raises_field("saliency")),
    pytest.param(lambda: FeatureLine.from_points((math.nan, 0), (5, 5)), raises_field("p0", "p0[0]"),
                 id="point-nan"),
    (lambda: Elements(640, 480, objects=[1]), raises_field("objects[0]")),
    (lambda: Elements(640, 480, lines=[SalientObject.from_bbox((1, 2, 3, 4))]), raises_field("lines[0]")),
    (lambda: Elements(640, 480, objects=[SalientObject.from_bbox((1, 2, 3, 4)),
                                         SalientObject.from_bbox((630, 2, 650, 4))]),
     raises_field("objects[1]", "objects[1].bbox")),
    (lambda: Elements(640, 480, lines=[FeatureLine.from_points((0, 0), (700, 5))]),
     raises_field("lines[0].p1", "lines[0]")),
    (lambda: Elements(math.inf, 480), raises_field("width")),
])
def test_constructors_bad_input_names_field(make, expectation):
    with expectation:
        make()


def test_elements_error_survives_pickling():
    """A worker process's error (eval_coach --jobs, recompose batch) reaches its parent
    whole, field and message kept, not as a pickling failure."""
    import pickle

    from engine.elements import ElementsError

    e = pickle.loads(pickle.dumps(ElementsError("lines[0].p0", "lies outside the frame")))
    assert isinstance(e, ElementsError) and e.field == "lines[0].p0" and str(e) == "lines[0].p0: lies outside the frame"
