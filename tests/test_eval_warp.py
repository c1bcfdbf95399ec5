"""The measurements of tools/eval_warp.py on cases whose answers are known exactly."""

import math
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from conftest import load_tool
from engine.distortion import distortion
from engine.elements import Elements, FeatureLine, SalientObject
from engine.types import CropWindow

ev = load_tool("eval_warp")


def _fan_mesh(W, H, centre_to):
    """Four corners and the centre, four triangles; the centre vertex goes to ``centre_to``."""
    S = np.array([[0, 0], [W, 0], [W, H], [0, H], [W / 2, H / 2]], float)
    U = S.copy()
    U[4] = centre_to
    T = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]])
    return SimpleNamespace(source_vertices=S, target_vertices=U, triangles=T)


@pytest.mark.parametrize("point, expected", [
    ((100, 50), 0.0),                        # on a power point
    ((200, 100), 0.0),
    ((150, 75), np.hypot(1 / 6, 1 / 6)),     # the centre
    ((0, 0), np.hypot(1 / 3, 1 / 3)),        # a corner
    ((100, 0), 1 / 3),                       # straight above a power point
])
def test_power_distance_in_frame_fractions(point, expected):
    assert ev.power_distance(point, (300, 150)) == pytest.approx(expected, abs=1e-12)


def test_to_source_maps_the_window_onto_i_s():
    win = CropWindow(100, 50, 200, 100)
    assert ev.to_source((100, 50), win, (400, 200)).tolist() == [0, 0]
    assert ev.to_source((300, 150), win, (400, 200)).tolist() == [400, 200]
    assert ev.to_source((200, 100), win, (400, 200)).tolist() == [200, 100]


def test_through_mesh_is_exact_for_an_affine_map():
    rng = np.random.RandomState(2376609660)
    xs, ys = np.meshgrid(np.linspace(0, 64, 5), np.linspace(0, 48, 4))
    S = np.stack([xs.ravel(), ys.ravel()], 1)
    T = []
    for r in range(3):
        for c in range(4):
            i = r * 5 + c
            T += [[i, i + 1, i + 6], [i, i + 6, i + 5]]
    A, b = np.array([[1.5, 0.2], [-0.1, 0.8]]), np.array([3.0, -2.0])
    pts = rng.uniform([0, 0], [64, 48], (50, 2))
    got = ev.through_mesh(pts, S, S @ A.T + b, np.array(T))
    np.testing.assert_allclose(got, pts @ A.T + b, atol=1e-9)


def test_most_salient_is_the_largest_saliency_times_area():
    small_bright = SalientObject.from_bbox((0, 0, 10, 10), 1.0)       # 100
    large_dim = SalientObject.from_bbox((20, 20, 40, 40), 0.3)        # 120
    el = Elements(64, 48, objects=(small_bright, large_dim))
    assert ev.most_salient(el) is large_dim
    assert ev.most_salient(Elements(64, 48)) is None


def test_composition_through_a_mesh_that_moves_the_centre_onto_a_power_point():
    W, H = 600, 300
    obj = SalientObject.from_bbox((280, 130, 320, 170))              # centred
    win = CropWindow(0, 0, W, H)                                      # the crop does nothing
    warp = _fan_mesh(W, H, (W / 3, H / 3))
    c = ev.composition(obj, win, (W, H), (W, H), (W, H), warp)
    assert c["d_in"] == pytest.approx(np.hypot(1 / 6, 1 / 6))
    assert c["ratio_crop"] == pytest.approx(1.0)
    assert c["ratio"] == pytest.approx(0.0, abs=1e-12)
    assert c["centroid_out"] == pytest.approx([W / 3, H / 3])
    assert c["in_crop"]


def test_composition_through_the_crop_window_and_a_retarget():
    # input 600x300; the window's centre is the object; I_S 600x300; output 300x300 uniform
    obj = SalientObject.from_bbox((190, 90, 210, 110))               # centroid (200, 100): on a power point
    win = CropWindow(100, 50, 200, 100)                               # (200, 100) is its centre
    S = np.array([[0, 0], [600, 0], [600, 300], [0, 300]], float)
    warp = SimpleNamespace(source_vertices=S, target_vertices=S * [0.5, 1.0],
                           triangles=np.array([[0, 1, 2], [0, 2, 3]]))
    c = ev.composition(obj, win, (600, 300), (600, 300), (300, 300), warp)
    assert c["d_in"] == pytest.approx(0.0)
    assert c["ratio"] is None and c["ratio_crop"] is None            # already on a power point: skipped
    assert c["centroid_s"] == pytest.approx([300, 150])
    assert c["centroid_out"] == pytest.approx([150, 150])
    assert c["d_crop"] == pytest.approx(np.hypot(1 / 6, 1 / 6))
    assert c["d_out"] == pytest.approx(np.hypot(1 / 6, 1 / 6))


def test_composition_without_a_warp_is_the_crop_alone():
    obj = SalientObject.from_bbox((20, 20, 40, 40))
    c = ev.composition(obj, CropWindow(10, 5, 100, 60), (200, 100), (200, 120), (160, 120), None)
    assert c["ratio"] == c["ratio_crop"] and c["d_out"] == c["d_crop"]
    assert not ev.composition(SalientObject.from_bbox((0, 0, 8, 4)), CropWindow(10, 5, 100, 60), (200, 100),
                              (200, 120), (160, 120))["in_crop"]


@pytest.mark.parametrize("k, scale, expected", [
    (2.0, (1.0, 1.0), 2.0),     # stretched 2x along x
    (2.0, (2.0, 1.0), 1.0),     # ... by the retarget scale only
    (1.0, (1.0, 1.0), 1.0),
])
def test_triangle_anisotropy_agrees_with_engine_distortion(k, scale, expected):
    S = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
    T = np.array([[0, 1, 2], [0, 2, 3]])
    a = ev.triangle_anisotropy(S, S * [k, 1.0], T, scale)
    np.testing.assert_allclose(a, expected)
    assert a.max() == pytest.approx(distortion(S, S * [k, 1.0], T, scale).max_anisotropy)


def test_object_anisotropy_is_the_objects_triangles_with_nothing_taken_out():
    """Four triangles, two of them an object's: the object's are stretched 1.5x along x,
    the others 2x; only the object's count, and a retarget scale is not taken out."""
    S = np.array([[0, 0], [10, 0], [10, 10], [0, 10], [20, 0], [20, 10]], float)
    T = np.array([[0, 1, 2], [0, 2, 3], [1, 4, 5], [1, 5, 2]])
    U = S.copy()
    U[:, 0] = np.where(S[:, 0] <= 10, 1.5 * S[:, 0], 15 + 2.0 * (S[:, 0] - 10))
    warp = SimpleNamespace(source_vertices=S, target_vertices=U, triangles=T, object_of=np.array([0, 0, -1, -1]))
    assert ev.object_anisotropy(warp) == pytest.approx(1.5)
    assert ev.object_anisotropy(SimpleNamespace(**dict(vars(warp), object_of=np.full(4, -1)))) is None


def test_retarget_lines_judge_squeezed_frames_and_objects_but_not_blends():
    ok = {"frames_in": 3, "frames_written": 3, "frames_squeezed": 0,
          "frames": [{"object_anisotropy": 1.01, "change": 1.0}, {"blend_object_anisotropy": 1.2}, {}]}
    assert ev.retarget_lines([ok])[0][2] is True  # a blend is reported, not judged
    assert ev.retarget_lines([dict(ok, frames_squeezed=1)])[0][2] is False
    stretched = dict(ok, frames=[{"object_anisotropy": 1.2}])
    assert ev.retarget_lines([stretched])[0][2] is False
    assert ev.retarget_lines([]) == []


def test_change_ratio():
    rng = np.random.RandomState(2376609660)
    a = rng.randint(0, 200, (48, 64, 3)).astype(np.uint8)
    b = np.clip(a.astype(int) + rng.randint(-20, 20, a.shape), 0, 255).astype(np.uint8)
    assert ev.change_ratio(a, b, a, b) == (pytest.approx(1.0), False)      # output = input
    assert ev.change_ratio(a, b, a, a) == (0.0, False)                     # frozen output
    assert ev.change_ratio(a, a, a, b) == (None, False)                    # the input did not move
    grey = np.full((48, 64), 100, np.uint8)
    r, resized = ev.change_ratio(a, b, np.full((40, 60), 100, np.uint8), grey)   # size changed, same picture
    assert resized and r == 0.0


def test_percentiles_ignore_missing_values():
    p = ev.percentiles([None, 1.0, 2.0, 3.0, float("nan")])
    assert p == {"n": 3, "p50": 2.0, "p95": pytest.approx(2.9), "max": 3.0}
    assert ev.percentiles([])["p95"] is None


def test_scale_elements_scales_every_shape():
    el = Elements(200, 100, objects=(SalientObject.from_bbox((20, 10, 60, 50), 0.5),
                                     SalientObject.from_polygon([(100, 10), (180, 10), (100, 90)])),
                  lines=(FeatureLine.from_points((0, 50), (200, 60)),), min_scale=0.5)
    half = ev.scale_elements(el, 0.5, (100, 50))
    assert half.size_wh == (100, 50) and half.min_scale == 0.5
    assert half.objects[0].bbox == (10, 5, 30, 25) and half.objects[0].saliency == 0.5
    assert half.objects[1].centroid == pytest.approx(np.multiply(el.objects[1].centroid, 0.5))
    assert half.lines[0].p1 == (100, 30)


def test_downscale_never_enlarges():
    img, k = ev.downscale(np.zeros((300, 400, 3), np.uint8))
    assert k == 1.0 and img.shape == (300, 400, 3)
    img, k = ev.downscale(np.zeros((800, 1280, 3), np.uint8))
    assert img.shape == (400, 640, 3) and k == 0.5


@pytest.mark.parametrize("k", range(6))
def test_clip_pans_stay_inside_the_photo(k):
    for PW, PH in ((1280, 800), (751, 563), (512, 512)):
        for x, y, w in ev.clip_pan((PW, PH), k, 2376609660):
            assert x >= 0 and y >= 0 and x + w <= PW and y + 0.75 * w <= PH


def test_warp_state_reads_a_string_or_a_dict():
    assert ev.warp_state({"warp": "computed"}) == ("computed", None)
    assert ev.warp_state({"warp": {"state": "warm", "fallback": "too stretched"}}) == ("warm", "too stretched")
    assert ev.warp_state({}) == (None, None)


def test_acceptance_flags():
    good = {"recomposed": True, "distortion": {"max_anisotropy": 1.2, "stretched_share": 0.0, "foldovers": 0,
                                               "min_scale": 0.9, "max_scale": 1.1},
            "composition": {"ratio": 0.5, "ratio_crop": 0.8}}
    bad = dict(good, distortion=dict(good["distortion"], max_anisotropy=1.4))
    clip = {"frames_in": 3, "frames_written": 3, "frames": [{"change": 1.0}, {"change": 1.2}]}
    assert all(ok for *_, ok in ev.acceptance([good, good], [clip]) if ok is not None)
    verdict = {what: ok for what, _, ok in ev.acceptance([good, bad], [dict(clip, frames_written=2)])}
    assert not verdict["largest s1/s2 <= 1.3 on every photo"]
    ret = {"0.8": {"warped": True, "object_anisotropy": 1.2, "max_anisotropy": 1.4, "squeeze": 1.25}}
    stretched = {what: ok for what, _, ok in ev.acceptance([dict(good, retarget=ret)], [clip])}
    assert not stretched["retargeted to 0.8 and 1.2 of the width: objects keep their shape, s1/s2 <= 1.05"]
    assert not verdict["every frame written"]
    assert verdict["no fold-over"]


@pytest.mark.parametrize("seed", range(6))
def test_best_whole_ratio_is_never_beaten_by_a_window_grid(seed):
    """Brute force: every window of a fine (x, y, w) grid that holds the box gives a ratio
    no better than best_whole_ratio, and the best of the grid comes within its spacing."""
    from types import SimpleNamespace

    rng = np.random.default_rng(seed)
    W, H = 320.0, 240.0
    bw, bh = rng.uniform(10, 150), rng.uniform(10, 110)
    x0, y0 = rng.uniform(0, W - bw), rng.uniform(0, H - bh)
    obj = SimpleNamespace(bbox=(x0, y0, x0 + bw, y0 + bh),
                          centroid=(x0 + rng.uniform(0.3, 0.7) * bw, y0 + rng.uniform(0.3, 0.7) * bh))
    d_in = ev.power_distance(obj.centroid, (W, H))
    got = ev.best_whole_ratio(obj, (W, H), H / W, 0.5 * W)
    grid = math.inf
    for w in np.linspace(0.5 * W, W, 41):
        h = w * H / W
        for x in np.linspace(0, W - w, 41):
            for y in np.linspace(0, H - h, 41):
                if x <= x0 and y <= y0 and x + w >= x0 + bw and y + h >= y0 + bh:
                    cs = (np.asarray(obj.centroid) - [x, y]) * [W / w, H / h]
                    grid = min(grid, ev.power_distance(cs, (W, H)) / d_in)
    assert got <= grid + 1e-9
    assert grid - got < 0.05 / d_in  # the grid's spacing, 1/40 of the frame, bounds the gap


def test_cut_frames_say_how_many_had_no_whole_window():
    clip = {"frames_in": 4, "frames_written": 4, "frames_cutting": 3, "frames_cutting_no_whole": 2,
            "frames": [{"change": 1.0}]}
    figure = {what: text for what, text, _ in ev.acceptance([], [clip])}
    assert figure["frames whose shown window cuts an object (issue 11)"] == "3/4 (2 of them with no whole window at all)"
    assert ev.acceptance([], [dict(clip, frames_cutting=0, frames_cutting_no_whole=0)])[1][1] == "0/4"
    assert "3 frames whose window cuts an object (2 of them" in ev.retarget_lines([dict(clip, frames_squeezed=0)])[0][1]


def test_a_stream_row_counts_the_cut_frames_with_no_whole_window(monkeypatch):
    import engine.stream

    el = Elements(160, 120, objects=[SalientObject.from_bbox((40, 30, 100, 90), 0.8)])
    # (window, StreamEngine._whole's case): whole, cut on the way, cut with no whole window
    script = [(CropWindow(20, 15, 120, 90), None), (CropWindow(60, 15, 80, 60), "approach"),
              (CropWindow(70, 30, 80, 60), "kept"), (CropWindow(50, 20, 80, 60), "kept"),
              (CropWindow(0, 0, 160, 120), "avoided")]

    class Scripted:
        def __init__(self, config):
            self.k = 0

        def update(self, frame):
            win, case = script[self.k]
            self.k += 1
            return SimpleNamespace(elements=el, crop=win, image=frame.copy(), warp=None, reset=None,
                                   stats={} if case is None else {"cut": case})

    monkeypatch.setattr(engine.stream, "StreamEngine", Scripted)
    row = ev._stream_row({"kind": "clip"}, [np.zeros((120, 160, 3), np.uint8)] * len(script))
    assert [f["cuts"] for f in row["frames"]] == [0, 1, 1, 1, 0]
    assert [f["cut_case"] for f in row["frames"]] == [None, "approach", "kept", "kept", "avoided"]
    assert (row["frames_cutting"], row["frames_cutting_no_whole"]) == (3, 2)


def _explicit_axis(b0, b1, c, s, a):
    """A 1-D piecewise-linear warp by hand: the background before the object scaled by
    ``a``, the object by ``s``, the rest by whatever fills [0, 1]; the point's new place
    and that last scale."""
    rest = (1.0 - a * b0 - s * (b1 - b0)) / (1.0 - b1) if b1 < 1 else math.nan
    return a * b0 + s * (c - b0), rest


@pytest.mark.parametrize("seed", range(4))
def test_axis_reach_holds_every_explicit_warp_and_its_ends_are_warps(seed):
    """Every explicit warp within the bounds puts the point inside _axis_reach's interval,
    and both ends of the interval are explicit warps within the bounds."""
    rng = np.random.default_rng(seed)
    lo_s, hi_s = 0.8, 1.25
    for _ in range(200):
        b0, b1 = np.sort(rng.uniform(0.01, 0.99, 2))
        c = rng.uniform(b0, b1)
        s = rng.uniform(0.8, 1.25)
        r_lo, r_hi, ok = ev._axis_reach(b0, b1, c, s, (lo_s, hi_s))
        inside = 0
        for a in rng.uniform(lo_s, hi_s, 50):
            t, rest = _explicit_axis(b0, b1, c, s, a)
            if lo_s - 1e-12 <= rest <= hi_s + 1e-12:
                inside += 1
                assert ok and r_lo - 1e-12 <= t <= r_hi + 1e-12
        if ok:
            for end in (r_lo, r_hi):  # the end's left scale, and the right scale it leaves
                a = (end - s * (c - b0)) / b0
                t, rest = _explicit_axis(b0, b1, c, s, a)
                assert lo_s - 1e-9 <= a <= hi_s + 1e-9 and lo_s - 1e-9 <= rest <= hi_s + 1e-9
                assert t == pytest.approx(end)
        else:
            assert inside == 0


@pytest.mark.parametrize("seed", range(4))
def test_best_warped_ratio_is_the_whole_ratio_without_a_warp_and_never_above_it(seed):
    from types import SimpleNamespace

    rng = np.random.default_rng(10 + seed)
    W, H = 320.0, 240.0
    bw, bh = rng.uniform(10, 250), rng.uniform(10, 200)
    x0, y0 = rng.uniform(0, W - bw), rng.uniform(0, H - bh)
    obj = SimpleNamespace(bbox=(x0, y0, x0 + bw, y0 + bh),
                          centroid=(x0 + rng.uniform(0.3, 0.7) * bw, y0 + rng.uniform(0.3, 0.7) * bh))
    whole = ev.best_whole_ratio(obj, (W, H), H / W, 0.5 * W, steps=60)
    rigid = ev.best_warped_ratio(obj, (W, H), H / W, 0.5 * W, bg_scale=(1, 1), object_scale=(1, 1), steps=60)
    warped = ev.best_warped_ratio(obj, (W, H), H / W, 0.5 * W, steps=60)
    tight = ev.best_warped_ratio(obj, (W, H), H / W, 0.5 * W, bg_scale=(1 / 1.2, 1.2), steps=60)
    assert rigid == pytest.approx(whole, abs=1e-9)
    assert warped <= tight + 1e-9 <= whole + 2e-9


@pytest.mark.parametrize("seed", range(3))
def test_best_warped_ratio_is_never_beaten_by_explicit_crops_and_warps(seed):
    """Brute force: random windows that hold the box, each followed by an explicit
    per-axis warp within the bounds (the object's scale shared by both axes), never give
    a smaller ratio than best_warped_ratio, beyond its grids' spacing. The object is
    large, so no window alone puts it on a power point (the whole ratio is well above
    0) and the warp has something to do."""
    from types import SimpleNamespace

    rng = np.random.default_rng(20 + seed)
    W, H = 320.0, 240.0
    whole = 0.0
    while whole <= 0.2:  # drawn until no window alone comes near a power point
        bw, bh = rng.uniform(200, 280), rng.uniform(150, 210)
        x0, y0 = rng.uniform(0, W - bw), rng.uniform(0, H - bh)
        obj = SimpleNamespace(bbox=(x0, y0, x0 + bw, y0 + bh),
                              centroid=(x0 + rng.uniform(0.4, 0.6) * bw, y0 + rng.uniform(0.4, 0.6) * bh))
        whole = ev.best_whole_ratio(obj, (W, H), H / W, 0.5 * W) or 0.0
    d_in = ev.power_distance(obj.centroid, (W, H))
    got = ev.best_warped_ratio(obj, (W, H), H / W, 0.5 * W)
    assert whole > 0.2 and got < whole  # the warp moves it nearer
    best = math.inf
    for _ in range(20000):
        w = rng.uniform(0.5 * W, W)
        h = w * H / W
        x, y = rng.uniform(0, W - w), rng.uniform(0, H - h)
        if not (x <= x0 and y <= y0 and x + w >= x0 + bw and y + h >= y0 + bh):
            continue
        s = rng.uniform(0.8, 1.25)
        t = []
        for a0, a1, ca, org, size in ((x0, x0 + bw, obj.centroid[0], x, w), (y0, y0 + bh, obj.centroid[1], y, h)):
            b0, b1, cc = (a0 - org) / size, (a1 - org) / size, (ca - org) / size
            pos, rest = _explicit_axis(b0, b1, cc, s, rng.uniform(0.8, 1.25))
            if not 0.8 <= rest <= 1.25:
                break
            t.append(pos)
        else:
            best = min(best, ev.power_distance(t, (1.0, 1.0)) / d_in)
    assert math.isfinite(best)
    assert got <= best + 0.01
