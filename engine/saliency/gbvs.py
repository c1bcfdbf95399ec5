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

import math
import os
import threading
from concurrent.futures import Executor, ThreadPoolExecutor
from dataclasses import dataclass

import cv2
import numpy as np
import scipy.fft

__all__ = ["GBVS", "MIN_SIDE", "GBVSMaps", "compute_gbvs"]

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
# ceil(255 * v) clamped to 1..256.
_DKL_LUT_TEXT = """
    0.024935 0.0076954 0.042291
    0.024974 0.0077395 0.042346
    0.025013 0.0077836 0.042401
    0.025052 0.0078277 0.042456
    0.025091 0.0078717 0.042511
    0.02513 0.0079158 0.042566
    0.025234 0.007992 0.042621
    0.025338 0.0080681 0.042676
    0.025442 0.0081443 0.042731
    0.025545 0.0082204 0.042786
    0.025649 0.0082966 0.042841
    0.025747 0.0084168 0.042952
    0.025844 0.0085371 0.043062
    0.025942 0.0086573 0.043172
    0.026039 0.0087776 0.043282
    0.026136 0.0088978 0.043392
    0.026234 0.0090581 0.043502
    0.026331 0.0092184 0.043612
    0.026429 0.0093788 0.043722
    0.026526 0.0095391 0.043833
    0.026623 0.0096994 0.043943
    0.026818 0.0099198 0.044141
    0.027013 0.01014 0.044339
    0.027208 0.010361 0.044537
    0.027403 0.010581 0.044736
    0.027597 0.010802 0.044934
    0.027857 0.010994 0.04522
    0.028117 0.011186 0.045507
    0.028377 0.011379 0.045793
    0.028636 0.011571 0.046079
    0.028896 0.011764 0.046366
    0.029104 0.012068 0.046652
    0.029312 0.012373 0.046938
    0.029519 0.012677 0.047225
    0.029727 0.012982 0.047511
    0.029935 0.013287 0.047797
    0.030273 0.013663 0.048326
    0.03061 0.01404 0.048855
    0.030948 0.014417 0.049383
    0.031286 0.014794 0.049912
    0.031623 0.01517 0.050441
    0.032156 0.015707 0.051035
    0.032688 0.016244 0.05163
    0.033221 0.016782 0.052225
    0.033753 0.017319 0.052819
    0.034286 0.017856 0.053414
    0.034961 0.018693 0.054493
    0.035636 0.019531 0.055573
    0.036312 0.020369 0.056652
    0.036987 0.021206 0.057731
    0.037662 0.022044 0.058811
    0.038623 0.023246 0.060044
    0.039584 0.024449 0.061278
    0.040545 0.025651 0.062511
    0.041506 0.026854 0.063744
    0.042468 0.028056 0.064978
    0.043857 0.029659 0.066806
    0.045247 0.031263 0.068634
    0.046636 0.032866 0.070463
    0.048026 0.034469 0.072291
    0.049416 0.036072 0.074119
    0.051221 0.038156 0.076476
    0.053026 0.04024 0.078833
    0.054831 0.042325 0.081189
    0.056636 0.044409 0.083546
    0.058442 0.046493 0.085903
    0.06039 0.048737 0.087996
    0.062338 0.050982 0.090088
    0.064286 0.053226 0.092181
    0.066234 0.055471 0.094273
    0.068182 0.057715 0.096366
    0.070519 0.06012 0.098921
    0.072857 0.062525 0.10148
    0.075195 0.06493 0.10403
    0.077532 0.067335 0.10659
    0.07987 0.069739 0.10914
    0.082208 0.072345 0.11176
    0.084545 0.07495 0.11438
    0.086883 0.077555 0.117
    0.089221 0.08016 0.11963
    0.091558 0.082766 0.12225
    0.094026 0.085611 0.12533
    0.096494 0.088457 0.12841
    0.098961 0.091303 0.1315
    0.10143 0.094148 0.13458
    0.1039 0.096994 0.13767
    0.10688 0.10028 0.14119
    0.10987 0.10357 0.14471
    0.11286 0.10685 0.14824
    0.11584 0.11014 0.15176
    0.11883 0.11343 0.15529
    0.12208 0.11695 0.15903
    0.12532 0.12048 0.16278
    0.12857 0.12401 0.16652
    0.13182 0.12754 0.17026
    0.13506 0.13106 0.17401
    0.1387 0.13499 0.17819
    0.14234 0.13892 0.18238
    0.14597 0.14285 0.18656
    0.14961 0.14677 0.19075
    0.15325 0.1507 0.19493
    0.15727 0.15519 0.19956
    0.1613 0.15968 0.20419
    0.16532 0.16417 0.20881
    0.16935 0.16866 0.21344
    0.17338 0.17315 0.21806
    0.17805 0.17796 0.22291
    0.18273 0.18277 0.22775
    0.1874 0.18758 0.2326
    0.19208 0.19238 0.23744
    0.19675 0.19719 0.24229
    0.20156 0.20224 0.24758
    0.20636 0.20729 0.25286
    0.21117 0.21234 0.25815
    0.21597 0.21739 0.26344
    0.22078 0.22244 0.26872
    0.2261 0.22806 0.27423
    0.23143 0.23367 0.27974
    0.23675 0.23928 0.28524
    0.24208 0.24489 0.29075
    0.2474 0.2505 0.29626
    0.25299 0.25651 0.3022
    0.25857 0.26253 0.30815
    0.26416 0.26854 0.3141
    0.26974 0.27455 0.32004
    0.27532 0.28056 0.32599
    0.28156 0.28697 0.33238
    0.28779 0.29339 0.33877
    0.29403 0.2998 0.34515
    0.30026 0.30621 0.35154
    0.30649 0.31263 0.35793
    0.3126 0.31904 0.36388
    0.3187 0.32545 0.36982
    0.32481 0.33186 0.37577
    0.33091 0.33828 0.38172
    0.33701 0.34469 0.38767
    0.34325 0.3511 0.39361
    0.34948 0.35752 0.39956
    0.35571 0.36393 0.40551
    0.36195 0.37034 0.41145
    0.36818 0.37675 0.4174
    0.37429 0.38317 0.42313
    0.38039 0.38958 0.42885
    0.38649 0.39599 0.43458
    0.3926 0.4024 0.44031
    0.3987 0.40882 0.44604
    0.40494 0.41523 0.45198
    0.41117 0.42164 0.45793
    0.4174 0.42806 0.46388
    0.42364 0.43447 0.46982
    0.42987 0.44088 0.47577
    0.43623 0.44689 0.48128
    0.4426 0.45291 0.48678
    0.44896 0.45892 0.49229
    0.45532 0.46493 0.4978
    0.46169 0.47094 0.5033
    0.46792 0.47695 0.50837
    0.47416 0.48297 0.51344
    0.48039 0.48898 0.5185
    0.48662 0.49499 0.52357
    0.49286 0.501 0.52863
    0.49805 0.50701 0.53392
    0.50325 0.51303 0.53921
    0.50844 0.51904 0.54449
    0.51364 0.52505 0.54978
    0.51883 0.53106 0.55507
    0.52442 0.53667 0.55969
    0.53 0.54228 0.56432
    0.53558 0.5479 0.56894
    0.54117 0.55351 0.57357
    0.54675 0.55912 0.57819
    0.55182 0.56433 0.58304
    0.55688 0.56954 0.58789
    0.56195 0.57475 0.59273
    0.56701 0.57996 0.59758
    0.57208 0.58517 0.60242
    0.57675 0.58998 0.60639
    0.58143 0.59479 0.61035
    0.5861 0.5996 0.61432
    0.59078 0.60441 0.61828
    0.59545 0.60922 0.62225
    0.60065 0.61403 0.62709
    0.60584 0.61884 0.63194
    0.61104 0.62365 0.63678
    0.61623 0.62846 0.64163
    0.62143 0.63327 0.64648
    0.62584 0.63808 0.65088
    0.63026 0.64289 0.65529
    0.63468 0.6477 0.65969
    0.63909 0.65251 0.6641
    0.64351 0.65731 0.6685
    0.64857 0.66132 0.67269
    0.65364 0.66533 0.67687
    0.6587 0.66934 0.68106
    0.66377 0.67335 0.68524
    0.66883 0.67735 0.68943
    0.67273 0.68136 0.69361
    0.67662 0.68537 0.6978
    0.68052 0.68938 0.70198
    0.68442 0.69339 0.70617
    0.68831 0.69739 0.71035
    0.69221 0.7022 0.7141
    0.6961 0.70701 0.71784
    0.7 0.71182 0.72159
    0.7039 0.71663 0.72533
    0.70779 0.72144 0.72907
    0.71169 0.72505 0.73348
    0.71558 0.72866 0.73789
    0.71948 0.73226 0.74229
    0.72338 0.73587 0.7467
    0.72727 0.73948 0.7511
    0.73247 0.74349 0.75507
    0.73766 0.74749 0.75903
    0.74286 0.7515 0.763
    0.74805 0.75551 0.76696
    0.75325 0.75952 0.77093
    0.75714 0.76393 0.77599
    0.76104 0.76834 0.78106
    0.76494 0.77275 0.78612
    0.76883 0.77715 0.79119
    0.77273 0.78156 0.79626
    0.77792 0.78677 0.80132
    0.78312 0.79198 0.80639
    0.78831 0.79719 0.81145
    0.79351 0.8024 0.81652
    0.7987 0.80762 0.82159
    0.80519 0.81283 0.82687
    0.81169 0.81804 0.83216
    0.81818 0.82325 0.83744
    0.82468 0.82846 0.84273
    0.83117 0.83367 0.84802
    0.83636 0.83888 0.85286
    0.84156 0.84409 0.85771
    0.84675 0.8493 0.86256
    0.85195 0.85451 0.8674
    0.85714 0.85972 0.87225
    0.86364 0.86613 0.87819
    0.87013 0.87255 0.88414
    0.87662 0.87896 0.89009
    0.88312 0.88537 0.89604
    0.88961 0.89178 0.90198
    0.8961 0.8986 0.90947
    0.9026 0.90541 0.91696
    0.90909 0.91222 0.92445
    0.91558 0.91904 0.93194
    0.92208 0.92585 0.93943
    0.92857 0.93307 0.94493
    0.93506 0.94028 0.95044
    0.94156 0.94749 0.95595
    0.94805 0.95471 0.96145
    0.95455 0.96192 0.96696
    0.96364 0.96954 0.97357
    0.97273 0.97715 0.98018
    0.98182 0.98477 0.98678
    0.99091 0.99238 0.99339
    1 1 1
"""
_DKL_LUT = np.array(_DKL_LUT_TEXT.split(), dtype=np.float64).reshape(256, 3)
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
# Flat LUT: entry ``c * 256 + k`` is row k of channel c.
_DKL_LUT_FLAT32 = np.ascontiguousarray(_DKL_LUT.T.ravel(), dtype=np.float32)


def _dkl_maps(rgb: np.ndarray) -> np.ndarray:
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
    lin = _DKL_LUT_FLAT32[idx]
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


# Kernels stacked as (g0, g90) per angle: shape (8, 27, 27).
_GABOR_KERNELS = np.stack(
    [_gabor_kernel(a, ph) for a in _GABOR_ANGLES for ph in (0.0, 90.0)]
)
_GABOR_HALF = _GABOR_KERNELS.shape[1] // 2


def _gabor_spectra(h: int, w: int) -> np.ndarray:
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
    rows = scipy.fft.rfft(_GABOR_KERNELS.astype(np.float32), n=fw, axis=2)
    return np.conj(scipy.fft.fft(rows, n=fh, axis=1, overwrite_x=True))


def _orientation_maps(inten: np.ndarray, spectra: np.ndarray, out: np.ndarray) -> None:
    """``|I * g0| + |I * g90|`` for the 4 angles, edge replication.

    Parameters
    ----------
    inten : ndarray of shape (h, w), float32
    spectra : ndarray from :func:`_gabor_spectra` for (h, w)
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


def _working_size(h: int, w: int) -> tuple[int, int]:
    """``round([h w] * 32 / max(h, w))`` (initGBVS.m), each side >= 1.

    Examples
    --------
    >>> _working_size(480, 640), _working_size(300, 451), _working_size(500, 741)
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


def _border_mask(h: int, w: int, border: int) -> np.ndarray:
    """Multiplicative mask of attenuateBordersGBVS(map, border).

    Examples
    --------
    >>> _border_mask(3, 4, 1)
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


def _imresize_matrix(n_in: int, n_out: int, *, antialias: bool = True) -> np.ndarray:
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
    >>> m = _imresize_matrix(8, 4)
    >>> m.shape, bool(np.allclose(m.sum(axis=1), 1.0))
    ((4, 8), True)
    >>> bool(np.allclose(_imresize_matrix(5, 5), np.eye(5)))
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
    mirror = np.concatenate([np.arange(n_in), np.arange(n_in)[::-1]])
    idx0 = mirror[np.mod(idx.astype(np.int64) - 1, 2 * n_in)]
    # the taps that mirror onto one input add up (np.add.at's sums, in the same
    # order, from bincount: several times faster)
    flat = (np.repeat(np.arange(n_out), taps) * n_in + idx0.ravel()).astype(np.intp)
    return np.bincount(flat, weights=wts.ravel(), minlength=n_out * n_in).reshape(n_out, n_in)


def _mat2gray(a: np.ndarray, *, in_place: bool = False) -> np.ndarray:
    """Min-max rescale to [0, 1]; a constant array becomes all zeros.

    ``in_place`` rescales ``a`` itself (a temporary the caller drops).
    """
    lo = float(a.min())
    hi = float(a.max())
    if not hi > lo:
        return np.zeros_like(a)
    if in_place:
        out = a
        out -= a.dtype.type(lo)
    else:
        out = a - a.dtype.type(lo)
    out /= out.dtype.type(hi - lo)
    # Round-off can land a hair outside [0, 1] in float32.
    return np.clip(out, 0.0, 1.0, out=out)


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

_LP6 = np.array([1.0, 5.0, 10.0, 10.0, 5.0, 1.0], dtype=np.float32) / np.float32(32.0)


def _decimate(img: np.ndarray, scale: float = 1.0) -> np.ndarray:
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
    >>> y = _decimate(x)
    >>> y.shape
    (6, 6)
    >>> float(y[0, 0])  # rows/cols 0..3, weights 10 10 5 1 / 26: 13 * 23 / 26
    11.5
    >>> _decimate(np.ones((10, 40), np.float32)).shape
    (10, 40)
    """
    h, w = img.shape[:2]
    if h <= _DECIMATE_MIN or w <= _DECIMATE_MIN:
        out = img.astype(np.float32)
        if scale != 1.0:
            out *= np.float32(scale)
        return out
    hh, wh = h // 2, w // 2
    k = _LP6 * np.float32(scale) if scale != 1.0 else _LP6
    # dst(y) = sum_i k[i] src(y + i - anchor): anchor 2 puts the taps on
    # y-2..y+3, so output j is dst(2j). Zero padding plus the edge fix-up
    # below equals the truncated, renormalised taps.
    full = cv2.sepFilter2D(
        img, cv2.CV_32F, k, _LP6, anchor=(2, 2), borderType=cv2.BORDER_CONSTANT
    )
    # Every other row and column: nearest-neighbour resizing by exactly 1/2
    # picks pixel (2j, 2i), the same samples as full[::2, ::2].copy() but
    # a few times faster than numpy's strided copy of a 3-channel image.
    t = cv2.resize(full[: 2 * hh, : 2 * wh], (wh, hh), interpolation=cv2.INTER_NEAREST)
    if t.ndim < full.ndim:  # cv2 drops a trailing channel axis of size 1
        t = t.reshape(hh, wh, *full.shape[2:])
    first = np.float32(32.0 / 26.0)
    t[0] *= first
    t[-1] *= np.float32(32.0 / (26.0 if h % 2 == 0 else 31.0))
    t[:, 0] *= first
    t[:, -1] *= np.float32(32.0 / (26.0 if w % 2 == 0 else 31.0))
    return t


# ---------------------------------------------------------------------------
# Graph equilibrium.


def _falloff_matrix(h: int, w: int, dtype=np.float64) -> np.ndarray:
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

    ``np.kron(gy, gx)`` is :func:`_falloff_matrix` with ones on its
    diagonal, so applying the falloff to an (h, w) image ``v`` is
    ``gy @ v @ gx - v``: two small products instead of one (N, N) one.

    Examples
    --------
    >>> gy, gx = _falloff_factors(3, 4, np.float64)
    >>> f = np.kron(gy, gx)
    >>> np.fill_diagonal(f, 0.0)
    >>> bool(np.allclose(f, _falloff_matrix(3, 4)))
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
    :func:`_weighted_degrees`, without forming the (N, N) differences:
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
    >>> f = _falloff_matrix(4, 5)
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


def _rescale_maps(maps: np.ndarray) -> np.ndarray:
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
    >>> _rescale_maps(np.array([[1.0, 2.0, 3.0], [5.0, 5.0, 5.0 + 1e-9]]))
    array([[0. , 0.5, 1. ],
           [0. , 0. , 0. ]])
    """
    lo = maps.min(axis=1, keepdims=True)
    hi = maps.max(axis=1, keepdims=True)
    span = hi - lo
    ok = span > _FLAT_SPAN
    scale = np.where(ok, 1.0 / np.where(ok, span, 1.0), 0.0).astype(maps.dtype)
    return (maps - lo) * scale


class _DegreeJob:
    """Column blocks of one weighted-degree computation, claimed on demand.

    Any number of threads call :meth:`work`; each claims the next unclaimed
    block until none is left. The caller joins in and then waits only for
    blocks already claimed, so a pool thread that is slow to be scheduled
    (another process holds the second core) costs nothing: the caller
    simply does all the blocks.
    """

    def __init__(self, maps: np.ndarray, falloff: np.ndarray, block: int) -> None:
        self.maps = maps
        self.maps_t = np.ascontiguousarray(maps.T)
        self.falloff = falloff
        self.block = block
        self.n_blocks = -(-maps.shape[1] // block)
        self.deg_t = np.empty((maps.shape[1], maps.shape[0]), dtype=maps.dtype)
        self._lock = threading.Lock()
        self._next = 0
        self._done = 0
        self._finished = threading.Event()
        self._error: BaseException | None = None

    def _claim(self) -> int | None:
        with self._lock:
            if self._next >= self.n_blocks or self._error is not None:
                return None
            i = self._next
            self._next += 1
            return i

    def _finish(self) -> None:
        with self._lock:
            self._done += 1
            if self._done == self.n_blocks:
                self._finished.set()

    def work(self) -> None:
        m, n = self.maps.shape
        buf = None
        try:
            while (i := self._claim()) is not None:
                if buf is None:
                    buf = np.empty((min(self.block, n), m, n), dtype=self.maps.dtype)
                c0 = i * self.block
                c1 = min(n, c0 + self.block)
                b = buf[: c1 - c0]
                np.subtract(self.maps[None, :, :], self.maps_t[c0:c1, :, None], out=b)
                np.abs(b, out=b)
                # falloff is symmetric: its rows c0..c1 are the needed
                # columns. vecdot, not matmul: OpenBLAS would thread these
                # gemv shapes, and its threads would fight this job's.
                np.vecdot(b, self.falloff[c0:c1, None, :], out=self.deg_t[c0:c1])
                self._finish()
        except BaseException as exc:  # handed to the waiting caller
            with self._lock:
                self._error = exc
            self._finished.set()
            raise

    def wait(self) -> np.ndarray:
        self._finished.wait()
        if self._error is not None:
            raise self._error
        return np.ascontiguousarray(self.deg_t.T)


def _weighted_degrees(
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
    (numpy releases the GIL in both steps); blocks are claimed on demand,
    so the result does not depend on who computed what.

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
    job = _DegreeJob(maps, falloff, block)
    if executor is not None and n_workers > 1 and job.n_blocks > 1:
        for _ in range(n_workers - 1):
            executor.submit(job.work)
    job.work()
    return job.wait()


def _equilibrium(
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
        Passed to :func:`_weighted_degrees`.

    Returns
    -------
    activation : ndarray of shape (M, N), same dtype
        Each row sums to 1.

    Examples
    --------
    With unit falloff between distinct nodes, node degrees of [0, 0, 1] are
    1, 1 and 2; a constant map falls back to uniform:

    >>> f = np.ones((3, 3)) - np.eye(3)
    >>> _equilibrium(np.array([[0.0, 0.0, 1.0], [0.5, 0.5, 0.5]]), f)
    array([[0.25      , 0.25      , 0.5       ],
           [0.33333333, 0.33333333, 0.33333333]])
    """
    deg = _weighted_degrees(maps, falloff, executor=executor, n_workers=n_workers)
    return _normalise_degrees(deg)


def _normalise_degrees(deg: np.ndarray) -> np.ndarray:
    """Each row over its sum; a row without contrast (all zero) is uniform."""
    total = deg.sum(axis=1, keepdims=True)
    ok = total > 0
    act = np.where(ok, deg / np.where(ok, total, 1.0), 1.0 / deg.shape[1])
    return act.astype(deg.dtype, copy=False)


def _power_iteration_equilibrium(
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
    """Validate a BGR (or gray) uint8 frame; return it as (H, W, 3)."""
    if not isinstance(frame, np.ndarray):
        # ValueError, not TypeError: STYLE.md has every bad argument raise it.
        raise ValueError(  # noqa: TRY004
            f"frame must be a numpy array, got {type(frame).__name__}"
        )
    if frame.dtype != np.uint8:
        raise ValueError(
            f"frame must be (H, W, 3) or (H, W) uint8, got {frame.shape} {frame.dtype}"
        )
    if frame.ndim == 2:
        frame = np.repeat(frame[:, :, None], 3, axis=2)
    elif frame.ndim != 3 or frame.shape[2] != 3:
        raise ValueError(
            f"frame must be (H, W, 3) or (H, W) uint8, got {frame.shape} {frame.dtype}"
        )
    if frame.shape[0] < 2 or frame.shape[1] < 2:
        raise ValueError(f"frame sides must be >= 2 px, got {frame.shape}")
    return frame


def _usable_cores() -> int:
    """Cores this process may run on (its affinity mask), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not on Linux
        return max(1, os.cpu_count() or 1)


_POOL_LOCK = threading.Lock()
_POOL: ThreadPoolExecutor | None = None
_POOL_SIZE = 0


def _shared_pool(n: int) -> ThreadPoolExecutor:
    """A process-wide pool of at least n threads, created on first use.

    Callers also work on their own thread, so ``n - 1`` workers would do;
    the spare keeps concurrent callers from queueing behind each other.
    """
    global _POOL, _POOL_SIZE
    with _POOL_LOCK:
        if _POOL is None or _POOL_SIZE < n:
            old = _POOL
            _POOL = ThreadPoolExecutor(max_workers=n, thread_name_prefix="gbvs")
            _POOL_SIZE = n
            if old is not None:
                old.shutdown(wait=False)
        return _POOL


class GBVS:
    """Graph-Based Visual Saliency backend: a callable frame -> saliency map.

    Parts that depend only on sizes (graph falloff per working size, Gabor
    spectra per pyramid level, resampling matrices, border masks) are built
    on first use and kept on the instance; the Gabor kernels and DKL tables
    are module constants. No state carries from one frame to the next, so a
    result never depends on call order.

    Parameters
    ----------
    n_threads : int, optional
        Threads for the exact graph step (``bands=None``; a process-wide
        pool). Default: 2, or 1 when the process may run on one core only.
        1 runs everything on the calling thread.
    bands : int or None, optional
        The graph step evaluates the dissimilarity ``|A(r) - A(c)|``
        through this many ramp functions of the map values
        (:func:`_band_degrees`): exact between values in different bands
        of width ``1 / bands``, larger by at most ``1 / (2 bands)`` within
        one; it runs on the calling thread. ``None``: the exact O(N^2)
        pairwise sum (:func:`_equilibrium`), about four times slower.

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

    def __init__(self, n_threads: int | None = None, *, bands: int | None = _BANDS) -> None:
        if n_threads is None:
            n_threads = min(2, _usable_cores())
        if int(n_threads) != n_threads or n_threads < 1:
            raise ValueError(f"n_threads must be an integer >= 1, got {n_threads!r}")
        if bands is not None and (int(bands) != bands or bands < 1):
            raise ValueError(f"bands must be an integer >= 1 or None, got {bands!r}")
        self.n_threads = int(n_threads)
        self.bands = None if bands is None else int(bands)
        self._falloff: dict[tuple[int, int], np.ndarray] = {}
        self._factors: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
        self._gabor: dict[tuple[int, int], np.ndarray] = {}
        self._resize: dict[tuple[int, int], np.ndarray] = {}
        self._masks: dict[tuple[int, int, int], np.ndarray] = {}

    # -- caches ------------------------------------------------------------
    def clear_cache(self) -> None:
        """Drop every size-dependent constant (the next call is cold)."""
        for cache in (self._falloff, self._factors, self._gabor, self._resize, self._masks):
            cache.clear()

    @staticmethod
    def _cached(cache: dict, key: tuple, build, limit: int) -> np.ndarray:
        value = cache.get(key)
        if value is None:
            if len(cache) >= limit:
                cache.clear()
            value = build()
            value.flags.writeable = False
            cache[key] = value
        return value

    def _get_falloff(self, h: int, w: int) -> np.ndarray:
        return self._cached(
            self._falloff, (h, w), lambda: _falloff_matrix(h, w, np.float32), 4
        )

    def _get_factors(self, h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
        value = self._factors.get((h, w))
        if value is None:
            if len(self._factors) >= 4:
                self._factors.clear()
            value = _falloff_factors(h, w, np.float32)
            for v in value:
                v.flags.writeable = False
            self._factors[(h, w)] = value
        return value

    def _get_gabor(self, h: int, w: int) -> np.ndarray:
        return self._cached(self._gabor, (h, w), lambda: _gabor_spectra(h, w), 16)

    def _get_resize(self, n_in: int, n_out: int) -> np.ndarray:
        return self._cached(
            self._resize,
            (n_in, n_out),
            lambda: _imresize_matrix(n_in, n_out).astype(np.float32),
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
            lambda: _border_mask(h, w, border).astype(np.float32),
            64,
        )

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
        bgr = _decimate(frame, inv255)
        inten = _decimate(inten, inv255)
        per_level: list[np.ndarray] = []
        # A side > 10 px halves to >= 5 px and MIN_SIDE keeps frames >= 16 px,
        # so Harel's pruning of levels under 3 px never triggers here.
        for k in range(1, max(_LEVELS) + 1):
            if k > 1:
                bgr = _decimate(bgr)
                inten = _decimate(inten)
            if k not in _LEVELS:
                continue
            lh, lw = inten.shape
            maps = np.empty((8, lh, lw), dtype=np.float32)
            maps[0:3] = _dkl_maps(bgr[:, :, ::-1])
            maps[3] = inten
            _orientation_maps(maps[3], self._get_gabor(lh, lw), maps[4:8])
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
        flat = _rescale_maps(maps.reshape(n_maps, h * w))
        if self.bands is not None:
            deg = _band_degrees(
                flat, (h, w), self._get_factors(h, w), bands=self.bands
            )
            act = _normalise_degrees(deg).astype(np.float64)
        else:
            pool = _shared_pool(self.n_threads) if self.n_threads > 1 else None
            act = _equilibrium(
                flat, self._get_falloff(h, w), executor=pool, n_workers=self.n_threads
            ).astype(np.float64)
        # Sum within channels, then channels with unit weights: one total.
        master = (act**_NORM_POWER).sum(axis=0).reshape(h, w)
        master *= _border_mask(h, w, _MASTER_BORDER)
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
        size_hw = _working_size(*work.shape[:2])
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
