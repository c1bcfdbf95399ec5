"""Rendering the aesthetic warp I_U (paper §6): texture-map M_S onto M_U.

The warp solver moves the vertices of the mesh M_S (pixel coordinates of I_S, the crop
window resampled to ``W_S × H_S``) to M_U (pixel coordinates of the output I_U,
``W_U × H_U``). Rendering is a backward, piecewise-affine map: every output pixel
centre lies in one triangle of M_U, whose barycentric coordinates give the point of
M_S it shows; ``cv2.remap`` then samples the frame there.

Coordinates are continuous: pixel ``(r, c)`` has its centre at ``(c + 0.5, r + 0.5)``
and an image spans ``[0, W] × [0, H]``. OpenCV's maps use index coordinates (centre
at ``(c, r)``), so the maps returned here are ``continuous - 0.5``.

How the map is built
--------------------
Exactly, per pixel, without a per-triangle Python loop:

1. Each triangle of M_U is cut into row runs: for every pixel row whose centre line
   crosses it, the half-open interval of pixel centres inside (a top-left fill rule,
   so triangles sharing an edge split the pixels of that edge between them and, since
   the shared edge is evaluated from the same two vertices in the same order by both,
   exactly tile the row). All runs are computed at once with numpy.
2. The runs are sorted by ``(row, column)``; each run is extended to the start of the
   next one and the first run of a row to column 0, so the runs tile the output grid.
3. A valid mesh covers every pixel centre exactly once (shared edges are the same
   floats in both triangles), which one sum checks. Otherwise (a gap between the mesh
   and the frame border, a skipped degenerate sliver) each uncovered pixel takes the
   affine map of the triangle holding the nearest covered pixel
   (``cv2.distanceTransformWithLabels``), extrapolated. Along a shared edge the two
   affine maps agree, so a neighbour's extrapolation continues the map: no holes, no
   seams.
4. Along a run the map is ``a · c + k`` with ``a`` the triangle's first Jacobian column
   and ``k`` a per-run constant, so the whole map is two ``np.repeat`` of per-run
   tables and one multiply-add, in float32, in bands of rows that stay in cache.

A map sampled on a coarser grid and bilinearly upsampled would save only part of the
last step, and it is not exact where a grid cell straddles an edge across which the
Jacobian jumps. Measured against this exact map at 1024×768 on a 32-px grid mesh under
a smooth zoom: with vertices also jittered by ±3 px the maximum error is 0.27 px at a
step of 2 and 0.56 px at 4 (0.03 and 0.10 px without the jitter), above the 0.05 px
one can afford. The exact map meets the speed budget, so it is what is built.

Sampling: by default the float map is converted once to OpenCV's fixed-point maps
(``cv2.convertMaps``, positions quantised to 1/32 px, the representation
``cv2.warpAffine`` uses), and ``cv2.remap`` on those takes 2.2 ms at 1024×768 on one
core against 4.0 ms on the float map. OpenCV 5 samples float maps at full precision
for ``INTER_LINEAR`` and ``INTER_CUBIC``, so the two differ by up to 1/64 px times the
image gradient (a few grey levels on pixel noise, nothing on natural images);
``fixed_point=False`` samples the float map instead.
"""

from __future__ import annotations

import math
import numbers

import cv2
import numpy as np

from .validate import check_frame

__all__ = ["BAND_PIXELS", "WarpRenderer", "inverse_map", "render_warp"]

_INTERPOLATIONS = {
    cv2.INTER_NEAREST: "INTER_NEAREST",
    cv2.INTER_LINEAR: "INTER_LINEAR",
    cv2.INTER_CUBIC: "INTER_CUBIC",
    cv2.INTER_LANCZOS4: "INTER_LANCZOS4",
}
_BORDERS = {
    cv2.BORDER_CONSTANT: "BORDER_CONSTANT",
    cv2.BORDER_REPLICATE: "BORDER_REPLICATE",
    cv2.BORDER_REFLECT: "BORDER_REFLECT",
    cv2.BORDER_WRAP: "BORDER_WRAP",
    cv2.BORDER_REFLECT_101: "BORDER_REFLECT_101",
}
_FRAME_DTYPES = (np.uint8, np.uint16, np.int16, np.float32, np.float64)
# Twice the area (px²) under which an output triangle is treated as degenerate: it gets
# no pixels (its neighbours cover them) and its ill-conditioned affine map is not used.
_MIN_AREA2 = 1e-9
#: Pixels per band of rows in which the backward map is expanded (256 KiB of float32
#: pairs): the temporaries stay in cache. A speed setting only; the map does not
#: depend on it (the tests run with small bands too).
BAND_PIXELS = 32768
# packed sort key of a run: row (15 bits) | first column (16 bits) | triangle (32 bits)
_COL_SHIFT, _ROW_SHIFT = 32, 48
_TRI_MASK, _COL_MASK = (1 << 32) - 1, (1 << 16) - 1
_MAX_SIDE = 32767  # cv2.remap and its fixed-point maps index with int16


# ----------------------------------------------------------------------------------
# Validation
# ----------------------------------------------------------------------------------
def _check_points(points, name: str, n: int | None = None) -> np.ndarray:
    try:
        a = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an (N, 2) array of numbers, got {type(points).__name__}") from None
    if a.ndim != 2 or a.shape[1] != 2 or a.shape[0] < 3:
        raise ValueError(f"{name} must have shape (N, 2) with N >= 3, got {a.shape}")
    if n is not None and a.shape[0] != n:
        raise ValueError(f"{name} must have the same shape as src ({n}, 2), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} has NaN or infinite values")
    return a


def _check_triangles(triangles, n: int) -> np.ndarray:
    a = np.asarray(triangles)
    if a.dtype == bool or not np.issubdtype(a.dtype, np.integer):
        raise ValueError(f"triangles must be integer vertex indices, got dtype {a.dtype}")
    if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] == 0:
        raise ValueError(f"triangles must have shape (T, 3) with T >= 1, got {a.shape}")
    lo, hi = int(a.min()), int(a.max())
    if lo < 0 or hi >= n:
        raise ValueError(f"triangles must index vertices in [0, {n - 1}], got values in [{lo}, {hi}]")
    return a.astype(np.intp, copy=False)


def _check_size(size, name: str) -> tuple[int, int]:
    try:
        w, h = size
        w, h = int(_index(w)), int(_index(h))
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a (width, height) pair of integers, got {size!r}") from None
    if not (0 < w <= _MAX_SIDE and 0 < h <= _MAX_SIDE):
        raise ValueError(f"{name} must be positive and at most {_MAX_SIDE}, got {(w, h)}")
    return w, h


def _index(v):
    if isinstance(v, (bool, np.bool_)):
        raise TypeError
    if isinstance(v, numbers.Integral):
        return v
    if isinstance(v, numbers.Real) and float(v).is_integer():
        return int(v)
    raise TypeError


def _check_window(window) -> tuple[float, float, float, float]:
    if all(hasattr(window, k) for k in ("x", "y", "w", "h")):  # engine.CropWindow
        window = (window.x, window.y, window.w, window.h)
    try:
        x, y, w, h = (float(v) for v in window)
    except (TypeError, ValueError):
        raise ValueError(f"window must be (x, y, w, h) numbers or a CropWindow, got {window!r}") from None
    if not all(math.isfinite(v) for v in (x, y, w, h)) or w <= 0 or h <= 0:
        raise ValueError(f"window must be finite with w > 0 and h > 0, got {(x, y, w, h)}")
    return x, y, w, h


def _check_interp(interpolation, border) -> None:
    if interpolation not in _INTERPOLATIONS:
        names = ", ".join(f"cv2.{v}" for v in _INTERPOLATIONS.values())
        raise ValueError(f"interpolation must be one of {names}, got {interpolation!r}")
    if border not in _BORDERS:
        names = ", ".join(f"cv2.{v}" for v in _BORDERS.values())
        raise ValueError(f"border must be one of {names}, got {border!r}")


def _window_affine(window, source_size_wh) -> np.ndarray | None:
    """The 2×3 map from I_S to input coordinates (continuous), or None for identity."""
    if window is None:
        if source_size_wh is not None:
            _check_size(source_size_wh, "source_size_wh")
        return None
    if source_size_wh is None:
        raise ValueError("source_size_wh (the size of I_S) is required when window is given")
    ws, hs = _check_size(source_size_wh, "source_size_wh")
    x, y, w, h = _check_window(window)
    return np.array([[w / ws, 0.0, x], [0.0, h / hs, y]])


# ----------------------------------------------------------------------------------
# The map
# ----------------------------------------------------------------------------------
def _triangle_affines(src: np.ndarray, dst: np.ndarray, triangles: np.ndarray):
    """Per triangle, the 2×3 affine map output -> I_S (continuous coordinates).

    Returns ``(M, area2)``: ``M`` (T, 2, 3) float64 and ``|det|`` of the output edge
    matrix (twice the output area). Degenerate triangles get a finite, unused ``M``.
    """
    d0, d1, d2 = dst[triangles[:, 0]], dst[triangles[:, 1]], dst[triangles[:, 2]]
    s0, s1, s2 = src[triangles[:, 0]], src[triangles[:, 1]], src[triangles[:, 2]]
    e1, e2 = d1 - d0, d2 - d0
    f1, f2 = s1 - s0, s2 - s0
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    area2 = np.abs(det)
    inv = 1.0 / np.where(area2 > _MIN_AREA2, det, 1.0)
    # E^-1 with E = [e1 e2] (columns), J = F E^-1 with F = [f1 f2]
    i00, i01 = e2[:, 1] * inv, -e2[:, 0] * inv
    i10, i11 = -e1[:, 1] * inv, e1[:, 0] * inv
    M = np.empty((len(triangles), 2, 3))
    M[:, :, 0] = f1 * i00[:, None] + f2 * i10[:, None]
    M[:, :, 1] = f1 * i01[:, None] + f2 * i11[:, None]
    M[:, :, 2] = s0 - M[:, :, 0] * d0[:, :1] - M[:, :, 1] * d0[:, 1:]
    return M, area2


def _edge(xa, ya, xb, yb):
    """An edge from its top end: ``(x_top, y_top, slope)`` with x = x_top + (y - y_top)·slope.

    From the same two vertices in the same order in both triangles of a shared edge:
    both get the same x, bit for bit.
    """
    dy = yb - ya
    return xa, ya, np.divide(xb - xa, dy, out=np.zeros_like(dy), where=dy > 0)


def _edge_x(edge, idx, y):
    """Where edge ``idx`` of the table ``edge`` (:func:`_edge`) crosses the line ``y``."""
    # np.take on 1-D arrays: several times faster than fancy indexing of (R, 3)
    xa, ya, s = (np.take(v, idx) for v in edge)
    return xa + (y - ya) * s


def _spans(dst: np.ndarray, triangles: np.ndarray, area2: np.ndarray, out_wh):
    """Step 1 of the module's notes: each triangle's row runs, ``(tri, rows, c0, c1)``.

    Run ``i`` holds the pixel centres ``c0[i] <= c < c1[i]`` of row ``rows[i]`` inside
    triangle ``tri[i]`` (top-left fill rule); empty runs and degenerate triangles are
    left out. Raises ValueError when no triangle covers a pixel centre.
    """
    W, H = out_wh
    T = len(triangles)
    P = dst[triangles]  # (T, 3, 2)
    order = np.argsort(P[:, :, 1], axis=1, kind="stable")
    P = np.take_along_axis(P, order[:, :, None], axis=1)
    x0, x1, x2 = P[:, 0, 0], P[:, 1, 0], P[:, 2, 0]
    y0, y1, y2 = P[:, 0, 1], P[:, 1, 1], P[:, 2, 1]
    # rows whose centre y = r + 0.5 satisfies y0 <= y < y2
    r0 = np.clip(np.ceil(y0 - 0.5), 0, H).astype(np.int64)
    r1 = np.clip(np.ceil(y2 - 0.5), 0, H).astype(np.int64)
    n = np.where(area2 > _MIN_AREA2, np.maximum(r1 - r0, 0), 0)
    total = int(n.sum())
    if total == 0:
        raise ValueError(f"dst must cover the output frame {W}×{H}; its triangles cover no pixel centre")
    keep = np.flatnonzero(n)
    n = n[keep]
    tri = np.repeat(keep, n)
    rows = np.arange(total) + np.repeat(r0[keep] - (np.cumsum(n) - n), n)

    y = rows + 0.5
    x_long = _edge_x(_edge(x0, y0, x2, y2), tri, y)
    upper, lower = _edge(x0, y0, x1, y1), _edge(x1, y1, x2, y2)
    short = [np.concatenate([u, v]) for u, v in zip(upper, lower)]
    x_short = _edge_x(short, tri + T * (y >= np.take(y1, tri)), y)
    c0 = np.clip(np.ceil(np.minimum(x_long, x_short) - 0.5), 0, W).astype(np.int64)
    c1 = np.clip(np.ceil(np.maximum(x_long, x_short) - 0.5), 0, W).astype(np.int64)
    ok = c1 > c0
    if not ok.any():
        raise ValueError(f"dst must cover the output frame {W}×{H}; its triangles cover no pixel centre")
    return tri[ok], rows[ok], c0[ok], c1[ok]


def _rasterise(dst: np.ndarray, triangles: np.ndarray, area2: np.ndarray, out_wh):
    """Row runs of the output triangles that tile the ``H × W`` grid, row-major.

    Returns ``(tri, rows, lengths, row_ptr, gaps)``: run ``i`` covers ``lengths[i]``
    pixels of row ``rows[i]`` with triangle ``tri[i]``; the runs in this order cover the
    flattened grid exactly once, and row ``r`` holds runs ``row_ptr[r]:row_ptr[r+1]``.
    ``gaps`` is None, or ``(pixels, triangles)`` for the pixels no triangle covers (see
    :func:`_gap_fill`), whose values from the runs are to be replaced.
    """
    W, H = out_wh
    tri, rows, c0, c1 = _spans(dst, triangles, area2, out_wh)

    # sort runs row-major by one packed key (row | column | triangle): np.sort of
    # int64 is SIMD and faster than argsort plus three permutations
    key = np.sort((rows << _ROW_SHIFT) | (c0 << _COL_SHIFT) | tri)
    counts = np.bincount(key >> _ROW_SHIFT, minlength=H)
    if not counts.all():  # a placeholder run for each row no triangle crosses
        key = np.sort(np.concatenate([key, np.flatnonzero(counts == 0) << _ROW_SHIFT]))
        counts = np.bincount(key >> _ROW_SHIFT, minlength=H)
    s_tri = key & _TRI_MASK
    s_c0 = (key >> _COL_SHIFT) & _COL_MASK
    s_rows = key >> _ROW_SHIFT

    # extend each run to the next one; the first run of a row starts at column 0
    row_ptr = np.zeros(H + 1, np.int64)
    np.cumsum(counts, out=row_ptr[1:])
    s_c0[row_ptr[:-1]] = 0
    lengths = np.diff(s_rows * W + s_c0, append=H * W)
    # The triangles of a valid mesh tile the pixel centres exactly (a shared edge is the
    # same floats in both), so fewer covered pixels than the frame has means gaps
    gaps = None
    if int((c1 - c0).sum()) != H * W:
        gaps = _gap_fill(rows, c0, c1, s_tri, lengths, out_wh)
    return s_tri, s_rows, lengths, row_ptr, gaps


def _gap_fill(rows, c0, c1, tri_tiled, lengths, out_wh):
    """The pixels no run covers, and for each the triangle of the nearest covered pixel.

    Rare (gaps between the mesh and the frame border, skipped slivers), so written for
    clarity. Returns ``(pixels, triangles)``, flat pixel and triangle indices, or None.
    """
    W, H = out_wh
    n = H * W
    edges = np.bincount(rows * W + c0, minlength=n + 1) - np.bincount(rows * W + c1, minlength=n + 1)
    covered = np.cumsum(edges[:n]) > 0
    if covered.all():  # runs overlapped (a fold-over) without leaving gaps
        return None
    # each uncovered pixel gets the label of its nearest covered ("zero") pixel
    uncovered = (~covered).reshape(H, W).astype(np.uint8)
    _, labels = cv2.distanceTransformWithLabels(uncovered, cv2.DIST_L2, 5, labelType=cv2.DIST_LABEL_PIXEL)
    labels = labels.ravel()
    where = np.flatnonzero(covered)
    pixel_of_label = np.zeros(int(labels.max()) + 1, np.int64)
    pixel_of_label[labels[where]] = where
    pixels = np.flatnonzero(~covered)
    tri_of_pixel = np.repeat(tri_tiled, lengths)
    return pixels, tri_of_pixel[pixel_of_label[labels[pixels]]]


def _expand(M: np.ndarray, runs, out_wh, affine: np.ndarray | None, out: np.ndarray | None = None) -> np.ndarray:
    """The (H, W, 2) float32 map in input index coordinates from per-triangle affines."""
    W, H = out_wh
    tri, rows, lengths, row_ptr, gaps = runs
    if affine is not None:  # compose with the window: input = A[:, :2] @ I_S + A[:, 2]
        M = affine[None, :, :2] @ M
        M[:, :, 2] += affine[:, 2]
    # Output pixel (r, c) is the point (c + 0.5, r + 0.5); OpenCV wants input index
    # coordinates (continuous - 0.5). In row r of a run: map = a·c + k0 + r·dk.
    a = M[:, :, 0]
    k0 = 0.5 * M[:, :, 0] + 0.5 * M[:, :, 1] + M[:, :, 2] - 0.5
    dk = M[:, :, 1]
    rowsf = rows.astype(np.float64)
    a_run = np.empty((tri.size, 2), np.float32)
    k_run = np.empty((tri.size, 2), np.float32)
    for ch in (0, 1):  # 1-D np.take: far faster than fancy indexing of (R, 2) rows
        a_run[:, ch] = np.take(np.ascontiguousarray(a[:, ch]), tri)
        k_run[:, ch] = np.take(np.ascontiguousarray(k0[:, ch]), tri) + np.take(
            np.ascontiguousarray(dk[:, ch]), tri) * rowsf
    if out is None:
        out = np.empty((H, W, 2), np.float32)
    cols = _columns(W)
    # in bands of rows: the temporaries stay in cache and are not fresh pages
    step = max(1, BAND_PIXELS // W)
    for r in range(0, H, step):
        r2 = min(H, r + step)
        i, j = row_ptr[r], row_ptr[r2]
        band = np.repeat(a_run[i:j], lengths[i:j], axis=0).reshape(r2 - r, W, 2)
        band *= cols
        np.add(band, np.repeat(k_run[i:j], lengths[i:j], axis=0).reshape(r2 - r, W, 2), out=out[r:r2])
    if gaps is not None:  # the nearest triangle's affine map, extrapolated
        pixels, t = gaps
        r, c = np.divmod(pixels, W)
        x, y = c + 0.5, r + 0.5
        Mt = M[t]
        flat = out.reshape(-1, 2)
        flat[pixels, 0] = Mt[:, 0, 0] * x + Mt[:, 0, 1] * y + Mt[:, 0, 2] - 0.5
        flat[pixels, 1] = Mt[:, 1, 0] * x + Mt[:, 1, 1] * y + Mt[:, 1, 2] - 0.5
    return out


def _columns(W: int) -> np.ndarray:
    return np.repeat(np.arange(W, dtype=np.float32), 2).reshape(W, 2)


def _prepare(src, dst, triangles, out_size_wh):
    src = _check_points(src, "src")
    dst = _check_points(dst, "dst", n=src.shape[0])
    triangles = _check_triangles(triangles, src.shape[0])
    out_wh = _check_size(out_size_wh, "out_size_wh")
    return src, dst, triangles, out_wh


def _build_map(src, dst, triangles, out_wh, affine):
    M, area2 = _triangle_affines(src, dst, triangles)
    runs = _rasterise(dst, triangles, area2, out_wh)
    return _expand(M, runs, out_wh, affine)


def _remap(frame, maps, interpolation, border, border_value, out=None):
    m1, m2 = maps
    squeeze = frame.ndim == 3 and frame.shape[2] == 1  # cv2 drops a single channel
    dst = out[:, :, 0] if (squeeze and out is not None) else out
    img = cv2.remap(frame, m1, m2, interpolation, dst=dst, borderMode=border, borderValue=border_value)
    if out is not None:
        return out
    return img[:, :, None] if squeeze else img


def _fixed_maps(map_xy: np.ndarray, nearest: bool, bufs=None):
    """cv2's fixed-point maps of ``map_xy``; ``bufs`` are reused output arrays."""
    m1, m2 = bufs if bufs is not None else (None, None)
    m1, m2 = cv2.convertMaps(map_xy, None, cv2.CV_16SC2, dstmap1=m1, dstmap2=None if nearest else m2,
                             nninterpolation=nearest)
    return m1, (None if nearest else m2)


def _check_out(out, frame, out_wh):
    if out is None:
        return None
    W, H = out_wh
    shape = (H, W) + frame.shape[2:]
    if not isinstance(out, np.ndarray) or out.shape != shape or out.dtype != frame.dtype:
        got = (out.shape, out.dtype) if isinstance(out, np.ndarray) else type(out).__name__
        raise ValueError(f"out must be a {shape} {frame.dtype} array, got {got}")
    if not out.flags.c_contiguous or not out.flags.writeable:
        raise ValueError("out must be C-contiguous and writeable")
    if np.shares_memory(out, frame):
        raise ValueError("out must not share memory with frame (remap cannot work in place)")
    return out


def _frame_window(frame, window, source_size_wh):
    """Window affine for render(): window=None means frame is I_S."""
    fh, fw = frame.shape[:2]
    if window is None:
        if source_size_wh is not None and _check_size(source_size_wh, "source_size_wh") != (fw, fh):
            raise ValueError(
                f"source_size_wh must equal the frame's size {(fw, fh)} when window is None "
                f"(the frame is I_S), got {tuple(source_size_wh)}"
            )
        return None
    return _window_affine(window, source_size_wh)


# ----------------------------------------------------------------------------------
# Public API
# ----------------------------------------------------------------------------------
def inverse_map(src, dst, triangles, out_size_wh, *, window=None, source_size_wh=None):
    """Backward map of a piecewise-affine mesh warp, for ``cv2.remap``.

    For every output pixel centre, the point of the source mesh it shows: find the
    triangle of ``dst`` containing it, take its barycentric coordinates and apply them
    to the same triangle of ``src``; with a ``window``, map that point of I_S into the
    input frame. Pixels no triangle contains (gaps along the border) use the affine map
    of the triangle nearest to them, extrapolated, which keeps the map continuous.

    Parameters
    ----------
    src : ndarray of shape (N, 2), float
        Vertices of M_S in I_S pixels (continuous, x right, y down).
    dst : ndarray of shape (N, 2), float
        The same vertices in I_U pixels (M_U), covering ``[0, W_U] × [0, H_U]``.
    triangles : ndarray of shape (T, 3), int
        Vertex indices, shared by both meshes.
    out_size_wh : tuple of int
        ``(W_U, H_U)``.
    window : tuple of float or CropWindow, optional
        ``(x, y, w, h)`` of the crop in the input frame; I_S point ``(x_S, y_S)`` is
        input point ``(x + x_S·w/W_S, y + y_S·h/H_S)``. None: maps stay in I_S.
    source_size_wh : tuple of int, optional
        ``(W_S, H_S)``, the size of I_S. Required with ``window``.

    Returns
    -------
    map_x, map_y : ndarray of shape (H_U, W_U), float32
        Source index coordinates (OpenCV's: pixel ``(r, c)`` centred at ``(c, r)``), so
        that ``cv2.remap(frame, map_x, map_y, interpolation)`` renders the warp.

    Raises
    ------
    ValueError
        On malformed meshes or sizes, naming the argument.

    Examples
    --------
    A 4×3 image scaled by 2: output pixel 0 samples source index -0.25.

    >>> src = np.array([[0, 0], [4, 0], [4, 3], [0, 3]], float)
    >>> tri = np.array([[0, 1, 2], [0, 2, 3]])
    >>> map_x, map_y = inverse_map(src, 2 * src, tri, (8, 6))
    >>> map_x.shape, map_x.dtype
    ((6, 8), dtype('float32'))
    >>> map_x[0, :4]
    array([-0.25,  0.25,  0.75,  1.25], dtype=float32)
    """
    src, dst, triangles, out_wh = _prepare(src, dst, triangles, out_size_wh)
    affine = _window_affine(window, source_size_wh)
    map_x, map_y = cv2.split(_build_map(src, dst, triangles, out_wh, affine))
    return map_x, map_y


def render_warp(frame, src, dst, triangles, out_size_wh, *, fixed_point=True, **options):
    """Render I_U once: texture-map ``frame`` from mesh ``src`` onto mesh ``dst``.

    One-shot form of :meth:`WarpRenderer.render`: the same arguments, and
    :class:`WarpRenderer`'s ``fixed_point``.

    Parameters
    ----------
    frame, src, dst, triangles, out_size_wh
        As :meth:`WarpRenderer.render`.
    fixed_point : bool, optional
        As :class:`WarpRenderer`.
    **options
        :meth:`WarpRenderer.render`'s keywords (``window``, ``source_size_wh``,
        ``interpolation``, ``border``, ``border_value``, ``out``); any other is a
        ``TypeError``.

    Examples
    --------
    >>> src = np.array([[0, 0], [4, 0], [4, 3], [0, 3]], float)
    >>> tri = np.array([[0, 1, 2], [0, 2, 3]])
    >>> frame = np.arange(12, dtype=np.uint8).reshape(3, 4)
    >>> out = render_warp(frame, src, 2 * src, tri, (8, 6), interpolation=cv2.INTER_NEAREST)
    >>> out.shape
    (6, 8)
    >>> bool((out[::2, ::2] == frame).all())
    True
    """
    return WarpRenderer(fixed_point=fixed_point).render(frame, src, dst, triangles, out_size_wh, **options)


class WarpRenderer:
    """Render the warped image I_U frame after frame, reusing work between frames.

    The backward map is rebuilt only when its inputs change: with the same meshes,
    sizes and window as the last call, ``render`` is one ``cv2.remap`` on the cached
    maps; when only ``src`` or the window changed, the rasterisation of
    ``dst`` is reused. Inputs are compared by value (copies are kept), so arrays
    changed in place are noticed. The map buffers are kept and overwritten, so a
    stream allocates no new map memory per frame.

    Parameters
    ----------
    fixed_point : bool, optional
        Sample through OpenCV's fixed-point maps (positions to 1/32 px; faster, the
        default) rather than the float map (exact bilinear and bicubic weights).

    Attributes
    ----------
    map_builds : int
        How many times a backward map has been built (cache misses).
    raster_builds : int
        How many times ``dst`` has been rasterised.

    Examples
    --------
    >>> src = np.array([[0, 0], [4, 0], [4, 3], [0, 3]], float)
    >>> tri = np.array([[0, 1, 2], [0, 2, 3]])
    >>> renderer = WarpRenderer()
    >>> frame = np.zeros((3, 4, 3), np.uint8)
    >>> for _ in range(3):
    ...     out = renderer.render(frame, src, 2 * src, tri, (8, 6))
    >>> out.shape, renderer.map_builds
    ((6, 8, 3), 1)
    """

    def __init__(self, *, fixed_point: bool = True) -> None:
        if not isinstance(fixed_point, (bool, np.bool_)):
            raise ValueError(f"fixed_point must be True or False, got {fixed_point!r}")
        self.fixed_point = bool(fixed_point)
        self.map_builds = 0
        self.raster_builds = 0
        self.reset()

    def reset(self) -> None:
        """Forget the cached maps and buffers (the next call builds them again)."""
        self._raster_key = None  # (dst, triangles, out_wh) the runs were built for
        self._runs = None
        self._M = None  # per-triangle affine maps for _raster_key and _src
        self._src = None
        self._affine = None  # window affine of _map_xy
        self._map_xy = None  # (H_U, W_U, 2) float32, input index coordinates
        self._fixed = {}  # nninterpolation flag -> fixed-point maps of _map_xy
        self._fixed_bufs = {}
        self._split = None

    @property
    def last_maps(self):
        """``(map_x, map_y)`` float32 of the last call (fresh copies), or None."""
        if self._map_xy is None:
            return None
        if self._split is None:
            self._split = tuple(cv2.split(self._map_xy))
        return self._split

    def _update_map(self, src, dst, triangles, out_wh, affine) -> np.ndarray:
        key = self._raster_key
        same_raster = (
            key is not None and key[2] == out_wh and np.array_equal(key[0], dst) and np.array_equal(key[1], triangles)
        )
        same_src = same_raster and np.array_equal(self._src, src)
        same_affine = (affine is None and self._affine is None) or (
            affine is not None and self._affine is not None and np.array_equal(affine, self._affine)
        )
        if same_src and same_affine:
            return self._map_xy
        if not same_src:
            M, area2 = _triangle_affines(src, dst, triangles)
            if not same_raster:
                self._raster_key = None  # stays None if rasterisation raises
                self._runs = _rasterise(dst, triangles, area2, out_wh)
                self._raster_key = (dst.copy(), triangles.copy(), out_wh)
                self.raster_builds += 1
            self._M, self._src = M, src.copy()
        W, H = out_wh
        buf = self._map_xy if self._map_xy is not None and self._map_xy.shape[:2] == (H, W) else None
        self._map_xy = _expand(self._M, self._runs, out_wh, affine, out=buf)
        self._affine = affine
        self._fixed = {}
        self._split = None
        self.map_builds += 1
        return self._map_xy

    def _fixed_for(self, nearest: bool):
        fixed = self._fixed.get(nearest)
        if fixed is None:
            bufs = self._fixed_bufs.get(nearest)
            if bufs is not None and bufs[0].shape[:2] != self._map_xy.shape[:2]:
                bufs = None
            fixed = self._fixed[nearest] = self._fixed_bufs[nearest] = _fixed_maps(self._map_xy, nearest, bufs)
        return fixed

    def inverse_map(self, src, dst, triangles, out_size_wh, *, window=None, source_size_wh=None):
        """Backward map, as :func:`inverse_map`, cached like :meth:`render`."""
        src, dst, triangles, out_wh = _prepare(src, dst, triangles, out_size_wh)
        affine = _window_affine(window, source_size_wh)
        self._update_map(src, dst, triangles, out_wh, affine)
        return self.last_maps

    def render(
        self,
        frame,
        src,
        dst,
        triangles,
        out_size_wh,
        *,
        window=None,
        source_size_wh=None,
        interpolation=cv2.INTER_LINEAR,
        border=cv2.BORDER_REPLICATE,
        border_value=0.0,
        out=None,
    ) -> np.ndarray:
        """Render I_U: texture-map ``frame`` from mesh ``src`` onto mesh ``dst``.

        Parameters
        ----------
        frame : ndarray of shape (H, W) or (H, W, C), C in 1..4
            uint8, uint16, int16, float32 or float64. I_S itself when ``window`` is
            None, else the input frame the crop window is taken from (sampling it
            directly avoids resampling twice).
        src : ndarray of shape (N, 2), float
            Vertices of M_S in I_S pixels (continuous: pixel ``(r, c)`` is centred at
            ``(c + 0.5, r + 0.5)``).
        dst : ndarray of shape (N, 2), float
            The same vertices in output pixels (M_U); the mesh should cover
            ``[0, W_U] × [0, H_U]`` and must not fold over.
        triangles : ndarray of shape (T, 3), int
            Vertex indices shared by both meshes.
        out_size_wh : tuple of int
            ``(W_U, H_U)``; may differ from the size of I_S (retargeting).
        window : tuple of float or CropWindow, optional
            ``(x, y, w, h)`` of the crop in ``frame``: I_S point ``(x_S, y_S)`` is
            frame point ``(x + x_S·w/W_S, y + y_S·h/H_S)``.
        source_size_wh : tuple of int, optional
            ``(W_S, H_S)``. Required with ``window``; without one it defaults to (and
            must equal) the frame's size.
        interpolation : int, optional
            ``cv2.INTER_NEAREST``, ``INTER_LINEAR``, ``INTER_CUBIC`` or
            ``INTER_LANCZOS4``.
        border : int, optional
            ``cv2.BORDER_*`` mode for samples outside the frame (half a pixel at the
            border with the default replicate mode).
        border_value : float or tuple, optional
            Colour for ``cv2.BORDER_CONSTANT``.
        out : ndarray, optional
            Where to write I_U (the shape and dtype of the result, C-contiguous), so
            a stream need not allocate an image per frame.

        Returns
        -------
        image : ndarray of shape (H_U, W_U) or (H_U, W_U, C), dtype of ``frame``
            The warped image I_U; 2-D exactly when ``frame`` is.

        Raises
        ------
        ValueError
            On a malformed frame, mesh, size, window or option, naming the argument.
        """
        frame = check_frame(frame, dtypes=_FRAME_DTYPES, max_side=_MAX_SIDE)
        _check_interp(interpolation, border)
        src, dst, triangles, out_wh = _prepare(src, dst, triangles, out_size_wh)
        out = _check_out(out, frame, out_wh)
        affine = _frame_window(frame, window, source_size_wh)
        self._update_map(src, dst, triangles, out_wh, affine)
        if self.fixed_point:
            maps = self._fixed_for(interpolation == cv2.INTER_NEAREST)
        else:
            maps = (self._map_xy, None)
        return _remap(frame, maps, interpolation, border, border_value, out)
