"""Generated element sets with known structure, for tests, benchmarks and the demo."""

from __future__ import annotations

import math

import numpy as np

from .elements import Elements, FeatureLine, SalientObject

__all__ = ["random_elements", "jitter_elements", "camera_clip", "pan_clip", "make_scene", "make_hard_scene", "paste_subjects",
           "SceneTruth", "FRAME_SIZES", "HARD_FRAME_SIZES"]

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
    """Where things really are in a generated scene.

    ``subject_bbox`` and ``subject_mask`` are the main subject's (the one a person would
    pick: the largest and most salient). ``subject_boxes`` and ``subject_masks`` hold
    every subject, the main one first; left empty they are filled with the main one.
    ``horizon_y`` and ``horizon_angle_deg`` are None where the scene has no known
    horizon (a photograph with pasted subjects). ``traits`` names what makes the scene
    hard (see :func:`make_hard_scene`); empty for :func:`make_scene`.
    """

    subject_bbox: tuple[float, float, float, float]
    subject_mask: np.ndarray
    horizon_y: float | None  # at the frame's centre column
    horizon_angle_deg: float | None  # positive: the right end lower (image y down)
    subject_boxes: tuple = ()
    subject_masks: tuple = ()
    traits: frozenset = frozenset()

    def __post_init__(self) -> None:
        if not self.subject_boxes:
            object.__setattr__(self, "subject_boxes", (tuple(self.subject_bbox),))
        if not self.subject_masks:
            object.__setattr__(self, "subject_masks", (self.subject_mask,))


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


def _sky(rng: np.random.RandomState, W: int, H: int):
    """A horizon tilted by up to 6° at 28–72 % of the height and a sky graded from top to
    bottom: ``(horizon_y, angle_deg, below, sky)``, ``below`` the (H, W) mask of the
    ground and ``sky`` (H, W, 3) float32."""
    horizon_y = rng.uniform(0.28, 0.72) * H
    angle = rng.uniform(-6.0, 6.0)
    slope = math.tan(math.radians(angle))
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
    below = yy > horizon_y + (xx - W / 2) * slope
    sky_top = np.array([rng.uniform(170, 250), rng.uniform(120, 200), rng.uniform(60, 140)], np.float32)
    sky_bottom = np.clip(sky_top + rng.uniform(10, 50), 0, 255)
    t = (yy / H)[..., None]
    return horizon_y, angle, below, sky_top * (1 - t) + sky_bottom * t


def _ground_colour(rng: np.random.RandomState) -> np.ndarray:
    """The ground's base colour (3,) float32 in [10, 200], darker than the sky by a random
    contrast."""
    contrast = rng.uniform(0.35, 0.8)  # how much darker the ground is
    ground_base = np.array([rng.uniform(40, 120), rng.uniform(80, 160), rng.uniform(50, 130)], np.float32)
    return np.clip(ground_base * (1 - contrast) / 0.6 * 0.8 + 10, 10, 200)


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
    horizon_y, angle, below, sky = _sky(rng, W, H)
    ground = _texture(rng, H, W, _ground_colour(rng), rng.uniform(4, 14))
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


# ----------------------------------------------------------------------------------
# Harder generated pictures (issue 11): stripes, several subjects, a subject on the
# horizon or cut by the border, low contrast, busy backgrounds; and generated subjects
# pasted on real photographs.
# ----------------------------------------------------------------------------------

#: make_hard_scene's frame sizes: FRAME_SIZES, a small one and a wide one.
HARD_FRAME_SIZES = FRAME_SIZES + ((320, 240), (960, 540))

#: Strong subject colours (BGR): red, yellow, magenta, white, orange, blue, near-black.
_STRONG = np.array([[40, 40, 220], [30, 200, 240], [200, 60, 200], [235, 235, 235],
                    [20, 120, 240], [200, 90, 20], [30, 28, 25]], np.float32)
_SKIN = np.array([[120, 150, 205], [95, 125, 180], [60, 85, 130]], np.float32)
_TROUSERS = np.array([[110, 60, 40], [40, 38, 40], [90, 130, 150]], np.float32)
_SHAPES = ("ellipse", "rectangle", "blob", "person")


def _shape_labels(rng: np.random.RandomState, kind: str, cx: float, cy: float, sw: float, sh: float,
                  size_wh: tuple[int, int]) -> np.ndarray:
    """Rasterise a subject of bounding size about ``sw × sh`` centred on (cx, cy).

    Returns (H, W) uint8: 0 outside, 1 the body, 2 a person's head, 3 a person's legs.
    Parts outside the frame are cut off.
    """
    import cv2

    W, H = size_wh
    lab = np.zeros((H, W), np.uint8)
    if kind == "ellipse":
        cv2.ellipse(lab, (round(cx), round(cy)), (max(1, round(sw / 2)), max(1, round(sh / 2))),
                    rng.uniform(-30, 30), 0, 360, 1, -1)
    elif kind == "rectangle":
        angle = rng.uniform(-35, 35) if rng.rand() < 0.7 else 0.0
        pts = cv2.boxPoints(((cx, cy), (sw, sh), angle))
        cv2.fillPoly(lab, [np.round(pts).astype(np.int32)], 1)
    elif kind == "blob":
        t = np.linspace(0, 2 * np.pi, 72, endpoint=False)
        r = np.ones_like(t)
        for k in (2, 3, 4):
            r += rng.uniform(0, 0.13) * np.cos(k * t + rng.uniform(0, 2 * np.pi))
        r /= r.max()
        pts = np.stack([cx + sw / 2 * r * np.cos(t), cy + sh / 2 * r * np.sin(t)], -1)
        cv2.fillPoly(lab, [np.round(pts).astype(np.int32)], 1)
    elif kind == "person":
        y0 = cy - sh / 2
        legs_top, hip = y0 + 0.56 * sh, y0 + 0.6 * sh
        for side in (-1, 1):
            x_in, x_out = cx + side * 0.03 * sw, cx + side * 0.36 * sw
            leg = [(x_in, legs_top), (x_out, legs_top), (cx + side * 0.3 * sw, y0 + sh), (cx + side * 0.08 * sw, y0 + sh)]
            cv2.fillPoly(lab, [np.round(leg).astype(np.int32)], 3)
        ys = y0 + 0.19 * sh
        torso = [(cx - 0.4 * sw, ys), (cx + 0.4 * sw, ys), (cx + 0.5 * sw, ys + 0.07 * sh), (cx + 0.4 * sw, hip),
                 (cx - 0.4 * sw, hip), (cx - 0.5 * sw, ys + 0.07 * sh)]
        cv2.fillPoly(lab, [np.round(torso).astype(np.int32)], 1)
        cv2.circle(lab, (round(cx), round(y0 + 0.105 * sh)), max(1, round(0.1 * sh)), 2, -1)
    else:
        raise ValueError(f"kind must be one of {_SHAPES}, got {kind!r}")
    return lab


def _subject_size(rng: np.random.RandomState, kind: str, short: float, lo: float, hi: float) -> tuple[float, float]:
    """(sw, sh) of a subject whose sides are ``lo``–``hi`` of the frame's short side
    (a person: 1.35 times that tall, 0.36–0.46 as wide as tall)."""
    if kind == "person":
        sh = rng.uniform(lo, hi) * 1.35 * short
        return sh * rng.uniform(0.36, 0.46), sh
    sw = rng.uniform(lo, hi) * short
    sh = float(np.clip(sw * math.exp(rng.uniform(-0.9, 0.9)), lo * short, hi * short))
    return sw, sh


def _ramp(rng: np.random.RandomState, h: int, w: int) -> np.ndarray:
    """(h, w) float32 linear ramp in [-1, 1] along a random direction: light from one side."""
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    a = rng.uniform(0, 2 * np.pi)
    p = (xx - w / 2) * math.cos(a) + (yy - h / 2) * math.sin(a)
    return p / max(1.0, float(np.abs(p).max()))


def _fill(rng: np.random.RandomState, pattern: str, h: int, w: int, colour: np.ndarray,
          second: np.ndarray | None = None, *, amp: float = 20.0) -> np.ndarray:
    """(h, w, 3) float32 paint: 'shaded' (one colour lit from a side, by at most ``amp``
    levels), 'textured' (:func:`_texture` of amplitude ``amp``) or 'striped' (hard
    stripes of ``colour`` and ``second``, 5–11 across the longer side)."""
    if pattern == "shaded":  # the shading's swing kept under amp, so a faint subject stays apart from the background
        g = min(rng.uniform(0.06, 0.18), amp / max(1.0, float(colour.max())))
        return colour[None, None, :] * (1 + g * _ramp(rng, h, w))[..., None]
    if pattern == "textured":
        return _texture(rng, h, w, colour, amp)
    if pattern == "striped":
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        a = rng.uniform(0, np.pi)
        width = max(h, w) / rng.uniform(5, 11)
        t = (np.floor((xx * math.cos(a) + yy * math.sin(a)) / width) % 2)[..., None]
        shade = (1 + rng.uniform(0.0, 0.1) * _ramp(rng, h, w))[..., None]
        return (colour[None, None, :] * (1 - t) + second[None, None, :] * t) * shade
    raise ValueError(f"pattern must be 'shaded', 'textured' or 'striped', got {pattern!r}")


def _local_refs(img: np.ndarray, mask: np.ndarray, below: np.ndarray | None) -> list[np.ndarray]:
    """Mean background colours under ``mask``: of its sky and ground parts separately
    (each that holds 10% of it), so a subject on the horizon stands out from both."""
    if below is None:
        return [img[mask].mean(0)]
    n = mask.sum()
    refs = [img[mask & part].mean(0) for part in (below, ~below) if (mask & part).sum() >= 0.1 * n]
    return refs or [img[mask].mean(0)]


def _palette_distance(refs: list[np.ndarray]) -> np.ndarray:
    """Each palette colour's distance from ``refs``: colours (3,) or pixels (N, 3), whose
    mean distance counts (a grey mean of black and white pixels is not grey); the
    nearest ref counts."""
    return np.min([np.linalg.norm(_STRONG[:, None, :] - np.reshape(r, (-1, 3))[None], axis=2).mean(1)
                   for r in refs], axis=0)


def _strong_colour(rng: np.random.RandomState, refs: list[np.ndarray], *, avoid: np.ndarray | None = None) -> np.ndarray:
    """One of the three palette colours farthest from ``refs`` (see _palette_distance)."""
    dist = _palette_distance(refs)
    if avoid is not None:
        dist = np.where(np.linalg.norm(_STRONG - avoid, axis=1) < 60, -1, dist)
    top = np.argsort(-dist)[:3]
    return _STRONG[top[rng.choice(3, p=(0.5, 0.3, 0.2))]] * rng.uniform(0.88, 1.0)


def _faint_colour(rng: np.random.RandomState, ref: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """A colour ``lo``–``hi`` away (RGB distance) from ``ref``, mostly lighter or darker."""
    for _ in range(20):
        d = rng.normal(0, 0.5, 3) + rng.choice([-1, 1])
        d /= np.linalg.norm(d)
        c = np.clip(ref + d * rng.uniform(lo, hi), 8, 247)
        if np.linalg.norm(c - ref) >= lo:
            return c.astype(np.float32)
    return np.clip(ref + (60 if ref.mean() < 128 else -60), 8, 247).astype(np.float32)


def _far_palette(rng: np.random.RandomState, ref: np.ndarray) -> np.ndarray:
    """A random palette colour, or the farthest one from ``ref`` if it is near it."""
    c = _STRONG[rng.randint(len(_STRONG))]
    return c if np.linalg.norm(c - ref) >= 80 else _STRONG[np.argmax(np.linalg.norm(_STRONG - ref, axis=1))]


def _toward(ref: np.ndarray, colour: np.ndarray, distance: float) -> np.ndarray:
    """The colour on the way from ``ref`` to ``colour`` at most ``distance`` from ``ref``."""
    d = colour - ref
    n = float(np.linalg.norm(d))
    return (ref + d * min(1.0, distance / max(n, 1e-6))).astype(np.float32)


def _place(rng: np.random.RandomState, mode: str, sw: float, sh: float, size_wh: tuple[int, int],
           horizon=None) -> tuple[float, float]:
    """A centre for a ``sw × sh`` subject: 'free' (inside the middle 76%), 'border' (cut
    by one side or a corner: 3–35% of it out of the frame) or 'horizon' (sitting on or
    straddling ``horizon = (y_at_centre, slope)``)."""
    W, H = size_wh

    def free(extent, side, margin):
        lo, hi = margin * side + extent / 2, (1 - margin) * side - extent / 2
        return rng.uniform(lo, hi) if hi > lo else side / 2

    cx, cy = free(sw, W, 0.12), free(sh, H, 0.12)
    if mode == "border":
        sides = [rng.randint(4)]
        if rng.rand() < 0.25:
            sides.append((sides[0] + 1 + 2 * rng.randint(2)) % 4)  # an adjacent side: a corner
        for side in sides:
            f = rng.uniform(0.03, 0.35 if len(sides) == 1 else 0.2)
            if side == 0:
                cx = sw / 2 - f * sw
            elif side == 1:
                cx = W - sw / 2 + f * sw
            elif side == 2:
                cy = sh / 2 - f * sh
            else:
                cy = H - sh / 2 + f * sh
    elif mode == "horizon":
        y_h = horizon[0] + (cx - W / 2) * horizon[1]
        if rng.rand() < 0.5:  # standing on it
            cy = y_h - sh / 2 + rng.uniform(0.03, 0.15) * sh
        else:
            cy = y_h + rng.uniform(-0.3, 0.3) * sh
    elif mode != "free":
        raise ValueError(f"mode must be 'free', 'border' or 'horizon', got {mode!r}")
    return float(cx), float(cy)


def _bbox(mask: np.ndarray) -> tuple[float, float, float, float]:
    ys, xs = np.nonzero(mask)
    return float(xs.min()), float(ys.min()), float(xs.max() + 1), float(ys.max() + 1)


def _boxes_apart(a, b, gap: float) -> bool:
    return a[2] + gap <= b[0] or b[2] + gap <= a[0] or a[3] + gap <= b[1] or b[3] + gap <= a[1]


def _paint(rng: np.random.RandomState, img: np.ndarray, lab: np.ndarray, pattern: str, colour: np.ndarray,
           second: np.ndarray | None, amp: float, *, person_faint: bool = False) -> tuple[slice, slice, np.ndarray]:
    """The paint of one subject over its box: (rows, cols, (h, w, 3) float32); a
    person's head is skin and their legs trousers."""
    x0, y0, x1, y1 = (int(v) for v in _bbox(lab > 0))
    rows, cols = slice(y0, y1), slice(x0, x1)
    h, w = y1 - y0, x1 - x0
    paint = _fill(rng, pattern, h, w, colour, second, amp=amp)
    part = lab[rows, cols]
    if (part == 2).any() or (part == 3).any():
        skin = _SKIN[rng.randint(len(_SKIN))] * rng.uniform(0.9, 1.05)
        trousers = _TROUSERS[rng.randint(len(_TROUSERS))] * rng.uniform(0.85, 1.1)
        if person_faint:  # a faint person: head and legs as faint as the body
            bg = img[rows, cols][part > 0].mean(0)
            skin, trousers = _toward(bg, skin, np.linalg.norm(colour - bg)), _toward(bg, trousers, np.linalg.norm(colour - bg))
        shade = (1 + 0.08 * _ramp(rng, h, w))[..., None]
        paint = np.where((part == 2)[..., None], skin * shade, paint)
        paint = np.where((part == 3)[..., None], trousers * shade, paint)
    return rows, cols, paint.astype(np.float32)


def _hard_background(rng: np.random.RandomState, W: int, H: int, *, calm: bool):
    """Sky over textured ground with a tilted horizon; clouds, pebbles and tufts and
    strong ground texture unless ``calm``. Returns (img float32, horizon_y, angle,
    below, busy)."""
    import cv2

    horizon_y, angle, below, sky = _sky(rng, W, H)
    busy = False
    if rng.rand() < (0.25 if calm else 0.5):  # clouds: soft low-frequency whitening
        field = cv2.resize(rng.normal(0, 1, (6, 8)).astype(np.float32), (W, H), interpolation=cv2.INTER_CUBIC)
        cover = np.clip((field - rng.uniform(0.2, 0.9)) * rng.uniform(0.3, 0.6), 0, 0.6)[..., None]
        sky = sky * (1 - cover) + np.float32([238, 236, 232]) * cover
        busy = not calm
    ground_base = _ground_colour(rng)
    amp = rng.uniform(4, 12) if calm else rng.uniform(4, 30)
    busy |= amp > 18
    ground = _texture(rng, H, W, ground_base, amp)
    img = np.where(below[..., None], ground, sky).astype(np.float32)
    if not calm and rng.rand() < 0.4:  # pebbles and tufts on the ground: small, not subjects
        short = min(W, H)
        for _ in range(rng.randint(10, 40)):
            x, y = rng.uniform(0, W), rng.uniform(horizon_y + 0.05 * H, H)
            r = rng.uniform(0.005, 0.02) * short
            c = np.clip(ground_base + rng.choice([-1, 1]) * rng.uniform(15, 35), 0, 255)
            cv2.ellipse(img, (round(x), round(y)), (max(1, round(r * rng.uniform(1, 2))), max(1, round(r))),
                        rng.uniform(0, 180), 0, 360, tuple(float(v) for v in c), -1)
        busy = True
    return img, float(horizon_y), float(angle), below, busy


def _other_shape(rng: np.random.RandomState, size_wh: tuple[int, int], short: float, scale: tuple[float, float],
                 sides: tuple[float, float], centre: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Another subject's shape: a kind drawn as for the main one, sized ``sides`` of the
    short side times a factor drawn from ``scale``, centred within the ``centre`` share
    of the frame. Returns its labels (:func:`_shape_labels`) and its mask."""
    W, H = size_wh
    k = _SHAPES[rng.choice(4, p=(0.3, 0.25, 0.3, 0.15))]
    s = rng.uniform(*scale)
    sw, sh = _subject_size(rng, k, short, sides[0] * s, sides[1] * s)
    cx, cy = rng.uniform(centre[0] * W, centre[1] * W), rng.uniform(centre[0] * H, centre[1] * H)
    lab = _shape_labels(rng, k, cx, cy, sw, sh, (W, H))
    return lab, lab > 0


def _fainter(rng: np.random.RandomState, ref: np.ndarray, main_contrast: float) -> tuple[np.ndarray, str, float]:
    """Another subject's colour (away from ``ref``, what is around it, by 40–60 % of the
    main subject's contrast, at most 50–80), pattern and texture amplitude."""
    colour = _toward(ref, _far_palette(rng, ref), min(main_contrast * rng.uniform(0.4, 0.6), rng.uniform(50, 80)))
    pattern = "shaded" if rng.rand() < 0.6 else "textured"
    return colour, pattern, rng.uniform(4, 12)


def _other_subjects(rng: np.random.RandomState, img: np.ndarray, main: np.ndarray, main_contrast: float, n: int,
                    below: np.ndarray, near_line: np.ndarray) -> list:
    """Up to ``n`` (mask, paint) subjects smaller (at most 0.45 of ``main``'s area) and
    fainter than the main one, apart from it and from each other and off the horizon."""
    H, W = main.shape
    short = min(W, H)
    layers = []
    boxes = [_bbox(main)]
    for _ in range(n):
        for attempt in range(25):
            lab2, m2 = _other_shape(rng, (W, H), short, (0.3, 0.55), (0.16, 0.42), (0.05, 0.95))
            if m2.sum() < 0.002 * W * H or m2.sum() > 0.45 * main.sum() or (m2 & near_line).any():
                continue  # a speck, too big, or across the horizon (faint against both is impossible)
            b2 = _bbox(m2)
            if all(_boxes_apart(b2, b, 0.03 * short) for b in boxes):
                break
        else:
            continue
        ref2 = _local_refs(img, m2, below)[0]
        c2, p2, amp2 = _fainter(rng, ref2, main_contrast)
        amp2 = min(amp2, 0.3 * float(np.linalg.norm(c2 - ref2)))  # texture fainter than the colour
        layers.append((m2, _paint(rng, img, lab2, p2, c2, None, amp2, person_faint=True)))
        boxes.append(b2)
    return layers


def make_hard_scene(rng: np.random.RandomState, *, size_wh: tuple[int, int] | None = None,
                    subjects: bool = True):
    """A harder generated photograph: sky, ground and horizon, a main subject and up to
    two smaller, fainter ones.

    What varies with ``rng`` (and is named in ``truth.traits`` where it happens):

    - the main subject's paint: 'textured', 'striped' (hard stripes of two strong
      colours, or of one and a darker shade of it) or 'shaded' (one colour lit from a
      side);
    - its shape: an ellipse, a rotated rectangle, a smooth blob or a 'person' (skin
      head, painted body, dark legs);
    - 'several': one or two more subjects, each at most 0.45 of the main one's area,
      apart from it and off the horizon, and fainter (their colour at 0.4–0.6 of its
      distance from the background, and at most 50–80 from it);
    - 'touches_border': the main subject cut by a side or a corner of the frame;
    - 'touches_horizon': it stands on or straddles the horizon;
    - 'low_contrast': its colour only 35–55 (RGB distance) from the background under
      it, which then is calm (weak texture, little noise), and it lies wholly in the sky
      or on the ground;
    - 'busy_background': clouds, pebbles and tufts, or strong ground texture;
    - frame sizes from :data:`HARD_FRAME_SIZES`, sensor noise, a lighting gradient.

    Parameters
    ----------
    rng : numpy.random.RandomState
    size_wh : tuple of int, optional
        Frame size; drawn from :data:`HARD_FRAME_SIZES` if not given.
    subjects : bool, optional
        False renders the very same scene (the same draws from ``rng``, the same noise)
        without its subjects: the background the truth is measured against.

    Returns
    -------
    frame : ndarray of shape (H, W, 3), uint8
        BGR picture.
    truth : SceneTruth
        The main subject's box and mask, every subject's (main first, masks disjoint),
        the horizon and the traits. Masks are exactly the painted pixels.

    Examples
    --------
    >>> frame, truth = make_hard_scene(np.random.RandomState(0), size_wh=(320, 240))
    >>> frame.shape, truth.subject_bbox == truth.subject_boxes[0]
    ((240, 320, 3), True)
    """
    import cv2

    W, H = size_wh if size_wh is not None else HARD_FRAME_SIZES[rng.randint(len(HARD_FRAME_SIZES))]
    n_subjects = int(rng.choice([1, 2, 3], p=(0.45, 0.35, 0.2)))
    low = rng.rand() < 0.22
    pattern = ("textured", "striped", "shaded")[rng.choice(3, p=(0.35, 0.35, 0.3))]
    mode = ("free", "border", "horizon")[rng.choice(3, p=(0.45, 0.3, 0.25))]
    if low and mode == "horizon":
        mode = "free"
    kind = _SHAPES[rng.choice(4, p=(0.3, 0.25, 0.3, 0.15))] if not low else _SHAPES[rng.randint(3)]
    img, horizon_y, angle, below, busy = _hard_background(rng, W, H, calm=low)
    near_line = cv2.dilate(below.astype(np.uint8), np.ones((7, 7), np.uint8)) != cv2.erode(
        below.astype(np.uint8), np.ones((7, 7), np.uint8))  # within 3 pixels of the horizon

    lab, kind, low = _hard_main_shape(rng, kind, mode, low, (W, H), (horizon_y, math.tan(math.radians(angle))),
                                      near_line)
    mask = lab > 0
    refs = _local_refs(img, mask, below)
    colour, second, amp = _hard_main_colours(rng, refs, pattern, low)
    main_contrast = min(float(np.linalg.norm(colour - r)) for r in refs)
    layers = [(mask, _paint(rng, img, lab, pattern, colour, second, amp, person_faint=low))]
    layers += _other_subjects(rng, img, mask, main_contrast, n_subjects - 1, below, near_line)
    boxes = [_bbox(m) for m, _ in layers]
    frame = _hard_finish(rng, img, layers if subjects else [], low)

    traits = _scene_traits(pattern, kind, len(layers), mask)
    grown = cv2.dilate(mask.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    if (grown & below).any() and (grown & ~below).any():
        traits.add("touches_horizon")
    if low:
        traits.add("low_contrast")
    if busy:
        traits.add("busy_background")
    return frame, SceneTruth(boxes[0], mask, horizon_y, angle, subject_boxes=tuple(boxes),
                             subject_masks=tuple(m for m, _ in layers), traits=frozenset(traits))


def _hard_main_shape(rng: np.random.RandomState, kind: str, mode: str, low: bool, size_wh: tuple[int, int],
                     horizon: tuple[float, float], near_line: np.ndarray) -> tuple[np.ndarray, str, bool]:
    """The main subject's labels (:func:`_shape_labels`), tried until it is big enough
    (and, when faint, off the horizon); then its kind and faintness, which fall back to
    a centred ellipse of any contrast when nothing fitted (a faint subject in a thin sky)."""
    W, H = size_wh
    short = min(W, H)
    for attempt in range(30):
        sw, sh = _subject_size(rng, kind, short, 0.16, 0.42)
        cx, cy = _place(rng, mode if attempt < 20 else "free", sw, sh, (W, H), horizon)
        lab = _shape_labels(rng, kind, cx, cy, sw, sh, (W, H))
        mask = lab > 0
        if mask.sum() >= 0.02 * W * H and not (low and (mask & near_line).any()):
            return lab, kind, low
    return _shape_labels(rng, "ellipse", W / 2, H / 2, 0.3 * short, 0.25 * short, (W, H)), "ellipse", False


def _hard_main_colours(rng: np.random.RandomState, refs: list[np.ndarray], pattern: str,
                       low: bool) -> tuple[np.ndarray, np.ndarray | None, float]:
    """The main subject's colour, second (stripe) colour and texture amplitude: faint
    (35–55 from the background ``refs[0]``, stripes fainter still) when ``low``, else a
    strong colour and a darker shade of it or another strong one."""
    if low:
        colour = _faint_colour(rng, refs[0], 35, 55)
        second = refs[0] + (colour - refs[0]) * 0.5 if pattern == "striped" else None  # fainter still
        return colour, second, rng.uniform(5, 10)
    colour = _strong_colour(rng, refs)
    if rng.rand() < 0.5 and colour.mean() > 60:
        second = colour * rng.uniform(0.4, 0.6)  # a darker shade of it
    else:
        second = _strong_colour(rng, refs, avoid=colour)
    return colour, second, rng.uniform(10, 35)


def _hard_finish(rng: np.random.RandomState, img: np.ndarray, layers: list, low: bool) -> np.ndarray:
    """The subjects of ``layers`` painted on ``img`` (in place), a lighting gradient and
    sensor noise (fainter when ``low``): the uint8 frame."""
    H, W = img.shape[:2]
    for m, (rows, cols, paint) in layers:
        region = img[rows, cols]
        sel = m[rows, cols]
        region[sel] = paint[sel]
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
    a = rng.uniform(0, 2 * np.pi)
    light = 1 + rng.uniform(0, 0.2) * ((xx / W - 0.5) * math.cos(a) + (yy / H - 0.5) * math.sin(a))
    img = img * light[..., None]
    sigma = rng.uniform(0.0, 5.0) if low else rng.uniform(0.0, 12.0)
    img = img + rng.normal(0, sigma, img.shape).astype(np.float32)
    return np.clip(img, 0, 255).astype(np.uint8)


def _scene_traits(pattern: str, kind: str, n_subjects: int, mask: np.ndarray) -> set:
    """The traits :func:`make_hard_scene` and :func:`paste_subjects` share: the main
    subject's pattern, 'person', 'several' and 'touches_border'."""
    traits = {pattern}
    if kind == "person":
        traits.add("person")
    if n_subjects > 1:
        traits.add("several")
    if mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any():
        traits.add("touches_border")
    return traits


def _around(img: np.ndarray, mask: np.ndarray, *, at_most: int = 4000) -> np.ndarray:
    """(N, 3) pixels of ``img`` under ``mask`` and in a ring around it (a tenth of its
    size wide), evenly subsampled: what a pasted subject must stand out from."""
    import cv2

    x0, y0, x1, y1 = _bbox(mask)
    r = max(2, round(0.1 * max(x1 - x0, y1 - y0)))
    grown = cv2.dilate(mask.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))) > 0
    px = img[grown]
    return px[:: max(1, len(px) // at_most)]


def _random_crop(photo: np.ndarray, rng: np.random.RandomState, size_wh: tuple[int, int]) -> np.ndarray:
    """A random window of ``photo`` shaped like ``size_wh``, 60–100% of the largest
    such, resized to ``size_wh``."""
    import cv2

    W, H = (int(v) for v in size_wh)
    ph, pw = photo.shape[:2]
    k = min(pw / W, ph / H) * rng.uniform(0.6, 1.0)
    cw, ch = W * k, H * k
    x0, y0 = rng.uniform(0, pw - cw), rng.uniform(0, ph - ch)
    if k > 1:  # shrinking: INTER_AREA, which works with resize only, so crop then resize
        crop = photo[int(y0):int(y0) + max(1, round(ch)), int(x0):int(x0) + max(1, round(cw))]
        return cv2.resize(crop, (W, H), interpolation=cv2.INTER_AREA)
    M = np.float64([[1 / k, 0, -x0 / k], [0, 1 / k, -y0 / k]])
    return cv2.warpAffine(photo, M, (W, H), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)


def paste_subjects(background: np.ndarray, rng: np.random.RandomState, *, size_wh: tuple[int, int] | None = None,
                   n_subjects: int | None = None, feather: float = 1.5, subjects: bool = True):
    """A real photograph with one or two generated subjects pasted on it, masks known.

    The main subject (the first) is 20–45% of the short side, placed where the photo is
    calm and like its average and painted in the strong colour farthest from the photo under it; a second
    one is at most 0.45 of its area, apart from it and fainter. Paints are 'shaded',
    'textured', 'striped' or 'photo' (the photo's own light and shade from elsewhere,
    tinted); shapes as in :func:`make_hard_scene`, and the main one is cut by the frame's
    border in about one scene in five.

    Parameters
    ----------
    background : ndarray of shape (h, w, 3), uint8
        BGR photograph (grey and BGRA are accepted, as by the engine).
    rng : numpy.random.RandomState
    size_wh : tuple of int, optional
        Frame size: a random crop of 60–100% of the largest ``size_wh``-shaped window,
        resized. If not given, the photograph at its own size, not cropped.
    n_subjects : int, optional
        1 or 2; drawn if not given.
    feather : float, optional
        Edge softness (Gaussian sigma, pixels). Only pixels inside a mask change: the
        subject is blended over the photo with alpha = mask × blur(mask), about 0.6 on
        the mask's outermost pixels. That feather band is the mask's outer
        ``3 · feather`` pixels; deeper in, the subject is opaque (alpha > 0.99). No
        shadow. 0 gives hard edges.
    subjects : bool, optional
        False gives the same frame (the same draws from ``rng``) with nothing pasted.

    Returns
    -------
    frame : ndarray of shape (H, W, 3), uint8
    truth : SceneTruth
        Main subject first; no horizon (``horizon_y`` is None). Pixels outside the
        masks are the (cropped, resized) photo's, exactly.

    Examples
    --------
    >>> photo = np.full((120, 160, 3), 90, np.uint8)
    >>> frame, truth = paste_subjects(photo, np.random.RandomState(0))
    >>> bool((frame[~truth.subject_mask] == 90).all()), truth.horizon_y is None
    (True, True)
    """
    import cv2

    from .validate import as_bgr8

    photo = as_bgr8(background, name="background")
    if n_subjects is not None and n_subjects not in (1, 2):
        raise ValueError(f"n_subjects must be 1 or 2, got {n_subjects!r}")
    if feather < 0 or not math.isfinite(feather):
        raise ValueError(f"feather must be a finite number >= 0, got {feather!r}")
    if size_wh is not None:
        photo = _random_crop(photo, rng, size_wh)
    n = int(rng.choice([1, 2], p=(0.6, 0.4))) if n_subjects is None else n_subjects
    img = photo.astype(np.float32)
    gray = cv2.cvtColor(photo, cv2.COLOR_BGR2GRAY).astype(np.float32)

    lab, kind = _calm_place(rng, img)
    mask = lab > 0
    px = _around(img, mask)
    ref = px.mean(0)
    colour = _strong_colour(rng, [px])
    pattern = ("shaded", "textured", "striped", "photo")[rng.choice(4, p=(0.25, 0.25, 0.3, 0.2))]
    layers = [(mask, _pasted_paint(rng, img, gray, lab, colour, pattern, rng.uniform(10, 30), False))]
    if n == 2:
        layers += _pasted_second(rng, img, gray, mask, float(np.linalg.norm(colour - ref)))
    boxes = [_bbox(m) for m, _ in layers]
    out = _blend(rng, img, layers, feather)
    frame = np.clip(np.round(out), 0, 255).astype(np.uint8) if subjects else photo.copy()
    traits = _scene_traits(pattern, kind, len(layers), mask) | {"pasted"}
    return frame, SceneTruth(boxes[0], mask, None, None, subject_boxes=tuple(boxes),
                             subject_masks=tuple(m for m, _ in layers), traits=frozenset(traits))


def _pasted_paint(rng: np.random.RandomState, img: np.ndarray, gray: np.ndarray, lab: np.ndarray,
                  colour: np.ndarray, pattern: str, amp: float, faint: bool) -> tuple[slice, slice, np.ndarray]:
    """A pasted subject's paint (:func:`_paint`); 'photo' is the photo's own light and
    shade (``gray``) from elsewhere, tinted with ``colour``."""
    H, W = gray.shape
    if pattern == "photo":
        x0, y0, x1, y1 = (int(v) for v in _bbox(lab > 0))
        h, w = y1 - y0, x1 - x0
        sy, sx = rng.randint(0, H - h + 1), rng.randint(0, W - w + 1)
        g = gray[sy:sy + h, sx:sx + w]
        g = (g - g.mean()) / (g.std() + 1e-3)
        rows, cols = slice(y0, y1), slice(x0, x1)
        return rows, cols, (colour[None, None, :] * (1 + 0.18 * np.clip(g, -2, 2))[..., None]).astype(np.float32)
    second = colour * rng.uniform(0.4, 0.6) if (pattern == "striped" and rng.rand() < 0.5) else \
        _strong_colour(rng, [colour], avoid=colour)
    return _paint(rng, img, lab, pattern, colour, second, amp, person_faint=faint)


def _calm_place(rng: np.random.RandomState, img: np.ndarray) -> tuple[np.ndarray, str]:
    """The main pasted subject's labels and kind: of a few tries (cut by the border in
    one scene in five), where the photo is calmest, most like its average (not on its
    own subject) and a palette colour stands out most; a centred ellipse when every try
    was cut too much."""
    H, W = img.shape[:2]
    short = min(W, H)
    best = None
    kind = _SHAPES[rng.choice(4, p=(0.3, 0.25, 0.3, 0.15))]
    mode = "border" if rng.rand() < 0.2 else "free"
    overall = img.reshape(-1, 3).mean(0)
    for attempt in range(12):
        sw, sh = _subject_size(rng, kind, short, 0.2, 0.45)
        cx, cy = _place(rng, mode, sw, sh, (W, H))
        lab = _shape_labels(rng, kind, cx, cy, sw, sh, (W, H))
        mask = lab > 0
        if mask.sum() < 0.025 * W * H:
            continue
        px = _around(img, mask)
        ref = px.mean(0)
        score = (float(_palette_distance([px]).max()) - 1.5 * float(px.std(0).mean())
                 - 0.5 * float(np.linalg.norm(ref - overall)))
        if best is None or score > best[0]:
            best = (score, lab)
    if best is None:
        return _shape_labels(rng, "ellipse", W / 2, H / 2, 0.3 * short, 0.3 * short, (W, H)), "ellipse"
    return best[1], kind


def _pasted_second(rng: np.random.RandomState, img: np.ndarray, gray: np.ndarray, main: np.ndarray,
                   main_contrast: float) -> list:
    """A second pasted subject as ``[(mask, paint)]``, or none when 25 tries found no
    place: at most 0.45 of ``main``'s area, apart from it, and fainter."""
    H, W = main.shape
    short = min(W, H)
    main_box = _bbox(main)
    for attempt in range(25):
        lab2, m2 = _other_shape(rng, (W, H), short, (0.35, 0.6), (0.2, 0.45), (0.08, 0.92))
        if m2.sum() < 0.003 * W * H or m2.sum() > 0.45 * main.sum():
            continue
        if _boxes_apart(_bbox(m2), main_box, 0.03 * short):
            c2, p2, amp2 = _fainter(rng, img[m2].mean(0), main_contrast)
            return [(m2, _pasted_paint(rng, img, gray, lab2, c2, p2, amp2, True))]
    return []


def _blend(rng: np.random.RandomState, img: np.ndarray, layers: list, feather: float) -> np.ndarray:
    """The pasted subjects, with grain, blended over ``img`` with alpha = mask ×
    blur(mask) (the mask itself when ``feather`` is 0)."""
    import cv2

    out = img.copy()
    for m, (rows, cols, paint) in layers:
        paint = paint + rng.normal(0, rng.uniform(1.5, 4.0), paint.shape).astype(np.float32)  # grain
        mf = m.astype(np.float32)
        alpha = mf * cv2.GaussianBlur(mf, (0, 0), feather) if feather > 0 else mf
        a = alpha[rows, cols][..., None]
        out[rows, cols] = out[rows, cols] * (1 - a) + paint * a
    return out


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



def pan_clip(photo: np.ndarray, n: int, *, frame_wh: tuple[int, int] = (640, 480), seed: int = 0) -> list[np.ndarray]:
    """A hand-held pan from left to right over ``photo`` (:func:`camera_clip`): a window
    of 1/1.3 of the largest of ``frame_wh``'s aspect, at mid-height, from the left edge
    to 80 % of the way right. The seascape pan of issue 8 (``tools/probe_faults.py``).

    Examples
    --------
    >>> frames = pan_clip(np.zeros((300, 400, 3), np.uint8), 3, frame_wh=(64, 48))
    >>> len(frames), frames[0].shape
    (3, (48, 64, 3))
    """
    H, W = photo.shape[:2]
    w, h = frame_wh
    cw = w * min(W / (w * 1.3), H / (h * 1.3))
    y = (H - cw * h / w) / 2
    frames, _ = camera_clip(photo, (0.0, y, cw), (0.8 * (W - cw), y, cw), n=n, frame_wh=frame_wh, seed=seed)
    return frames
