"""Rendering I_U (§6): the backward map and ``cv2.remap``, on one core.

Output 640×480 and 1024×768 (3-channel uint8, I_S of the same size), meshes of ~300 and
~600 vertices (quality Delaunay meshes of the frame, like M_S; the mean edge length is
recorded in ``extra_info``), warped by a smooth zoom plus jitter (like M_U):

- ``cold``: a new WarpRenderer per call: the map is built, converted and used once;
- ``warm``: one renderer, the same mesh every call: one remap on the cached maps;
- ``stream``: one renderer, ``dst`` moved a little every call, so the map is rebuilt
  every frame: the per-frame cost of a live warp;
- ``stream-window``: as ``stream``, sampling a 1280×960 input through a crop window
  that also moves every frame (no intermediate I_S);
- ``*-float`` (1024×768, ~600 vertices): ``fixed_point=False``, remap on the float map
  (exact bilinear weights) instead of OpenCV's fixed-point maps.

OpenCV runs single-threaded here (``cv2.setNumThreads(1)``), as the budget is per core.
Run::

    python -m pytest benchmarks/bench_render.py --benchmark-enable \\
        --benchmark-columns=median,mean,min,max,rounds -q

Target: median <= 10 ms at 1024×768 with ~600 vertices, cold and stream.
"""

from __future__ import annotations

import itertools

import cv2
import numpy as np
import pytest
import triangle

from engine.render import WarpRenderer

ROUNDS = 60
WARMUP_ROUNDS = 3
N_SEQUENCE = 64  # distinct meshes (and windows) cycled through in the stream cases


@pytest.fixture(autouse=True)
def one_thread():
    n = cv2.getNumThreads()
    cv2.setNumThreads(1)
    yield
    cv2.setNumThreads(n)


def make_mesh(size_wh, n_vertices):
    """A quality Delaunay mesh of [0, W] × [0, H] with about ``n_vertices`` vertices."""
    W, H = size_wh
    corners = np.array([[0, 0], [W, 0], [W, H], [0, H]], float)
    segments = np.array([[0, 1], [1, 2], [2, 3], [3, 0]])
    area = W * H / (1.2 * n_vertices)  # quality refinement adds ~60% to W·H / (2·area)
    out = triangle.triangulate({"vertices": corners, "segments": segments}, f"pqa{area:.3f}Q")
    v, tri = out["vertices"], out["triangles"].astype(np.int64)
    # Steiner points on the boundary lie on it only up to rounding: put them on it
    for axis, side in ((0, W), (1, H)):
        v[np.isclose(v[:, axis], 0.0, atol=1e-6), axis] = 0.0
        v[np.isclose(v[:, axis], side, atol=1e-6), axis] = side
    return v, tri


def mean_edge(v, tri):
    e = np.concatenate([v[tri[:, 0]] - v[tri[:, 1]], v[tri[:, 1]] - v[tri[:, 2]], v[tri[:, 2]] - v[tri[:, 0]]])
    return float(np.hypot(e[:, 0], e[:, 1]).mean())


def warp(rng, v, tri, size_wh, jitter=2.0):
    """A fold-free M_U: a smooth zoom and jittered interior vertices."""
    W, H = size_wh
    u = v / size_wh
    d = (u + 0.12 * np.sin(np.pi * u) * np.sin(np.pi * u[:, ::-1]) * (0.5 - u)) * size_wh
    inner = (v[:, 0] > 0) & (v[:, 0] < W) & (v[:, 1] > 0) & (v[:, 1] < H)
    d[inner] += rng.uniform(-jitter, jitter, (inner.sum(), 2))
    return d


def folds(v, d, tri):
    def area(p):
        a, b, c = p[tri[:, 0]], p[tri[:, 1]], p[tri[:, 2]]
        return (b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0]

    return int(np.sum(np.sign(area(v)) != np.sign(area(d))))


SIZES = [pytest.param((640, 480), id="640x480"), pytest.param((1024, 768), id="1024x768")]
VERTICES = [pytest.param(300, id="300v"), pytest.param(600, id="600v")]
MODES = ["cold", "warm", "stream", "stream-window"]


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("n_vertices", VERTICES)
@pytest.mark.parametrize("size_wh", SIZES)
def test_bench_render(benchmark, size_wh, n_vertices, mode):
    _bench(benchmark, size_wh, n_vertices, mode, fixed_point=True)


@pytest.mark.parametrize("mode", ["warm-float", "stream-float"])
def test_bench_render_float_maps(benchmark, mode):
    _bench(benchmark, (1024, 768), 600, mode.removesuffix("-float"), fixed_point=False)


def _bench(benchmark, size_wh, n_vertices, mode, *, fixed_point):
    rng = np.random.RandomState(20120601)
    W, H = size_wh
    v, tri = make_mesh(size_wh, n_vertices)
    dst = warp(rng, v, tri, size_wh)
    assert folds(v, dst, tri) == 0
    benchmark.extra_info.update(vertices=len(v), triangles=len(tri), mean_edge_px=round(mean_edge(v, tri), 1))
    frame = rng.randint(0, 256, (H, W, 3)).astype(np.uint8)
    kwargs = {}

    if mode == "cold":
        def target():
            return WarpRenderer(fixed_point=fixed_point).render(frame, v, dst, tri, size_wh)
    elif mode == "warm":
        renderer = WarpRenderer(fixed_point=fixed_point)
        renderer.render(frame, v, dst, tri, size_wh)

        def target():
            return renderer.render(frame, v, dst, tri, size_wh)
    else:
        # a random walk of the interior vertices, 0.3 px per frame
        inner = (v[:, 0] > 0) & (v[:, 0] < W) & (v[:, 1] > 0) & (v[:, 1] < H)
        seq = [dst]
        for _ in range(N_SEQUENCE - 1):
            d = seq[-1].copy()
            d[inner] += rng.uniform(-0.3, 0.3, (inner.sum(), 2))
            seq.append(d)
        assert max(folds(v, d, tri) for d in seq) == 0
        windows = [None] * N_SEQUENCE
        if mode == "stream-window":
            frame = rng.randint(0, 256, (960, 1280, 3)).astype(np.uint8)
            windows = [(100.0 + i, 80.0 + 0.75 * i, 1000.0 - 2 * i, 750.0 - 1.5 * i) for i in range(N_SEQUENCE)]
            kwargs = {"source_size_wh": size_wh}
        frames = itertools.cycle(zip(seq, windows))
        renderer = WarpRenderer(fixed_point=fixed_point)

        def target():
            d, window = next(frames)
            return renderer.render(frame, v, d, tri, size_wh, window=window, **kwargs)

    out = benchmark.pedantic(target, rounds=ROUNDS, warmup_rounds=WARMUP_ROUNDS)
    assert out.shape == (H, W, 3) and out.dtype == np.uint8
    if mode == "warm":
        assert renderer.map_builds == 1
    elif mode.startswith("stream"):
        assert renderer.map_builds == ROUNDS + WARMUP_ROUNDS


# The crop alone (engine.pipeline.crop_alone: I_U when no warp is shown), 640x480 out of
# a 640x480 frame, on windows that move a little every call: ``enlarged`` (a window of
# about 400x300, sampled where it is), ``near-whole`` (within 2 px of the output's size:
# copied pixel for pixel) and ``reduced`` (a 1280x960 frame's window, area-averaged).
_CROP_CASES = {"enlarged": ((640, 480), (100.3, 80.7, 400.2, 300.15)),
               "near-whole": ((640, 480), (0.5, 0.2, 638.6, 478.9)),
               "reduced": ((1280, 960), (100.3, 80.7, 1000.2, 750.15))}


@pytest.mark.benchmark(group="crop-alone")
@pytest.mark.parametrize("case", list(_CROP_CASES))
def test_bench_crop_alone(benchmark, case):
    from engine import CropWindow
    from engine.pipeline import crop_alone

    cv2.setNumThreads(1)
    (W, H), (x, y, w, h) = _CROP_CASES[case]
    frame = np.random.default_rng(0).integers(0, 256, (H, W, 3), dtype=np.uint8)
    windows = itertools.cycle([CropWindow(x + 0.37 * k % 0.8, y + 0.21 * k % 0.6, w, h) for k in range(N_SEQUENCE)])
    out = benchmark.pedantic(lambda: crop_alone(frame, next(windows), (640, 480)), rounds=ROUNDS * 5,
                             warmup_rounds=WARMUP_ROUNDS)
    assert out.shape == (480, 640, 3)
