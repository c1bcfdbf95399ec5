"""Faults of ``recompose video`` and ``recompose live`` in real processes (issue 8).

A run stopped by a signal keeps what it did, finalised; a closed stdout never loses the
video; an output that would overwrite an input, or cannot be written, is refused before
any frame; a FIFO given as the input fails at once instead of hanging.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from conftest import REPO, SAMPLES

PAN = SAMPLES / "clips" / "pan.avi"
N_LONG = 240
FAST = ["--saliency", "spectral"]

# slow: each test runs the command line in a subprocess
pytestmark = [pytest.mark.slow, pytest.mark.skipif(not hasattr(signal, "SIGHUP"), reason="POSIX signals")]


def _cmd(*args) -> list[str]:
    return [sys.executable, "-m", "adapters.cli", *map(str, args)]


def _env() -> dict:
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env.pop("RECOMPOSE_DEBUG", None)
    return env


def run(*args, cwd, timeout=60) -> subprocess.CompletedProcess:
    return subprocess.run(_cmd(*args), cwd=cwd, env=_env(), capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL)


def _default_signals(ignore=()):
    """The child starts with default dispositions even if this runner ignores SIGINT
    (a background job of a script does), which the command would respect."""

    def reset():
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            signal.signal(sig, signal.SIG_IGN if sig in ignore else signal.SIG_DFL)

    return reset


def start(*args, cwd, stdout=subprocess.DEVNULL, ignore=()) -> subprocess.Popen:
    return subprocess.Popen(_cmd(*args), cwd=cwd, env=_env(), stdout=stdout, stderr=subprocess.PIPE, text=True,
                            stdin=subprocess.DEVNULL, preexec_fn=_default_signals(ignore))


def count_frames(path: Path) -> int:
    cap = cv2.VideoCapture(str(path))
    assert cap.isOpened(), f"{path} does not open"
    n = 0
    while cap.read()[0]:
        n += 1
    cap.release()
    return n


def jsonl_frames(path: Path) -> list[int]:
    text = path.read_text()
    assert text == "" or text.endswith("\n"), "the last line is cut"
    return [json.loads(line)["frame"] for line in text.splitlines()]


def hidden(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def wait_for_work(proc: subprocess.Popen, folder: Path, min_bytes: int = 150_000, limit_s: float = 30.0) -> None:
    """Until the hidden video being written holds a few frames (or the process ended)."""
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"the run ended before the signal: {proc.stderr.read()}")
        parts = [p for p in folder.glob(".*.part.avi")]
        if any(p.stat().st_size >= min_bytes for p in parts if p.exists()):
            return
        time.sleep(0.02)
    proc.kill()
    pytest.fail("no frame was written in time")


@pytest.fixture(scope="module")
def long_clip(tmp_path_factory) -> Path:
    """240 frames of 320x240 (the sample pan, looped): long enough to be interrupted."""
    folder = tmp_path_factory.mktemp("clip")
    cap = cv2.VideoCapture(str(PAN))
    frames = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(cv2.resize(f, (320, 240), interpolation=cv2.INTER_AREA))
    out = folder / "long.avi"
    w = cv2.VideoWriter(str(out), cv2.CAP_FFMPEG, cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (320, 240))
    for k in range(N_LONG):
        w.write(frames[k % len(frames)])
    w.release()
    return out


@pytest.fixture
def small_clip(tmp_path) -> Path:
    out = tmp_path / "m.avi"
    w = cv2.VideoWriter(str(out), cv2.CAP_FFMPEG, cv2.VideoWriter_fourcc(*"MJPG"), 15.0, (96, 64))
    rng = np.random.RandomState(2376609660)
    for i in range(10):
        w.write(rng.randint(0, 255, (64, 96, 3), np.uint8))
    w.release()
    return out


# ----------------------------------------------------------------------------------
# a stopped run keeps its work
# ----------------------------------------------------------------------------------
@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143), (signal.SIGHUP, 129)],
                         ids=["INT", "TERM", "HUP"])
def test_video_stopped_by_a_signal_keeps_its_frames(tmp_path, long_clip, sig, code):
    out, jl = tmp_path / "o.avi", tmp_path / "o.jsonl"
    with start("video", long_clip, "-o", out, "--jsonl", jl, *FAST, cwd=tmp_path) as proc:
        wait_for_work(proc, tmp_path)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=30)
    assert proc.returncode == code, err
    n = count_frames(out)
    assert 0 < n < N_LONG
    assert jsonl_frames(jl) == list(range(n))
    assert hidden(tmp_path) == []  # no .part file left
    last = err.strip().splitlines()[-1]
    assert f"interrupted by {sig.name} after {n} frames" in last and f"o.avi ({n} frames)" in last, err
    assert "Traceback" not in err


def test_a_signal_ignored_at_the_start_stays_ignored(tmp_path, long_clip):
    """Under nohup SIGHUP is ignored: the run goes on; SIGTERM still stops it cleanly."""
    out, jl = tmp_path / "o.avi", tmp_path / "o.jsonl"
    with start("video", long_clip, "-o", out, "--jsonl", jl, *FAST, cwd=tmp_path, ignore=(signal.SIGHUP,)) as proc:
        wait_for_work(proc, tmp_path)
        proc.send_signal(signal.SIGHUP)
        time.sleep(0.3)
        assert proc.poll() is None
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
    assert proc.returncode == 143 and "SIGTERM" in err
    assert len(jsonl_frames(jl)) == count_frames(out) > 0 and hidden(tmp_path) == []


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 0), (signal.SIGTERM, 143)], ids=["INT", "TERM"])
def test_live_stopped_by_a_signal_keeps_its_frames(tmp_path, long_clip, sig, code):
    """Ctrl-C is how a viewfinder without --frames is stopped: a normal end."""
    out, jl = tmp_path / "o.avi", tmp_path / "o.jsonl"
    with start("live", "--source", long_clip, "--out", out, "--jsonl", jl, *FAST, cwd=tmp_path) as proc:
        wait_for_work(proc, tmp_path)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=30)
    assert proc.returncode == code, err
    n = count_frames(out)
    frames = jsonl_frames(jl)
    assert 0 < n < N_LONG and len(frames) == n
    assert frames == sorted(set(frames)) and frames[-1] < N_LONG  # source numbers, stale ones dropped
    assert hidden(tmp_path) == []
    last = err.strip().splitlines()[-1]
    word = "showed" if code == 0 else f"interrupted by {sig.name} after"
    assert f"live: {word} {n} frames" in last and f"o.jsonl ({n} lines)" in last, err


def test_video_with_stdout_closed_still_writes_the_video(tmp_path, long_clip):
    """`--jsonl - | head -1`: the JSON lines stop, the video is finished."""
    out = tmp_path / "o.avi"
    with start("video", long_clip, "-o", out, "--jsonl", "-", *FAST, cwd=tmp_path, stdout=subprocess.PIPE) as proc:
        first = proc.stdout.readline()
        proc.stdout.close()  # what `head -1` does
        err = proc.stderr.read()
        proc.wait(timeout=60)
    assert json.loads(first)["frame"] == 0
    assert proc.returncode == 0, err
    assert count_frames(out) == N_LONG
    assert "reader closed it" in err and "Traceback" not in err and "BrokenPipe" not in err
    assert hidden(tmp_path) == []


def test_video_piped_to_head_through_a_shell(tmp_path, small_clip):
    out = tmp_path / "o.avi"
    cmd = " ".join(f"'{c}'" for c in _cmd("video", small_clip, "-o", out, "--jsonl", "-", *FAST))
    res = subprocess.run(f"set -o pipefail; {cmd} | head -1", shell=True, executable="/bin/bash", cwd=tmp_path,
                         env=_env(), capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert len(res.stdout.splitlines()) == 1 and count_frames(out) == 10


def test_live_with_stdout_closed_stops_and_keeps_the_video(tmp_path, long_clip):
    out = tmp_path / "o.avi"
    with start("live", "--source", long_clip, "--out", out, *FAST, cwd=tmp_path, stdout=subprocess.PIPE) as proc:
        lines = [proc.stdout.readline() for _ in range(2)]
        proc.stdout.close()
        err = proc.stderr.read()
        proc.wait(timeout=30)
    assert proc.returncode == 0, err
    assert all(json.loads(s)["frame"] >= 0 for s in lines)
    assert 2 <= count_frames(out) < N_LONG and hidden(tmp_path) == []
    assert "nobody reads" in err


# ----------------------------------------------------------------------------------
# refused before any work
# ----------------------------------------------------------------------------------
@pytest.mark.parametrize("argv", [
    ["video", "m.avi", "-o", "m.avi"],
    ["video", "m.avi", "-o", "./m.avi"],
    ["video", "m.avi", "-o", "o.avi", "--jsonl", "m.avi"],
    ["video", "m.avi", "-o", "s.avi", "--jsonl", "s.avi"],
    ["video", "m.avi", "-o", "link.avi"],
    ["live", "--source", "m.avi", "--out", "m.avi"],
    ["live", "--source", "m.avi", "--jsonl", "m.avi"],
    ["live", "--source", "m.avi", "--out", "s.avi", "--jsonl", "s.avi"],
    ["bench", "--source", "m.avi", "--json", "m.avi"],
])
def test_overwriting_an_input_or_sharing_an_output_is_refused(tmp_path, small_clip, argv):
    os.link(small_clip, tmp_path / "link.avi")  # a hard link is the same file
    before = digest(small_clip)
    names = sorted(p.name for p in tmp_path.iterdir())
    res = run(*argv, *FAST, cwd=tmp_path)
    assert res.returncode == 2
    assert len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert "would write over" in res.stderr or "cannot share" in res.stderr
    assert digest(small_clip) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == names


@pytest.mark.parametrize("argv, option", [
    (["video", "m.avi", "-o", "adir/"], "-o"),
    (["video", "m.avi", "-o", "adir"], "-o"),
    (["video", "m.avi", "-o", "x.txt"], "-o"),
    (["video", "m.avi", "-o", "plain/o.avi"], "-o"),
    (["video", "m.avi", "-o", "o.avi", "--jsonl", "adir"], "--jsonl"),
    (["video", "m.avi", "-o", "o.avi", "--jsonl", "plain/o.jsonl"], "--jsonl"),
    (["live", "--source", "m.avi", "--out", "x.txt"], "--out"),
    (["live", "--source", "m.avi", "--jsonl", "adir/"], "--jsonl"),
    (["bench", "--json", "adir/"], "--json"),
    (["bench", "--json", "plain/r.json"], "--json"),
])
def test_an_output_that_cannot_be_written_is_refused_before_work(tmp_path, small_clip, argv, option):
    (tmp_path / "adir").mkdir()
    (tmp_path / "plain").write_text("a file, not a folder")
    names = sorted(p.name for p in tmp_path.iterdir())
    t0 = time.monotonic()
    res = run(*argv, *FAST, cwd=tmp_path)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"recompose: {option} "), res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == names  # nothing written, not even a .part
    assert time.monotonic() - t0 < 20


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root writes into read-only folders")
def test_an_unwritable_folder_is_refused_before_work(tmp_path, small_clip):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        res = run("video", small_clip, "-o", ro / "o.avi", *FAST, cwd=tmp_path)
        assert res.returncode == 2 and "not writable" in res.stderr
        assert len(res.stderr.strip().splitlines()) == 1 and list(ro.iterdir()) == []
    finally:
        ro.chmod(0o755)


@pytest.mark.parametrize("argv, option", [
    (["bench", "--frames", "0"], "--frames"),
    (["bench", "--frames", "-5"], "--frames"),
    (["bench", "--frames", "many"], "--frames"),
    (["live", "--camera", "-1"], "--camera"),
    (["live", "--frames", "-1"], "--frames"),
])
def test_bad_numbers_are_usage_errors(tmp_path, argv, option):
    res = run(*argv, cwd=tmp_path, timeout=30)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and f"argument {option}" in lines[0], res.stderr
    assert "internal error" not in res.stderr


@pytest.mark.parametrize("argv", [
    ["video", "{fifo}", "-o", "o.avi"],
    ["live", "--source", "{fifo}", "--jsonl", "o.jsonl"],
    ["bench", "--source", "{fifo}"],
    ["video", "/dev/zero", "-o", "o.avi"],
])
def test_a_fifo_or_a_device_as_input_fails_at_once(tmp_path, argv):
    fifo = tmp_path / "pipe.avi"
    os.mkfifo(fifo)
    argv = [a.format(fifo=fifo) for a in argv]
    res = run(*argv, *FAST, cwd=tmp_path, timeout=20)  # a hang fails the test here
    assert res.returncode == 2
    assert len(res.stderr.strip().splitlines()) == 1 and "not a regular file" in res.stderr, res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pipe.avi"]


def test_a_video_with_no_frame_leaves_nothing(tmp_path):
    empty = tmp_path / "empty.avi"
    w = cv2.VideoWriter(str(empty), cv2.CAP_FFMPEG, cv2.VideoWriter_fourcc(*"MJPG"), 15.0, (96, 64))
    w.release()
    assert empty.stat().st_size > 0  # a header and no frame
    res = run("video", empty, "-o", "o.avi", "--jsonl", "o.jsonl", *FAST, cwd=tmp_path)
    assert res.returncode == 2 and "wrote nothing" in res.stderr.strip().splitlines()[-1]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty.avi"]


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="no /dev/full")
@pytest.mark.parametrize("argv", [
    ["video", "m.avi", "-o", "o.avi", "--jsonl", "/dev/full"],
    ["bench", "--frames", "2", "--json", "/dev/full"],
])
def test_a_full_disk_is_one_line_and_a_device_is_never_replaced(tmp_path, small_clip, argv):
    res = run(*argv, *FAST, cwd=tmp_path)
    assert res.returncode == 2 and "No space left" in res.stderr.strip().splitlines()[-1], res.stderr
    assert "Traceback" not in res.stderr and Path("/dev/full").is_char_device()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.avi"]


def test_json_lines_to_dev_null(tmp_path, small_clip):
    res = run("video", "m.avi", "-o", "o.avi", "--jsonl", "/dev/null", *FAST, cwd=tmp_path)
    assert res.returncode == 0 and Path("/dev/null").is_char_device()
    assert count_frames(tmp_path / "o.avi") == 10 and hidden(tmp_path) == []
