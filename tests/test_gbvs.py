"""Tests for engine.saliency.gbvs (GBVS after Harel's MATLAB code)."""

from __future__ import annotations

import hashlib
import json
import threading
from contextlib import nullcontext
from pathlib import Path

import cv2
import numpy as np
import pytest

from engine.saliency import GBVS, GBVSMaps, compute_gbvs
from engine.saliency import gbvs as gb
from engine.saliency.pool import BlockJob, shared_pool, usable_cores

REF_DIR = Path(__file__).parent / "data" / "gbvs_reference"
MANIFEST = json.loads((REF_DIR / "manifest.json").read_text())


# ---------------------------------------------------------------------------
# Local helpers (fixtures kept here: tests/conftest.py belongs to others).


def _rng() -> np.random.RandomState:
    return np.random.RandomState(2376609660)


def _textured_background(h: int, w: int, rng: np.random.RandomState) -> np.ndarray:
    """Grey horizontal gradient plus fine noise texture, BGR uint8."""
    ramp = np.linspace(70.0, 170.0, w)[None, :, None]
    noise = rng.normal(0.0, 12.0, size=(h, w, 1))
    img = np.repeat(ramp + noise, 3, axis=2)
    return np.clip(img, 0, 255).astype(np.uint8)


def _disc_mask(h: int, w: int, center_rc: tuple[int, int], radius: float) -> np.ndarray:
    rr, cc = np.mgrid[0:h, 0:w]
    return (rr - center_rc[0]) ** 2 + (cc - center_rc[1]) ** 2 <= radius**2


def _pearson(a: np.ndarray, b: np.ndarray) -> float:
    return float(
        np.corrcoef(a.ravel().astype(np.float64), b.ravel().astype(np.float64))[0, 1]
    )


# ---------------------------------------------------------------------------
# Fidelity to Harel's MATLAB GBVS (maps produced in Octave, see manifest).


@pytest.mark.parametrize("entry", MANIFEST["entries"], ids=lambda e: e["image"])
def test_matches_harel_reference(entry):
    frame = cv2.imread(str(REF_DIR / entry["image"]), cv2.IMREAD_COLOR)
    assert frame is not None, entry["image"]
    ref = np.load(REF_DIR / entry["map"])
    ours = GBVS().working_map(frame)
    assert tuple(entry["map_size"]) == (ref.shape[1], ref.shape[0])
    if ours.shape != ref.shape:
        ours = cv2.resize(
            ours, (ref.shape[1], ref.shape[0]), interpolation=cv2.INTER_AREA
        )
    r = _pearson(ours, ref)
    print(f"{entry['image']}: Pearson r = {r:.4f}")
    assert r >= 0.9, f"{entry['image']}: r = {r:.4f}"


def test_working_size_matches_reference_sizes():
    for entry in MANIFEST["entries"]:
        w, h = entry["input_size"]
        mw, mh = entry["map_size"]
        assert gb.working_size(h, w) == (mh, mw), entry["image"]


# ---------------------------------------------------------------------------
# Equilibrium: closed form vs Harel's power iteration.


@pytest.mark.slow
@pytest.mark.parametrize("size_hw", [(6, 8), (12, 16), (24, 32), (21, 32)])
def test_closed_form_equilibrium_matches_power_iteration(size_hw):
    rng = _rng()
    h, w = size_hw
    falloff = gb.falloff_matrix(h, w)
    maps = gb.rescale_maps(rng.rand(3, h * w))
    closed = gb.equilibrium(maps, falloff)
    for a, c in zip(maps, closed):
        v, iterations = gb.power_iteration_equilibrium(a, falloff, tol=1e-14)
        assert iterations < 100_000  # converged, not stopped by the cap
        np.testing.assert_allclose(c, v, rtol=1e-9, atol=0)
        assert abs(c.sum() - 1.0) < 1e-12


def test_closed_form_matches_power_iteration_on_smooth_map():
    h, w = 24, 32
    rr, cc = np.mgrid[0:h, 0:w]
    blob = np.exp(-((rr - 8.0) ** 2 + (cc - 20.0) ** 2) / (2 * 5.0**2)).ravel()[None]
    falloff = gb.falloff_matrix(h, w)
    a = gb.rescale_maps(blob)
    v, _ = gb.power_iteration_equilibrium(a[0], falloff, tol=1e-14)
    np.testing.assert_allclose(gb.equilibrium(a, falloff)[0], v, rtol=1e-9, atol=0)


def test_float32_threaded_path_matches_float64():
    rng = _rng()
    h, w = 24, 32
    f64 = gb.falloff_matrix(h, w)
    maps = gb.rescale_maps(rng.rand(24, h * w))
    ref = gb.equilibrium(maps, f64)
    pool = shared_pool(2)
    got = gb.equilibrium(
        maps.astype(np.float32), f64.astype(np.float32), executor=pool, n_workers=2
    )
    assert got.dtype == np.float32
    np.testing.assert_allclose(got, ref, rtol=1e-5)


def test_weighted_degrees_brute_force():
    rng = _rng()
    maps = rng.rand(5, 20)
    falloff = rng.rand(20, 20)
    falloff = falloff + falloff.T
    np.fill_diagonal(falloff, 0.0)
    expected = np.array(
        [
            [
                sum(falloff[r, c] * abs(m[r] - m[c]) for r in range(20))
                for c in range(20)
            ]
            for m in maps
        ]
    )
    np.testing.assert_allclose(
        gb.weighted_degrees(maps, falloff, block=3), expected, rtol=1e-12
    )


class _DroppingExecutor:
    """An executor whose workers never get scheduled."""

    def submit(self, fn, *args, **kwargs):
        return None


def test_weighted_degrees_do_not_wait_for_unscheduled_workers():
    rng = _rng()
    maps = rng.rand(4, 96).astype(np.float32)
    falloff = gb.falloff_matrix(8, 12, np.float32)
    alone = gb.weighted_degrees(maps, falloff, block=7)
    dropped = gb.weighted_degrees(
        maps, falloff, block=7, executor=_DroppingExecutor(), n_workers=3
    )
    shared = gb.weighted_degrees(
        maps, falloff, block=7, executor=shared_pool(2), n_workers=2
    )
    np.testing.assert_array_equal(dropped, alone)
    np.testing.assert_array_equal(shared, alone)


def test_block_job_runs_every_block_once_on_its_own():
    counts = [0] * 23
    lock = threading.Lock()
    workers = []

    def make_worker():
        workers.append(threading.get_ident())

        def run(i):
            with lock:
                counts[i] += 1

        return run

    BlockJob(23, make_worker).run(shared_pool(3), n_workers=3)
    assert counts == [1] * 23
    # how many threads took part is up to the scheduler (a fast one may run every block),
    # but no thread made two workers and at most the 3 asked for took part
    assert 1 <= len(workers) == len(set(workers)) <= 3
    workers.clear()
    BlockJob(23, make_worker).run(_DroppingExecutor(), n_workers=3)
    assert counts == [2] * 23
    assert workers == [threading.get_ident()]  # the caller did every block
    BlockJob(0, make_worker).run(shared_pool(2), n_workers=2)  # nothing to do
    assert counts == [2] * 23
    # helpers really run beside the caller: each thread's first block waits until three
    # threads hold one, so a job that ran on fewer threads breaks the barrier
    workers.clear()
    barrier = threading.Barrier(3, timeout=30)

    def make_waiting_worker():
        run = make_worker()
        barrier.wait()
        return run

    BlockJob(23, make_waiting_worker).run(shared_pool(3), n_workers=3)
    assert counts == [3] * 23
    assert len(workers) == len(set(workers)) == 3 and threading.get_ident() in workers


def test_block_job_hands_a_worker_error_to_the_caller():
    def make_worker():
        def run(i):
            if i == 2:
                raise ArithmeticError(f"block {i}")

        return run

    with pytest.raises(ArithmeticError, match="block 2"):
        BlockJob(5, make_worker).run(shared_pool(2), n_workers=2)
    with pytest.raises(ArithmeticError, match="block 2"):
        BlockJob(5, make_worker).run(_DroppingExecutor(), n_workers=2)


def test_shared_pool_grows_and_is_shared():
    assert usable_cores() >= 1
    small = shared_pool(2)
    assert shared_pool(1) is small
    big = shared_pool(4)
    assert shared_pool(3) is big and shared_pool(4) is big
    assert big.submit(sum, [1, 2, 3]).result() == 6


def test_constant_map_falls_back_to_uniform():
    h, w = 12, 16
    falloff = gb.falloff_matrix(h, w)
    const = gb.rescale_maps(np.full((2, h * w), 0.7))
    zeros = gb.rescale_maps(np.zeros((1, h * w)))  # +1e-12, still constant
    act = gb.equilibrium(np.vstack([const, zeros]), falloff)
    assert np.all(np.isfinite(act))
    np.testing.assert_array_equal(act, np.full_like(act, 1.0 / (h * w)))
    # Harel's iteration hits 0/0 and returns its previous (uniform) vector.
    v, _ = gb.power_iteration_equilibrium(const[0], falloff)
    np.testing.assert_allclose(v, 1.0 / (h * w))


def test_constant_frame_gives_finite_map():
    frame = np.full((120, 160, 3), 90, np.uint8)
    maps = GBVS().compute(frame)
    for m in (maps.master_map, maps.master_map_resized):
        assert np.all(np.isfinite(m))
        assert m.min() >= 0.0 and m.max() <= 1.0
    # Every map is constant, so all activations are uniform and only the
    # 4 px border taper shapes the result: the centre is the maximum.
    assert maps.master_map[12, 16] == pytest.approx(1.0)
    assert maps.master_map[0, 0] < maps.master_map[12, 16]


# ---------------------------------------------------------------------------
# Building blocks against independent references.


def _decimate_reference(x: np.ndarray) -> np.ndarray:
    """mySubsample along one axis, taps written out: [1 5 10 10 5 1]."""
    taps = np.array([1.0, 5.0, 10.0, 10.0, 5.0, 1.0])
    n = x.shape[0]
    out = []
    for j in range(n // 2):
        acc = 0.0
        wsum = 0.0
        for t, wt in enumerate(taps):
            i = 2 * j - 2 + t
            if 0 <= i < n:
                acc = acc + wt * x[i]
                wsum += wt
        out.append(acc / wsum)
    return np.array(out)


@pytest.mark.parametrize("shape", [(11, 11), (12, 17), (31, 24), (40, 33)])
def test_decimate_matches_truncated_tap_reference(shape):
    x = _rng().rand(*shape).astype(np.float32)
    expected = _decimate_reference(_decimate_reference(x.astype(np.float64)).T).T
    got = gb.decimate(x)
    assert got.shape == (shape[0] // 2, shape[1] // 2)
    np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("shape", [(11, 12, 3), (31, 24, 3), (40, 33), (481, 641, 3)])
def test_decimate_of_uint8_matches_truncated_tap_reference(shape):
    """The uint8 path (integer taps summed in int16, the scale folded into the row taps),
    odd and even sides, and a white band along the top (the largest sums)."""
    x = (_rng().rand(*shape) * 256).astype(np.uint8)
    x[:4] = 255
    ref = x.astype(np.float64) / 255.0
    ref = ref.reshape(*shape[:2], -1)
    expected = np.stack([_decimate_reference(_decimate_reference(ref[..., c]).T).T for c in range(ref.shape[2])], -1)
    got = gb.decimate(x, 1.0 / 255.0)
    assert got.dtype == np.float32 and got.shape == (shape[0] // 2, shape[1] // 2, *shape[2:])
    np.testing.assert_allclose(got.reshape(expected.shape), expected, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("shape", [(31, 24, 3), (40, 33)])
def test_decimate_of_float_folds_a_scale_into_the_taps(shape):
    x = _rng().rand(*shape).astype(np.float32)
    ref = (2.5 * x.astype(np.float64)).reshape(*shape[:2], -1)
    expected = np.stack([_decimate_reference(_decimate_reference(ref[..., c]).T).T for c in range(ref.shape[2])], -1)
    np.testing.assert_allclose(gb.decimate(x, 2.5).reshape(expected.shape), expected, rtol=1e-5, atol=1e-6)


def test_decimate_leaves_small_images_unchanged():
    x = _rng().rand(10, 30).astype(np.float32)
    np.testing.assert_array_equal(gb.decimate(x), x)


def test_decimate_from_uint8_folds_scale():
    x = (_rng().rand(20, 24, 3) * 255).astype(np.uint8)
    np.testing.assert_allclose(
        gb.decimate(x, 1.0 / 255.0),
        gb.decimate(x.astype(np.float32) / 255.0),
        atol=1e-6,
    )


def test_imresize_matches_matlab_without_antialiasing():
    # Octave/MATLAB: imresize(reshape(0:15,4,4)', 0.5, 'bicubic', 'Antialiasing', false)
    img = np.arange(16, dtype=np.float64).reshape(4, 4)
    ry = gb.imresize_matrix(4, 2, antialias=False)
    out = ry @ img @ ry.T
    np.testing.assert_allclose(out, [[2.1875, 4.3125], [10.6875, 12.8125]], atol=1e-12)


def test_imresize_upscale_reproduces_linear_ramp_inside():
    ramp = np.arange(10, dtype=np.float64)
    up = gb.imresize_matrix(10, 40) @ ramp
    # Output pixel centres map to (x + 0.5) / 4 - 0.5 in input coordinates;
    # cubic kernels reproduce linear functions away from the mirrored border.
    x = (np.arange(40) + 0.5) / 4.0 - 0.5
    np.testing.assert_allclose(up[8:-8], x[8:-8], atol=1e-12)


def test_dkl_matches_rgb2dkl_formula():
    # Harel's rgb2dkl written out: LMS = M * lut(rgb) - lms0, DKL = MM * LMS,
    # then per-axis scales. 0 looks up row 1 (1-based), 1.0 row 255.
    lut0 = np.array([0.024935, 0.0076954, 0.042291])
    lut254 = np.array([0.99091, 0.99238, 0.99339])
    m = np.array(
        [
            [18.32535, 44.60077, 7.46216],
            [4.09544, 28.20135, 6.66066],
            [0.02114, 0.10325, 1.05258],
        ]
    )
    lms0 = np.array([34.918538957799996, 19.314796676499999, 0.585610818500000])
    fac = 1.0 / (lms0[0] + lms0[1])
    rad = np.sqrt(lms0[0] ** 2 + lms0[1] ** 2)
    mm = np.array(
        [
            [np.sqrt(3.0) * fac, np.sqrt(3.0) * fac, 0.0],
            [rad / lms0[0] * fac, -rad / lms0[1] * fac, 0.0],
            [-fac, -fac, (lms0[0] + lms0[1]) / lms0[2] * fac],
        ]
    )
    scales = np.array([0.5774, 2.7525, 0.4526])

    def expected(lin):
        return scales * (mm @ (m @ lin - lms0))

    rgb = np.zeros((1, 2, 3), np.float32)
    rgb[0, 1] = 1.0
    got = gb.dkl_maps(rgb)
    assert got.shape == (3, 1, 2)
    np.testing.assert_allclose(got[:, 0, 0], expected(lut0), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(got[:, 0, 1], expected(lut254), rtol=1e-5, atol=1e-6)


def test_dkl_table_is_monotone_and_complete():
    lut = gb.dkl_lut()
    assert lut.shape == (256, 3)
    assert np.all(np.diff(lut, axis=0) > 0)
    np.testing.assert_array_equal(lut[-1], [1.0, 1.0, 1.0])


def test_dkl_table_file_loads_the_same_numbers():
    # sha256 of the table as it stood in gbvs.py's source (float64, little-endian)
    lut = gb.dkl_lut()
    assert gb.DKL_LUT_PATH.is_file()
    assert lut.dtype == np.float64 and not lut.flags.writeable
    digest = hashlib.sha256(lut.astype("<f8").tobytes()).hexdigest()
    assert digest == "00be592dce79b1d351a36e4755f0f8b8623170dce777186735ff36d10a9d2e85"
    assert gb.dkl_lut() is lut  # read once
    np.testing.assert_array_equal(gb.dkl_lut_flat32(), lut.T.ravel().astype(np.float32))


def test_dkl_table_missing_or_malformed_fails_clearly(tmp_path):
    with pytest.raises(FileNotFoundError, match="colour table .* is missing"):
        gb.load_dkl_lut(tmp_path / "dkl_lut.txt")
    short = tmp_path / "short.txt"
    short.write_text("# header\n0.1 0.2 0.3\n0.4 0.5 0.6\n")
    with pytest.raises(ValueError, match=r"256 rows of 3 numbers, got \(2, 3\)"):
        gb.load_dkl_lut(short)


def test_gabor_kernels_are_27px_zero_mean_unit_norm():
    assert gb.GABOR_KERNELS.shape == (8, 27, 27)
    np.testing.assert_allclose(gb.GABOR_KERNELS.sum(axis=(1, 2)), 0.0, atol=1e-12)
    np.testing.assert_allclose((gb.GABOR_KERNELS**2).sum(axis=(1, 2)), 1.0, atol=1e-12)


@pytest.mark.parametrize("horizontal", [True, False])
def test_orientation_maps_select_stripe_direction(horizontal):
    h, w = 64, 80
    rr, cc = np.mgrid[0:h, 0:w].astype(np.float64)
    coord = rr if horizontal else cc
    stripes = (0.5 + 0.5 * np.cos(2.0 * coord)).astype(np.float32)  # period pi px
    out = np.empty((4, h, w), np.float32)
    gb.orientation_maps(stripes, gb.gabor_spectra(h, w), out)
    centre = out[:, 20:44, 25:55].mean(axis=(1, 2))  # angles 0, 45, 90, 135
    best = int(np.argmax(centre))
    assert best == (0 if horizontal else 2), centre


def test_orientation_maps_match_direct_replicated_convolution():
    x = _rng().rand(30, 41).astype(np.float32)
    out = np.empty((4, 30, 41), np.float32)
    gb.orientation_maps(x, gb.gabor_spectra(30, 41), out)
    pad = np.pad(x.astype(np.float64), 13, mode="edge")
    for i in range(4):
        resp = []
        for k in gb.GABOR_KERNELS[2 * i : 2 * i + 2]:
            kf = k[::-1, ::-1]  # MATLAB conv2 flips the kernel
            r = np.zeros((30, 41))
            for dy in range(27):
                for dx in range(27):
                    r += kf[dy, dx] * pad[dy : dy + 30, dx : dx + 41]
            resp.append(np.abs(r))
        np.testing.assert_allclose(out[i], resp[0] + resp[1], atol=1e-4)


def test_border_mask_follows_attenuate_borders():
    mask = gb.border_mask(30, 40, 13)
    np.testing.assert_allclose(mask[15, :13], np.arange(1, 14) / 14)
    np.testing.assert_allclose(mask[15, -13:], np.arange(13, 0, -1) / 14)
    assert mask[13:17, 13:27].min() == 1.0
    assert mask[0, 0] == pytest.approx((1 / 14) ** 2)


# ---------------------------------------------------------------------------
# Behaviour on synthetic frames.


@pytest.mark.parametrize("center_rc", [(300, 440), (160, 180)])
def test_peak_lies_on_lone_coloured_disc(center_rc):
    h, w, radius = 480, 640, 36
    frame = _textured_background(h, w, _rng())
    cv2.circle(frame, (center_rc[1], center_rc[0]), radius, (40, 40, 220), -1)  # red
    sal = GBVS()(frame)
    peak = np.unravel_index(int(np.argmax(sal)), sal.shape)
    dist = np.hypot(peak[0] - center_rc[0], peak[1] - center_rc[1])
    assert dist <= radius, (peak, center_rc)


@pytest.mark.parametrize("strong_left", [True, False])
def test_higher_contrast_disc_gets_more_mass(strong_left):
    h, w, radius = 360, 640, 40
    rng = _rng()
    frame = np.clip(rng.normal(128.0, 6.0, size=(h, w, 1)), 0, 255).astype(np.uint8)
    frame = np.repeat(frame, 3, axis=2)
    left, right = (180, 180), (180, 460)
    strong, weak = (left, right) if strong_left else (right, left)
    cv2.circle(frame, (strong[1], strong[0]), radius, (255, 255, 255), -1)
    cv2.circle(frame, (weak[1], weak[0]), radius, (150, 150, 150), -1)
    sal = GBVS()(frame)
    mass_strong = sal[_disc_mask(h, w, strong, radius * 1.5)].sum()
    mass_weak = sal[_disc_mask(h, w, weak, radius * 1.5)].sum()
    assert mass_strong > 1.5 * mass_weak, (mass_strong, mass_weak)


def test_deterministic_and_cache_independent():
    frame = _textured_background(240, 320, _rng())
    cv2.circle(frame, (200, 100), 20, (0, 200, 0), -1)
    warm = GBVS()
    first = warm(frame)
    second = warm(frame)
    fresh = GBVS(n_threads=1)(frame)
    np.testing.assert_array_equal(first, second)
    np.testing.assert_array_equal(first, fresh)
    np.testing.assert_array_equal(first, compute_gbvs(frame))


def test_compute_returns_both_maps():
    frame = _textured_background(120, 200, _rng())
    maps = GBVS().compute(frame)
    assert isinstance(maps, GBVSMaps)
    assert maps.master_map.shape == gb.working_size(120, 200) == (19, 32)
    assert maps.master_map_resized.shape == (120, 200)
    np.testing.assert_array_equal(
        maps.master_map, compute_gbvs(frame, output="working")
    )


@pytest.mark.parametrize(
    "shape",
    [
        (480, 640, 3),
        (37, 129, 3),
        (129, 37, 3),
        (17, 300, 3),
        (5, 40, 3),
        (2, 2, 3),
        (64, 48),
    ],
)
def test_output_shape_dtype_range(shape):
    frame = (_rng().rand(*shape) * 255).astype(np.uint8)
    sal = compute_gbvs(frame)
    assert sal.shape == shape[:2]
    assert sal.dtype == np.float32
    assert np.all(np.isfinite(sal))
    assert sal.min() == 0.0 and sal.max() == 1.0
    work = compute_gbvs(frame, output="working")
    assert work.dtype == np.float32
    assert work.min() >= 0.0 and work.max() <= 1.0
    assert max(work.shape) == 32


def test_gray_frame_equals_replicated_bgr():
    gray = (_rng().rand(60, 80) * 255).astype(np.uint8)
    np.testing.assert_array_equal(
        compute_gbvs(gray), compute_gbvs(np.repeat(gray[:, :, None], 3, axis=2))
    )


@pytest.mark.parametrize(
    "frame, expectation",
    [
        (np.zeros((48, 64, 3), np.uint8), nullcontext()),
        (np.zeros((48, 64), np.uint8), nullcontext()),
        (np.zeros((2, 2, 3), np.uint8), nullcontext()),
        (np.zeros((48, 64, 3), np.float32), pytest.raises(ValueError, match="frame")),
        (np.zeros((48, 64, 4), np.uint8), pytest.raises(ValueError, match="frame")),
        (np.zeros((48, 64, 1), np.uint8), pytest.raises(ValueError, match="frame")),
        (np.zeros((48,), np.uint8), pytest.raises(ValueError, match="frame")),
        (np.zeros((2, 48, 64, 3), np.uint8), pytest.raises(ValueError, match="frame")),
        (np.zeros((1, 64, 3), np.uint8), pytest.raises(ValueError, match="frame")),
        (np.zeros((48, 1), np.uint8), pytest.raises(ValueError, match="frame")),
        (np.zeros((0, 0, 3), np.uint8), pytest.raises(ValueError, match="frame")),
        ([[0, 1], [2, 3]], pytest.raises(ValueError, match="frame")),
    ],
)
def test_input_validation(frame, expectation):
    with expectation:
        GBVS()(frame)


def test_bad_options_raise():
    frame = np.zeros((48, 64, 3), np.uint8)
    with pytest.raises(ValueError, match="output"):
        compute_gbvs(frame, output="bogus")
    with pytest.raises(ValueError, match="n_threads"):
        GBVS(n_threads=0)


def test_size_constants_are_the_process_s_and_clear_cache_forgets_them(monkeypatch):
    """A second GBVS builds no Gabor spectra or falloff again (they are the process's);
    after clear_cache() they are built anew; the maps are the same either way."""
    built = []
    for name in ("gabor_spectra", "_falloff_factors"):
        real = getattr(gb, name)
        monkeypatch.setattr(gb, name, lambda *a, _real=real, _name=name, **k: built.append(_name) or _real(*a, **k))
    frame = _textured_background(96, 128, _rng())
    gb.clear_cache()
    first = GBVS()(frame)
    assert "gabor_spectra" in built and "_falloff_factors" in built
    n = len(built)
    again = GBVS()(frame)
    assert len(built) == n
    GBVS().clear_cache()
    fresh = GBVS()(frame)
    assert len(built) == 2 * n
    np.testing.assert_array_equal(first, again)
    np.testing.assert_array_equal(first, fresh)
