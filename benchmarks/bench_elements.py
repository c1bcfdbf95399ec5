"""The whole element stage (saliency, objects, faces, lines) per 640×480 frame.

Run with::

    python -m pytest benchmarks/bench_elements.py --benchmark-enable -q

Streaming use: one :class:`ElementDetector` is fed the frames of a clip (a virtual
camera panning over a generated scene, a few pixels per frame), so caches that depend
only on the frame size are warm and every frame is new. Cold: a new detector on one
frame (the face cascade is loaded once per process, before timing).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from engine.detect import ElementDetector
from engine.saliency.registry import make_saliency
from engine.synthetic import make_scene

BACKENDS = ["gbvs", "onnx", "spectral"]


def clip(n: int = 120, size_wh=(640, 480)) -> list[np.ndarray]:
    """Frames of a slow pan over a larger generated scene."""
    big, _ = make_scene(np.random.RandomState(2376609660), size_wh=(800, 600))
    w, h = size_wh
    xs = np.round(np.linspace(0, big.shape[1] - w, n)).astype(int)
    ys = np.round(40 + 30 * np.sin(np.linspace(0, 3, n))).astype(int)
    return [np.ascontiguousarray(big[y:y + h, x:x + w]) for x, y in zip(xs, ys)]


@pytest.mark.benchmark(group="elements-640x480")
@pytest.mark.parametrize("backend", BACKENDS)
def test_bench_elements_streaming(benchmark, backend):
    frames = clip()
    det = ElementDetector(make_saliency(backend))
    det.detect(frames[0])
    it = itertools.cycle(frames[1:])
    stages = []

    def step():
        res = det.detect(next(it))
        stages.append(res.timings_ms)
        return res

    res = benchmark.pedantic(step, rounds=100, iterations=1, warmup_rounds=3)
    assert res.elements.width == 640
    for key in stages[0]:
        benchmark.extra_info[f"median_{key}_ms"] = float(np.median([s[key] for s in stages]))


@pytest.mark.benchmark(group="elements-640x480")
@pytest.mark.parametrize("backend", ["gbvs", "onnx"])
def test_bench_elements_cold(benchmark, backend):
    frame = clip(2)[0]
    ElementDetector(make_saliency(backend)).detect(frame)  # load the cascade and libraries once

    def setup():
        return (ElementDetector(make_saliency(backend)), frame), {}

    res = benchmark.pedantic(lambda d, f: d.detect(f), setup=setup, rounds=20, iterations=1)
    assert res.elements.height == 480
