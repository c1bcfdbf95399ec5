"""Crop + warp per frame of a stream, warm (the streaming engine) against cold.

    python tools/warm_vs_cold.py [--clip astronaut|rocket] [--frames 180]

The clip is a hand-held pan and zoom over a sample photo (as in
benchmarks/bench_stream.py). Warm is the engine in 'recompose' mode: its own crop and
warp stage times per frame (warm-started QP with pruning; the warp kept while the
elements keep still in the crop, or re-solved from the kept mesh and factorisation by
preconditioned CG, or solved anew). Cold solves the same frame's elements with a new
CropSolver and WarpSolver. Both medians come from the same run.
"""

from __future__ import annotations

import argparse
import collections
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from bench_stream import stream_clip  # noqa: E402

from engine.crop import CropSolver  # noqa: E402
from engine.pipeline import source_size  # noqa: E402
from engine.saliency import GBVS  # noqa: E402
from engine.stream import StreamConfig, StreamEngine  # noqa: E402
from engine.warp import WarpSolver, elements_in_window  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=180)
    a = ap.parse_args(argv)
    frames = stream_clip()
    frames = (frames * (a.frames // len(frames) + 1))[: a.frames]
    eng = StreamEngine(StreamConfig(mode="recompose"), saliency=GBVS(n_threads=1))
    warm, cold, kinds = [], [], collections.Counter()
    for k, f in enumerate(frames):
        r = eng.update(f)
        if k < 10:
            continue
        warm.append(r.timings_ms["crop"] + r.timings_ms["warp"])
        kinds[r.stats.get("warp")] += 1
        el = r.elements
        t0 = time.perf_counter()
        res = CropSolver().update(el)
        size = source_size((int(el.width), int(el.height)), res.window)
        WarpSolver().update(elements_in_window(el, res.window, size), size)
        cold.append((time.perf_counter() - t0) * 1e3)
    w, c = np.median(warm), np.median(cold)
    print(f"{len(warm)} frames: crop + warp median warm {w:.2f} ms, cold {c:.2f} ms: {c / w:.1f}x faster warm")
    print(f"  warm frames' warp: {dict(kinds)} (reused = kept, warm = kept mesh and factor, computed = anew)")
    print(f"  means: warm {np.mean(warm):.2f} ms, cold {np.mean(cold):.2f} ms ({np.mean(cold) / np.mean(warm):.1f}x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
