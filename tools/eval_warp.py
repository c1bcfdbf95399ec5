"""Acceptance figures of the warp (issue 10) on photos and hand-held clips.

    python tools/eval_warp.py [--photos | --no-photos] [--clips N] [--frames F] [--seed S]
                              [--jobs J] [--scenes N] [--out out/eval_warp]

Everything goes through the public results of the engine only: ``RecomposeResult``
(``warp``, ``warp_failed``, ``crop.window``, ``source_size_wh``, ``elements``, ``image``,
``timings_ms``), ``WarpResult`` (``distortion``, ``fallback``, ``source_vertices``,
``target_vertices``, ``triangles``) and the stream's ``FrameResult`` (``image``,
``stats``), so that the figures keep their meaning while the warp is rewritten.

A. Photos
---------
Every picture of ``sample_frames/`` (png, jpg) and of ``../shared/photos/``, downscaled
(INTER_AREA) so that its longer side is 640 px; pictures already smaller are kept as
they are (upscaling adds nothing to measure). Each goes through
``engine.pipeline.Recomposer().run(img)`` with the detector on; a sample frame with a
same-named ``.json`` elements file is also run with those elements (the row
``<name>+elements``; the elements are scaled with the picture). Per photo:

- recomposed: a picture came out, warped or (when the bounded warp is not worth it, or
  failed) the crop alone; warped: ``res.warp.fallback`` is None, a warp is shown;
- ``res.warp.distortion``: the largest s1/s2 over all triangles, the share of the
  picture's area with s1/s2 > 1.2, fold-overs, the smallest and largest scale;
- the composition figure of the most salient object (largest saliency × area): its
  centroid's distance to the nearest power point (the thirds' intersections; x over
  the width, y over the height) in the input frame, ``d_in``; the same point in I_S
  (through the crop window), ``d_crop``; and in the output, through the mesh
  (``engine.mesh.locate`` on ``source_vertices``, barycentric on ``target_vertices``),
  ``d_out``, each over its own frame's size. The ratios ``d_crop / d_in`` (what the crop
  alone does) and ``d_out / d_in`` (crop and warp); objects with ``d_in < 0.02`` are
  skipped, being on a power point already. When the output is the crop alone (no warp)
  the output ratio is the crop's.

Acceptance: every photo recomposed; s1/s2 <= 1.3 on every photo; median stretched share
<= 1%; no fold-over; median ``d_out / d_in`` <= 0.6. Beside it, as context that judges
nothing, ``ratio_best`` (:func:`best_whole_ratio`): the smallest ``d_crop / d_in`` that any
window of the crop's aspect and size range reaches while it holds the object whole, its
median, and the output's median on the photos where that best is at most 0.6 (where the
composition has room to move a whole subject at all); and ``ratio_warped``
(:func:`best_warped_ratio`, the table's ``bwarp``): the same window followed by the best
warp of an axis-aligned model that holds every warp issue 10's bounds allow. A picture per photo in ``--out``:
the input with its crop box | the output with the mesh, each triangle coloured by its
s1/s2 (green 1 to yellow 1.2; red filled above 1.2).

B. Clips
--------
640×480 hand-held pans (``engine.synthetic.camera_clip``, jitter 1.5 px) over ``--clips``
photos of ``../shared/photos/`` (misty_lake first), ``--frames`` frames each, run frame by
frame through ``engine.stream.StreamEngine(StreamConfig(mode="recompose"))``. Per clip:
frames in and frames with an output image, frames whose warp failed
(``stats["warp_failed"]``) or fell back (``stats["warp"]["fallback"]`` when ``warp`` is a
dict), and the change ratio of every consecutive pair: the mean absolute difference of
the grey OUTPUT frames over that of the grey INPUT frames (float). The output size may
change between frames (the crop's aspect): the previous output is then resized
(INTER_AREA) to the current one before differencing; such pairs are counted.
Acceptance: every frame written; change ratio <= 1.5 at p95 and <= 2.5 at worst, over all
pairs.

Generated scenes
----------------
``--scenes N`` (default 10) also runs the older figures of issue 4 (:func:`measure`) on
generated scenes and the sample frames' elements at width scales 0.8, 1 and 1.2: fold-overs,
boundary vertices off the output frame, line vertices off their fitted line, object
triangles' |s_x/s_y - 1|. They read further WarpResult fields, with defaults; if they
fail, the section says so and the rest goes on.

Outputs: progress on stderr (tqdm if installed), tables and the acceptance on stdout,
``eval_warp.json`` (every row) and the pictures in ``--out``. Exit 0 whatever the
figures (this is a measurement, not a test).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import traceback
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(REPO))

from adapters.files import IMAGE_SUFFIXES  # noqa: E402
from engine.geometry import box_cut, frame_sides, side_targets  # noqa: E402
from engine.mesh import locate, triangle_areas  # noqa: E402
from engine.pipeline import aspect_changes, crop_alone, source_size  # noqa: E402

SAMPLES = REPO / "sample_frames"
PHOTOS = REPO.parent / "shared" / "photos"
if not PHOTOS.is_dir():
    PHOTOS = Path("/work/shared/photos")
#: Longer side of the photos as measured.
PHOTO_SIDE = 640
#: Objects nearer than this to a power point (in frame fractions) are skipped.
MIN_DISTANCE = 0.02
#: A triangle is drawn red above this s1/s2 (engine.distortion.STRETCH).
RED_ANISOTROPY = 1.2
#: The clips' photos, in the order taken: varied scenes, misty_lake first.
CLIP_PHOTOS = ("misty_lake.jpg", "cups.jpg", "forest_path.jpg", "fig_bowl.jpg", "street.jpg", "beach_aerial.jpg",
               "architecture.jpg", "forest_stream.jpg", "yellow_flower.jpg", "brushes.jpg", "building.jpg",
               "house_sky.jpg")
CLIP_WH = (640, 480)

#: The acceptance limits.
LIMITS = {"max_anisotropy": 1.3, "median_stretched_share": 0.01, "foldovers": 0, "median_ratio": 0.6,
          "change_p95": 1.5, "change_max": 2.5, "object_anisotropy": 1.05}
#: The width scale the clips are also recomposed at (``--retarget-clips``).
CLIP_RETARGET = 0.8
#: A real clip, measured when it is there (DESIGN.md: video is judged on it too).
VIDEO = REPO.parent / "shared" / "photos" / "tree.avi"
#: The width scales each photo is also retargeted to (paper Fig. 7's range).
RETARGET_SCALES = (0.8, 1.2)


# ----------------------------------------------------------------------------------
# Measurements (pure functions; tests/test_eval_warp.py checks them on analytic cases)
# ----------------------------------------------------------------------------------
def power_points(size_wh) -> np.ndarray:
    """The four intersections of the thirds of a ``W × H`` frame, shape (4, 2).

    Examples
    --------
    >>> power_points((300, 150)).tolist()
    [[100.0, 50.0], [200.0, 50.0], [100.0, 100.0], [200.0, 100.0]]
    """
    W, H = (float(v) for v in size_wh)
    return np.array([[W / 3, H / 3], [2 * W / 3, H / 3], [W / 3, 2 * H / 3], [2 * W / 3, 2 * H / 3]])


def power_distance(point_xy, size_wh) -> float:
    """Distance of a point to the nearest power point, x over the width, y over the height.

    Examples
    --------
    >>> power_distance((100, 50), (300, 150))
    0.0
    >>> round(power_distance((150, 75), (300, 150)), 4)   # the centre: hypot(1/6, 1/6)
    0.2357
    """
    W, H = (float(v) for v in size_wh)
    d = (power_points(size_wh) - np.asarray(point_xy, np.float64)) / [W, H]
    return float(np.hypot(d[:, 0], d[:, 1]).min())


def to_source(point_xy, window, source_size_wh) -> np.ndarray:
    """A point of the input frame in I_S: the crop window resampled to ``source_size_wh``."""
    W_S, H_S = source_size_wh
    p = np.asarray(point_xy, np.float64)
    return (p - [window.x, window.y]) * [W_S / window.w, H_S / window.h]


def through_mesh(points_xy, source_vertices, target_vertices, triangles) -> np.ndarray:
    """Points of M_S carried to M_U: the triangle holding each (``engine.mesh.locate``) and
    its barycentric coordinates applied to the target vertices, shape (P, 2)."""
    Vs = np.asarray(source_vertices, np.float64)
    Vu = np.asarray(target_vertices, np.float64)
    T = np.asarray(triangles, np.int64)
    pts = np.asarray(points_xy, np.float64).reshape(-1, 2)
    tri, bary = locate(Vs, T, pts)
    return (bary[:, :, None] * Vu[T[tri]]).sum(1)


def most_salient(elements):
    """The object of largest saliency × area, or None when there is none."""
    objs = list(getattr(elements, "objects", ()) or ())
    if not objs:
        return None
    return max(objs, key=lambda o: float(o.saliency) * float(o.area))


def composition(obj, window, input_size_wh, source_size_wh, output_size_wh, warp=None) -> dict:
    """Where the object's centroid sits against the power points: input, I_S, output.

    ``warp`` is anything with ``source_vertices``, ``target_vertices`` and ``triangles``
    (M_S in I_S pixels, M_U in output pixels); without it the output is I_S scaled, so
    the output distance is the crop's. Ratios are None when ``d_in < MIN_DISTANCE``.
    """
    c_in = np.asarray(obj.centroid, np.float64)
    W_S, H_S = source_size_wh
    c_s = to_source(c_in, window, source_size_wh)
    in_crop = bool(0 <= c_s[0] <= W_S and 0 <= c_s[1] <= H_S)
    d_in = power_distance(c_in, input_size_wh)
    d_crop = power_distance(c_s, source_size_wh)
    if warp is not None:
        c_u = through_mesh(c_s, warp.source_vertices, warp.target_vertices, warp.triangles)[0]
        d_out = power_distance(c_u, output_size_wh)
    else:
        c_u = c_s * [output_size_wh[0] / W_S, output_size_wh[1] / H_S]
        d_out = d_crop
    ok = d_in >= MIN_DISTANCE
    return {"centroid_in": c_in.tolist(), "centroid_s": c_s.tolist(), "centroid_out": np.asarray(c_u).tolist(),
            "in_crop": in_crop, "d_in": d_in, "d_crop": d_crop, "d_out": d_out,
            "ratio_crop": d_crop / d_in if ok else None, "ratio": d_out / d_in if ok else None}


def _windows_holding(box, input_size_wh, aspect_hw: float, min_width: float, steps: int):
    """The windows of aspect ``aspect_hw`` (h / w) inside the frame and at least
    ``min_width`` px wide that hold ``box``: for each of ``steps`` widths from the widest
    down to ``min_width`` where one does, ``(w, h, lo, hi)`` with ``lo``, ``hi`` the
    least and greatest (x, y) of its top-left corner."""
    W, H = (float(v) for v in input_size_wh)
    x0, y0, x1, y1 = (float(v) for v in box)
    w_max = min(W, H / aspect_hw)
    for w in np.linspace(w_max, min(min_width, w_max), steps):
        h = w * aspect_hw
        lo = np.array([max(0.0, x1 - w), max(0.0, y1 - h)])
        hi = np.array([min(x0, W - w), min(y0, H - h)])
        if not np.any(lo > hi + 1e-9):
            yield w, h, lo, hi


def best_whole_ratio(obj, input_size_wh, aspect_hw: float, min_width: float, steps: int = 400) -> float | None:
    """The smallest ``d_crop / d_in`` any crop window can give while it holds the object
    whole: what the crop could reach at best, whatever else it weighs.

    Windows have the crop's aspect ``aspect_hw`` (h / w), lie in the frame, are at least
    ``min_width`` px wide and hold the object's bbox. For each width (``steps`` of them,
    from the widest that fits down to ``min_width``) and each power point, the window that
    puts the centroid on it is clamped into the interval of positions that hold the box;
    the nearest of the four is that width's best. None when ``d_in < MIN_DISTANCE`` or no
    window holds the box.

    Examples
    --------
    >>> from types import SimpleNamespace as O
    >>> small = O(centroid=(50.0, 40.0), bbox=(45.0, 35.0, 55.0, 45.0))
    >>> best_whole_ratio(small, (300, 150), 0.5, 150)   # a window puts it on a power point
    0.0
    >>> big = O(centroid=(150.0, 75.0), bbox=(0.0, 0.0, 300.0, 150.0))
    >>> round(best_whole_ratio(big, (300, 150), 0.5, 150), 6)   # only the whole frame holds it
    1.0
    """
    c, d_in = np.asarray(obj.centroid, np.float64), power_distance(obj.centroid, input_size_wh)
    if d_in < MIN_DISTANCE:
        return None
    best = math.inf
    for w, h, lo, hi in _windows_holding(obj.bbox, input_size_wh, aspect_hw, min_width, steps):
        for p in power_points((1.0, 1.0)):
            xy = np.clip(c - p * [w, h], lo, hi)
            best = min(best, power_distance((c - xy) / [w, h], (1.0, 1.0)))
    return None if not math.isfinite(best) else best / d_in


def _axis_reach(b0, b1, c, s, bg_scale):
    """Where a bounded warp can put a point of an object along one axis, window-normalised:
    ``(lo, hi, ok)``, arrays broadcast. The object spans ``[b0, b1]`` of the window
    ``[0, 1]`` and holds the point ``c``; it is scaled by ``s`` (a similarity: the same in
    both axes), and the background before and after it by any factor within
    ``bg_scale``, so the three lengths fill the output ``[0, 1]``: ``L + s(b1 - b0) + R = 1``
    with ``L / b0`` and ``R / (1 - b1)`` in ``bg_scale``. ``ok`` is False where no such
    warp exists (the object would overflow the output, or not fill what the background
    cannot).

    Examples
    --------
    >>> lo, hi, ok = _axis_reach(0.25, 0.75, 0.5, 1.0, (0.8, 1.25))   # half the width, centred
    >>> round(float(lo), 4), round(float(hi), 4), bool(ok)
    (0.45, 0.55, True)
    >>> bool(_axis_reach(0.0, 1.0, 0.5, 1.1, (0.8, 1.25))[2])   # it fills the axis: no room to grow
    False
    """
    blo, bhi = bg_scale
    o = s * (b1 - b0)
    L_lo = np.maximum(blo * b0, 1.0 - o - bhi * (1.0 - b1))
    L_hi = np.minimum(bhi * b0, 1.0 - o - blo * (1.0 - b1))
    return L_lo + s * (c - b0), L_hi + s * (c - b0), L_lo <= L_hi + 1e-12


def best_warped_ratio(obj, input_size_wh, aspect_hw: float, min_width: float, bg_scale=(0.8, 1.25),
                      object_scale=(0.8, 1.25), steps: int = 400, positions: int = 101, scales: int = 451
                      ) -> float | None:
    """The smallest ``d_out / d_in`` that a crop window holding the object whole and a
    bounded warp after it could give in an axis-aligned model of the warp: context for
    issue 10's median of 0.6, generous to the warp.

    The model: each axis is warped on its own, piecewise linearly, the object as one
    similarity (one scale ``s`` within ``object_scale`` of the global, in both axes:
    objects move as ``β·p + τ`` and never rotate, ``engine.warp_system``) and the
    background on either side of the object's box scaled along the axis by any factor
    within ``bg_scale`` (:func:`_axis_reach`). With ``bg_scale`` issue 10's bound on
    every triangle's scales, (0.8, 1.25), this holds every warp the issue allows that keeps
    the frame's sides, whatever its triangles' rotation: the row from the window's left
    side to the object's leftmost point maps to a path at most 1.25 times as long, and the
    straight path back across the output to a path at most 1/0.8 times as long, so that
    point lands between 0.8 and 1.25 times as far from the side. And it holds more: it lets
    the background be squeezed along one axis and stretched along the other at once
    (s1/s2 up to 1.56), keeps no other element where it was, and weighs nothing but this
    one distance.

    Windows as :func:`best_whole_ratio` (its ``steps`` widths; per axis ``positions``
    evenly spaced positions that hold the box, and those that put the centroid on a
    third), ``scales`` object scales and 1. The two axes share only ``s``, so for each
    width and scale the best position is found per axis. The identity is among the
    warps, so the result is never above :func:`best_whole_ratio`'s. None as there.

    Examples
    --------
    >>> from types import SimpleNamespace as O
    >>> big = O(centroid=(150.0, 75.0), bbox=(0.0, 0.0, 300.0, 150.0))
    >>> round(best_warped_ratio(big, (300, 150), 0.5, 150), 6)   # it fills the frame: nothing moves it
    1.0
    >>> mid = O(centroid=(150.0, 75.0), bbox=(100.0, 50.0, 200.0, 100.0))   # a third of the frame, centred
    >>> round(best_whole_ratio(mid, (300, 150), 0.5, 300), 6), round(best_warped_ratio(mid, (300, 150), 0.5, 300), 4)
    (1.0, 0.55)
    """
    c, d_in = np.asarray(obj.centroid, np.float64), power_distance(obj.centroid, input_size_wh)
    if d_in < MIN_DISTANCE:
        return None
    x0, y0, x1, y1 = (float(v) for v in obj.bbox)
    S = np.unique(np.r_[np.linspace(*object_scale, scales), 1.0])[:, None]
    thirds = np.array([1.0, 2.0]) / 3
    best = math.inf
    for w, h, lo, hi in _windows_holding(obj.bbox, input_size_wh, aspect_hw, min_width, steps):
        gaps = []  # per axis, per scale: the least distance to a third over the positions
        for k, (a0, a1, ca, size) in enumerate(((x0, x1, c[0], w), (y0, y1, c[1], h))):
            at = np.r_[np.linspace(lo[k], max(lo[k], hi[k]), positions), np.clip(ca - thirds * size, lo[k], hi[k])]
            r_lo, r_hi, ok = _axis_reach((a0 - at) / size, (a1 - at) / size, (ca - at) / size, S, bg_scale)
            gap = np.minimum(*(np.maximum(0.0, np.maximum(r_lo - t, t - r_hi)) for t in thirds))
            gaps.append(np.where(ok, gap, np.inf).min(1))
        best = min(best, float(np.hypot(gaps[0], gaps[1]).min()))
    return None if not math.isfinite(best) else best / d_in


def triangle_anisotropy(source_vertices, target_vertices, triangles, scale_xy) -> np.ndarray:
    """s1/s2 of every triangle's map M_S -> M_U less the global scale (inf when flattened,
    NaN when the source triangle is degenerate), as ``engine.distortion`` measures it."""
    from engine.distortion import singular_values, triangle_jacobians

    J = triangle_jacobians(source_vertices, target_vertices, triangles, scale_xy)
    out = np.full(len(J), np.nan)
    good = np.isfinite(J).all((1, 2))
    s1, s2 = singular_values(J[good])
    with np.errstate(divide="ignore", invalid="ignore"):
        out[good] = np.where(s2 > 0, s1 / np.where(s2 > 0, s2, 1.0), np.inf)
    return out


def grey(frame: np.ndarray) -> np.ndarray:
    """A picture in grey, float32."""
    g = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) if frame.ndim == 3 else frame
    return g.astype(np.float32)


def change_ratio(prev_in: np.ndarray, cur_in: np.ndarray, prev_out: np.ndarray, cur_out: np.ndarray):
    """How much the output changes between two frames, over how much the input does.

    Mean absolute difference of the grey outputs over that of the grey inputs. When the
    output size changed, the previous output is first resized (INTER_AREA) to the
    current one. Returns ``(ratio, resized)``; ratio is None when the input did not change.

    Examples
    --------
    >>> a = np.zeros((4, 4), np.uint8); b = a + 10
    >>> change_ratio(a, b, a, b + 10)
    (2.0, False)
    """
    mad_in = float(np.abs(grey(cur_in) - grey(prev_in)).mean())
    po, co = grey(prev_out), grey(cur_out)
    resized = po.shape != co.shape
    if resized:
        po = cv2.resize(po, (co.shape[1], co.shape[0]), interpolation=cv2.INTER_AREA)
    mad_out = float(np.abs(co - po).mean())
    if mad_in <= 1e-9:
        return None, resized
    return mad_out / mad_in, resized


def percentiles(values) -> dict:
    """p50, p95 and max of the finite values (None for an empty list)."""
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], np.float64)
    if not len(v):
        return {"n": 0, "p50": None, "p95": None, "max": None}
    return {"n": int(len(v)), "p50": float(np.percentile(v, 50)), "p95": float(np.percentile(v, 95)),
            "max": float(v.max())}


def object_anisotropy(warp) -> float | None:
    """The largest s1/s2 of the objects' triangles of a shown warp, nothing taken out
    (an object keeps its shape), or None when no object has a triangle."""
    obj = np.flatnonzero(np.asarray(getattr(warp, "object_of", None) if warp is not None else [], int) >= 0)
    return worst_anisotropy(warp, obj) if len(obj) else None


def worst_anisotropy(warp, triangles=slice(None)) -> float:
    """The largest s1/s2 of a warp's triangles (all, or those indexed), nothing taken out."""
    return float(np.nanmax(triangle_anisotropy(warp.source_vertices, warp.target_vertices,
                                               warp.triangles[triangles], (1.0, 1.0))))


def retarget_rows(rec, img: np.ndarray, elements) -> dict:
    """The photo retargeted to each of :data:`RETARGET_SCALES` of its width, with the
    elements found once: per scale, whether a warp is shown, and the largest s1/s2 of its
    objects' triangles and of all its triangles, with nothing taken out (a window chosen
    again at the output's aspect is a uniform scaling: 1; the crop alone squeezed to the
    output would be ``squeeze`` everywhere)."""
    out = {}
    for k in RETARGET_SCALES:
        res = rec.run(img, elements=elements, width_scale=k)
        warp = res.warp
        shown = warp is not None and warp.fallback is None
        row = {"warped": shown, "reason": res.reason, "squeeze": max(k, 1.0 / k), "object_anisotropy": 1.0,
               "max_anisotropy": 1.0, "cuts": cut_objects(res.elements, res.crop.window) if res.crop.ok else None}
        if shown:
            row.update(object_anisotropy=object_anisotropy(warp) or 1.0, max_anisotropy=worst_anisotropy(warp))
        out[str(k)] = row
    return out


def distortion_row(warp) -> dict:
    """The distortion figures of a warp (its public ``distortion`` fields)."""
    d = warp.distortion
    return {k: float(getattr(d, k)) if k != "foldovers" else int(getattr(d, k))
            for k in ("max_anisotropy", "stretched_share", "foldovers", "min_scale", "max_scale")}


def scale_elements(elements, k: float, size_wh):
    """The elements of a picture resized by ``k`` (its new size ``size_wh``)."""
    from engine.elements import Elements, FeatureLine, SalientObject

    W, H = size_wh

    def clip(p):
        return np.clip(np.asarray(p, np.float64) * k, 0, [W, H])

    objs = []
    for o in elements.objects:
        if o.shape == "polygon":
            objs.append(SalientObject.from_polygon(clip(o.polygon), o.saliency, extra=o.extra, check_simple=False))
        elif o.shape == "mask":
            m = o.mask.astype(np.uint8)
            h, w = max(1, round(m.shape[0] * k)), max(1, round(m.shape[1] * k))
            m = cv2.resize(m, (w, h), interpolation=cv2.INTER_NEAREST).astype(bool)
            ox, oy = (int(round(v * k)) for v in o.mask_origin)
            m = m[:max(0, H - oy), :max(0, W - ox)]
            objs.append(SalientObject.from_mask(m, o.saliency, origin_xy=(ox, oy), extra=o.extra))
        else:
            objs.append(SalientObject.from_bbox(tuple(clip(o.bbox[:2])) + tuple(clip(o.bbox[2:])), o.saliency,
                                                extra=o.extra))
    lines = [FeatureLine.from_points(clip(ln.p0), clip(ln.p1), ln.saliency, extra=ln.extra) for ln in elements.lines]
    return Elements(W, H, objects=tuple(objs), lines=tuple(lines), min_scale=elements.min_scale,
                    extra=dict(getattr(elements, "extra", {}) or {}))


def downscale(img: np.ndarray, side: int = PHOTO_SIDE) -> tuple[np.ndarray, float]:
    """The picture with its longer side ``side`` (never enlarged), and the factor."""
    H, W = img.shape[:2]
    k = side / max(W, H)
    if k >= 1:
        return img, 1.0
    size = (max(1, round(W * k)), max(1, round(H * k)))
    return cv2.resize(img, size, interpolation=cv2.INTER_AREA), k


# ----------------------------------------------------------------------------------
# The older figures of issue 4 on generated scenes (tests/test_warp.py uses measure)
# ----------------------------------------------------------------------------------
def measure(res, el_s, el_in=None, window=None) -> dict:
    """The acceptance measurements of issue 4 of one warp result."""
    W_U, H_U = res.size_wh
    Vs, Vu, T = res.source_vertices, res.target_vertices, res.triangles
    a_u = triangle_areas(Vu, T)
    fold = int(np.count_nonzero(a_u <= 0))
    W_S, H_S = res.source_size_wh
    # boundary: vertices of M_S on the frame must sit exactly on the output frame
    off = 0.0
    sides = frame_sides(Vs, (W_S, H_S))
    for bit, axis, val in side_targets((W_U, H_U)):
        mask = (sides & bit) > 0
        if mask.any():
            off = max(off, float(np.abs(Vu[mask, axis] - val).max()))
    # lines: their mesh vertices within 1 px of the fitted output line
    line_dev = 0.0
    for edges in getattr(res, "line_edges", None) or []:
        if len(edges) == 0:
            continue
        ids = np.unique(np.asarray(edges).ravel())
        P = Vu[ids]
        c = P.mean(0)
        _, _, vt = np.linalg.svd(P - c)
        n = vt[1]
        line_dev = max(line_dev, float(np.abs((P - c) @ n).max()))
    # object triangles: the affine map's x and y scales
    aniso = 0.0
    object_of = getattr(res, "object_of", None)
    obj = np.flatnonzero(np.asarray(object_of) >= 0) if object_of is not None else np.zeros(0, int)
    if len(obj):
        p0, p1, p2 = (Vs[T[obj, k]] for k in range(3))
        q0, q1, q2 = (Vu[T[obj, k]] for k in range(3))
        P = np.stack([p1 - p0, p2 - p0], -1)
        Q = np.stack([q1 - q0, q2 - q0], -1)
        J = Q @ np.linalg.inv(P)
        s_x = np.hypot(J[:, 0, 0], J[:, 1, 0])
        s_y = np.hypot(J[:, 0, 1], J[:, 1, 1])
        aniso = float(np.abs(s_x / s_y - 1).max())
    # travel toward the nearest power point, as fractions of the frame
    ratios, ratios_in = [], []
    for o in el_s.objects:
        cu = through_mesh(o.centroid, Vs, Vu, T)[0]
        d0 = power_distance(o.centroid, (W_S, H_S))
        d1 = power_distance(cu, (W_U, H_U))
        if d0 > MIN_DISTANCE:  # objects already on a power point tell nothing
            ratios.append(d1 / d0)
    if el_in is not None:
        for o_in, o in zip(el_in.objects, el_s.objects):
            cu = through_mesh(o.centroid, Vs, Vu, T)[0]
            d_in = power_distance(o_in.centroid, (el_in.width, el_in.height))
            d1 = power_distance(cu, (W_U, H_U))
            if d_in > MIN_DISTANCE:
                ratios_in.append(d1 / d_in)
    return dict(foldovers=fold, boundary_off=off, line_dev=line_dev, aniso=aniso, ratios=ratios, ratios_in=ratios_in,
                size_ok=(W_U, H_U) == tuple(res.size_wh), repairs=list(getattr(res, "repairs", ()) or ()))


def _scene_cases(n_scenes: int, seed: int):
    from engine.detect import ElementDetector
    from engine.synthetic import make_scene

    rng = np.random.RandomState(seed)
    det = ElementDetector()
    for _ in range(n_scenes):
        frame, _ = make_scene(rng)
        yield "scene", frame, det.detect(frame).elements
    from adapters.files import elements_files, read_elements

    for f in elements_files(SAMPLES):
        img = f.with_suffix(".png")
        if img.exists():
            yield f.stem, cv2.imread(str(img)), read_elements(f)


def evaluate_scenes(n_scenes: int, seed: int = 2376609660, scales=(0.8, 1.0, 1.2)) -> list[dict]:
    """:func:`measure` on generated scenes and the sample frames' elements, at width scales."""
    from engine.crop import CropSolver
    from engine.warp import WarpSolver, elements_in_window

    crop = CropSolver()
    warp = WarpSolver()
    rows = []
    for name, frame, el in _scene_cases(n_scenes, seed):
        res = crop.update(el)
        crop.reset()
        W, H = int(el.width), int(el.height)
        win = res.window
        x0, y0, x1, y1 = (int(round(v)) for v in win.xyxy)
        s_img = cv2.resize(frame[y0:y1, x0:x1], (W, H), interpolation=cv2.INTER_AREA)
        el_s = elements_in_window(el, win, (W, H))
        for k in scales:
            out = warp.update(el_s, (int(round(W * k)), H), gray=cv2.cvtColor(s_img, cv2.COLOR_BGR2GRAY))
            m = measure(out, el_s, el if len(el.objects) == len(el_s.objects) else None)
            m["name"], m["scale"] = name, k
            rows.append(m)
    return rows


# ----------------------------------------------------------------------------------
# A. Photos
# ----------------------------------------------------------------------------------
_DETECTOR = None  # one per process: its models load once


def _detector():
    global _DETECTOR
    if _DETECTOR is None:
        from engine.detect import ElementDetector

        _DETECTOR = ElementDetector()
    return _DETECTOR


def photo_cases() -> list[tuple[str, str, str | None]]:
    """(name, picture, elements file or None) of every photo run."""
    out = []
    for folder in (SAMPLES, PHOTOS):
        if not folder.is_dir():
            continue
        for f in sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES):
            out.append((f.stem, str(f), None))
            if f.with_suffix(".json").is_file():
                out.append((f.stem + "+elements", str(f), str(f.with_suffix(".json"))))
    return out


def _min_width(rec, elements, W: int, H: int, win) -> float:
    """The narrowest window the Recomposer's crop may choose (``CropConfig.min_scale``,
    else the elements', else ``default_min_scale``, of the widest window of its aspect)."""
    from engine.crop import effective_min_scale

    return effective_min_scale(elements, rec.crop.config) * min(W, H * win.w / win.h)


def run_photo(name: str, path: str, elements_path: str | None, out_dir: str | None, weights=None) -> dict:
    """One photo through the Recomposer: its row (and its picture in ``out_dir``);
    ``weights`` replaces eq. 5's ``(ω_ob, ω_li, ω_vb, ω_sz)`` of the crop."""
    from engine.pipeline import Recomposer

    row: dict = {"kind": "photo", "name": name, "path": path, "elements": "file" if elements_path else "detected"}
    src = cv2.imread(path, cv2.IMREAD_COLOR)
    if src is None:
        row.update(recomposed=False, error="cannot be read")
        return row
    img, k = downscale(src)
    H, W = img.shape[:2]
    row.update(input_wh=[W, H], original_wh=[src.shape[1], src.shape[0]])
    elements = None
    if elements_path:
        from adapters.files import read_elements

        elements = read_elements(elements_path)
        if k != 1.0:
            elements = scale_elements(elements, k, (W, H))
    from engine.config import CropConfig

    rec = Recomposer(detector=_detector(), crop_config=CropConfig(weights=tuple(weights)) if weights else None)
    t0 = time.perf_counter()
    try:
        res = rec.run(img, elements=elements)
    except Exception as e:  # a measurement tool: one photo's failure is a row, not the end
        row.update(recomposed=False, error=f"{type(e).__name__}: {e}", trace=traceback.format_exc(limit=3))
        return row
    row["wall_ms"] = (time.perf_counter() - t0) * 1e3
    row["timings_ms"] = {k_: float(v) for k_, v in (res.timings_ms or {}).items()}
    warp = res.warp
    fallback = getattr(warp, "fallback", None) if warp is not None else None
    row["recomposed"] = res.image is not None and res.image.size > 0
    row["warped"] = warp is not None and fallback is None
    row["fallback"] = fallback
    row["warp_failed"] = getattr(res, "warp_failed", None)
    row["reason"] = res.reason
    win = res.crop.window
    row["window"] = [win.x, win.y, win.w, win.h]
    out_img = res.image
    size_u = (out_img.shape[1], out_img.shape[0])
    size_s = tuple(res.source_size_wh)
    row["output_wh"] = list(size_u)
    row["objects"] = len(res.elements.objects)
    row["distortion"] = distortion_row(warp) if warp is not None else None
    obj = most_salient(res.elements)
    comp = composition(obj, win, (W, H), size_s, size_u, warp) if obj is not None else None
    if comp is not None:
        args = (obj, (W, H), win.h / win.w, _min_width(rec, res.elements, W, H, win))
        comp["ratio_best"] = best_whole_ratio(*args)
        comp["ratio_warped"] = best_warped_ratio(*args)
    row["composition"] = comp
    row["retarget"] = retarget_rows(rec, img, res.elements)
    if out_dir:
        aniso = None
        if warp is not None:
            aniso = triangle_anisotropy(warp.source_vertices, warp.target_vertices, warp.triangles,
                                        (size_u[0] / size_s[0], size_u[1] / size_s[1]))
        pic = draw_photo(img, win, out_img, warp, aniso, comp, row)
        p = Path(out_dir) / f"{name}.png"
        cv2.imwrite(str(p), pic)
        row["picture"] = str(p)
    return row


def _aniso_colour(a: float) -> tuple[int, int, int]:
    """BGR: green at 1, yellow at 1.2, red above."""
    if not np.isfinite(a) or a > RED_ANISOTROPY:
        return (0, 0, 255)
    t = float(np.clip((a - 1.0) / (RED_ANISOTROPY - 1.0), 0, 1))
    return (0, 255, int(round(255 * t)))


def _mark(img, p, colour, r=6) -> None:
    if p is None:
        return
    c = (int(round(p[0])), int(round(p[1])))
    cv2.circle(img, c, r, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.circle(img, c, r, colour, 2, cv2.LINE_AA)


def _power_marks(img, size_wh) -> None:
    for q in power_points(size_wh):
        c = (int(round(q[0])), int(round(q[1])))
        cv2.drawMarker(img, c, (255, 255, 255), cv2.MARKER_CROSS, 12, 1, cv2.LINE_AA)


def draw_photo(img, window, out_img, warp, aniso, comp, row) -> np.ndarray:
    """The input with its crop box | the output with the mesh coloured by s1/s2."""
    left = img.copy()
    x0, y0, x1, y1 = (int(round(v)) for v in window.xyxy)
    cv2.rectangle(left, (x0, y0), (x1 - 1, y1 - 1), (0, 255, 0), 2)
    _power_marks(left, (img.shape[1], img.shape[0]))
    if comp is not None:
        _mark(left, comp["centroid_in"], (255, 255, 0))
    right = out_img.copy()
    if warp is not None and aniso is not None:
        Vu = np.asarray(warp.target_vertices, np.float64)
        T = np.asarray(warp.triangles, np.int64)
        red = np.zeros_like(right)
        polys = [np.round(Vu[t] * 4).astype(np.int32) for t in T]  # 2 bits of sub-pixel precision
        hot = [p for p, a in zip(polys, aniso) if not np.isfinite(a) or a > RED_ANISOTROPY]
        if hot:
            cv2.fillPoly(red, hot, (0, 0, 255), cv2.LINE_AA, shift=2)
            m = red.any(2)
            right[m] = (0.55 * right[m] + 0.45 * red[m]).astype(np.uint8)
        for p, a in zip(polys, aniso):
            cv2.polylines(right, [p], True, _aniso_colour(a), 1, cv2.LINE_AA, shift=2)
    _power_marks(right, (right.shape[1], right.shape[0]))
    if comp is not None:
        _mark(right, comp["centroid_out"], (255, 255, 0))
    H = max(left.shape[0], right.shape[0])
    gap = 8
    canvas = np.full((H + 28, left.shape[1] + gap + right.shape[1], 3), 32, np.uint8)
    canvas[28:28 + left.shape[0], :left.shape[1]] = left
    canvas[28:28 + right.shape[0], left.shape[1] + gap:] = right
    d = row.get("distortion") or {}
    c = comp or {}
    text = f"{row['name']}  " + (f"s1/s2 max {d['max_anisotropy']:.2f}  stretched {d['stretched_share']:.1%}  "
                                 f"folds {d['foldovers']}" if d else "no warp: " + str(row.get("warp_failed")))
    if c.get("ratio") is not None:
        text += f"  ratio crop {c['ratio_crop']:.2f} warp {c['ratio']:.2f}"
    if row.get("fallback"):
        text += "  fallback"
    cv2.putText(canvas, text, (6, 19), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return canvas


# ----------------------------------------------------------------------------------
# B. Clips
# ----------------------------------------------------------------------------------
def clip_photos(n: int) -> list[Path]:
    """``n`` photos for the clips: :data:`CLIP_PHOTOS` first, then the others by name."""
    have = sorted(p for p in PHOTOS.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES) if PHOTOS.is_dir() else []
    by_name = {p.name: p for p in have}
    order = [by_name[n_] for n_ in CLIP_PHOTOS if n_ in by_name] + [p for p in have if p.name not in CLIP_PHOTOS]
    if n > len(order):
        raise ValueError(f"--clips must be at most {len(order)} (the photos in {PHOTOS}), got {n}")
    return order[:n]


def clip_pan(photo_wh, k: int, seed: int, frame_wh=CLIP_WH) -> tuple[tuple, tuple]:
    """Start and end windows ``(x, y, w)`` of clip ``k``'s pan over a photo: across most of
    its width, left or right, drifting a little up or down and zooming up to 20% in or out,
    inside the photo with 2% to spare."""
    rng = np.random.RandomState((seed + 7919 * k) % 2**32)
    PW, PH = photo_wh
    aspect = frame_wh[1] / frame_wh[0]
    w_max = 0.96 * min(PW, PH / aspect)
    w0 = rng.uniform(0.6, 0.8) * w_max
    w1 = float(np.clip(w0 * rng.uniform(0.8, 1.2), 0.5 * w_max, w_max))
    m = 0.02 * min(PW, PH)

    def place(w, fx, fy):
        return (m + fx * max(0.0, PW - w - 2 * m), m + fy * max(0.0, PH - aspect * w - 2 * m), w)

    fx0, fx1 = (0.05, 0.95) if rng.rand() < 0.5 else (0.95, 0.05)
    fy0 = rng.uniform(0.2, 0.8)
    fy1 = float(np.clip(fy0 + rng.uniform(-0.3, 0.3), 0, 1))
    return place(w0, fx0, fy0), place(w1, fx1, fy1)


def warp_state(stats: dict) -> tuple[str | None, str | None]:
    """The warp's state and fallback reason from one frame's stats.

    Parameters
    ----------
    stats : dict
        A :class:`engine.stream.FrameResult`'s ``stats``. Its ``warp`` is a string today
        ('computed', 'warm', 'reused', 'failed'; the fallback, if any, in
        ``warp_fallback``) and may become a dict with ``state`` and ``fallback``.

    Returns
    -------
    state, fallback : str or None
        None where the stats do not say.

    Examples
    --------
    >>> warp_state({"warp": "computed"})
    ('computed', None)
    >>> warp_state({"warp": {"state": "warm", "fallback": "too stretched"}})
    ('warm', 'too stretched')
    """
    w = stats.get("warp")
    if isinstance(w, dict):
        return str(w.get("state", w.get("status", "dict"))), w.get("fallback")
    return (str(w) if w is not None else None), stats.get("warp_fallback")


def cut_objects(elements, window, tol: float = 1.0) -> int:
    """How many of the frame's objects the shown window cuts: overlaps by more than
    ``tol`` px without holding whole."""
    xyxy = (window.x, window.y, window.x + window.w, window.y + window.h)
    return sum(box_cut(o.bbox, xyxy, tol) for o in elements.objects)


def run_clip(k: int, photo: str, n_frames: int, seed: int, jitter: float = 1.5, width_scale: float | None = None) -> dict:
    """One hand-held pan through the stream engine in 'recompose' mode (at ``width_scale``
    of the width: kind ``retarget``): its row."""
    from engine.synthetic import camera_clip

    src = cv2.imread(photo, cv2.IMREAD_COLOR)
    start, end = clip_pan((src.shape[1], src.shape[0]), k, seed)
    frames, _ = camera_clip(src, start, end, n=n_frames, frame_wh=CLIP_WH, jitter=jitter,
                            seed=(seed + k) % 2**32)
    row: dict = {"kind": "clip" if width_scale is None else "retarget", "name": Path(photo).stem, "photo": photo,
                 "start": list(start), "end": list(end), "frames_in": len(frames), "jitter": jitter,
                 "width_scale": width_scale}
    return _stream_row(row, frames, width_scale)


def run_video(path: str) -> dict:
    """A real video (``../shared/photos/tree.avi``: a hand-held camera at a tree, 320x240,
    with repeated frames) through the stream engine in 'recompose' mode, as ``recompose
    video`` reads it: its row (kind ``video``)."""
    from adapters.video import read_frames

    with read_frames(path) as reader:
        frames = [f for _, f in reader]
        held = reader.held
    row: dict = {"kind": "video", "name": Path(path).stem, "path": path, "frames_in": len(frames), "held": held}
    return _stream_row(row, frames)


def _stream_row(row: dict, frames, width_scale: float | None = None) -> dict:
    """``frames`` through a new stream engine in 'recompose' mode (its output at
    ``width_scale`` of the width): ``row`` with the per-frame records and their figures.
    A frame records whether its window has the output's aspect (else the picture is a
    squeeze) and, when a warp is shown, its objects' largest s1/s2."""
    from engine.stream import StreamConfig, StreamEngine

    engine = StreamEngine(StreamConfig(mode="recompose", width_scale=width_scale))  # its own detector
    per, prev = [], None
    for i, f in enumerate(frames):
        rec: dict = {"i": i}
        t0 = time.perf_counter()
        try:
            res = engine.update(f)
        except Exception as e:  # counted as a frame not written
            rec.update(written=False, error=f"{type(e).__name__}: {e}")
            per.append(rec)
            prev = None
            continue
        rec["ms"] = (time.perf_counter() - t0) * 1e3
        stats = getattr(res, "stats", None) or {}
        state, fallback = warp_state(stats)
        out = res.image
        rec.update(written=out is not None, warp=state, fallback=fallback, warp_failed=stats.get("warp_failed"),
                   reset=res.reset, cuts=cut_objects(res.elements, res.crop),
                   cut_case=stats.get("cut"))  # StreamEngine._whole's case on a frame it had to mend
        if out is not None:
            rec["size"] = [int(out.shape[1]), int(out.shape[0])]
            # the engine's own test: the window's I_S and the picture differ in aspect
            rec["squeezed"] = aspect_changes(source_size(f.shape[1::-1], res.crop), out.shape[1::-1])
            shown = res.warp if res.warp is not None and not fallback else None
            rec["blend"] = stats.get("warp_blend")  # the α of a blend shown, or None
            a = object_anisotropy(shown) if shown is not None else None
            # a blend (a new warp coming in over 0.4 s) is neither warp: measured apart
            rec["object_anisotropy" if rec["blend"] is None else "blend_object_anisotropy"] = a
            # the same frame's crop alone (the same window): what the crop's own motion does
            alone = crop_alone(f, res.crop, (out.shape[1], out.shape[0]))
            if prev is not None:
                rec["change"], rec["resized"] = change_ratio(prev[0], f, prev[1], out)
                rec["change_crop"], _ = change_ratio(prev[0], f, prev[2], alone)
            prev = (f, out, alone)
        else:
            prev = None
        per.append(rec)
    ratios = [r.get("change") for r in per]
    row.update(frames_written=sum(bool(r.get("written")) for r in per),
               frames_cutting=sum(bool(r.get("cuts")) for r in per),
               # of those, the frames with no whole window at all (StreamEngine._whole's 'kept')
               frames_cutting_no_whole=sum(bool(r.get("cuts")) and r.get("cut_case") == "kept" for r in per),
               frames_squeezed=sum(bool(r.get("squeezed")) for r in per),
               errors=sum("error" in r for r in per),
               warp_failed=sum(bool(r.get("warp_failed")) for r in per),
               fallbacks=sum(bool(r.get("fallback")) for r in per),
               resized_pairs=sum(bool(r.get("resized")) for r in per),
               warp_states={s: sum(r.get("warp") == s for r in per) for s in sorted({str(r.get("warp")) for r in per
                                                                                    if "warp" in r})},
               change=percentiles(ratios),
               change_crop=percentiles([r.get("change_crop") for r in per]),
               ms=percentiles([r.get("ms") for r in per]),
               frames=per)
    return row


# ----------------------------------------------------------------------------------
# Acceptance and the report
# ----------------------------------------------------------------------------------
def _at_most(v, limit: float) -> bool:
    return v is not None and v <= limit


def _median(values):
    v = [x for x in values if x is not None]
    return float(np.median(v)) if v else None


def acceptance(photos: list[dict], clips: list[dict]) -> list[tuple[str, str, bool | None]]:
    """(what, figure, met) of every acceptance item that has rows to judge; met is None
    for a line that gives context and judges nothing."""
    out = []
    if photos:
        n = len(photos)
        rec = [r for r in photos if r.get("recomposed")]
        out.append(("every photo recomposed", f"{len(rec)}/{n} ({sum(bool(r.get('warped')) for r in photos)} warped, "
                    f"the others the crop alone, with the reason)", len(rec) == n))
        dist = [r["distortion"] for r in photos if r.get("distortion")]
        worst = max((d["max_anisotropy"] for d in dist), default=math.nan)
        out.append((f"largest s1/s2 <= {LIMITS['max_anisotropy']} on every photo",
                    f"worst {worst:.3f} ({sum(d['max_anisotropy'] > LIMITS['max_anisotropy'] for d in dist)} over; "
                    f"{n - len(dist)} without a warp)",
                    bool(dist) and len(dist) == n and worst <= LIMITS["max_anisotropy"]))
        med = _median([d["stretched_share"] for d in dist])
        out.append((f"median stretched share <= {LIMITS['median_stretched_share']:.0%}",
                    "n/a" if med is None else f"{med:.2%}",
                    med is not None and med <= LIMITS["median_stretched_share"]))
        folds = sum(d["foldovers"] for d in dist)
        out.append(("no fold-over", f"{folds} in {sum(d['foldovers'] > 0 for d in dist)} photos", folds == 0))
        ratios = [(r.get("composition") or {}).get("ratio") for r in photos]
        med = _median(ratios)
        crop = _median([(r.get("composition") or {}).get("ratio_crop") for r in photos])
        n_r = sum(x is not None for x in ratios)
        warped = [r for r in photos if r.get("warped")]
        w_med = _median([(r.get("composition") or {}).get("ratio") for r in warped])
        w_crop = _median([(r.get("composition") or {}).get("ratio_crop") for r in warped])
        extra = "" if w_med is None else f"; where warped ({len(warped)}): {w_med:.3f}, their crop alone {w_crop:.3f}"
        out.append((f"median distance ratio out/in <= {LIMITS['median_ratio']}",
                    "n/a" if med is None else f"{med:.3f} over {n_r} photos (crop alone {crop:.3f}){extra}",
                    med is not None and med <= LIMITS["median_ratio"]))
        best = _median([(r.get("composition") or {}).get("ratio_best") for r in photos])
        room = [r for r in photos if _at_most((r.get("composition") or {}).get("ratio_best"), LIMITS["median_ratio"])]
        r_med = _median([r["composition"].get("ratio") for r in room])
        ret = [v for r in photos for v in (r.get("retarget") or {}).values()]
        if ret:
            worst_o = max(v["object_anisotropy"] for v in ret)
            worst_a = max(v["max_anisotropy"] for v in ret)
            out.append((f"retargeted to {' and '.join(f'{k:g}' for k in RETARGET_SCALES)} of the width: objects "
                        f"keep their shape, s1/s2 <= {LIMITS['object_anisotropy']}",
                        f"worst {worst_o:.3f} ({sum(v['warped'] for v in ret)} of {len(ret)} warped, the rest "
                        f"cropped again at the output's aspect); the background takes the change of aspect "
                        f"(Fig. 7), worst s1/s2 {worst_a:.3f}; windows cutting an object: "
                        f"{sum(bool(v.get('cuts')) for v in ret)} of {len(ret)}", worst_o <= LIMITS["object_anisotropy"]))
        out.append(("  (context) the best any crop window holding the object whole reaches",
                    "n/a" if best is None else
                    f"median {best:.3f}; on the {len(room)} photos where it reaches <= {LIMITS['median_ratio']}, "
                    f"out/in median {_fmt(r_med)}", None))
        v = [(r.get("composition") or {}).get("ratio_warped") for r in photos]
        med_w = _median(v)
        out.append(("  (context) ... and then the best warp of a generous axis-aligned model within issue 10's bounds",
                    "n/a" if med_w is None else f"median {med_w:.3f}; <= {LIMITS['median_ratio']} on "
                    f"{sum(_at_most(x, LIMITS['median_ratio']) for x in v)} of {sum(x is not None for x in v)} photos",
                    None))
    if clips:
        n_in = sum(c.get("frames_in", 0) for c in clips)
        n_out = sum(c.get("frames_written", 0) for c in clips)
        out.append(("every frame written", f"{n_out}/{n_in}", n_out == n_in and n_in > 0))
        n_cut = sum(c.get("frames_cutting", 0) for c in clips)
        out.append(("frames whose shown window cuts an object (issue 11)", f"{n_cut}/{n_in}{_no_whole(clips)}",
                    n_cut == 0))
        allp = percentiles([f.get("change") for c in clips for f in c.get("frames", [])])
        out.append((f"change ratio p95 <= {LIMITS['change_p95']}", _fmt(allp["p95"]),
                    allp["p95"] is not None and allp["p95"] <= LIMITS["change_p95"]))
        out.append((f"change ratio max <= {LIMITS['change_max']}", _fmt(allp["max"]),
                    allp["max"] is not None and allp["max"] <= LIMITS["change_max"]))
    return out


def retarget_lines(rows: list[dict]) -> list[tuple[str, str, bool | None]]:
    """The clips retargeted: no frame is the crop squeezed, and a warp shown keeps its
    objects' shapes (judged, as the photos' retargeting is)."""
    if not rows:
        return []
    n = sum(r.get("frames_in", 0) for r in rows)
    written = sum(r.get("frames_written", 0) for r in rows)
    squeezed = sum(r.get("frames_squeezed", 0) for r in rows)
    frames = [f for r in rows for f in r.get("frames", [])]
    warped = [f["object_anisotropy"] for f in frames if f.get("object_anisotropy") is not None]
    blends = [f["blend_object_anisotropy"] for f in frames if f.get("blend_object_anisotropy") is not None]
    worst = max(warped, default=1.0)
    c = percentiles([f.get("change") for f in frames])
    return [(f"clips at {CLIP_RETARGET:g} of the width: no frame squeezed, objects keep their shape "
             f"(s1/s2 <= {LIMITS['object_anisotropy']})",
             f"{written}/{n} written, {squeezed} squeezed; {len(warped)} frames warped, their objects' worst s1/s2 "
             f"{worst:.3f} ({len(blends)} frames blending a new warp in: worst {max(blends, default=1.0):.3f}); "
             f"change ratio p95 {_fmt(c['p95'])}, max {_fmt(c['max'])}; "
             f"{sum(r.get('frames_cutting', 0) for r in rows)} frames whose window cuts an object{_no_whole(rows)}",
             written == n and squeezed == 0 and worst <= LIMITS["object_anisotropy"])]


def _no_whole(rows: list[dict]) -> str:
    """How many of the rows' cut frames had no whole window at all (the frame's own
    optimum cuts or fails too: objects wider than a window of the output's aspect, or
    side by side so that every window holding one cuts another)."""
    n = sum(r.get("frames_cutting", 0) for r in rows)
    k = sum(r.get("frames_cutting_no_whole", 0) for r in rows)
    return f" ({k} of them with no whole window at all)" if n else ""


def video_lines(videos: list[dict]) -> list[tuple[str, str, bool | None]]:
    """Context lines (judging nothing: issue 10's clips are the pans) for the real clip:
    every frame written, its steadiness and its cut frames."""
    out = []
    for v in videos:
        c = v.get("change") or {}
        out.append((f"  (context) {v['name']}, a real clip",
                    f"{v.get('frames_written', 0)}/{v.get('frames_in', 0)} frames written ({v.get('held', 0)} repeats "
                    f"of the frame before); change ratio p95 {_fmt(c.get('p95'))}, max {_fmt(c.get('max'))}; "
                    f"{v.get('frames_cutting', 0)} frames whose window cuts an object", None))
    return out


def _fmt(v, spec=".3f") -> str:
    if v is None:
        return "-"
    if isinstance(v, float) and not np.isfinite(v):
        return "inf"
    return format(v, spec)


def print_photos(rows: list[dict]) -> None:
    print(f"\nA. Photos ({len(rows)} runs; longer side {PHOTO_SIDE} px, never enlarged)")
    hdr = (f"  {'photo':<28} {'size':>9} {'out':>4} {'s1/s2':>6} {'strch':>6} {'fold':>4} {'s_min':>5} {'s_max':>5} "
           f"{'d_in':>5} {'best':>5} {'bwarp':>5} {'crop':>5} {'warp':>5} {'ms':>5}  note")
    print(hdr)
    for r in rows:
        d = r.get("distortion") or {}
        c = r.get("composition") or {}
        size = "x".join(str(v) for v in r.get("input_wh", [])) or "-"
        note = r.get("error") or r.get("warp_failed") or (f"fallback: {r['fallback']}" if r.get("fallback") else "")
        if c and not c.get("in_crop", True):
            note = ("subject centre cut off; " + note).rstrip("; ")
        shown = "warp" if r.get("warped") else ("crop" if r.get("recomposed") else "NO")
        print(f"  {r['name'][:28]:<28} {size:>9} {shown:>4} "
              f"{_fmt(d.get('max_anisotropy'), '.2f'):>6} {_fmt(d.get('stretched_share'), '.1%'):>6} "
              f"{_fmt(d.get('foldovers'), 'd'):>4} {_fmt(d.get('min_scale'), '.2f'):>5} "
              f"{_fmt(d.get('max_scale'), '.2f'):>5} {_fmt(c.get('d_in'), '.3f'):>5} {_fmt(c.get('ratio_best'), '.2f'):>5} "
              f"{_fmt(c.get('ratio_warped'), '.2f'):>5} {_fmt(c.get('ratio_crop'), '.2f'):>5} {_fmt(c.get('ratio'), '.2f'):>5} "
              f"{_fmt(r.get('wall_ms'), '.0f'):>5}  {' '.join(str(note).split())[:70]}")
    ms = [r["wall_ms"] for r in rows if "wall_ms" in r]
    if ms:
        print(f"  Recomposer.run: median {np.median(ms):.0f} ms, worst {max(ms):.0f} ms per photo")


def print_clips(rows: list[dict], title: str | None = None) -> None:
    print("\n" + (title or f"B. Clips ({len(rows)} hand-held 640x480 pans; change = MAD(out_k - out_k-1) / "
                            "MAD(in_k - in_k-1), grey; a changed output size resizes the previous output first)"))
    print("  (crop p95/max: the same frames' crop alone, through the same windows: the part that is the crop's)")
    print(f"  {'clip':<16} {'in':>4} {'out':>4} {'fail':>4} {'fb':>3} {'rsz':>4} {'p50':>6} {'p95':>6} {'max':>6} "
          f"{'crop p95':>8} {'max':>6} {'ms p50':>6}  warp states")
    for r in rows:
        c, cc, ms = r.get("change", {}), r.get("change_crop", {}), r.get("ms", {})
        states = " ".join(f"{k}:{v}" for k, v in r.get("warp_states", {}).items())
        print(f"  {r['name'][:16]:<16} {r['frames_in']:>4} {r['frames_written']:>4} {r['warp_failed']:>4} "
              f"{r['fallbacks']:>3} {r['resized_pairs']:>4} {_fmt(c.get('p50')):>6} {_fmt(c.get('p95')):>6} "
              f"{_fmt(c.get('max')):>6} {_fmt(cc.get('p95')):>8} {_fmt(cc.get('max')):>6} "
              f"{_fmt(ms.get('p50'), '.0f'):>6}  {states}")
    allc = percentiles([f.get("change_crop") for r in rows for f in r.get("frames", [])])
    print(f"  {'crop alone, all':<16} {'':>4} {'':>4} {'':>4} {'':>3} {'':>4} {_fmt(allc['p50']):>6} "
          f"{_fmt(allc['p95']):>6} {_fmt(allc['max']):>6}")
    allp = percentiles([f.get("change") for r in rows for f in r.get("frames", [])])
    print(f"  {'all pairs':<16} {'':>4} {'':>4} {'':>4} {'':>3} {'':>4} {_fmt(allp['p50']):>6} {_fmt(allp['p95']):>6} "
          f"{_fmt(allp['max']):>6}   ({allp['n']} pairs)")


def print_scenes(result: dict) -> None:
    if "error" in result:
        print(f"\nGenerated scenes: skipped ({result['error']})")
        return
    rows = result["rows"]
    if not rows:
        return
    ratios = [x for r in rows for x in r["ratios"]]
    rin = [x for r in rows for x in r["ratios_in"]]
    print(f"\nGenerated scenes (issue 4's figures): {len(rows)} warps ({result['n']} scenes + the sample frames' "
          f"elements, width scales 0.8, 1, 1.2)")
    print(f"  fold-overs {sum(r['foldovers'] for r in rows)}; worst boundary vertex off the frame "
          f"{max(r['boundary_off'] for r in rows):.2e} px; worst line vertex off its line "
          f"{max(r['line_dev'] for r in rows):.3f} px; worst object |sx/sy - 1| {max(r['aniso'] for r in rows):.2%}")
    if ratios and rin:
        print(f"  distance ratio to the power point: output/I_S median {np.median(ratios):.1%}, "
              f"output/input median {np.median(rin):.1%} ({len(rin)} objects); "
              f"{sum(bool(r['repairs']) for r in rows)} results repaired")


def _json_safe(x):
    if isinstance(x, dict):
        return {str(k): _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if np.isfinite(x) else None  # JSON has no infinity: null
    if isinstance(x, np.ndarray):
        return _json_safe(x.tolist())
    if isinstance(x, (str, int, bool)) or x is None:
        return x
    return str(x)


# ----------------------------------------------------------------------------------
# Running
# ----------------------------------------------------------------------------------
def _init_worker() -> None:
    cv2.setNumThreads(1)  # the processes share the cores


def _job(task: tuple):
    kind = task[0]
    try:
        if kind == "photo":
            return run_photo(*task[1:])
        if kind == "clip":
            return run_clip(*task[1:])
        if kind == "retarget":
            return run_clip(*task[1:], width_scale=CLIP_RETARGET)
        if kind == "video":
            return run_video(*task[1:])
        n, seed = task[1:]
        try:
            return {"kind": "scenes", "n": n, "rows": evaluate_scenes(n, seed)}
        except Exception as e:  # older figures on fields the rewrite may drop
            return {"kind": "scenes", "n": n, "error": f"{type(e).__name__}: {e}"}
    except Exception as e:
        name = task[1] if kind == "photo" else Path(str(task[1] if kind == "video" else task[2])).stem
        return {"kind": kind, "name": name, "error": f"{type(e).__name__}: {e}", "trace": traceback.format_exc(),
                "recomposed": False, "frames_in": 0, "frames_written": 0}


class _Progress:
    """tqdm on stderr if installed, else one line per finished job."""

    def __init__(self, total: int) -> None:
        self.total, self.done, self.t0 = total, 0, time.perf_counter()
        try:
            from tqdm import tqdm

            self.bar = tqdm(total=total, file=sys.stderr, unit="job")
        except ImportError:
            self.bar = None

    def update(self, r: dict) -> None:
        self.done += 1
        what = f"{r.get('kind')} {r.get('name', '')}".strip()
        if self.bar is not None:
            self.bar.set_postfix_str(what)
            self.bar.update(1)
            return
        el = time.perf_counter() - self.t0
        print(f"[{self.done}/{self.total}] {what} ({el:.0f} s, eta {el / self.done * (self.total - self.done):.0f} s)",
              file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def run_all(tasks: list[tuple], jobs: int) -> list[dict]:
    prog = _Progress(len(tasks))
    out = []
    if jobs > 1:
        import multiprocessing as mp

        with mp.get_context("fork").Pool(jobs, initializer=_init_worker) as pool:
            for r in pool.imap_unordered(_job, tasks):
                out.append(r)
                prog.update(r)
    else:
        for t in tasks:
            out.append(_job(t))
            prog.update(out[-1])
    prog.close()
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--photos", action=argparse.BooleanOptionalAction, default=True,
                    help="measure the photos (default: yes)")
    ap.add_argument("--clips", type=int, default=6, metavar="N", help="hand-held clips (default 6; 0: none)")
    ap.add_argument("--frames", type=int, default=60, metavar="F", help="frames per clip (default 60)")
    ap.add_argument("--seed", type=int, default=2376609660, metavar="S", help="pans, hand-shake and scenes")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1), metavar="J",
                    help="processes (default 2)")
    ap.add_argument("--scenes", type=int, default=10, metavar="N",
                    help="generated scenes for issue 4's figures (default 10; 0: none)")
    ap.add_argument("--out", default=str(REPO / "out" / "eval_warp"), metavar="DIR",
                    help="pictures and eval_warp.json (default out/eval_warp)")
    ap.add_argument("--video", action=argparse.BooleanOptionalAction, default=True,
                    help=f"also the real clip {VIDEO.name} when it is there (default: yes)")
    ap.add_argument("--retarget-clips", action=argparse.BooleanOptionalAction, default=True,
                    help=f"the clips once more at {CLIP_RETARGET:g} of the width (default: yes)")
    ap.add_argument("--crop-weights", default=None, metavar="OB,LI,VB,SZ",
                    help="the photos' crop weights of eq. 5 instead of the paper's 0.1,0.1,0.03,0.01 (an experiment)")
    a = ap.parse_args(argv)
    weights = None
    if a.crop_weights:
        try:
            weights = tuple(float(v) for v in a.crop_weights.split(","))
            from engine.config import CropConfig

            CropConfig(weights=weights)
        except ValueError as e:
            ap.error(f"--crop-weights: {e}")
    if a.clips < 0 or a.frames < 2 or a.scenes < 0 or a.jobs < 1:
        ap.error("--clips and --scenes must be >= 0, --frames >= 2 and --jobs >= 1")
    out_dir = Path(a.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    try:
        clip_list = clip_photos(a.clips)
    except ValueError as e:
        ap.error(str(e))
    tasks: list[tuple] = [("clip", k, str(p), a.frames, a.seed) for k, p in enumerate(clip_list)]
    if a.video and VIDEO.is_file():
        tasks.insert(0, ("video", str(VIDEO)))  # the longest job first
    if a.retarget_clips:
        tasks += [("retarget", k, str(p), a.frames, a.seed) for k, p in enumerate(clip_list)]
    if a.scenes:
        tasks.append(("scenes", a.scenes, a.seed))
    if a.photos:
        tasks += [("photo", name, path, el, str(out_dir), weights) for name, path, el in photo_cases()]
    t0 = time.perf_counter()
    results = run_all(tasks, a.jobs)
    secs = time.perf_counter() - t0
    order = {t[1] if t[0] == "photo" else (t[0], t[1]): i for i, t in enumerate(tasks)}
    photos = sorted((r for r in results if r["kind"] == "photo"), key=lambda r: order.get(r["name"], 0))
    stems = [p.stem for p in clip_list]
    clips = sorted((r for r in results if r["kind"] == "clip"),
                   key=lambda r: stems.index(r["name"]) if r.get("name") in stems else len(stems))
    scenes = next((r for r in results if r["kind"] == "scenes"), None)
    videos = [r for r in results if r["kind"] == "video"]
    retargets = sorted((r for r in results if r["kind"] == "retarget"),
                       key=lambda r: stems.index(r["name"]) if r.get("name") in stems else len(stems))
    if photos:
        print_photos(photos)
    if clips:
        print_clips(clips)
    if retargets:
        print_clips(retargets, title=f"D. The clips at {CLIP_RETARGET:g} of the width (the window at the output's aspect)")
    if videos:
        print_clips(videos, title=f"C. A real clip ({VIDEO.name}: 320x240, 15 fps, a hand-held camera at a tree; "
                                  "its repeated frames, which the input does not change on, give no ratio)")
    if scenes is not None:
        print_scenes(scenes)
    verdict = acceptance(photos, clips) + retarget_lines(retargets) + video_lines(videos)
    print("\nAcceptance")
    for what, figure, ok in verdict:
        print(f"  {'·' if ok is None else '✔' if ok else '✘'} {what}: {figure}")
    report = {"settings": {"photos": a.photos, "crop_weights": weights, "clips": a.clips, "frames": a.frames, "seed": a.seed, "jobs": a.jobs,
                           "scenes": a.scenes, "photo_side": PHOTO_SIDE, "limits": LIMITS},
              "seconds": secs, "acceptance": [{"what": w, "figure": f, "ok": ok} for w, f, ok in verdict],
              "photos": photos, "clips": clips, "retargets": retargets, "videos": videos, "scenes": scenes}
    path = out_dir / "eval_warp.json"
    path.write_text(json.dumps(_json_safe(report), indent=1) + "\n", encoding="utf-8")
    print(f"\n{len(tasks)} jobs in {secs:.0f} s on {a.jobs} process(es); rows -> {path}"
          + (f", pictures -> {out_dir}/" if photos else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
