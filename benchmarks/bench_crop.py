"""The crop operator (§5) on 1, 4 and 8 elements, cold and warm.

cold: a new CropSolver per call (one-shot use, e.g. the CLI on a still).
warm: one CropSolver fed a moving scene, each element set a few pixels from the last
(the live viewfinder); the sets are generated before timing, and each timed call takes
the next one.

Run::

    python -m pytest benchmarks/bench_crop.py --benchmark-enable \\
        --benchmark-columns=median,mean,min,max,rounds --benchmark-sort=name -q

Targets for 4 elements: median <= 2 ms cold, <= 0.5 ms warm.
"""

from __future__ import annotations

import numpy as np
import pytest

from engine import CropConfig, CropResult, CropSolver, Elements
from engine.synthetic import jitter_elements, random_elements

SIZE_WH = (640, 480)
ROUNDS = 300
WARMUP_ROUNDS = 5
N_SEQUENCE = 2000  # jittered sets for the warm runs; > ROUNDS + WARMUP_ROUNDS + 1

# (elements, objects, lines, seed): fixed scenes so runs are comparable
SCENES = [
    pytest.param(1, 0, 11, id="1el-1obj"),
    pytest.param(4, 0, 44, id="4el-4obj"),
    pytest.param(6, 2, 86, id="8el-6obj2ln"),
]


def _scene(n_objects: int, n_lines: int, seed: int) -> Elements:
    return random_elements(np.random.RandomState(seed), size_wh=SIZE_WH, n_objects=n_objects,
                           n_lines=n_lines, min_scale=0.5)


def _sequence(el: Elements, seed: int, n: int = N_SEQUENCE) -> list[Elements]:
    """A random walk: each set moved up to 3 px from the previous one."""
    rng = np.random.RandomState(seed)
    out = [el]
    for _ in range(n - 1):
        out.append(jitter_elements(out[-1], rng, pixels=3.0))
    return out


def _check(res: CropResult, el: Elements, top_k: int) -> None:
    x0, y0, x1, y1 = res.window.xyxy
    tol = 1e-6
    assert res.ok, res.reason
    assert -tol <= x0 < x1 <= el.width + tol and -tol <= y0 < y1 <= el.height + tol, res.window
    assert len(res.alternatives) <= top_k


def _bench(benchmark, n_elements: int, top_k: int, mode: str) -> None:
    benchmark.group = f"crop-{n_elements}"
    benchmark.extra_info.update(mode=mode, top_k=top_k)


EXCLUSION = pytest.mark.parametrize("exclusion", [None, 0.02], ids=["keep-all", "may-leave-out"])


@EXCLUSION
@pytest.mark.parametrize("top_k", [0, 2], ids=["top0", "top2"])
@pytest.mark.parametrize("n_objects, n_lines, seed", SCENES)
def test_bench_crop_cold(benchmark, n_objects, n_lines, seed, top_k, exclusion):
    el = _scene(n_objects, n_lines, seed)
    cfg = CropConfig(top_k=top_k, exclusion=exclusion)
    _bench(benchmark, n_objects + n_lines, top_k, "cold")
    res = benchmark.pedantic(lambda: CropSolver(cfg).update(el), rounds=ROUNDS, iterations=1,
                             warmup_rounds=WARMUP_ROUNDS)
    _check(res, el, top_k)
    benchmark.extra_info.update(CropSolver(cfg).update(el).stats)  # regions, QPs, pruned


@EXCLUSION
@pytest.mark.parametrize("top_k", [0, 2], ids=["top0", "top2"])
@pytest.mark.parametrize("n_objects, n_lines, seed", SCENES)
def test_bench_crop_warm(benchmark, n_objects, n_lines, seed, top_k, exclusion):
    frames = _sequence(_scene(n_objects, n_lines, seed), seed + 1)
    solver = CropSolver(CropConfig(top_k=top_k, exclusion=exclusion))
    _check(solver.update(frames[0]), frames[0], top_k)  # warm-up: sets up OSQP, first winner
    stream = iter(frames[1:])
    last: list[Elements] = []

    def step() -> CropResult:
        el = next(stream)
        last[:] = [el]
        return solver.update(el)

    _bench(benchmark, n_objects + n_lines, top_k, "warm")
    res = benchmark.pedantic(step, rounds=ROUNDS, iterations=1, warmup_rounds=WARMUP_ROUNDS)
    _check(res, last[0], top_k)
    benchmark.extra_info.update(solver.stats)  # counters of the last timed update: regions, QPs, pruned
