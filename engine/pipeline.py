"""One frame through the whole chain: elements, crop (§5), warp (§6) and render."""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from .validate import as_bgr8
from .config import aspect_in_limits
from .crop import CropConfig, CropSolver
from .elements import Elements
from .render import WarpRenderer
from .types import CropResult
from .warp import NUMERICAL_ERRORS, WarpConfig, WarpResult, WarpSolver, crop_alone_result, elements_in_window

__all__ = ["aspect_changes", "crop_alone", "pixel_cover", "render_or_crop", "source_size", "RecomposeResult", "Recomposer", "output_size"]


@dataclass(frozen=True, eq=False)
class RecomposeResult:
    """What one frame gave: its elements (input pixels), the crop, the warp and I_U.

    ``warp`` is None when the warp was not asked for, or when its numbers failed on
    this frame: then ``image`` is the crop alone and ``warp_failed`` (also in
    ``reason``) says why. A warp that would gain too little is the crop alone too: its
    ``fallback`` (also in ``reason``) says so.
    """

    elements: Elements
    crop: CropResult
    source_size_wh: tuple[int, int]
    warp: WarpResult | None
    image: np.ndarray
    reason: str | None = None
    timings_ms: dict = field(default_factory=dict)
    warp_failed: str | None = None
    #: Retargeting with no warp to show: the crop first found, whose I_S gave the output
    #: size, before the window was chosen again at the output's aspect (``crop``).
    first_crop: CropResult | None = None


def pixel_cover(window, frame_wh: tuple[int, int]) -> tuple[int, int, int, int]:
    """The pixels ``x0:x1, y0:y1`` a window covers, inside the frame and at least one
    pixel each way (a window at y = -3e-14 must not wrap round to the last row)."""
    W, H = frame_wh
    x0, y0 = min(max(0, int(np.floor(window.x))), W - 1), min(max(0, int(np.floor(window.y))), H - 1)
    x1 = min(W, max(x0 + 1, int(np.ceil(window.x + window.w))))
    y1 = min(H, max(y0 + 1, int(np.ceil(window.y + window.h))))
    return x0, y0, x1, y1


#: A window within this many pixels of the output's size, each way, is shown at scale 1:
#: its pixels copied from the nearest whole-pixel position (no resampling blur). Its
#: edges are then off the window's by at most ``PIXEL_FOR_PIXEL + 1/2`` px (the whole-pixel
#: position, and the frame's edge that may push it back), at any resolution: a share of
#: the size would let a 1920-px output be 10 px off.
PIXEL_FOR_PIXEL = 2.0


def crop_alone(img: np.ndarray, window, size_wh: tuple[int, int]) -> np.ndarray:
    """I_U without the warp: the window of ``img`` resampled to ``size_wh``.

    - **Within** :data:`PIXEL_FOR_PIXEL` **px of the output's size**: the output-sized
      window about its centre, at the nearest whole-pixel position, copied pixel for pixel
      (kept inside the frame where the frame is large enough). A nearly whole frame is
      shown as it is, not blurred by a resampling of under 1 % that comes and goes from
      frame to frame (``../shared/photos/tree.avi``: its window of 318.6 × 238.9 of
      320 × 240 was shown resampled on some frames and copied on others).
    - **Enlarged** (in at least one direction): sampled where the
      window is, to the sub-pixel, as :class:`~engine.render.WarpRenderer` samples a
      uniform mesh (output pixel centre ``u + 0.5`` shows input ``x + (u + 0.5)·w/W_U``),
      bilinear. A window moving by a fraction of a pixel moves the picture by that
      fraction times the enlargement, never in whole input-pixel steps.
    - **Reduced** both ways: the window's pixel cover (:func:`pixel_cover`) by area
      averaging (placed to within an input pixel, which is under an output pixel).

    A window reaching past the frame (by more than half a pixel) is sampled where it is in
    every case, the frame's edge pixels repeated beyond it.
    """
    H, W = img.shape[:2]
    W_U, H_U = (int(v) for v in size_wh)
    x, y, w, h = float(window.x), float(window.y), float(window.w), float(window.h)
    sx, sy = w / W_U, h / H_U
    inside = x >= -0.5 and y >= -0.5 and x + w <= W + 0.5 and y + h <= H + 0.5
    if inside and abs(w - W_U) <= PIXEL_FOR_PIXEL and abs(h - H_U) <= PIXEL_FOR_PIXEL:
        x0 = int(round(x + 0.5 * (w - W_U)))
        y0 = int(round(y + 0.5 * (h - H_U)))
        x0 = min(max(x0, 0), W - W_U) if W >= W_U else x0
        y0 = min(max(y0, 0), H - H_U) if H >= H_U else y0
        if 0 <= x0 and x0 + W_U <= W and 0 <= y0 and y0 + H_U <= H:
            return img[y0:y0 + H_U, x0:x0 + W_U].copy()
        sx = sy = 1.0
        x, y = float(x0), float(y0)
    elif inside and sx >= 1.0 and sy >= 1.0:
        x0, y0, x1, y1 = pixel_cover(window, (W, H))
        return cv2.resize(img[y0:y1, x0:x1], (W_U, H_U), interpolation=cv2.INTER_AREA)
    # OpenCV's index coordinates (a pixel's centre at its index): src = s·dst + (x + s/2 - 1/2)
    m = np.array([[sx, 0.0, x + 0.5 * sx - 0.5], [0.0, sy, y + 0.5 * sy - 0.5]])
    return cv2.warpAffine(img, m, (W_U, H_U), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                          borderMode=cv2.BORDER_REPLICATE)


def render_or_crop(renderer: WarpRenderer, img: np.ndarray, warp: WarpResult, window, size_u: tuple[int, int],
                   size_s: tuple[int, int]) -> tuple[np.ndarray, str | None]:
    """I_U rendered through ``warp``; or, when the warp or its render failed on this
    frame, the crop alone and why (one bad frame never ends a stream or a batch)."""
    failed = None if warp.ok else warp.reason
    if failed is None and warp.fallback is not None and _uniform(warp):  # the crop alone: no need to remap
        return crop_alone(img, window, size_u), None
    if failed is None:
        try:
            return renderer.render(img, warp.source_vertices, warp.target_vertices, warp.triangles, size_u,
                                   window=window, source_size_wh=size_s), None
        except NUMERICAL_ERRORS as e:
            failed = f"the render failed on this frame ({type(e).__name__}: {e}); the crop is shown alone"
            renderer.reset()
    return crop_alone(img, window, size_u), failed


def _uniform(warp: WarpResult) -> bool:
    """Whether the mesh is the uniform scaling of I_S (the crop alone), not a blend."""
    k = np.asarray(warp.size_wh, np.float64) / np.asarray(warp.source_size_wh, np.float64)
    return bool(np.allclose(warp.source_vertices * k, warp.target_vertices, atol=1e-6))


def aspect_changes(size_s: tuple[int, int], size_u: tuple[int, int]) -> bool:
    """Whether I_U's aspect differs from I_S's (retargeting) by more than a pixel's rounding."""
    return abs(size_u[0] / size_u[1] - size_s[0] / size_s[1]) > 1.0 / min(size_u)


def _join(*reasons: str | None) -> str | None:
    got = [r for r in reasons if r]
    return "; ".join(got) if got else None


def output_size(source_size_wh: tuple[int, int], *, width_scale: float | None = None,
                size_wh: tuple[int, int] | None = None) -> tuple[int, int]:
    """(W_U, H_U): I_S's size, its width scaled (retargeting, Fig. 7), or a given size.

    Examples
    --------
    >>> output_size((640, 480), width_scale=0.8)
    (512, 480)
    """
    W, H = source_size_wh
    if size_wh is not None and width_scale is not None:
        raise ValueError("give width_scale or size_wh, not both")
    if size_wh is not None:
        w, h = (int(v) for v in size_wh)
        if w < 1 or h < 1:
            raise ValueError(f"size_wh must be positive, got {size_wh}")
        return (w, h)
    if width_scale is not None:
        if not (np.isfinite(width_scale) and width_scale > 0):
            raise ValueError(f"width_scale must be positive, got {width_scale}")
        return (max(1, int(round(W * width_scale))), H)
    return (W, H)


def source_size(frame_wh: tuple[int, int], window) -> tuple[int, int]:
    """I_S: the window resampled to the input's width (its own aspect kept)."""
    W, _ = frame_wh
    return (W, max(1, int(round(W * window.h / window.w))))


class Recomposer:
    """The chain of the paper on one frame, with every stage kept alive for the next.

    Parameters
    ----------
    detector : callable, optional
        Frame -> ``DetectResult`` (an :class:`engine.detect.ElementDetector`); built
        on first use when elements are not given.
    crop_config, warp_config : optional
        Configurations of the two operators.
    """

    def __init__(self, *, detector=None, crop_config: CropConfig | None = None,
                 warp_config: WarpConfig | None = None) -> None:
        self.detector = detector
        self.crop = CropSolver(crop_config)
        self.warp = WarpSolver(warp_config)
        self.renderer = WarpRenderer()

    def run(self, frame: np.ndarray, *, elements: Elements | None = None, width_scale: float | None = None,
            size_wh: tuple[int, int] | None = None, warp: bool = True) -> RecomposeResult:
        """Recompose one frame.

        Parameters
        ----------
        frame : ndarray
            The input picture (BGR, grey or BGRA; uint8 or uint16).
        elements : Elements, optional
            The frame's elements; detected when not given.
        width_scale, size_wh : optional
            The output size (see :func:`output_size`).
        warp : bool
            False stops after the crop: I_U is the crop resampled to the output size.
        """
        img = as_bgr8(frame)
        H, W = img.shape[:2]
        timings: dict[str, float] = {}
        saliency = None
        reason = None
        if elements is None:
            if self.detector is None:
                from .detect import ElementDetector

                self.detector = ElementDetector()
            det = self.detector.detect(img)
            elements, reason = det.elements, det.reason
            timings.update(det.timings_ms)
            saliency = det.saliency
        elif (int(round(elements.width)), int(round(elements.height))) != (W, H):
            raise ValueError(f"elements are for a {elements.width:g}x{elements.height:g} frame, "
                             f"the picture is {W}x{H}")

        t0 = time.perf_counter()
        crop = self.crop.update(elements)
        self.crop.reset()
        timings["crop"] = (time.perf_counter() - t0) * 1e3
        win = crop.window
        size_s = source_size((W, H), win)
        size_u = output_size(size_s, width_scale=width_scale, size_wh=size_wh)

        x0, y0, x1, y1 = pixel_cover(win, (W, H))
        if not warp:
            t0 = time.perf_counter()
            out = crop_alone(img, win, size_u)
            timings["render"] = (time.perf_counter() - t0) * 1e3
            return RecomposeResult(elements, crop, size_s, None, out, reason or crop.reason, timings)

        t0 = time.perf_counter()
        el_s = elements_in_window(elements, win, size_s)
        s_img = cv2.resize(img[y0:y1, x0:x1], size_s, interpolation=cv2.INTER_AREA)
        sal_s = None
        if saliency is not None:
            sh, sw = saliency.shape
            kx, ky = sw / W, sh / H
            sal_s = saliency[int(y0 * ky):max(int(y0 * ky) + 1, int(np.ceil(y1 * ky))),
                             int(x0 * kx):max(int(x0 * kx) + 1, int(np.ceil(x1 * kx)))]
        result = self.warp.update(el_s, size_u, gray=cv2.cvtColor(s_img, cv2.COLOR_BGR2GRAY), saliency=sal_s)
        timings["mesh"] = result.stats.get("mesh_ms", 0.0)
        timings["warp"] = result.stats.get("warp_ms", (time.perf_counter() - t0) * 1e3)
        t0 = time.perf_counter()
        out, failed = render_or_crop(self.renderer, img, result, win, size_u, size_s)
        timings["render"] = (time.perf_counter() - t0) * 1e3
        why = failed or result.fallback  # no warp to show
        if why is not None and aspect_changes(size_s, size_u) and aspect_in_limits(size_u):
            return self._crop_at_aspect(img, elements, crop, size_u, reason, why, timings, warp_failed=failed)
        if failed is not None:  # one bad frame: the crop alone, and say why
            return RecomposeResult(elements, crop, size_s, None, out, _join(reason or crop.reason, failed), timings,
                                   warp_failed=failed)
        # a warp not worth showing is the crop alone (its mesh is the uniform scaling): say why
        return RecomposeResult(elements, crop, size_s, result, out, _join(reason or crop.reason, result.fallback),
                               timings)

    def _crop_at_aspect(self, img, elements, first, size_u, reason, why, timings, *,
                        warp_failed: str | None = None) -> RecomposeResult:
        """Retargeting with no warp to show (``why``): the crop alone, squeezed to another
        aspect, would stretch every subject. The window is chosen again at the output's
        aspect instead (one within the crop's limits, :func:`~engine.config.aspect_in_limits`),
        and scaled uniformly. ``warp_failed``: the warp's numbers failed (then there is no
        warp result), else ``why`` is its fallback."""
        H, W = img.shape[:2]
        t0 = time.perf_counter()
        crop = self.crop.update(elements, config=replace(self.crop.config, aspect_wh=tuple(size_u)))
        self.crop.reset()
        size_s = source_size((W, H), crop.window)
        out = crop_alone(img, crop.window, size_u)
        timings["crop_at_aspect"] = (time.perf_counter() - t0) * 1e3
        said = f"{why}; cropped again at the output's aspect rather than squeeze the crop"
        warp = None if warp_failed else crop_alone_result(elements_in_window(elements, crop.window, size_s), size_u,
                                                         said)
        return RecomposeResult(elements, crop, size_s, warp, out, _join(reason or crop.reason, said), timings,
                               warp_failed=warp_failed, first_crop=first)
