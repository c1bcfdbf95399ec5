"""engine/pipeline.py: the pixel cover of a window, the crop alone, the output sizes and
the Recomposer's fallbacks, each against an independent numpy computation."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from engine import CropWindow, Elements, SalientObject
from engine.pipeline import Recomposer, crop_alone, output_size, pixel_cover, source_size


def _picture(W=160, H=120, seed=0):
    return np.random.RandomState(seed).randint(0, 256, (H, W, 3)).astype(np.uint8)


def _covered(lo: float, hi: float, n: int) -> tuple[int, int]:
    """Brute force: the first and one past the last pixel [i, i+1) of 0..n-1 that the
    interval [lo, hi) overlaps by a positive length (at least one pixel)."""
    hit = [i for i in range(n) if min(i + 1, hi) - max(i, lo) > 0]
    if not hit:
        i = min(max(int(np.floor(lo)), 0), n - 1)
        return i, i + 1
    return hit[0], hit[-1] + 1


def test_pixel_cover_is_every_pixel_the_window_overlaps():
    rng = np.random.RandomState(11)
    W, H = 97, 61
    for _ in range(300):
        w, h = rng.uniform(0.3, W), rng.uniform(0.3, H)
        x, y = rng.uniform(-0.4, W - w), rng.uniform(-0.4, H - h)
        x0, y0, x1, y1 = pixel_cover(CropWindow(x, y, w, h), (W, H))
        assert (x0, x1) == _covered(x, x + w, W), (x, w)
        assert (y0, y1) == _covered(y, y + h, H), (y, h)


def test_pixel_cover_of_a_window_a_rounding_error_above_the_frame():
    # y = -3e-14 must not wrap round to the last row
    assert pixel_cover(CropWindow(0.0, -3e-14, 64.0, 48.0), (64, 48)) == (0, 0, 64, 48)
    assert pixel_cover(CropWindow(63.99, 47.99, 1e-6, 1e-6), (64, 48)) == (63, 47, 64, 48)


def test_crop_alone_at_the_window_size_is_the_numpy_slice():
    img = _picture()
    out = crop_alone(img, CropWindow(30, 20, 64, 48), (64, 48))
    np.testing.assert_array_equal(out, img[20:68, 30:94])


def test_crop_alone_halved_is_the_mean_of_each_2x2_block():
    img = _picture()
    out = crop_alone(img, CropWindow(10, 6, 80, 60), (40, 30))
    block = img[6:66, 10:90].astype(np.float64).reshape(30, 2, 40, 2, 3).mean((1, 3))
    assert out.shape == (30, 40, 3) and out.dtype == np.uint8
    assert np.abs(out - block).max() <= 0.5 + 1e-9  # rounded to the nearest level


def test_output_and_source_sizes():
    assert output_size((640, 480)) == (640, 480)
    assert output_size((640, 480), width_scale=0.8) == (512, 480)
    assert output_size((640, 480), size_wh=(300, 200)) == (300, 200)
    assert output_size((3, 480), width_scale=0.1) == (1, 480)  # never under a pixel
    for bad in ({"width_scale": 0.0}, {"width_scale": float("nan")}, {"size_wh": (0, 10)},
                {"width_scale": 0.5, "size_wh": (10, 10)}):
        with pytest.raises(ValueError):
            output_size((640, 480), **bad)
    # I_S keeps the window's aspect at the input's width
    assert source_size((640, 480), CropWindow(100, 50, 320, 180)) == (640, 360)
    assert source_size((640, 480), CropWindow(0, 0, 400, 400)) == (640, 640)


def _one_object(W=160, H=120):
    return Elements(W, H, objects=(SalientObject.from_bbox((40, 30, 80, 70), 0.9),))


def _bilinear(img: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Brute force: ``img`` sampled bilinearly at continuous points (a pixel's centre at
    ``i + 0.5``), edges replicated; float."""
    H, W = img.shape[:2]
    fx, fy = np.clip(xs - 0.5, 0, W - 1), np.clip(ys - 0.5, 0, H - 1)
    x0, y0 = np.minimum(np.floor(fx).astype(int), W - 2), np.minimum(np.floor(fy).astype(int), H - 2)
    ax, ay = (fx - x0)[..., None], (fy - y0)[..., None]
    f = img.astype(np.float64)
    return ((1 - ay) * ((1 - ax) * f[y0, x0] + ax * f[y0, x0 + 1]) + ay * ((1 - ax) * f[y0 + 1, x0] + ax * f[y0 + 1, x0 + 1]))


def _window_sampled(img, win, size_wh) -> np.ndarray:
    """Output pixel centre (u + 0.5, v + 0.5) shows input (x + (u + 0.5)·w/W_U, y + ...)."""
    W_U, H_U = size_wh
    u, v = np.meshgrid(np.arange(W_U) + 0.5, np.arange(H_U) + 0.5)
    return _bilinear(img, win.x + u * win.w / W_U, win.y + v * win.h / H_U)


def test_without_the_warp_the_picture_is_the_window_resampled():
    img = _picture()
    res = Recomposer().run(img, elements=_one_object(), warp=False)
    win = res.crop.window
    size = (160, max(1, int(round(160 * win.h / win.w))))
    assert res.warp is None and res.source_size_wh == size
    assert win.w < 160 * (1 - 0.01)  # enlarged: sampled where the window is
    assert np.abs(res.image - _window_sampled(img, win, size)).max() <= 1.0


@pytest.mark.parametrize("dx", [0.0, 0.25, 0.5, 0.75])
def test_an_enlarged_crop_alone_moves_by_fractions_of_a_pixel(dx):
    # a window moved by a quarter pixel moves the picture by a quarter pixel times the
    # enlargement (not in whole input-pixel steps), as the warp renderer's uniform mesh does
    img = _picture()
    win = CropWindow(30.3 + dx, 20.6, 53.0, 40.0)
    out = crop_alone(img, win, (160, 120))
    assert np.abs(out - _window_sampled(img, win, (160, 120))).max() <= 1.0
    from engine.render import WarpRenderer

    src = np.array([[0, 0], [160, 0], [160, 120], [0, 120]], np.float64)
    tri = np.array([[0, 1, 2], [0, 2, 3]], np.int32)
    smooth = cv2.GaussianBlur(img, (0, 0), 2.0)  # remap's maps are float32, its weights 1/32 px
    uniform = WarpRenderer().render(smooth, src, src, tri, (160, 120), window=win, source_size_wh=(160, 120))
    assert np.abs(crop_alone(smooth, win, (160, 120)).astype(int) - uniform).max() <= 1


def test_a_crop_alone_reduced_one_way_and_enlarged_the_other_is_sampled_where_the_window_is():
    img = cv2.GaussianBlur(_picture(), (0, 0), 1.5)
    win = CropWindow(20.4, 10.7, 100.0, 54.0)  # 1.25x narrower, 0.9x as high
    out = crop_alone(img, win, (80, 60))
    assert np.abs(out - _window_sampled(img, win, (80, 60))).max() <= 1.0


def test_a_crop_alone_within_two_pixels_of_the_output_size_is_copied_pixel_for_pixel():
    # ../shared/photos/tree.avi: a window of 318.6 x 238.9 in a 320 x 240 frame, shown at
    # 320 x 240, was resampled (blurred) on some frames and copied on others
    img = _picture(320, 240)
    np.testing.assert_array_equal(crop_alone(img, CropWindow(0.5, 0.0, 318.6, 238.9), (320, 240)), img)
    # the output-sized window about its centre, at the nearest whole pixel, inside the frame
    out = crop_alone(img, CropWindow(40.4, 30.2, 160.9, 119.4), (160, 120))
    np.testing.assert_array_equal(out, img[30:150, 41:201])
    np.testing.assert_array_equal(crop_alone(img, CropWindow(241.0, 150.0, 79.4, 90.0), (80, 90)),
                                  img[150:240, 240:320])  # pushed back inside
    # farther than two pixels (however small a share of the size) it is resampled where it is
    assert not np.array_equal(crop_alone(img, CropWindow(0.0, 0.0, 316.0, 237.0), (320, 240)), img)


@pytest.mark.parametrize("win", [(3.2, 2.4, 633.7, 475.3), (0.3, 0.6, 638.1, 478.3), (12.0, 7.0, 600.0, 450.0)])
def test_a_crop_alone_is_never_more_than_two_and_a_half_pixels_off_the_window(win):
    # a copy's edges are off the window's by at most PIXEL_FOR_PIXEL + 1/2 px; on a ramp
    # the picture's values say where it samples (a window of 633.7 was 3.2 px off while
    # the copy took windows within 1 % of the size)
    img = np.repeat(np.tile(np.arange(640, dtype=np.uint16) * 64, (480, 1))[..., None], 3, axis=2)  # 64 a px
    w = CropWindow(*win)
    out = crop_alone(img, w, (640, 480))[240, 8:-8, 0].astype(np.float64)  # away from the replicated edges
    want = _window_sampled(img, w, (640, 480))[240, 8:-8, 0]
    assert np.abs(out - want).max() <= 64 * 2.5 + 1.0


def test_a_crop_alone_reaching_past_the_frame_is_sampled_where_it_is():
    img = cv2.GaussianBlur(_picture(), (0, 0), 1.5)
    for win, size in ((CropWindow(-20.0, -10.0, 161.0, 121.0), (160, 120)),  # about the output's size
                      (CropWindow(-30.0, 20.0, 200.0, 150.0), (80, 60))):  # reduced
        u, v = np.meshgrid(np.arange(size[0]) + 0.5, np.arange(size[1]) + 0.5)
        want = _bilinear(img, win.x + u * win.w / size[0], win.y + v * win.h / size[1])
        assert np.abs(crop_alone(img, win, size) - want).max() <= 1.0


def test_a_crop_alone_reduced_2_5_times_is_the_area_average():
    # each output pixel the mean of the input it covers, partial pixels by their share
    img = _picture()
    out = crop_alone(img, CropWindow(10, 5, 100, 75), (40, 30))
    f = img[5:80, 10:110].astype(np.float64)
    wx = np.clip(np.minimum(np.arange(100)[None, :] + 1, (np.arange(40)[:, None] + 1) * 2.5)
                 - np.maximum(np.arange(100)[None, :], np.arange(40)[:, None] * 2.5), 0, None) / 2.5  # (40, 100)
    wy = np.clip(np.minimum(np.arange(75)[None, :] + 1, (np.arange(30)[:, None] + 1) * 2.5)
                 - np.maximum(np.arange(75)[None, :], np.arange(30)[:, None] * 2.5), 0, None) / 2.5  # (30, 75)
    box = np.einsum("vy,ux,yxc->vuc", wy, wx, f)
    assert np.abs(out - box).max() <= 1.0


class _BrokenRenderer:
    def render(self, *args, **kwargs):
        raise FloatingPointError("injected")

    def reset(self):
        self.was_reset = True


def test_a_failed_render_keeps_the_picture_as_the_crop_alone():
    """The render fails on this frame: the result is the crop alone (the same pixels as
    without the warp) and says why; nothing is raised."""
    img = _picture()
    rec = Recomposer()
    rec.renderer = _BrokenRenderer()
    res = rec.run(img, elements=_one_object())
    plain = Recomposer().run(img, elements=_one_object(), warp=False)
    assert res.warp is None and res.warp_failed is not None and "FloatingPointError" in res.warp_failed
    assert res.warp_failed in res.reason
    assert rec.renderer.was_reset
    np.testing.assert_array_equal(res.image, plain.image)


def test_a_failed_render_when_retargeting_crops_again_at_the_output_aspect():
    """The render fails while retargeting to 80 % width: the crop alone squeezed to the
    output would stretch every subject by 1.25, so the window is chosen again at the
    output's aspect and scaled uniformly; ``warp_failed`` still says why."""
    img = _picture(320, 240)
    rec = Recomposer()
    assert rec.run(img, elements=_one_object(320, 240), width_scale=0.8).warp.fallback is None  # a warp is rendered
    rec.renderer = _BrokenRenderer()
    res = rec.run(img, elements=_one_object(320, 240), width_scale=0.8)
    assert res.warp is None and "FloatingPointError" in res.warp_failed and res.warp_failed in res.reason
    assert res.first_crop is not None and "cropped again at the output's aspect" in res.reason
    H_U, W_U = res.image.shape[:2]
    H, W = img.shape[:2]
    assert (W_U, H_U) == output_size(source_size((W, H), res.first_crop.window), width_scale=0.8)
    win = res.crop.window
    assert win.w / win.h == pytest.approx(W_U / H_U, rel=0.01)  # a uniform scale, no squeeze
    np.testing.assert_array_equal(res.image, crop_alone(img, win, (W_U, H_U)))


def test_a_warp_not_worth_showing_is_the_crop_alone():
    """An object filling the frame: the crop is the whole frame and the warp gains
    nothing, so the picture is the input itself, and the result says why."""
    img = _picture()
    res = Recomposer().run(img, elements=Elements(160, 120, objects=(SalientObject.from_bbox((0, 0, 160, 120)),)))
    assert (res.crop.window.w, res.crop.window.h) == pytest.approx((160, 120))
    assert res.warp.fallback is not None and "crop is shown alone" in res.warp.fallback
    assert res.warp.fallback in res.reason and len(res.warp.triangles) == 2
    np.testing.assert_array_equal(res.image, img)


def test_elements_of_another_size_are_refused():
    with pytest.raises(ValueError, match="160x120"):
        Recomposer().run(_picture(), elements=Elements(320, 240))


def test_retargeting_a_frame_whose_output_aspect_is_beyond_the_crops_limits_squeezes_instead_of_raising():
    """0.8 of a 200x4000 frame's width is an aspect of 1:25, beyond the crop's 1:20: with
    no warp to show, the window cannot be chosen again at that aspect (it raised
    "aspect_wh is 0.04:1"), so the crop alone is scaled to the output, and says why."""
    from engine.warp import WarpConfig

    img = np.random.RandomState(0).randint(0, 255, (4000, 200, 3)).astype(np.uint8)
    el = Elements(200, 4000, objects=(SalientObject.from_bbox((0, 1000, 200, 1400), 0.9),))
    res = Recomposer(warp_config=WarpConfig(max_object_anisotropy=1.0)).run(img, elements=el, width_scale=0.8)
    assert res.image.shape == (4000, 160, 3) and res.first_crop is None
    assert "stretch an object" in res.reason and "cropped again" not in res.reason
