"""Memory over a long stream: RSS after warm-up and after N frames.

    python tools/memory_soak.py [--frames 10000] [--mode hints|recompose] [--saliency gbvs|onnx]

Feeds the streaming engine the frames of a generated pan that wanders over a larger
scene (so every frame is new and the caches see moving content), reads the process's
resident set size from /proc, and prints its growth after a warm-up of 200 frames.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from engine.stream import StreamConfig, StreamEngine
from engine.synthetic import make_scene


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=10000)
    ap.add_argument("--mode", default="hints")
    ap.add_argument("--saliency", default="gbvs")
    ap.add_argument("--warmup", type=int, default=200)
    a = ap.parse_args(argv)
    big, _ = make_scene(np.random.RandomState(2376609660), size_wh=(960, 720))
    eng = StreamEngine(StreamConfig(mode=a.mode), saliency=a.saliency)
    t0 = time.perf_counter()
    samples = []
    for k in range(a.frames):
        # a slow wander (Lissajous) with a little shake: every frame differs
        x = int(160 + 150 * np.sin(k / 97.0) + 2 * np.sin(k * 1.7))
        y = int(120 + 110 * np.sin(k / 61.0) + 2 * np.cos(k * 1.3))
        eng.update(np.ascontiguousarray(big[y:y + 480, x:x + 640]))
        if k + 1 == a.warmup:
            base = rss_mb()
        if (k + 1) % 1000 == 0:
            samples.append((k + 1, rss_mb()))
            print(f"  frame {k + 1:6d}: RSS {samples[-1][1]:7.1f} MB", flush=True)
    end = rss_mb()
    secs = time.perf_counter() - t0
    print(f"{a.frames} frames ({a.mode}, {a.saliency}) in {secs:.0f} s: RSS {base:.1f} MB after {a.warmup} "
          f"frames of warm-up, {end:.1f} MB at the end: growth {end - base:+.1f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
