"""GBVS saliency benchmarks.

Run with::

    python -m pytest benchmarks/bench_gbvs.py --benchmark-enable -q

* cold: first call on a fresh :class:`GBVS` instance, so the graph falloff,
  Gabor spectra, resampling matrices and border masks are all built inside
  the timed call (the process-wide worker pool already exists);
* warm: a reused instance whose size-dependent caches are filled.

Both produce the map at the input size (``GBVS.__call__``), with the default
two threads and with ``n_threads=1``. The machine may be shared: when
another process holds a core, the two-thread numbers fall back to about the
one-thread ones.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from engine.saliency import GBVS

SIZES_WH = [(640, 480), (1024, 768)]
THREADS = [2, 1]


def make_frame(size_wh: tuple[int, int]) -> np.ndarray:
    """Textured gradient with a few coloured shapes, BGR uint8."""
    w, h = size_wh
    rng = np.random.RandomState(2376609660)
    ramp = np.linspace(60.0, 190.0, w)[None, :, None]
    img = np.repeat(ramp + rng.normal(0.0, 10.0, size=(h, w, 1)), 3, axis=2)
    frame = np.clip(img, 0, 255).astype(np.uint8)
    cv2.circle(frame, (int(0.7 * w), int(0.4 * h)), h // 12, (40, 40, 220), -1)
    cv2.rectangle(
        frame, (w // 8, h // 2), (w // 8 + w // 10, h // 2 + h // 6), (200, 60, 0), -1
    )
    cv2.line(frame, (0, int(0.8 * h)), (w, int(0.75 * h)), (20, 20, 20), 3)
    return frame


@pytest.mark.parametrize("n_threads", THREADS, ids=lambda n: f"threads{n}")
@pytest.mark.parametrize("size_wh", SIZES_WH, ids=lambda s: f"{s[0]}x{s[1]}")
def test_bench_gbvs_cold(benchmark, size_wh, n_threads):
    frame = make_frame(size_wh)
    GBVS(n_threads)(frame)  # import-time and pool start-up costs stay out of the rounds

    def setup():
        return (GBVS(n_threads), frame), {}

    def run(gbvs, img):
        return gbvs(img)

    saliency = benchmark.pedantic(
        run, setup=setup, rounds=30, iterations=1, warmup_rounds=1
    )
    assert saliency.shape == frame.shape[:2]


@pytest.mark.parametrize("n_threads", THREADS, ids=lambda n: f"threads{n}")
@pytest.mark.parametrize("size_wh", SIZES_WH, ids=lambda s: f"{s[0]}x{s[1]}")
def test_bench_gbvs_warm(benchmark, size_wh, n_threads):
    frame = make_frame(size_wh)
    gbvs = GBVS(n_threads)
    gbvs(frame)  # fill the size-dependent caches
    saliency = benchmark.pedantic(
        gbvs, args=(frame,), rounds=50, iterations=1, warmup_rounds=2
    )
    assert saliency.shape == frame.shape[:2]
