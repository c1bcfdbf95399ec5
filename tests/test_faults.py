"""The fault suite of issue 8 for pictures and elements files, run as real processes.

Every case is a reproduction from the issue: a user's input must never be written
over, a bomb must be refused at its documented limit before any work, a FIFO must not
hang, and every bad input ends in exit code 2 with one line that names it, while the
rest of the batch goes on. (Interrupting ``video`` and ``live`` is in
``test_faults_stream.py``.)
"""

from __future__ import annotations

import hashlib
import json
import os
import resource
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from conftest import REPO
from engine.elements import MAX_LINES, MAX_MASK_PIXELS, MAX_OBJECTS
from engine.synthetic import broken_saliency_model, png_declaring

pytestmark = pytest.mark.slow  # the whole module (pytest -m "not slow" leaves it out)

GOOD = {"width": 640, "height": 480,
        "objects": [{"bbox": [300, 200, 360, 260], "saliency": 0.9}],
        "lines": [{"p0": [0, 300], "p1": [640, 310], "saliency": 0.7}]}
#: A bomb that got past the checks would need far more than this.
MEMORY_LIMIT = 3 * 2**30


def _limits():
    os.umask(0o022)
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


def run(*argv, cwd, timeout=120):
    """``recompose ARGV`` in a fresh process: (exit code, stdout, stderr lines)."""
    env = {k: v for k, v in os.environ.items() if k != "RECOMPOSE_DEBUG"}
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    p = subprocess.run([sys.executable, "-m", "adapters.cli", *map(str, argv)], cwd=cwd, env=env,
                       capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL,
                       preexec_fn=_limits)
    return p.returncode, p.stdout, [ln for ln in p.stderr.splitlines() if ln.strip()]


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _one_clear_line(err: list[str], *names: str) -> None:
    assert len(err) == 1, err
    assert "Traceback" not in err[0] and "internal error" not in err[0], err
    for name in names:
        assert name in err[0], (name, err)


@pytest.fixture
def work(tmp_path):
    """A folder with two small pictures and an elements file, as a user would have."""
    rng = np.random.RandomState(2376609660)
    img = np.full((96, 128, 3), 40, np.uint8)
    cv2.circle(img, (80, 40), 18, (40, 200, 240), -1)
    img = np.clip(img + rng.randint(0, 12, img.shape), 0, 255).astype(np.uint8)
    cv2.imwrite(str(tmp_path / "a.png"), img)
    cv2.imwrite(str(tmp_path / "c.png"), img[:, ::-1])
    el = {"width": 128, "height": 96, "objects": [{"bbox": [60, 20, 100, 60], "saliency": 0.9}]}
    (tmp_path / "e.json").write_text(json.dumps(el))
    return tmp_path


# --------------------------------------------------------------------------------------
# 4. the user's input is never written over
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("argv, victim", [
    (["image", "a.png", "-o", "a.png"], "a.png"),
    (["image", "c.png", "--json", "c.png"], "c.png"),
    (["image", "a.png", "--mesh-out", "a.png"], "a.png"),
    (["image", "a.png", "-o", "./sub/../a.png"], "a.png"),
    (["image", "a.png", "-o", "link.png"], "a.png"),  # a hard link to the input
    (["image", "a.png", "--elements", "e.json", "--json", "e.json"], "e.json"),
    (["elements", "a.png", "--save-saliency", "."], "a.png"),
])
def test_an_input_is_never_written_over(work, argv, victim):
    (work / "sub").mkdir()
    os.link(work / "a.png", work / "link.png")
    before = {p.name: _digest(p) for p in work.iterdir() if p.is_file()}
    code, out, err = run(*argv, "--saliency", "spectral", cwd=work)
    assert code == 2
    _one_clear_line(err, "would write over the input")
    after = {p.name: _digest(p) for p in work.iterdir() if p.is_file()}
    assert after == before  # byte for byte, and nothing new
    assert out == ""


def test_two_outputs_never_share_a_path(work):
    for d in ("d1", "d2"):
        (work / d).mkdir()
    (work / "d1" / "x.png").write_bytes((work / "a.png").read_bytes())
    (work / "d2" / "x.png").write_bytes((work / "c.png").read_bytes())
    code, out, err = run("image", "d1/x.png", "d2/x.png", "--out-dir", "o", "--saliency", "spectral", cwd=work)
    assert code == 2 and out == ""
    _one_clear_line(err, "two outputs cannot share a path", "x_recomposed.png")
    assert not (work / "o").exists()  # refused before any work


# --------------------------------------------------------------------------------------
# 5. bombs are refused at their limits, before any work; no hang on a FIFO
# --------------------------------------------------------------------------------------
def _boxes(n, rng):
    out = []
    for _ in range(n):
        x, y = rng.uniform(200, 300), rng.uniform(150, 250)
        out.append({"bbox": [x, y, x + rng.uniform(20, 100), y + rng.uniform(20, 70)], "saliency": 0.5})
    return out


def test_overlapping_boxes_over_the_limit_are_refused_and_at_the_limit_solved(work):
    rng = np.random.RandomState(5)
    (work / "many.json").write_text(json.dumps({**GOOD, "objects": _boxes(400, rng)}))
    (work / "limit.json").write_text(json.dumps({**GOOD, "objects": _boxes(MAX_OBJECTS, rng)}))
    code, out, err = run("crop", "--elements", "many.json", "limit.json", cwd=work)
    assert code == 2
    _one_clear_line(err, "many.json", f"over the limit of {MAX_OBJECTS}")
    (rec,) = [json.loads(line) for line in out.splitlines()]
    assert rec["source"] == "limit.json" and rec["ok"]  # the rest of the batch went on, within memory


def test_lines_over_the_limit_are_refused(work):
    lines = [{"p0": [10, 10 + i], "p1": [600, 12 + i]} for i in range(MAX_LINES + 1)]
    (work / "lines.json").write_text(json.dumps({**GOOD, "lines": lines}))
    code, _, err = run("crop", "--elements", "lines.json", cwd=work)
    assert code == 2
    _one_clear_line(err, "lines.json", f"over the limit of {MAX_LINES}")


@pytest.mark.parametrize("mask, says", [
    ({"origin": [0, 0], "size": [30000, 30000], "rle": [0, 900_000_000]}, "reach outside the 640x480 frame"),
    ({"origin": [1e20, 0], "size": [2, 2], "rle": [0, 4]}, "reach outside"),
])
def test_a_mask_bomb_is_refused_before_decoding(work, mask, says):
    text = json.dumps({"width": 640, "height": 480, "objects": [{"mask": mask}]})
    (work / "bomb.json").write_text(text)
    code, _, err = run("crop", "--elements", "bomb.json", cwd=work)  # under a 3 GiB memory limit
    assert code == 2
    _one_clear_line(err, "bomb.json", "objects[0].mask", says)


def test_a_mask_over_the_pixel_limit_is_refused(work):
    side = int(MAX_MASK_PIXELS ** 0.5) + 1
    text = json.dumps({"width": 20000, "height": 20000,
                       "objects": [{"mask": {"origin": [0, 0], "size": [side, side], "rle": [0, side * side]}}]})
    (work / "bomb.json").write_text(text)
    code, _, err = run("crop", "--elements", "bomb.json", cwd=work)
    assert code == 2
    _one_clear_line(err, "bomb.json", f"over the limit of {MAX_MASK_PIXELS}")


@pytest.mark.parametrize("argv", [["crop", "--elements"], ["elements"], ["image"], ["crop", "--image"]])
def test_a_fifo_or_a_device_is_refused_without_a_hang(work, argv):
    os.mkfifo(work / "pipe.png")
    code, _, err = run(*argv, "pipe.png", "/dev/zero", "e.json" if argv[-1] == "--elements" else "a.png",
                       cwd=work, timeout=60)
    assert code == 2
    assert len(err) == 2 and "FIFO" in err[0] and "/dev/zero" in err[1], err


def test_a_picture_bomb_is_refused_from_its_header(work):
    (work / "bomb.png").write_bytes(png_declaring(60000, 60000))  # 74 bytes for 3.6 billion pixels
    code, out, err = run("elements", "bomb.png", "a.png", "--saliency", "spectral", cwd=work)  # 3 GiB limit
    assert code == 2
    _one_clear_line(err, "bomb.png", "million pixels, over the limit")
    assert [json.loads(line)["source"] for line in out.splitlines()] == ["a.png"]


def test_files_over_the_size_limits_are_refused_unread(work):
    with open(work / "huge.png", "wb") as f:  # sparse: no disk is used
        f.truncate(600 * 2**20)
    with open(work / "huge.json", "wb") as f:
        f.truncate(80 * 2**20)
    code, _, err = run("elements", "huge.png", cwd=work)
    assert code == 2
    _one_clear_line(err, "huge.png", "over the limit")
    code, _, err = run("crop", "--elements", "huge.json", cwd=work)
    assert code == 2
    _one_clear_line(err, "huge.json", "over the limit")


# --------------------------------------------------------------------------------------
# 6. what used to be internal errors: exit 2, one line, the batch goes on
# --------------------------------------------------------------------------------------
def _tiffs(work):
    base = cv2.imread(str(work / "a.png")).astype(np.float32)
    cases = {"f32.tif": base, "i16.tif": base.astype(np.int16) - 100, "i32.tif": base.astype(np.int32) * 1000,
             "f1.tif": base[..., 0] / 255.0}
    nan = base.copy()
    nan[3, 3, 1] = np.nan
    cases["nan.tif"] = nan
    for name, a in cases.items():
        assert cv2.imwrite(str(work / name), a)


def test_pictures_of_any_depth_are_read_and_nan_is_refused(work):
    _tiffs(work)
    code, out, err = run("elements", "f32.tif", "nan.tif", "i16.tif", "i32.tif", "f1.tif", "--saliency",
                         "spectral", cwd=work)
    assert code == 2
    _one_clear_line(err, "nan.tif", "NaN")
    assert [json.loads(line)["source"] for line in out.splitlines()] == ["f32.tif", "i16.tif", "i32.tif", "f1.tif"]


@pytest.mark.parametrize("text, says", [
    ('{"width": 640, "height": 480, "objects": [{"bbox": [1, 2, 3, %s]}]}' % ("9" * 400), "too large a number"),
    ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
    ('{"width": 640, "height": 480, "objects": [{"bbox": [1, 2, 3, 1e200]}]}', "outside the 640x480 frame"),
    ('{"width": 1e308, "height": 480}', "over the limit"),
    ('{"width": 640, "height": 480, "objects": [{"polygon": [[10, 10], [300, 300], [300, 10], [10, 320]]}]}',
     "crosses or touches itself"),
    ('{"width": 640, "height": 480, "objects": [{"bbox": [1, 2, 3, 4]}], "lines": [{"p0": [0, 0], "p1": [5e-324, 0]}]}',
     "lines[0]"),
], ids=["400-digit integer", "100000 nested", "coordinate 1e200", "width 1e308", "self-intersecting polygon",
        "line of 5e-324 px"])
def test_bad_elements_get_one_line_and_the_batch_goes_on(work, text, says):
    (work / "bad.json").write_text(text)
    (work / "good.json").write_text(json.dumps(GOOD))
    code, out, err = run("crop", "--elements", "bad.json", "good.json", cwd=work)
    assert code == 2
    _one_clear_line(err, "bad.json", says)
    assert [json.loads(line)["source"] for line in out.splitlines()] == ["good.json"]


@pytest.mark.parametrize("argv, says", [
    (["crop", "--elements", "e.json", "--aspect", "1:1e9"], "--aspect"),
    (["crop", "--elements", "e.json", "--aspect", "1e-300:1"], "--aspect"),
    (["crop", "--elements", "e.json", "--min-scale", "x"], "--min-scale"),
    (["crop", "--elements", "e.json", "--top-k", "1e9"], "--top-k"),
    (["image", "a.png", "-o", "out.txt"], "-o out.txt"),
    (["image", "a.png", "-o", "x.exr"], "-o x.exr"),
    (["image", "a.png", "--out-dir", "a.png"], "--out-dir a.png"),
    (["image", "a.png", "--json", "nodir/sub"], None),  # a folder that can be made: fine
    (["image", "a.png", "--json", "a.png/x.json"], "--json"),
    (["image", "a.png", "--no-warp", "--mesh-out", "m.json"], "--mesh-out"),
    (["demo", "--out", "a.png"], "--out a.png"),
    (["elements", "a.png", "--save-saliency", "a.png"], "--save-saliency"),
])
def test_bad_options_are_refused_before_any_work(work, argv, says):
    before = sorted(p.name for p in work.iterdir())
    code, out, err = run(*argv, cwd=work)
    if says is None:
        assert code == 0, err
        return
    assert code == 2 and out == ""
    _one_clear_line(err, says)
    assert sorted(p.name for p in work.iterdir()) == before  # nothing was made


def test_an_unwritable_out_dir_is_refused_before_any_work(work):
    if os.geteuid() == 0:
        blocker = work / "file"
        blocker.write_text("x")
        out_dir = blocker / "o"  # a folder under a file can never be made, even by root
    else:
        out_dir = work / "ro"
        out_dir.mkdir(mode=0o500)
    code, out, err = run("image", "a.png", "c.png", "--out-dir", out_dir, "--saliency", "spectral", cwd=work)
    assert code == 2 and out == ""
    _one_clear_line(err, "--out-dir")


def test_a_full_disk_is_one_line(work):
    code, _, err = run("image", "a.png", "--json", "/dev/full", "--saliency", "spectral", cwd=work)
    assert code == 2
    _one_clear_line(err, "--json /dev/full", "No space left")
    code, out, err = run("crop", "--elements", "e.json", cwd=work)  # stdout to a file works
    assert code == 0 and json.loads(out)["ok"]


@pytest.mark.parametrize("kind, says", [("fails", "inference failed"), ("nan", "NaN or infinite")])
def test_an_onnx_model_that_fails_or_gives_nan_is_one_line_per_picture(work, kind, says):
    pytest.importorskip("onnx")
    model = work / f"{kind}.onnx"
    model.write_bytes(broken_saliency_model(kind))
    code, out, err = run("elements", "a.png", "c.png", "--saliency", f"onnx:{model}", cwd=work)
    assert code == 2 and out == ""
    assert len(err) == 2 and all(says in line and "internal" not in line for line in err), err
    assert err[0].startswith("recompose: a.png: ") and err[1].startswith("recompose: c.png: ")


# --------------------------------------------------------------------------------------
# 9. smaller points
# --------------------------------------------------------------------------------------
def test_picture_outputs_follow_the_umask(work):
    code, _, err = run("image", "a.png", "--out-dir", "o", "--saliency", "spectral", cwd=work)  # umask 022
    assert code == 0, err
    assert (work / "o" / "a_recomposed.png").stat().st_mode & 0o777 == 0o644


def test_an_elongated_picture_says_so(work):
    cv2.imwrite(str(work / "wide.png"), np.zeros((20, 20000, 3), np.uint8) + 90)
    code, out, _ = run("elements", "wide.png", cwd=work)
    assert code == 0
    assert "too elongated" in json.loads(out)["reason"] and "1000:1" in json.loads(out)["reason"]


def test_only_the_first_frame_of_an_animation_is_used_and_that_is_said(work):
    frames = [cv2.imread(str(work / "a.png"))] * 3
    assert cv2.imwritemulti(str(work / "pages.tif"), frames)
    code, out, err = run("elements", "pages.tif", "--saliency", "spectral", cwd=work)
    assert code == 0 and json.loads(out)["source"] == "pages.tif"
    assert err == ["recompose: note: pages.tif: has 3 pages; only the first is used"]
