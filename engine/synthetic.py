"""Generated element sets with known structure, for tests, benchmarks and the demo."""

from __future__ import annotations

import math

import numpy as np

from .elements import Elements, FeatureLine, SalientObject

__all__ = ["random_elements", "jitter_elements", "FRAME_SIZES"]

#: Landscape, portrait and square frames.
FRAME_SIZES = ((640, 480), (800, 450), (480, 640), (450, 800), (500, 500))


def _random_polygon(rng: np.random.RandomState, cx: float, cy: float, rx: float, ry: float) -> np.ndarray:
    """A star-shaped polygon around (cx, cy) inside the ellipse of radii (rx, ry)."""
    n = rng.randint(3, 9)
    angles = np.sort(rng.uniform(0, 2 * np.pi, n))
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
