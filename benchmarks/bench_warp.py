"""The bounded warp (§6 + issue 10): its QP cold and warm, and the whole crop + warp + render.

Run with::

    python -m pytest benchmarks/bench_warp.py --benchmark-enable -q

- ``warp-qp``: the warp of one frame from its elements in I_S. "cold" builds the mesh,
  assembles the system, sets OSQP up (its KKT factorisation) and solves; "warm" is a
  stream's next frame on the kept mesh: the targets move (``update(q=…)``), OSQP keeps
  its factorisation and starts from the last iterate.
- ``crop-warp-render``: given elements (the detection stage is benchmarked on its own),
  the crop, the warp and the render of one frame, cold (a still: nothing is kept), on
  generated scenes and on the photographs of ``../shared/photos`` at 640 px.

``extra_info`` holds each case's p50 and p95 (ms) of the same rounds, the mesh size, OSQP's
iterations and how many frames fell back to the crop alone.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from engine.pipeline import Recomposer
from engine.synthetic import jitter_elements, make_scene, random_elements
from engine.warp import WarpSolver

PHOTOS = Path(__file__).resolve().parents[2] / "shared" / "photos"
CASES = [(640, 480), (1024, 768)]
IDS = [f"{w}x{h}" for w, h in CASES]


def _percentiles(benchmark) -> None:
    t = np.asarray(benchmark.stats.stats.data) * 1e3
    benchmark.extra_info["p50_ms"] = float(np.percentile(t, 50))
    benchmark.extra_info["p95_ms"] = float(np.percentile(t, 95))


def _elements(size_wh, n=6):
    rng = np.random.RandomState(2376609660)
    return [random_elements(rng, size_wh=size_wh, n_objects=2, n_lines=2) for _ in range(n)]


@pytest.mark.benchmark(group="warp-qp")
@pytest.mark.parametrize("size_wh", CASES, ids=IDS)
def test_bench_warp_cold(benchmark, size_wh):
    els = _elements(size_wh)
    it = iter(els * 1000)
    runs = []

    def run():
        r = WarpSolver().update(next(it), size_wh)
        runs.append(r)
        return r

    benchmark.pedantic(run, rounds=30, iterations=1, warmup_rounds=2)
    _percentiles(benchmark)
    benchmark.extra_info["vertices"] = int(np.median([len(r.source_vertices) for r in runs]))
    benchmark.extra_info["iterations"] = int(np.median([r.stats.get("iterations", 0) for r in runs]))
    benchmark.extra_info["fallbacks"] = sum(r.fallback is not None for r in runs)
    assert all(r.foldovers == 0 for r in runs)


@pytest.mark.benchmark(group="warp-qp")
@pytest.mark.parametrize("size_wh", CASES, ids=IDS)
def test_bench_warp_warm(benchmark, size_wh):
    """A stream's frames on one mesh: the elements jitter by a pixel."""
    el = _elements(size_wh, 1)[0]
    solver = WarpSolver()
    solver.update(el, size_wh, warm=True)
    rng = np.random.RandomState(3)
    frames = [jitter_elements(el, rng, pixels=1.0) for _ in range(16)]
    it = iter(frames * 1000)
    runs = []

    def run():
        r = solver.update(next(it), size_wh, warm=True)
        runs.append(r)
        return r

    benchmark.pedantic(run, rounds=100, iterations=1, warmup_rounds=2)
    _percentiles(benchmark)
    benchmark.extra_info["warm_share"] = float(np.mean([r.stats["warm"] for r in runs]))
    benchmark.extra_info["iterations"] = int(np.median([r.stats.get("iterations", 0) for r in runs]))
    assert np.mean([r.stats["warm"] for r in runs]) > 0.9


def _scenes(size_wh):
    from engine.detect import ElementDetector

    rng = np.random.RandomState(5)
    det = ElementDetector()
    out = []
    for _ in range(6):
        frame, _ = make_scene(rng, size_wh=size_wh)
        out.append((frame, det.detect(frame).elements))
    return out


def _photos():
    from engine.detect import ElementDetector

    det = ElementDetector()
    out = []
    for p in sorted(PHOTOS.glob("*.jpg"))[:12]:
        img = cv2.imread(str(p))
        h, w = img.shape[:2]
        k = 640 / max(h, w)
        img = cv2.resize(img, (round(w * k), round(h * k)), interpolation=cv2.INTER_AREA)
        out.append((img, det.detect(img).elements))
    return out


def _crop_warp_render(benchmark, cases):
    it = iter(cases * 100)
    runs = []

    def run():
        f, e = next(it)
        r = Recomposer().run(f, elements=e)  # a still: nothing kept from the last one
        runs.append(r)
        return r

    benchmark.pedantic(run, rounds=len(cases) * 4, iterations=1, warmup_rounds=1)
    _percentiles(benchmark)
    benchmark.extra_info["fallbacks"] = sum(r.warp is None or r.warp.fallback is not None for r in runs)
    assert all(r.warp is None or r.warp.foldovers == 0 for r in runs)


@pytest.mark.benchmark(group="crop-warp-render")
@pytest.mark.parametrize("size_wh", CASES, ids=IDS)
def test_bench_crop_warp_render_scenes(benchmark, size_wh):
    _crop_warp_render(benchmark, _scenes(size_wh))


@pytest.mark.benchmark(group="crop-warp-render")
@pytest.mark.skipif(not PHOTOS.is_dir(), reason="../shared/photos is not here")
def test_bench_crop_warp_render_photos(benchmark):
    _crop_warp_render(benchmark, _photos())
