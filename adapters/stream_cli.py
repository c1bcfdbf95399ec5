"""``recompose video``, ``recompose live`` and ``recompose bench``: the streaming engine
behind the command line. They talk to the engine only through its public API."""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from .draw import draw_hint_overlay
from .files import InputError, read_image
from .video import NO_AUDIO_MESSAGE, JsonlSink, OutputError, Progress, VideoSink, read_frames

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")


def _engine(args, err):
    """The engine the flags ask for, or None (and one line on stderr) if the backend fails."""
    from engine.saliency.registry import make_saliency
    from engine.stream import StreamConfig, StreamEngine

    try:
        saliency = make_saliency(args.saliency)
    except (ValueError, OSError) as e:
        err(f"--saliency {args.saliency}: {e}")
        return None
    return StreamEngine(StreamConfig(mode=args.mode, width_scale=getattr(args, "width_scale", None)),
                        saliency=saliency)


def frame_record(res) -> dict:
    """The JSON line of one streamed frame (the ``recompose video`` contract)."""
    return {"frame": res.index, "crop": res.crop.to_dict(), "region": res.region, "hint": res.hint.to_dict(),
            "reset": res.reset, "objects": len(res.elements.objects), "lines": len(res.elements.lines),
            "timings_ms": res.timings_ms}


def _picture(res, frame, mode: str) -> np.ndarray:
    if mode == "recompose" and res.image is not None:
        return res.image
    return draw_hint_overlay(frame, res)


def cmd_video(args, err) -> int:
    try:
        reader = read_frames(args.input)
    except InputError as e:
        err(str(e))
        return 2
    engine = _engine(args, err)
    if engine is None:
        return 2
    info = reader.info
    fps = info.fps or 30.0
    status = 0
    err(NO_AUDIO_MESSAGE)
    try:
        with VideoSink(args.output, fps=fps) as sink, JsonlSink(args.jsonl) if args.jsonl else _Null() as jl:
            progress = Progress(info.frame_count, desc=f"recompose {Path(args.input).name}")
            with reader:
                for i, frame in reader:
                    res = engine.update(frame)
                    sink.write(_picture(res, frame, args.mode))
                    rec = frame_record(res)
                    rec["frame"] = i
                    jl.write(rec)
                    progress.update(1)
            progress.close()
            if reader.truncated:
                err(f"{args.input}: {reader.reason}; kept the {reader.frames_read} frames before it")
                status = 2
            if reader.frames_read == 0:
                err(f"{args.input}: no frame could be read")
                sink.abort()
                return 2
    except OutputError as e:
        err(str(e))
        return 2
    err(f"wrote {args.output} ({reader.frames_read} frames)" + (f" and {args.jsonl}" if args.jsonl else ""))
    return status


class _Null:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def write(self, rec) -> None:
        pass


class _paced:
    """A video file played at its own frame rate, as a camera would deliver it."""

    def __init__(self, reader) -> None:
        self.reader = reader
        self.period = 1.0 / (reader.info.fps or 30.0)
        self.lost = False
        self.reason = None

    def __iter__(self):
        t0 = time.perf_counter()
        with self.reader:
            for i, frame in self.reader:
                wait = t0 + i * self.period - time.perf_counter()
                if wait > 0:
                    time.sleep(wait)
                yield i, frame


def cmd_live(args, err) -> int:
    from .camera import CameraError, LatestFrame, iter_camera

    try:
        if args.source:
            source = _paced(read_frames(args.source))
        else:
            source = iter_camera(args.camera)
    except CameraError as e:
        err(f"{e}: give --source FILE to run the viewfinder on a video")
        return 2
    except InputError as e:
        err(str(e))
        return 2
    engine = _engine(args, err)
    if engine is None:
        return 2
    shown = 0
    t0 = time.perf_counter()
    try:
        out = VideoSink(args.out, fps=15.0) if args.out else _Null()
        with out as sink, JsonlSink(args.jsonl) as jl, LatestFrame(iter(source), maxsize=1) as latest:
            for i, frame in latest:  # the newest frame wins; stale ones are dropped
                res = engine.update(frame)
                rec = frame_record(res)
                rec["frame"], rec["dropped"] = i, latest.dropped
                jl.write(rec)
                sink.write(_picture(res, frame, args.mode))
                shown += 1
                if args.frames and shown >= args.frames:
                    break
            dropped = latest.dropped
    except OutputError as e:
        err(str(e))
        return 2
    lost = getattr(source, "lost", False)
    secs = time.perf_counter() - t0
    err(f"live: showed {shown} frames in {secs:.1f} s ({shown / max(secs, 1e-9):.1f} fps), dropped {dropped} stale"
        + (f"; the camera went away ({source.reason})" if lost else ""))
    return 2 if lost else 0


def _bench_frames(source: str | None, n: int):
    """Frames to time: a video, a folder of pictures, or a generated pan."""
    if source is None:
        from engine.synthetic import make_scene

        big, _ = make_scene(np.random.RandomState(2376609660), size_wh=(800, 600))
        xs = np.round(np.linspace(0, 160, n)).astype(int)
        return [np.ascontiguousarray(big[40 + int(20 * np.sin(k / 9)):520 + int(20 * np.sin(k / 9)), x:x + 640])
                for k, x in enumerate(xs)]
    p = Path(source)
    if p.is_dir():
        frames = []
        for f in sorted(q for q in p.iterdir() if q.suffix.lower() in IMAGE_SUFFIXES):
            frames.append(read_image(f))
        if not frames:
            raise InputError(p, "has no pictures")
        return [frames[k % len(frames)] for k in range(n)]
    with read_frames(p, max_frames=n) as r:
        frames = [f for _, f in r]
    if not frames:
        raise InputError(p, "no frame could be read")
    return [frames[k % len(frames)] for k in range(n)]


def _versions() -> dict:
    out = {"python": platform.python_version()}
    for name in ("numpy", "scipy", "cv2", "osqp", "onnxruntime"):
        try:
            mod = __import__(name)
            out[name] = getattr(mod, "__version__", "?")
        except ImportError:
            out[name] = None
    try:
        from importlib.metadata import version

        out["recompose"] = version("recompose")
    except Exception:
        out["recompose"] = None
    return out


def cmd_bench(args, err) -> int:
    try:
        frames = _bench_frames(args.source, args.frames)
    except InputError as e:
        err(str(e))
        return 2
    engine = _engine(args, err)
    if engine is None:
        return 2
    warmup = min(5, len(frames) // 4)
    times: dict[str, list[float]] = {}
    progress = Progress(len(frames), desc="bench")
    for k, frame in enumerate(frames):
        t0 = time.perf_counter()
        res = engine.update(frame)
        wall = (time.perf_counter() - t0) * 1e3
        if k >= warmup:
            for stage, ms in res.timings_ms.items():
                times.setdefault(stage, []).append(float(ms))
            times.setdefault("frame", []).append(wall)
        progress.update(1)
    progress.close()
    stages = {}
    for stage, vals in times.items():
        v = np.asarray(vals)
        stages[stage] = {"p50": float(np.percentile(v, 50)), "p95": float(np.percentile(v, 95)),
                         "p99": float(np.percentile(v, 99)), "mean": float(v.mean())}
    fps = 1e3 / stages["frame"]["p50"] if "frame" in stages else None
    h, w = frames[0].shape[:2]
    report = {
        "schema": 1,
        "machine": {"platform": platform.platform(), "processor": platform.processor() or platform.machine(),
                    "cpus": os.cpu_count()},
        "versions": _versions(),
        "settings": {"mode": args.mode, "saliency": args.saliency, "frames": len(frames), "warmup": warmup,
                     "size": [w, h], "source": args.source or "generated pan"},
        "stages_ms": stages,
        "fps": fps,
    }
    print(f"recompose bench: {len(frames) - warmup} frames of {w}x{h}, mode {args.mode}, saliency {args.saliency}")
    print(f"  {'stage':<10} {'p50 ms':>8} {'p95 ms':>8} {'p99 ms':>8}")
    for stage, s in stages.items():
        print(f"  {stage:<10} {s['p50']:8.2f} {s['p95']:8.2f} {s['p99']:8.2f}")
    print(f"  {fps:.1f} fps at the median frame")
    if args.json:
        try:
            Path(args.json).parent.mkdir(parents=True, exist_ok=True)
            Path(args.json).write_text(json.dumps(report, indent=1), encoding="utf-8")
        except OSError as e:
            err(f"--json {args.json}: cannot write ({e.strerror or e})")
            return 2
        print(f"  report -> {args.json}")
    return 0


def add_parsers(sub, add_detect_options, width_scale_type) -> None:
    """Register the three commands on the main parser's subparsers."""
    p = sub.add_parser("video", help="recompose a clip, or write its viewfinder overlay",
                       description="Run the streaming engine over a video: write the overlay video (hints mode) "
                                   "or the recomposed clip (recompose mode), and one JSON line per frame.")
    p.add_argument("input", metavar="IN")
    p.add_argument("-o", "--output", metavar="OUT", required=True, help="the output video (.avi or .mp4)")
    p.add_argument("--mode", choices=("hints", "recompose"), default="hints")
    p.add_argument("--jsonl", metavar="PATH", default=None, help="one JSON object per frame (- for stdout)")
    p.add_argument("--width-scale", type=width_scale_type, default=None, metavar="S",
                   help="recompose mode: output width = S x the width")
    add_detect_options(p)
    p.set_defaults(func=lambda a: cmd_video(a, _err))

    p = sub.add_parser("live", help="the viewfinder loop on a camera or a video",
                       description="Viewfinder: the newest frame wins (stale frames are dropped and counted); "
                                   "writes JSON lines and, with --out, the overlay stream.")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--camera", type=int, default=0, metavar="N", help="camera index (default 0)")
    src.add_argument("--source", metavar="FILE", default=None, help="a video file instead of a camera")
    p.add_argument("--mode", choices=("hints", "recompose"), default="hints")
    p.add_argument("--jsonl", metavar="PATH", default="-", help="JSON lines (default - : stdout)")
    p.add_argument("--out", metavar="OUT", default=None, help="also write the overlay stream to this video")
    p.add_argument("--frames", type=int, default=0, metavar="N", help="stop after N frames (default: run on)")
    add_detect_options(p)
    p.set_defaults(func=lambda a: cmd_live(a, _err))

    p = sub.add_parser("bench", help="per-stage latency percentiles and fps on this device",
                       description="Time the streaming engine frame by frame: p50/p95/p99 per stage and the fps, "
                                   "and a JSON report (machine, versions, settings) to compare runs and devices.")
    p.add_argument("--source", metavar="FILE|DIR", default=None,
                   help="a video or a folder of pictures (default: a generated 640x480 pan)")
    p.add_argument("--mode", choices=("hints", "recompose"), default="hints")
    p.add_argument("--frames", type=int, default=120, metavar="N")
    p.add_argument("--json", metavar="PATH", default=None, help="write the report here")
    add_detect_options(p)
    p.set_defaults(func=lambda a: cmd_bench(a, _err))


def _err(message: str) -> None:
    print(f"recompose: {message}", file=sys.stderr, flush=True)
