"""Graph-Based Visual Saliency (GBVS) after Harel's MATLAB code.

This is a re-implementation of the default path of Jonathan Harel's GBVS
package (release of 7/24/2012; Harel, Koch & Perona, "Graph-Based Visual
Saliency", NIPS 2006). Where the code departs from the paper, we follow the
code:

* dissimilarity ``|A(r) - A(c)|`` (the code's algtype 2), not ``|log(A_r/A_c)|``;
* normalisation by raising each activation to the power 1.5, not a second
  Markov chain;
* maps are summed within a channel, never averaged.

Pipeline (``DIO`` channels, pyramid levels 2, 3 and 4, 24 maps):

1. ``I = max(R, G, B)``; ``I, R, G, B`` are halved repeatedly with a 6-tap
   ``[1 5 10 10 5 1] / 32`` low-pass (border taps truncated and renormalised,
   output length ``floor(n / 2)``, inputs with a side <= 10 px unchanged).
2. Per level: 3 DKL colour maps (Harel's ``rgb2dkl`` gamma table and
   matrices), the intensity map, and 4 Gabor orientation maps
   ``|I * g0| + |I * g90|`` with a 13 px linear border taper.
3. Each map is resized to the working size ``round([h w] * 32 / max(h, w))``
   with MATLAB ``imresize`` bicubic semantics (antialiasing when shrinking).
4. Per map, a fully connected graph on the working lattice with weights
   ``exp(-D / (2 sigma^2)) * |A(r) - A(c)|`` (``sigma = 0.15 * mean(h, w)``).
   Its Markov chain is a random walk on an undirected graph, so the
   equilibrium is each node's weighted degree over the total. The degrees
   of all 24 maps come from separable blurs of 32 ramp functions of the map
   values (``_band_degrees``), not from the N^2 pairwise differences.
5. Activations to the power 1.5, summed, 4 px border taper, rescale, Gaussian
   blur (``sigma = 0.02 * max(h, w)``), rescale; optional bicubic upscale to
   the input size.

Departures from Harel's code, all deliberate:

* Harel's code refuses images under 128 px. Any frame with sides >= 2 px is
  accepted here: a frame whose shorter side is under ``MIN_SIDE`` (16 px) is
  first upscaled (bilinear, aspect kept) so that side is 16 px, and the
  result is brought back to the input size as usual.
* The equilibrium is exact; Harel's power iteration stops at
  ``||v_k - v_{k-1}|| <= 1e-4``, up to about 2 % short of it per node.
* The dissimilarity is ``|A(r) - A(c)|`` exactly for two values in
  different bands of width 1/32 of the map's range, and larger by at most
  1/64 for two values in the same band (``GBVS(bands=None)``: exact
  everywhere, about four times slower). On the shared photographs and on
  generated scenes the maps correlate with the exact ones at r >= 0.9989.
* A raw map whose span is below 1e-5 counts as constant (uniform
  activation), instead of having its round-off noise stretched to [0, 1].
* A gray (H, W) frame is replicated to three channels (Harel's code skips
  the colour channel for gray input).
* Most steps run in float32; a constant final map rescales to all zeros.

Threads: everything runs on the calling thread; only the exact graph step
(``bands=None``) shares its work with one pool thread
(``GBVS(n_threads=...)``). Nothing in the per-frame path wakes the worker
threads of OpenBLAS or OpenCV (matrix products are cut into small pieces,
cv2.gemm and cv2.cvtColor are not used): those workers spin for a while
after each job and would take the core another thread needs.
"""

from __future__ import annotations

import functools
import math
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import scipy.fft

from ..validate import check_frame
from .pool import BlockJob, shared_pool, usable_cores

# The public API is the backend (GBVS, GBVSMaps, compute_gbvs). The steps of
# the algorithm below it are public too, each documented with the part of
# Harel's code it follows, so that tests and readers can check one step alone.
__all__ = [
    "GBVS",
    "MIN_SIDE",
    "GBVSMaps",
    "clear_cache",
    "compute_gbvs",
    # step 1: the pyramid
    "decimate",
    # step 2: feature maps (DKL colour, Gabor orientation)
    "DKL_LUT_PATH",
    "load_dkl_lut",
    "dkl_lut",
    "dkl_lut_flat32",
    "dkl_maps",
    "GABOR_KERNELS",
    "gabor_spectra",
    "orientation_maps",
    # step 3: the working size and MATLAB imresize
    "working_size",
    "imresize_matrix",
    # step 4: the graph and its equilibrium
    "rescale_maps",
    "falloff_matrix",
    "weighted_degrees",
    "equilibrium",
    "power_iteration_equilibrium",
    # step 5: the border taper
    "border_mask",
]

#: Frames whose shorter side is below this are upscaled before processing.
MIN_SIDE = 16

_SALMAP_MAX_SIDE = 32  # makeGBVSParams: salmapmaxsize
_LEVELS = (2, 3, 4)  # makeGBVSParams: levels (k halvings, 1 / 2**k)
_GABOR_ANGLES = (0.0, 45.0, 90.0, 135.0)
_GABOR_BORDER = 13  # O_orientation.m: attenuateBordersGBVS(map, 13)
_MASTER_BORDER = 4  # gbvs.m: attenuateBordersGBVS(master_map, 4)
_SIGMA_FRAC_ACT = 0.15
_BLUR_FRAC = 0.02
_NORM_POWER = 1.5  # normalizationType 1
# A raw map whose span is below this is treated as constant. Features live
# on the scale of the [0, 1] input; float32 round-off (e.g. resizing or
# Gabor-filtering a flat image) leaves spans near 1e-7, which min-max
# rescaling would otherwise blow up into full-contrast noise. One uint8 step
# survives decimation and resizing well above this.
_FLAT_SPAN = 1e-5
_DECIMATE_MIN = 10  # mySubsample: a side <= 10 px comes back unchanged
_EQ_BLOCK = 16  # columns of the graph handled per batched step (exact path)
# Ramps through which the graph step evaluates |A(r) - A(c)| (_band_degrees):
# exact across bands of width 1 / 32, over by at most 1 / 64 within one.
_BANDS = 32
# Largest m*n*k per matrix product. OpenBLAS (numpy's BLAS) runs products
# this small on the calling thread; bigger ones wake its worker threads,
# which then spin and take the core the graph step wants. cv2.gemm and
# cv2.cvtColor wake OpenCV's workers the same way, so neither is used.
_GEMM_MAX_MNK = 400_000

# ---------------------------------------------------------------------------
# DKL colour: constants of Harel's util/rgb2dkl.m (a monitor gamma table per
# R, G, B channel; RGB -> LMS matrix; background LMS; LMS -> DKL matrix and
# per-axis scales). Table row k (0-based) is looked up for the 1-based index
# ceil(255 * v) clamped to 1..256. The table (256 x 3) ships with the package
# as text, data/dkl_lut.txt, and is read on first use (dkl_lut).
#: Where Harel's rgb2dkl gamma table ships (256 rows of R, G, B gamma values).
DKL_LUT_PATH = Path(__file__).resolve().parent / "data" / "dkl_lut.txt"


def load_dkl_lut(path: Path) -> np.ndarray:
    """Read the (256, 3) float64 gamma table; a clear error if it is absent."""
    try:
        lut = np.loadtxt(path, dtype=np.float64, comments="#", ndmin=2)
    except FileNotFoundError:
        raise FileNotFoundError(
            f"GBVS colour table {path} is missing: the package was installed "
            "without its data files (pyproject.toml [tool.setuptools.package-data]); "
            "reinstall recompose"
        ) from None
    if lut.shape != (256, 3):
        raise ValueError(
            f"GBVS colour table {path} must be 256 rows of 3 numbers, got {lut.shape}"
        )
    lut.flags.writeable = False
    return lut


@functools.cache
def dkl_lut() -> np.ndarray:
    """Harel's rgb2dkl gamma table, (256, 3) float64, read-only, loaded once."""
    return load_dkl_lut(DKL_LUT_PATH)


@functools.cache
def dkl_lut_flat32() -> np.ndarray:
    """The table flat, float32: entry ``c * 256 + k`` is row k of channel c."""
    flat = np.ascontiguousarray(dkl_lut().T.ravel(), dtype=np.float32)
    flat.flags.writeable = False
    return flat


_LMS0 = np.array([34.918538957799996, 19.314796676499999, 0.585610818500000])
_RGB2LMS = np.array(
    [
        [18.32535, 44.60077, 7.46216],
        [4.09544, 28.20135, 6.66066],
        [0.02114, 0.10325, 1.05258],
    ]
)
_DKL_SCALE = np.array([0.5774, 2.7525, 0.4526])  # "DKLn" axis scales


def _dkl_affine() -> tuple[np.ndarray, np.ndarray]:
    """Fold rgb2dkl's LMS and DKL steps into ``dkl = M @ lut_rgb + b``."""
    l0, m0, s0 = _LMS0
    fac = 1.0 / (l0 + m0)
    rad = math.hypot(l0, m0)
    lms2dkl = np.array(
        [
            [math.sqrt(3.0) * fac, math.sqrt(3.0) * fac, 0.0],
            [rad / l0 * fac, -rad / m0 * fac, 0.0],
            [-fac, -fac, (l0 + m0) / s0 * fac],
        ]
    )
    scaled = _DKL_SCALE[:, None] * lms2dkl
    return scaled @ _RGB2LMS, -(scaled @ _LMS0)


_DKL_MATRIX, _DKL_OFFSET = _dkl_affine()
# [M | b] for cv2.transform, which applies it to every pixel.
_DKL_AFFINE32 = np.hstack([_DKL_MATRIX, _DKL_OFFSET[:, None]]).astype(np.float32)


def dkl_maps(rgb: np.ndarray) -> np.ndarray:
    """DKL luminance and two chromatic maps of one pyramid level.

    Parameters
    ----------
    rgb : ndarray of shape (h, w, 3), float32
        Decimated R, G, B in [0, 1].

    Returns
    -------
    dkl : ndarray of shape (3, h, w), float32
        Luminance, L-M and S-(L+M) axes, as ``rgb2dkl.m`` orders them.
    """
    # MATLAB index ceil(255 v), clamped to 1..256, is row ceil(255 v) - 1.
    idx = np.ceil(rgb * np.float32(255.0))
    np.clip(idx, 1.0, 256.0, out=idx)
    idx = idx.astype(np.intp)
    idx += np.array([-1, 255, 511], dtype=np.intp)  # channel offsets, -1 for 0-based
    lin = dkl_lut_flat32()[idx]
    dkl = cv2.transform(lin, _DKL_AFFINE32)
    return np.ascontiguousarray(dkl.transpose(2, 0, 1))


# ---------------------------------------------------------------------------
# Gabor filters (saltoolbox/makeGaborFilterGBVS.m, set up in initGBVS.m).


def _gabor_kernel(
    angle_deg: float,
    phase_deg: float,
    *,
    stddev: float = 2.0,
    elongation: float = 2.0,
    period: float = math.pi,
) -> np.ndarray:
    """Zero-mean, unit-norm Gabor kernel as Harel builds it.

    Parameters
    ----------
    angle_deg : float
        Orientation; 0 responds to horizontal stripes.
    phase_deg : float
        0 (even) or 90 (odd).
    stddev, elongation, period : float, optional
        Envelope sigma across the stripes, ratio of the sigma along them,
        and the carrier period in pixels.

    Returns
    -------
    kernel : ndarray of shape (2 * r + 1, 2 * r + 1), float64
        ``r = ceil(max_sigma * sqrt(10))`` (13 for the defaults: 27 x 27).

    Examples
    --------
    >>> g = _gabor_kernel(0.0, 0.0)
    >>> g.shape, bool(abs(g.sum()) < 1e-12), bool(abs((g ** 2).sum() - 1) < 1e-12)
    ((27, 27), True, True)
    """
    minor_std = stddev * elongation
    half = math.ceil(max(stddev, minor_std) * math.sqrt(10.0))
    psi = math.radians(phase_deg)
    theta = math.radians(angle_deg)
    omega = 2.0 * math.pi / period
    co, si = math.cos(theta), -math.sin(theta)
    v = np.arange(-half, half + 1, dtype=np.float64)
    rows, cols = v[:, None], v[None, :]
    major = rows * co + cols * si
    minor = rows * si - cols * co
    g = np.cos(omega * major + psi) * np.exp(
        -(major**2) / (2.0 * stddev**2) - minor**2 / (2.0 * minor_std**2)
    )
    g -= g.mean()
    g /= math.sqrt(float((g**2).sum()))
    return g


#: Harel's Gabor kernels (initGBVS.m), stacked as (g0, g90) per angle of
#: ``_GABOR_ANGLES``: shape (8, 27, 27), float64, read-only.
GABOR_KERNELS = np.stack(
    [_gabor_kernel(a, ph) for a in _GABOR_ANGLES for ph in (0.0, 90.0)]
)
GABOR_KERNELS.flags.writeable = False
_GABOR_HALF = GABOR_KERNELS.shape[1] // 2
_GABOR_KERNELS32 = GABOR_KERNELS.astype(np.float32)  # what gabor_spectra transforms
_GABOR_KERNELS32.flags.writeable = False


def gabor_spectra(h: int, w: int) -> np.ndarray:
    """FFT of the 8 Gabor kernels for correlation with an (h, w) map.

    The map is edge-padded by 13 px (myconv2 / padImage) to (h + 26, w + 26)
    and transformed at a fast length at least that large, so the circular
    correlation equals the linear one on the first h x w outputs. Both
    kernels of a pair are even or odd about their centre, so correlation
    equals MATLAB's conv2 up to a sign that ``|.|`` removes.

    Returns
    -------
    spectra : ndarray of shape (8, fh, fw // 2 + 1), complex64
    """
    pad = 2 * _GABOR_HALF
    fh = scipy.fft.next_fast_len(h + pad, real=True)
    fw = scipy.fft.next_fast_len(w + pad, real=True)
    # rfft2 of the kernels zero-padded to (fh, fw), one axis at a time: the
    # first pass transforms only the kernels' own 27 rows (the rest are zero).
    rows = scipy.fft.rfft(_GABOR_KERNELS32, n=fw, axis=2)
    spectra = scipy.fft.fft(rows, n=fh, axis=1, overwrite_x=True)
    return np.conjugate(spectra, out=spectra)


def orientation_maps(inten: np.ndarray, spectra: np.ndarray, out: np.ndarray) -> None:
    """``|I * g0| + |I * g90|`` for the 4 angles, edge replication.

    Parameters
    ----------
    inten : ndarray of shape (h, w), float32
    spectra : ndarray from :func:`gabor_spectra` for (h, w)
    out : ndarray of shape (4, h, w), float32
        Receives the maps (before the border taper).
    """
    h, w = inten.shape
    fh = spectra.shape[1]
    fw = scipy.fft.next_fast_len(w + 2 * _GABOR_HALF, real=True)
    r = _GABOR_HALF
    padded = cv2.copyMakeBorder(inten, r, r, r, r, cv2.BORDER_REPLICATE)
    spec = scipy.fft.rfft2(padded, s=(fh, fw))
    # The inverse transform one axis at a time (what irfft2 does), keeping
    # only the first h rows between the two: the last pass then transforms
    # h rows instead of fh.
    part = scipy.fft.ifft(spec[None] * spectra, axis=1, overwrite_x=True)[:, :h]
    resp = scipy.fft.irfft(part, n=fw, axis=2)[:, :, :w]
    np.abs(resp, out=resp)
    np.add(resp[0::2], resp[1::2], out=out)


# ---------------------------------------------------------------------------
# Small numeric helpers.


def _matlab_round(x: float) -> int:
    """Round half away from zero (MATLAB ``round``) for x >= 0."""
    return math.floor(x + 0.5)


def working_size(h: int, w: int) -> tuple[int, int]:
    """``round([h w] * 32 / max(h, w))`` (initGBVS.m), each side >= 1.

    Examples
    --------
    >>> working_size(480, 640), working_size(300, 451), working_size(500, 741)
    ((24, 32), (21, 32), (22, 32))
    """
    s = _SALMAP_MAX_SIDE / max(h, w)
    return max(1, _matlab_round(h * s)), max(1, _matlab_round(w * s))


def _taper(n: int, border: int) -> np.ndarray:
    """1-D ramp of attenuateBordersGBVS: k / (border + 1) over the outer k."""
    t = np.ones(n, dtype=np.float64)
    if border >= 1:
        ramp = np.arange(1, border + 1, dtype=np.float64) / (border + 1)
        t[:border] = ramp
        t[n - border :] = ramp[::-1]
    return t


def border_mask(h: int, w: int, border: int) -> np.ndarray:
    """Multiplicative mask of attenuateBordersGBVS(map, border).

    Examples
    --------
    >>> border_mask(3, 4, 1)
    array([[0.25, 0.5 , 0.5 , 0.25],
           [0.5 , 1.  , 1.  , 0.5 ],
           [0.25, 0.5 , 0.5 , 0.25]])
    """
    if 2 * border > h:
        border = h // 2
    if 2 * border > w:
        border = w // 2
    if border < 1:
        return np.ones((h, w), dtype=np.float64)
    # Rows and columns are scaled one after the other, so corners get both.
    return _taper(h, border)[:, None] * _taper(w, border)[None, :]


def _cubic(x: np.ndarray) -> np.ndarray:
    """MATLAB imresize's cubic kernel (Keys, a = -0.5)."""
    ax = np.abs(x)
    ax2 = ax * ax
    ax3 = ax2 * ax
    return (1.5 * ax3 - 2.5 * ax2 + 1.0) * (ax <= 1) + (
        -0.5 * ax3 + 2.5 * ax2 - 4.0 * ax + 2.0
    ) * ((ax > 1) & (ax <= 2))


def imresize_matrix(n_in: int, n_out: int, *, antialias: bool = True) -> np.ndarray:
    """1-D resampling matrix of MATLAB ``imresize(..., 'bicubic')``.

    When shrinking with antialiasing (MATLAB's default), the kernel is
    widened by 1 / scale. Borders mirror (``[1:n, n:-1:1]``) and each row is
    renormalised, as in imresize's ``contributions``.

    Parameters
    ----------
    n_in, n_out : int
        Input and output lengths.
    antialias : bool, optional
        MATLAB's ``'Antialiasing'`` option (only matters when shrinking).

    Returns
    -------
    matrix : ndarray of shape (n_out, n_in), float64
        ``out = matrix @ signal``.

    Examples
    --------
    >>> m = imresize_matrix(8, 4)
    >>> m.shape, bool(np.allclose(m.sum(axis=1), 1.0))
    ((4, 8), True)
    >>> bool(np.allclose(imresize_matrix(5, 5), np.eye(5)))
    True
    """
    scale = n_out / n_in
    width = 4.0
    if scale < 1.0 and antialias:
        kern = lambda x: scale * _cubic(scale * x)
        width = width / scale
    else:
        kern = _cubic
    u = np.arange(1, n_out + 1, dtype=np.float64) / scale + 0.5 * (1.0 - 1.0 / scale)
    left = np.floor(u - width / 2.0)
    taps = math.ceil(width) + 2
    idx = left[:, None] + np.arange(taps)[None, :]  # 1-based
    wts = kern(u[:, None] - idx)
    wts /= wts.sum(axis=1, keepdims=True)
    # mirrored: position m of [1:n, n:-1:1] (0-based, m < 2 n) is input min(m, 2 n - 1 - m)
    m = np.mod(idx.astype(np.intp) - 1, 2 * n_in)
    idx0 = np.minimum(m, 2 * n_in - 1 - m)
    # the taps that mirror onto one input add up (np.add.at's sums, in the same
    # order, from bincount: several times faster)
    flat = (np.arange(n_out, dtype=np.intp)[:, None] * n_in + idx0).ravel()
    return np.bincount(flat, weights=wts.ravel(), minlength=n_out * n_in).reshape(n_out, n_in)


def _mat2gray(a: np.ndarray, *, in_place: bool = False) -> np.ndarray:
    """Min-max rescale to [0, 1]; a constant array becomes all zeros.

    ``in_place`` rescales ``a`` itself (a temporary the caller drops).
    """
    if a.ndim == 2 and a.dtype in (np.float32, np.float64):
        lo, hi = cv2.minMaxLoc(a)[:2]  # both in one pass
    else:
        lo, hi = float(a.min()), float(a.max())
    if not hi > lo:
        return np.zeros_like(a)
    if in_place:
        out = a
        out -= a.dtype.type(lo)
    else:
        out = a - a.dtype.type(lo)
    t = out.dtype.type
    span = t(hi - lo)
    out /= span
    # Round-off can land a hair outside [0, 1] in float32, and only above 1: lo <= x <= hi
    # gives 0 <= x - lo <= hi - lo (each rounded alike), so the largest value is
    # (hi - lo) / span, over 1 only where hi - lo and span were rounded apart.
    if (t(hi) - t(lo)) / span > 1.0:
        np.clip(out, 0.0, 1.0, out=out)
    return out


def _gauss_kernel(sigma: float, nstds: float = 2.0) -> np.ndarray:
    """mygausskernel.m: normal pdf on -round(nstds*sigma)..+round(...), sum 1.

    Examples
    --------
    >>> np.round(_gauss_kernel(0.64), 3)
    array([0.186, 0.629, 0.186])
    """
    half = _matlab_round(sigma * nstds)
    x = np.arange(-half, half + 1, dtype=np.float64)
    k = np.exp(-(x**2) / (2.0 * sigma**2))
    return k / k.sum()


def _matmul_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` in row chunks small enough to stay on the calling thread.

    Parameters
    ----------
    a : ndarray of shape (m, k)
    b : ndarray of shape (k, n)

    Returns
    -------
    product : ndarray of shape (m, n)

    Examples
    --------
    >>> a = np.arange(12.0).reshape(6, 2)
    >>> bool(np.array_equal(_matmul_rows(a, np.eye(2)), a))
    True
    """
    m, k = a.shape
    n = b.shape[1]
    step = max(1, _GEMM_MAX_MNK // max(1, k * n))
    if step >= m:
        return a @ b
    out = np.empty((m, n), dtype=np.result_type(a, b))
    for r0 in range(0, m, step):
        np.matmul(a[r0 : r0 + step], b, out=out[r0 : r0 + step])
    return out


# ---------------------------------------------------------------------------
# Pyramid (saltoolbox/mySubsample.cc).

_LP6_INT = np.array([1.0, 5.0, 10.0, 10.0, 5.0, 1.0], dtype=np.float32)
_LP6 = _LP6_INT / np.float32(32.0)


def decimate(img: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """Halve an image with the 6-tap [1 5 10 10 5 1] / 32 low-pass.

    Output sample j is centred between inputs 2j and 2j+1 (taps 2j-2..2j+3);
    taps falling outside are dropped and the rest renormalised (26 or 31
    instead of 32). Output length is floor(n / 2). An image with a side of
    10 px or less comes back unchanged (but scaled and as float32).

    Parameters
    ----------
    img : ndarray of shape (h, w) or (h, w, c), uint8 or float32
        c <= 4.
    scale : float, optional
        Factor folded into the filter (1/255 turns uint8 into [0, 1]).

    Returns
    -------
    half : ndarray of shape (h // 2, w // 2[, c]), float32

    Examples
    --------
    >>> x = np.arange(12 * 12, dtype=np.float32).reshape(12, 12)
    >>> y = decimate(x)
    >>> y.shape
    (6, 6)
    >>> float(y[0, 0])  # rows/cols 0..3, weights 10 10 5 1 / 26: 13 * 23 / 26
    11.5
    >>> decimate(np.ones((10, 40), np.float32)).shape
    (10, 40)
    """
    h, w = img.shape[:2]
    if h <= _DECIMATE_MIN or w <= _DECIMATE_MIN:
        out = img.astype(np.float32)
        if scale != 1.0:
            out *= np.float32(scale)
        return out
    hh, wh = h // 2, w // 2
    # Output row j takes rows 2j-2..2j+3 (zero outside; the edge fix-up below
    # renormalises): the even rows 2j-2, 2j, 2j+2 with taps 0, 2, 4 and the
    # odd rows 2j-1, 2j+1, 2j+3 with taps 1, 3, 5, each a 3-tap filter at half
    # the rows (strided row views, no copy), so only the rows kept are
    # filtered. The columns are then filtered in full, dst(x) = sum_i k[i]
    # src(x + i - 2), and every other one kept.
    # (cv2.filter2D with a column or row kernel: one pass, where sepFilter2D
    # would make a second one with the other axis's one-tap kernel.) A uint8 frame
    # is summed in int16 with the integer taps (exact, at most 255 * 32, and
    # OpenCV's fastest path from uint8), the 1/32 folded into the row taps.
    if img.dtype == np.uint8:
        even = cv2.filter2D(img[0::2], cv2.CV_16S, _LP6_INT[0::2, None], anchor=(0, 1), borderType=cv2.BORDER_CONSTANT)
        odd = cv2.filter2D(img[1::2], cv2.CV_16S, _LP6_INT[1::2, None], anchor=(0, 1), borderType=cv2.BORDER_CONSTANT)
        rows = cv2.add(even[:hh], odd[:hh]).astype(np.float32)
        k_rows = _LP6 * np.float32(scale / 32.0)
    else:
        k = _LP6 * np.float32(scale) if scale != 1.0 else _LP6
        even = cv2.filter2D(img[0::2], cv2.CV_32F, k[0::2, None], anchor=(0, 1), borderType=cv2.BORDER_CONSTANT)
        odd = cv2.filter2D(img[1::2], cv2.CV_32F, k[1::2, None], anchor=(0, 1), borderType=cv2.BORDER_CONSTANT)
        rows = even[:hh]
        rows += odd[:hh]
        k_rows = _LP6
    full = cv2.filter2D(rows, cv2.CV_32F, k_rows[None, :], anchor=(2, 0), borderType=cv2.BORDER_CONSTANT)
    # Every other column: nearest-neighbour resizing by exactly 1/2 picks
    # column 2i, the same samples as full[:, ::2].copy() but a few times
    # faster than numpy's strided copy of a 3-channel image.
    t = cv2.resize(full[:, : 2 * wh], (wh, hh), interpolation=cv2.INTER_NEAREST)
    if t.ndim < img.ndim:  # cv2 drops a trailing channel axis of size 1
        t = t.reshape(hh, wh, *img.shape[2:])
    first = np.float32(32.0 / 26.0)
    t[0] *= first
    t[-1] *= np.float32(32.0 / (26.0 if h % 2 == 0 else 31.0))
    t[:, 0] *= first
    t[:, -1] *= np.float32(32.0 / (26.0 if w % 2 == 0 else 31.0))
    return t


# ---------------------------------------------------------------------------
# Graph equilibrium.


def falloff_matrix(h: int, w: int, dtype=np.float64) -> np.ndarray:
    """``exp(-D / (2 sigma^2))`` on an h x w lattice, zero diagonal.

    Nodes are numbered row-major. D is the squared euclidean distance in
    pixels and ``sigma = 0.15 * mean(h, w)`` (graphsalapply.m). The matrix is
    the Kronecker product of two 1-D Gaussians, so it is built in O(N^2).

    Returns
    -------
    falloff : ndarray of shape (h * w, h * w)
        Symmetric.
    """
    f = np.kron(*_falloff_factors(h, w, dtype))
    np.fill_diagonal(f, 0.0)
    return f


def _falloff_factors(h: int, w: int, dtype=np.float32) -> tuple[np.ndarray, np.ndarray]:
    """The 1-D Gaussians ``gy`` (h, h) and ``gx`` (w, w) of the falloff.

    ``np.kron(gy, gx)`` is :func:`falloff_matrix` with ones on its
    diagonal, so applying the falloff to an (h, w) image ``v`` is
    ``gy @ v @ gx - v``: two small products instead of one (N, N) one.

    Examples
    --------
    >>> gy, gx = _falloff_factors(3, 4, np.float64)
    >>> f = np.kron(gy, gx)
    >>> np.fill_diagonal(f, 0.0)
    >>> bool(np.allclose(f, falloff_matrix(3, 4)))
    True
    """
    sigma = _SIGMA_FRAC_ACT * (h + w) / 2.0
    denom = 2.0 * sigma * sigma
    gy = np.exp(-(np.subtract.outer(np.arange(h), np.arange(h)) ** 2) / denom)
    gx = np.exp(-(np.subtract.outer(np.arange(w), np.arange(w)) ** 2) / denom)
    return gy.astype(dtype), gx.astype(dtype)


def _matmul_into(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """``out[:] = a @ b`` for 2-D views, cut into products small enough to
    stay on the calling thread (rows of ``a`` or columns of ``b``, whichever
    side is long)."""
    m, k = a.shape
    n = b.shape[1]
    if m >= n:
        step = max(1, _GEMM_MAX_MNK // max(1, k * n))
        for r0 in range(0, m, step):
            np.matmul(a[r0 : r0 + step], b, out=out[r0 : r0 + step])
    else:
        step = max(1, _GEMM_MAX_MNK // max(1, k * m))
        for c0 in range(0, n, step):
            np.matmul(a, b[:, c0 : c0 + step], out=out[:, c0 : c0 + step])


def _band_degrees(
    maps: np.ndarray,
    size_hw: tuple[int, int],
    factors: tuple[np.ndarray, np.ndarray],
    *,
    bands: int = _BANDS,
    chunk: int = 4,
) -> np.ndarray:
    """Weighted degrees of the activation graphs through ``bands`` ramps.

    ``deg[m, c] = sum_r falloff[r, c] * d(A[r], A[c])`` as in
    :func:`weighted_degrees`, without forming the (N, N) differences:
    ``|x - y| = x + y - 2 min(x, y)`` and, with the ramps
    ``v_k(x) = clip(K x - k, 0, 1)`` (k = 0 .. K-1, K = ``bands``),
    ``min(x, y) = (1 / K) sum_k v_k(x) v_k(y)`` whenever x and y lie in
    different bands ``[k / K, (k + 1) / K)``. So

        deg = F a + a * (F 1) - (2 / K) sum_k (F v_k) * v_k,

    where ``F v`` is the falloff applied separably (:func:`_falloff_factors`):
    K + 1 blurs of an (h, w) image per map, O(K N (h + w)) work instead of
    O(N^2). The sum is taken through the cumulative ramps
    ``u_j = sum_{k<j} v_k = min(K x, j)``: at a node c with ``K a_c = f + t``
    (f whole, 0 <= t < 1), ``v_k(a_c)`` is 1 below f, t at f and 0 above, so
    ``sum_k (F v_k)(c) v_k(a_c) = (1 - t) (F u_f)(c) + t (F u_{f+1})(c)``:
    the blurs of the u_j, read at two of them per node, instead of a product
    and a sum over all K. ``d(x, y)`` is ``|x - y|`` exactly for values in different
    bands; within one band it is ``|x - y| + (2 / K) (min(s, t) - s t)``
    (s, t the positions in the band), larger by at most ``1 / (2 K)``, and
    still symmetric, so the chain keeps its closed-form equilibrium.

    Parameters
    ----------
    maps : ndarray of shape (M, N), float32
        Rescaled to [0, 1], nodes row-major on the (h, w) lattice.
    size_hw : tuple of int
    factors : tuple of ndarray
        ``(gy, gx)`` of :func:`_falloff_factors`, float32.
    bands : int, optional
    chunk : int, optional
        Maps per step (their ramps stay in cache).

    Returns
    -------
    deg : ndarray of shape (M, N), float32
        Non-negative.

    Examples
    --------
    Against the brute-force sum with the banded dissimilarity:

    >>> rng = np.random.RandomState(0)
    >>> a = rng.rand(3, 20).astype(np.float32)
    >>> k = 4
    >>> v = np.clip(k * a[:, :, None] - np.arange(k), 0, 1)
    >>> d = a[:, :, None] + a[:, None, :] - 2.0 / k * np.einsum("mrk,mck->mrc", v, v)
    >>> f = falloff_matrix(4, 5)
    >>> ref = np.einsum("mrc,rc->mc", d, f)
    >>> got = _band_degrees(a, (4, 5), _falloff_factors(4, 5), bands=k)
    >>> bool(np.allclose(got, ref, rtol=1e-5))
    True

    and within ``1 / (2 K)`` per unit of falloff above the exact degrees:

    >>> exact = np.einsum("mrc,rc->mc", np.abs(a[:, :, None] - a[:, None, :]), f)
    >>> bool(np.all(got >= exact - 1e-5) and np.all(got <= exact + f.sum(0) / (2 * k)))
    True
    """
    gy, gx = factors
    h, w = size_hw
    m_all = maps.shape[0]
    dt = maps.dtype.type
    # (h, M, w): one map's rows side by side, so that each blur direction
    # is a single product over every map and ramp of a chunk.
    a = np.ascontiguousarray(maps.reshape(m_all, h, w).transpose(1, 0, 2))
    ak = a * dt(bands)
    blur_a = np.empty_like(a)
    tmp = np.empty_like(a)
    _matmul_into(a.reshape(h * m_all, w), gx, tmp.reshape(h * m_all, w))
    _matmul_into(gy, tmp.reshape(h, m_all * w), blur_a.reshape(h, m_all * w))
    one_blur = (gy.sum(axis=0)[:, None] * gx.sum(axis=0)[None, :])[:, None, :]
    # F a + a F1 with F = Kron - I: the two -a terms.
    deg = blur_a + a * one_blur
    deg -= dt(2.0) * a
    # u_j = min(K a, j) for j = 1 .. K (u_0 = 0: a >= 0)
    knots = np.arange(1, bands + 1, dtype=maps.dtype)[None, None, :, None]
    whole = np.floor(ak)
    frac = ak - whole
    # each node's f (kept under K: at K a = K, (1 - t) u_{K-1} + t u_K with
    # t = 1 is the same u_K) and its t
    f = np.minimum(whole, dt(bands - 1)).astype(np.intp)
    t = ak - f.astype(maps.dtype)
    size = h * min(chunk, m_all) * bands * w
    bufs = np.empty((2, size), dtype=maps.dtype)
    cross = np.empty_like(a)
    for m0 in range(0, m_all, chunk):
        m1 = min(m_all, m0 + chunk)
        shape = (h, m1 - m0, bands, w)
        # contiguous, so that the reshapes below are views
        u, y = (b[: math.prod(shape)].reshape(shape) for b in bufs)
        np.minimum(ak[:, m0:m1, None, :], knots, out=u)
        _matmul_into(u.reshape(-1, w), gx, y.reshape(-1, w))
        _matmul_into(gy, y.reshape(h, -1), u.reshape(h, -1))  # u[:, :, j - 1] = Kron u_j
        # flat positions of (row, map, f, col) in u: at u_{f+1}, and w before it at u_f
        fc = f[:, m0:m1]
        at = (np.arange(h * (m1 - m0)).reshape(h, m1 - m0, 1) * bands + fc) * w + np.arange(w)
        flat = u.reshape(-1)
        upper = flat.take(at)
        lower = flat.take(np.maximum(at - w, 0))
        lower *= fc > 0  # u_0 = 0
        cross[:, m0:m1] = lower + t[:, m0:m1] * (upper - lower)
    # sum_k v_k^2 = floor(K a) + frac^2 (the full ramps, then the partial
    # one): the diagonal of the Kronecker product, which the falloff lacks.
    cross -= whole
    cross -= frac * frac
    deg -= dt(2.0 / bands) * cross
    np.maximum(deg, 0.0, out=deg)  # round-off near zero-contrast nodes
    return np.ascontiguousarray(deg.transpose(1, 0, 2)).reshape(m_all, h * w)


def rescale_maps(maps: np.ndarray) -> np.ndarray:
    """Per map: min-max to [0, 1], as formMapPyramid.m does before the graph.

    Harel adds 1e-12 to an all-zero map, which leaves it constant. Here any
    map whose span is below ``_FLAT_SPAN`` counts as constant and becomes
    all zeros, which the equilibrium turns into its uniform fallback.

    Parameters
    ----------
    maps : ndarray of shape (M, N), float

    Returns
    -------
    rescaled : ndarray of shape (M, N), same dtype

    Examples
    --------
    >>> rescale_maps(np.array([[1.0, 2.0, 3.0], [5.0, 5.0, 5.0 + 1e-9]]))
    array([[0. , 0.5, 1. ],
           [0. , 0. , 0. ]])
    """
    lo = maps.min(axis=1, keepdims=True)
    hi = maps.max(axis=1, keepdims=True)
    span = hi - lo
    ok = span > _FLAT_SPAN
    scale = np.where(ok, 1.0 / np.where(ok, span, 1.0), 0.0).astype(maps.dtype)
    return (maps - lo) * scale


def weighted_degrees(
    maps: np.ndarray,
    falloff: np.ndarray,
    *,
    block: int = _EQ_BLOCK,
    executor: Executor | None = None,
    n_workers: int = 1,
) -> np.ndarray:
    """``deg[m, c] = sum_r falloff[r, c] * |maps[m, r] - maps[m, c]|``.

    All maps go through each step together: a block of columns c makes one
    (block, M, N) array of absolute differences, which stays in cache and is
    reduced against the falloff by one batched dot product. With an
    executor, ``n_workers - 1`` pool threads help the calling thread
    (numpy releases the GIL in both steps); blocks are claimed on demand
    (:class:`~engine.saliency.pool.BlockJob`), so the result does not
    depend on who computed what.

    Parameters
    ----------
    maps : ndarray of shape (M, N), float32 or float64
    falloff : ndarray of shape (N, N), same dtype, symmetric
    block : int, optional
        Columns per step.
    executor : concurrent.futures.Executor, optional
    n_workers : int, optional
        Threads in all, the caller included, when ``executor`` is given.

    Returns
    -------
    deg : ndarray of shape (M, N), same dtype
    """
    m, n = maps.shape
    maps_t = np.ascontiguousarray(maps.T)
    deg_t = np.empty((n, m), dtype=maps.dtype)

    def make_worker():
        buf = np.empty((min(block, n), m, n), dtype=maps.dtype)  # one per thread

        def run(i: int) -> None:
            c0 = i * block
            c1 = min(n, c0 + block)
            b = buf[: c1 - c0]
            np.subtract(maps[None, :, :], maps_t[c0:c1, :, None], out=b)
            np.abs(b, out=b)
            # falloff is symmetric: its rows c0..c1 are the needed
            # columns. vecdot, not matmul: OpenBLAS would thread these
            # gemv shapes, and its threads would fight this job's.
            np.vecdot(b, falloff[c0:c1, None, :], out=deg_t[c0:c1])

        return run

    BlockJob(-(-n // block), make_worker).run(executor, n_workers)
    return np.ascontiguousarray(deg_t.T)


def equilibrium(
    maps: np.ndarray,
    falloff: np.ndarray,
    *,
    executor: Executor | None = None,
    n_workers: int = 1,
) -> np.ndarray:
    """Stationary distributions of the GBVS activation chains, closed form.

    Weights ``W[r, c] = falloff[r, c] * |A[r] - A[c]|`` are symmetric, so the
    column-normalised chain is a random walk on an undirected graph and its
    equilibrium is ``deg / deg.sum()`` with ``deg = W.sum(axis=0)``. That is
    what Harel's power iteration converges to. A map without contrast (all
    degrees zero) gets the uniform distribution, which is what the power
    iteration returns when its 0/0 columns make the sum non-finite.

    Parameters
    ----------
    maps : ndarray of shape (M, N), float32 or float64
        Maps already rescaled to [0, 1], flattened like ``falloff``'s nodes.
    falloff : ndarray of shape (N, N), same dtype
    executor, n_workers : optional
        Passed to :func:`weighted_degrees`.

    Returns
    -------
    activation : ndarray of shape (M, N), same dtype
        Each row sums to 1.

    Examples
    --------
    With unit falloff between distinct nodes, node degrees of [0, 0, 1] are
    1, 1 and 2; a constant map falls back to uniform:

    >>> f = np.ones((3, 3)) - np.eye(3)
    >>> equilibrium(np.array([[0.0, 0.0, 1.0], [0.5, 0.5, 0.5]]), f)
    array([[0.25      , 0.25      , 0.5       ],
           [0.33333333, 0.33333333, 0.33333333]])
    """
    deg = weighted_degrees(maps, falloff, executor=executor, n_workers=n_workers)
    return _normalise_degrees(deg)


def _normalise_degrees(deg: np.ndarray) -> np.ndarray:
    """Each row over its sum; a row without contrast (all zero) is uniform."""
    total = deg.sum(axis=1, keepdims=True)
    ok = total > 0
    act = np.where(ok, deg / np.where(ok, total, 1.0), 1.0 / deg.shape[1])
    return act.astype(deg.dtype, copy=False)


def power_iteration_equilibrium(
    a: np.ndarray, falloff: np.ndarray, *, tol: float = 1e-4, max_iter: int = 100_000
) -> tuple[np.ndarray, int]:
    """Harel's principalEigenvectorRaw on one map: reference for tests.

    Builds the column-normalised Markov matrix explicitly, starts from the
    uniform vector and iterates ``v <- M v`` until ``||v_k - v_{k-1}|| <= tol``.
    If the sum stops being finite (0/0 columns of a constant map), the
    previous vector is returned, as in Harel's code.

    Parameters
    ----------
    a : ndarray of shape (N,), float64
        One map rescaled to [0, 1].
    falloff : ndarray of shape (N, N), float64

    Returns
    -------
    v : ndarray of shape (N,), float64
        Sums to 1.
    iterations : int
    """
    w = falloff * np.abs(a[:, None] - a[None, :])
    with np.errstate(divide="ignore", invalid="ignore"):
        markov = w / w.sum(axis=0, keepdims=True)
    n = a.shape[0]
    v = np.full(n, 1.0 / n)
    it = 0
    df = np.inf
    while df > tol and it < max_iter:
        old = v
        with np.errstate(invalid="ignore"):
            v = markov @ v
        it += 1
        s = v.sum()
        if not (np.isfinite(s) and s >= 0):
            v = old
            break
        df = float(np.linalg.norm(old - v))
    return v / v.sum(), it


# ---------------------------------------------------------------------------
# Public API.


@dataclass(frozen=True)
class GBVSMaps:
    """Both outputs of one GBVS run (Harel's ``master_map`` and ``_resized``).

    Attributes
    ----------
    master_map : ndarray of shape (h, w), float32
        Saliency at the working size ``round([H W] * 32 / max(H, W))``, in [0, 1].
    master_map_resized : ndarray of shape (H, W), float32
        The same map bicubic-upscaled to the input size and rescaled to
        [0, 1].
    """

    master_map: np.ndarray
    master_map_resized: np.ndarray


def _check_frame(frame: np.ndarray) -> np.ndarray:
    """Validate a BGR (or gray) uint8 frame, sides at least 2 px; return it as (H, W, 3)."""
    frame = check_frame(frame, channels=(3,), dtypes=(np.uint8,), min_side=2)
    if frame.ndim == 2:
        frame = np.repeat(frame[:, :, None], 3, axis=2)
    return frame


# Size-dependent constants (graph falloff and its factors, Gabor spectra, resampling
# matrices, border masks) by size, shared by every GBVS of the process: a detector
# built anew for each photo (or a second camera stream) does not build them again.
# The arrays are read-only; building one twice (two threads at once) is harmless, as it
# depends on the size alone.
_CONSTANTS: dict[str, dict] = {"falloff": {}, "factors": {}, "gabor": {}, "resize": {}, "masks": {}}


def clear_cache() -> None:
    """Forget GBVS's size-dependent constants, every instance's: the next call at any
    size builds them again, as the first frame of a process does (``bench_detect``'s
    ``first_frame`` benchmark measures that cost).

    Examples
    --------
    >>> frame = np.full((48, 64, 3), 40, np.uint8)
    >>> a = GBVS()(frame); clear_cache(); b = GBVS()(frame)
    >>> bool(np.array_equal(a, b))
    True
    """
    for cache in _CONSTANTS.values():
        cache.clear()


class GBVS:
    """Graph-Based Visual Saliency backend: a callable frame -> saliency map.

    Parts that depend only on sizes (graph falloff per working size, Gabor
    spectra per pyramid level, resampling matrices, border masks) are built
    on first use at each size and kept for the process, shared by every
    instance (read-only arrays; :func:`clear_cache` forgets them, so that the
    next call costs what the first frame of a process does: about 2.3 ms
    more at 640 x 480 on one core); the Gabor kernels and DKL tables
    are module constants (the DKL gamma table is read once, on first use,
    from the package's ``data/dkl_lut.txt``). No state carries from one frame to the next, so a
    result never depends on call order.

    Parameters
    ----------
    n_threads : int, optional
        Threads for the exact graph step (``bands=None``; a process-wide
        pool, :func:`engine.saliency.pool.shared_pool`). Default: 2, or 1 when the process may run on one core only.
        1 runs everything on the calling thread.
    bands : int or None, optional
        The graph step evaluates the dissimilarity ``|A(r) - A(c)|``
        through this many ramp functions of the map values
        (:func:`_band_degrees`): exact between values in different bands
        of width ``1 / bands``, larger by at most ``1 / (2 bands)`` within
        one; it runs on the calling thread. ``None``: the exact O(N^2)
        pairwise sum (:func:`equilibrium`), about four times slower.

    Raises
    ------
    ValueError
        If ``n_threads`` < 1 or ``bands`` < 1.

    Examples
    --------
    >>> frame = np.full((48, 64, 3), 40, np.uint8)
    >>> frame[20:28, 30:38] = (0, 0, 255)
    >>> gbvs = GBVS()
    >>> sal = gbvs(frame)
    >>> sal.shape, sal.dtype, float(sal.min()), float(sal.max())
    ((48, 64), dtype('float32'), 0.0, 1.0)
    >>> gbvs.working_map(frame).shape
    (24, 32)
    """

    #: what :meth:`__call__` returns is a new float32 array with values in [0, 1]
    #: (:class:`engine.detect.ElementDetector` then need not look)
    unit_range_maps = True

    def __init__(self, n_threads: int | None = None, *, bands: int | None = _BANDS) -> None:
        if n_threads is None:
            n_threads = min(2, usable_cores())
        if int(n_threads) != n_threads or n_threads < 1:
            raise ValueError(f"n_threads must be an integer >= 1, got {n_threads!r}")
        if bands is not None and (int(bands) != bands or bands < 1):
            raise ValueError(f"bands must be an integer >= 1 or None, got {bands!r}")
        self.n_threads = int(n_threads)
        self.bands = None if bands is None else int(bands)
        # the process's size-dependent constants (_CONSTANTS), not the instance's own
        self._falloff: dict[tuple[int, int], np.ndarray] = _CONSTANTS["falloff"]
        self._factors: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = _CONSTANTS["factors"]
        self._gabor: dict[tuple[int, int], np.ndarray] = _CONSTANTS["gabor"]
        self._resize: dict[tuple[int, int], np.ndarray] = _CONSTANTS["resize"]
        self._masks: dict[tuple, np.ndarray] = _CONSTANTS["masks"]

    # -- caches ------------------------------------------------------------
    def clear_cache(self) -> None:
        """Drop every size-dependent constant, every instance's (:func:`clear_cache`):
        the next call is cold."""
        clear_cache()

    @staticmethod
    def _cached(cache: dict, key: tuple, build, limit: int):
        value = cache.get(key)
        if value is None:
            if len(cache) >= limit:
                cache.clear()
            value = build()
            for v in value if isinstance(value, tuple) else (value,):
                v.flags.writeable = False
            cache[key] = value
        return value

    def _get_falloff(self, h: int, w: int) -> np.ndarray:
        return self._cached(
            self._falloff, (h, w), lambda: falloff_matrix(h, w, np.float32), 4
        )

    def _get_factors(self, h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
        return self._cached(self._factors, (h, w), lambda: _falloff_factors(h, w, np.float32), 4)

    def _get_gabor(self, h: int, w: int) -> np.ndarray:
        return self._cached(self._gabor, (h, w), lambda: gabor_spectra(h, w), 16)

    def _get_resize(self, n_in: int, n_out: int) -> np.ndarray:
        return self._cached(
            self._resize,
            (n_in, n_out),
            lambda: imresize_matrix(n_in, n_out).astype(np.float32),
            64,
        )

    def _get_resize_t(self, n_in: int, n_out: int) -> np.ndarray:
        return self._cached(
            self._resize,
            (n_in, n_out, "t"),
            lambda: np.ascontiguousarray(self._get_resize(n_in, n_out).T),
            64,
        )

    def _get_mask(self, h: int, w: int, border: int) -> np.ndarray:
        return self._cached(
            self._masks,
            (h, w, border),
            lambda: border_mask(h, w, border).astype(np.float32),
            64,
        )

    def _get_mask64(self, h: int, w: int, border: int) -> np.ndarray:
        return self._cached(self._masks, (h, w, border, "f8"), lambda: border_mask(h, w, border), 64)

    # -- stages ------------------------------------------------------------
    def _feature_maps(self, frame: np.ndarray, size_hw: tuple[int, int]) -> np.ndarray:
        """The 24 raw maps at the working size.

        Parameters
        ----------
        frame : ndarray of shape (H, W, 3), uint8
            BGR.
        size_hw : tuple of int
            Working size (h, w).

        Returns
        -------
        maps : ndarray of shape (24, h, w), float32
            For each type (DKL luminance, DKL L-M, DKL S, intensity, Gabor
            0, 45, 90, 135 degrees), levels 2, 3, 4.
        """
        h, w = size_hw
        # First halving straight from uint8 BGR, with the /255 folded in.
        # Colour and intensity stay two pyramids (joining them into one
        # 4-channel image costs more than it saves).
        inten = np.maximum(np.maximum(frame[:, :, 0], frame[:, :, 1]), frame[:, :, 2])
        inv255 = 1.0 / 255.0
        bgr = decimate(frame, inv255)
        inten = decimate(inten, inv255)
        per_level: list[np.ndarray] = []
        # A side > 10 px halves to >= 5 px and MIN_SIDE keeps frames >= 16 px,
        # so Harel's pruning of levels under 3 px never triggers here.
        for k in range(1, max(_LEVELS) + 1):
            if k > 1:
                bgr = decimate(bgr)
                inten = decimate(inten)
            if k not in _LEVELS:
                continue
            lh, lw = inten.shape
            maps = np.empty((8, lh, lw), dtype=np.float32)
            maps[0:3] = dkl_maps(bgr[:, :, ::-1])
            maps[3] = inten
            orientation_maps(maps[3], self._get_gabor(lh, lw), maps[4:8])
            maps[4:8] *= self._get_mask(lh, lw, _GABOR_BORDER)
            per_level.append(self._resize_stack(maps, h, w))
        stacked = np.stack(per_level, axis=1)  # (8 types, 3 levels, h, w)
        return stacked.reshape(-1, h, w)

    def _resize_stack(self, maps: np.ndarray, h: int, w: int) -> np.ndarray:
        """imresize every map of a (K, lh, lw) stack to (K, h, w).

        Applies the separable bicubic matrices: columns first on all maps
        at once, then rows map by map.
        """
        k, lh, lw = maps.shape
        ry = self._get_resize(lh, h)
        rx_t = self._get_resize_t(lw, w)
        cols = _matmul_rows(maps.reshape(k * lh, lw), rx_t).reshape(k, lh, w)
        return np.matmul(ry, cols)  # k products of (h, lh) @ (lh, w): small

    def _master_map(self, maps: np.ndarray) -> np.ndarray:
        """Activation, normalisation, combination and blur -> (h, w) float64."""
        n_maps, h, w = maps.shape
        flat = rescale_maps(maps.reshape(n_maps, h * w))
        if self.bands is not None:
            deg = _band_degrees(
                flat, (h, w), self._get_factors(h, w), bands=self.bands
            )
            act = _normalise_degrees(deg).astype(np.float64)
        else:
            pool = shared_pool(self.n_threads) if self.n_threads > 1 else None
            act = equilibrium(
                flat, self._get_falloff(h, w), executor=pool, n_workers=self.n_threads
            ).astype(np.float64)
        # Sum within channels, then channels with unit weights: one total.
        master = (act**_NORM_POWER).sum(axis=0).reshape(h, w)
        master *= self._get_mask64(h, w, _MASTER_BORDER)
        master = _mat2gray(master)
        k = _gauss_kernel(max(h, w) * _BLUR_FRAC)
        master = cv2.sepFilter2D(
            master, cv2.CV_64F, k, k, borderType=cv2.BORDER_REPLICATE
        )
        return _mat2gray(master)

    def _run(
        self, frame: np.ndarray, resized: bool
    ) -> tuple[np.ndarray, np.ndarray | None]:
        frame = _check_frame(frame)
        in_h, in_w = frame.shape[:2]
        work = frame
        short = min(in_h, in_w)
        if short < MIN_SIDE:
            f = MIN_SIDE / short
            size_wh = (
                max(MIN_SIDE, math.ceil(in_w * f)),
                max(MIN_SIDE, math.ceil(in_h * f)),
            )
            work = cv2.resize(frame, size_wh, interpolation=cv2.INTER_LINEAR)
        size_hw = working_size(*work.shape[:2])
        small = self._master_map(self._feature_maps(work, size_hw)).astype(np.float32)
        if not resized:
            return small, None
        # imresize(master_map, [H W]) (bicubic), then mat2gray.
        ry = self._get_resize(size_hw[0], in_h)
        rx_t = self._get_resize_t(size_hw[1], in_w)
        big = _matmul_rows(_matmul_rows(ry, small), rx_t)
        return small, _mat2gray(big, in_place=True)

    # -- public ------------------------------------------------------------
    def compute(self, frame: np.ndarray) -> GBVSMaps:
        """Run GBVS on one frame and return both maps.

        Parameters
        ----------
        frame : ndarray of shape (H, W, 3) or (H, W), uint8
            BGR image as OpenCV delivers it; a gray image is replicated to
            three channels. Sides must be >= 2 px.

        Returns
        -------
        maps : GBVSMaps
            ``master_map`` at the working size and ``master_map_resized``
            at (H, W).

        Raises
        ------
        ValueError
            If ``frame`` is not a uint8 (H, W, 3) or (H, W) array with
            sides >= 2 px.
        """
        small, big = self._run(frame, resized=True)
        return GBVSMaps(small, big)

    def working_map(self, frame: np.ndarray) -> np.ndarray:
        """Saliency at the working size (Harel's ``master_map``).

        Parameters
        ----------
        frame : ndarray of shape (H, W, 3) or (H, W), uint8

        Returns
        -------
        saliency : ndarray of shape (h, w), float32
            ``(h, w) = round([H W] * 32 / max(H, W))``; values in [0, 1].

        Raises
        ------
        ValueError
            As :meth:`compute`.
        """
        return self._run(frame, resized=False)[0]

    def __call__(self, frame: np.ndarray) -> np.ndarray:
        """Saliency at the input size (Harel's ``master_map_resized``).

        Parameters
        ----------
        frame : ndarray of shape (H, W, 3) or (H, W), uint8

        Returns
        -------
        saliency : ndarray of shape (H, W), float32
            Values in [0, 1].

        Raises
        ------
        ValueError
            As :meth:`compute`.
        """
        return self._run(frame, resized=True)[1]


_DEFAULT = GBVS()


def compute_gbvs(frame: np.ndarray, *, output: str = "input") -> np.ndarray:
    """Compute a graph-based visual saliency map.

    Uses a module-level :class:`GBVS` instance, so size-dependent constants
    are shared between calls.

    Parameters
    ----------
    frame : ndarray of shape (H, W, 3) or (H, W), uint8
        BGR image (gray is replicated to three channels).
    output : {'input', 'working'}, optional
        ``'input'``: the map at (H, W); ``'working'``: the map at the
        working size ``round([H W] * 32 / max(H, W))``.

    Returns
    -------
    saliency : ndarray of shape (H, W) or (h, w), float32
        Values in [0, 1].

    Raises
    ------
    ValueError
        If ``frame`` is not a valid uint8 image or ``output`` is unknown.

    Examples
    --------
    >>> frame = np.zeros((48, 64, 3), np.uint8)
    >>> frame[20:28, 30:38] = 255
    >>> compute_gbvs(frame).shape
    (48, 64)
    >>> compute_gbvs(frame, output="working").shape
    (24, 32)
    """
    if output == "input":
        return _DEFAULT(frame)
    if output == "working":
        return _DEFAULT.working_map(frame)
    raise ValueError(f"output must be 'input' or 'working', got {output!r}")
