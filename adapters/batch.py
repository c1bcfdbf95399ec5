"""``recompose batch``: many photos and videos at once, on Ray (issue 14).

``recompose batch INPUT... --out DIR [--mode crop|recompose|hints] [--width-scale S | --size WxH]
[--workers N] [--address ADDR]``

INPUT is any mix of files, folders (searched recursively for pictures and videos) and
globs. Without ``--address`` an embedded Ray is started on this machine with N workers
(default: the cores); with it, the job joins that cluster and nothing else changes.

The work is the same as the single-input commands', through the same functions:

- a photo, ``--mode crop`` or ``hints``: what ``recompose crop --image`` prints
  (``DIR/<name>.crop.json``) and the crop cut out of the picture (``<name>_crop.png``);
  ``--mode recompose``: what ``recompose image`` writes (``<name>_recomposed.png`` and
  its JSON, ``<name>.image.json``);
- a video: what ``recompose video --mode hints`` (crop, hints) or ``--mode recompose``
  writes (``<name>_hints.avi`` or ``<name>_recomposed.avi``, keeping an ``.mp4``/``.mkv``
  /``.mov`` container, and the JSON lines ``<name>.frames.jsonl``).

``<name>`` is the input's path below the folder it was found in (the folder's own name
first), or the file's name for a file or glob match, without its suffix; two inputs
that would share a name get their suffix added (``a_jpg``, ``a_avi``), then a number.

One Ray task per video (a warm :class:`~engine.stream.StreamEngine` per video, the
frames in order) and one per chunk of photos (``--chunk``, so that per-task overhead
stays small). Workers read their inputs and write their outputs themselves: only
paths go to the workers and only the small manifest records come back. Every output is
written under a hidden temporary name beside it and renamed into place, so a worker
killed mid-video leaves no half-written output; Ray retries its task (``max_retries``)
and the retry first removes the dead attempt's temporary files.

``DIR/manifest.jsonl`` has one line per input (see docs/schema.md, ``manifest``): lines
are appended as items finish, so an interrupted batch keeps what was done; at the end
it is rewritten with the last line of each input. A re-run skips every input done with
the same settings whose file and outputs are unchanged (status ``skipped``), and tries
the failed ones again. Exit code 2 if any input failed; a bad input is a line in the
manifest and on stderr, never a stopped batch.
"""

from __future__ import annotations

import glob
import hashlib
import json
import math
import os
import sys
import time
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from datetime import datetime, timezone
from pathlib import Path
from types import SimpleNamespace

from ._common import (EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_OK, UsageError, add_crop_options, add_detect_options,
                      bgr8_frame, check_output_dir, command, crop_config, err, int_at_least, size_wh, timed_crop,
                      width_scale)
from .files import IMAGE_SUFFIXES, InputError, json_line, read_image, write_image
from .records import SCHEMA, crop_image_record, frame_record, image_record
from .stream_cli import VIDEO_SUFFIXES, frame_picture, make_engine
from .video import OutputError, VideoSink, read_frames, write_text_atomic

__all__ = ["MANIFEST", "STATE_DIR", "READ_VIDEO_SUFFIXES", "RETRIES", "Job", "Item", "collect", "outputs_of",
           "process_photos", "process_video", "manifest_record", "Manifest", "cmd_batch", "add_parser"]

#: The manifest's file name in ``--out``.
MANIFEST = "manifest.jsonl"
#: The folder in ``--out`` where running tasks say who and where they are (removed at the end).
STATE_DIR = ".batch"
#: Endings of the videos a folder is searched for (FFmpeg reads these; the output of one
#: whose container cannot be written is an ``.avi``).
READ_VIDEO_SUFFIXES = VIDEO_SUFFIXES + (".webm", ".mpg", ".mpeg", ".ts", ".wmv", ".flv", ".3gp")
#: How many times Ray runs a task again whose worker died (Ray's ``max_retries``).
RETRIES = 3
#: The embedded Ray's object store: only manifest records travel through it.
_OBJECT_STORE_BYTES = 80 * 2**20


# ----------------------------------------------------------------------------------
# what a task is given
# ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Job:
    """The settings every task of one batch shares (plain values: it is pickled to the
    workers). ``out`` is the absolute output folder; the rest are the command's options."""

    out: str
    mode: str = "crop"
    saliency: str = "gbvs"
    faces: bool = True
    width_scale: float | None = None
    size: tuple[int, int] | None = None
    min_scale: float | None = None
    aspect: tuple[float, float] | None = None
    top_k: int = 2

    def settings(self) -> dict:
        """The options that shape the outputs, as JSON values (what the manifest keeps)."""
        d = asdict(self)
        d.pop("out")
        return json.loads(json.dumps(d))

    def args(self) -> SimpleNamespace:
        """The options as the single-input commands' parsed arguments."""
        stream_mode = "recompose" if self.mode == "recompose" else "hints"
        return SimpleNamespace(**asdict(self), stream_mode=stream_mode)


@dataclass(frozen=True)
class Item:
    """One input: its absolute path, ``'photo'`` or ``'video'``, and ``base``, the name of
    its outputs below the output folder (POSIX, no suffix)."""

    input: str
    kind: str
    base: str

    @property
    def id(self) -> str:
        """A stable name for the input (its path's hash), for the state files."""
        return hashlib.sha1(self.input.encode("utf-8", "surrogateescape")).hexdigest()[:16]


def outputs_of(item: Item, mode: str) -> dict[str, str]:
    """The files ``item`` gets in ``mode``, relative to the output folder, by role.

    Examples
    --------
    >>> outputs_of(Item("/p/a.jpg", "photo", "p/a"), "crop")
    {'record': 'p/a.crop.json', 'picture': 'p/a_crop.png'}
    >>> outputs_of(Item("/p/c.mp4", "video", "c"), "recompose")
    {'video': 'c_recomposed.mp4', 'jsonl': 'c.frames.jsonl'}
    """
    if item.kind == "photo":
        if mode == "recompose":
            return {"record": f"{item.base}.image.json", "picture": f"{item.base}_recomposed.png"}
        return {"record": f"{item.base}.crop.json", "picture": f"{item.base}_crop.png"}
    suffix = Path(item.input).suffix.lower()
    suffix = suffix if suffix in VIDEO_SUFFIXES else ".avi"
    tag = "recomposed" if mode == "recompose" else "hints"
    return {"video": f"{item.base}_{tag}{suffix}", "jsonl": f"{item.base}.frames.jsonl"}


# ----------------------------------------------------------------------------------
# finding the inputs
# ----------------------------------------------------------------------------------
def _kind(path: Path) -> str | None:
    suffix = path.suffix.lower()
    if suffix in IMAGE_SUFFIXES:
        return "photo"
    if suffix in READ_VIDEO_SUFFIXES:
        return "video"
    return None


def _under(path: Path, folder: Path) -> bool:
    return path == folder or folder in path.parents


def _found(arg: str, out: Path) -> tuple[list[tuple[Path, Path]], str | None]:
    """What one INPUT names: ``(file, its name below the outputs)`` pairs, or why none."""
    p = Path(arg)
    if p.is_dir():
        root = p.resolve()
        files = sorted(f for f in root.rglob("*") if f.is_file() and _kind(f) and not _under(f.resolve(), out))
        return [(f, Path(root.name) / f.relative_to(root)) for f in files], None if files else \
            "a folder with no pictures or videos"
    if glob.has_magic(arg):
        files = sorted(Path(f) for f in glob.glob(arg, recursive=True))
        files = [f for f in files if f.is_file() and _kind(f) and not _under(f.resolve(), out)]
        return [(f, Path(f.name)) for f in files], None if files else "matches no picture or video"
    if not p.exists():
        return [], "no such file or folder"
    if _kind(p) is None:
        known = ", ".join(IMAGE_SUFFIXES + READ_VIDEO_SUFFIXES)
        return [], f"is neither a picture nor a video by its name (known endings: {known})"
    return [(p, Path(p.name))], None


def collect(inputs, out) -> tuple[list[Item], list[tuple[str, str]]]:
    """The items the INPUT arguments name, in order and each once, and the arguments
    that name nothing usable, as ``(absolute path, reason)``.

    Files inside ``out`` are never inputs (a re-run over a folder that holds its own
    outputs must not take them in).
    """
    out = Path(out).resolve()
    seen: dict[str, Path] = {}
    problems: list[tuple[str, str]] = []
    for arg in inputs:
        files, why = _found(str(arg), out)
        if why is not None:
            problems.append((os.path.abspath(arg), why))
        for f, rel in files:
            seen.setdefault(str(f.resolve()), rel)
    return _named(seen), problems


def _named(rels: dict[str, Path]) -> list[Item]:
    """Items with output names that differ: the suffix joins a name two inputs share,
    then a number."""
    plain = [r.with_suffix("").as_posix() for r in rels.values()]
    items, taken = [], set()
    for (path, rel), base in zip(rels.items(), plain):
        if plain.count(base) > 1:
            base = f"{base}_{rel.suffix.lstrip('.').lower()}"
        name, k = base, 2
        while name in taken:
            name, k = f"{base}_{k}", k + 1
        taken.add(name)
        items.append(Item(path, _kind(Path(path)), name))
    return items


# ----------------------------------------------------------------------------------
# the manifest
# ----------------------------------------------------------------------------------
def _stat(path: str) -> tuple[int | None, int | None]:
    try:
        st = os.stat(path)
        return int(st.st_size), int(st.st_mtime_ns)
    except OSError:
        return None, None


def manifest_record(job: Job, item: Item | None, *, status: str, reason: str | None = None, source: str | None = None,
                    outputs=(), frames: int | None = None, timings_ms: dict | None = None) -> dict:
    """One line of ``manifest.jsonl`` (docs/schema.md, ``manifest``)."""
    path = item.input if item is not None else source
    size, mtime = _stat(path)
    return {"schema": SCHEMA, "input": path, "kind": None if item is None else item.kind, "status": status,
            "reason": reason, "outputs": list(outputs), "frames": frames, "timings_ms": timings_ms or {},
            "settings": job.settings(), "size": size, "mtime_ns": mtime,
            "worker": {"pid": os.getpid(), "host": os.uname().nodename},
            "finished": datetime.now(timezone.utc).isoformat(timespec="milliseconds")}


class Manifest:
    """``DIR/manifest.jsonl``: the last record of each input, read at the start (a line
    cut short by a crash is passed over), appended to as items finish, and rewritten
    whole at the end."""

    def __init__(self, out: str | os.PathLike) -> None:
        self.out = Path(out)
        self.path = self.out / MANIFEST
        self.records: dict[str, dict] = {}
        self._file = None
        try:
            text = self.path.read_text(encoding="utf-8")
        except FileNotFoundError:
            return
        except (OSError, UnicodeDecodeError) as e:
            raise UsageError(f"{self.path}: cannot be read ({e})") from None
        for line in text.splitlines():
            try:
                rec = json.loads(line)
            except ValueError:
                continue
            if isinstance(rec, dict) and isinstance(rec.get("input"), str):
                self.records[rec["input"]] = rec

    def done(self, job: Job, item: Item) -> dict | None:
        """The earlier record that lets ``item`` be skipped, or None: done (or skipped)
        with the same settings, the input's size and time unchanged, every output there."""
        rec = self.records.get(item.input)
        if rec is None or rec.get("status") not in ("done", "skipped") or rec.get("settings") != job.settings():
            return None
        if (rec.get("size"), rec.get("mtime_ns")) != _stat(item.input):
            return None
        if not all((self.out / o).is_file() for o in rec.get("outputs", ())):
            return None
        return rec

    def add(self, rec: dict) -> None:
        """Keep ``rec`` and append it (flushed: a crash keeps every finished item)."""
        self.records[rec["input"]] = rec
        if self._file is None:
            self.out.mkdir(parents=True, exist_ok=True)
            self._file = open(self.path, "a", encoding="utf-8")
        self._file.write(json_line(rec) + "\n")
        self._file.flush()

    def rewrite(self, order: list[str]) -> None:
        """One line per input: ``order`` first, then inputs of earlier runs."""
        if self._file is not None:
            self._file.close()
            self._file = None
        if not self.records and not self.path.exists():
            return
        keys = [k for k in order if k in self.records] + [k for k in self.records if k not in set(order)]
        write_text_atomic(self.path, "".join(json_line(self.records[k]) + "\n" for k in keys), kind="the manifest")


# ----------------------------------------------------------------------------------
# the work, in a Ray worker (or in this process)
# ----------------------------------------------------------------------------------
#: Per process: the element stage of each (saliency, faces), built once and kept warm
#: for every chunk of photos this worker is given.
_DETECTORS: dict = {}


def _one_cpu() -> None:
    """A task has the one CPU Ray gave it: OpenCV's own thread pool (every core by
    default) would make the workers of one machine fight for its cores. The results do
    not change (OpenCV's threads split pictures, never sums)."""
    import cv2

    cv2.setNumThreads(1)


def _detector(job: Job):
    key = (job.saliency, job.faces)
    if key not in _DETECTORS:
        from engine.detect import DetectConfig, ElementDetector
        from engine.saliency.registry import make_saliency

        _DETECTORS[key] = ElementDetector(make_saliency(job.saliency), DetectConfig(faces=job.faces))
    return _DETECTORS[key]


def _remove_stale(out: Path, outputs) -> None:
    """Remove the hidden temporary files a killed attempt left beside ``outputs``
    (``.<stem>.*``: the names :func:`write_image` and the video sinks use)."""
    for rel in outputs:
        p = out / rel
        for tmp in glob.glob(os.path.join(glob.escape(str(p.parent)), f".{glob.escape(p.stem)}.*")):
            Path(tmp).unlink(missing_ok=True)


class _State:
    """``DIR/.batch/<item id>.run``: the task's process and frames so far, while it runs
    (the progress bar reads the frames; a killed task's file is taken over by its retry)."""

    def __init__(self, out: Path, item: Item) -> None:
        self.path = out / STATE_DIR / f"{item.id}.run"
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.note(0)

    def note(self, frames: int) -> None:
        try:
            self.path.write_text(json.dumps({"pid": os.getpid(), "frames": frames}), encoding="utf-8")
        except OSError:
            pass  # progress is a courtesy

    def close(self) -> None:
        self.path.unlink(missing_ok=True)


def _photo(job: Job, item: Item, out: Path, solver) -> tuple[str, str | None, int | None, dict]:
    """One photo, as ``recompose crop --image`` (and the crop cut out) or ``recompose
    image`` would make it: ``(status, reason, frames, timings_ms)``."""
    from engine.pipeline import Recomposer, pixel_cover

    names = outputs_of(item, job.mode)
    frame = read_image(item.input)
    _remove_stale(out, names.values())
    if job.mode == "recompose":
        # a fresh chain per photo: the inputs are unrelated, and a batch's chunks are arbitrary
        res = Recomposer(detector=_detector(job), crop_config=crop_config(job.args())).run(
            frame, width_scale=job.width_scale, size_wh=job.size)
        write_image(out / names["picture"], res.image)
        record = image_record(item.input, str(out / names["picture"]), res)
    else:
        det = _detector(job).detect(frame)
        result, ms = timed_crop(solver, det.elements)
        record = crop_image_record(item.input, det, result, ms)
        x0, y0, x1, y1 = pixel_cover(result.window, (frame.shape[1], frame.shape[0]))
        write_image(out / names["picture"], frame[y0:y1, x0:x1])
    write_text_atomic(out / names["record"], json_line(record) + "\n", kind="a JSON record")
    return "done", record.get("reason"), None, dict(record["timings_ms"])


def _guarded(job: Job, item: Item, work, *extra) -> dict:
    """``work``'s manifest record; an input that cannot be used or an output that cannot
    be written is a failed record with the reason, never an exception."""
    t0 = time.perf_counter()
    frames, timings = None, {}
    try:
        status, reason, frames, timings = work(job, item, Path(job.out), *extra)
    except (InputError, OutputError) as e:  # their messages name the file
        status, reason = "failed", str(e)
    except OSError as e:
        status, reason = "failed", f"cannot write the outputs ({e.strerror or e})"
    except (ValueError, ArithmeticError) as e:  # ModelError, frames the engine refuses
        status, reason = "failed", f"{item.input}: {' '.join(str(e).split())}"
    except Exception as e:  # a bug of ours: this input fails, the batch goes on
        status, reason = "failed", f"internal error: {e.__class__.__name__}: {e}"
    timings = {**timings, "total": (time.perf_counter() - t0) * 1e3}
    outputs = list(outputs_of(item, job.mode).values()) if frames or status == "done" else []
    return manifest_record(job, item, status=status, reason=reason, outputs=outputs, frames=frames,
                           timings_ms=timings)


def process_photos(job: Job, items: list[Item]) -> list[dict]:
    """A chunk of photos, one after the other in this process: their manifest records."""
    from engine import CropSolver

    _one_cpu()
    solver = CropSolver(crop_config(job.args()))
    return [_guarded(job, item, _photo, solver) for item in items]


def process_video(job: Job, item: Item) -> dict:
    """One video, every frame in order through one StreamEngine: its manifest record."""
    _one_cpu()
    return _guarded(job, item, _video)


def _video(job: Job, item: Item, out: Path) -> tuple[str, str | None, int | None, dict]:
    """One video as ``recompose video`` makes it: the same engine, pictures and JSON lines."""
    import numpy as np

    names = outputs_of(item, job.mode)
    args = job.args()
    notes: list[str] = []
    with read_frames(item.input) as reader:
        engine = make_engine(_engine_args(args), notes.append, fps=reader.info.fps)
        if engine is None:
            return "failed", "; ".join(notes), None, {}
        _remove_stale(out, names.values())
        state = _State(out, item)
        try:
            ms, bad = _frames(reader, engine, args.stream_mode, out / names["video"], out / names["jsonl"], state)
        finally:
            state.close()
    if not ms:
        return "failed", f"{item.input}: {reader.reason or 'no frame could be read'}; wrote nothing", 0, {}
    problems = [f"{item.input}: {reader.reason}" if reader.truncated else "",
                f"skipped {reader.skipped_text}" if reader.skipped else "",
                f"skipped {len(bad)} frames the engine could not take ({', '.join(map(str, bad[:10]))})" if bad else ""]
    problems = [p for p in problems if p]
    timings = {"frame_p50": float(np.percentile(ms, 50)), "frame_p95": float(np.percentile(ms, 95))}
    return ("failed" if problems else "done"), "; ".join(problems) or None, len(ms), timings


def _engine_args(args: SimpleNamespace) -> SimpleNamespace:
    return SimpleNamespace(mode=args.stream_mode, width_scale=args.width_scale, saliency=args.saliency,
                           faces=args.faces)


def _frames(reader, engine, mode: str, video_path: Path, jsonl_path: Path, state: _State):
    """The frames through the engine into the two sinks (renamed into place at the end,
    removed on any failure): each frame's milliseconds, and the frames it refused."""
    from .video import JsonlSink

    video, jsonl = VideoSink(video_path, fps=reader.info.fps or 30.0), JsonlSink(jsonl_path)
    ms: list[float] = []
    bad: list[int] = []
    try:
        video.open(), jsonl.open()
        for i, frame in reader:
            t0 = time.perf_counter()
            try:
                res = engine.update(frame)
                picture = bgr8_frame(frame_picture(res, frame, mode), name="the engine's picture", min_side=2,
                                     convert=False)
                record = frame_record(res, frame=i)
            except (ValueError, ArithmeticError):
                bad.append(i)
                continue
            video.write(picture)
            jsonl.write(record)
            ms.append((time.perf_counter() - t0) * 1e3)
            state.note(len(ms))
        if not ms:
            raise _Nothing
        jsonl.flush()
        jsonl.close()
        video.close()
    except _Nothing:
        video.abort(), jsonl.abort()
    except BaseException:
        video.abort(), jsonl.abort()
        raise
    return ms, bad


class _Nothing(Exception):
    """No frame came: nothing is kept."""


# ----------------------------------------------------------------------------------
# the driver
# ----------------------------------------------------------------------------------
@contextmanager
def _ray_session(address: str | None, workers: int):
    """Ray, connected: the cluster at ``address``, else an embedded Ray with ``workers``
    CPUs, no dashboard and a small object store (only records travel through it). A Ray
    already connected in this process (a notebook's, a test's) is used as it is."""
    import ray

    if ray.is_initialized():
        yield ray
        return
    quiet = {"log_to_driver": False, "logging_level": "ERROR"}
    try:
        if address:
            ray.init(address=address, **quiet)
        else:
            # "local": a new Ray of our own, even when `ray start` runs a cluster on this machine
            ray.init(address="local", num_cpus=workers, include_dashboard=False,
                     object_store_memory=_OBJECT_STORE_BYTES, **quiet)
    except (ConnectionError, RuntimeError, ValueError, TimeoutError) as e:
        where = f"--address {address}: cannot join the Ray cluster" if address else "cannot start Ray"
        # a cluster of `ray start` (Ray >= 2.59) wants its token: the usual reason a join fails
        auth = ("; a cluster with token authentication needs RAY_AUTH_MODE=token and its token (RAY_AUTH_TOKEN, "
                "from `ray get-auth-token` on the head)") if address else ""
        raise UsageError(f"{where} ({' '.join(str(e).split())[:300]}){auth}") from None
    try:
        yield ray
    finally:
        ray.shutdown()


def _check_reachable(address: str, timeout: float = 5.0) -> None:
    """Refuse a ``HOST:PORT`` where nothing answers (``ray.init`` would wait for minutes);
    ``auto`` and ``ray://`` addresses are left to Ray."""
    import socket

    host, sep, port = address.rpartition(":")
    if address == "auto" or "://" in address or not sep or not port.isdigit():
        return
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as e:
        raise UsageError(f"--address {address}: no Ray cluster answers there ({e.strerror or e}); start one with "
                         "`ray start --head`") from None


def _tasks(ray, job: Job, items: list[Item], chunk: int) -> dict:
    """Submit one task per video (first: they are the long ones) and per chunk of photos;
    ``{object ref: the items it covers}``."""
    video_task = ray.remote(num_cpus=1, max_retries=RETRIES)(process_video)
    photo_task = ray.remote(num_cpus=1, max_retries=RETRIES)(process_photos)
    pending = {}
    for item in items:
        if item.kind == "video":
            pending[video_task.remote(job, item)] = [item]
    photos = [i for i in items if i.kind == "photo"]
    for k in range(0, len(photos), chunk):
        pending[photo_task.remote(job, photos[k:k + chunk])] = photos[k:k + chunk]
    return pending


class _Progress:
    """The tqdm bar on stderr (items, frames, frames per second; off when stderr is not
    a terminal) and the counts for the last line."""

    def __init__(self, total: int, out: Path) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=total, unit="item", desc="batch", file=sys.stderr, disable=None, dynamic_ncols=True,
                        leave=True)
        self.state = out / STATE_DIR
        self.t0 = time.perf_counter()
        self.counts = {"done": 0, "failed": 0, "skipped": 0}
        self.frames = self.photos = 0

    def add(self, rec: dict) -> None:
        self.counts[rec["status"]] += 1
        if rec["status"] == "failed":
            reason = rec.get("reason") or "failed"
            with self.bar.external_write_mode():  # the line goes above the bar, not through it
                err(reason if rec["input"] in reason else f"{rec['input']}: {reason}")
        elif rec["status"] == "done":
            self.frames += rec.get("frames") or 0
            self.photos += rec.get("kind") == "photo"
        self.bar.update(1)

    def refresh(self, running: list[Item]) -> None:
        live = 0
        for item in running:
            try:
                live += int(json.loads((self.state / f"{item.id}.run").read_text(encoding="utf-8"))["frames"])
            except (OSError, ValueError, KeyError, TypeError):
                pass
        secs = max(time.perf_counter() - self.t0, 1e-9)
        self.bar.set_postfix_str(f"{self.frames + live} frames, {(self.frames + live) / secs:.1f} fps", refresh=True)

    def close(self) -> str:
        self.bar.close()
        secs = max(time.perf_counter() - self.t0, 1e-9)
        c = self.counts
        return (f"batch: {c['done']} done, {c['failed']} failed, {c['skipped']} skipped in {secs:.1f} s "
                f"({self.photos} photos, {self.photos / secs:.2f} photos/s; {self.frames} frames, "
                f"{self.frames / secs:.1f} frames/s)")


def _gather(ray, pending: dict, job: Job, manifest: Manifest, progress: _Progress) -> None:
    """Records as tasks finish, into the manifest; a task Ray gave up on (its worker died
    more than :data:`RETRIES` times) fails its items with Ray's reason."""
    from ray.exceptions import RayError

    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1, timeout=0.5)
        for ref in ready:
            items = pending.pop(ref)
            try:
                got = ray.get(ref)
                records = got if isinstance(got, list) else [got]
            except RayError as e:
                why = " ".join(str(e).split())[:300]
                records = [manifest_record(job, i, status="failed", reason=f"the worker failed: {why}") for i in items]
                for i in items:
                    _remove_stale(Path(job.out), outputs_of(i, job.mode).values())
            for rec in records:
                manifest.add(rec)
                progress.add(rec)
        progress.refresh([i for items in pending.values() for i in items if i.kind == "video"])


def _job(args) -> Job:
    """The batch's settings, checked before any work (UsageError: one line, exit 2)."""
    if (args.width_scale or args.size) and args.mode != "recompose":
        raise UsageError("batch: --width-scale and --size set the size of a recomposed output; they go with "
                         "--mode recompose")
    from engine.saliency.registry import make_saliency

    try:
        make_saliency(args.saliency)
    except (ValueError, OSError) as e:
        raise UsageError(f"--saliency {args.saliency}: {e}") from None
    check_output_dir(args.out, "--out")
    if args.address:
        _check_reachable(args.address)
    return Job(out=os.path.abspath(args.out), mode=args.mode, saliency=args.saliency, faces=args.faces,
               width_scale=args.width_scale, size=args.size, min_scale=args.min_scale, aspect=args.aspect,
               top_k=args.top_k)


def _plan(job: Job, args, manifest: Manifest) -> tuple[list[Item], list[Item], list[dict]]:
    """``(every item, the items to do, the records of this run so far)``: the inputs that
    name nothing usable fail, the items done before are skipped."""
    items, problems = collect(args.inputs, job.out)
    if args.size and any(i.kind == "video" for i in items):
        raise UsageError("batch: --size is for photos (a video keeps its aspect); give --width-scale for videos")
    early = [manifest_record(job, None, status="failed", source=path, reason=f"{path}: {why}")
             for path, why in problems]
    todo = []
    for item in items:
        prev = manifest.done(job, item)
        if prev is None:
            todo.append(item)
        else:
            early.append({**prev, "status": "skipped", "reason": f"done in an earlier run ({prev.get('finished')})"})
    return items, todo, early


def cmd_batch(args) -> int:
    """``recompose batch``: see the module's docstring."""
    job = _job(args)
    manifest = Manifest(job.out)
    items, todo, early = _plan(job, args, manifest)
    unusable = [r["input"] for r in early if r["kind"] is None]
    progress = _Progress(len(items) + len(unusable), Path(job.out))
    for rec in early:
        manifest.add(rec)
        progress.add(rec)
    status = EXIT_OK
    try:
        if todo:
            local = args.workers or _default_workers()
            with _ray_session(args.address, local) as ray:
                workers = int(ray.cluster_resources().get("CPU", 1)) if args.address else local
                photos = sum(i.kind == "photo" for i in todo)
                chunk = max(1, min(args.chunk, math.ceil(photos / (2 * workers)))) if photos else 1
                _gather(ray, _tasks(ray, job, todo, chunk), job, manifest, progress)
    except KeyboardInterrupt:
        status = EXIT_INTERRUPTED
    finally:
        manifest.rewrite([i.input for i in items] + unusable)
        _clear_state(Path(job.out))
    line = progress.close()
    if status == EXIT_INTERRUPTED:
        err(f"interrupted: {line.removeprefix('batch: ')}; the manifest keeps what was done")
        return status
    err(f"{line}; manifest {manifest.path}")
    return EXIT_BAD_INPUT if progress.counts["failed"] else EXIT_OK


def _clear_state(out: Path) -> None:
    """Remove what tasks left in ``DIR/.batch`` (a task Ray gave up on)."""
    state = out / STATE_DIR
    for f in state.glob("*.run"):
        f.unlink(missing_ok=True)
    try:
        state.rmdir()
    except OSError:
        pass


def _default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def add_parser(sub) -> None:
    """Register ``recompose batch`` on the main parser's subparsers."""
    with command(sub, "batch", cmd_batch, options=(add_crop_options, add_detect_options),
                 help="recompose many photos and videos, on this machine or on a Ray cluster",
                 description="""
                     Run a whole folder of photos and videos through Ray: an embedded Ray on this machine with N
                     workers (default: the cores), or the cluster at --address. Photos (in chunks) get what
                     `recompose crop --image` prints and the crop cut out (--mode crop or hints) or what `recompose
                     image` writes (--mode recompose); videos get what `recompose video` writes. DIR/manifest.jsonl
                     records each input: done, failed (with a reason) or skipped (done in an earlier run; a re-run
                     skips those and retries the failed). Exit 2 if any input failed.
                     """) as p:
        p.add_argument("inputs", nargs="+", metavar="INPUT", help="pictures, videos, folders (searched "
                       "recursively) and globs ('photos/**/*.jpg')")
        p.add_argument("--out", required=True, metavar="DIR", help="where the outputs and manifest.jsonl go")
        p.add_argument("--mode", choices=("crop", "recompose", "hints"), default="crop",
                       help="crop (default): crop records and crops, hints overlay videos; hints: the same; "
                            "recompose: recomposed photos and videos")
        size = p.add_mutually_exclusive_group()
        size.add_argument("--width-scale", type=width_scale, default=None, metavar="S",
                          help="--mode recompose: output width = S x the width (0.2 to 5)")
        size.add_argument("--size", type=size_wh, default=None, metavar="WxH",
                          help="--mode recompose, photos only: output size in pixels")
        p.add_argument("--workers", type=int_at_least(1, "a number of workers >= 1"), default=None, metavar="N",
                       help="the embedded Ray's workers (default: the cores); with --address, the cluster's CPUs")
        p.add_argument("--address", default=None, metavar="ADDR",
                       help="join this Ray cluster (e.g. 10.0.0.5:6379, or auto) instead of starting one")
        p.add_argument("--chunk", type=int_at_least(1, "a number of photos >= 1"), default=8, metavar="K",
                       help="photos per task, at most (default 8; fewer so that every worker gets some)")
