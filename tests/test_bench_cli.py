"""``recompose bench --plot`` and ``--compare`` (issue 12, item 6)."""

from __future__ import annotations

import json
import re
import struct
import subprocess
import sys
from pathlib import Path

import pytest

from adapters.cli import main

pytestmark = pytest.mark.slow  # runs the command line on the sample frames (pytest -m "not slow" leaves it out)

ROOT = Path(__file__).resolve().parents[1]
DOC = (ROOT / "docs" / "schema.md").read_text(encoding="utf-8")


def _png_size(path: Path) -> tuple[int, int]:
    """Width and height from the PNG's signature and IHDR chunk, read by hand."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG signature"
    length, kind = struct.unpack(">I4s", data[8:16])
    assert kind == b"IHDR" and length == 13
    return struct.unpack(">II", data[16:24])


def _documented_plot_size() -> tuple[int, int]:
    section = DOC[DOC.index("### `recompose bench --plot PATH`"):]
    m = re.search(r"\*\*(\d+) × (\d+)\*\* pixels \(width × height", section)
    assert m, "docs/schema.md gives the plot's size"
    return int(m.group(1)), int(m.group(2))


def test_plot_is_a_png_of_the_documented_size(tmp_path, capsys):
    import cv2

    plot, report = tmp_path / "sub" / "lat.png", tmp_path / "r.json"
    code = main(["bench", "--frames", "8", "--saliency", "spectral", "--plot", str(plot), "--json", str(report)])
    assert code == 0
    assert _png_size(plot) == _documented_plot_size() == (1000, 600)
    img = cv2.imread(str(plot), cv2.IMREAD_UNCHANGED)
    assert img is not None and img.shape == (600, 1000, 3)
    # the red dashed budget line: pure-ish red pixels in one column of the plot area
    red = (img[..., 2] > 180) & (img[..., 1] < 90) & (img[..., 0] < 90)
    assert red.sum(axis=0).max() > 100
    assert "latency plot ->" in capsys.readouterr().out
    assert json.loads(report.read_text())["budget_ms"] == pytest.approx(1000 / 30)


def _report(stages: dict, fps: float) -> dict:
    return {"schema": 1, "settings": {"mode": "hints", "saliency": "gbvs", "frames": 10, "size": [640, 480]},
            "stages_ms": {k: {"p50": a, "p95": b, "p99": b, "mean": a} for k, (a, b) in stages.items()}, "fps": fps}


def _rows(out: str) -> dict[str, list[str]]:
    rows = {}
    for line in out.splitlines():
        cells = line.split()
        if line.startswith("  ") and cells and cells[0] != "stage":
            rows[cells[0]] = cells[1:]
    return rows


def test_compare_prints_both_reports_and_the_ratios(tmp_path, capsys):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(json.dumps(_report({"saliency": (8.0, 12.0), "crop": (2.0, 4.0), "render": (0.0, 1.0)}, 40.0)))
    b.write_text(json.dumps(_report({"saliency": (6.0, 15.0), "crop": (3.0, 3.0), "render": (1.5, 2.0),
                                     "warp": (5.0, 7.0)}, 50.0)))
    assert main(["bench", "--compare", str(a), str(b)]) == 0
    out = capsys.readouterr().out
    assert f"A: {a}" in out and f"B: {b}" in out
    rows = _rows(out)
    # stage: A p50, B p50, B/A, A p95, B p95, B/A
    assert [float(v) for v in rows["saliency"]] == pytest.approx([8, 6, 0.75, 12, 15, 1.25])
    assert [float(v) for v in rows["crop"]] == pytest.approx([2, 3, 1.5, 4, 3, 0.75])
    assert rows["render"][2] == "-" and float(rows["render"][5]) == pytest.approx(2.0)  # A's p50 is 0
    assert rows["warp"][0] == "-" and rows["warp"][2] == "-" and rows["warp"][5] == "-"  # only in B
    assert list(rows)[:4] == ["saliency", "crop", "render", "warp"]
    assert [float(v) for v in rows["fps"]] == pytest.approx([40, 50, 1.25])


def test_compare_of_a_real_report_with_itself_is_all_ones(tmp_path, capsys):
    r = tmp_path / "r.json"
    assert main(["bench", "--frames", "6", "--saliency", "spectral", "--json", str(r)]) == 0
    capsys.readouterr()
    assert main(["bench", "--compare", str(r), str(r)]) == 0
    for stage, cells in _rows(capsys.readouterr().out).items():
        for ratio in (cells[2:3] + cells[5:6]):
            assert ratio == "-" or float(ratio) == 1.0, stage


def _bad_files(tmp: Path) -> dict[str, Path]:
    good = tmp / "good.json"
    good.write_text(json.dumps(_report({"crop": (1.0, 2.0)}, 10.0)))
    cases = {"missing": tmp / "nope.json", "folder": tmp}
    for name, text in {"not json": "{oops", "a list": "[1, 2]", "no stages": '{"schema": 1}',
                       "stage without p95": '{"stages_ms": {"crop": {"p50": 1}}}',
                       "p50 a string": '{"stages_ms": {"crop": {"p50": "1", "p95": 2}}}',
                       "empty": ""}.items():
        p = tmp / f"{name.replace(' ', '_')}.json"
        p.write_text(text)
        cases[name] = p
    png = tmp / "pic.png"
    png.write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff\xfe")
    cases["binary"] = png
    return {"good": good, **cases}


@pytest.mark.parametrize("case", ["missing", "folder", "not json", "a list", "no stages", "stage without p95",
                                  "p50 a string", "empty", "binary"])
def test_compare_refuses_a_bad_file_with_one_line(tmp_path, case):
    files = _bad_files(tmp_path)
    for argv in ([files["good"], files[case]], [files[case], files["good"]]):
        r = subprocess.run([sys.executable, "-m", "adapters.cli", "bench", "--compare", *map(str, argv)],
                           capture_output=True, text=True, cwd=ROOT, timeout=60)
        assert r.returncode == 2, r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("recompose: --compare "), r.stderr
        assert str(files[case]) in lines[0] and "Traceback" not in r.stderr
        assert r.stdout == ""


@pytest.mark.parametrize("argv, words", [
    (["--plot", "lat.jpg"], "--plot lat.jpg: a picture must end in .png"),
    (["--compare", "a.json"], "expected 2 arguments"),
    (["--compare", "a.json", "b.json", "--plot", "p.png"], "drop --source, --json and --plot"),
])
def test_bad_bench_command_lines_get_one_line(tmp_path, argv, words):
    r = subprocess.run([sys.executable, "-m", "adapters.cli", "bench", *argv], capture_output=True, text=True,
                       cwd=tmp_path, timeout=60, env=None)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], r.stderr
