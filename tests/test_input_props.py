"""Property-based tests of the readers (issue 8): whatever a file holds, reading it ends
in a value or in the project's own error, never in an internal error.

- the elements reader on arbitrary JSON: huge and non-finite numbers, deep nesting,
  wrong types, and element-shaped objects with extreme values;
- the picture reader on arbitrary dtypes, shapes and channel counts, written by
  OpenCV's own encoders, plus truncated files.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from adapters.files import InputError, read_elements, read_image
from engine import Elements
from engine.elements import MAX_LINES, MAX_OBJECTS, ElementsError

pytestmark = pytest.mark.slow  # the whole module (pytest -m "not slow" leaves it out)

_SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

# --------------------------------------------------------------------------------------
# elements JSON
# --------------------------------------------------------------------------------------
_extreme = st.sampled_from([0, -0.0, 1e-320, 1e-300, 1e20, 1e200, 1e308, -1e308, 10**30, 10**400, -(10**400),
                            2**63, -(2**63) - 1, 0.5, 1.0, 640, 480, 1e9])
_number = st.one_of(st.integers(-10**6, 10**6), st.floats(allow_nan=False, allow_infinity=False), _extreme)
_scalar = st.one_of(st.none(), st.booleans(), _number, st.text(max_size=8))
_any_json = st.recursive(_scalar, lambda kids: st.one_of(st.lists(kids, max_size=5),
                                                         st.dictionaries(st.text(max_size=6), kids, max_size=5)),
                         max_leaves=30)
_point = st.lists(_number, min_size=0, max_size=3)
_object = st.one_of(
    st.fixed_dictionaries({"bbox": st.lists(_number, min_size=0, max_size=5)},
                          optional={"saliency": st.one_of(_number, _scalar)}),
    st.fixed_dictionaries({"polygon": st.lists(_point, max_size=8)}, optional={"saliency": _number}),
    st.fixed_dictionaries({"mask": st.fixed_dictionaries({
        "origin": st.lists(_number, min_size=2, max_size=2),
        "size": st.lists(st.one_of(st.integers(-2, 40), _extreme), min_size=2, max_size=2),
        "rle": st.lists(st.one_of(st.integers(-1, 2000), _extreme), max_size=6)})}),
    _any_json,
)
_line = st.one_of(st.fixed_dictionaries({"p0": _point, "p1": _point}, optional={"saliency": _number}), _any_json)
_elements = st.fixed_dictionaries(
    {"width": st.one_of(_number, _scalar), "height": st.one_of(_number, _scalar)},
    optional={"objects": st.one_of(st.lists(_object, max_size=4), _any_json),
              "lines": st.one_of(st.lists(_line, max_size=4), _any_json),
              "min_scale": st.one_of(_number, _scalar)})


def _strict_json(value) -> str:
    # Python's json writes NaN/Infinity and reads them back; real files may hold them too
    return json.dumps(value)


@pytest.fixture(scope="module")
def scratch():
    with tempfile.TemporaryDirectory() as d:
        yield Path(d)


def _read_text(scratch: Path, text: str):
    p = scratch / "el.json"
    p.write_text(text, encoding="utf-8")
    try:
        return read_elements(p)
    except InputError as e:
        msg = str(e)
        assert msg.startswith(str(p)) and "\n" not in msg, msg  # one line, naming the file
        return None


@settings(max_examples=600, **_SETTINGS)
@given(data=st.one_of(_elements, _any_json))
def test_elements_reader_on_arbitrary_json(scratch, data):
    got = _read_text(scratch, _strict_json(data))
    if got is not None:
        # what was accepted is what the engine promises: finite, inside the frame, in limits
        assert isinstance(got, Elements)
        assert math.isfinite(got.width) and math.isfinite(got.height) and got.width > 0 and got.height > 0
        assert len(got.objects) <= MAX_OBJECTS and len(got.lines) <= MAX_LINES
        for o in got.objects:
            assert o.area > 0 and all(math.isfinite(v) for v in (*o.centroid, *o.bbox))
            x0, y0, x1, y1 = o.bbox
            assert -1e-6 <= x0 < x1 <= got.width + 1e-6 and -1e-6 <= y0 < y1 <= got.height + 1e-6
            assert o.bbox[0] <= o.centroid[0] <= o.bbox[2] and o.bbox[1] <= o.centroid[1] <= o.bbox[3]
        # and it survives its own round trip
        assert Elements.from_dict(json.loads(json.dumps(got.to_dict()))).to_dict() == got.to_dict()


@settings(max_examples=200, **_SETTINGS)
@given(text=st.one_of(st.text(max_size=40), st.binary(max_size=40).map(lambda b: b.decode("latin-1")),
                      st.integers(1, 200_000).map(lambda n: "[" * n + "]" * n),
                      st.integers(1, 5000).map(lambda n: '{"width": ' + "9" * n + ', "height": 10}')))
def test_elements_reader_on_arbitrary_text(scratch, text):
    got = _read_text(scratch, text)
    assert got is None or isinstance(got, Elements)


@settings(max_examples=200, **_SETTINGS)
@given(points=st.lists(st.tuples(st.integers(0, 20), st.integers(0, 20)), min_size=3, max_size=9))
def test_accepted_polygons_have_their_true_area(points):
    """A polygon is accepted only when its shoelace area is its real area: compare with
    the area a fine raster of it covers (OpenCV fills it; even-odd would differ)."""
    pts = np.asarray(points, np.float64)
    try:
        from engine import SalientObject

        o = SalientObject.from_polygon(pts)
    except ElementsError:
        return
    # even-odd rule raster (independent of the shoelace formula) at 8x
    k = 8
    ys, xs = np.mgrid[0:20 * k, 0:20 * k]
    px, py = (xs + 0.5) / k, (ys + 0.5) / k
    inside = np.zeros(px.shape, bool)
    q = np.roll(pts, -1, 0)
    for (x0, y0), (x1, y1) in zip(pts, q):
        if y0 == y1:
            continue
        hit = ((y0 <= py) & (py < y1)) | ((y1 <= py) & (py < y0))
        xc = x0 + (py - y0) * (x1 - x0) / (y1 - y0)
        inside ^= hit & (px < xc)
    raster_area = inside.sum() / (k * k)
    perimeter = float(np.hypot(*(q - pts).T).sum())
    assert abs(raster_area - o.area) <= perimeter / k + 1e-9  # within the raster's edge error


# --------------------------------------------------------------------------------------
# pictures
# --------------------------------------------------------------------------------------
_DTYPES = [np.uint8, np.uint16, np.int8, np.int16, np.int32, np.float32, np.float64]
_SUFFIX_DTYPES = {".png": (np.uint8, np.uint16), ".jpg": (np.uint8,), ".bmp": (np.uint8,),
                  ".tif": tuple(_DTYPES), ".webp": (np.uint8,), ".ppm": (np.uint8, np.uint16)}


@st.composite
def _picture(draw):
    suffix = draw(st.sampled_from(sorted(_SUFFIX_DTYPES)))
    dtype = draw(st.sampled_from(_SUFFIX_DTYPES[suffix]))
    h, w = draw(st.integers(1, 24)), draw(st.integers(1, 24))
    channels = draw(st.sampled_from([None, 1, 3, 4]))
    shape = (h, w) if channels is None else (h, w, channels)
    kind = draw(st.sampled_from(["random", "const", "extreme", "nan"]))
    rng = np.random.RandomState(draw(st.integers(0, 2**31 - 1)))
    if np.issubdtype(dtype, np.integer):
        info = np.iinfo(dtype)
        lo, hi = (info.min, info.max) if kind == "extreme" else (max(info.min, -300), min(info.max, 300))
        a = rng.randint(lo, int(hi) + 1, size=shape, dtype=np.int64).astype(dtype)
    else:
        scale = {"random": 1.0, "const": 0.0, "extreme": 1e30, "nan": 1.0}[kind]
        a = (rng.randn(*shape) * scale).astype(dtype)
        if kind == "nan":
            a.flat[rng.randint(a.size)] = rng.choice([np.nan, np.inf, -np.inf])
    if kind == "const":
        a[...] = a.flat[0]
    truncate = draw(st.sampled_from([None, None, None, 0.5, 0.9]))
    return suffix, a, truncate


@settings(max_examples=400, **_SETTINGS)
@given(case=_picture())
def test_picture_reader_on_any_depth_shape_and_channels(scratch, case):
    suffix, a, truncate = case
    p = scratch / f"pic{suffix}"
    try:
        ok = cv2.imwrite(str(p), a)
    except cv2.error:
        ok = False
    assume(ok)  # a combination this encoder refuses is no file to read
    if truncate:
        data = p.read_bytes()
        p.write_bytes(data[: max(1, int(len(data) * truncate))])
    try:
        img = read_image(p)
    except InputError as e:
        assert str(e).startswith(str(p)) and "\n" not in str(e)
        return
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert img.shape[:2] == a.shape[:2]
    finite = a if not np.issubdtype(a.dtype, np.floating) else a[np.isfinite(a)]
    assume(finite.size == a.size)
    if a.dtype == np.uint8 and suffix in (".png", ".bmp", ".tif", ".ppm") and a.ndim == 2:
        assert np.array_equal(img[..., 0], a)  # lossless 8-bit grey comes back exact


def test_picture_reader_refuses_what_is_no_regular_file(tmp_path):
    fifo = tmp_path / "pipe.png"
    os.mkfifo(fifo)
    for path, says in ((fifo, "FIFO"), ("/dev/zero", "device"), (tmp_path, "directory"),
                       (tmp_path / "missing.png", "no such file")):
        with pytest.raises(InputError, match=says):
            read_image(path)
        with pytest.raises(InputError, match=says):
            read_elements(path)


@pytest.mark.parametrize("dtype, values, expect", [
    (np.float32, [0.0, 0.5, 1.0], [0, 128, 255]),  # floats in [0, 1]
    (np.float32, [0.0, 127.0, 255.0], [0, 127, 255]),  # floats on the 8-bit scale
    (np.int16, [0, 100, 255], [0, 100, 255]),  # small non-negative ints as 8-bit values
    (np.int16, [-1000, 0, 1000], [0, 128, 255]),  # signed: stretched min to max
    (np.int32, [0, 32896, 65535], [0, 128, 255]),  # the 16-bit range
])
def test_picture_depths_are_mapped_by_their_range(tmp_path, dtype, values, expect):
    a = np.tile(np.asarray(values, dtype), (4, 1))
    p = tmp_path / "d.tif"
    assert cv2.imwrite(str(p), a)
    img = read_image(p)
    assert np.abs(img[0, :, 0].astype(int) - expect).max() <= 1
