"""StreamEngine holds 'recompose' mode's state in one part (_Recomposition)."""

import numpy as np

from engine.render import WarpRenderer
from engine.stream import StreamConfig, StreamEngine
from engine.warp import WarpSolver


def _frame():
    frame = np.full((120, 160, 3), 40, np.uint8)
    frame[40:80, 20:60] = (40, 40, 230)
    return frame


def test_hints_mode_has_no_warp_solver_nor_renderer():
    engine = StreamEngine(StreamConfig(mode="hints"))
    assert engine.warp_solver is None and engine.renderer is None
    assert engine.update(_frame()).image is None


def test_recompose_mode_keeps_its_solver_and_renderer_across_frames_and_resets():
    engine = StreamEngine(StreamConfig(mode="recompose"))
    solver, renderer = engine.warp_solver, engine.renderer
    assert isinstance(solver, WarpSolver) and isinstance(renderer, WarpRenderer)
    first = [engine.update(_frame()) for _ in range(3)]
    engine.reset()
    again = [engine.update(_frame()) for _ in range(3)]
    assert engine.warp_solver is solver and engine.renderer is renderer
    assert again[0].reset == "first frame" and again[0].index == 0
    for a, b in zip(first, again):
        assert np.array_equal(a.image, b.image)
        assert a.stats["warp"] == b.stats["warp"] and a.stats["warp_fallbacks"] == b.stats["warp_fallbacks"]
