"""The shipped ONNX saliency model through OnnxSaliency, on a 640 x 480 frame.

cold: a new OnnxSaliency per call, so opening the file, creating the onnxruntime
session and checking the model are timed along with the first frame (one-shot
use, e.g. the CLI on a still).
warm: one reused OnnxSaliency (the live viewfinder): resize to 128 x 96,
normalise, inference, upscale back to 640 x 480 and rescale.

Both on one onnxruntime thread (the default). Run::

    python -m pytest benchmarks/bench_onnx_saliency.py --benchmark-enable -q

Target: median <= 2 ms warm.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("onnxruntime")

from engine.saliency.onnx import OnnxSaliency  # noqa: E402
from engine.synthetic import make_scene  # noqa: E402

SIZE_WH = (640, 480)


@pytest.fixture(scope="module")
def frame():
    f, _ = make_scene(np.random.RandomState(2376609660), size_wh=SIZE_WH)
    return f


def test_bench_onnx_saliency_cold(benchmark, frame):
    def cold():
        return OnnxSaliency.shipped()(frame)

    saliency = benchmark.pedantic(cold, rounds=30, warmup_rounds=1)
    assert saliency.shape == frame.shape[:2]


def test_bench_onnx_saliency_warm(benchmark, frame):
    backend = OnnxSaliency.shipped()
    backend(frame)  # one warm-up frame outside the timing
    saliency = benchmark.pedantic(backend, args=(frame,), rounds=500, warmup_rounds=5)
    assert saliency.shape == frame.shape[:2]
