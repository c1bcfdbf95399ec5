"""The warp renderer (§6, I_U) against independent references.

References: a per-triangle barycentric loop written here (point-in-triangle tests and
a 3×3 solve per triangle, no rasterisation), closed forms for scalings, mirrors and
crop windows, ``cv2.resize`` and ``cv2.warpAffine`` for global warps, and linear ramps
(bilinear sampling reproduces them exactly, so any seam would show).
"""

from __future__ import annotations

from contextlib import nullcontext

import cv2
import numpy as np
import pytest
import triangle

import engine.render
from engine.mesh import triangle_areas
from engine.render import WarpRenderer, inverse_map, render_warp
from engine.types import CropWindow


# ----------------------------------------------------------------------------------
# Meshes and references
# ----------------------------------------------------------------------------------
def grid_mesh(size_wh, nx, ny):
    """A regular grid over [0, W] × [0, H], each cell split in two (alternating)."""
    W, H = size_wh
    gx, gy = np.meshgrid(np.linspace(0, W, nx + 1), np.linspace(0, H, ny + 1))
    v = np.c_[gx.ravel(), gy.ravel()]
    tri = []
    for j in range(ny):
        for i in range(nx):
            a = j * (nx + 1) + i
            b, c, d = a + 1, a + nx + 1, a + nx + 2
            tri += [[a, b, d], [a, d, c]] if (i + j) % 2 else [[a, b, c], [b, d, c]]
    return v, np.array(tri)


def delaunay_mesh(rng, size_wh, n_inner, n_side):
    """Delaunay mesh of the 4 corners, ``n_side`` points per side and random interior ones."""
    W, H = size_wh
    t = np.linspace(0, 1, n_side + 2)[1:-1]
    pts = [[0, 0], [W, 0], [W, H], [0, H]]
    pts += [[W * s, 0] for s in t] + [[W * s, H] for s in t]
    pts += [[0, H * s] for s in t] + [[W, H * s] for s in t]
    inner = rng.uniform([2, 2], [W - 2, H - 2], (n_inner, 2))
    v = np.concatenate([np.array(pts, float), inner])
    out = triangle.triangulate({"vertices": v}, "Q")
    assert out["vertices"].shape == v.shape  # no Steiner points
    return out["vertices"], out["triangles"].astype(np.int64)


def interior(v, size_wh):
    W, H = size_wh
    return (v[:, 0] > 0) & (v[:, 0] < W) & (v[:, 1] > 0) & (v[:, 1] < H)


def warped(rng, src, tri, src_wh, out_wh, jitter):
    """A valid warp: scale to the output frame, a smooth zoom, then jittered interior.

    A vertex whose jitter folds or flattens a triangle gets half of it, until none does.
    """
    u = src / src_wh
    u = u + 0.12 * np.sin(np.pi * u) * np.sin(np.pi * u[:, ::-1]) * (0.5 - u)
    base = u * out_wh
    noise = rng.uniform(-1, 1, src.shape) * interior(src, src_wh)[:, None]
    step = np.full(len(src), float(jitter))
    a0 = triangle_areas(src, tri)
    for _ in range(30):
        dst = base + step[:, None] * noise
        a1 = triangle_areas(dst, tri)
        bad = (np.sign(a1) != np.sign(a0)) | (np.abs(a1) < 0.25 * np.abs(a0) * np.prod(out_wh) / np.prod(src_wh))
        if not bad.any():
            return dst
        step[np.unique(tri[bad])] *= 0.5
    raise AssertionError("test mesh folded")


def warped_mesh(rng, mesh, src_wh, out_wh, *, grid, delaunay):
    """A ``'grid'`` mesh of ``grid`` = (nx, ny) cells or a ``'delaunay'`` one of ``delaunay``
    = (n_inner, n_side) points on ``src_wh``, and a :func:`warped` target in ``out_wh``
    (jitter 3 px): ``(v, tri, dst)``."""
    if mesh == "grid":
        v, tri = grid_mesh(src_wh, *grid)
    else:
        v, tri = delaunay_mesh(rng, src_wh, *delaunay)
    return v, tri, warped(rng, v, tri, src_wh, out_wh, jitter=3.0)


def reference_map(src, dst, tri, points, outside_ok=False):
    """Source points (continuous) of output ``points`` (continuous), by barycentrics.

    Returns ``(src_points, label)``; unless ``outside_ok``, every point must lie in some
    triangle (else its label is -1 and its source point NaN).
    """
    out = np.full((len(points), 2), np.nan)
    label = np.full(len(points), -1)
    P = np.c_[points, np.ones(len(points))].T  # (3, K)
    for t, (i, j, k) in enumerate(tri):
        D = np.array([[dst[i, 0], dst[j, 0], dst[k, 0]], [dst[i, 1], dst[j, 1], dst[k, 1]], [1.0, 1.0, 1.0]])
        lam = np.linalg.solve(D, P)  # (3, K) barycentric coordinates
        inside = (lam >= -1e-9).all(axis=0) & (label < 0)
        S = np.array([src[i], src[j], src[k]])  # (3, 2)
        out[inside] = lam[:, inside].T @ S
        label[inside] = t
    assert outside_ok or (label >= 0).all(), "reference: a point lies in no triangle"
    return out, label


def affine_of(src, dst, tri, t):
    """2×3 affine output -> source of triangle ``t`` (continuous coordinates)."""
    i, j, k = tri[t]
    D = np.array([[dst[i, 0], dst[j, 0], dst[k, 0]], [dst[i, 1], dst[j, 1], dst[k, 1]], [1.0, 1.0, 1.0]])
    S = np.array([[src[i, 0], src[j, 0], src[k, 0]], [src[i, 1], src[j, 1], src[k, 1]]])
    return S @ np.linalg.inv(D)


def pixel_centres(size_wh):
    W, H = size_wh
    yy, xx = np.mgrid[0:H, 0:W]
    return np.c_[xx.ravel() + 0.5, yy.ravel() + 0.5]


def smooth_frame(rng, size_wh, channels=3, sigma=3.0):
    W, H = size_wh
    noise = rng.uniform(0, 255, (H, W, channels)).astype(np.float32)
    img = cv2.GaussianBlur(noise, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)
    img = (img - img.min()) / (img.max() - img.min()) * 255
    return img.reshape(H, W, channels)


@pytest.fixture
def rng():
    return np.random.RandomState(2376609660)


@pytest.fixture(params=["bands-default", "bands-small"])
def bands(request, monkeypatch):
    """Run with the default row bands of the map expansion, and with many small ones."""
    if request.param == "bands-small":
        monkeypatch.setattr(engine.render, "BAND_PIXELS", 1000)


# ----------------------------------------------------------------------------------
# Identity and global warps
# ----------------------------------------------------------------------------------
@pytest.mark.parametrize("size_wh", [(160, 120), (157, 111)])
def test_identity_mesh_renders_frame_unchanged(rng, size_wh):
    v, tri = delaunay_mesh(rng, size_wh, 60, 5)
    W, H = size_wh
    frame = rng.randint(0, 256, (H, W, 3)).astype(np.uint8)
    nearest = render_warp(frame, v, v, tri, size_wh, interpolation=cv2.INTER_NEAREST)
    np.testing.assert_array_equal(nearest, frame)
    linear = render_warp(frame, v, v, tri, size_wh)
    assert linear.dtype == np.uint8 and linear.shape == frame.shape
    assert np.abs(linear.astype(int) - frame).max() <= 1
    map_x, map_y = inverse_map(v, v, tri, size_wh)
    yy, xx = np.mgrid[0:H, 0:W]
    np.testing.assert_allclose(map_x, xx, atol=1e-4)
    np.testing.assert_allclose(map_y, yy, atol=1e-4)


@pytest.mark.parametrize("out_wh", [(128, 120), (200, 150), (192, 96), (333, 257)])
def test_scaling_matches_resize(rng, out_wh):
    src_wh = (160, 120)
    v, tri = delaunay_mesh(rng, src_wh, 50, 4)
    dst = v * (np.array(out_wh) / src_wh)
    frame = np.round(smooth_frame(rng, src_wh)).astype(np.uint8)
    out = render_warp(frame, v, dst, tri, out_wh)
    ref = cv2.resize(frame, out_wh, interpolation=cv2.INTER_LINEAR)
    assert out.shape == ref.shape
    diff = np.abs(out.astype(int) - ref)[2:-2, 2:-2]
    assert diff.max() <= 2, diff.max()
    # and the map itself is the closed form of the scaling (half-pixel convention)
    map_x, map_y = inverse_map(v, dst, tri, out_wh)
    sx, sy = src_wh[0] / out_wh[0], src_wh[1] / out_wh[1]
    np.testing.assert_allclose(map_x[0], (np.arange(out_wh[0]) + 0.5) * sx - 0.5, atol=1e-4)
    np.testing.assert_allclose(map_y[:, 0], (np.arange(out_wh[1]) + 0.5) * sy - 0.5, atol=1e-4)


def test_mirrored_anisotropic_scaling_matches_warp_affine(rng):
    # x -> W_U - sx·x maps the frame onto the frame with every triangle reversed
    src_wh, out_wh = (160, 120), (140, 150)
    v, tri = delaunay_mesh(rng, src_wh, 50, 4)
    sx, sy = out_wh[0] / src_wh[0], out_wh[1] / src_wh[1]
    dst = np.c_[out_wh[0] - sx * v[:, 0], sy * v[:, 1]]
    frame = smooth_frame(rng, src_wh)
    out = render_warp(frame, v, dst, tri, out_wh)
    # the same map in index coordinates: u + 0.5 = W_U - sx (x + 0.5), v + 0.5 = sy (y + 0.5)
    A = np.array([[-sx, 0, out_wh[0] - 0.5 * sx - 0.5], [0, sy, 0.5 * sy - 0.5]])
    ref = cv2.warpAffine(frame, A, out_wh, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    assert out.dtype == np.float32
    assert np.abs(out - ref)[2:-2, 2:-2].max() < 0.5


# ----------------------------------------------------------------------------------
# Piecewise-affine correctness, holes and seams
# ----------------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("mesh", ["grid", "delaunay"])
def test_map_equals_barycentric_reference(rng, mesh, bands):
    src_wh, out_wh = (200, 150), (233, 141)
    v, tri, dst = warped_mesh(rng, mesh, src_wh, out_wh, grid=(8, 6), delaunay=(80, 5))
    map_x, map_y = inverse_map(v, dst, tri, out_wh)
    # every output pixel, edges included, against the reference
    ref, _ = reference_map(v, dst, tri, pixel_centres(out_wh))
    got = np.c_[map_x.ravel(), map_y.ravel()] + 0.5
    err = np.abs(got - ref).max()
    assert err < 1e-3, err
    # and random points through a second route: renderer cache path
    r = WarpRenderer()
    mx, my = r.inverse_map(v, dst, tri, out_wh)
    pick = rng.randint(0, out_wh[0] * out_wh[1], 500)
    np.testing.assert_allclose(mx.ravel()[pick] + 0.5, ref[pick, 0], atol=1e-3)
    np.testing.assert_allclose(my.ravel()[pick] + 0.5, ref[pick, 1], atol=1e-3)


def test_linear_ramp_through_warp_has_no_seams(rng):
    # bilinear sampling reproduces a linear function, so I_U = f(map) up to the 1/32 px
    # quantisation of remap; a seam or hole would be an error of a pixel's worth of slope
    src_wh, out_wh = (200, 150), (180, 170)
    v, tri = grid_mesh(src_wh, 8, 6)
    dst = warped(rng, v, tri, src_wh, out_wh, jitter=3.0)
    yy, xx = np.mgrid[0 : src_wh[1], 0 : src_wh[0]].astype(np.float32)
    frame = np.dstack([0.75 * xx + 0.25 * yy, 0.5 * xx - 1.0 * yy + 200]).astype(np.float32)
    out = render_warp(frame, v, dst, tri, out_wh)
    ref, _ = reference_map(v, dst, tri, pixel_centres(out_wh))
    rx, ry = ref[:, 0] - 0.5, ref[:, 1] - 0.5
    inside = (rx >= 0) & (rx <= src_wh[0] - 1) & (ry >= 0) & (ry <= src_wh[1] - 1)
    expect = np.c_[0.75 * rx + 0.25 * ry, 0.5 * rx - 1.0 * ry + 200]
    err = np.abs(out.reshape(-1, 2) - expect)[inside]
    assert inside.mean() > 0.95
    assert err.max() < (1.0 + 1.0) / 32 + 1e-3, err.max()


def bilinear(img, x, y):
    """Exact bilinear interpolation of ``img`` (H, W, C) at index coordinates, float64."""
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    x1, y1 = np.minimum(x0 + 1, img.shape[1] - 1), np.minimum(y0 + 1, img.shape[0] - 1)
    tx, ty = (x - x0)[:, None], (y - y0)[:, None]
    F = img.astype(np.float64)
    return (F[y0, x0] * (1 - tx) + F[y0, x1] * tx) * (1 - ty) + (F[y1, x0] * (1 - tx) + F[y1, x1] * tx) * ty


@pytest.mark.parametrize("fixed_point", [True, False])
def test_sampling_matches_exact_bilinear(rng, fixed_point):
    # float maps are sampled exactly; fixed-point maps at positions rounded to 1/32 px
    src_wh, out_wh = (160, 120), (171, 133)
    v, tri = delaunay_mesh(rng, src_wh, 60, 5)
    dst = warped(rng, v, tri, src_wh, out_wh, jitter=2.0)
    frame = rng.uniform(0, 255, (120, 160, 3)).astype(np.float32)
    out = render_warp(frame, v, dst, tri, out_wh, fixed_point=fixed_point).reshape(-1, 3)
    ref, _ = reference_map(v, dst, tri, pixel_centres(out_wh))
    x, y = ref[:, 0] - 0.5, ref[:, 1] - 0.5
    if fixed_point:
        x, y = np.round(x * 32) / 32, np.round(y * 32) / 32
    inside = (x >= 0) & (x <= src_wh[0] - 1) & (y >= 0) & (y <= src_wh[1] - 1)
    err = np.abs(out - bilinear(frame, x, y)).max(axis=1)[inside]
    # float32 map coordinates (~1e-5 px) on gradients of up to 255/px: < 0.01; with
    # fixed point, a position next to a 1/64 px tie may round the other way (one step
    # of 1/32 px: at most 2 · 255/32 here), rarely
    if fixed_point:
        assert np.mean(err > 1e-3) < 1e-3 and err.max() <= 2 * 255 / 32, (np.mean(err > 1e-3), err.max())
    else:
        assert err.max() < 0.01, err.max()


def _jacobian_bounds(v, dst, tri):
    """Per triangle, |J e_x| and |J e_y| of output -> source."""
    J = np.array([affine_of(v, dst, tri, t)[:, :2] for t in range(len(tri))])
    return np.linalg.norm(J[:, :, 0], axis=1), np.linalg.norm(J[:, :, 1], axis=1)


@pytest.mark.slow
@pytest.mark.parametrize("mesh", ["grid", "delaunay"])
def test_no_holes_and_continuous_across_edges(rng, mesh):
    src_wh, out_wh = (200, 150), (221, 163)
    v, tri, dst = warped_mesh(rng, mesh, src_wh, out_wh, grid=(10, 7), delaunay=(90, 6))
    map_x, map_y = inverse_map(v, dst, tri, out_wh)
    assert np.isfinite(map_x).all() and np.isfinite(map_y).all()
    # inside the source frame, in index coordinates [-0.5, W_S - 0.5]
    tol = 1e-3
    assert map_x.min() >= -0.5 - tol and map_x.max() <= src_wh[0] - 0.5 + tol
    assert map_y.min() >= -0.5 - tol and map_y.max() <= src_wh[1] - 0.5 + tol
    # neighbours differ by at most the Jacobian column of the triangles between them
    # (bounded by every triangle whose bounding box meets the 1-px segment; + eps),
    # across triangle edges in particular
    W, H = out_wh
    jx, jy = _jacobian_bounds(v, dst, tri)
    centres = pixel_centres(out_wh)
    m = np.dstack([map_x, map_y]).astype(np.float64)
    _, label = reference_map(v, dst, tri, centres)
    label = label.reshape(H, W)
    lo, hi = dst[tri].min(axis=1), dst[tri].max(axis=1)  # (T, 2) bounding boxes
    for axis, jac in ((1, jx), (0, jy)):
        first = (slice(None), slice(0, -1)) if axis == 1 else (slice(0, -1), slice(None))
        second = (slice(None), slice(1, None)) if axis == 1 else (slice(1, None), slice(None))
        a = centres.reshape(H, W, 2)[first].reshape(-1, 2)
        b = centres.reshape(H, W, 2)[second].reshape(-1, 2)
        bound = np.zeros(len(a))
        for t in range(len(tri)):
            meets = (np.maximum(a, b) >= lo[t] - 1e-9).all(axis=1) & (np.minimum(a, b) <= hi[t] + 1e-9).all(axis=1)
            bound[meets] = np.maximum(bound[meets], jac[t])
        jump = np.linalg.norm(m[second] - m[first], axis=2).ravel()
        across = (label[second] != label[first]).ravel()
        assert across.sum() > 100  # the check does see triangle edges
        assert (jump <= bound + 1e-3).all(), (jump - bound).max()
        # and the bound is not vacuous: within a triangle the jump is |J e| exactly
        inside = ~across
        np.testing.assert_allclose(jump[inside], jac[label[first].ravel()[inside]], atol=1e-3)


def test_gaps_take_the_nearest_triangle(rng, bands):
    # the mesh misses the outer columns, the top rows and a wedge at the bottom right:
    # those pixels get the extrapolated affine map of the triangle holding the nearest
    # covered pixel (within a pixel of the nearest, to allow for ties)
    src_wh = out_wh = (120, 90)
    W, H = out_wh
    v, tri = grid_mesh(src_wh, 6, 4)
    dst = v.copy()
    left = v[:, 0] == 0
    dst[left, 0] = 0.7 + 2.0 * (v[left, 1] > H / 2)  # 1 to 3 uncovered columns
    dst[v[:, 1] == 0, 1] = 1.8  # rows 0, 1 (centres 0.5, 1.5) uncovered
    dst[v[:, 0] == W, 0] = W - 0.7  # column W - 1 uncovered
    dst[(v[:, 1] == H) & (v[:, 0] > 30), 1] = H - 2.6  # a wedge at the bottom right
    map_x, map_y = inverse_map(v, dst, tri, out_wh)
    assert np.isfinite(map_x).all() and np.isfinite(map_y).all()
    got = np.c_[map_x.ravel(), map_y.ravel()] + 0.5
    centres = pixel_centres(out_wh)
    ref, label = reference_map(v, dst, tri, centres, outside_ok=True)
    covered = label >= 0
    assert (~covered).sum() > 500
    np.testing.assert_allclose(got[covered], ref[covered], atol=1e-3)
    A = np.array([affine_of(v, dst, tri, t) for t in range(len(tri))])
    for p in np.flatnonzero(~covered):
        d = np.hypot(*(centres[covered] - centres[p]).T)
        near = np.unique(label[covered][d <= d.min() + 1.0])
        candidates = A[near] @ np.r_[centres[p], 1.0]  # (k, 2)
        assert np.abs(candidates - got[p]).max(axis=1).min() < 1e-3, p


def test_tiny_numerical_gaps_and_degenerate_triangles_change_nothing(rng):
    src_wh, out_wh = (160, 120), (150, 130)
    v, tri = delaunay_mesh(rng, src_wh, 60, 5)
    dst = warped(rng, v, tri, src_wh, out_wh, jitter=2.0)
    exact = np.dstack(inverse_map(v, dst, tri, out_wh))
    # boundary pulled in by 1e-9, vertices jittered by 1e-9
    noisy = dst + rng.uniform(-1e-9, 1e-9, dst.shape)
    noisy[dst[:, 0] == 0, 0] = 1e-9
    noisy[dst[:, 1] == out_wh[1], 1] -= 1e-9
    np.testing.assert_allclose(np.dstack(inverse_map(v, noisy, tri, out_wh)), exact, atol=1e-4)
    # zero-area triangles (repeated or collinear vertices) are ignored
    edge = tri[0, :2]
    extra = np.array([[edge[0], edge[1], edge[0]], [tri[1, 0], tri[1, 0], tri[1, 0]]])
    np.testing.assert_allclose(np.dstack(inverse_map(v, dst, np.r_[tri, extra], out_wh)), exact, atol=1e-4)


# ----------------------------------------------------------------------------------
# Window mode
# ----------------------------------------------------------------------------------
def test_window_mode_equals_rendering_the_resampled_crop(rng):
    in_wh, (x, y, w, h) = (240, 180), (30, 20, 120, 90)
    src_wh, out_wh = (160, 120), (150, 130)
    frame = smooth_frame(rng, in_wh, sigma=4.0)
    crop = cv2.resize(frame[y : y + h, x : x + w], src_wh, interpolation=cv2.INTER_LINEAR)
    v, tri = grid_mesh(src_wh, 8, 6)
    dst = warped(rng, v, tri, src_wh, out_wh, jitter=2.0)
    direct = render_warp(frame, v, dst, tri, out_wh, window=(x, y, w, h), source_size_wh=src_wh)
    twice = render_warp(crop, v, dst, tri, out_wh)
    # away from the crop's border (where resize replicates the crop and the window mode
    # sees the real neighbours), the two differ only by resampling twice
    mx, my = inverse_map(v, dst, tri, out_wh)
    away = (mx > 2) & (mx < src_wh[0] - 3) & (my > 2) & (my < src_wh[1] - 3)
    assert away.mean() > 0.8
    assert np.abs(direct - twice)[away].max() < 2.0
    assert np.abs(direct - twice)[away].mean() < 0.3


@pytest.mark.parametrize("window", [(12.25, 7.5, 150.5, 112.875), CropWindow(40.0, 30.0, 96.0, 72.0)])
def test_window_mode_maps_pixel_centres(rng, window):
    src_wh, out_wh = (160, 120), (171, 113)
    v, tri = delaunay_mesh(rng, src_wh, 60, 5)
    dst = warped(rng, v, tri, src_wh, out_wh, jitter=2.0)
    map_x, map_y = inverse_map(v, dst, tri, out_wh, window=window, source_size_wh=src_wh)
    x, y, w, h = (window.x, window.y, window.w, window.h) if isinstance(window, CropWindow) else window
    ref, _ = reference_map(v, dst, tri, pixel_centres(out_wh))
    # I_S point -> input point (continuous), then OpenCV's index convention
    ex = x + ref[:, 0] * w / src_wh[0] - 0.5
    ey = y + ref[:, 1] * h / src_wh[1] - 0.5
    np.testing.assert_allclose(map_x.ravel(), ex, atol=1e-3)
    np.testing.assert_allclose(map_y.ravel(), ey, atol=1e-3)


def test_window_covering_the_frame_equals_no_window(rng):
    wh = (160, 120)
    v, tri = delaunay_mesh(rng, wh, 40, 4)
    dst = warped(rng, v, tri, wh, (150, 130), jitter=2.0)
    frame = rng.randint(0, 256, (120, 160, 3)).astype(np.uint8)
    a = render_warp(frame, v, dst, tri, (150, 130))
    b = render_warp(frame, v, dst, tri, (150, 130), window=(0, 0, 160, 120), source_size_wh=wh)
    np.testing.assert_array_equal(a, b)


# ----------------------------------------------------------------------------------
# Sizes, channels, dtypes
# ----------------------------------------------------------------------------------
@pytest.mark.parametrize("out_wh", [(128, 120), (160, 120), (192, 120), (333, 257), (1, 1), (7, 300)])
def test_output_has_exactly_the_asked_size(rng, out_wh):
    src_wh = (160, 120)
    v, tri = delaunay_mesh(rng, src_wh, 40, 4)
    dst = v * (np.array(out_wh) / src_wh)
    frame = rng.randint(0, 256, (120, 160, 3)).astype(np.uint8)
    out = render_warp(frame, v, dst, tri, out_wh)
    assert out.shape == (out_wh[1], out_wh[0], 3) and out.dtype == np.uint8
    map_x, map_y = inverse_map(v, dst, tri, out_wh)
    assert map_x.shape == map_y.shape == (out_wh[1], out_wh[0])
    assert map_x.dtype == map_y.dtype == np.float32


@pytest.mark.parametrize(
    "shape, dtype",
    [((90, 120), np.uint8), ((90, 120, 1), np.uint8), ((90, 120, 4), np.uint8),
     ((90, 120, 3), np.uint16), ((90, 120, 3), np.int16), ((90, 120), np.float32), ((90, 120, 2), np.float64)],
)
def test_channels_and_dtypes_are_kept(rng, shape, dtype):
    v, tri = grid_mesh((120, 90), 4, 3)
    frame = rng.randint(0, 200, shape).astype(dtype)
    out = render_warp(frame, v, v, tri, (120, 90), interpolation=cv2.INTER_NEAREST)
    assert out.shape == frame.shape and out.dtype == frame.dtype
    np.testing.assert_array_equal(out, frame)


@pytest.mark.parametrize("interpolation", [cv2.INTER_CUBIC, cv2.INTER_LANCZOS4])
def test_higher_order_interpolation_identity(rng, interpolation):
    v, tri = grid_mesh((120, 90), 4, 3)
    frame = rng.randint(0, 256, (90, 120, 3)).astype(np.uint8)
    out = render_warp(frame, v, v, tri, (120, 90), interpolation=interpolation)
    assert np.abs(out.astype(int) - frame).max() <= 1


# ----------------------------------------------------------------------------------
# The renderer's cache (streaming)
# ----------------------------------------------------------------------------------
def test_renderer_reuses_maps_only_while_inputs_are_unchanged(rng):
    src_wh, out_wh = (160, 120), (150, 130)
    v, tri = delaunay_mesh(rng, src_wh, 40, 4)
    dst = warped(rng, v, tri, src_wh, out_wh, jitter=2.0)
    frame = rng.randint(0, 256, (120, 160, 3)).astype(np.uint8)
    r = WarpRenderer()
    first = r.render(frame, v, dst, tri, out_wh)
    for _ in range(3):
        np.testing.assert_array_equal(r.render(frame, v, dst.copy(), tri, out_wh), first)
    assert (r.map_builds, r.raster_builds) == (1, 1)
    # a changed dst, changed in place: noticed
    dst[interior(v, src_wh)] += 0.5
    np.testing.assert_array_equal(r.render(frame, v, dst, tri, out_wh), render_warp(frame, v, dst, tri, out_wh))
    assert (r.map_builds, r.raster_builds) == (2, 2)
    # only src changes: the rasterisation of dst is reused
    v2 = v.copy()
    v2[interior(v, src_wh)] += 0.25
    np.testing.assert_array_equal(r.render(frame, v2, dst, tri, out_wh), render_warp(frame, v2, dst, tri, out_wh))
    assert (r.map_builds, r.raster_builds) == (3, 2)
    # only the window changes: likewise
    big = rng.randint(0, 256, (300, 400, 3)).astype(np.uint8)
    kw = {"window": (10, 20, 200, 150), "source_size_wh": src_wh}
    expect = render_warp(big, v2, dst, tri, out_wh, **kw)
    np.testing.assert_array_equal(r.render(big, v2, dst, tri, out_wh, **kw), expect)
    assert (r.map_builds, r.raster_builds) == (4, 2)
    # interpolation changes reuse the float map
    r.render(big, v2, dst, tri, out_wh, interpolation=cv2.INTER_NEAREST, **kw)
    assert r.map_builds == 4
    mx, my = r.last_maps
    ex, ey = inverse_map(v2, dst, tri, out_wh, **kw)
    np.testing.assert_array_equal(mx, ex)
    np.testing.assert_array_equal(my, ey)
    r.reset()
    r.render(big, v2, dst, tri, out_wh, **kw)
    assert r.map_builds == 5


def test_renderer_over_a_stream_equals_one_shot_renders(rng):
    src_wh, out_wh = (160, 120), (176, 120)
    v, tri = grid_mesh(src_wh, 6, 4)
    base = warped(rng, v, tri, src_wh, out_wh, jitter=1.0)
    r = WarpRenderer()
    out = np.empty((120, 176, 3), np.uint8)
    for i in range(6):
        frame = rng.randint(0, 256, (120, 160, 3)).astype(np.uint8)
        dst = base.copy()
        if i % 2:  # every other frame the mesh moves
            dst[interior(v, src_wh)] += rng.uniform(-1, 1, (interior(v, src_wh).sum(), 2))
            base = dst
        got = r.render(frame, v, dst, tri, out_wh, out=out)
        assert got is out
        np.testing.assert_array_equal(out, render_warp(frame, v, dst, tri, out_wh))
    assert r.map_builds == 4  # frames 0, 1, 3, 5


def test_identical_renders_do_not_depend_on_cache_state(rng):
    # a renderer that saw other sizes first gives the same result as a fresh one
    v, tri = grid_mesh((160, 120), 6, 4)
    frame = rng.randint(0, 256, (120, 160, 3)).astype(np.uint8)
    r = WarpRenderer()
    for wh in [(200, 100), (100, 200), (160, 120)]:
        dst = v * (np.array(wh) / (160, 120))
        np.testing.assert_array_equal(r.render(frame, v, dst, tri, wh), render_warp(frame, v, dst, tri, wh))


# ----------------------------------------------------------------------------------
# Bad arguments
# ----------------------------------------------------------------------------------
_V, _T = grid_mesh((40, 30), 2, 2)
_F = np.zeros((30, 40, 3), np.uint8)


def _nan_at(a, i):
    a = a.copy()
    a.flat[i] = np.nan
    return a


@pytest.mark.parametrize(
    "kwargs, expectation",
    [
        ({}, nullcontext()),
        ({"src": _V[:, :1]}, pytest.raises(ValueError, match="src")),
        ({"src": _V[:2]}, pytest.raises(ValueError, match="src")),
        ({"src": _nan_at(_V, 3)}, pytest.raises(ValueError, match="src")),
        ({"src": "abc"}, pytest.raises(ValueError, match="src")),
        ({"dst": _V[:-1]}, pytest.raises(ValueError, match="dst")),
        ({"dst": _V + [np.inf, 0.0]}, pytest.raises(ValueError, match="dst")),
        ({"dst": np.full_like(_V, 5.0)}, pytest.raises(ValueError, match="dst")),  # covers nothing
        ({"triangles": _T[:, :2]}, pytest.raises(ValueError, match="triangles")),
        ({"triangles": _T[:0]}, pytest.raises(ValueError, match="triangles")),
        ({"triangles": _T.astype(float)}, pytest.raises(ValueError, match="triangles")),
        ({"triangles": _T + len(_V)}, pytest.raises(ValueError, match="triangles")),
        ({"triangles": _T - 1}, pytest.raises(ValueError, match="triangles")),
        ({"out_size_wh": (0, 30)}, pytest.raises(ValueError, match="out_size_wh")),
        ({"out_size_wh": (40, -3)}, pytest.raises(ValueError, match="out_size_wh")),
        ({"out_size_wh": (40.5, 30)}, pytest.raises(ValueError, match="out_size_wh")),
        ({"out_size_wh": (40,)}, pytest.raises(ValueError, match="out_size_wh")),
        ({"out_size_wh": (40.0, 30)}, nullcontext()),
        ({"window": (0, 0, 40, 30)}, pytest.raises(ValueError, match="source_size_wh")),
        ({"window": (0, 0, 0, 30), "source_size_wh": (40, 30)}, pytest.raises(ValueError, match="window")),
        ({"window": (0, 0, np.nan, 30), "source_size_wh": (40, 30)}, pytest.raises(ValueError, match="window")),
        ({"window": (0, 0, 40), "source_size_wh": (40, 30)}, pytest.raises(ValueError, match="window")),
        ({"window": (0, 0, 40, 30), "source_size_wh": (0, 30)}, pytest.raises(ValueError, match="source_size_wh")),
        ({"source_size_wh": (80, 60)}, pytest.raises(ValueError, match="source_size_wh")),
        ({"source_size_wh": (40, 30)}, nullcontext()),
        ({"frame": _F[:, :, 0].astype(np.int64)}, pytest.raises(ValueError, match="frame")),
        ({"frame": np.zeros((30, 40, 5), np.uint8)}, pytest.raises(ValueError, match="frame")),
        ({"frame": np.zeros((0, 40, 3), np.uint8)}, pytest.raises(ValueError, match="frame")),
        ({"frame": [[0, 1], [2, 3]]}, pytest.raises(ValueError, match="frame")),
        ({"interpolation": cv2.INTER_AREA}, pytest.raises(ValueError, match="interpolation")),
        ({"border": cv2.BORDER_TRANSPARENT}, pytest.raises(ValueError, match="border")),
        ({"fixed_point": 1}, pytest.raises(ValueError, match="fixed_point")),
        ({"fixed_point": False}, nullcontext()),
        ({"out": np.zeros((30, 40), np.uint8)}, pytest.raises(ValueError, match="out")),
        ({"out": _F}, pytest.raises(ValueError, match="out")),  # remap cannot work in place
    ],
)
def test_bad_arguments_raise_value_error(kwargs, expectation):
    args = {"frame": _F, "src": _V, "dst": _V, "triangles": _T, "out_size_wh": (40, 30), **kwargs}
    with expectation:
        render_warp(**args)


def test_inverse_map_checks_its_arguments():
    with pytest.raises(ValueError, match="source_size_wh"):
        inverse_map(_V, _V, _T, (40, 30), window=(0, 0, 40, 30))
    with pytest.raises(ValueError, match="out_size_wh"):
        inverse_map(_V, _V, _T, (40, 0))
    with pytest.raises(ValueError, match="dst"):
        WarpRenderer().inverse_map(_V, _V[:, ::-1][:5], _T, (40, 30))


def test_failed_build_leaves_the_renderer_usable():
    r = WarpRenderer()
    with pytest.raises(ValueError, match="dst"):
        r.render(_F, _V, np.full_like(_V, 5.0), _T, (40, 30))
    np.testing.assert_array_equal(r.render(_F, _V, _V, _T, (40, 30)), _F)
