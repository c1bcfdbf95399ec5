"""``recompose demo``: the main job on the sample frames, with pictures to look at."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable

import cv2
import numpy as np

from engine import CropConfig, CropSolver

from .cli import EXIT_BAD_INPUT, EXIT_OK, crop_record
from .draw import blank_canvas, draw_crop_overlay
from .files import InputError, json_line, read_elements, write_image

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".webp", ".bmp", ".tif", ".tiff")


def _picture_for(elements_path: Path, width: int, height: int) -> tuple[np.ndarray, str]:
    for suffix in IMAGE_SUFFIXES:
        p = elements_path.with_suffix(suffix)
        if p.is_file():
            img = cv2.imread(str(p), cv2.IMREAD_COLOR)  # applies the EXIF orientation
            if img is None:
                break
            if img.shape[1] != width or img.shape[0] != height:
                img = cv2.resize(img, (width, height), interpolation=cv2.INTER_AREA)
            return img, p.name
    return blank_canvas(width, height), "(no picture: blank canvas)"


def _side_by_side(left: np.ndarray, right: np.ndarray, gap: int = 8) -> np.ndarray:
    h = max(left.shape[0], right.shape[0])

    def pad(img):
        out = np.full((h, img.shape[1], 3), 24, np.uint8)
        out[: img.shape[0]] = img
        return out

    return np.hstack([pad(left), np.full((h, gap, 3), 24, np.uint8), pad(right)])


def run_demo(frames: Path, out: Path, *, config: CropConfig | None = None,
             log: Callable[[str], None] = print, err: Callable[[str], None] = print) -> int:
    """Crop every elements file in ``frames`` and write an overlay per frame to ``out``.

    Each picture shows the frame with its elements, the chosen crop (green, with its
    thirds grid, power points and diagonals) and the two best alternatives (dashed),
    and beside it the cropped frame resampled to the input size (I_S of the paper).
    ``out/crop.jsonl`` holds the crop JSON of every frame.
    """
    files = sorted(frames.glob("*.json"))
    if not files:
        err(f"demo: {frames}: no elements files (*.json)")
        return EXIT_BAD_INPUT
    out.mkdir(parents=True, exist_ok=True)
    config = config or CropConfig()
    solver = CropSolver(config)
    status = EXIT_OK
    records = []
    log(f"recompose demo: {len(files)} frames from {frames}/ -> {out}/")
    for path in files:
        try:
            elements = read_elements(path)
        except InputError as e:
            err(str(e))
            status = EXIT_BAD_INPUT
            continue
        W, H = int(round(elements.width)), int(round(elements.height))
        picture, picture_name = _picture_for(path, W, H)
        t0 = time.perf_counter()
        result = solver.update(elements)
        ms = (time.perf_counter() - t0) * 1e3
        solver.reset()
        records.append(crop_record(str(path), elements, result, ms))
        overlay = draw_crop_overlay(picture, result, elements, alternatives=2)
        x0, y0, x1, y1 = (int(round(v)) for v in result.window.xyxy)
        cropped = cv2.resize(picture[y0:y1, x0:x1], (W, H), interpolation=cv2.INTER_CUBIC)
        target = out / f"{path.stem}_crop.png"
        write_image(target, _side_by_side(overlay, cropped))
        win = result.window
        note = f"  ({result.reason})" if result.reason else ""
        log(f"  {path.name:<28} crop x={win.x:7.1f} y={win.y:7.1f} w={win.w:7.1f} h={win.h:7.1f}  "
            f"E={result.energy:10.1f}  {len(result.alternatives)} alternatives  {ms:6.2f} ms  "
            f"-> {target}{note}  [{picture_name}]")
    (out / "crop.jsonl").write_text("".join(json_line(r) + "\n" for r in records), encoding="utf-8")
    log(f"  crop JSON of every frame -> {out / 'crop.jsonl'}")
    return status
