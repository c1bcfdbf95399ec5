"""M_S on hostile feature lines (issue 8): no crash, no degenerate triangle, no hole;
every triangle's shape above ``MIN_QUALITY`` (issue 10, item 4).

Triangle (``triangle.triangulate``) runs in-process and used to crash the interpreter
(a segmentation fault) on duplicate vertices and degenerate segments, so every risky
triangulation here runs in a child process: a crash there fails the test, with the
example, instead of ending pytest.
"""

from __future__ import annotations

import json
import multiprocessing
import traceback
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from engine.elements import Elements, FeatureLine, SalientObject
from engine.mesh import MIN_QUALITY, MeshConfig, build_mesh, clip_segment, mesh_edges, triangle_areas, triangle_quality

pytestmark = pytest.mark.slow  # the whole module (pytest -m "not slow" leaves it out)

DATA = Path(__file__).resolve().parent / "data" / "mesh"


# ----------------------------------------------------------------------------------
# A child process that runs the risky calls
# ----------------------------------------------------------------------------------
def _serve(conn) -> None:
    """Child: run ``(module, name, args)`` requests until None; reply ("ok", value) or ("error", ...)."""
    import importlib
    import warnings

    warnings.simplefilter("error")  # as pytest's filterwarnings = error in the parent
    while True:
        msg = conn.recv()
        if msg is None:
            return
        module, name, args = msg
        try:
            conn.send(("ok", getattr(importlib.import_module(module), name)(*args)))
        except Exception as e:  # noqa: BLE001 - reported to the parent, which fails the test
            conn.send(("error", f"{type(e).__name__}: {e}", traceback.format_exc()))


class Child:
    """A long-lived child process; ``call`` fails (and restarts it) if it dies."""

    def __init__(self) -> None:
        self._ctx = multiprocessing.get_context("spawn")
        self._start()

    def _start(self) -> None:
        self.conn, theirs = self._ctx.Pipe()
        self.proc = self._ctx.Process(target=_serve, args=(theirs,), daemon=True)
        self.proc.start()
        theirs.close()

    def call(self, fn, *args, timeout: float = 120.0):
        """``fn(*args)`` in the child (``fn``: a module-level function of a test module)."""
        self.conn.send((fn.__module__, fn.__name__, args))
        if not self.conn.poll(timeout):
            self.proc.kill()
            self.proc.join()
            self._start()
            raise AssertionError(f"{fn.__name__} did not answer within {timeout:g} s")
        try:
            reply = self.conn.recv()
        except EOFError:
            self.proc.join(10)
            code = self.proc.exitcode
            self._start()
            raise AssertionError(f"{fn.__name__} killed the child process (exit code {code}, e.g. -11 is a "
                                 f"segmentation fault) on {args!r}") from None
        if reply[0] == "error":
            raise AssertionError(f"{fn.__name__} raised {reply[1]}\n{reply[2]}")
        return reply[1]

    def close(self) -> None:
        try:
            self.conn.send(None)
        except OSError:
            pass
        self.proc.join(10)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join()


@pytest.fixture(scope="module")
def child():
    c = Child()
    yield c
    c.close()


# ----------------------------------------------------------------------------------
# Work done in the child
# ----------------------------------------------------------------------------------
def _mesh_arrays(size_wh, lines, edge_length, boxes=(), gray=None):
    """Build M_S and return its arrays (runs in the child)."""
    W, H = size_wh
    el = Elements(W, H, objects=tuple(SalientObject.from_bbox(b) for b in boxes),
                  lines=tuple(FeatureLine.from_points(p0, p1) for p0, p1 in lines))
    m = build_mesh(el, gray=gray, config=MeshConfig(edge_length=edge_length))
    return {"vertices": m.vertices, "triangles": m.triangles, "boundary": m.boundary,
            "line_edges": [np.asarray(e) for e in m.line_edges], "object_of": m.object_of,
            "tolerance": m.tolerance, "min_area": m.min_area, "edge": min(edge_length, max(W, H) / 2)}


def _mesh_of_elements(elements_dict, gray, edge_length, canny):
    """M_S of saved elements and grey I_S, as the warp builds it (runs in the child)."""
    el = Elements.from_dict(elements_dict)
    m = build_mesh(el, gray=gray, config=MeshConfig(edge_length=edge_length, canny=canny))
    return {"vertices": m.vertices, "triangles": m.triangles, "boundary": m.boundary,
            "line_edges": [np.asarray(e) for e in m.line_edges], "object_of": m.object_of,
            "tolerance": m.tolerance, "min_area": m.min_area,
            "edge": min(edge_length, max(el.width, el.height) / 2)}


def _mesh_batch(jobs):
    """Several meshes in one call (runs in the child)."""
    return [_mesh_arrays(*job) for job in jobs]


# ----------------------------------------------------------------------------------
# What a valid M_S is
# ----------------------------------------------------------------------------------
def check_mesh(m: dict, size_wh, lines) -> None:
    keys = _check_tiling(m, size_wh)
    _check_line_edges(m, size_wh, lines, keys)


def _check_tiling(m: dict, size_wh) -> np.ndarray:
    """Valid triangles that tile the frame, the boundary mask; returns the mesh's edges
    as keys ``i * N + j`` (i < j)."""
    W, H = size_wh
    V, T, b = m["vertices"], m["triangles"], m["boundary"]
    assert np.isfinite(V).all()
    # every vertex inside the frame
    assert (V[:, 0] >= 0).all() and (V[:, 0] <= W).all() and (V[:, 1] >= 0).all() and (V[:, 1] <= H).all()
    # every vertex is used
    assert np.array_equal(np.unique(T), np.arange(len(V)))
    # positive areas, above the mesh's own floor and a floor relative to the edge length
    area = triangle_areas(V, T)
    assert area.min() > m["min_area"] > 0
    assert area.min() > 1e-9 * m["edge"] ** 2
    # and no sliver: twice the area at least MIN_QUALITY of the longest edge squared
    quality = triangle_quality(V, T)
    k = int(np.argmin(quality))
    assert quality[k] >= MIN_QUALITY, (quality[k], V[T[k]].tolist())
    # the triangles tile the frame: no hole, no overlap
    assert area.sum() == pytest.approx(W * H, rel=1e-9)
    N = len(V)
    directed = np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]]).astype(np.int64)
    # consistent orientation: no directed edge used twice
    assert len(np.unique(directed[:, 0] * N + directed[:, 1])) == len(directed)
    und = np.sort(directed, axis=1)
    keys, count = np.unique(und[:, 0] * N + und[:, 1], return_counts=True)
    edges = np.stack([keys // N, keys % N], 1)
    assert count.max() <= 2
    outer = edges[count == 1]
    # both ends on one side of the frame (written out here, not engine.geometry's
    # frame_sides, which build_mesh itself uses: an independent check)
    p, q = V[outer[:, 0]], V[outer[:, 1]]
    on_side = (((p[:, 0] == 0) & (q[:, 0] == 0)) | ((p[:, 0] == W) & (q[:, 0] == W))
               | ((p[:, 1] == 0) & (q[:, 1] == 0)) | ((p[:, 1] == H) & (q[:, 1] == H)))
    assert on_side.all(), "an edge with one triangle lies inside the frame: a hole"
    # the boundary bit mask agrees with the coordinates
    want = ((V[:, 0] == 0) * 1 + (V[:, 0] == W) * 2 + (V[:, 1] == 0) * 4 + (V[:, 1] == H) * 8)
    assert np.array_equal(b, want.astype(np.int8))
    for corner in ((0, 0), (W, 0), (W, H), (0, H)):
        assert (np.all(V == corner, axis=1)).sum() == 1
    return keys


def _check_line_edges(m: dict, size_wh, lines, keys: np.ndarray) -> None:
    """Each line's edges are mesh edges (``keys``: ``i * N + j``, i < j), lie on that
    line and run from one end to the other."""
    W, H = size_wh
    V = m["vertices"]
    N = len(V)
    assert len(m["line_edges"]) == len(lines)
    tol = m["tolerance"]
    for (p0, p1), le in zip(lines, m["line_edges"]):
        c = clip_segment(np.asarray(p0, float), np.asarray(p1, float), W, H)
        length = 0.0 if c is None else float(np.hypot(*(c[1] - c[0])))
        if len(le) == 0:
            assert length <= 2 * tol + 1e-9 * max(W, H)
            continue
        le_sorted = np.sort(le, axis=1)
        assert np.isin(le_sorted[:, 0] * N + le_sorted[:, 1], keys).all()
        a, d = c[0], c[1] - c[0]
        n = np.array([-d[1], d[0]]) / length
        vids = np.unique(le)
        off = np.abs((V[vids] - a) @ n)
        assert off.max() <= 2 * tol + 1e-9 * max(W, H), (off.max(), tol)
        t = (V[vids] - a) @ d / length ** 2
        assert t.min() * length <= 2 * tol + 1e-9 and (1 - t.max()) * length <= 2 * tol + 1e-9
        # a path: connected, one edge fewer than vertices
        assert len(le) == len(vids) - 1
        parent = {v: v for v in vids.tolist()}

        def find(v):
            while parent[v] != v:
                v = parent[v]
            return v

        for i, j in le.tolist():
            parent[find(i)] = find(j)
        assert len({find(v) for v in vids.tolist()}) == 1


# ----------------------------------------------------------------------------------
# Hostile scenes
# ----------------------------------------------------------------------------------
_NEAR = (0.0, 1e-12, 1e-8, 1e-6, 1e-4, 1e-2, 0.3, 1.0)


@st.composite
def frame_sizes(draw):
    kind = draw(st.sampled_from(["tiny", "normal", "wide", "tall", "any"]))
    if kind == "tiny":
        return (draw(st.integers(6, 24)), draw(st.integers(5, 24)))
    if kind == "normal":
        return draw(st.sampled_from([(640, 480), (640, 360), (480, 640), (800, 450), (512, 512)]))
    if kind == "wide":
        return (draw(st.integers(300, 2000)), draw(st.integers(6, 40)))
    if kind == "tall":
        return (draw(st.integers(6, 40)), draw(st.integers(300, 2000)))
    return (draw(st.floats(6.0, 1500.0)), draw(st.floats(6.0, 1500.0)))


@st.composite
def hostile_lines(draw, W, H, edge):
    """Feature lines that share ends, repeat, overlap, cross, hug the border, are tiny."""
    u = st.floats(0.0, 1.0)
    nx, ny = max(1, round(W / edge)), max(1, round(H / edge))

    def point():
        kind = draw(st.sampled_from(["free", "side", "ring", "corner"]))
        if kind == "free":
            return [draw(u) * W, draw(u) * H]
        if kind == "ring":  # exactly on a vertex of the frame's ring
            side = draw(st.integers(0, 3))
            return ([W * draw(st.integers(0, nx)) / nx, 0.0 if side == 0 else H] if side < 2
                    else [0.0 if side == 2 else W, H * draw(st.integers(0, ny)) / ny])
        delta = draw(st.sampled_from(_NEAR))
        if kind == "corner":
            return [min(W, delta) if draw(st.booleans()) else max(0.0, W - delta),
                    min(H, delta) if draw(st.booleans()) else max(0.0, H - delta)]
        side = draw(st.integers(0, 3))
        along = draw(u)
        return ([along * W, min(H, delta) if side == 0 else max(0.0, H - delta)] if side < 2
                else [min(W, delta) if side == 2 else max(0.0, W - delta), along * H])

    lines: list[tuple[list, list]] = []
    for _ in range(draw(st.integers(1, 8))):
        how = draw(st.sampled_from(["free", "free", "copies", "shared end", "collinear", "along side", "short",
                                    "through"] if lines else ["free", "along side", "short"]))
        if how == "free":
            p0, p1 = point(), point()
        elif how == "copies":
            lines += [lines[draw(st.integers(0, len(lines) - 1))]] * draw(st.sampled_from([1, 2, 50]))
            continue
        elif how == "shared end":
            q = lines[draw(st.integers(0, len(lines) - 1))][draw(st.integers(0, 1))]
            eps = draw(st.sampled_from(_NEAR))
            p0, p1 = [q[0] + eps, q[1]], point()
        elif how == "collinear":  # a part of another line, or running on past its end
            a, b = (np.asarray(p, float) for p in lines[draw(st.integers(0, len(lines) - 1))])
            t0, t1 = draw(st.floats(-0.5, 1.5)), draw(st.floats(-0.5, 1.5))
            p0, p1 = (a + t0 * (b - a)).tolist(), (a + t1 * (b - a)).tolist()
        elif how == "through":  # ends on another line
            a, b = (np.asarray(p, float) for p in lines[draw(st.integers(0, len(lines) - 1))])
            p0, p1 = (a + draw(u) * (b - a)).tolist(), point()
        elif how == "along side":
            delta = draw(st.sampled_from(_NEAR))
            if draw(st.booleans()):
                y = min(H, delta) if draw(st.booleans()) else max(0.0, H - delta)
                p0, p1 = [draw(u) * W, y], [draw(u) * W, y]
            else:
                x = min(W, delta) if draw(st.booleans()) else max(0.0, W - delta)
                p0, p1 = [x, draw(u) * H], [x, draw(u) * H]
        else:  # short
            p0 = point()
            r, ang = draw(st.sampled_from([1e-6, 1e-3, 0.1, 1.0, 3.0])), draw(st.floats(0, 2 * np.pi))
            p1 = [p0[0] + r * np.cos(ang), p0[1] + r * np.sin(ang)]
        p0 = np.clip(p0, 0, [W, H]).tolist()
        p1 = np.clip(p1, 0, [W, H]).tolist()
        if np.hypot(p1[0] - p0[0], p1[1] - p0[1]) > 1e-9:  # FeatureLine's own rule
            lines.append((p0, p1))
    return lines[:128]


@st.composite
def hostile_scenes(draw):
    W, H = draw(frame_sizes())
    # an edge length the warp could pick (it aims at ~450 vertices), or a finer one, up
    # to ~6000 vertices
    edge = max(draw(st.sampled_from([4.0, 6.0, 15.0, 28.0, 35.0])), float(np.sqrt(W * H / (0.866 * 6000))))
    lines, boxes = _lines_and_box(draw, W, H, edge)
    return (W, H), lines, edge, boxes


def _lines_and_box(draw, W, H, edge):
    """Hostile lines for a mesh of this edge length, and maybe one box (a fifth of the frame)."""
    lines = draw(hostile_lines(W, H, min(edge, max(W, H) / 2)))
    boxes = ()
    if draw(st.booleans()):
        x0, y0 = draw(st.floats(0, 0.8)) * W, draw(st.floats(0, 0.8)) * H
        boxes = ((x0, y0, x0 + 0.2 * W, y0 + 0.2 * H),)
    return lines, boxes


# ----------------------------------------------------------------------------------
# Tests
# ----------------------------------------------------------------------------------
@settings(max_examples=600, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(scene=hostile_scenes())
def test_mesh_of_hostile_lines_is_valid(child, scene):
    size, lines, edge, boxes = scene
    m = child.call(_mesh_arrays, size, lines, edge, boxes)
    check_mesh(m, size, lines)


def _pole_lines():
    # the detector's line on the pole of a 640x480 picture, cropped to 16:9: it ends on
    # the top side exactly at a vertex of the ring
    return [((320.0, 0.0), (320.0, 360.0))]


@pytest.mark.parametrize("size, lines", [
    ((640, 360), _pole_lines()),                                               # pole clip: end on a ring vertex
    ((640, 480), [((0, 300), (640, 310))] * 2),                                # two identical lines
    ((640, 480), [((10, 20), (600, 400))] * 50),                               # 50 copies of one line
    ((640, 480), [((0, 0), (640, 0))]),                                        # along the top side
    ((640, 480), [((0, 100), (0, 300))]),                                      # part of the left side
    ((640, 480), [((100, 100), (300, 200)), ((300, 200), (500, 50))]),         # a shared end
    ((640, 480), [((100, 100), (500, 400)), ((100, 400), (500, 100))]),        # crossing
    ((640, 480), [((100, 100), (400, 250)), ((200, 150), (600, 350))]),        # collinear, overlapping
    ((640, 480), [((100, 1e-6), (500, 300))]),                                 # 1e-6 from the top side
    ((640, 480), [((640 - 1e-8, 100), (300, 300))]),                           # 1e-8 from the right side
    ((640, 480), [((1e-4, 1e-4), (300, 300))]),                                # 1e-4 from a corner
    ((640, 480), [((320, 1e-5), (320, 480 - 1e-7)), ((0, 240), (640, 240))]),  # a cross near the sides
    ((6, 5), [((0, 0), (6, 5)), ((0, 5), (6, 0)), ((0, 2.5), (6, 2.5))]),      # tiny frame, three crossings
    ((2000, 8), [((0, 4), (2000, 4)), ((0, 0), (2000, 8))]),                   # extreme aspect
])
def test_mesh_of_known_crashers_is_valid(child, size, lines):
    m = child.call(_mesh_arrays, size, lines, 28.0)
    check_mesh(m, size, lines)


def test_check_mesh_catches_a_hole():
    """The checker itself: a mesh with a triangle dropped fails it."""
    m = _mesh_arrays((200, 100), [((0, 50), (200, 60))], 28.0)
    check_mesh(m, (200, 100), [((0, 50), (200, 60))])
    m["triangles"] = m["triangles"][1:]
    with pytest.raises(AssertionError):
        check_mesh(m, (200, 100), [((0, 50), (200, 60))])


def test_mesh_lines_keep_their_own_edges_when_they_share_vertices(child):
    """Two lines with a common end and a third one crossing both: each keeps a full path."""
    lines = [((100, 100), (300, 200)), ((300, 200), (500, 50)), ((200, 40), (200, 400))]
    m = child.call(_mesh_arrays, (640, 480), lines, 28.0)
    check_mesh(m, (640, 480), lines)
    V = m["vertices"]
    # the shared end is one vertex, on both lines' paths
    end = int(np.flatnonzero(np.all(V == (300, 200), axis=1))[0])
    assert end in m["line_edges"][0] and end in m["line_edges"][1]
    # the crossing of lines 0 and 2 is a vertex of both
    shared = set(np.unique(m["line_edges"][0]).tolist()) & set(np.unique(m["line_edges"][2]).tolist())
    assert len(shared) == 1
    assert V[shared.pop()] == pytest.approx((200, 150))


def test_mesh_edges_are_unchanged_for_plain_lines():
    """Lines far from each other and from the frame stay exactly on their lines."""
    lines = [((100, 100), (300, 120)), ((350, 300), (600, 420))]
    m = _mesh_arrays((640, 480), lines, 28.0)
    for (p0, p1), le in zip(lines, m["line_edges"]):
        d = np.subtract(p1, p0)
        n = np.array([-d[1], d[0]]) / np.linalg.norm(d)
        assert np.abs((m["vertices"][np.unique(le)] - p0) @ n).max() < 1e-9
    assert len(mesh_edges(m["triangles"])) > 0


def test_triangle_quality_is_scale_free_and_zero_for_a_flat_triangle():
    V = np.array([[0, 0], [1, 0], [0.5, np.sqrt(3) / 2], [2, 0]])
    T = np.array([[0, 1, 2], [0, 1, 3]])
    assert triangle_quality(V, T) == pytest.approx([np.sqrt(3) / 2, 0.0])
    assert triangle_quality(V * 1e4, T) == pytest.approx(triangle_quality(V, T))
    assert triangle_quality(np.zeros((3, 2)), np.array([[0, 1, 2]])).tolist() == [0.0]


# ----------------------------------------------------------------------------------
# Issue 10, item 4: a hand-held clip's frame, and the slivers still left after issue 8
# ----------------------------------------------------------------------------------
def _saved_frame(name: str):
    meta = json.loads((DATA / f"{name}.json").read_text())
    gray = cv2.imread(str(DATA / f"{name}_gray.png"), cv2.IMREAD_GRAYSCALE)
    assert gray is not None and gray.shape == (meta["elements"]["height"], meta["elements"]["width"])
    return meta, gray


def test_mesh_of_the_seascape_pan_frame_is_valid(child):
    """The clip of the report (a pan over a seascape: sea, sun, a sailboat), frame 21:
    the horizon ends 1.1e-4 px from the left side. The builder before 2aa07f5 moved that
    end onto the side after triangulating and flattened a triangle there (area 0, the
    warp's LinAlgError); its elements and grey I_S are saved, so the mesh is rebuilt
    exactly as the warp built it."""
    meta, gray = _saved_frame("seascape_pan_frame21")
    el = meta["elements"]
    m = child.call(_mesh_of_elements, el, gray, meta["edge_length"], meta["canny"])
    lines = [(ln["p0"], ln["p1"]) for ln in el["lines"]]
    check_mesh(m, (el["width"], el["height"]), lines)
    # the horizon alone, without Canny points: the smallest input that was flat
    horizon = [(el["lines"][0]["p0"], el["lines"][0]["p1"])]
    assert horizon[0][0][0] == pytest.approx(1.1e-4, rel=0.02)
    m = child.call(_mesh_arrays, (el["width"], el["height"]), horizon, meta["edge_length"])
    check_mesh(m, (el["width"], el["height"]), horizon)


@pytest.mark.parametrize("size, lines, edge", [
    # two overlapping lines along the left side of a 5-px strip: their points, 0.1 px
    # apart, took the ring points off the RIGHT side too (within 0.3 edge of a line's
    # point on the frame), and the triangles from the left side to the far vertices
    # had quality 5e-7 (7e-5 in the 6-px strips)
    ((5, 2562), [((0.0, 366.02), (0.0, 2095.46)), ((0.0, 0.0), (0.0, 1435.99))], 45.6),
    ((6, 640), [((0.0, 66.02), (0.0, 595.46)), ((0.0, 0.0), (0.0, 435.99))], 28.0),
    ((640, 6), [((66.02, 6.0), (595.46, 6.0)), ((0.0, 6.0), (435.99, 6.0))], 28.0),
    # edges of 430 px along a 5-px strip (the tolerance, 2 % of the short side, is then
    # far under 0.5 % of an edge): quality 2.4e-6 before edges were capped at four times
    # the short side, just above the floor
    ((1513.1804346480717, 5.0), [((1299.2215530009166, 0.0), (1296.356507506128, 0.0)),
                                 ((1513.1804346380718, 5.0), (0.0, 0.0)), ((1296.656507506128, 0.0), (0.0, 5.0)),
                                 ((264.70905433710874, 0.0), (0.0, 0.7306119344334073)),
                                 ((1297.4776452752235, 0.0), (1e-08, 4.99999999))], 432.49734791062906),
])
def test_mesh_of_a_thin_strip_has_no_sliver(child, size, lines, edge):
    m = child.call(_mesh_arrays, size, lines, edge)
    check_mesh(m, size, lines)


@st.composite
def pictures(draw, W: int, H: int, lines):
    """A grey picture with edges for Canny: flat, noise or boxes, with the lines drawn."""
    rng = np.random.RandomState(draw(st.integers(0, 2**31 - 1)))
    kind = draw(st.sampled_from(["flat", "noise", "boxes"]))
    g = np.full((H, W), 128, np.uint8)
    if kind == "noise":
        g = rng.randint(0, 256, (H, W)).astype(np.uint8)
    elif kind == "boxes":
        for _ in range(rng.randint(1, 20)):
            x0, y0 = int(rng.randint(0, W)), int(rng.randint(0, H))
            cv2.rectangle(g, (x0, y0), (x0 + int(rng.randint(1, W + 1)), y0 + int(rng.randint(1, H + 1))),
                          int(rng.randint(0, 256)), -1)
    for p0, p1 in lines[:20]:  # Canny fires along (and near) the feature lines too
        cv2.line(g, (int(p0[0]), int(p0[1])), (int(p1[0]), int(p1[1])), int(rng.randint(0, 256)),
                 int(rng.randint(1, 4)))
    return g


@st.composite
def scenes_with_pictures(draw):
    """Any frame from 5 px to 2000 px a side (strips too), any edge length MeshConfig
    takes, hostile lines, maybe a box, and a picture for the Canny points."""
    W = draw(st.integers(5, 2000))
    H = draw(st.integers(5, 2000)) if draw(st.booleans()) else draw(st.integers(5, 40))
    if draw(st.booleans()):
        W, H = H, W
    edge = draw(st.sampled_from([4.0, 6.0, 15.0, 28.0, 35.0, 60.0, 120.0, 500.0]))
    lines, boxes = _lines_and_box(draw, W, H, edge)
    return (W, H), lines, edge, boxes, draw(pictures(W, H, lines))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(scene=scenes_with_pictures())
def test_every_triangle_is_above_the_quality_floor(child, scene):
    """Property: whatever the frame, lines, edge length and picture, every triangle of
    M_S has twice its area at least MIN_QUALITY of its longest edge squared (and the
    rest of the mesh contract holds)."""
    size, lines, edge, boxes, gray = scene
    m = child.call(_mesh_arrays, size, lines, edge, boxes, gray)
    check_mesh(m, size, lines)
