"""The optimal aesthetic crop (paper §5): a piecewise quadratic program, solved exactly.

The window is ``(x, y, w)`` with height ``h = R·w`` (``R`` the target aspect, by default
the frame's ``H/W``). Inside each partition region Ω_ijk (eq. 6) the power point of
every object, the power line of every line and the size peak of every object are fixed,
so E_cr (eq. 5) is one convex quadratic and the constraints (eqs. 6, 7 and
``w ≥ min_scale·w_max``) are linear. The global minimum is the least of the region
minima.

How the regions are solved
--------------------------
Every region's quadratic is assembled at once (it is a sum of per-axis parts), its
emptiness is decided exactly, and its unconstrained minimum gives a lower bound. Regions
are visited in order of that bound (the last winner first, in a stream) and the visit
stops when no bound can beat the best framings found, so the answer stays the global
optimum. A region whose unconstrained minimum is feasible is solved by it; the others go
to one reused OSQP object (pattern fixed; ``update(Px, q, l, u)``, then
``warm_start``). OSQP's iterate names the active constraints, and the KKT system on
that active set is then solved exactly and checked (primal feasibility and dual signs);
should the check fail, the active sets are enumerated. OSQP's own polishing is off: it
prints to stdout even when ``verbose=False`` (osqp/osqp#785), and its acceptance test
can pass an inaccurate point (osqp/osqp#790).

Symbols: OSQP minimises ``½ zᵀPz + qᵀz`` subject to ``l ≤ Az ≤ u`` with ``z = (x, y, w)``;
our energy is ``E(z) = zᵀGz + 2bᵀz + k``, so ``P = 2G`` and ``q = 2b``. All coordinates
are divided by ``s = max(W, H)`` inside the solver for conditioning, and energies are
reported in input pixels squared.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace

import numpy as np
import osqp
import scipy.sparse as sp
from scipy.optimize import nnls

from .config import MAX_ASPECT, CropConfig, check_aspect  # noqa: F401 - MAX_ASPECT: its old import path
from .elements import Elements, LineKind
from .geometry import size_peak
from .types import CropCandidate, CropResult, CropWindow
from .warp_inputs import head_and_shoulders

__all__ = ["CropConfig", "CropSolver", "axis_parts", "crop_energy", "crop_regions", "crop_scene", "effective_min_scale",
           "kept_sets", "optimal_crop", "parse_aspect"]

_BIG = 1e6  # "infinity" in normalised units (the frame is at most 1 × 1)
_FEAS_TOL = 1e-10  # normalised units: a point this close to a constraint is on it
_INF = 1e30  # OSQP's infinity, for the rows of a bound that does not exist
_POINT_NAMES = {(0, 0): "top-left", (1, 0): "top-right", (0, 1): "bottom-left", (1, 1): "bottom-right"}


def parse_aspect(text: str) -> tuple[float, float]:
    """Parse ``'A:B'`` (``'16:9'``, ``'4:5'``, ``'1:1'``) into a width, height pair.

    Examples
    --------
    >>> parse_aspect("4:5")
    (4.0, 5.0)
    """
    parts = str(text).split(":")
    try:
        a, b = (float(p) for p in parts)
    except ValueError:
        raise ValueError(f"aspect must look like 16:9, got {text!r}") from None
    if len(parts) != 2 or not (math.isfinite(a) and math.isfinite(b) and a > 0 and b > 0):
        raise ValueError(f"aspect must be two positive numbers like 16:9, got {text!r}")
    check_aspect((a, b), f"aspect {text}")
    return (a, b)


def kept_box(o, W: float, H: float) -> tuple[float, float, float, float]:
    """The box a window must hold of object ``o``: its own, and for a face (``extra``
    ``face`` with a ``face_box``) its estimated head and shoulders too, within the frame.
    A crop never cuts a person at the neck (issue 11)."""
    fb = o.extra.get("face_box") if o.extra.get("face") else None
    if fb is None:
        return tuple(o.bbox)
    hs = head_and_shoulders(fb, (W, H))
    x0, y0, x1, y1 = o.bbox
    return (min(x0, float(hs[:, 0].min())), min(y0, float(hs[:, 1].min())), max(x1, float(hs[:, 0].max())),
            max(y1, float(hs[:, 1].max())))


# ----------------------------------------------------------------------------------
# The scene: elements in normalised units, with the weights of eqs. 1–4 folded in.
# ----------------------------------------------------------------------------------
@dataclass
class _Scene:
    scale: float  # s = max(W, H): pixels per normalised unit
    width: float  # W / s
    height: float  # H / s
    aspect: float  # R: window height over width
    w_max: float
    w_min: float
    bbox: np.ndarray  # (4,) union box of the objects, or ±BIG when none
    # objects
    obj_c: np.ndarray  # (n, 2) centroids
    obj_area: np.ndarray  # (n,)
    obj_ob: np.ndarray  # (n,) ω_ob σ̄/Σσ̄: weight of each squared power-point distance
    obj_sz: np.ndarray  # (n,) ω_sz σ̄/Σσ̄
    w12: np.ndarray  # (n,) size planes (erratum of DESIGN.md)
    w23: np.ndarray
    mass: np.ndarray | None  # area-weighted mass centre (eq. 3), None without objects
    # lines: (value(s), weight) per kind
    horiz: tuple[np.ndarray, np.ndarray]  # midpoint y
    vert: tuple[np.ndarray, np.ndarray]  # midpoint x
    diag_pos: tuple[np.ndarray, np.ndarray]  # midpoints (m, 2), dy/dx > 0
    diag_neg: tuple[np.ndarray, np.ndarray]
    # elements that split the x and y axes (objects first, then lines)
    x_vals: np.ndarray
    x_wts: np.ndarray
    y_vals: np.ndarray
    y_wts: np.ndarray
    weights: tuple[float, float, float, float]
    peaks: np.ndarray
    # which objects the window holds, and what leaving the others out costs (E_ex)
    kept: tuple[int, ...]  # indices into the elements' objects
    penalty: float  # E_ex, normalised units
    rects: np.ndarray  # (m, 4) x0, y0, x1, y1: the window lies inside one of them
    sides: list  # (m,) per rectangle, the side of each left-out object it lies on
    view: float | None  # (view_width / s)²: energies times view / w² (CropConfig.view_width); None: eq. 5's

    @property
    def n_objects(self) -> int:
        return len(self.obj_area)


def effective_min_scale(elements: Elements, config: CropConfig) -> float:
    """The smallest window width, as a fraction of the widest: the config's, else the
    elements', else ``default_min_scale``."""
    if config.min_scale is not None:
        return config.min_scale
    return elements.min_scale if elements.min_scale is not None else config.default_min_scale


def _object_boxes(elements: Elements, config: CropConfig) -> np.ndarray:
    """(n, 4) the box each object needs whole (:func:`kept_box`), grown by
    ``keep_margin``, in normalised units."""
    W, H = elements.width, elements.height
    boxes = np.array([kept_box(o, W, H) for o in elements.objects], dtype=np.float64).reshape(-1, 4)
    m = config.keep_margin
    return boxes / max(W, H) + np.array([-m, -m, m, m])


def crop_scene(elements: Elements, config: CropConfig, kept: tuple[int, ...] | None = None, penalty: float = 0.0,
               rects: np.ndarray | None = None, sides: list | None = None) -> _Scene:
    """The crop problem of the objects ``kept`` (all by default) and every line, for
    windows inside one of ``rects`` (the frame by default)."""
    W, H = elements.width, elements.height
    s = max(W, H)
    all_boxes = _object_boxes(elements, config)
    if kept is None:
        kept = tuple(range(len(elements.objects)))
    else:
        elements = Elements(W, H, objects=tuple(elements.objects[i] for i in kept), lines=elements.lines,
                            min_scale=elements.min_scale)
    Wn, Hn = W / s, H / s
    R = (config.aspect_wh[1] / config.aspect_wh[0]) if config.aspect_wh else H / W
    w_max = min(Wn, Hn / R)
    w_top = config.max_scale * w_max
    min_scale = effective_min_scale(elements, config)
    w_ob, w_li, w_vb, w_sz = config.weights
    peaks = np.asarray(config.size_peaks, dtype=np.float64)
    obj_c, area, norm, bbox, mass = _scene_objects(elements, all_boxes[list(kept)], config.keep_margin, (Wn, Hn))
    f1, f2, f3 = peaks
    w12 = np.sqrt(2.0 * area / (R * (f1 + f2)))
    w23 = np.sqrt(2.0 * area / (R * (f2 + f3)))
    horiz, vert, diag_pos, diag_neg = _scene_lines(elements.lines, s, w_li)
    return _Scene(
        scale=s, width=Wn, height=Hn, aspect=R, w_max=w_top, w_min=min(min_scale * w_max, w_top), bbox=bbox,
        obj_c=obj_c, obj_area=area, obj_ob=w_ob * norm, obj_sz=w_sz * norm, w12=w12, w23=w23, mass=mass,
        horiz=horiz, vert=vert, diag_pos=diag_pos, diag_neg=diag_neg,
        x_vals=np.concatenate([obj_c[:, 0], vert[0]]), x_wts=np.concatenate([w_ob * norm, vert[1]]),
        y_vals=np.concatenate([obj_c[:, 1], horiz[0]]), y_wts=np.concatenate([w_ob * norm, horiz[1]]),
        weights=config.weights, peaks=peaks, kept=tuple(kept), penalty=float(penalty),
        rects=np.array([[0.0, 0.0, Wn, Hn]]) if rects is None else np.asarray(rects, dtype=np.float64).reshape(-1, 4),
        sides=[()] if sides is None else list(sides),
        view=None if config.view_width is None else (config.view_width / s) ** 2,
    )


def _scene_objects(elements: Elements, boxes: np.ndarray, keep_margin: float, size_n: tuple[float, float]):
    """The (kept) objects in normalised units: centroids ``(n, 2)``, areas, saliency
    masses σ̄/Σσ̄ (eqs. 1 and 4), the union box of ``boxes`` (within the frame when they
    carry a margin; ±BIG without objects) and the area-weighted mass centre (eq. 3;
    None without objects)."""
    s = max(elements.width, elements.height)
    Wn, Hn = size_n
    objs = elements.objects
    n = len(objs)
    obj_c = np.array([o.centroid for o in objs], dtype=np.float64).reshape(n, 2) / s
    area = np.array([o.area for o in objs], dtype=np.float64) / (s * s)
    sbar = np.array([o.saliency for o in objs], dtype=np.float64) * area
    total = sbar.sum()
    norm = sbar / total if total > 0 else np.zeros(n)
    if n:
        bbox = np.array([boxes[:, 0].min(), boxes[:, 1].min(), boxes[:, 2].max(), boxes[:, 3].max()])
        if keep_margin > 0:  # the margin, as far as the frame allows
            bbox = np.clip(bbox, 0.0, [Wn, Hn, Wn, Hn])
        mass = (area[:, None] * obj_c).sum(0) / area.sum()
    else:
        bbox = np.array([_BIG, _BIG, -_BIG, -_BIG])
        mass = None
    return obj_c, area, norm, bbox, mass


def _scene_lines(lines, s: float, w_li: float):
    """The lines of eq. 2 by kind, each as ``(values, weights)``: horizontal (midpoint y),
    vertical (midpoint x), and diagonal rising and falling (midpoints ``(m, 2)``), with
    the weights ω_li·l/Σl."""
    lw = np.array([ln.weight for ln in lines], dtype=np.float64) / s
    lw_total = lw.sum()
    lnorm = w_li * lw / lw_total if lw_total > 0 else np.zeros(len(lines))
    mids = np.array([ln.midpoint for ln in lines], dtype=np.float64).reshape(-1, 2) / s
    kinds = [ln.kind for ln in lines]
    sign = np.array([ln.slope_sign for ln in lines])

    def pick(mask, col=None):
        mask = np.asarray(mask, dtype=bool).reshape(-1)
        vals = mids[mask] if col is None else mids[mask, col]
        return vals, lnorm[mask]

    is_h = np.array([k is LineKind.HORIZONTAL for k in kinds], dtype=bool)
    is_v = np.array([k is LineKind.VERTICAL for k in kinds], dtype=bool)
    is_d = ~(is_h | is_v) if len(lines) else np.zeros(0, bool)
    return pick(is_h, 1), pick(is_v, 0), pick(is_d & (sign > 0)), pick(is_d & (sign < 0))


_SIDES = ((2, 0), (0, 2), (3, 1), (1, 3))  # (rect edge set, box edge): left of, right of, above, below


def _exclusion_weight(elements: Elements, config: CropConfig) -> float:
    """ω_ex in normalised units (the frame's long side 1): ``ω_ex · (L / max(W, H))²``."""
    s = max(elements.width, elements.height)
    L = config.exclusion_scale or s
    return float(config.exclusion) * (L / s) ** 2


#: A window of at least this share of the widest one's area is no crop at all (issue 11):
#: when the objects it keeps leave no smaller window, the result's ``reason`` says so.
NEAR_FULL = 0.95


def _spanning_reason(sc: _Scene, z: np.ndarray, exclusion: bool) -> str | None:
    """Why the window ``z`` is about the whole frame, when the objects it keeps leave no
    smaller window (their union box needs :data:`NEAR_FULL` of the widest window or more);
    else None: a large window the energy chose among smaller ones says nothing.
    ``exclusion``: whether objects may be left out."""
    if not sc.n_objects or (float(z[2]) / sc.w_max) ** 2 < NEAR_FULL:
        return None
    x0, y0, x1, y1 = sc.bbox
    share = min(1.0, max(x1 - x0, (y1 - y0) / sc.aspect, sc.w_min) / sc.w_max) ** 2
    if share < NEAR_FULL:
        return None
    names = ", ".join(str(i) for i in sc.kept[:-1]) + (" and " if len(sc.kept) > 1 else "") + str(sc.kept[-1])
    what = f"object {names} spans" if len(sc.kept) == 1 else f"objects {names} span"
    why = (f"{what} the frame: no window under {share:.0%} of it holds {'it' if len(sc.kept) == 1 else 'them'} "
           "whole")
    if exclusion and len(sc.kept) > 1:
        why += ", and no window leaving some of them out does better"
    return why + "; the picture is kept about as it is"


#: At most this many groups of objects are decided on (2^12 kept sets); the lightest
#: groups beyond them are always kept.
MAX_DECIDED_GROUPS = 12


def kept_sets(boxes: np.ndarray, share: np.ndarray) -> np.ndarray:
    """The kept sets worth trying, ``(m, n)`` of 0/1 (1: kept), none of them empty.

    Two objects whose boxes overlap are kept together or left out together: a window
    holding one box and missing a box that overlaps it does not exist. So the choice is
    per group of overlapping objects (connected through overlaps), which is exact and
    keeps a pile of many objects cheap. Of more than ``MAX_DECIDED_GROUPS`` groups the
    lightest are always kept.
    """
    n = len(boxes)
    group = np.arange(n)
    over = ((boxes[:, None, 0] < boxes[None, :, 2] - _FEAS_TOL) & (boxes[None, :, 0] < boxes[:, None, 2] - _FEAS_TOL)
            & (boxes[:, None, 1] < boxes[None, :, 3] - _FEAS_TOL) & (boxes[None, :, 1] < boxes[:, None, 3] - _FEAS_TOL))
    for _ in range(n):  # label propagation: each object takes the least label it overlaps
        nxt = np.where(over, group[None, :], n).min(1)
        nxt = np.minimum(nxt, group)
        if np.array_equal(nxt, group):
            break
        group = nxt
    labels, group = np.unique(group, return_inverse=True)
    g = len(labels)
    weight = np.bincount(group, weights=share, minlength=g)
    decided = np.argsort(-weight, kind="stable")[:MAX_DECIDED_GROUPS]
    d = len(decided)
    choose = (np.arange(1, 1 << d)[:, None] >> np.arange(d)) & 1  # (2^d - 1, d)
    per_group = np.ones((len(choose), g), dtype=np.int64)
    per_group[:, decided] = choose
    return per_group[:, group]


def _leave_out_options(elements: Elements, config: CropConfig, within=None):
    """Every way of keeping some objects whole and leaving the others wholly out, with
    its E_ex, cheapest first: yields ``(kept, E_ex, rects, sides)``; with ``within``
    (``x0, y0, x1, y1``, frame pixels) the rectangles start from the frame's part
    inside it, and nothing is yielded when that part is empty.

    A window misses an axis-aligned box exactly when it lies wholly left of, right of,
    above or below it, so leaving object o out is a disjunction of four half-planes:
    ``x + w ≤ o.x0``, ``x ≥ o.x1``, ``y + h ≤ o.y0`` or ``y ≥ o.y1``. Each choice of a
    side per left-out object shrinks the frame to a rectangle (``rects``, with the
    choice in ``sides``: a tuple of side numbers 0–3 per left-out object); the window
    must lie in one of them and hold the kept objects' box. Rectangles that cannot hold
    that box at ``min_scale``, or that lie inside another, are dropped: the union of
    what remains is the feasible set exactly. A kept set whose box no window of the
    target aspect holds, or with no rectangle left, is not yielded. The rectangles are worked out only for the sets a caller asks for.

    E_ex = ω_ex · Σ_{o left out} σ̄_o / Σ_o σ̄_o, with σ̄ = saliency × area as in eq. 1.
    At least one object is kept; with ``exclusion`` None, all are.
    """
    objs = elements.objects
    n = len(objs)
    W, H = elements.width, elements.height
    Wn, Hn = W / max(W, H), H / max(W, H)
    frame = np.array([[0.0, 0.0, Wn, Hn]])
    if within is not None:
        frame = np.array([[max(0.0, within[0]), max(0.0, within[1]), min(W, within[2]), min(H, within[3])]]) / max(W, H)
        if frame[0, 2] < frame[0, 0] or frame[0, 3] < frame[0, 1]:
            return
    R = (config.aspect_wh[1] / config.aspect_wh[0]) if config.aspect_wh else H / W
    w_max = config.max_scale * min(Wn, Hn / R)
    boxes = _object_boxes(elements, config)

    def held_box(held):
        """The kept objects' box (within the frame, with a margin), or None when no
        window holds it."""
        k0, k1 = boxes[held, :2].min(0), boxes[held, 2:].max(0)
        if config.keep_margin > 0:
            k0, k1 = np.clip(k0, 0.0, [Wn, Hn]), np.clip(k1, 0.0, [Wn, Hn])
        if k1[0] - k0[0] > w_max + _FEAS_TOL or k1[1] - k0[1] > R * w_max + _FEAS_TOL:
            return None
        return k0, k1

    if config.exclusion is None or n <= 1:
        if not n or held_box(np.ones(n, bool)) is not None:
            yield tuple(range(n)), 0.0, frame, [()]
        return
    min_scale = effective_min_scale(elements, config)
    w_min = min(min_scale * min(Wn, Hn / R), w_max)
    sbar = np.array([o.saliency * o.area for o in objs], dtype=np.float64)
    share = sbar / sbar.sum() if sbar.sum() > 0 else np.full(n, 1.0 / n)
    bits = kept_sets(boxes, share)
    penalty = _exclusion_weight(elements, config) * ((1 - bits) * share).sum(1)
    # the kept objects' box of every set; a left-out box that overlaps it cannot be missed
    held_all = bits.astype(bool)
    k0 = np.where(held_all[..., None], boxes[None, :, :2], np.inf).min(1)
    k1 = np.where(held_all[..., None], boxes[None, :, 2:], -np.inf).max(1)
    clash = ((boxes[None, :, 0] < k1[:, None, 0] - _FEAS_TOL) & (boxes[None, :, 2] > k0[:, None, 0] + _FEAS_TOL)
             & (boxes[None, :, 1] < k1[:, None, 1] - _FEAS_TOL) & (boxes[None, :, 3] > k0[:, None, 1] + _FEAS_TOL))
    separable = ~(clash & ~held_all).any(1)
    for m in np.lexsort((-bits.sum(1), penalty)):  # cheapest first, then the most kept
        if not separable[m]:
            continue
        held = held_all[m]
        box = held_box(held)
        if box is None:
            continue  # no window holds them: before any work
        (kx0, ky0), (kx1, ky1) = box
        w_need = max(w_min, kx1 - kx0, (ky1 - ky0) / R)
        rects, sides = frame, [()]
        for i in np.flatnonzero(~held):
            grown, named = [], []
            for k, (edge, side) in enumerate(_SIDES):
                r = rects.copy()
                r[:, edge] = np.maximum(r[:, edge], boxes[i, side]) if edge < 2 else np.minimum(r[:, edge],
                                                                                                 boxes[i, side])
                grown.append(r)
                named += [t + (k,) for t in sides]
            r = np.concatenate(grown)
            room = np.minimum(r[:, 2] - r[:, 0], (r[:, 3] - r[:, 1]) / R)
            fits = ((r[:, 0] <= kx0 + _FEAS_TOL) & (r[:, 1] <= ky0 + _FEAS_TOL) & (r[:, 2] >= kx1 - _FEAS_TOL)
                    & (r[:, 3] >= ky1 - _FEAS_TOL) & (np.minimum(room, w_max) >= w_need - _FEAS_TOL))
            rects, sides = r[fits], [t for t, f in zip(named, fits) if f]
            if not len(rects):
                break
        if not len(rects):
            continue
        # a rectangle inside another adds no window
        inside = ((rects[:, None, :2] >= rects[None, :, :2] - _FEAS_TOL).all(-1)
                  & (rects[:, None, 2:] <= rects[None, :, 2:] + _FEAS_TOL).all(-1))
        np.fill_diagonal(inside, False)
        order = np.arange(len(rects))
        inside &= ~(inside & inside.T & (order[:, None] < order[None, :]))  # of equal ones, keep the first
        keep = ~inside.any(1)
        yield (tuple(int(i) for i in np.flatnonzero(held)), float(penalty[m]), rects[keep],
               [t for t, k in zip(sides, keep) if k])


# ----------------------------------------------------------------------------------
# The energy of any windows (eqs. 1–5), by the partition conventions of §5.2.
# ----------------------------------------------------------------------------------
def _energy_terms(sc: _Scene, x, y, w, h, area_scales=(1.0,)) -> dict[str, np.ndarray]:
    """E_ob, E_li, E_vb, E_sz (each already weighted) for windows in normalised units;
    E_sz is the mean over the objects' areas times each of ``area_scales`` (the only
    term an area common to all objects changes: the others weigh them by σ̄/Σσ̄)."""
    x, y, w, h = (np.asarray(v, dtype=np.float64)[..., None] for v in (x, y, w, h))
    cx, cy = x + w / 2.0, y + h / 2.0
    zero = np.zeros(np.broadcast(x, y, w, h).shape[:-1])
    out = {"ob": zero, "li": zero, "vb": zero, "sz": zero}
    if sc.n_objects:
        ox, oy = sc.obj_c[:, 0], sc.obj_c[:, 1]
        px = x + np.where(ox >= cx, 2.0, 1.0) / 3.0 * w  # right power point on Ω_R
        py = y + np.where(oy >= cy, 2.0, 1.0) / 3.0 * h
        out["ob"] = (sc.obj_ob * ((ox - px) ** 2 + (oy - py) ** 2)).sum(-1)
        out["vb"] = sc.weights[2] * ((sc.mass[0] - cx[..., 0]) ** 2 + (sc.mass[1] - cy[..., 0]) ** 2)
        sz = 0.0
        for k in area_scales:
            area = k * sc.obj_area
            ws = np.sqrt(area / ((h / w) * size_peak(area / (w * h), sc.peaks)))
            sz = sz + (sc.obj_sz * (w - ws) ** 2).sum(-1)
        out["sz"] = sz / len(area_scales)
    li = zero
    my, c = sc.horiz
    if my.size:
        ty = y + np.where(my >= cy, 2.0, 1.0) / 3.0 * h
        li = li + (c * (my - ty) ** 2).sum(-1)
    mx, c = sc.vert
    if mx.size:
        tx = x + np.where(mx >= cx, 2.0, 1.0) / 3.0 * w
        li = li + (c * (mx - tx) ** 2).sum(-1)
    slope = h / w
    for (m, c), sgn in ((sc.diag_pos, 1.0), (sc.diag_neg, -1.0)):
        if m.size:
            # distance to the window diagonal through (x, y) [sgn > 0] or (x, y + h)
            dx, dy = m[:, 0] - x, m[:, 1] - (y if sgn > 0 else y + h)
            d = (slope * dx - sgn * dy) / np.sqrt(1.0 + slope**2)
            li = li + (c * d**2).sum(-1)
    out["li"] = li
    return out


def crop_energy(elements: Elements, window, *, config: CropConfig | None = None) -> float:
    """E_cr (eq. 5) + E_ex of any window, in input pixels squared.

    Parameters
    ----------
    elements : Elements
        The visual elements.
    window : CropWindow or sequence of float
        ``CropWindow`` or ``(x, y, w)`` (height from the target aspect) or
        ``(x, y, w, h)``. A window of another aspect is scored with its own power points,
        diagonals and area, so a user's own crop can be compared.
    config : CropConfig, optional
        Weights, size peaks, target aspect and ``exclusion``: the objects the window
        misses wholly are left out at their cost E_ex, the others count in E_cr (a
        window that cuts an object, which the solver never gives, counts it as held).

    Examples
    --------
    >>> from engine.elements import SalientObject
    >>> el = Elements(300, 200, objects=(SalientObject.from_bbox((90, 57, 110, 77)),))
    >>> round(crop_energy(el, (0, 0, 300)), 3) > round(crop_energy(el, (0, 0, 300, 200)), 3) - 1
    True
    """
    config = config or CropConfig()
    if isinstance(window, CropWindow):
        vals = [window.x, window.y, window.w, window.h]
    else:
        vals = [float(v) for v in window]
        if len(vals) == 3:
            W, H = elements.width, elements.height
            R = (config.aspect_wh[1] / config.aspect_wh[0]) if config.aspect_wh else H / W
            vals.append(vals[2] * R)
        if len(vals) != 4:
            raise ValueError(f"window must be (x, y, w) or (x, y, w, h), got {window!r}")
    if not all(math.isfinite(v) for v in vals) or vals[2] <= 0 or vals[3] <= 0:
        raise ValueError(f"window must be finite with positive size, got {tuple(vals)}")
    return float(crop_energies(elements, [vals], config=config)[0])


def crop_energies(elements: Elements, windows, *, config: CropConfig | None = None,
                  area_scales=(1.0,)) -> np.ndarray:
    """E_cr (eq. 5) + E_ex of many windows at once: ``windows`` is ``(n, 4)`` as
    ``(x, y, w, h)`` in input pixels (each scored as :func:`crop_energy` does). With
    ``area_scales``, the mean over the objects' areas each times one of them (the
    elements' energies with every area so scaled, averaged; only E_sz differs)."""
    config = config or CropConfig()
    win = np.asarray(windows, dtype=np.float64).reshape(-1, 4)
    if not np.isfinite(win).all() or (win[:, 2:] <= 0).any():
        raise ValueError("windows must be finite with positive size")
    area_scales = tuple(float(k) for k in area_scales)
    if not area_scales or not all(math.isfinite(k) and k > 0 for k in area_scales):
        raise ValueError(f"area_scales must be positive numbers, at least one, got {area_scales!r}")
    s = max(elements.width, elements.height)
    n = len(elements.objects)
    held = np.ones((len(win), n), bool)
    if config.exclusion is not None and n > 1:
        boxes = _object_boxes(elements, replace(config, keep_margin=0.0)) * s
        x0, y0, x1, y1 = (win[:, None, k] for k in range(4))
        x1, y1 = x0 + x1, y0 + y1
        tol = 1e-9 * s
        held = ~((x1 <= boxes[:, 0] + tol) | (x0 >= boxes[:, 2] - tol) | (y1 <= boxes[:, 1] + tol)
                 | (y0 >= boxes[:, 3] - tol))
    sbar = np.array([o.saliency * o.area for o in elements.objects], dtype=np.float64)
    share = sbar / sbar.sum() if n and sbar.sum() > 0 else np.full(n, 1.0 / max(n, 1))
    out = np.empty(len(win))
    for pattern in np.unique(held, axis=0):
        rows = (held == pattern).all(1)
        kept = tuple(int(i) for i in np.flatnonzero(pattern))
        penalty = 0.0 if config.exclusion is None else _exclusion_weight(elements, config) * float(share[~pattern].sum())
        sc = crop_scene(elements, config, kept, penalty)
        terms = _energy_terms(sc, *(win[rows] / s).T, area_scales=area_scales)
        out[rows] = (sum(terms.values()) + penalty) * s * s
    if config.view_width is not None:
        out *= (config.view_width / win[:, 2]) ** 2
    return out


# ----------------------------------------------------------------------------------
# Region assembly: one convex quadratic per region of eq. 6, all at once.
# ----------------------------------------------------------------------------------
_ROWS = 7  # constraint rows of every region QP; see _Regions.bounds


@dataclass
class _Regions:
    """The non-empty regions of eq. 6, each with its quadratic and constraints."""

    shape: tuple[int, int, int]  # (Nx, Ny, Nw): all regions, empty ones included
    idx: np.ndarray  # (F, 3) (i, j, k) of the F non-empty regions; arrays below are (F, …)
    rect: np.ndarray  # (F,) which of the scene's rectangles the region lies in
    G: np.ndarray  # (F, 3, 3): E(z) = zᵀGz + 2bᵀz + k
    b: np.ndarray  # (F, 3)
    k: np.ndarray  # (F,)
    xp: np.ndarray  # padded sorted planes
    yp: np.ndarray
    wp: np.ndarray
    x_right: np.ndarray  # (Nx, n_x) bool: element on the right power point/line
    y_bottom: np.ndarray  # (Ny, n_y)
    peak_idx: np.ndarray  # (Nw, n_obj) int: 0, 1, 2 for F1, F2, F3
    lower: np.ndarray  # (F,) a lower bound of each region's minimum
    z_free: np.ndarray  # (F, 3) the unconstrained minimiser
    l: np.ndarray  # (F, 7) lower bounds of A z, rows as in _a_dense
    u: np.ndarray  # (F, 7)
    exact: np.ndarray  # (F,) bool: the bound is the region's minimum, attained at z_exact
    z_exact: np.ndarray  # (F, 3)


def _a_dense(R: float) -> np.ndarray:
    """Constraint rows: window centre x and y (eq. 6), w (eq. 6 and min_scale), left
    and top edges, right and bottom edges (eq. 7)."""
    return np.array([[1, 0, 0.5], [0, 1, R / 2], [0, 0, 1], [1, 0, 0], [0, 1, 0], [1, 0, 1], [0, 1, R]], float)


def axis_parts(vals: np.ndarray, wts: np.ndarray, axis: int, R: float):
    """Quadratic parts of the residuals ``v − t − a·c·w`` along one axis, per interval.

    ``t`` is x (axis 0) or y (axis 1), ``c`` is 1 or R, and ``a`` is 1/3 or 2/3 as the
    element lies before or after the window centre's interval.
    """
    order = np.argsort(vals, kind="stable")
    planes = np.concatenate([[-_BIG], vals[order], [_BIG]])
    n = len(vals)
    rank = np.empty(n, dtype=np.int64)
    rank[order] = np.arange(n)
    after = rank[None, :] >= np.arange(n + 1)[:, None]  # (n+1, n): right of / below centre
    a = np.where(after, 2.0, 1.0) / 3.0 * (1.0 if axis == 0 else R)
    G = np.zeros((n + 1, 3, 3))
    b = np.zeros((n + 1, 3))
    G[:, axis, axis] = wts.sum()
    G[:, axis, 2] = G[:, 2, axis] = a @ wts
    G[:, 2, 2] = (a * a) @ wts
    b[:, axis] = -(wts * vals).sum()
    b[:, 2] = -(a @ (wts * vals))
    k = np.full(n + 1, (wts * vals * vals).sum())
    return planes, after, G, b, k


def _axis_feasible_w(planes: np.ndarray, lo_edge: np.ndarray, hi_edge: np.ndarray, box0: float, box1: float,
                     c: float) -> tuple[np.ndarray, np.ndarray]:
    """Per rectangle and centre interval, the w-interval on which some t fits (t = x or
    y, h = c·w): arrays ``(m, n)`` for ``m`` rectangles ``[lo_edge, hi_edge]`` on this axis.

    t must satisfy ``lo_edge ≤ t ≤ box0``, ``box1 − c·w ≤ t ≤ hi_edge − c·w`` and
    ``P_i − c·w/2 ≤ t ≤ P_{i+1} − c·w/2``; for fixed w this is an interval, non-empty
    iff every lower bound is below every upper bound: nine conditions ``κ·w ≤ ρ``.
    """
    lo_edge, hi_edge = np.asarray(lo_edge, float).reshape(-1), np.asarray(hi_edge, float).reshape(-1)
    m, n = len(lo_edge), len(planes) - 1
    lo_a = np.empty((m, n, 3))
    lo_a[..., 0], lo_a[..., 1], lo_a[..., 2] = lo_edge[:, None], box1, planes[:-1]
    up_a = np.empty((m, n, 3))
    up_a[..., 0], up_a[..., 1], up_a[..., 2] = box0, hi_edge[:, None], planes[1:]
    slope = np.array([0.0, -c, -c / 2])  # w-coefficients of both the lower and upper bounds
    kappa = slope[:, None] - slope[None, :]  # (lower, upper)
    rho = up_a[..., None, :] - lo_a[..., :, None]  # (m, n, lower, upper)
    pos, neg, flat = kappa > 0, kappa < 0, kappa == 0
    w_hi = (rho[..., pos] / kappa[pos]).min(-1)
    w_lo = (rho[..., neg] / kappa[neg]).max(-1)
    w_lo[(rho[..., flat] < -_FEAS_TOL).any(-1)] = np.inf
    return w_lo, w_hi


def crop_regions(sc: _Scene) -> _Regions:
    """Every non-empty region Ω_ijk of eq. 6, with its quadratic (eq. 5 as zᵀGz + 2bᵀz + k),
    its constraints (eqs. 6, 7 and min_scale, as l ≤ Az ≤ u) and a lower bound of its
    minimum: the x, y and w parts (:func:`axis_parts`, :func:`_size_parts`) and the
    fixed part (:func:`_fixed_part`) summed on the regions :func:`_nonempty` keeps."""
    R = sc.aspect
    xp, x_right, Gx, bx, kx = axis_parts(sc.x_vals, sc.x_wts, 0, R)
    yp, y_bottom, Gy, by, ky = axis_parts(sc.y_vals, sc.y_wts, 1, R)
    wp, peak_idx, Gw, bw, kw = _size_parts(sc)
    G0, b0, k0 = _fixed_part(sc)
    shape = (len(xp) - 1, len(yp) - 1, len(wp) - 1)
    rect, idx, w_lo, w_hi = _nonempty(sc, xp, yp, wp)
    I, J, K = idx.T
    G = G0 + Gx[I] + Gy[J] + Gw[K]
    b = b0 + bx[I] + by[J] + bw[K]
    k = k0 + kx[I] + ky[J] + kw[K]
    l, u = _region_bounds(sc, xp, yp, rect, idx, w_lo[rect, I, J, K], w_hi[rect, I, J, K])
    lower, z_free, exact, z_exact = _lower_bounds(G, b, k, l, u, R)
    return _Regions(shape, idx, rect, G, b, k, xp, yp, wp, x_right, y_bottom, peak_idx, lower, z_free, l, u,
                    exact, z_exact)


def _size_parts(sc: _Scene):
    """Quadratic parts of E_sz (eq. 4) per w-interval, and the w-planes.

    The size term's w-planes are w23 < w12 of every object; in interval k an object's
    peak is F1 if its w12 <= the interval's lower plane, F2 if its w23 is, F3 otherwise.
    Returns the padded planes, the peak index ``(Nw, n)`` and G, b, k per interval.
    """
    R = sc.aspect
    wvals = np.sort(np.concatenate([sc.w12, sc.w23]))
    wp = np.concatenate([[-_BIG], wvals, [_BIG]])
    low = wp[:-1, None]
    peak_idx = np.where(sc.w12[None, :] <= low, 0, np.where(sc.w23[None, :] <= low, 1, 2))
    ws = np.sqrt(sc.obj_area[None, :] / (R * sc.peaks[peak_idx]))  # (Nw, n)
    Nw = len(wp) - 1
    Gw = np.zeros((Nw, 3, 3))
    bw = np.zeros((Nw, 3))
    Gw[:, 2, 2] = sc.obj_sz.sum()
    bw[:, 2] = -(ws @ sc.obj_sz)
    kw = (ws * ws) @ sc.obj_sz
    return wp, peak_idx, Gw, bw, kw


def _fixed_part(sc: _Scene):
    """G, b, k of the terms that are the same in every region: visual balance (eq. 3)
    and the diagonal lines (eq. 2)."""
    R = sc.aspect
    rows_g, rows_h, rows_c = [], [], []
    if sc.mass is not None:
        rows_g += [[-1.0, 0.0, -0.5], [0.0, -1.0, -R / 2]]
        rows_h += [sc.mass[0], sc.mass[1]]
        rows_c += [sc.weights[2]] * 2
    root = math.sqrt(1.0 + R * R)
    for (mx, my), c in zip(*sc.diag_pos):  # diagonal through (x, y) and (x + w, y + h)
        rows_g.append([-R / root, 1.0 / root, 0.0])
        rows_h.append((R * mx - my) / root)
        rows_c.append(c)
    for (mx, my), c in zip(*sc.diag_neg):  # diagonal through (x, y + h) and (x + w, y)
        rows_g.append([-R / root, -1.0 / root, -R / root])
        rows_h.append((R * mx + my) / root)
        rows_c.append(c)
    g = np.asarray(rows_g, dtype=np.float64).reshape(-1, 3)
    h = np.asarray(rows_h, dtype=np.float64)
    c = np.asarray(rows_c, dtype=np.float64)
    return (g.T * c) @ g, (c * h) @ g, float((c * h * h).sum())


def _nonempty(sc: _Scene, xp: np.ndarray, yp: np.ndarray, wp: np.ndarray):
    """Exact emptiness of every region in every rectangle: the w-range of each (x and y
    decouple once w is fixed). Returns the rectangle ``(F,)`` and ``(i, j, k)`` ``(F, 3)``
    of the F non-empty regions, and the w-ranges ``(m, Nx, Ny, Nw)`` of all."""
    x0, y0, x1, y1 = sc.bbox
    rects = sc.rects
    wx_lo, wx_hi = _axis_feasible_w(xp, rects[:, 0], rects[:, 2], x0, x1, 1.0)
    wy_lo, wy_hi = _axis_feasible_w(yp, rects[:, 1], rects[:, 3], y0, y1, sc.aspect)
    ww_lo = np.maximum(wp[:-1], sc.w_min)
    ww_hi = np.minimum(wp[1:], sc.w_max)
    # intervals of zero width (two elements on one plane) are faces of their neighbours
    wx_lo[:, np.diff(xp) <= 0] = np.inf
    wy_lo[:, np.diff(yp) <= 0] = np.inf
    ww_lo[np.diff(wp) <= 0] = np.inf
    w_lo = np.maximum(np.maximum(wx_lo[:, :, None, None], wy_lo[:, None, :, None]), ww_lo[None, None, None, :])
    w_hi = np.minimum(np.minimum(wx_hi[:, :, None, None], wy_hi[:, None, :, None]), ww_hi[None, None, None, :])
    full = np.argwhere(w_lo <= w_hi + _FEAS_TOL)  # (F, 4): only these are assembled
    return full[:, 0], full[:, 1:], w_lo, w_hi


def _region_bounds(sc: _Scene, xp, yp, rect, idx, w_lo, w_hi):
    """``l <= A z <= u`` per region ``(F, 7)``, rows as in :func:`_a_dense`: the centre's
    interval (eq. 6), the w-range, and the frame (or rectangle) and objects (eq. 7)."""
    x0, y0, x1, y1 = sc.bbox
    rects = sc.rects
    I, J = idx[:, 0], idx[:, 1]
    F = len(idx)
    l = np.empty((F, _ROWS))
    u = np.empty((F, _ROWS))
    l[:, 0], u[:, 0] = xp[I], xp[I + 1]
    l[:, 1], u[:, 1] = yp[J], yp[J + 1]
    l[:, 2], u[:, 2] = w_lo, w_hi
    l[:, 3], u[:, 3] = rects[rect, 0], x0
    l[:, 4], u[:, 4] = rects[rect, 1], y0
    l[:, 5], u[:, 5] = x1, rects[rect, 2]
    l[:, 6], u[:, 6] = y1, rects[rect, 3]
    # a region judged non-empty within the tolerance may have l a hair above u: OSQP
    # refuses such data (and says so on stderr), so close the gap
    np.maximum(u, l, out=u)
    return l, u


def _lower_bounds(G, b, k, l, u, R: float):
    """A lower bound of each region's minimum, the unconstrained minimiser, and where
    the bound is the exact minimum (and its point).

    The unconstrained minimum of a sum of squares is z = −G⁺b, E = k + bᵀz (G may be
    singular, e.g. with horizontal lines only, but b lies in its range). Over the slab
    l_r <= a_rᵀz <= u_r the minimum is E + dist(a_rᵀz, [l_r, u_r])² / (a_rᵀG⁺a_r) when
    a_r is in the range of G, and E otherwise; each slab holds the region, so the
    largest is a bound too.

    The bound is the exact minimum where its point is feasible: the unconstrained
    minimiser, or its projection onto one violated row's bound (KKT with that row
    active; its multiplier has the right sign because the row was violated).
    """
    A = _a_dense(R)
    try:  # with objects every region's G is positive definite
        Gp = np.linalg.inv(G)
        in_range = True
    except np.linalg.LinAlgError:
        Gp = np.linalg.pinv(G, hermitian=True)
        in_range = None
    z_free = -np.einsum("...ij,...j->...i", Gp, b)
    free = k + np.einsum("...i,...i->...", b, z_free)
    az = z_free @ A.T
    gap = np.maximum(l - az, 0.0) + np.maximum(az - u, 0.0)
    GpA = Gp @ A.T  # (F, 3, rows)
    curv = np.einsum("rj,...jr->...r", A, GpA)
    if in_range is None:
        in_range = np.abs(G @ GpA - A.T).max(-2) < 1e-8
    ok = in_range & (curv > 1e-15)
    slab = np.where(ok, gap * gap / np.where(ok, curv, 1.0), 0.0)
    lower = free + slab.max(-1)

    tol = _FEAS_TOL
    free_ok = (gap <= tol).all(-1)
    viol = az - np.clip(az, l, u)
    Z1 = z_free[:, None, :] - np.swapaxes(GpA, 1, 2) * (viol / np.where(ok, curv, 1.0))[..., None]  # (F, rows, 3)
    AZ1 = Z1 @ A.T  # (F, rows, rows)
    feas1 = ok & (gap > tol) & ((AZ1 >= l[:, None, :] - tol) & (AZ1 <= u[:, None, :] + tol)).all(-1)
    exact = free_ok | feas1.any(-1)
    pick = np.argmax(feas1, axis=-1)
    z_exact = np.where(free_ok[:, None], z_free, Z1[np.arange(len(z_free)), pick])
    lower = np.where(feas1.any(-1) & ~free_ok, free + np.take_along_axis(slab, pick[:, None], -1)[:, 0], lower)
    return lower, z_free, exact, z_exact


# ----------------------------------------------------------------------------------
# One region's QP: OSQP, then the exact optimum on its active set.
# ----------------------------------------------------------------------------------
_PX_ROWS = np.array([0, 0, 1, 0, 1, 2])  # P's upper triangle in CSC order
_PX_COLS = np.array([0, 1, 1, 2, 2, 2])


def _active_set_optimum(P, q, A, l, u, lo, hi):
    """The minimiser on the active set ``lo``/``hi``, if it is feasible and optimal.

    Solves the KKT system ``[P Aₐᵀ; Aₐ 0][z; y] = [−q; bₐ]`` with the active rows as
    equalities, then certifies the point: it must satisfy every constraint, and the
    multipliers must have OSQP's signs (``y ≥ 0`` on an upper bound, ``≤ 0`` on a lower
    one). Where the active rows are dependent (a degenerate vertex where more than three
    constraints meet) the multipliers are not unique, and NNLS looks for valid ones.

    Returns ``(z, lo, hi)`` with the rows that carry the certificate (a non-degenerate
    subset, worth reusing next frame), or None.
    """
    rows = np.flatnonzero(lo | hi)
    if np.any((lo & hi)[rows] & (u[rows] - l[rows] > _FEAS_TOL)):
        return None  # a row both at its lower and upper bound is an equality only where l = u
    target = np.where(hi[rows], u[rows], l[rows])
    m = len(rows)
    K = np.zeros((3 + m, 3 + m))
    K[:3, :3] = P
    K[:3, 3:] = A[rows].T
    K[3:, :3] = A[rows]
    rhs = np.concatenate([-q, target])
    try:
        sol = np.linalg.solve(K, rhs)
        unique = True
    except np.linalg.LinAlgError:
        sol = np.linalg.lstsq(K, rhs, rcond=None)[0]
        unique = False
    if not np.abs(K @ sol - rhs).max() <= 1e-9:
        return None
    z = sol[:3]
    Az = A @ z
    if np.any(Az < l - _FEAS_TOL) or np.any(Az > u + _FEAS_TOL):
        return None
    if m == 0:
        return z, lo, hi
    y = sol[3:]
    sign = np.where(lo[rows] & hi[rows], 0.0, np.where(hi[rows], 1.0, -1.0))  # 0: l = u, any sign
    if unique:
        return (z, lo, hi) if np.all(sign * y >= -1e-9) else None
    # −(Pz + q) must lie in the cone of the active outward normals (both signs where l = u)
    eq = sign == 0
    normals = np.concatenate([A[rows] * np.where(eq, 1.0, sign)[:, None], -A[rows][eq]])
    grad = P @ z + q
    lam, resid = nnls(normals.T, -grad)
    if resid > 1e-8 * (1.0 + np.abs(grad).max()):
        return None
    used = lam[:m] > 1e-12
    used[np.flatnonzero(eq)] |= lam[m:] > 1e-12
    lo_min, hi_min = np.zeros_like(lo), np.zeros_like(hi)
    lo_min[rows[used]] = lo[rows[used]]
    hi_min[rows[used]] = hi[rows[used]]
    return z, lo_min, hi_min


def _refine(P, q, A, l, u, x):
    """Exact optimum on the active set that OSQP's iterate points to: (z, lo, hi) or None."""
    if x is None or not np.all(np.isfinite(x)):
        return None
    Az = A @ x
    for tol in (1e-5, 1e-7, 1e-4):
        hi = (u - Az < tol) & (u < _BIG / 2)
        lo = (Az - l < tol) & (l > -_BIG / 2)
        got = _active_set_optimum(P, q, A, l, u, lo, hi)
        if got is not None:
            return got
    return None


def _enumerate_active_sets(P, q, A, l, u):
    """Exact optimum by trying active sets of up to three bounds, the last resort: (z, lo, hi)."""
    faces = [(r, 0) for r in range(len(l)) if l[r] > -_BIG / 2] + [(r, 1) for r in range(len(u)) if u[r] < _BIG / 2]
    for m in range(4):
        for combo in itertools.combinations(faces, m):
            lo = np.zeros(len(l), bool)
            hi = np.zeros(len(l), bool)
            for r, side in combo:
                (hi if side else lo)[r] = True
            got = _active_set_optimum(P, q, A, l, u, lo, hi)
            if got is not None:
                return got
    raise RuntimeError("no active set certifies the crop region QP")  # the emptiness check rules this out


# ----------------------------------------------------------------------------------
# The solver.
# ----------------------------------------------------------------------------------
class CropSolver:
    """The crop operator of §5, kept alive across frames.

    One OSQP object is set up on the first QP and reused: per region only ``P``'s
    values, ``q``, ``l`` and ``u`` are updated, then it is warm-started from that
    region's last solution (or the clipped unconstrained minimum). The region that won
    the last frame is solved first, and regions whose lower bound cannot beat the best
    framings found are pruned, so the answer stays the global optimum.

    Examples
    --------
    >>> from engine.elements import Elements, SalientObject
    >>> el = Elements(640, 480, objects=(SalientObject.from_bbox((300, 200, 340, 240)),))
    >>> res = CropSolver().update(el)
    >>> res.ok, res.window.w >= 320
    (True, True)
    """

    def __init__(self, config: CropConfig | None = None) -> None:
        self.config = config or CropConfig()
        self._qp: osqp.OSQP | None = None
        self._qp_aspect: float | None = None
        self._qp_view: osqp.OSQP | None = None
        self._warm: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
        self._last_keys: list[tuple] = []  # regions of the last frame's winner and alternatives
        self.stats: dict[str, int] = {}

    def reset(self) -> None:
        """Forget the warm starts and the last winning region."""
        self._warm.clear()
        self._last_keys = []

    def update(self, elements: Elements, *, config: CropConfig | None = None, within=None) -> CropResult:
        """Find the optimal window for one frame's elements.

        Parameters
        ----------
        elements : Elements
            The frame's visual elements.
        config : CropConfig, optional
            Overrides the solver's config for this call (e.g. another ``min_scale``).
        within : sequence of 4 float, optional
            ``(x0, y0, x1, y1)`` in frame pixels: the window must lie inside this
            rectangle too (the optimum over those windows, still exact). When no window
            there holds its objects whole or leaves them wholly out, the result is not
            ``ok`` (its window is the usual fallback, not inside the rectangle; so is
            the window for no elements at all). None (the default): the whole frame.

        Returns
        -------
        result : CropResult
            With ``kept`` and ``left_out``: which objects the window holds whole, and
            which it leaves wholly out (E_ex, ``terms['ex']``).
        """
        if not isinstance(elements, Elements):
            raise TypeError(f"elements must be an Elements, got {type(elements).__name__}")
        cfg = config or self.config
        if within is not None:
            try:
                box = tuple(float(v) for v in within)
            except (TypeError, ValueError):
                box = ()
            if len(box) != 4 or not all(math.isfinite(v) for v in box):
                raise ValueError(f"within must be four finite numbers (x0, y0, x1, y1), got {within!r}")
            within = box
        stats = dict(regions=0, feasible=0, closed_form=0, reused_active_set=0, qp=0, qp_iters=0, enumerated=0,
                     pruned=0, kept_sets=0)
        self.stats = stats
        if not elements.objects and not elements.lines:
            return self._fallback(crop_scene(elements, cfg), "no visual elements: the full frame is kept", ok=True)

        found: list[tuple[_Scene, _Regions, int, tuple, np.ndarray, float]] = []
        threshold = math.inf
        A = None
        for kept, penalty, rects, sides in _leave_out_options(elements, cfg, within):
            if penalty >= threshold * (1 + 1e-12):
                break  # the options come cheapest first: no later one can beat what was found
            sc = crop_scene(elements, cfg, kept, penalty, rects, sides)
            reg = crop_regions(sc)
            stats["kept_sets"] += 1
            stats["regions"] += int(np.prod(reg.shape)) * len(rects)
            stats["feasible"] += len(reg.idx)
            if A is None:
                A = _a_dense(sc.aspect)
            threshold = self._search(sc, reg, A, cfg, found, threshold)
        if not found:
            return self._fallback(crop_scene(elements, cfg),
                                  "the objects do not fit in any window of the target aspect; "
                                  "the largest window centred on them is given", ok=False)

        Z = np.array([f[4] for f in found])
        terms = self._terms(found, Z)
        energy = sum(terms.values())
        sc0 = found[0][0]
        ranked = self._distinct(sc0, Z, energy, cfg)
        self._last_keys = [found[i][3] for i in ranked]
        s2 = sc0.scale**2
        n = len(elements.objects)

        def candidate(i):
            sc, reg, r = found[i][:3]
            return CropCandidate(self._window(sc, Z[i]), float(energy[i]) * s2, self._region(reg, r),
                                 self._assignment(sc, reg, r), kept=sc.kept)

        best = candidate(ranked[0])
        return CropResult(
            window=best.window, energy=best.energy, region=best.region,
            alternatives=tuple(candidate(i) for i in ranked[1:cfg.top_k + 1]),
            assignment=best.assignment,
            terms={name: float(v[ranked[0]]) * s2 for name, v in terms.items()},
            stats=dict(stats), kept=best.kept, left_out=tuple(i for i in range(n) if i not in best.kept),
            reason=_spanning_reason(found[ranked[0]][0], Z[ranked[0]], cfg.exclusion is not None),
        )

    def _search(self, sc: _Scene, reg: _Regions, A: np.ndarray, cfg: CropConfig, found: list,
                threshold: float) -> float:
        """Solve the regions of one kept set whose bound can beat ``threshold``, the last
        frame's winners first, appending to ``found``; returns the new threshold."""
        stats = self.stats
        lower = reg.lower + sc.penalty
        if sc.view is not None:  # E / w² >= its bound over the widest w of the region
            lower = sc.view * lower / np.where(lower >= 0, reg.u[:, 2], reg.l[:, 2]) ** 2
        queue = np.argsort(lower, kind="stable").tolist()  # positions f in reg's arrays
        keys = [self._key(sc, reg, f) for f in queue]
        # last frame's winner and alternatives first: their energies prune the most
        front = [k for k in self._last_keys if k in keys]
        for k in reversed(front):
            pos = keys.index(k)
            queue.insert(0, queue.pop(pos))
            keys.insert(0, keys.pop(pos))
        n_front = len(front)
        for pos, (r, key) in enumerate(zip(queue, keys)):
            # queue[n_front:] is sorted by bound: once one cannot beat the framings
            # found, none after it can
            if lower[r] >= threshold * (1 + 1e-12):
                if pos < n_front:
                    stats["pruned"] += 1
                    continue
                stats["pruned"] += len(queue) - pos
                break
            solve = self._solve_region if sc.view is None else self._solve_region_in_view
            z = self._nudge(sc, reg, r, solve(reg, r, key, A, cfg.shortcuts, sc.penalty), cfg.plane_margin)
            e = float(z @ reg.G[r] @ z + 2.0 * reg.b[r] @ z + reg.k[r]) + sc.penalty  # region's own
            if sc.view is not None:
                e *= sc.view / z[2] ** 2
            found.append((sc, reg, r, key, z, e))
            if e < threshold:
                threshold = self._threshold(sc, [f[4] for f in found], [f[5] for f in found], cfg)
        return threshold

    # -- pieces ----------------------------------------------------------------------
    @staticmethod
    def _terms(found: list, Z: np.ndarray) -> dict[str, np.ndarray]:
        """Every optimum scored with the exact energy, conventions and all: the terms
        of eq. 5 and E_ex per optimum (times ``view / w²`` with ``view_width``)."""
        terms = {name: np.zeros(len(found)) for name in ("ob", "li", "vb", "sz", "ex")}
        for sc in {id(f[0]): f[0] for f in found}.values():
            rows = np.array([f[0] is sc for f in found])
            z = Z[rows]
            for name, v in _energy_terms(sc, z[:, 0], z[:, 1], z[:, 2], sc.aspect * z[:, 2]).items():
                terms[name][rows] = v
            terms["ex"][rows] = sc.penalty
        if found[0][0].view is not None:  # each window as seen view_width wide
            for v in terms.values():
                v *= found[0][0].view / Z[:, 2] ** 2
        return terms

    @staticmethod
    def _region(reg: _Regions, f: int) -> tuple[int, int, int]:
        i, j, k = (int(v) for v in reg.idx[f])
        return (i, j, k)

    @staticmethod
    def _key(sc: _Scene, reg: _Regions, f: int) -> tuple:
        """A region's identity that survives re-sorting: the objects kept, the rectangle
        and what it assigns to each element."""
        i, j, k = reg.idx[f]
        return (sc.kept, sc.sides[reg.rect[f]], reg.x_right[i].tobytes(), reg.y_bottom[j].tobytes(),
                reg.peak_idx[k].tobytes())

    @staticmethod
    def _distinct(sc: _Scene, Z, energy, cfg: CropConfig) -> list[int]:
        """Indices of the optima by rising energy, dropping any that repeats a better
        framing (IoU ≥ ``distinct_iou``); at most ``top_k + 1``. Plain Python: the
        lists are a handful long, where numpy's per-call cost dominates."""
        R = sc.aspect
        boxes = [(float(z[0]), float(z[1]), float(z[2]), R * float(z[2])) for z in Z]
        keep: list[int] = []
        for i in sorted(range(len(boxes)), key=lambda k: energy[k]):
            x, y, w, h = boxes[i]
            for j in keep:
                xj, yj, wj, hj = boxes[j]
                ix = min(x + w, xj + wj) - max(x, xj)
                iy = min(y + h, yj + hj) - max(y, yj)
                if ix > 0 and iy > 0:
                    inter = ix * iy
                    if inter >= cfg.distinct_iou * (w * h + wj * hj - inter):
                        break
            else:
                keep.append(i)
                if len(keep) > cfg.top_k:
                    break
        return keep

    def _threshold(self, sc: _Scene, found_z, found_e, cfg: CropConfig) -> float:
        """Energy of the (top_k + 1)-th distinct framing found: nothing above it matters."""
        if cfg.top_k == 0:
            return min(found_e)
        keep = self._distinct(sc, found_z, found_e, cfg)
        return found_e[keep[cfg.top_k]] if len(keep) > cfg.top_k else math.inf

    def _window(self, sc: _Scene, z: np.ndarray) -> CropWindow:
        s = sc.scale
        x, y, w = (float(v) for v in z)
        return CropWindow(x * s, y * s, w * s, sc.aspect * w * s)

    def _assignment(self, sc: _Scene, reg: _Regions, f: int) -> dict:
        i, j, k = reg.idx[f]
        n = sc.n_objects
        xr, yb = reg.x_right[i], reg.y_bottom[j]
        objects = [{"object": sc.kept[o], "power_point": _POINT_NAMES[(int(xr[o]), int(yb[o]))],
                    "size_peak": float(sc.peaks[reg.peak_idx[k, o]])} for o in range(n)]
        return {"objects": objects,
                "vertical_lines": ["right third" if v else "left third" for v in xr[n:]],
                "horizontal_lines": ["lower third" if v else "upper third" for v in yb[n:]]}

    def _fallback(self, sc: _Scene, reason: str, *, ok: bool) -> CropResult:
        """The widest window of the target aspect, centred on the objects or the frame."""
        w = sc.w_max
        h = sc.aspect * w
        if sc.n_objects:
            cx, cy = (sc.bbox[0] + sc.bbox[2]) / 2.0, (sc.bbox[1] + sc.bbox[3]) / 2.0
        else:
            cx, cy = sc.width / 2.0, sc.height / 2.0
        x = min(max(cx - w / 2.0, 0.0), sc.width - w)
        y = min(max(cy - h / 2.0, 0.0), sc.height - h)
        terms = _energy_terms(sc, x, y, w, h)
        if sc.view is not None:
            terms = {k: v * sc.view / w**2 for k, v in terms.items()}
        s2 = sc.scale**2
        return CropResult(window=self._window(sc, np.array([x, y, w])), energy=float(sum(terms.values())) * s2,
                          ok=ok, reason=reason, terms={k: float(v) * s2 for k, v in terms.items()},
                          stats=dict(self.stats))

    def _solve_region(self, reg: _Regions, r: int, key: tuple, A: np.ndarray, shortcuts: bool,
                      penalty: float = 0.0) -> np.ndarray:
        l, u = reg.l[r], reg.u[r]
        if shortcuts and reg.exact[r]:
            self.stats["closed_form"] += 1
            return reg.z_exact[r].copy()
        P = 2.0 * reg.G[r]
        q = 2.0 * reg.b[r]
        warm = self._warm.get(key)
        if shortcuts and warm is not None:
            # the active set this region had last frame, solved exactly and certified
            got = _active_set_optimum(P, q, A, l, u, warm[2], warm[3])
            if got is not None:
                self.stats["reused_active_set"] += 1
                if got[1] is not warm[2]:  # a degenerate set shrank to the rows that matter
                    self._warm[key] = (got[0], warm[1], got[1], got[2])
                return got[0]
        qp = self._osqp(A)
        qp.update(Px=P[_PX_ROWS, _PX_COLS], q=q, l=l, u=u)
        start = warm[:2] if warm is not None else (np.clip(reg.z_free[r], -1.0, 2.0), np.zeros(_ROWS))
        z, y, lo, hi = self._exact(qp, start, P, q, A, l, u)
        self._warm[key] = (z.copy(), y, lo, hi)
        return z

    def _exact(self, qp: osqp.OSQP, start, P, q, A, l, u):
        """OSQP from ``start`` (x, y), then the exact optimum on the active set it points
        to (or, failing that, found by enumeration): ``(z, y, lo, hi)``."""
        qp.warm_start(x=start[0], y=start[1])
        res = qp.solve(raise_error=False)
        self.stats["qp"] += 1
        self.stats["qp_iters"] += int(res.info.iter)
        got = _refine(P, q, A, l, u, res.x)
        if got is None:
            self.stats["enumerated"] += 1
            got = _enumerate_active_sets(P, q, A, l, u)
        return got[0], np.asarray(res.y, dtype=np.float64).copy(), got[1], got[2]

    def _solve_region_in_view(self, reg: _Regions, r: int, key: tuple, A: np.ndarray, shortcuts: bool,
                              penalty: float) -> np.ndarray:
        """A region's minimum of ``(E + E_ex) / w²`` (``CropConfig.view_width``), exactly.

        With ``ξ = (u, v, t) = (x, y, 1) / w``, i.e. ``z = (u, v, 1) / t``, the region's
        ``E(z) = zᵀGz + 2bᵀz + k`` gives ``t²(E(z) + E_ex) = ξᵀQξ + 2cᵀξ + G₂₂`` with
        ``Q = [[G₀₀, G₀₁, b₀], [G₀₁, G₁₁, b₁], [b₀, b₁, k + E_ex]]`` and ``c = (G₀₂, G₁₂, b₂)``:
        the homogenised quadratic, positive semi-definite as E is a sum of squares. Each
        constraint ``l ≤ aᵀz ≤ u`` is ``l·t ≤ a₀u + a₁v + a₂ ≤ u·t`` (t > 0), two linear
        rows. So the region is a 3-variable convex QP again, solved like the others
        (OSQP, then its active set solved and certified exactly).
        """
        G, b = reg.G[r], reg.b[r]
        Q = np.array([[G[0, 0], G[0, 1], b[0]], [G[0, 1], G[1, 1], b[1]], [b[0], b[1], reg.k[r] + penalty]])
        P, q = 2.0 * Q, 2.0 * np.array([G[0, 2], G[1, 2], b[2]])
        l, u = reg.l[r], reg.u[r]
        lo_ok, hi_ok = l > -_BIG / 2, u < _BIG / 2
        A2 = np.concatenate([np.column_stack([A[:, :2], np.where(lo_ok, -l, 0.0)]),
                             np.column_stack([A[:, :2], np.where(hi_ok, -u, 0.0)])])
        l2 = np.concatenate([np.where(lo_ok, -A[:, 2], -_INF), np.full(_ROWS, -_INF)])
        u2 = np.concatenate([np.full(_ROWS, _INF), np.where(hi_ok, -A[:, 2], _INF)])
        warm = self._warm.get(("view", key))
        got = None
        if shortcuts:  # last frame's active set, else none (the unconstrained minimum), certified
            lo, hi = (warm[2], warm[3]) if warm is not None else (np.zeros(2 * _ROWS, bool),) * 2
            got = _active_set_optimum(P, q, A2, l2, u2, lo, hi)
        if got is not None:
            self.stats["reused_active_set"] += 1
            xi, y, lo, hi = got[0], warm[1] if warm is not None else np.zeros(2 * _ROWS), got[1], got[2]
        else:
            qp = self._osqp_in_view()
            qp.update(Px=P[_PX_ROWS, _PX_COLS], q=q, Ax=A2.ravel(order="F"), l=l2, u=u2)
            zf = reg.z_free[r]
            t0 = 1.0 / zf[2] if np.isfinite(zf[2]) and zf[2] > 1e-3 else 1.0
            start = warm[:2] if warm is not None else (np.array([zf[0] * t0, zf[1] * t0, t0]), np.zeros(2 * _ROWS))
            xi, y, lo, hi = self._exact(qp, start, P, q, A2, l2, u2)
        self._warm[("view", key)] = (xi.copy(), y, lo, hi)
        return np.array([xi[0], xi[1], 1.0]) / xi[2]

    def _osqp_in_view(self) -> osqp.OSQP:
        """The OSQP object of :meth:`_solve_region_in_view`: ``A`` dense ``(14, 3)``, all
        of its values updated per region."""
        if self._qp_view is None:
            P = sp.csc_matrix((np.ones(6), _PX_ROWS, np.array([0, 1, 3, 6])), shape=(3, 3))
            n = 2 * _ROWS
            A = sp.csc_matrix((np.ones(3 * n), np.tile(np.arange(n), 3), np.arange(0, 3 * n + 1, n)), shape=(n, 3))
            self._qp_view = osqp.OSQP()
            self._qp_view.setup(P, np.zeros(3), A, -np.ones(n), np.ones(n), verbose=False, polishing=False,
                                eps_abs=1e-7, eps_rel=1e-7, max_iter=4000, warm_starting=True, check_termination=5)
        return self._qp_view

    def _osqp(self, A: np.ndarray) -> osqp.OSQP:
        """The one OSQP object; its pattern never changes, only its values."""
        aspect = float(A[6, 2])
        if self._qp is None:
            P = sp.csc_matrix((np.ones(6), _PX_ROWS, np.array([0, 1, 3, 6])), shape=(3, 3))
            self._qp = osqp.OSQP()
            self._qp.setup(P, np.zeros(3), sp.csc_matrix(A), -np.ones(_ROWS), np.ones(_ROWS), verbose=False,
                           polishing=False, eps_abs=1e-6, eps_rel=1e-6, max_iter=4000, warm_starting=True,
                           check_termination=5)
            self._qp_aspect = aspect
        elif aspect != self._qp_aspect:
            self._qp.update(Ax=sp.csc_matrix(A).data)
            self._qp_aspect = aspect
        return self._qp

    def _nudge(self, sc: _Scene, reg: _Regions, r: int, z: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Snap onto the feasible set, and step off the open face ``w = w_{k+1}``.

        E_sz jumps across a size plane, and region k's quadratic holds on
        ``w < w_{k+1}`` only, so an optimum on that face is moved 1e-9 inside, where the
        energy is the region's own. With ``plane_margin`` it is moved that fraction of
        the width inside instead. The frame and the objects always win.
        """
        x, y, w = (float(v) for v in z)
        l, u = reg.l[r], reg.u[r]
        w = min(max(w, l[2]), u[2])
        top = reg.wp[reg.idx[r, 2] + 1]
        R = sc.aspect
        x0, y0, x1, y1 = sc.bbox
        ax, ay, bx, by = sc.rects[reg.rect[r]]  # the frame, or what leaving objects out leaves of it
        # the margin inside the face if the objects allow it, else just inside, else w
        cands = [top * (1.0 - margin) - 1e-9] if margin > 0 else []
        cands = [c for c in cands + [top - 1e-9] if w >= c - 1e-12] or [w]
        for cand in (*cands, w):
            x_lo, x_hi = max(ax, x1 - cand, l[0] - cand / 2), min(x0, bx - cand, u[0] - cand / 2)
            y_lo, y_hi = max(ay, y1 - R * cand, l[1] - R * cand / 2), min(y0, by - R * cand, u[1] - R * cand / 2)
            if x_lo <= x_hi + _FEAS_TOL and y_lo <= y_hi + _FEAS_TOL:
                w = cand
                break
        x = min(max(x, max(ax, x1 - w, l[0] - w / 2)), min(x0, bx - w, u[0] - w / 2))
        y = min(max(y, max(ay, y1 - R * w, l[1] - R * w / 2)), min(y0, by - R * w, u[1] - R * w / 2))
        x = min(max(x, max(ax, x1 - w)), min(x0, bx - w))
        y = min(max(y, max(ay, y1 - R * w)), min(y0, by - R * w))
        return np.array([x, y, w])


def optimal_crop(elements: Elements, *, config: CropConfig | None = None) -> CropResult:
    """One-shot crop: a new :class:`CropSolver` on one frame's elements."""
    return CropSolver(config).update(elements)
