"""``recompose demo``: the main job on the sample frames, with pictures to look at."""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import cv2
import numpy as np

from engine import CropConfig, CropSolver
from engine.pipeline import pixel_cover

from ._common import EXIT_BAD_INPUT, EXIT_OK, timed_crop
from .draw import blank_canvas, draw_crop_overlay, draw_mesh
from .files import (IMAGE_SUFFIXES, InputError, Inputs, elements_files, json_line, read_elements, read_image,
                    write_image)
from .records import crop_record, frame_record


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


def _label_panel(img: np.ndarray, text: str) -> np.ndarray:
    img = img.copy()
    cv2.putText(img, text, (8, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 0), 4, cv2.LINE_AA)
    cv2.putText(img, text, (8, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 255, 255), 1, cv2.LINE_AA)
    return img


def _warp_pictures(stem: str, picture: np.ndarray, elements, out: Path, config: CropConfig) -> tuple[str, list[str]]:
    """The whole chain on one sample: input and crop, I_S with M_S, I_U with M_U, I_U;
    and the frame retargeted to 80%, 100% and 120% of its width (the paper's Fig. 7).
    Returns what the warp did, and the names of the pictures written."""
    from engine.pipeline import Recomposer

    rec = Recomposer(crop_config=config)
    res = rec.run(picture, elements=elements)
    w = res.warp
    win = res.crop.window
    if w is None:  # the engine kept the crop alone, and says why
        write_image(out / f"{stem}_warp.png", _side_by_side(
            _label_panel(draw_crop_overlay(picture, res.crop, elements, alternatives=0), "input and crop"),
            _label_panel(res.image, "crop only")))
        return f"warp: none ({res.reason})", [f"{stem}_warp.png"]
    x0, y0, x1, y1 = pixel_cover(win, (picture.shape[1], picture.shape[0]))  # the pixels the engine cut out
    s_img = cv2.resize(picture[y0:y1, x0:x1], w.source_size_wh, interpolation=cv2.INTER_AREA)
    panels = [
        _label_panel(draw_crop_overlay(picture, res.crop, elements, alternatives=0), "input and crop"),
        _label_panel(draw_mesh(s_img, w.source_vertices, w.triangles, object_of=w.object_of,
                               line_edges=w.line_edges), "I_S and M_S"),
        _label_panel(draw_mesh(res.image, w.target_vertices, w.triangles, object_of=w.object_of,
                               line_edges=w.line_edges), "I_U and M_U"),
        _label_panel(res.image, "recomposed"),
    ]
    H = max(p.shape[0] for p in panels)
    panels = [cv2.resize(p, (int(round(p.shape[1] * H / p.shape[0])), H)) for p in panels]
    top = _side_by_side(panels[0], panels[1])
    bottom = _side_by_side(panels[2], panels[3])
    width = max(top.shape[1], bottom.shape[1])
    pad = lambda im: np.hstack([im, np.full((im.shape[0], width - im.shape[1], 3), 24, np.uint8)])  # noqa: E731
    grid = np.vstack([pad(top), np.full((8, width, 3), 24, np.uint8), pad(bottom)])
    write_image(out / f"{stem}_warp.png", grid)
    strip = []
    for k in (0.8, 1.0, 1.2):
        r = rec.run(picture, elements=elements, width_scale=k)
        label = (f"{k:.0%} width, crop only" if r.warp is None or r.warp.fallback is not None else
                 f"{k:.0%} width, s1/s2 up to {r.warp.distortion.max_anisotropy:.2f}, "
                 f"{r.warp.foldovers} fold-overs")
        strip.append(_label_panel(r.image, label))
    row = strip[0]
    for p in strip[1:]:
        row = _side_by_side(row, p)
    write_image(out / f"{stem}_retarget.png", row)
    files = [f"{stem}_warp.png", f"{stem}_retarget.png"]
    if w.fallback is not None:
        return f"warp: the crop alone ({w.fallback})", files
    return (f"warp: s1/s2 up to {w.distortion.max_anisotropy:.2f}, {w.distortion.stretched_share:.1%} stretched, "
            f"{w.foldovers} fold-overs, E {w.energy_before:.4f} -> {w.energy:.4f}"), files


def _overlay_clip(clip: Path, out: Path, log, err) -> int:
    """The viewfinder overlay of a sample clip, through the streaming engine."""
    from engine.stream import StreamEngine

    from .draw import draw_hint_overlay
    from .video import JsonlSink, VideoSink, read_frames

    target = out / f"{clip.stem}_hints.avi"
    try:
        reader = read_frames(clip)
    except InputError as e:
        err(str(e))
        return EXIT_BAD_INPUT
    engine = StreamEngine()
    ms = []
    with reader, VideoSink(target, fps=reader.info.fps or 15.0) as sink, \
            JsonlSink(out / f"{clip.stem}_hints.jsonl") as jl:
        for i, frame in reader:
            res = engine.update(frame)
            ms.append(res.timings_ms.get("total", 0.0))
            sink.write(draw_hint_overlay(frame, res))
            jl.write(frame_record(res, frame=i))
    log(f"  {clip.name:<28} {reader.frames_read} frames through the streaming engine, median "
        f"{np.median(ms):.1f} ms a frame -> {target}")
    return EXIT_OK


def _index_page(out: Path, entries: list[tuple[str, str, list[str]]], clips: list[str]) -> Path:
    """``out/index.html``: every picture the demo wrote, each sample's under its name and
    what the log said of it, to look at in a browser instead of opening files one by one."""
    import html
    from urllib.parse import quote

    parts = ["<!doctype html>", '<html lang="en"><head><meta charset="utf-8"><title>recompose demo</title>',
             "<style>body{font-family:sans-serif;background:#181818;color:#ddd;margin:1.5em}"
             "section{margin:0 0 2.5em}h2{font-size:1.1em;margin:.2em 0}p{font-size:.85em;color:#aaa;margin:.2em 0 .6em}"
             "img{max-width:100%;display:block;margin:0 0 .6em}a{color:#8cf}</style></head><body>",
             "<h1>recompose demo</h1>",
             "<p>Green: the crop chosen, with its thirds grid, power points and diagonals; dashed: the next best "
             "framings. The warp pictures show I_S with its mesh M_S, I_U with M_U (object triangles tinted blue, "
             "line edges orange), and the result; the retarget row shows the picture at 80, 100 and 120% of its width.</p>"]
    for title, caption, pictures in entries:
        parts.append(f"<section><h2>{html.escape(title)}</h2><p>{html.escape(caption)}</p>")
        parts += [f'<img src="{html.escape(quote(name))}" alt="{html.escape(name)}" loading="lazy">'
                  for name in pictures]
        parts.append("</section>")
    for name in clips:
        parts.append(f'<section><h2>{html.escape(name)}</h2><p>the viewfinder overlay of the sample clip: '
                     f'<a href="{html.escape(quote(name))}">{html.escape(name)}</a> (a video file)</p></section>')
    parts.append("</body></html>")
    target = out / "index.html"
    target.write_text("\n".join(parts) + "\n", encoding="utf-8")
    return target


def _heat(saliency: np.ndarray, size_wh: tuple[int, int]) -> np.ndarray:
    grey = cv2.resize(np.clip(saliency, 0, 1), size_wh, interpolation=cv2.INTER_LINEAR)
    return cv2.applyColorMap(np.round(grey * 255).astype(np.uint8), cv2.COLORMAP_INFERNO)


def run_demo(frames: Path, out: Path, *, config: CropConfig | None = None, saliency: str = "gbvs",
             log: Callable[[str], None] = print, err: Callable[[str], None] = print) -> int:
    """The main job on every sample: pictures a person can look at, in ``out``.

    - ``<name>_crop.png`` for each elements file: the frame with its elements, the
      chosen crop (green, with its thirds grid, power points and diagonals) and the two
      best alternatives (dashed), beside the cropped frame resampled to the input size
      (I_S of the paper).
    - ``<name>_detected.png`` for each picture: the elements recompose finds itself and
      the crop they give, beside the saliency map.
    - ``crop.jsonl``: the crop JSON of every frame, as ``recompose crop`` prints it.
    - ``index.html``: all of the pictures on one page, each with what was found.
    """
    from engine.detect import ElementDetector
    from engine.saliency.registry import make_saliency

    files = elements_files(frames)
    pictures = sorted(p for p in frames.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not files and not pictures:
        err(f"demo: {frames}: no elements files (*.json) or pictures")
        return EXIT_BAD_INPUT
    out.mkdir(parents=True, exist_ok=True)
    config = config or CropConfig()
    solver = CropSolver(config)
    records = []
    entries = []  # (title, caption, pictures) for index.html
    log(f"recompose demo: {len(files)} elements files and {len(pictures)} pictures from {frames}/ -> {out}/")
    element_files = Inputs(files, read_elements, err)
    for path, elements in element_files:
        W, H = int(round(elements.width)), int(round(elements.height))
        picture, picture_name = _picture_for(path, W, H)
        result, ms = timed_crop(solver, elements)
        records.append(crop_record(str(path), elements, result, ms))
        overlay = draw_crop_overlay(picture, result, elements, alternatives=2)
        x0, y0, x1, y1 = pixel_cover(result.window, (picture.shape[1], picture.shape[0]))
        cropped = cv2.resize(picture[y0:y1, x0:x1], (W, H), interpolation=cv2.INTER_CUBIC)
        target = out / f"{path.stem}_crop.png"
        write_image(target, _side_by_side(overlay, cropped))
        warp_note, warp_summary, warp_files = "", "", []
        if not picture_name.startswith("("):
            try:
                warp_summary, warp_files = _warp_pictures(path.stem, picture, elements, out, config)
                warp_note = f"  {warp_summary} -> {', '.join(warp_files)}"
            except ValueError as e:  # one sample that cannot be warped never stops the demo
                element_files.fail(f"{path}: {e}")
        win = result.window
        note = f"  ({result.reason})" if result.reason else ""
        log(f"  {path.name:<28} crop x={win.x:7.1f} y={win.y:7.1f} w={win.w:7.1f} h={win.h:7.1f}  "
            f"E={result.energy:10.1f}  {len(result.alternatives)} alternatives  {ms:6.2f} ms  "
            f"-> {target}{note}  [{picture_name}]{warp_note}")
        entries.append((f"{path.name} (its elements file, on {picture_name})",
                        f"crop x={win.x:.0f} y={win.y:.0f} w={win.w:.0f} h={win.h:.0f}{note}. "
                        + warp_summary, [target.name] + warp_files))

    detector = ElementDetector(make_saliency(saliency)) if pictures else None
    picture_files = Inputs(pictures, read_image, err)
    for path, frame in picture_files:
        try:
            det = detector.detect(frame)
        except ValueError as e:  # e.g. a saliency model that fails on this picture
            picture_files.fail(f"{path}: {e}")
            continue
        result, _ = timed_crop(solver, det.elements)
        H, W = frame.shape[:2]
        overlay = draw_crop_overlay(frame, result, det.elements, alternatives=2)
        target = out / f"{path.stem}_detected.png"
        write_image(target, _side_by_side(overlay, _heat(det.saliency, (W, H))))
        t = det.timings_ms
        log(f"  {path.name:<28} found {len(det.elements.objects)} objects ({det.faces} faces), "
            f"{len(det.elements.lines)} lines in {t.get('elements', 0):5.1f} ms "
            f"(saliency {t.get('saliency', 0):4.1f} ms) -> {target}")
        entries.append((f"{path.name} (what recompose finds itself)",
                        f"{len(det.elements.objects)} objects ({det.faces} faces) and {len(det.elements.lines)} "
                        f"lines, and the crop they give; right: the saliency map", [target.name]))
    clips = []
    for clip in sorted((frames / "clips").glob("*.avi")) if (frames / "clips").is_dir() else []:
        if _overlay_clip(clip, out, log, err) != EXIT_OK:
            picture_files.bad += 1
        else:
            clips.append(f"{clip.stem}_hints.avi")
    if records:
        (out / "crop.jsonl").write_text("".join(json_line(r) + "\n" for r in records), encoding="utf-8")
        log(f"  crop JSON of every elements file -> {out / 'crop.jsonl'}")
    if entries or clips:
        log(f"  every picture on one page -> {_index_page(out, entries, clips)}")
    return max(element_files.status, picture_files.status)
