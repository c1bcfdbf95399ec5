"""The triangle mesh M_S over I_S (paper §6, Fig. 4a).

Vertices are sampled uniformly, together with points on the frame boundary, on Canny
edges and on the feature lines; the triangulation is constrained Delaunay (Shewchuk's
Triangle, through the ``triangle`` package) with the feature lines and the frame
boundary as forced edges. Each triangle is tagged with the object that holds it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from .elements import Elements

__all__ = ["clip_segment", "MeshConfig", "Mesh", "build_mesh", "locate", "triangle_areas", "mesh_edges"]


@dataclass(frozen=True)
class MeshConfig:
    """How M_S is sampled.

    Parameters
    ----------
    edge_length : float
        Target average edge length in pixels (the paper uses 15–35).
    canny : bool
        Add points on Canny edges of the picture, when a picture is given.
    canny_thresholds : tuple of float
        Hysteresis thresholds of ``cv2.Canny``.
    """

    edge_length: float = 28.0
    canny: bool = True
    canny_thresholds: tuple[float, float] = (60.0, 160.0)

    def __post_init__(self) -> None:
        if not 4.0 <= self.edge_length <= 500.0:  # noqa: PLR2004
            raise ValueError(f"edge_length must lie in [4, 500] px, got {self.edge_length}")


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle mesh over a ``width × height`` frame.

    Attributes
    ----------
    vertices : ndarray of shape (N, 2), float64
    triangles : ndarray of shape (T, 3), int32, counter-clockwise in image coordinates
        (positive signed area with y down, see :func:`triangle_areas`).
    boundary : ndarray of shape (N,), int8
        Bit mask of the frame sides a vertex lies on: 1 left, 2 right, 4 top, 8 bottom.
    line_edges : list of ndarray (E, 2)
        Per feature line, the mesh edges that lie on it.
    object_of : ndarray of shape (T,), int
        Index of the object holding each triangle, or -1.
    """

    width: float
    height: float
    vertices: np.ndarray
    triangles: np.ndarray
    boundary: np.ndarray
    line_edges: list = field(default_factory=list)
    object_of: np.ndarray = field(default_factory=lambda: np.zeros(0, int))

    @property
    def n_vertices(self) -> int:
        return len(self.vertices)


def triangle_areas(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Signed areas; positive for the orientation :func:`build_mesh` produces.

    Examples
    --------
    >>> triangle_areas(np.array([[0, 0], [1, 0], [0, 1.]]), np.array([[0, 1, 2]]))
    array([0.5])
    """
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def mesh_edges(triangles: np.ndarray) -> np.ndarray:
    """Unique undirected edges (E, 2), lower index first."""
    e = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    e.sort(axis=1)
    return np.unique(e, axis=0)


def locate(mesh_vertices: np.ndarray, triangles: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The triangle holding each point and its barycentric coordinates.

    Points outside every triangle (numerically on the frame's edge) take the triangle
    whose barycentric coordinates are least negative.

    Returns
    -------
    tri : ndarray of shape (P,), int
    bary : ndarray of shape (P, 3), float64
        ``point = Σ bary[k] · vertices[triangles[tri, k]]``.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    a, b, c = (mesh_vertices[triangles[:, k]] for k in range(3))
    v0, v1 = b - a, c - a
    det = v0[:, 0] * v1[:, 1] - v0[:, 1] * v1[:, 0]  # (T,)
    d = pts[:, None, :] - a[None]  # (P, T, 2)
    l1 = (d[..., 0] * v1[:, 1] - d[..., 1] * v1[:, 0]) / det
    l2 = (v0[:, 0] * d[..., 1] - v0[:, 1] * d[..., 0]) / det
    l0 = 1.0 - l1 - l2
    worst = np.minimum(np.minimum(l0, l1), l2)
    tri = np.argmax(worst, axis=1)
    idx = np.arange(len(pts))
    bary = np.stack([l0[idx, tri], l1[idx, tri], l2[idx, tri]], 1)
    return tri, bary


def _thin(points: np.ndarray, spacing: float, taken: list[np.ndarray], width: float, height: float) -> np.ndarray:
    """Keep roughly one point per ``spacing``, none closer than that to ``taken``."""
    from scipy.spatial import cKDTree

    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(pts) == 0:
        return pts
    existing = np.concatenate(taken) if taken else np.zeros((0, 2))
    if len(existing):
        d, _ = cKDTree(existing).query(pts, k=1)
        pts = pts[d >= spacing]
    if len(pts) == 0:
        return pts
    cells = np.floor(pts / spacing).astype(np.int64)
    _, first = np.unique(cells[:, 0] * 1_000_003 + cells[:, 1], return_index=True)
    pts = pts[np.sort(first)]
    # neighbours across a cell corner can still be close: drop the later of each pair
    pairs = cKDTree(pts).query_pairs(0.6 * spacing, output_type="ndarray")
    if len(pairs):
        drop = np.zeros(len(pts), bool)
        for i, j in pairs:
            if not drop[i]:
                drop[j] = True
        pts = pts[~drop]
    return pts


def clip_segment(p0, p1, width, height):
    """Clip a segment to the frame (Liang–Barsky); None when nothing is left."""
    x0, y0 = p0
    dx, dy = p1[0] - x0, p1[1] - y0
    t0, t1 = 0.0, 1.0
    for p, q in ((-dx, x0), (dx, width - x0), (-dy, y0), (dy, height - y0)):
        if p == 0:
            if q < 0:
                return None
            continue
        r = q / p
        if p < 0:
            t0 = max(t0, r)
        else:
            t1 = min(t1, r)
    if t1 - t0 <= 1e-9:
        return None
    return np.array([x0 + t0 * dx, y0 + t0 * dy]), np.array([x0 + t1 * dx, y0 + t1 * dy])


def build_mesh(elements: Elements, *, gray: np.ndarray | None = None, config: MeshConfig | None = None,
               rng: np.random.RandomState | None = None) -> Mesh:
    """Sample and triangulate M_S over the frame of ``elements``.

    Parameters
    ----------
    elements : Elements
        Objects and lines in the frame's own pixels (I_S).
    gray : ndarray of shape (H, W), uint8, optional
        The picture, for Canny edge points.
    config : MeshConfig, optional
    rng : numpy.random.RandomState, optional
        Jitter of the uniform samples (fixed seed by default: the mesh is deterministic).

    Examples
    --------
    >>> from engine.elements import Elements
    >>> m = build_mesh(Elements(200, 100))
    >>> bool((triangle_areas(m.vertices, m.triangles) > 0).all())
    True
    """
    import triangle as tr

    cfg = config or MeshConfig()
    W, H = float(elements.width), float(elements.height)
    L = float(min(cfg.edge_length, max(W, H) / 2.0))
    rng = rng if rng is not None else np.random.RandomState(2376609660)

    # boundary: corners and evenly spaced points along each side
    nx, ny = max(1, int(round(W / L))), max(1, int(round(H / L)))
    xs, ys = np.linspace(0, W, nx + 1), np.linspace(0, H, ny + 1)
    ring = np.concatenate([
        np.stack([xs, np.zeros_like(xs)], 1)[:-1],
        np.stack([np.full_like(ys, W), ys], 1)[:-1],
        np.stack([xs[::-1], np.full_like(xs, H)], 1)[:-1],
        np.stack([np.zeros_like(ys), ys[::-1]], 1)[:-1],
    ])
    n_ring = len(ring)
    segments = [[i, (i + 1) % n_ring] for i in range(n_ring)]
    markers = [1] * n_ring
    points = [ring]
    n = n_ring

    # feature lines: points every L/2, consecutive ones joined by forced edges
    for li, ln in enumerate(elements.lines):
        clipped = clip_segment(np.array(ln.p0), np.array(ln.p1), W, H)
        if clipped is None:
            continue
        a, b = clipped
        k = max(1, int(np.ceil(np.hypot(*(b - a)) / (0.5 * L))))
        t = np.linspace(0.0, 1.0, k + 1)[:, None]
        pts = a + t * (b - a)
        # keep the line's points off the boundary ring's spacing trouble: snap ends
        points.append(pts)
        segments += [[n + j, n + j + 1] for j in range(k)]
        markers += [li + 2] * k
        n += len(pts)

    taken = list(points)
    extra = []
    if cfg.canny and gray is not None:
        g = np.asarray(gray)
        if g.shape[:2] == (int(round(H)), int(round(W))):
            edges = cv2.Canny(g, *cfg.canny_thresholds)
            ey, ex = np.nonzero(edges)
            if len(ex):
                sel = rng.permutation(len(ex))[: 4000]
                cand = np.stack([ex[sel] + 0.5, ey[sel] + 0.5], 1).astype(np.float64)
                canny_pts = _thin(cand, 0.7 * L, taken, W, H)
                taken.append(canny_pts)
                extra.append(canny_pts)
    # uniform samples: a jittered hexagonal grid, thinned against everything above
    row_h = L * np.sqrt(3) / 2
    gy = np.arange(row_h / 2, H, row_h)
    grid = []
    for r, y in enumerate(gy):
        gx = np.arange((L / 2) * (1 + (r % 2)), W, L)
        grid.append(np.stack([gx, np.full_like(gx, y)], 1))
    if grid:
        uni = np.concatenate(grid)
        uni = uni + rng.uniform(-0.15 * L, 0.15 * L, uni.shape)
        uni = uni[(uni[:, 0] > 0.3 * L) & (uni[:, 0] < W - 0.3 * L) & (uni[:, 1] > 0.3 * L) & (uni[:, 1] < H - 0.3 * L)]
        extra.append(_thin(uni, 0.75 * L, taken, W, H))
    V = np.concatenate(points + extra)
    S = np.asarray(segments, dtype=np.int32)
    out = tr.triangulate({"vertices": V, "segments": S, "segment_markers": np.asarray(markers, np.int32)}, "pQ")
    verts = np.asarray(out["vertices"], dtype=np.float64)
    tris = np.asarray(out["triangles"], dtype=np.int32)
    # orientation: positive signed area in image coordinates
    flip = triangle_areas(verts, tris) < 0
    tris[flip] = tris[flip][:, [0, 2, 1]]
    # drop slivers Triangle may leave where a line ends on the boundary
    keep = np.abs(triangle_areas(verts, tris)) > 1e-9
    tris = tris[keep]

    eps = 1e-6 * max(W, H)
    verts[:, 0] = np.where(np.abs(verts[:, 0]) < eps, 0.0, np.where(np.abs(verts[:, 0] - W) < eps, W, verts[:, 0]))
    verts[:, 1] = np.where(np.abs(verts[:, 1]) < eps, 0.0, np.where(np.abs(verts[:, 1] - H) < eps, H, verts[:, 1]))
    boundary = ((verts[:, 0] == 0) * 1 + (verts[:, 0] == W) * 2 + (verts[:, 1] == 0) * 4
                + (verts[:, 1] == H) * 8).astype(np.int8)

    segs = np.asarray(out.get("segments", np.zeros((0, 2))), dtype=np.int64).reshape(-1, 2)
    smark = np.asarray(out.get("segment_markers", np.zeros(0)), dtype=np.int64).ravel()
    line_edges = [segs[smark == li + 2] for li in range(len(elements.lines))]

    # tag triangles by the object holding their centroid
    object_of = np.full(len(tris), -1, dtype=np.int64)
    if elements.objects:
        cent = verts[tris].mean(1)
        label = np.full((int(np.ceil(H)) + 1, int(np.ceil(W)) + 1), -1, np.int32)
        # paint larger objects first so that small ones on top keep their triangles
        order = sorted(range(len(elements.objects)), key=lambda k: -elements.objects[k].area)
        for k in order:
            o = elements.objects[k]
            if o.polygon is not None:
                poly = o.polygon
            else:
                x0, y0, x1, y1 = o.bbox
                poly = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
            if o.mask is not None:
                ox, oy = o.mask_origin
                mh, mw = o.mask.shape
                sub = label[oy:oy + mh, ox:ox + mw]
                sub[o.mask[: sub.shape[0], : sub.shape[1]]] = k
            else:
                cv2.fillPoly(label, [np.round(poly * 16).astype(np.int32)], int(k), cv2.LINE_8, shift=4)
        ci = np.clip(cent.astype(int), 0, [label.shape[1] - 1, label.shape[0] - 1])
        object_of = label[ci[:, 1], ci[:, 0]].astype(np.int64)
    return Mesh(W, H, verts, tris, boundary, line_edges, object_of)
