"""engine/mesh.py: M_S is a valid triangulation of the frame, checked from its arrays
with plain numpy (cross products, edge counts), not with the module's own helpers."""

from __future__ import annotations

import numpy as np
import pytest

from engine import Elements, FeatureLine, SalientObject
from engine.mesh import MeshConfig, build_mesh, clip_segment, locate, mesh_edges
from engine.synthetic import random_elements


def _signed_areas(V, T):
    a, b, c = V[T[:, 0]], V[T[:, 1]], V[T[:, 2]]
    u, v = b - a, c - a
    return 0.5 * (u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])


def _meshes():
    yield "empty", build_mesh(Elements(320, 240))
    yield "tall", build_mesh(Elements(90, 400, objects=(SalientObject.from_bbox((20, 100, 70, 200)),)))
    el = Elements(640, 480, objects=(SalientObject.from_polygon([(300, 100), (420, 140), (360, 260)]),),
                  lines=(FeatureLine.from_points((0, 300), (640, 310)), FeatureLine.from_points((100, 0), (140, 480))))
    yield "crossing lines", build_mesh(el, config=MeshConfig(edge_length=20))
    for seed in (1, 2):
        el = random_elements(np.random.RandomState(seed), size_wh=(500, 375), n_objects=2, n_lines=2)
        yield f"random {seed}", build_mesh(el)


MESHES = dict(_meshes())


@pytest.mark.parametrize("name", list(MESHES))
def test_triangles_are_counter_clockwise_and_tile_the_frame(name):
    m = MESHES[name]
    V, T = m.vertices, m.triangles
    assert T.min() >= 0 and T.max() < len(V)
    assert len(np.unique(T)) == len(V)  # no vertex left unused
    areas = _signed_areas(V, T)
    assert (areas > 0).all()  # counter-clockwise with y down
    assert areas.sum() == pytest.approx(m.width * m.height, rel=1e-9)  # with no fold, the sum is the cover
    assert (V[:, 0] >= 0).all() and (V[:, 0] <= m.width).all() and (V[:, 1] >= 0).all() and (V[:, 1] <= m.height).all()
    assert len(np.unique(np.round(V, 9), axis=0)) == len(V)  # no two vertices on one point


@pytest.mark.parametrize("name", list(MESHES))
def test_the_boundary_is_the_frame(name):
    """Every edge is shared by at most two triangles; those used once (the boundary)
    lie on the frame's sides and add up to its perimeter, and the boundary flags agree
    with the coordinates."""
    m = MESHES[name]
    V, T = m.vertices, m.triangles
    W, H = m.width, m.height
    e = np.sort(np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]]), axis=1)
    edges, counts = np.unique(e, axis=0, return_counts=True)
    assert counts.max() <= 2
    once = edges[counts == 1]
    a, b = V[once[:, 0]], V[once[:, 1]]
    on_side = ((a[:, 0] == 0) & (b[:, 0] == 0)) | ((a[:, 0] == W) & (b[:, 0] == W)) \
        | ((a[:, 1] == 0) & (b[:, 1] == 0)) | ((a[:, 1] == H) & (b[:, 1] == H))
    assert on_side.all()
    assert np.hypot(*(b - a).T).sum() == pytest.approx(2 * (W + H), rel=1e-9)
    for corner in ((0, 0), (W, 0), (W, H), (0, H)):
        assert (np.abs(V - corner).max(1) == 0).sum() == 1
    expect = (1 * (V[:, 0] == 0) + 2 * (V[:, 0] == W) + 4 * (V[:, 1] == 0) + 8 * (V[:, 1] == H))
    np.testing.assert_array_equal(m.boundary, expect)
    np.testing.assert_array_equal(mesh_edges(T), edges)


def test_line_edges_lie_on_their_lines_and_chain_from_end_to_end():
    p0, p1 = np.array([0.0, 300.0]), np.array([640.0, 310.0])
    m = MESHES["crossing lines"]
    edges = np.asarray(m.line_edges[0])
    d = (p1 - p0) / np.linalg.norm(p1 - p0)
    n = np.array([-d[1], d[0]])
    pts = m.vertices[np.unique(edges)]
    assert np.abs((pts - p0) @ n).max() < 1e-6
    t = np.sort((m.vertices[edges] - p0) @ d, axis=1)  # each edge as an interval along the line
    t = t[np.argsort(t[:, 0])]
    assert t[0, 0] == pytest.approx(0, abs=1e-6) and t[-1, 1] == pytest.approx(np.linalg.norm(p1 - p0), rel=1e-9)
    np.testing.assert_allclose(t[1:, 0], t[:-1, 1], atol=1e-6)  # no gap, no overlap


def test_object_tags_are_the_triangles_inside_the_object():
    box = (100.0, 80.0, 220.0, 200.0)
    m = build_mesh(Elements(400, 300, objects=(SalientObject.from_bbox(box),)))
    c = m.vertices[m.triangles].mean(1)
    inside = (c[:, 0] > box[0]) & (c[:, 0] < box[2]) & (c[:, 1] > box[1]) & (c[:, 1] < box[3])
    tagged = m.object_of == 0
    assert tagged.any()
    assert not (tagged & ~inside).any()  # a tagged triangle's centroid is in the box
    # ... and the triangles well inside the box are all tagged
    deep = (c[:, 0] > box[0] + 30) & (c[:, 0] < box[2] - 30) & (c[:, 1] > box[1] + 30) & (c[:, 1] < box[3] - 30)
    assert deep.any() and tagged[deep].all()


def test_locate_gives_barycentric_coordinates_that_rebuild_the_point():
    m = MESHES["random 1"]
    rng = np.random.RandomState(3)
    pts = rng.uniform([0, 0], [m.width, m.height], (200, 2))
    tri, bary = locate(m.vertices, m.triangles, pts)
    assert (bary >= -1e-9).all()
    np.testing.assert_allclose(bary.sum(1), 1.0, atol=1e-12)
    rebuilt = np.einsum("pk,pkd->pd", bary, m.vertices[m.triangles[tri]])
    np.testing.assert_allclose(rebuilt, pts, atol=1e-9)


@pytest.mark.parametrize("p0, p1, expect", [
    ((-10, 50), (110, 50), ((0, 50), (100, 50))),  # through both sides
    ((20, 20), (80, 60), ((20, 20), (80, 60))),  # inside: unchanged
    ((-50, -50), (150, 150), ((0, 0), (100, 100))),  # the diagonal, corner to corner
    ((50, -10), (50, 200), ((50, 0), (50, 100))),  # vertical
    ((120, 10), (150, 90), None),  # wholly outside
    ((0, -5), (0, -1), None),  # on a side's line, outside the frame
])
def test_clip_segment_on_a_100_px_square(p0, p1, expect):
    got = clip_segment(np.array(p0, float), np.array(p1, float), 100, 100)
    if expect is None:
        assert got is None
    else:
        np.testing.assert_allclose(np.array(got), np.array(expect, float), atol=1e-12)


@pytest.mark.parametrize("edge_length", [3.9, 501.0])
def test_mesh_config_refuses_an_edge_length_out_of_range(edge_length):
    with pytest.raises(ValueError, match="edge_length"):
        MeshConfig(edge_length=edge_length)
