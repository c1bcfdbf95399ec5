"""recompose video, live and bench: contracts, bad input, and nothing half-written."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from adapters.cli import main

REPO = Path(__file__).resolve().parents[1]
CLIP = REPO / "sample_frames" / "clips" / "pan.avi"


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
    truth = json.loads((REPO / "sample_frames" / "clips" / "pan.truth.json").read_text())
    n = len(truth["windows"]) if "windows" in truth else len(truth["frames"])
    assert len(frames) == n and frames[0].shape[:2] == (360, 480)
    recs = [json.loads(s) for s in jl.read_text().splitlines()]
    assert [r["frame"] for r in recs] == list(range(n))
    for r in recs:
        c = r["crop"]
        assert 0 <= c["x"] and c["x"] + c["w"] <= 480 + 1e-6 and 0 <= c["y"] and c["y"] + c["h"] <= 360 + 1e-6
        assert {"pan", "zoom", "tilt_deg", "text"} <= r["hint"].keys() and isinstance(r["region"], int)
        assert r["hint"]["zoom"] == pytest.approx(480 / c["w"], rel=1e-6)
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
