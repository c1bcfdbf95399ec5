"""The warp (§6): the sparse solve cold and reusing its factor, the ordering, and the
whole crop + warp + render.

Run with::

    python -m pytest benchmarks/bench_warp.py --benchmark-enable -q

Meshes of 300–600 vertices on 640×480 and 1024×768 frames (edge lengths chosen to
land there). "cold" factorises the system and solves; "reuse" only back-substitutes
with the kept factor (the streaming case when only targets change). CHOLMOD
(scikit-sparse) is not compared: it needs SuiteSparse's headers, which no package
registry install provides on a fresh machine; SciPy's SuperLU is compared under its
orderings instead.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from engine.mesh import MeshConfig, build_mesh
from engine.pipeline import Recomposer
from engine.synthetic import make_scene, random_elements
from engine.warp import WarpSolver

CASES = [((640, 480), 36.0), ((640, 480), 28.0), ((640, 480), 25.0), ((1024, 768), 45.0), ((1024, 768), 40.0)]
IDS = [f"{w}x{h}-edge{int(e)}" for (w, h), e in CASES]


def _system(size_wh, edge):
    el = random_elements(np.random.RandomState(2376609660), size_wh=size_wh, n_objects=2, n_lines=2)
    solver = WarpSolver()
    mesh = build_mesh(el, config=MeshConfig(edge_length=edge))
    prob, _ = solver._assemble(mesh, el, size_wh, None, 1.0, 0.5, 60.0)
    Aw = sp.diags(prob.w) @ prob.A
    Au = (Aw @ prob.map_T).tocsc()
    K = (Au.T @ Au).tocsc()
    K = K + sp.identity(K.shape[0], format="csc") * (1e-12 * K.diagonal().mean())
    b = Au.T @ (prob.w * prob.c - Aw @ prob.map_z0)
    return mesh, K, b


@pytest.mark.benchmark(group="warp-solve")
@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_bench_solve_cold(benchmark, case):
    mesh, K, b = _system(*case)
    benchmark.extra_info["vertices"] = mesh.n_vertices
    benchmark.extra_info["unknowns"] = K.shape[0]

    def run():
        return spla.splu(K, permc_spec="COLAMD", options=dict(SymmetricMode=True, DiagPivotThresh=0.0)).solve(b)

    x = benchmark.pedantic(run, rounds=30, iterations=1, warmup_rounds=2)
    assert np.abs(K @ x - b).max() < 1e-6 * np.abs(b).max()
    assert 280 <= mesh.n_vertices <= 650


@pytest.mark.benchmark(group="warp-solve")
@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_bench_solve_reusing_the_factor(benchmark, case):
    mesh, K, b = _system(*case)
    lu = spla.splu(K, permc_spec="COLAMD", options=dict(SymmetricMode=True, DiagPivotThresh=0.0))
    rng = np.random.RandomState(1)
    rhs = [b * (1 + 0.01 * rng.standard_normal(len(b))) for _ in range(8)]
    it = iter(rhs * 1000)
    x = benchmark.pedantic(lambda: lu.solve(next(it)), rounds=200, iterations=1, warmup_rounds=5)
    assert np.isfinite(x).all()


@pytest.mark.benchmark(group="warp-ordering")
@pytest.mark.parametrize("ordering", ["COLAMD", "MMD_AT_PLUS_A", "MMD_ATA"])
def test_bench_factor_orderings(benchmark, ordering):
    mesh, K, b = _system((640, 480), 25.0)
    lu = benchmark.pedantic(lambda: spla.splu(K, permc_spec=ordering, options=dict(SymmetricMode=True)),
                            rounds=15, iterations=1, warmup_rounds=1)
    benchmark.extra_info["fill"] = int(lu.L.nnz + lu.U.nnz)


@pytest.mark.benchmark(group="crop-warp-render")
@pytest.mark.parametrize("size_wh", [(640, 480), (1024, 768)], ids=["640x480", "1024x768"])
def test_bench_crop_warp_render(benchmark, size_wh):
    """Given elements (the detection stage is benchmarked on its own): crop, mesh,
    warp with its repairs, and render, per frame."""
    frames = []
    rng = np.random.RandomState(5)
    for _ in range(6):
        frame, _ = make_scene(rng, size_wh=size_wh)
        frames.append(frame)
    from engine.detect import ElementDetector

    det = ElementDetector()
    els = [det.detect(f).elements for f in frames]
    rec = Recomposer()
    it = iter(list(zip(frames, els)) * 100)

    def run():
        f, e = next(it)
        return rec.run(f, elements=e)

    res = benchmark.pedantic(run, rounds=30, iterations=1, warmup_rounds=2)
    assert res.image.shape[:2] == (size_wh[1], size_wh[0]) and res.warp.foldovers == 0
