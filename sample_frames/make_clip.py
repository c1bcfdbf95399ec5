"""Make ``clips/pan.avi``: a virtual hand-held camera over ``coffee.png``.

The camera pans slowly left to right and zooms in a little, with a seeded hand-shake
(smoothed random walk, a few pixels). ``clips/pan.truth.json`` records, per frame, the
true window ``[x, y, w, h]`` in the photo's pixels: the ground-truth camera motion for
stability tests.

Window convention: ``x, y`` is the top-left corner of the window's top-left pixel's
*edge* (pixel ``[0, 0]`` covers ``[0, 1) x [0, 1)``), so the photo's pixel centre
``(x + (u + 0.5) * w / W - 0.5, ...)`` is what output pixel column ``u`` shows; the
frame is the window resampled bilinearly to ``W x H``.

Run from anywhere: ``python sample_frames/make_clip.py``.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from adapters.video import VideoSink

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "coffee.png"
OUT = HERE / "clips" / "pan.avi"
TRUTH = HERE / "clips" / "pan.truth.json"
SIZE_WH = (480, 360)
FPS = 15
N_FRAMES = 45
SEED = 20120601
SHAKE_PX = 2.5  # standard deviation of the hand-shake offset, photo pixels


def windows(photo_wh: tuple[int, int], *, n: int = N_FRAMES, seed: int = SEED) -> np.ndarray:
    """(n, 4) float64 windows ``[x, y, w, h]``: a smooth pan and zoom plus shake."""
    pw, ph = photo_wh
    aspect = SIZE_WH[1] / SIZE_WH[0]
    t = np.linspace(0.0, 1.0, n)
    ease = 0.5 - 0.5 * np.cos(np.pi * t)  # starts and stops gently
    w = 500.0 - 100.0 * ease  # zoom in: 500 -> 400 px wide
    h = w * aspect
    cx = 255.0 + 90.0 * ease  # pan left to right
    cy = 200.0 - 10.0 * ease
    rng = np.random.RandomState(seed)
    # hand-shake: white noise through a short moving average, then scaled
    kernel = np.ones(4) / 4.0
    shake = np.stack([np.convolve(rng.standard_normal(n + 3), kernel, mode="valid") for _ in range(2)], 1)
    shake *= SHAKE_PX / shake.std(axis=0)
    x = np.clip(cx - w / 2 + shake[:, 0], 0.0, pw - w)
    y = np.clip(cy - h / 2 + shake[:, 1], 0.0, ph - h)
    return np.stack([x, y, w, h], 1)


def render(photo: np.ndarray, window_xywh) -> np.ndarray:
    """The frame a camera looking at ``window_xywh`` of ``photo`` sees (SIZE_WH, BGR)."""
    x, y, w, h = window_xywh
    sx, sy = w / SIZE_WH[0], h / SIZE_WH[1]
    # destination pixel centre (u, v) -> source point; pixel centres sit at +0.5
    m = np.array([[sx, 0.0, x + 0.5 * sx - 0.5], [0.0, sy, y + 0.5 * sy - 0.5]])
    return cv2.warpAffine(photo, m, SIZE_WH, flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                          borderMode=cv2.BORDER_REFLECT)


def main() -> None:
    photo = cv2.imread(str(SOURCE), cv2.IMREAD_COLOR)
    if photo is None:
        raise SystemExit(f"cannot read {SOURCE}")
    wins = windows((photo.shape[1], photo.shape[0]))
    with VideoSink(OUT, fps=FPS) as sink:
        for win in wins:
            sink.write(render(photo, win))
    truth = {
        "source": SOURCE.name,
        "source_size_wh": [photo.shape[1], photo.shape[0]],
        "clip": OUT.name,
        "size_wh": list(SIZE_WH),
        "fps": FPS,
        "frame_count": len(wins),
        "seed": SEED,
        "shake_px": SHAKE_PX,
        "window": "[x, y, w, h] in source pixels; x, y at pixel edges; frame = window resampled bilinearly",
        "frames": [{"index": i, "window_xywh": [round(float(v), 3) for v in win]} for i, win in enumerate(wins)],
    }
    TRUTH.write_text(json.dumps(truth, indent=1) + "\n", encoding="utf-8")
    print(f"{OUT.relative_to(HERE)}: {len(wins)} frames {SIZE_WH[0]}x{SIZE_WH[1]} at {FPS} fps, "
          f"{OUT.stat().st_size / 1e6:.2f} MB; truth in {TRUTH.relative_to(HERE)}")


if __name__ == "__main__":
    main()
