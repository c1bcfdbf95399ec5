"""The streaming engine, warm, one core: a whole 640×480 frame per round.

Run with::

    python -m pytest benchmarks/bench_stream.py --benchmark-enable -q \
        --benchmark-columns=median,mean,min,max,rounds

The stream is a hand-held clip (a virtual camera panning and zooming over
``sample_frames/astronaut.png`` with seeded hand-shake, 30 fps), played in a loop;
the engine is warmed up on its first frames, then each round is one
``StreamEngine.update``. The reuse the engine does on such a stream (saliency map and
elements moved with the camera while the picture changes little, faces every
``face_every`` frames, the warp while the elements keep still in the crop) is what a
camera delivers, so it is measured, not switched off; ``extra_info`` records how often
each stage really ran, and mean and max show the frames that run everything.
Targets (p50): hints ≤ 20 ms with GBVS (p95 ≤ 30 ms), ≤ 10 ms with the ONNX model,
recompose ≤ 33 ms, and its frames with a warm warp ≤ 10 ms (``warm_p50_ms``, issue 10). ``extra_info`` also has each round's p50 and p95 of the whole frame
(``total_*``) and of the coach alone (``hint_*``, engine/coach.py), from the engine's
own timings of the same rounds.
"""

from __future__ import annotations

import collections
from pathlib import Path

import cv2
import numpy as np
import pytest

from engine.saliency import GBVS, make_saliency
from engine.stream import StreamConfig, StreamEngine
from engine.synthetic import camera_clip

cv2.setNumThreads(1)

PHOTO = Path(__file__).resolve().parents[1] / "sample_frames" / "astronaut.png"


def stream_clip(n=90, frame_wh=(640, 480), jitter=1.5, seed=2376609660):
    """The benchmark's stream: ``n`` frames of :func:`engine.synthetic.camera_clip` over
    the astronaut, then the same backwards (``2n`` frames)."""
    frames, _ = camera_clip(cv2.imread(str(PHOTO)), (20.0, 60.0, 360.0), (150.0, 120.0, 300.0), n=n,
                            frame_wh=frame_wh, jitter=jitter, seed=seed)
    return frames + frames[::-1]  # back and forth: no jump when the loop restarts


def _run(benchmark, engine, rounds=120):
    frames = stream_clip()
    it = iter(frames * 100)
    for _ in range(10):
        engine.update(next(it))
    seen = collections.Counter()
    stages = collections.defaultdict(list)
    by_warp = collections.defaultdict(list)  # whole-frame time by what the warp did

    def step():
        res = engine.update(next(it))
        for k, v in res.stats.items():
            if isinstance(v, str):
                seen[f"{k}:{v}"] += 1
        for k, v in res.timings_ms.items():
            stages[k].append(v)
        if isinstance(res.stats.get("warp"), str):
            by_warp[res.stats["warp"]].append(res.timings_ms["total"])
            by_warp["warp-stage:" + res.stats["warp"]].append(res.timings_ms.get("warp", 0.0)
                                                              + res.timings_ms.get("render", 0.0))
        return res

    res = benchmark.pedantic(step, rounds=rounds, iterations=1, warmup_rounds=0)
    benchmark.extra_info.update(dict(seen))
    # the tail a viewfinder feels, and what the coach itself costs (issue 9)
    benchmark.extra_info["total_p50_ms"] = float(np.percentile(stages["total"], 50))
    benchmark.extra_info["total_p95_ms"] = float(np.percentile(stages["total"], 95))
    benchmark.extra_info["hint_p50_ms"] = float(np.percentile(stages["hint"], 50))
    benchmark.extra_info["hint_p95_ms"] = float(np.percentile(stages["hint"], 95))
    for state, t in by_warp.items():  # recompose: frames whose warp was kept, warm or solved anew
        benchmark.extra_info[f"{state}_frames"] = len(t)
        benchmark.extra_info[f"{state}_p50_ms"] = float(np.percentile(t, 50))
        benchmark.extra_info[f"{state}_p95_ms"] = float(np.percentile(t, 95))
    return res


@pytest.mark.benchmark(group="stream-640x480")
@pytest.mark.parametrize("backend", ["gbvs", "onnx"])
def test_bench_stream_hints(benchmark, backend):
    saliency = GBVS(n_threads=1) if backend == "gbvs" else make_saliency("onnx")
    res = _run(benchmark, StreamEngine(StreamConfig(mode="hints"), saliency=saliency))
    assert res.image is None and res.crop.w > 0 and res.hint.state in ("adjust", "good", "no subject")


@pytest.mark.benchmark(group="stream-640x480-no-element-reuse")
@pytest.mark.parametrize("backend", ["gbvs", "onnx"])
def test_bench_stream_hints_detect_every_frame(benchmark, backend):
    """The same with objects and lines detected on every frame (saliency and face
    reuse only): the cost of the frames that detect."""
    saliency = GBVS(n_threads=1) if backend == "gbvs" else make_saliency("onnx")
    res = _run(benchmark, StreamEngine(StreamConfig(mode="hints", detect_every=1), saliency=saliency), rounds=60)
    assert res.stats["elements"] == "computed"


@pytest.mark.benchmark(group="stream-640x480")
@pytest.mark.parametrize("backend", ["gbvs", "onnx"])
def test_bench_stream_recompose(benchmark, backend):
    """``warm_p50_ms``: the frames whose warp is re-solved on the kept mesh and QP (issue 10:
    ≤ 10 ms); ``warp-stage:*``: the warp and render alone, by what the warp did."""
    saliency = GBVS(n_threads=1) if backend == "gbvs" else make_saliency("onnx")
    res = _run(benchmark, StreamEngine(StreamConfig(mode="recompose"), saliency=saliency))
    assert res.image.shape == (480, 640, 3)
