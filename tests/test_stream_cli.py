"""recompose video, live and bench: contracts, bad input, stopping, and nothing half-written."""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

import adapters.stream_cli as stream_cli
from adapters.cli import main
from adapters.video import VideoSink
from conftest import SAMPLES

pytestmark = pytest.mark.slow  # the whole module (pytest -m "not slow" leaves it out)

CLIP = SAMPLES / "clips" / "pan.avi"


def _frames(path: Path) -> list[np.ndarray]:
    cap = cv2.VideoCapture(str(path))
    out = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        out.append(f)
    return out


def test_video_hints_writes_overlay_and_json_lines(tmp_path, capsys):
    out, jl = tmp_path / "o.avi", tmp_path / "o.jsonl"
    code = main(["video", str(CLIP), "-o", str(out), "--jsonl", str(jl), "--saliency", "onnx"])
    err = capsys.readouterr().err
    assert code == 0 and "sound" in err
    frames = _frames(out)
    truth = json.loads((SAMPLES / "clips" / "pan.truth.json").read_text())
    n = len(truth["windows"]) if "windows" in truth else len(truth["frames"])
    assert len(frames) == n and frames[0].shape[:2] == (360, 480)
    recs = [json.loads(s) for s in jl.read_text().splitlines()]
    assert [r["frame"] for r in recs] == list(range(n))
    for r in recs:
        c = r["crop"]
        assert 0 <= c["x"] and c["x"] + c["w"] <= 480 + 1e-6 and 0 <= c["y"] and c["y"] + c["h"] <= 360 + 1e-6
        h = r["hint"]
        assert {"pan", "zoom", "tilt_deg", "text", "state", "score", "target"} <= h.keys()
        assert isinstance(r["region"], int) and h["state"] in ("adjust", "good", "no subject")
        if h["state"] == "no subject":  # quiet
            assert h["target"] is None and h["score"] is None and h["text"] == "" and h["zoom"] == 1.0
        else:  # the hint is the move that brings the target to the frame
            t = h["target"]
            assert h["zoom"] == pytest.approx(480 / t["w"], rel=1e-6) and 0 <= h["score"] <= 100
            assert h["pan"][0] == pytest.approx((t["x"] + t["w"] / 2 - 240) / 480, abs=1e-9)
            assert t["h"] == pytest.approx(t["w"] * 360 / 480, rel=1e-9)
    # the overlay differs from the input (it is drawn on) but keeps its size
    src = _frames(CLIP)
    assert np.abs(frames[3].astype(int) - src[3].astype(int)).mean() > 2


def test_video_recompose_mode(tmp_path, capsys):
    out = tmp_path / "r.avi"
    assert main(["video", str(CLIP), "-o", str(out), "--mode", "recompose", "--saliency", "onnx"]) == 0
    frames = _frames(out)
    assert len(frames) == len(_frames(CLIP)) and frames[0].shape[:2] == (360, 480)


def test_truncated_video_says_so_and_keeps_what_was_written(tmp_path, capsys):
    data = CLIP.read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(data[: len(data) // 2])
    out = tmp_path / "o.avi"
    code = main(["video", str(cut), "-o", str(out), "--saliency", "spectral"])
    err = capsys.readouterr().err
    assert code == 2 and "truncated" in err and "Traceback" not in err
    kept = _frames(out)
    assert 0 < len(kept) < len(_frames(CLIP))


@pytest.mark.parametrize("content", [b"", b"not a video at all"])
def test_unopenable_video_is_a_clear_error(tmp_path, capsys, content):
    bad = tmp_path / "bad.avi"
    bad.write_bytes(content)
    out = tmp_path / "o.avi"
    assert main(["video", str(bad), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "bad.avi" in err and "Traceback" not in err and not out.exists()


def test_unwritable_output_leaves_nothing(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    out = blocker / "o.avi"  # a path under a file: no disk can hold it
    assert main(["video", str(CLIP), "-o", str(out), "--saliency", "spectral"]) == 2
    err = capsys.readouterr().err
    assert "o.avi" in err and "Traceback" not in err
    assert not any(p.name.endswith(".avi") for p in tmp_path.rglob("*"))


def test_live_without_camera_fails_clearly(capsys):
    assert main(["live", "--camera", "7"]) == 2
    err = capsys.readouterr().err
    assert "no camera 7" in err and "--source" in err


def test_live_on_a_file_source(tmp_path, capsys):
    jl = tmp_path / "l.jsonl"
    assert main(["live", "--source", str(CLIP), "--jsonl", str(jl), "--frames", "12", "--saliency", "spectral"]) == 0
    recs = [json.loads(s) for s in jl.read_text().splitlines()]
    assert len(recs) == 12 and all("dropped" in r for r in recs)
    assert "dropped" in capsys.readouterr().err


def test_bench_reports_percentiles_and_a_comparable_json(tmp_path, capsys):
    rep = tmp_path / "b.json"
    assert main(["bench", "--frames", "16", "--json", str(rep), "--saliency", "spectral"]) == 0
    out = capsys.readouterr().out
    assert "p50" in out and "fps" in out
    r = json.loads(rep.read_text())
    assert r["schema"] == 1 and {"platform", "cpus"} <= r["machine"].keys()
    assert {"numpy", "cv2", "osqp", "python"} <= r["versions"].keys()
    assert r["settings"]["mode"] == "hints" and r["settings"]["frames"] == 16
    for stage in ("crop", "total", "frame"):
        s = r["stages_ms"][stage]
        assert s["p50"] <= s["p95"] <= s["p99"]
    assert r["fps"] == pytest.approx(1e3 / r["stages_ms"]["frame"]["p50"])


def test_bench_on_a_folder_and_bad_sources(tmp_path, capsys):
    for k in range(3):
        cv2.imwrite(str(tmp_path / f"{k}.png"), np.random.RandomState(k).randint(0, 255, (120, 160, 3), np.uint8))
    assert main(["bench", "--source", str(tmp_path), "--frames", "6", "--saliency", "spectral"]) == 0
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["bench", "--source", str(empty), "--frames", "6"]) == 2
    assert "no pictures" in capsys.readouterr().err


# ----------------------------------------------------------------------------------
# issue 8: bad frames, corrupt sources, signals, nothing left half-done
# ----------------------------------------------------------------------------------
def _small_clip(path: Path, n: int = 20) -> Path:
    rng = np.random.RandomState(2376609660)
    with VideoSink(path, fps=15) as sink:
        for i in range(n):
            f = np.clip(12 + 7 * i + rng.normal(0, 3, (64, 96, 3)), 0, 255).astype(np.uint8)
            f[20:40, 10 + 2 * i:30 + 2 * i] = 250
            sink.write(f)
    return path


class _Engine:
    """Wraps the real engine; ``on(k)`` runs before the k-th update (0-based)."""

    def __init__(self, engine, on) -> None:
        self.engine, self.on, self.calls = engine, on, 0

    def update(self, frame):
        k, self.calls = self.calls, self.calls + 1
        self.on(k)
        return self.engine.update(frame)


def _wrap_engine(monkeypatch, on):
    real = stream_cli.make_engine
    monkeypatch.setattr(stream_cli, "make_engine", lambda args, err, **kw: _Engine(real(args, err, **kw), on))


def _no_hidden(folder: Path) -> bool:
    return not [p for p in folder.iterdir() if p.name.startswith(".")]


def test_a_frame_the_engine_refuses_is_reported_and_the_stream_goes_on(tmp_path, capsys, monkeypatch):
    def on(k):
        if k in (5, 9):
            raise ValueError(f"frame must be larger, got a bad one ({k})")

    _wrap_engine(monkeypatch, on)
    clip, out, jl = _small_clip(tmp_path / "c.avi"), tmp_path / "o.avi", tmp_path / "o.jsonl"
    code = main(["video", str(clip), "-o", str(out), "--jsonl", str(jl), "--saliency", "spectral"])
    err = capsys.readouterr().err
    assert code == 2
    assert [json.loads(s)["frame"] for s in jl.read_text().splitlines()] == [i for i in range(20) if i not in (5, 9)]
    assert len(_frames(out)) == 18
    lines = err.splitlines()
    assert any("frame 5:" in ln and "skipped" in ln for ln in lines) and any("frame 9:" in ln for ln in lines)
    assert "2 frames the engine could not take" in lines[-1]


def test_a_bad_picture_from_the_engine_skips_that_frame_only(tmp_path, capsys, monkeypatch):
    real = stream_cli.frame_picture
    calls = []

    def picture(res, frame, mode):
        calls.append(1)
        return np.zeros((4, 4, 3), np.float32) if len(calls) == 4 else real(res, frame, mode)

    monkeypatch.setattr(stream_cli, "frame_picture", picture)
    clip, out, jl = _small_clip(tmp_path / "c.avi", 8), tmp_path / "o.avi", tmp_path / "o.jsonl"
    assert main(["video", str(clip), "-o", str(out), "--jsonl", str(jl), "--saliency", "spectral"]) == 2
    assert [json.loads(s)["frame"] for s in jl.read_text().splitlines()] == [0, 1, 2, 4, 5, 6, 7]
    assert len(_frames(out)) == 7 and "frame 3: the engine's picture" in capsys.readouterr().err


def test_a_video_whose_frames_all_fail_leaves_nothing(tmp_path, capsys, monkeypatch):
    def on(k):
        raise ValueError("frame too small")

    _wrap_engine(monkeypatch, on)
    clip = _small_clip(tmp_path / "c.avi", 8)
    code = main(["video", str(clip), "-o", str(tmp_path / "o.avi"), "--jsonl", str(tmp_path / "o.jsonl"),
                 "--saliency", "spectral"])
    err = capsys.readouterr().err
    assert code == 2 and "wrote nothing" in err.splitlines()[-1]
    assert "further bad frames are counted" in err and err.count("frame too small") == 5
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.avi"]


def test_the_jsonl_numbers_are_the_sources_past_corrupt_frames(tmp_path, capsys):
    clip = _small_clip(tmp_path / "c.avi", 20)
    data = bytearray(clip.read_bytes())
    pos, chunks = data.index(b"movi") + 4, []
    while len(chunks) < 20:
        pos = data.index(b"00dc", pos)
        size = int.from_bytes(data[pos + 4:pos + 8], "little")
        chunks.append((pos + 8, size))
        pos += 8 + size
    for k in (13, 14, 15):
        off, size = chunks[k]
        data[off:off + size] = bytes(size)
    bad = tmp_path / "bad.avi"
    bad.write_bytes(bytes(data))
    out, jl = tmp_path / "o.avi", tmp_path / "o.jsonl"
    assert main(["video", str(bad), "-o", str(out), "--jsonl", str(jl), "--saliency", "spectral"]) == 2
    err = capsys.readouterr().err
    assert [json.loads(s)["frame"] for s in jl.read_text().splitlines()] == [i for i in range(20) if i not in (13, 14, 15)]
    assert len(_frames(out)) == 17
    assert "skipped 3 corrupt frames (13, 14, 15)" in err.splitlines()[-1]


def test_live_on_a_truncated_source_says_so(tmp_path, capsys):
    data = CLIP.read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(data[: len(data) // 3])
    jl = tmp_path / "l.jsonl"
    code = main(["live", "--source", str(cut), "--jsonl", str(jl), "--saliency", "spectral"])
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert code == 2 and "truncated" in last and "cut.avi" in last
    assert jl.read_text().count("\n") > 0


@pytest.mark.parametrize("sends, kept, code", [
    ([signal.SIGTERM], 6, 143),          # stops after the frame in hand
    ([signal.SIGINT, signal.SIGINT], 5, 130),  # the second one gives that frame up
])
def test_video_stopped_in_process_keeps_the_frames_and_restores_handlers(tmp_path, capsys, monkeypatch,
                                                                       sends, kept, code):
    def on(k):
        if k == 5:
            for sig in sends:
                os.kill(os.getpid(), sig)

    _wrap_engine(monkeypatch, on)
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    clip, out, jl = _small_clip(tmp_path / "c.avi"), tmp_path / "o.avi", tmp_path / "o.jsonl"
    assert main(["video", str(clip), "-o", str(out), "--jsonl", str(jl), "--saliency", "spectral"]) == code
    err = capsys.readouterr().err
    assert len(_frames(out)) == kept
    assert [json.loads(s)["frame"] for s in jl.read_text().splitlines()] == list(range(kept))
    assert f"after {kept} frames" in err.splitlines()[-1] and _no_hidden(tmp_path)
    assert {s: signal.getsignal(s) for s in before} == before


def test_live_stopped_by_ctrl_c_without_frames_is_a_normal_stop(tmp_path, capsys, monkeypatch):
    _wrap_engine(monkeypatch, lambda k: os.kill(os.getpid(), signal.SIGINT) if k == 3 else None)
    out, jl = tmp_path / "o.avi", tmp_path / "o.jsonl"
    code = main(["live", "--source", str(CLIP), "--out", str(out), "--jsonl", str(jl), "--saliency", "spectral"])
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert code == 0 and last.startswith("recompose: live: showed 4 frames")
    assert len(_frames(out)) == 4 and len(jl.read_text().splitlines()) == 4 and _no_hidden(tmp_path)


def test_live_stopped_by_ctrl_c_before_its_frames_is_interrupted(tmp_path, capsys, monkeypatch):
    _wrap_engine(monkeypatch, lambda k: os.kill(os.getpid(), signal.SIGINT) if k == 3 else None)
    jl = tmp_path / "o.jsonl"
    code = main(["live", "--source", str(CLIP), "--jsonl", str(jl), "--frames", "20", "--saliency", "spectral"])
    assert code == 130 and "interrupted by SIGINT after 4 frames" in capsys.readouterr().err
    assert len(jl.read_text().splitlines()) == 4


@pytest.mark.parametrize("argv", [
    ["bench", "--frames", "0"], ["bench", "--frames", "-5"], ["live", "--camera", "-1"], ["live", "--frames", "-1"],
])
def test_bad_numbers_are_usage_errors(argv, capsys):
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2 and "argument --" in capsys.readouterr().err


def test_bench_writes_its_report_atomically_and_refuses_a_folder(tmp_path, capsys):
    (tmp_path / "adir").mkdir()
    assert main(["bench", "--frames", "2", "--json", str(tmp_path / "adir"), "--saliency", "spectral"]) == 2
    assert "--json" in capsys.readouterr().err
    rep = tmp_path / "r.json"
    assert main(["bench", "--frames", "3", "--json", str(rep), "--saliency", "spectral"]) == 0
    assert json.loads(rep.read_text())["settings"]["frames"] == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adir", "r.json"]


class _FakeCamera:
    """A camera of 64x48 frames; ``fail_after`` reads, it raises (a driver error)."""

    def __init__(self, fail_after: int | None = None) -> None:
        self.fail_after, self.reads, self.released = fail_after, 0, False

    def isOpened(self):
        return not self.released

    def read(self):
        self.reads += 1
        if self.fail_after is not None and self.reads > self.fail_after:
            raise OSError("the driver fell over")
        time.sleep(0.005)
        f = np.full((48, 64, 3), 60, np.uint8)
        f[10:30, 20:40] = 240
        return True, f

    def release(self):
        self.released = True


def _fake_camera(monkeypatch, cam):
    from adapters import camera

    monkeypatch.setattr(camera, "iter_camera", lambda index, **kw: camera.CameraStream(cam))


def test_live_camera_failing_mid_stream_keeps_the_frames_and_releases_it(tmp_path, capsys, monkeypatch):
    cam = _FakeCamera(fail_after=3)
    _fake_camera(monkeypatch, cam)
    jl = tmp_path / "o.jsonl"
    assert main(["live", "--jsonl", str(jl), "--saliency", "spectral"]) == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert "the source failed: the driver fell over" in last
    # the newest frame wins the hand-over, so a stale one may be dropped: what is kept is
    # whole records of the 3 frames read, in order, and the last line counts them
    frames = [json.loads(line)["frame"] for line in jl.read_text().splitlines()]
    assert frames and frames == sorted(set(frames)) and set(frames) <= {0, 1, 2}
    assert f"({len(frames)} line" in last
    assert cam.released and _no_hidden(tmp_path)


def test_live_camera_stopped_by_ctrl_c_is_released(tmp_path, capsys, monkeypatch):
    cam = _FakeCamera()
    _fake_camera(monkeypatch, cam)
    _wrap_engine(monkeypatch, lambda k: os.kill(os.getpid(), signal.SIGINT) if k == 2 else None)
    out, jl = tmp_path / "o.avi", tmp_path / "o.jsonl"
    assert main(["live", "--out", str(out), "--jsonl", str(jl), "--saliency", "spectral"]) == 0
    assert cam.released and len(_frames(out)) == 3 == len(jl.read_text().splitlines())
    assert not [t for t in threading.enumerate() if t.name == "LatestFrame"]


@pytest.mark.parametrize("command", ["video", "bench"])
def test_no_faces_turns_the_face_detector_off(tmp_path, capsys, monkeypatch, command):
    """--no-faces was accepted and ignored by video, live and bench (issue 12): the
    stream's face detector must not run with it, and must run without it."""
    import engine.stream as stream

    calls = []
    real = stream.detect_faces
    monkeypatch.setattr(stream, "detect_faces", lambda *a, **k: calls.append(1) or real(*a, **k))
    argv = [command, str(CLIP), "-o", str(tmp_path / "o.avi")] if command == "video" else [
        command, "--source", str(CLIP), "--frames", "24", "--json", str(tmp_path / "r.json")]
    assert main([*argv, "--saliency", "onnx", "--no-faces"]) == 0
    assert calls == []
    assert main([*argv, "--saliency", "onnx"]) == 0
    assert len(calls) > 0
    capsys.readouterr()
