"""Generated element sets with known structure, for tests, benchmarks and the demo."""

from __future__ import annotations

import math

import numpy as np

from .elements import Elements, FeatureLine, SalientObject

__all__ = ["random_elements", "jitter_elements", "camera_clip", "FRAME_SIZES"]

#: Landscape, portrait and square frames.
FRAME_SIZES = ((640, 480), (800, 450), (480, 640), (450, 800), (500, 500))


def _random_polygon(rng: np.random.RandomState, cx: float, cy: float, rx: float, ry: float) -> np.ndarray:
    """A star-shaped polygon around (cx, cy) inside the ellipse of radii (rx, ry).

    Consecutive angles stay under π apart: vertices sorted by angle with a wider gap
    can make the closing edge cross the others (a bow tie, not a simple polygon).
    """
    n = rng.randint(3, 9)
    angles = (np.arange(n) + rng.uniform(-0.2, 0.2, n)) * (2 * np.pi / n)  # gaps under 1.4 · 2π/3
    radii = rng.uniform(0.5, 1.0, n)
    return np.stack([cx + rx * radii * np.cos(angles), cy + ry * radii * np.sin(angles)], -1)


def _random_line(rng: np.random.RandomState, W: float, H: float, kind: str) -> FeatureLine:
    length = rng.uniform(0.2, 0.8) * min(W, H)
    if kind == "horizontal":
        angle = rng.uniform(-12, 12)
    elif kind == "vertical":
        angle = 90 + rng.uniform(-12, 12)
    else:
        angle = rng.choice([-1, 1]) * rng.uniform(20, 70)
    t = math.radians(angle)
    dx, dy = math.cos(t) * length / 2, math.sin(t) * length / 2
    mx = rng.uniform(abs(dx), W - abs(dx))
    my = rng.uniform(abs(dy), H - abs(dy))
    return FeatureLine.from_points((mx - dx, my - dy), (mx + dx, my + dy), float(rng.uniform(0.3, 1.0)))


def random_elements(rng: np.random.RandomState, *, size_wh: tuple[int, int] | None = None,
                    n_objects: int | None = None, n_lines: int | None = None,
                    polygons: bool | None = None, min_scale: float | None = None) -> Elements:
    """A random element set: 1–4 objects (boxes or polygons), 0–3 lines of every kind.

    Objects are small enough (each side at most a quarter of the frame's) that the
    window can move; saliencies lie in [0.3, 1].

    Examples
    --------
    >>> el = random_elements(np.random.RandomState(0))
    >>> 1 <= len(el.objects) <= 4 and len(el.lines) <= 3
    True
    """
    W, H = size_wh if size_wh is not None else FRAME_SIZES[rng.randint(len(FRAME_SIZES))]
    n_objects = rng.randint(1, 5) if n_objects is None else n_objects
    n_lines = rng.randint(0, 4) if n_lines is None else n_lines
    objects = []
    for _ in range(n_objects):
        rx = rng.uniform(0.03, 0.12) * W
        ry = rng.uniform(0.03, 0.12) * H
        cx = rng.uniform(0.15 * W, 0.85 * W)
        cy = rng.uniform(0.15 * H, 0.85 * H)
        sal = float(rng.uniform(0.3, 1.0))
        as_polygon = rng.rand() < 0.5 if polygons is None else polygons
        if as_polygon:
            objects.append(SalientObject.from_polygon(_random_polygon(rng, cx, cy, rx, ry), sal))
        else:
            objects.append(SalientObject.from_bbox((cx - rx, cy - ry, cx + rx, cy + ry), sal))
    kinds = ["horizontal", "vertical", "diagonal"]
    lines = [_random_line(rng, W, H, kinds[rng.randint(3)]) for _ in range(n_lines)]
    ms = float(rng.uniform(0.3, 0.7)) if min_scale is None else min_scale
    return Elements(W, H, objects=tuple(objects), lines=tuple(lines), min_scale=ms)


def jitter_elements(elements: Elements, rng: np.random.RandomState, *, pixels: float = 3.0) -> Elements:
    """The same elements moved by up to ``pixels`` each, kept inside the frame."""
    W, H = elements.width, elements.height

    def shift(limit_lo, limit_hi):
        lo, hi = limit_lo, limit_hi
        return np.clip(rng.uniform(-pixels, pixels, 2), lo, hi)

    objects = []
    for o in elements.objects:
        x0, y0, x1, y1 = o.bbox
        d = shift(np.array([-x0, -y0]), np.array([W - x1, H - y1]))
        if o.shape == "polygon":
            objects.append(SalientObject.from_polygon(o.polygon + d, o.saliency))
        else:
            objects.append(SalientObject.from_bbox((x0 + d[0], y0 + d[1], x1 + d[0], y1 + d[1]), o.saliency))
    lines = []
    for ln in elements.lines:
        xs, ys = (ln.p0[0], ln.p1[0]), (ln.p0[1], ln.p1[1])
        d = shift(np.array([-min(xs), -min(ys)]), np.array([W - max(xs), H - max(ys)]))
        lines.append(FeatureLine.from_points(np.add(ln.p0, d), np.add(ln.p1, d), ln.saliency))
    return Elements(W, H, objects=tuple(objects), lines=tuple(lines), min_scale=elements.min_scale)


# ----------------------------------------------------------------------------------
# Generated pictures with known truth: a textured subject over sky, ground and horizon.
# ----------------------------------------------------------------------------------
from dataclasses import dataclass  # noqa: E402


@dataclass(frozen=True)
class SceneTruth:
    """Where things really are in a generated scene."""

    subject_bbox: tuple[float, float, float, float]
    subject_mask: np.ndarray
    horizon_y: float  # at the frame's centre column
    horizon_angle_deg: float  # positive: the right end lower (image y down)


def _texture(rng: np.random.RandomState, h: int, w: int, base: np.ndarray, amp: float) -> np.ndarray:
    """A coloured pattern: stripes, checks or blotches around ``base``."""
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    kind = rng.randint(3)
    period = rng.uniform(5, 14)
    if kind == 0:
        t = np.sin((xx * math.cos(rng.uniform(0, np.pi)) + yy * math.sin(rng.uniform(0, np.pi))) / period * 2 * np.pi)
    elif kind == 1:
        t = np.sign(np.sin(xx / period * np.pi) * np.sin(yy / period * np.pi))
    else:
        t = rng.normal(0, 1, (max(2, h // 8), max(2, w // 8))).astype(np.float32)
        import cv2

        t = cv2.resize(t, (w, h), interpolation=cv2.INTER_CUBIC)
        t = t / (np.abs(t).max() + 1e-6)
    return base[None, None, :] + amp * t[..., None] * rng.uniform(0.5, 1.0, 3)[None, None, :]


def make_scene(rng: np.random.RandomState, *, size_wh: tuple[int, int] | None = None):
    """A generated photograph: sky over ground with a (tilted) horizon and one subject.

    Sizes, positions, tilts, contrasts, noise and frame shapes vary with ``rng``.

    Returns
    -------
    frame : ndarray of shape (H, W, 3), uint8
        BGR picture.
    truth : SceneTruth

    Examples
    --------
    >>> frame, truth = make_scene(np.random.RandomState(0), size_wh=(320, 240))
    >>> frame.shape, frame.dtype.name
    ((240, 320, 3), 'uint8')
    """
    import cv2

    W, H = size_wh if size_wh is not None else FRAME_SIZES[rng.randint(len(FRAME_SIZES))]
    horizon_y = rng.uniform(0.28, 0.72) * H
    angle = rng.uniform(-6.0, 6.0)
    slope = math.tan(math.radians(angle))
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
    below = yy > horizon_y + (xx - W / 2) * slope

    sky_top = np.array([rng.uniform(170, 250), rng.uniform(120, 200), rng.uniform(60, 140)], np.float32)
    sky_bottom = np.clip(sky_top + rng.uniform(10, 50), 0, 255)
    t = (yy / H)[..., None]
    sky = sky_top * (1 - t) + sky_bottom * t
    contrast = rng.uniform(0.35, 0.8)  # how much darker the ground is
    ground_base = np.array([rng.uniform(40, 120), rng.uniform(80, 160), rng.uniform(50, 130)], np.float32)
    ground_base = ground_base * (1 - contrast) / 0.6 * 0.8 + 10
    ground = _texture(rng, H, W, np.clip(ground_base, 10, 200), rng.uniform(4, 14))
    img = np.where(below[..., None], ground, sky)

    # the subject: an ellipse, a rectangle or a rounded blob, textured, in a colour that
    # stands out from what is around it
    # a subject, not a speck: each side 12–40% of the frame's short side, at most 3:1
    sw = rng.uniform(0.12, 0.4) * min(W, H)
    sh = float(np.clip(sw * math.exp(rng.uniform(-1.1, 1.1)), 0.12 * min(W, H), 0.4 * min(W, H)))
    cx = rng.uniform(0.15 * W + sw / 2, 0.85 * W - sw / 2) if 0.7 * W > sw else W / 2
    cy = rng.uniform(0.15 * H + sh / 2, 0.85 * H - sh / 2) if 0.7 * H > sh else H / 2
    mask = np.zeros((H, W), np.uint8)
    shape = rng.randint(3)
    if shape == 0:
        cv2.ellipse(mask, (int(cx), int(cy)), (int(sw / 2), int(sh / 2)), rng.uniform(0, 180), 0, 360, 1, -1)
    elif shape == 1:
        cv2.rectangle(mask, (int(cx - sw / 2), int(cy - sh / 2)), (int(cx + sw / 2), int(cy + sh / 2)), 1, -1)
    else:
        angles = np.sort(rng.uniform(0, 2 * np.pi, 7))
        angles[::2] = np.linspace(0, 2 * np.pi, 4, endpoint=False) + rng.uniform(0, 0.5)  # no slivers
        radii = rng.uniform(0.75, 1.0, 7)
        pts = np.stack([cx + sw / 2 * radii * np.cos(angles), cy + sh / 2 * radii * np.sin(angles)], -1)
        cv2.fillPoly(mask, [cv2.convexHull(pts.astype(np.int32))], 1)
    hue = rng.randint(4)
    colour = np.array([[40, 40, 220], [30, 200, 240], [200, 60, 200], [235, 235, 235]][hue], np.float32)
    colour = colour * rng.uniform(0.75, 1.0)
    subject = _texture(rng, H, W, colour, rng.uniform(10, 35))
    img = np.where(mask[..., None] > 0, subject, img)
    sigma = rng.uniform(0.0, 8.0)
    img = img + rng.normal(0, sigma, img.shape).astype(np.float32)
    frame = np.clip(img, 0, 255).astype(np.uint8)
    ys, xs = np.nonzero(mask)
    bbox = (float(xs.min()), float(ys.min()), float(xs.max() + 1), float(ys.max() + 1))
    return frame, SceneTruth(bbox, mask.astype(bool), float(horizon_y), float(angle))


def broken_saliency_model(kind: str) -> bytes:
    """A tiny ONNX saliency model that misbehaves, for fault tests (needs ``onnx``).

    Both take a (1, 3, 12, 16) NCHW input and announce a (1, 1, 12, 16) map. With
    ``kind='fails'`` the map is reshaped to a size the tensor does not have, which fails
    only when the model runs; with ``kind='nan'`` it is the log of a negative number,
    NaN everywhere. Returns the serialised model.
    """
    from onnx import TensorProto, helper, numpy_helper

    if kind not in ("fails", "nan"):
        raise ValueError(f"kind must be 'fails' or 'nan', got {kind!r}")
    inits = [numpy_helper.from_array(np.array([0], np.int64), "idx")]
    nodes = [helper.make_node("Gather", ["x", "idx"], ["g"], axis=1)]
    if kind == "fails":
        inits.append(numpy_helper.from_array(np.array([1, 1, 12, 17], np.int64), "shape"))
        nodes.append(helper.make_node("Reshape", ["g", "shape"], ["y"]))
    else:
        inits.append(numpy_helper.from_array(np.array(-100.0, np.float32), "minus"))
        nodes += [helper.make_node("Add", ["g", "minus"], ["n"]), helper.make_node("Log", ["n"], ["y"])]
    graph = helper.make_graph(nodes, "g", [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 3, 12, 16])],
                              [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 1, 12, 16])], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8  # what onnxruntime >= 1.16 reads
    return model.SerializeToString()


def png_declaring(width: int, height: int) -> bytes:
    """A valid PNG whose header declares ``width × height`` pixels, with almost no data
    behind it: a decompression bomb for fault tests (74 bytes at any size).

    Examples
    --------
    >>> data = png_declaring(60000, 60000)
    >>> len(data), data[:4]
    (74, b'\\x89PNG')
    """
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)  # 8-bit RGB
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 1000))
            + chunk(b"IEND", b""))


def camera_clip(photo: np.ndarray, start, end, *, n: int = 120, frame_wh: tuple[int, int] = (640, 480),
                jitter: float = 1.5, seed: int = 2376609660) -> tuple[list[np.ndarray], list[tuple]]:
    """A hand-held clip: frames cut from ``photo`` by a camera going from ``start`` to
    ``end`` (``(x, y, w)`` of its window in photo pixels, eased in and out), with Gaussian
    hand-shake of ``jitter`` frame pixels. Returns the frames and the true windows.

    Examples
    --------
    >>> frames, windows = camera_clip(np.zeros((300, 400, 3), np.uint8), (0, 0, 200), (50, 20, 100), n=3)
    >>> len(frames), frames[0].shape, windows[0][2], windows[-1][2]
    (3, (480, 640, 3), 200.0, 100.0)
    """
    import cv2

    rng = np.random.RandomState(seed)
    W, H = frame_wh
    frames, windows = [], []
    for t in range(n):
        a = 0.5 - 0.5 * math.cos(math.pi * t / max(1, n - 1))
        x, y, w = (float(s + a * (e - s)) for s, e in zip(start, end))
        k = w / W
        x += rng.normal(0, jitter) * k
        y += rng.normal(0, jitter) * k
        M = np.float64([[k, 0, x], [0, k, y]])
        frames.append(cv2.warpAffine(photo, M, (W, H), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                     borderMode=cv2.BORDER_REFLECT))
        windows.append((x, y, w))
    return frames, windows
