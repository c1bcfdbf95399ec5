"""``recompose batch`` on a real local Ray with 2 workers (issue 14's acceptance).

30 photos, 3 short clips, a corrupt picture and a file that is no video go through one
batch while the test kills the worker process of a video in the middle (SIGKILL). Every
output is then checked against what the single-input commands make of the same input in
this process (``recompose crop --image``, ``recompose video``; ``recompose image`` and
``recompose video --mode recompose`` for the recompose mode), the manifest is checked to
hold each input once, and re-runs are checked to skip what is done and retry what failed.

Ray is started once for the module (it costs seconds), with 2 CPUs, no dashboard and a
small object store; the batches use it as it is.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import shutil
import signal
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from adapters.batch import MANIFEST, STATE_DIR
from adapters.cli import main
from adapters.video import VideoSink, read_frames
from conftest import PHOTOS_DIR, SAMPLES

ray = pytest.importorskip("ray")
pytestmark = pytest.mark.slow  # a real Ray, 30 photos and 3 clips: about 25 s (CI runs it)

#: Frames per clip: long enough (about a second) for the kill to land in the middle.
CLIP_FRAMES = 30
#: The photos' long side: small, so that 30 of them take a few seconds.
PHOTO_SIDE = 320


def _run(*argv) -> tuple[int, str, str]:
    out, errs = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(errs):
        code = main([str(a) for a in argv])
    return code, out.getvalue(), errs.getvalue()


def _small(img: np.ndarray, side: int = PHOTO_SIDE) -> np.ndarray:
    k = side / max(img.shape[:2])
    return cv2.resize(img, (round(img.shape[1] * k), round(img.shape[0] * k)), interpolation=cv2.INTER_AREA)


def _pictures() -> list[tuple[str, np.ndarray]]:
    """30 named pictures: the sample frames, the shared photos when present, then
    generated scenes (seeded) up to 30."""
    from engine.synthetic import make_scene

    files = sorted(p for p in SAMPLES.iterdir() if p.suffix in (".png", ".jpg"))
    if PHOTOS_DIR.is_dir():
        files += sorted(p for p in PHOTOS_DIR.iterdir() if p.suffix in (".png", ".jpg"))
    pics = [(p.stem, _small(cv2.imread(str(p)))) for p in files[:30]]
    rng = np.random.RandomState(2376609660)
    while len(pics) < 30:
        pics.append((f"scene{len(pics)}", _small(make_scene(rng, size_wh=(480, 360))[0])))
    return pics


def _write_clip(path: Path, frames) -> None:
    with VideoSink(path, fps=15.0) as sink:
        for f in frames:
            sink.write(f)


def _clips(folder: Path) -> list[Path]:
    """3 clips of :data:`CLIP_FRAMES` frames at 320x240: the sample pan, a hand-held
    camera over the astronaut, and the shared tree (or the pan played backwards)."""
    from engine.synthetic import camera_clip

    with read_frames(SAMPLES / "clips" / "pan.avi") as r:
        pan = [cv2.resize(f, (320, 240), interpolation=cv2.INTER_AREA) for _, f in r]
    hand, _ = camera_clip(cv2.imread(str(SAMPLES / "astronaut.png")), (20.0, 60.0, 360.0), (150.0, 120.0, 300.0),
                          n=CLIP_FRAMES, frame_wh=(320, 240))
    tree = PHOTOS_DIR / "tree.avi"
    if tree.is_file():
        with read_frames(tree, max_frames=CLIP_FRAMES) as r:
            third = [cv2.resize(f, (320, 240), interpolation=cv2.INTER_AREA) for _, f in r]
    else:
        third = pan[::-1][:CLIP_FRAMES]
    paths = []
    for name, frames in (("pan", pan[:CLIP_FRAMES]), ("hand", hand), ("third", third)):
        paths.append(folder / f"{name}.avi")
        _write_clip(paths[-1], frames)
    return paths


@pytest.fixture(scope="module")
def ray_local():
    """A real local Ray with 2 worker CPUs, once for the module."""
    if ray.is_initialized():
        ray.shutdown()
    ray.init(address="local", num_cpus=2, include_dashboard=False, object_store_memory=80 * 2**20, log_to_driver=False,
             logging_level="ERROR")
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    """The inputs, and the single-input commands' outputs of them (the references)."""
    root = tmp_path_factory.mktemp("batch")
    photos, clips, ref = root / "photos", root / "clips", root / "ref"
    for d in (photos, clips, ref):
        d.mkdir()
    pictures = _pictures()
    paths = []
    for name, img in pictures:
        paths.append(photos / f"{name}.png")
        cv2.imwrite(str(paths[-1]), img)
    good_jpeg = cv2.imencode(".jpg", pictures[0][1])[1].tobytes()
    (photos / "corrupt.jpg").write_bytes(good_jpeg[: len(good_jpeg) // 3])  # cut short: truncated
    (clips / "noise.avi").write_bytes(np.random.RandomState(7).bytes(5000))  # no video at all
    videos = _clips(clips)
    code, text, _ = _run("crop", "--image", *paths)
    assert code == 0
    crops = {json.loads(line)["source"]: json.loads(line) for line in text.splitlines()}
    for v in videos:
        assert _run("video", v, "-o", ref / f"{v.stem}.avi", "--jsonl", ref / f"{v.stem}.jsonl")[0] == 0
    return {"root": root, "photos": paths, "videos": videos, "crops": crops, "ref": ref}


class _Killer(threading.Thread):
    """Waits for a video task's state file to show a few frames done, then kills the
    worker process it names with SIGKILL."""

    def __init__(self, out: Path) -> None:
        super().__init__(daemon=True)
        self.out, self.pid, self.item, self.frames = out, None, None, None
        self.stop = threading.Event()

    def run(self) -> None:
        while not self.stop.is_set():
            for f in (self.out / STATE_DIR).glob("*.run"):
                try:
                    state = json.loads(f.read_text())
                except (OSError, ValueError):
                    continue
                # in the middle: a starved thread that sees a finished video lets it be
                if 3 <= state["frames"] <= CLIP_FRAMES - 5 and state["pid"] != os.getpid():
                    self.pid, self.item, self.frames = state["pid"], f.stem, state["frames"]
                    os.kill(self.pid, signal.SIGKILL)
                    return
            time.sleep(0.005)


def _manifest(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / MANIFEST).read_text().splitlines()]


@pytest.fixture(scope="module")
def first(ray_local, corpus):
    """The batch over the photo folder and a glob of the clips, a worker killed mid-video."""
    out = corpus["root"] / "out"
    killer = _Killer(out)
    killer.start()
    code, stdout, stderr = _run("batch", corpus["root"] / "photos", corpus["root"] / "clips" / "*.avi",
                                "--out", out, "--workers", "2")
    killer.stop.set()
    killer.join()
    files = {p.relative_to(out).as_posix(): p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()}
    return {"code": code, "stdout": stdout, "stderr": stderr, "out": out, "killer": killer,
            "manifest": _manifest(out), "files": files}


def _frames(path: Path) -> list[np.ndarray]:
    with read_frames(path) as r:
        return [f for _, f in r]


def _no_timings(rec: dict) -> dict:
    return {k: v for k, v in rec.items() if k != "timings_ms"}


#: The JSON numbers of a photo or a streamed frame may differ from ``recompose video``'s at about
#: 1e-9 relative (seen in the coach's hint: pan, zoom, target, score; in a photo's
#: line ends). It is not threads
#: or OpenMP (OMP_NUM_THREADS=1 gives bit-identical output, and two runs in fresh
#: processes are bit-identical): in one process the numbers change after nothing but a
#: few hundred odd-sized arrays are allocated and kept, i.e. they depend on where the
#: arrays land in memory (SIMD reductions peel differently by alignment), and a Ray
#: worker's memory has another history than a command's. Everything else (names,
#: counts, states, texts) must be equal, and numbers within this.
REL = 1e-6


def _close(a, b, where="") -> None:
    """``a`` equals ``b``; numbers (not integers) within :data:`REL` relative."""
    if isinstance(a, float) or isinstance(b, float):
        assert isinstance(a, (int, float)) and isinstance(b, (int, float)), where
        assert math.isclose(a, b, rel_tol=REL, abs_tol=REL), f"{where}: {a} != {b}"
    elif isinstance(a, dict) and isinstance(b, dict):
        assert a.keys() == b.keys(), where
        for k in a:
            _close(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list) and isinstance(b, list):
        assert len(a) == len(b), where
        for k, (x, y) in enumerate(zip(a, b)):
            _close(x, y, f"{where}[{k}]")
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


def test_close_tells_apart_what_differs():
    _close({"a": [1.0, "x"], "b": None}, {"a": [1.0 + 1e-9, "x"], "b": None})
    for other in ({"a": [1.001, "x"], "b": None}, {"a": [1.0, "y"], "b": None}, {"a": [1.0], "b": None},
                  {"a": [1.0, "x"], "b": 0}):
        with pytest.raises(AssertionError):
            _close({"a": [1.0, "x"], "b": None}, other)


def test_corrupt_inputs_are_lines_and_the_rest_is_done(first, corpus):
    by_input = {r["input"]: r for r in first["manifest"]}
    assert first["code"] == 2
    bad = {str(corpus["root"] / "photos" / "corrupt.jpg"), str(corpus["root"] / "clips" / "noise.avi")}
    assert {i for i, r in by_input.items() if r["status"] == "failed"} == bad
    assert "truncated or corrupt" in by_input[str(corpus["root"] / "photos" / "corrupt.jpg")]["reason"]
    assert "cannot be opened as a video" in by_input[str(corpus["root"] / "clips" / "noise.avi")]["reason"]
    done = {i for i, r in by_input.items() if r["status"] == "done"}
    assert done == {str(p) for p in corpus["photos"] + corpus["videos"]}
    assert "batch: 33 done, 2 failed, 0 skipped" in first["stderr"], first["stderr"]


def test_each_input_once_and_nothing_else_written(first, corpus):
    inputs = [r["input"] for r in first["manifest"]]
    assert len(inputs) == len(set(inputs)) == 35
    expected = {MANIFEST}
    for r in first["manifest"]:
        expected |= set(r["outputs"])
    assert len(expected) == 1 + 2 * 33  # two outputs per input done, none for the failed
    assert set(first["files"]) == expected  # no temporary file, no state left, nothing twice
    assert not any(name.startswith(".") for p in first["out"].rglob("*") for name in [p.name])


def test_a_killed_worker_is_retried_and_its_video_completes(first, corpus):
    killer = first["killer"]
    assert killer.pid is not None, "no video task was seen running"
    rec = next(r for r in first["manifest"] if r["kind"] == "video" and
               __import__("hashlib").sha1(r["input"].encode()).hexdigest()[:16] == killer.item)
    assert 3 <= killer.frames < CLIP_FRAMES  # killed in the middle
    assert rec["status"] == "done" and rec["frames"] == CLIP_FRAMES, (rec, first["stderr"])
    assert rec["worker"]["pid"] != killer.pid  # the retry ran in another worker process
    import psutil

    assert not psutil.pid_exists(killer.pid) or psutil.Process(killer.pid).status() == psutil.STATUS_ZOMBIE


def test_photos_get_the_crop_of_recompose_crop_image(first, corpus):
    out = first["out"]
    for path in corpus["photos"]:
        ref = corpus["crops"][str(path)]
        got = json.loads((out / "photos" / f"{path.stem}.crop.json").read_text())
        _close(_no_timings(got), _no_timings(ref), path.name)
        c = got["crop"]
        img = cv2.imread(str(path))
        x0, y0 = int(np.floor(c["x"])), int(np.floor(c["y"]))
        x1, y1 = int(np.ceil(c["x"] + c["w"])), int(np.ceil(c["y"] + c["h"]))
        cut = cv2.imread(str(out / "photos" / f"{path.stem}_crop.png"))
        assert np.array_equal(cut, img[max(0, y0):min(img.shape[0], y1), max(0, x0):min(img.shape[1], x1)])


def test_videos_get_the_frames_of_recompose_video(first, corpus):
    out, ref = first["out"], corpus["ref"]
    for v in corpus["videos"]:
        got, want = _frames(out / f"{v.stem}_hints.avi"), _frames(ref / f"{v.stem}.avi")
        assert len(got) == len(want) == CLIP_FRAMES
        # the pictures: seen equal to the last bit; the numbers' jitter (REL) cannot move a pixel far
        assert max(int(np.abs(a.astype(int) - b).max()) for a, b in zip(got, want)) <= 2, v.name
        lines = [json.loads(s) for s in (out / f"{v.stem}.frames.jsonl").read_text().splitlines()]
        ref_lines = [json.loads(s) for s in (ref / f"{v.stem}.jsonl").read_text().splitlines()]
        _close([_no_timings(r) for r in lines], [_no_timings(r) for r in ref_lines], v.name)


@pytest.fixture(scope="module")
def second(first, corpus):
    """The same command again, then again once the corrupt picture is mended."""
    args = ("batch", corpus["root"] / "photos", corpus["root"] / "clips" / "*.avi", "--out", first["out"])
    again = _run(*args)
    manifest = _manifest(first["out"])
    files = {p.relative_to(first["out"]).as_posix(): p.stat().st_mtime_ns for p in first["out"].rglob("*")
             if p.is_file()}
    shutil.copyfile(corpus["photos"][0], corpus["root"] / "photos" / "corrupt.jpg")
    mended = _run(*args)
    return {"again": again, "manifest": manifest, "files": files, "mended": mended,
            "manifest3": _manifest(first["out"])}


def test_a_rerun_skips_everything_done(second, first):
    code, _, stderr = second["again"]
    assert code == 2  # the two bad inputs were tried again, and failed again
    assert "batch: 0 done, 2 failed, 33 skipped" in stderr, stderr
    status = {r["input"]: r["status"] for r in second["manifest"]}
    assert sorted(status.values()).count("skipped") == 33 and len(status) == len(second["manifest"]) == 35
    # not one output was written again
    assert {k: v for k, v in second["files"].items() if k != MANIFEST} == \
        {k: v for k, v in first["files"].items() if k != MANIFEST}


def test_a_rerun_retries_what_failed(second, corpus, first):
    code, _, stderr = second["mended"]
    assert "batch: 1 done, 1 failed, 33 skipped" in stderr and code == 2
    mended = str(corpus["root"] / "photos" / "corrupt.jpg")
    rec = next(r for r in second["manifest3"] if r["input"] == mended)
    assert rec["status"] == "done"
    _, text, _ = _run("crop", "--image", mended)
    got = json.loads((first["out"] / "photos" / "corrupt.crop.json").read_text())
    _close(_no_timings(got), _no_timings(json.loads(text)), "mended")


def test_recompose_mode_matches_recompose_image_and_video(ray_local, corpus, tmp_path):
    photos, clip = corpus["photos"][:3], corpus["videos"][1]
    out = tmp_path / "out"
    code, _, stderr = _run("batch", *photos, clip, "--out", out, "--mode", "recompose", "--width-scale", "0.8")
    assert code == 0, stderr
    for p in photos:
        ref_png = tmp_path / f"{p.stem}.png"
        _, text, _ = _run("image", p, "-o", ref_png, "--width-scale", "0.8")
        want = json.loads(text)
        got = json.loads((out / f"{p.stem}.image.json").read_text())
        drop = ("timings_ms", "output")
        _close({k: v for k, v in got.items() if k not in drop}, {k: v for k, v in want.items() if k not in drop}, p.name)
        a, b = cv2.imread(str(out / f"{p.stem}_recomposed.png")), cv2.imread(str(ref_png))
        assert a.shape == b.shape and int(np.abs(a.astype(int) - b).max()) <= 2, p.name
    ref_avi = tmp_path / "ref.avi"
    assert _run("video", clip, "-o", ref_avi, "--mode", "recompose", "--width-scale", "0.8")[0] == 0
    got, want = _frames(out / f"{clip.stem}_recomposed.avi"), _frames(ref_avi)
    assert len(got) == len(want) == CLIP_FRAMES
    # a warp solved on numbers that differ by REL may move an edge pixel by a level or two
    assert max(int(np.abs(a.astype(int) - b).max()) for a, b in zip(got, want)) <= 2
