"""The crop operator's limits (engine/crop.py): ``keep_margin``, ``max_scale``,
``plane_margin`` and the batched energy ``crop_energies``, against independent
references: a brute-force search of E_cr over the feasible set (written here from the
options' definitions, scored by tests/reference_energy.py) and size planes computed
here from the paper's definition."""

from __future__ import annotations

import math
from contextlib import nullcontext

import numpy as np
import pytest
from reference_energy import PEAKS, reference_energy
from scipy.optimize import minimize

from engine import CropConfig, CropSolver, CropWindow, Elements, SalientObject, crop_energy
from engine.crop import crop_energies
from engine.synthetic import FRAME_SIZES, jitter_elements, random_elements

F1, F2, F3 = CropConfig().size_peaks
assert (F1, F2, F3) == PEAKS  # the reference energy is written for the default peaks


# ----------------------------------------------------------------------------------
# References
# ----------------------------------------------------------------------------------
def _aspect(el: Elements, cfg: CropConfig) -> float:
    return cfg.aspect_wh[1] / cfg.aspect_wh[0] if cfg.aspect_wh else el.height / el.width


def _padded_box(el: Elements, keep_margin: float) -> tuple[float, float, float, float]:
    """The objects' union box grown by ``keep_margin`` of the long side, clipped to the frame."""
    b = np.array([o.bbox for o in el.objects])
    m = keep_margin * max(el.width, el.height)
    return (max(0.0, b[:, 0].min() - m), max(0.0, b[:, 1].min() - m),
            min(el.width, b[:, 2].max() + m), min(el.height, b[:, 3].max() + m))


def _size_planes(el: Elements, R: float) -> list[float]:
    """Widths at which an object's share of a window of aspect R (h = R·w) is the middle
    of two size peaks: A / (R w²) = (F1 + F2)/2 or (F2 + F3)/2."""
    return sorted(math.sqrt(o.area / (R * f)) for o in el.objects for f in ((F1 + F2) / 2, (F2 + F3) / 2))


class _Feasible:
    """The windows (x, y, w), h = R·w, that the options allow: inside the frame, holding
    the padded box, ``min(min_scale, max_scale)·w_max <= w <= max_scale·w_max``, and,
    with ``band`` > 0, w not in ``((1 − band)·p, p)`` for any size plane p."""

    def __init__(self, el, R, *, min_scale, max_scale=1.0, keep_margin=0.0, band=0.0):
        W, H = el.width, el.height
        self.el, self.R, self.W, self.H = el, R, W, H
        self.w_max = min(W, H / R)
        self.box = _padded_box(el, keep_margin)
        bx0, by0, bx1, by1 = self.box
        self.w_hi = max_scale * self.w_max
        self.w_lo = max(min(min_scale, max_scale) * self.w_max, bx1 - bx0, (by1 - by0) / R)
        self.bands = [((1 - band) * p, p) for p in _size_planes(el, R)] if band > 0 else []

    def xr(self, w):
        return np.maximum(0.0, self.box[2] - w), np.minimum(self.box[0], self.W - w)

    def yr(self, w):
        return np.maximum(0.0, self.box[3] - self.R * w), np.minimum(self.box[1], self.H - self.R * w)

    def allowed_w(self, w):
        """w, moved out of a band to the band's ends (its lower end when feasible)."""
        for lo, hi in self.bands:
            if lo < w < hi:
                return lo if lo >= self.w_lo else hi
        return w


def _brute_force(fs: _Feasible, *, n_w=36, n_xy=20, starts=4) -> float:
    """Least reference energy on a dense (x, y, w) grid of the feasible set, polished by
    Nelder–Mead from the best grid points (in a box parametrisation of that set)."""
    el, R = fs.el, fs.R
    ws = list(np.linspace(fs.w_lo, fs.w_hi, n_w))
    # E_sz jumps at the size planes: sample both sides of each, and the bands' ends
    ws += [p + d for p in _size_planes(el, R) for d in (-1e-7, 1e-7)]
    ws += [lo for lo, _ in fs.bands]
    ws = np.array(sorted({fs.allowed_w(w) for w in ws if fs.w_lo <= w <= fs.w_hi}))
    t = np.linspace(0.0, 1.0, n_xy)
    W3, U3, V3 = np.meshgrid(ws, t, t, indexing="ij")
    (xlo, xhi), (ylo, yhi) = fs.xr(W3), fs.yr(W3)
    E = reference_energy(el, xlo + U3 * (xhi - xlo), ylo + V3 * (yhi - ylo), W3, R)
    best = float(E.min())
    span = max(fs.w_hi - fs.w_lo, 1e-12)

    def f(p):
        tw, u, v = np.clip(p, 0.0, 1.0)
        w = fs.allowed_w(fs.w_lo + tw * span)
        (a, b), (c, d) = fs.xr(w), fs.yr(w)
        return float(reference_energy(el, a + u * (b - a), c + v * (d - c), w, R))

    for flat in np.argsort(E, axis=None)[:starts]:
        i, j, k = np.unravel_index(flat, E.shape)
        p0 = np.array([(ws[i] - fs.w_lo) / span, t[j], t[k]])
        res = minimize(f, p0, method="Nelder-Mead", options=dict(xatol=1e-9, fatol=1e-12, maxiter=500))
        best = min(best, float(res.fun))
    return best


def _assert_inside(win: CropWindow, fs: _Feasible, tol=1e-6):
    """The window is in the feasible set (the bands aside)."""
    assert win.h == pytest.approx(fs.R * win.w, rel=1e-12)
    assert win.x >= -tol and win.y >= -tol and win.x + win.w <= fs.W + tol and win.y + win.h <= fs.H + tol, win
    x0, y0, x1, y1 = fs.box
    assert win.x <= x0 + tol and win.y <= y0 + tol and win.x + win.w >= x1 - tol and win.y + win.h >= y1 - tol, (
        win, fs.box)
    assert fs.w_lo - tol <= win.w <= fs.w_hi + tol, (win.w, fs.w_lo, fs.w_hi)


def _check_optimal(el: Elements, cfg: CropConfig, fs: _Feasible, gaps: list | None = None):
    """The solver's answer is feasible, scored right, and never beaten by brute force;
    the brute force's relative excess goes to ``gaps``."""
    res = CropSolver(cfg).update(el)
    assert res.ok, res.reason
    _assert_inside(res.window, fs)
    for alt in res.alternatives:
        _assert_inside(alt.window, fs)
    win = res.window
    assert res.energy == pytest.approx(float(reference_energy(el, win.x, win.y, win.w, fs.R)), rel=1e-7, abs=1e-9)
    brute = _brute_force(fs)
    scale = max(el.width, el.height) ** 2
    assert brute >= res.energy * (1 - 1e-4) - 1e-12 * scale, (brute, res.energy, cfg, el.to_dict())
    if gaps is not None:
        gaps.append((brute - res.energy) / max(res.energy, 1e-12))
    return res, brute


def _big_subject_scene(rng: np.random.RandomState, size_wh=None) -> Elements:
    """random_elements plus one large box (a quarter to 45% of each side), so that its
    size planes fall among the windows the crop can take."""
    base = random_elements(rng, size_wh=size_wh, n_objects=rng.randint(0, 3), min_scale=float(rng.uniform(0.3, 0.6)))
    W, H = base.width, base.height
    bw, bh = rng.uniform(0.25, 0.45) * W, rng.uniform(0.25, 0.45) * H
    cx = rng.uniform(bw / 2 + 0.05 * W, W - bw / 2 - 0.05 * W)
    cy = rng.uniform(bh / 2 + 0.05 * H, H - bh / 2 - 0.05 * H)
    big = SalientObject.from_bbox((cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2), float(rng.uniform(0.5, 1.0)))
    return Elements(W, H, objects=(big,) + base.objects, lines=base.lines, min_scale=base.min_scale)


# ----------------------------------------------------------------------------------
# crop_energies
# ----------------------------------------------------------------------------------
@pytest.mark.parametrize("aspect", [None, (1, 1), (16, 9)])
def test_crop_energies_is_crop_energy_of_each_window(aspect):
    """Windows of the target aspect and of others, in frames of every shape, with the
    default and with other weights and peaks: the batched energy is the one-window
    energy, and the reference's where the window has the default terms."""
    rng = np.random.RandomState(2376609660)
    other = dict(weights=(0.3, 0.05, 0.1, 0.02), size_peaks=(0.15, 0.5, 0.9))
    for case in range(20):
        el = random_elements(rng, size_wh=FRAME_SIZES[case % len(FRAME_SIZES)])
        W, H = el.width, el.height
        w = rng.uniform(0.2, 1.0, 12) * W
        h = np.where(np.arange(12) % 2 == 0, rng.uniform(0.2, 1.0, 12) * H, 0.0)
        for cfg in (CropConfig(exclusion=None, aspect_wh=aspect), CropConfig(exclusion=None, aspect_wh=aspect, **other)):
            R = _aspect(el, cfg)
            hh = np.where(h > 0, h, R * w)  # odd rows: of the target aspect
            x, y = rng.uniform(-0.1, 1.0, 12) * (W - w), rng.uniform(-0.1, 1.0, 12) * np.maximum(H - hh, 1.0)
            windows = np.stack([x, y, w, hh], 1)
            got = crop_energies(el, windows, config=cfg)
            assert got.shape == (12,)
            one = [crop_energy(el, tuple(row), config=cfg) for row in windows]
            np.testing.assert_allclose(got, one, rtol=1e-12, atol=1e-12)
            if cfg.weights == CropConfig().weights:
                odd = slice(1, None, 2)
                ref = reference_energy(el, x[odd], y[odd], w[odd], R)
                np.testing.assert_allclose(got[odd], ref, rtol=1e-9)
    # one window as a flat row, and no windows at all
    assert crop_energies(el, [10, 20, 300, 200]).shape == (1,)
    assert crop_energies(el, np.zeros((0, 4))).shape == (0,)


@pytest.mark.parametrize("windows", [
    [[0, 0, -5, 10]],  # negative width
    [[0, 0, 10, 0]],  # zero height
    [[0, 0, float("nan"), 10]],
    [[0, float("inf"), 10, 10]],
    [[0, 0, 10]],  # not four columns
])
def test_crop_energies_rejects_bad_windows(windows):
    el = random_elements(np.random.RandomState(1))
    with pytest.raises(ValueError):
        crop_energies(el, windows)


# ----------------------------------------------------------------------------------
# Invalid options
# ----------------------------------------------------------------------------------
@pytest.mark.parametrize("options, expectation", [
    (dict(keep_margin=0.0), nullcontext()),
    (dict(keep_margin=0.2), nullcontext()),
    (dict(keep_margin=-0.01), pytest.raises(ValueError, match="keep_margin")),
    (dict(keep_margin=0.5), pytest.raises(ValueError, match="keep_margin")),
    (dict(keep_margin=float("nan")), pytest.raises(ValueError, match="keep_margin")),
    (dict(keep_margin=float("inf")), pytest.raises(ValueError, match="keep_margin")),
    (dict(keep_margin="0.1"), pytest.raises(ValueError, match="keep_margin")),
    (dict(max_scale=1.0), nullcontext()),
    (dict(max_scale=0.05), nullcontext()),
    (dict(max_scale=0.0), pytest.raises(ValueError, match="max_scale")),
    (dict(max_scale=-0.5), pytest.raises(ValueError, match="max_scale")),
    (dict(max_scale=1.01), pytest.raises(ValueError, match="max_scale")),
    (dict(max_scale=float("nan")), pytest.raises(ValueError, match="max_scale")),
    (dict(max_scale=None), pytest.raises(ValueError, match="max_scale")),
    (dict(plane_margin=0.0), nullcontext()),
    (dict(plane_margin=0.49), nullcontext()),
    (dict(plane_margin=-1e-3), pytest.raises(ValueError, match="plane_margin")),
    (dict(plane_margin=0.5), pytest.raises(ValueError, match="plane_margin")),
    (dict(plane_margin=float("nan")), pytest.raises(ValueError, match="plane_margin")),
    (dict(plane_margin="0.1"), pytest.raises(ValueError, match="plane_margin")),
])
def test_invalid_limits_raise(options, expectation):
    with expectation:
        CropConfig(**options)


# ----------------------------------------------------------------------------------
# keep_margin
# ----------------------------------------------------------------------------------
@pytest.mark.slow
def test_keep_margin_holds_the_padded_box_and_is_never_beaten_by_brute_force():
    """Seeded scenes of every frame shape and three target aspects, objects anywhere
    (near the frame's sides too, where the margin is clipped): every window returned
    holds the union box grown by the margin, and a brute-force search of the windows
    that do finds nothing better."""
    rng = np.random.RandomState(2376609660)
    done = clipped = binding = 0
    gaps: list[float] = []
    while done < 18:
        el = random_elements(rng, size_wh=FRAME_SIZES[done % len(FRAME_SIZES)])
        if rng.rand() < 0.4:  # push an object onto a side: the margin is clipped there
            o = el.objects[0]
            x0, y0, x1, y1 = o.bbox
            dx = -x0 + rng.uniform(0, 3) if rng.rand() < 0.5 else el.width - x1 - rng.uniform(0, 3)
            moved = SalientObject.from_bbox((x0 + dx, y0, x1 + dx, y1), o.saliency)
            el = Elements(el.width, el.height, objects=(moved,) + el.objects[1:], lines=el.lines,
                          min_scale=el.min_scale)
        m = (0.02, 0.05, 0.1)[done % 3]
        cfg = CropConfig(exclusion=None, keep_margin=m, aspect_wh=[None, (1, 1), (16, 9)][(done // 3) % 3])
        R = _aspect(el, cfg)
        fs = _Feasible(el, R, min_scale=el.min_scale, keep_margin=m)
        if fs.w_lo > fs.w_hi:  # the padded box fits no window of this aspect
            res = CropSolver(cfg).update(el)
            assert not res.ok and "do not fit" in res.reason
            continue
        b = _padded_box(el, 0.0)
        clipped += fs.box != (b[0] - m * max(el.width, el.height), b[1] - m * max(el.width, el.height),
                              b[2] + m * max(el.width, el.height), b[3] + m * max(el.width, el.height))
        res, _ = _check_optimal(el, cfg, fs, gaps)
        # without the margin the set is larger: never worse, and better where it binds
        plain = CropSolver(CropConfig(exclusion=None, aspect_wh=cfg.aspect_wh)).update(el)
        assert plain.energy <= res.energy * (1 + 1e-9) + 1e-9
        binding += plain.energy < res.energy * (1 - 1e-6)
        done += 1
    assert clipped >= 3 and binding >= 6, (clipped, binding)
    assert np.mean(np.array(gaps) < 1e-2) > 0.8, np.round(gaps, 4)  # the search is a real search


# ----------------------------------------------------------------------------------
# max_scale
# ----------------------------------------------------------------------------------
@pytest.mark.slow
def test_max_scale_bounds_the_width_and_is_never_beaten_by_brute_force():
    """The window is at most max_scale of the widest window of the target aspect, and
    it is the optimum over the windows so bounded (brute force); the bound binds in
    most of these scenes (their unbounded optimum is wider)."""
    rng = np.random.RandomState(7)
    done = binding = 0
    gaps: list[float] = []
    while done < 18:
        el = random_elements(rng, size_wh=FRAME_SIZES[done % len(FRAME_SIZES)], min_scale=0.3)
        aspect = [None, (4, 5), (16, 9)][(done // 3) % 3]
        free = CropSolver(CropConfig(exclusion=None, aspect_wh=aspect)).update(el)
        R = _aspect(el, CropConfig(exclusion=None, aspect_wh=aspect))
        w_max = min(el.width, el.height / R)
        # a bound under the free optimum's width, most of the time
        ms = float(np.clip(free.window.w / w_max * rng.uniform(0.75, 1.05), 0.35, 1.0))
        cfg = CropConfig(exclusion=None, aspect_wh=aspect, max_scale=ms)
        fs = _Feasible(el, R, min_scale=el.min_scale, max_scale=ms)
        if fs.w_lo > fs.w_hi:
            continue
        res, _ = _check_optimal(el, cfg, fs, gaps)
        assert res.window.w <= ms * w_max * (1 + 1e-12)
        for alt in res.alternatives:
            assert alt.window.w <= ms * w_max * (1 + 1e-12)
        binding += free.window.w > ms * w_max + 1e-6
        assert res.energy >= free.energy * (1 - 1e-9) - 1e-9  # a subset can only cost
        done += 1
    assert binding >= 9, binding
    assert np.mean(np.array(gaps) < 1e-2) > 0.8, np.round(gaps, 4)


def test_max_scale_below_min_scale_gives_the_widest_allowed_window():
    """max_scale under min_scale leaves one width: max_scale · w_max (the bound wins)."""
    el = random_elements(np.random.RandomState(3), size_wh=(640, 480), n_objects=1, min_scale=0.8)
    box = _padded_box(el, 0.0)
    assert box[2] - box[0] < 0.5 * 640 and box[3] - box[1] < 0.5 * 480
    res = CropSolver(CropConfig(exclusion=None, max_scale=0.6)).update(el)
    assert res.ok
    assert res.window.w == pytest.approx(0.6 * 640, rel=1e-9)
    _check_optimal(el, CropConfig(exclusion=None, max_scale=0.6), _Feasible(el, 0.75, min_scale=0.8, max_scale=0.6))


def test_objects_wider_than_max_scale_allows_fail_softly():
    """A box no window under max_scale can hold: not ok, a reason, and the widest
    allowed window centred on the objects (the fallback), inside the frame."""
    el = Elements(640, 480, objects=(SalientObject.from_bbox((100, 100, 500, 300)),), min_scale=0.3)
    res = CropSolver(CropConfig(exclusion=None, max_scale=0.5)).update(el)
    assert not res.ok and "do not fit" in res.reason
    w = res.window
    assert w.w == pytest.approx(320) and w.h == pytest.approx(240)
    assert w.x >= 0 and w.y >= 0 and w.x + w.w <= 640 and w.y + w.h <= 480
    assert w.center == pytest.approx((300, 200))


@pytest.mark.slow
def test_all_limits_together_never_beaten_by_brute_force():
    """keep_margin, max_scale and a target aspect at once."""
    rng = np.random.RandomState(11)
    done = 0
    gaps: list[float] = []
    while done < 10:
        el = random_elements(rng, size_wh=FRAME_SIZES[done % len(FRAME_SIZES)], min_scale=0.3)
        cfg = CropConfig(exclusion=None, keep_margin=float(rng.uniform(0.01, 0.08)), max_scale=float(rng.uniform(0.6, 0.95)),
                         aspect_wh=[None, (1, 1), (3, 2)][done % 3])
        fs = _Feasible(el, _aspect(el, cfg), min_scale=0.3, max_scale=cfg.max_scale, keep_margin=cfg.keep_margin)
        if fs.w_lo > fs.w_hi:
            continue
        _check_optimal(el, cfg, fs, gaps)
        done += 1
    assert np.mean(np.array(gaps) < 1e-2) > 0.8, np.round(gaps, 4)


# ----------------------------------------------------------------------------------
# plane_margin
# ----------------------------------------------------------------------------------
def _on_plane_scenes(rng, n, margin):
    """Scenes whose exact optimum lies on a size plane (on its open face), where the
    objects leave room to step back by ``margin``: (elements, config, plane)."""
    out = []
    tries = 0
    while len(out) < n:
        tries += 1
        assert tries < 60 * n, "the generator rarely puts the optimum on a plane"
        el = _big_subject_scene(rng, size_wh=FRAME_SIZES[tries % len(FRAME_SIZES)])
        cfg = CropConfig(exclusion=None, aspect_wh=[None, (1, 1), (16, 9)][tries % 3])
        res = CropSolver(cfg).update(el)
        if not res.ok:
            continue
        R = _aspect(el, cfg)
        hit = [p for p in _size_planes(el, R) if abs(res.window.w - p) < 1e-6 * p]
        fs = _Feasible(el, R, min_scale=el.min_scale)
        if hit and (1 - margin) * hit[0] > fs.w_lo + 1e-6:
            out.append((el, cfg, hit[0]))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("margin", [0.03, 0.08])
def test_plane_margin_keeps_the_optimum_off_size_planes(margin):
    """Scenes whose exact optimum sits on a size plane (just inside its region, w a
    hair under the plane). With plane_margin the answer is not within the margin of any
    plane on the region's side (p − w >= margin·w, or w >= p), its energy is at least
    the exact optimum, and within 5% of the best window that keeps clear of the bands
    ((1 − margin)·p, p) (brute force)."""
    rng = np.random.RandomState(2376609660)
    moved = 0.0
    for el, cfg0, plane in _on_plane_scenes(rng, 10, margin):
        exact = CropSolver(cfg0).update(el)
        assert exact.window.w < plane  # the exact optimum is in the region under the plane
        cfg = CropConfig(exclusion=None, aspect_wh=cfg0.aspect_wh, plane_margin=margin)
        res = CropSolver(cfg).update(el)
        R = _aspect(el, cfg)
        fs = _Feasible(el, R, min_scale=el.min_scale, band=margin)
        _assert_inside(res.window, fs)
        w = res.window.w
        for p in _size_planes(el, R):
            assert w >= p or p - w >= margin * w * (1 - 1e-9), (w, p, margin)
        for alt in res.alternatives:
            for p in _size_planes(el, R):
                assert alt.window.w >= p or p - alt.window.w >= margin * alt.window.w * (1 - 1e-9)
        assert res.energy == pytest.approx(crop_energy(el, res.window, config=cfg), rel=1e-9)
        # no better than the exact optimum, and close to the best window that keeps
        # clear of the bands: the step costs what the margin must cost, little more
        # (the nudge moves w and clamps x, y; it does not re-solve the region)
        assert res.energy >= exact.energy * (1 - 1e-9)
        banded = _brute_force(fs)
        assert banded >= exact.energy * (1 - 1e-4)
        assert res.energy <= 1.05 * banded, (res.energy, banded, exact.energy)
        moved = max(moved, res.energy / exact.energy - 1)
    assert moved > 0.05  # the margin really moved the answers


def test_plane_margin_blocked_by_the_objects_stays_just_inside():
    """The box needs w >= 440 px; the plane w12 is at 462 px, so a step of 20% cannot
    be made. The answer should then be the exact optimum (just inside the plane), as
    with plane_margin = 0, not a window of twice its energy."""
    el = Elements(640, 480, objects=(SalientObject.from_bbox((100, 180, 540, 300)),), min_scale=0.3)
    w12 = math.sqrt(2 * 440 * 120 / (0.75 * (F1 + F2)))
    exact = CropSolver(CropConfig(exclusion=None)).update(el)
    assert exact.window.w == pytest.approx(w12, abs=1e-5) and exact.window.w < w12
    res = CropSolver(CropConfig(exclusion=None, plane_margin=0.2)).update(el)
    assert res.energy <= exact.energy * (1 + 1e-6)


# ----------------------------------------------------------------------------------
# The stateful solver across configs
# ----------------------------------------------------------------------------------
def test_warm_solver_fed_changing_limits_matches_cold_solvers():
    """One solver fed a stream (elements jittered every third frame) whose config
    changes every frame (keep_margin, max_scale, plane_margin, aspect, shortcuts) gives
    what a new solver gives on every frame: warm starts, reused active sets and the
    last frame's regions carry nothing wrong from one config to the next."""
    rng = np.random.RandomState(29)
    configs = [CropConfig(exclusion=None, top_k=2)]
    for _ in range(24):
        configs.append(CropConfig(exclusion=None, 
            top_k=2, keep_margin=float(rng.choice([0.0, 0.02, 0.06])), max_scale=float(rng.choice([1.0, 0.9, 0.7])),
            plane_margin=float(rng.choice([0.0, 0.05])), aspect_wh=[None, (1, 1), (16, 9)][rng.randint(3)],
            shortcuts=bool(rng.rand() < 0.8)))
    compared = reused = 0
    for stream in range(4):
        el = _big_subject_scene(rng) if stream % 2 else random_elements(rng, n_objects=3, n_lines=2)
        warm = CropSolver(CropConfig(exclusion=None))
        for i, cfg in enumerate(configs):
            if i % 3 == 0:
                el = jitter_elements(el, rng, pixels=2.0)
            a = warm.update(el, config=cfg)
            b = CropSolver(cfg).update(el)
            assert a.ok == b.ok and a.reason == b.reason
            assert a.energy == pytest.approx(b.energy, rel=1e-9, abs=1e-9), (stream, i, cfg)
            assert a.window.iou(b.window) > 1 - 1e-6, (a.window, b.window)
            assert [x.energy for x in a.alternatives] == pytest.approx([x.energy for x in b.alternatives], rel=1e-9)
            compared += a.ok
            reused += warm.stats.get("reused_active_set", 0)
    assert compared >= 60
    assert reused > 20  # the warm path was taken, not only cold solves
