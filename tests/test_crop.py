"""The crop operator (§5) against independent references: brute force, analytic cases,
invariances and the partition logic."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from reference_energy import feasible_ranges, reference_energy
from scipy.optimize import minimize

from engine import CropConfig, CropSolver, Elements, FeatureLine, SalientObject, crop_energy, optimal_crop
from engine.crop import crop_regions, crop_scene
from engine.synthetic import jitter_elements, random_elements


# ----------------------------------------------------------------------------------
# Brute force
# ----------------------------------------------------------------------------------
def _brute_force(el: Elements, R: float, min_scale: float, *, n_w=28, n_xy=22, starts=3) -> float:
    """Least energy found by a dense (x, y, w) grid over the feasible set, then polished
    by Nelder–Mead from the best grid points (in a box parametrisation of that set)."""
    w_lo, w_max, xr, yr = feasible_ranges(el, R, min_scale)
    ws = np.linspace(w_lo, w_max, n_w)
    # the size term jumps at w12/w23: sample both sides of every plane in range
    F1, F2, F3 = 0.1, 0.56, 0.82
    planes = [math.sqrt(2 * o.area / (R * (a + b))) for o in el.objects for a, b in ((F1, F2), (F2, F3))]
    extra = [p + d for p in planes for d in (-1e-7, 1e-7) if w_lo <= p + d <= w_max]
    ws = np.concatenate([ws, extra])
    t = np.linspace(0.0, 1.0, n_xy)
    W3, U3, V3 = np.meshgrid(ws, t, t, indexing="ij")
    xlo, xhi = xr(W3)
    ylo, yhi = yr(W3)
    X = xlo + U3 * (xhi - xlo)
    Y = ylo + V3 * (yhi - ylo)
    E = reference_energy(el, X, Y, W3, R)
    best = float(E.min())

    def f(p):
        tw, u, v = np.clip(p, 0.0, 1.0)
        w = w_lo + tw * (w_max - w_lo)
        a, b = xr(w)
        c, d = yr(w)
        return float(reference_energy(el, a + u * (b - a), c + v * (d - c), w, R))

    span = max(w_max - w_lo, 1e-12)
    for flat in np.argsort(E, axis=None)[:starts]:
        i, j, k = np.unravel_index(flat, E.shape)
        p0 = np.array([(ws[i] - w_lo) / span, t[j], t[k]])
        res = minimize(f, p0, method="Nelder-Mead",
                       options=dict(xatol=1e-9, fatol=1e-12, maxiter=600, initial_simplex=None))
        best = min(best, float(res.fun))
    return best


def _assert_feasible(el: Elements, win, R: float, min_scale: float, tol=1e-6):
    W, H = el.width, el.height
    assert win.x >= -tol and win.y >= -tol, win
    assert win.x + win.w <= W + tol and win.y + win.h <= H + tol, win
    assert win.h == pytest.approx(R * win.w, rel=1e-12)
    assert win.w >= min_scale * min(W, H / R) - tol
    for o in el.objects:
        x0, y0, x1, y1 = o.bbox
        assert win.x <= x0 + tol and win.y <= y0 + tol and win.x + win.w >= x1 - tol and win.y + win.h >= y1 - tol


def _check_case(el: Elements, config: CropConfig, ms: float, gaps: list):
    R = (config.aspect_wh[1] / config.aspect_wh[0]) if config.aspect_wh else el.height / el.width
    res = CropSolver(config).update(el)
    assert res.ok, res.reason
    _assert_feasible(el, res.window, R, ms)
    ref = float(reference_energy(el, res.window.x, res.window.y, res.window.w, R))
    assert res.energy == pytest.approx(ref, rel=1e-7, abs=1e-9)
    brute = _brute_force(el, R, ms)
    scale = max(el.width, el.height) ** 2
    assert brute >= res.energy * (1 - 1e-4) - 1e-12 * scale, (brute, res.energy, el.to_dict())
    gaps.append((brute - res.energy) / max(res.energy, 1e-12))
    # alternatives: feasible, exact, ranked, distinct
    energies = [res.energy]
    wins = [res.window]
    for alt in res.alternatives:
        _assert_feasible(el, alt.window, R, ms)
        assert alt.energy == pytest.approx(float(reference_energy(el, alt.window.x, alt.window.y, alt.window.w, R)),
                                           rel=1e-7, abs=1e-9)
        assert all(alt.window.iou(w) < config.distinct_iou for w in wins)
        energies.append(alt.energy)
        wins.append(alt.window)
    assert energies == sorted(energies)


@pytest.mark.slow
@pytest.mark.parametrize("shape_group", ["landscape", "portrait", "square"])
def test_operator_never_beaten_by_brute_force(shape_group):
    """300 seeded random element sets (100 per frame shape): 1–4 objects as boxes and
    polygons with saliency 0.3–1, 0–3 lines of every kind, min_scale 0.3–0.7."""
    sizes = {"landscape": [(640, 480), (800, 450)], "portrait": [(480, 640), (450, 800)],
             "square": [(500, 500)]}[shape_group]
    rng = np.random.RandomState({"landscape": 2376609660, "portrait": 7, "square": 11}[shape_group])
    gaps: list[float] = []
    kinds = {"horizontal": 0, "vertical": 0, "diagonal": 0}
    shapes = {"bbox": 0, "polygon": 0}
    for case in range(100):
        el = random_elements(rng, size_wh=sizes[case % len(sizes)])
        for ln in el.lines:
            kinds[ln.kind.value] += 1
        for o in el.objects:
            shapes[o.shape] += 1
        _check_case(el, CropConfig(exclusion=None, shortcuts=case % 2 == 0), el.min_scale, gaps)
    # the generator really covered every kind of element
    assert min(kinds.values()) > 10 and min(shapes.values()) > 30, (kinds, shapes)
    # and the search is a real search: it gets close to the optimum in most cases
    assert np.mean(np.array(gaps) < 1e-2) > 0.9, np.quantile(gaps, [0.5, 0.9])


@pytest.mark.slow
@pytest.mark.parametrize("aspect", [(1, 1), (4, 5), (16, 9)])
def test_target_aspect_never_beaten_by_brute_force(aspect):
    rng = np.random.RandomState(101 + aspect[0])
    gaps: list[float] = []
    done = 0
    while done < 20:
        el = random_elements(rng)
        cfg = CropConfig(exclusion=None, aspect_wh=aspect)
        R = aspect[1] / aspect[0]
        w_lo, w_max, _, _ = feasible_ranges(el, R, el.min_scale)
        if w_lo > w_max:  # the objects do not fit this aspect: covered elsewhere
            continue
        _check_case(el, cfg, el.min_scale, gaps)
        done += 1


def test_flag_min_scale_overrides_file():
    el = random_elements(np.random.RandomState(5), n_objects=1, n_lines=0, min_scale=0.9)
    gaps: list[float] = []
    _check_case(el, CropConfig(exclusion=None, min_scale=0.3), 0.3, gaps)
    res = optimal_crop(el, config=CropConfig(exclusion=None))
    assert res.window.w >= 0.9 * min(el.width, el.height / (el.height / el.width)) - 1e-6


# ----------------------------------------------------------------------------------
# Analytic cases
# ----------------------------------------------------------------------------------
def test_single_object_lands_on_a_power_point_when_free():
    """One small object and nothing else: a window exists that puts it exactly on a
    power point with the object's ideal size; the optimum must find energy close to 0."""
    W, H = 900, 600
    o = SalientObject.from_bbox((440, 290, 460, 310))  # A = 400, F1 = 0.1 -> w*h = 4000
    el = Elements(W, H, objects=(o,), min_scale=0.05)
    res = optimal_crop(el, config=CropConfig(exclusion=None))
    # the size term wants w = sqrt(400 / (R * 0.1)) = 77.5 px; placing the object on a
    # power point of that window and the mass centre... the balance term pulls to the
    # centre, so the optimum trades them: check against the closed form of that trade
    R = H / W
    w_s = math.sqrt(400 / (R * 0.1))
    # with cx fixed, E(x, y, w) = .1 (|c - x - w/3|^2 + ...) + .03 |c - x - w/2|^2 + .01 (w - w_s)^2
    # minimised over x, y for fixed w: each axis gives .1*.03/(.13) * (w/6)^2 (resp. (R w / 6)^2)
    k = 0.1 * 0.03 / 0.13
    ew = lambda w: k * (w / 6) ** 2 * (1 + R * R) + 0.01 * (w - w_s) ** 2  # noqa: E731
    wopt = 0.01 * w_s / (0.01 + k * (1 + R * R) / 36)
    assert res.window.w == pytest.approx(wopt, rel=1e-6)
    assert res.energy == pytest.approx(ew(wopt), rel=1e-6)


def test_horizontal_line_goes_to_a_thirds_line():
    """A lone horizon: the window can put it on a thirds line exactly (energy 0)."""
    el = Elements(600, 400, lines=(FeatureLine.from_points((0, 150), (600, 150)),), min_scale=0.5)
    res = optimal_crop(el, config=CropConfig(exclusion=None))
    y3 = (res.window.y + res.window.h / 3, res.window.y + 2 * res.window.h / 3)
    assert min(abs(150 - y) for y in y3) < 1e-6
    assert res.energy == pytest.approx(0.0, abs=1e-9)


def test_diagonal_line_goes_to_its_diagonal():
    el = Elements(800, 600, lines=(FeatureLine.from_points((100, 100), (500, 400)),), min_scale=0.5)
    res = optimal_crop(el, config=CropConfig(exclusion=None))
    assert res.energy == pytest.approx(0.0, abs=1e-9)
    # the line's midpoint lies on the window's main diagonal
    x, y, w, h = res.window.x, res.window.y, res.window.w, res.window.h
    mx, my = 300, 250
    assert (mx - x) * h - (my - y) * w == pytest.approx(0.0, abs=1e-6)


# ----------------------------------------------------------------------------------
# Degenerate cases
# ----------------------------------------------------------------------------------
def test_no_elements_gives_full_frame_with_reason():
    res = optimal_crop(Elements(640, 480), config=CropConfig(exclusion=None))
    assert (res.window.x, res.window.y, res.window.w, res.window.h) == (0, 0, 640, 480)
    assert res.reason and "no visual elements" in res.reason


def test_no_elements_other_aspect_is_largest_centred_window():
    res = optimal_crop(Elements(640, 480), config=CropConfig(exclusion=None, aspect_wh=(1, 1)))
    assert (res.window.x, res.window.y, res.window.w, res.window.h) == (80, 0, 480, 480)


def test_objects_too_large_for_min_scale_give_smallest_feasible_window():
    """The bbox needs a window wider than min_scale allows for: the smallest feasible
    window is the one at the bbox's width, and nothing infeasible comes back."""
    el = Elements(640, 480, objects=(SalientObject.from_bbox((20, 30, 600, 450)),), min_scale=0.3)
    res = optimal_crop(el, config=CropConfig(exclusion=None))
    assert res.ok
    _assert_feasible(el, res.window, 0.75, 0.3)
    assert res.window.w >= 580 - 1e-9
    brute = _brute_force(el, 0.75, 0.3)
    assert brute >= res.energy * (1 - 1e-4)


def test_objects_that_fit_no_window_of_the_aspect():
    el = Elements(640, 480, objects=(SalientObject.from_bbox((10, 100, 630, 200)),))
    res = optimal_crop(el, config=CropConfig(exclusion=None, aspect_wh=(1, 1)))
    assert not res.ok and "do not fit" in res.reason
    assert res.window.w == res.window.h == 480
    assert 0 <= res.window.x and res.window.x + res.window.w <= 640


def test_whole_frame_object_gives_whole_frame():
    el = Elements(640, 480, objects=(SalientObject.from_bbox((0, 0, 640, 480)),))
    res = optimal_crop(el, config=CropConfig(exclusion=None))
    assert res.window.x == pytest.approx(0, abs=1e-9) and res.window.w == pytest.approx(640, abs=1e-9)


# ----------------------------------------------------------------------------------
# Invariances and the streaming solver
# ----------------------------------------------------------------------------------
def _mirror(el: Elements) -> Elements:
    W = el.width
    objs = []
    for o in el.objects:
        if o.shape == "polygon":
            p = o.polygon.copy()
            p[:, 0] = W - p[:, 0]
            objs.append(SalientObject.from_polygon(p[::-1], o.saliency))
        else:
            x0, y0, x1, y1 = o.bbox
            objs.append(SalientObject.from_bbox((W - x1, y0, W - x0, y1), o.saliency))
    lines = [FeatureLine.from_points((W - ln.p0[0], ln.p0[1]), (W - ln.p1[0], ln.p1[1]), ln.saliency)
             for ln in el.lines]
    return Elements(W, el.height, objects=tuple(objs), lines=tuple(lines), min_scale=el.min_scale)


def test_mirroring_the_frame_mirrors_the_optimum():
    rng = np.random.RandomState(3)
    for _ in range(40):
        el = random_elements(rng)
        a, b = optimal_crop(el, config=CropConfig(exclusion=None)), optimal_crop(_mirror(el), config=CropConfig(exclusion=None))
        assert b.energy == pytest.approx(a.energy, rel=1e-6, abs=1e-9)
        # the mirrored window scores the same energy on the mirrored elements
        mw = (el.width - a.window.x - a.window.w, a.window.y, a.window.w)
        assert crop_energy(_mirror(el), mw, config=CropConfig(exclusion=None)) == pytest.approx(a.energy, rel=1e-6, abs=1e-9)


@pytest.mark.slow
def test_warm_stream_matches_fresh_solver():
    """A stream of element sets, each moved a few pixels: the reused solver (warm starts,
    last region first, pruning, reused active sets) returns the same optimum as a fresh
    one every frame, and so does a solver that sends every region to OSQP."""
    rng = np.random.RandomState(17)
    for _ in range(6):
        el = random_elements(rng, n_objects=4, n_lines=2)
        warm = CropSolver(CropConfig(exclusion=None, top_k=2))
        warm.update(el)
        for _ in range(15):
            el = jitter_elements(el, rng, pixels=2.0)
            a = warm.update(el)
            b = CropSolver(CropConfig(exclusion=None, top_k=2)).update(el)
            c = CropSolver(CropConfig(exclusion=None, top_k=2, shortcuts=False)).update(el)
            assert a.energy == pytest.approx(b.energy, rel=1e-9, abs=1e-12)
            assert c.energy == pytest.approx(b.energy, rel=1e-9, abs=1e-12)
            assert [x.energy for x in a.alternatives] == pytest.approx([x.energy for x in b.alternatives], rel=1e-9)
            assert c.stats["closed_form"] == 0 and c.stats["reused_active_set"] == 0


def test_osqp_warm_start_cuts_iterations():
    """With every region sent to OSQP, the one reused solver warm-started from each
    region's last solution needs fewer iterations per QP than fresh solvers do."""
    rng = np.random.RandomState(29)
    warm_iters = cold_iters = warm_qps = cold_qps = 0
    for _ in range(5):
        el = random_elements(rng, n_objects=4, n_lines=1)
        warm = CropSolver(CropConfig(exclusion=None, top_k=0, shortcuts=False))
        warm.update(el)
        for _ in range(15):
            el = jitter_elements(el, rng, pixels=1.0)
            a = warm.update(el)
            b = CropSolver(CropConfig(exclusion=None, top_k=0, shortcuts=False)).update(el)
            warm_iters += a.stats["qp_iters"]
            warm_qps += a.stats["qp"]
            cold_iters += b.stats["qp_iters"]
            cold_qps += b.stats["qp"]
    assert warm_qps > 20 and cold_qps > 20
    assert warm_iters / warm_qps < 0.75 * cold_iters / cold_qps, (warm_iters / warm_qps, cold_iters / cold_qps)


def test_user_window_scored_like_the_reference():
    rng = np.random.RandomState(23)
    for _ in range(30):
        el = random_elements(rng)
        R = el.height / el.width
        w = rng.uniform(0.3, 1.0) * el.width
        x = rng.uniform(0, el.width - w)
        y = rng.uniform(0, el.height - R * w)
        assert crop_energy(el, (x, y, w), config=CropConfig(exclusion=None)) == pytest.approx(float(reference_energy(el, x, y, w, R)), rel=1e-9)


def test_energy_rejects_bad_windows():
    el = random_elements(np.random.RandomState(1))
    for bad in [(0, 0, -5), (0, 0, float("nan")), (1, 2)]:
        with pytest.raises(ValueError):
            crop_energy(el, bad)


# ----------------------------------------------------------------------------------
# Partition logic (eq. 6), property-based
# ----------------------------------------------------------------------------------
@pytest.mark.slow
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), t=st.tuples(*[st.floats(0, 1)] * 3),
       aspect=st.sampled_from([None, (1, 1), (4, 5), (16, 9)]))
def test_every_feasible_window_lies_in_an_assembled_region_with_its_energy(seed, t, aspect):
    """Take any feasible window: the region of eq. 6 that holds it must be among the
    non-empty regions, its quadratic must equal the reference energy there, and its
    lower bound must not exceed it."""
    rng = np.random.RandomState(seed)
    el = random_elements(rng)
    cfg = CropConfig(exclusion=None, aspect_wh=aspect)
    sc = crop_scene(el, cfg)
    R = sc.aspect
    w_lo, w_max, xr, yr = feasible_ranges(el, R, el.min_scale)
    if w_lo > w_max:
        return
    w = w_lo + t[0] * (w_max - w_lo)
    (a, b), (c, d) = xr(w), yr(w)
    x, y = a + t[1] * (b - a), c + t[2] * (d - c)
    reg = crop_regions(sc)
    s = sc.scale
    z = np.array([x, y, w]) / s
    i = np.searchsorted(reg.xp, z[0] + z[2] / 2, side="right") - 1
    j = np.searchsorted(reg.yp, z[1] + R * z[2] / 2, side="right") - 1
    k = np.searchsorted(reg.wp, z[2], side="right") - 1
    hits = np.flatnonzero((reg.idx == [i, j, k]).all(1))
    if len(hits) == 0:
        # only possible when the window sits exactly on a plane of a zero-width interval
        pytest.fail(f"feasible window {(x, y, w)} in region {(i, j, k)} that was judged empty")
    f = hits[0]
    e = float(z @ reg.G[f] @ z + 2 * reg.b[f] @ z + reg.k[f]) * s * s
    ref = float(reference_energy(el, x, y, w, R))
    assert e == pytest.approx(ref, rel=1e-9, abs=1e-9)
    assert reg.lower[f] * s * s <= e + 1e-9 * max(1.0, abs(e))


@settings(max_examples=200, deadline=None)
@given(vals=st.lists(st.floats(0, 1), min_size=1, max_size=8), c=st.floats(-0.1, 1.1))
def test_axis_assignment_matches_the_nearest_rule(vals, c):
    """In the x-interval holding a centre c, an element is on the right power point
    exactly when it is right of c (ties go either way: both distances are equal)."""
    from engine.crop import axis_parts

    v = np.array(vals)
    planes, after, *_ = axis_parts(v, np.ones_like(v), 0, 0.75)
    i = np.searchsorted(planes, c, side="right") - 1
    for e in range(len(v)):
        if v[e] != c:
            assert after[i, e] == (v[e] > c)


@pytest.mark.slow
def test_warm_solver_does_not_reuse_an_equality_that_no_longer_holds():
    """An object that fills the frame and touches one of its edges makes a bound of the
    window an equality (e.g. ``y + h`` both at least the object's bottom and at most the
    frame's); a frame later the object is a pixel or two off the edge and that row is
    an interval. The active set kept from the first frame pinned the row to one end,
    which was wrong (regression, found on the astronaut clip): a warm solver fed such a
    stream must agree with a cold one on every frame."""
    rng = np.random.RandomState(0)
    checked = 0
    for _ in range(60):
        warm = CropSolver(CropConfig(exclusion=None, top_k=2))
        base = np.array([rng.uniform(0, 4), rng.uniform(0, 4), rng.uniform(636, 640), rng.uniform(476, 480)])
        notch = rng.uniform(0.1, 0.45, 2)
        for _ in range(6):
            x0, y0, x1, y1 = b = np.clip(base + rng.uniform(-1.5, 1.5, 4), 0, [640, 480, 640, 480])
            side = rng.randint(4)
            if rng.rand() < 0.5:  # touching that side of the frame
                b[side] = (0, 0, 640, 480)[side]
                x0, y0, x1, y1 = b
            # the box with a corner notched out, so that the centroid is off its centre
            nx, ny = x0 + notch[0] * (x1 - x0), y0 + notch[1] * (y1 - y0)
            poly = [(x0, y0), (nx, y0), (nx, ny), (x1, ny), (x1, y1), (x0, y1)]
            el = Elements(640, 480, objects=(SalientObject.from_polygon(poly, 0.95),))
            a, cold = warm.update(el), CropSolver(CropConfig(exclusion=None, top_k=2)).update(el)
            assert a.energy == pytest.approx(cold.energy, rel=1e-9, abs=1e-9)
            checked += 1
    assert checked == 360


def test_the_crop_holds_a_face_with_its_head_and_shoulders():
    """A face's estimated head and shoulders (engine.warp_inputs.head_and_shoulders) must
    fit the window, not only the face box: the crop never cuts a person at the neck."""
    from engine.crop import CropSolver
    from engine.elements import Elements, SalientObject
    from engine.warp_inputs import head_and_shoulders

    face = (280, 100, 360, 200)
    plain = Elements(640, 480, objects=(SalientObject.from_bbox(face, 1.0),))
    marked = Elements(640, 480, objects=(SalientObject.from_bbox(face, 1.0, extra={"face": True,
                                                                                   "face_box": list(face)}),))
    hs = head_and_shoulders(face, (640, 480))
    w0 = CropSolver(CropConfig(exclusion=None)).update(plain).window
    w1 = CropSolver(CropConfig(exclusion=None)).update(marked).window
    inside = lambda w: (w.x <= hs[:, 0].min() + 1e-6 and w.y <= hs[:, 1].min() + 1e-6  # noqa: E731
                        and w.x + w.w >= hs[:, 0].max() - 1e-6 and w.y + w.h >= hs[:, 1].max() - 1e-6)
    assert inside(w1)
    assert not inside(w0)  # the face alone lets the window cut the shoulders


def test_the_crop_of_the_cameraman_holds_the_top_of_his_head():
    """The cameraman's face is turned, so YuNet's box is short and his crown lies 0.75 of
    it above the box. The crop of the detected elements holds his head up to the crown,
    as hand-marked in sample_frames/labels.json (y = 63); with the head estimated 0.4 of
    the box above it (``HeadShouldersConfig.head_top`` before), the window began at y = 74
    and cut his hair."""
    import json

    import cv2

    from conftest import SAMPLES
    from engine import ElementDetector

    top = json.loads((SAMPLES / "labels.json").read_text())["pictures"]["sample_frames/cameraman.png"]
    crown = top["subjects"][0]["box"][1]
    el = ElementDetector().detect(cv2.imread(str(SAMPLES / "cameraman.png"))).elements
    if not any(o.extra.get("face") for o in el.objects):
        pytest.skip("no face found here (the cascades, not YuNet)")
    win = CropSolver().update(el).window
    assert win.y <= crown + 1.0, (win, crown)


def test_a_crop_held_at_the_full_frame_by_its_objects_says_so():
    """A window of 95 % of the frame or more is no crop: when the objects it keeps leave no
    smaller window, ``reason`` names them and the share the least window needs (worked out
    here from the boxes); a small object gives no reason."""
    W, H = 640, 480
    wide = Elements(W, H, objects=(SalientObject.from_bbox((5, 100, 635, 300), 1.0),))
    res = CropSolver().update(wide)
    need = (630 / 640) ** 2  # the box's width sets the least window of the frame's aspect
    assert res.ok and res.window.w * res.window.h >= 0.95 * W * H
    assert res.reason is not None and res.reason.startswith("object 0 spans the frame")
    assert f"no window under {need:.0%} of it holds it whole" in res.reason

    corners = Elements(W, H, objects=(SalientObject.from_bbox((2, 2, 60, 60), 1.0),
                                      SalientObject.from_bbox((580, 420, 638, 478), 1.0)))
    kept_all = CropSolver(CropConfig(exclusion=None)).update(corners)
    assert kept_all.reason is not None and kept_all.reason.startswith("objects 0 and 1 span the frame")
    assert "leaving some of them out" not in kept_all.reason  # the paper's crop may not leave any out

    small = Elements(W, H, objects=(SalientObject.from_bbox((300, 200, 340, 240), 1.0),))
    assert CropSolver().update(small).reason is None


# ----------------------------------------------------------------------------------
# Windows scored as the pictures they make (CropConfig.view_width)
# ----------------------------------------------------------------------------------
def _scaled_copy(el: Elements, k: float) -> Elements:
    """The same picture ``k`` times larger: every element and the frame scaled."""
    objects = tuple(SalientObject.from_bbox(tuple(k * v for v in o.bbox), o.saliency) for o in el.objects)
    lines = tuple(FeatureLine.from_points(tuple(k * v for v in ln.p0), tuple(k * v for v in ln.p1), ln.saliency)
                  for ln in el.lines)
    return Elements(k * el.width, k * el.height, objects=objects, lines=lines)


def test_view_width_scores_a_zoomed_copy_alike():
    """Eq. 5 in pixels grows with the square of the picture's size; seen at a fixed width
    the same composition scores the same at any size (and the scaled energy is eq. 5's
    times (view_width / w)², by the independent reference)."""
    rng = np.random.RandomState(3)
    for _ in range(20):
        el = random_elements(rng)
        el = Elements(el.width, el.height, objects=tuple(SalientObject.from_bbox(o.bbox, o.saliency)
                                                         for o in el.objects), lines=el.lines)
        R = el.height / el.width
        w = rng.uniform(0.6, 1.0) * el.width
        win = (rng.uniform(0, el.width - w), rng.uniform(0, el.height - R * w), w, R * w)
        big, bwin = _scaled_copy(el, 2.5), tuple(2.5 * v for v in win)
        plain, view = CropConfig(exclusion=None), CropConfig(exclusion=None, view_width=640.0)
        assert crop_energy(big, bwin, config=plain) == pytest.approx(6.25 * crop_energy(el, win, config=plain), rel=1e-9)
        assert crop_energy(big, bwin, config=view) == pytest.approx(crop_energy(el, win, config=view), rel=1e-9)
        ref = float(reference_energy(el, win[0], win[1], win[2], R)) * (640.0 / w) ** 2
        assert crop_energy(el, win, config=view) == pytest.approx(ref, rel=1e-9)


@pytest.mark.slow
def test_view_width_optimum_never_beaten_by_brute_force(monkeypatch):
    """The optimum of E·(view_width / w)² against the brute force of the same scaled
    reference energy, on 30 seeded random element sets, with and without shortcuts and
    warm starts (the last 10 solved twice by one solver, as in a stream)."""
    import test_crop

    plain_ref = test_crop.reference_energy
    monkeypatch.setattr(test_crop, "reference_energy",
                        lambda el, X, Y, W, R: plain_ref(el, X, Y, W, R) * (640.0 / np.asarray(W)) ** 2)
    rng = np.random.RandomState(5)
    wider = 0
    solver = CropSolver(CropConfig(exclusion=None, view_width=640.0))
    for case in range(30):
        el = random_elements(rng)
        R = el.height / el.width
        cfg = CropConfig(exclusion=None, view_width=640.0, shortcuts=case % 2 == 0)
        res = (solver.update(el) and solver.update(el)) if case >= 20 else CropSolver(cfg).update(el)
        assert res.ok, res.reason
        _assert_feasible(el, res.window, R, el.min_scale)
        w = res.window
        assert res.energy == pytest.approx(plain_ref(el, w.x, w.y, w.w, R) * (640.0 / w.w) ** 2, rel=1e-7)
        brute = _brute_force(el, R, el.min_scale)
        assert brute >= res.energy * (1 - 1e-4), (case, brute, res.energy)
        wider += w.w > CropSolver(CropConfig(exclusion=None)).update(el).window.w * (1 + 1e-6)
    # not a copy of eq. 5's optimum: the scaled energy no longer favours small windows
    assert wider >= 10, wider
