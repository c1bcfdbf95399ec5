"""The command line as a contract: names, JSON fields, exit codes and error lines."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from reference_energy import reference_energy

from conftest import REPO, SAMPLES
from adapters.cli import main
from engine import Elements

pytestmark = pytest.mark.slow  # the whole module (pytest -m "not slow" leaves it out): it runs the command line


GOOD = {"width": 640, "height": 480, "min_scale": 0.5,
        "objects": [{"bbox": [300, 200, 360, 260], "saliency": 0.9},
                    {"polygon": [[100, 100], [160, 110], [130, 170]]}],
        "lines": [{"p0": [0, 300], "p1": [640, 310], "saliency": 0.7}]}


def _write(tmp_path: Path, name: str, content) -> Path:
    p = tmp_path / name
    p.write_text(content if isinstance(content, str) else json.dumps(content))
    return p


def _run(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, [json.loads(line) for line in out.splitlines() if line.strip()], err


def test_crop_prints_the_contract(tmp_path, capsys):
    f = _write(tmp_path, "good.json", GOOD)
    code, recs, err = _run(["crop", "--elements", f], capsys)
    assert code == 0 and err == ""
    (rec,) = recs
    assert rec["schema"] == 1 and rec["source"] == str(f)
    assert rec["input"] == {"width": 640, "height": 480}
    crop = rec["crop"]
    assert set(crop) >= {"x", "y", "w", "h", "energy"}
    assert crop["h"] == pytest.approx(crop["w"] * 0.75)
    el = Elements.from_dict(GOOD)
    assert crop["energy"] == pytest.approx(float(reference_energy(el, crop["x"], crop["y"], crop["w"], 0.75)), rel=1e-7)
    assert len(rec["alternatives"]) <= 2
    for alt in rec["alternatives"]:
        assert set(alt) >= {"x", "y", "w", "h", "energy"} and alt["energy"] >= crop["energy"]
    stages = rec["timings_ms"]
    assert stages["crop"] > 0


def test_crop_options(tmp_path, capsys):
    f = _write(tmp_path, "good.json", GOOD)
    _, (sq,), _ = _run(["crop", "--elements", f, "--aspect", "1:1", "--top-k", "0"], capsys)
    assert sq["crop"]["h"] == pytest.approx(sq["crop"]["w"]) and sq["alternatives"] == []
    _, (wide,), _ = _run(["crop", "--elements", f, "--aspect", "16:9"], capsys)
    assert wide["crop"]["h"] == pytest.approx(wide["crop"]["w"] * 9 / 16)
    _, (big,), _ = _run(["crop", "--elements", f, "--min-scale", "0.95"], capsys)
    assert big["crop"]["w"] >= 0.95 * 640 - 1e-6
    _, (small,), _ = _run(["crop", "--elements", f, "--min-scale", "0.3"], capsys)
    assert small["crop"]["energy"] <= big["crop"]["energy"] + 1e-9  # a larger feasible set


BAD_FILES = [
    ("missing_width.json", {k: v for k, v in GOOD.items() if k != "width"}, "width"),
    ("wrong_type.json", {**GOOD, "height": "480"}, "height"),
    ("degenerate_polygon.json", {**GOOD, "objects": [{"polygon": [[0, 0], [10, 10], [20, 20]]}]}, "objects[0].polygon"),
    ("outside.json", {**GOOD, "objects": [{"bbox": [600, 400, 700, 470]}]}, "objects[0]"),
    ("line_outside.json", {**GOOD, "lines": [{"p0": [0, 10], "p1": [900, 10]}]}, "lines[0].p1"),
    ("nan.json", json.dumps(GOOD).replace("0.9", "NaN"), "saliency"),
    ("infinite.json", json.dumps(GOOD).replace("300, 200", "Infinity, 200"), "bbox"),
    ("bad_saliency.json", {**GOOD, "objects": [{"bbox": [1, 1, 5, 5], "saliency": 3}]}, "saliency"),
    ("not_json.json", "{width: 640", "not valid JSON"),
    ("empty.json", "", "empty"),
    ("list.json", [1, 2], "top level"),
]


@pytest.mark.parametrize("name, content, field", BAD_FILES)
def test_bad_file_one_line_exit_2_and_the_good_still_print(tmp_path, capsys, name, content, field):
    good1 = _write(tmp_path, "a_good.json", GOOD)
    bad = _write(tmp_path, name, content)
    good2 = _write(tmp_path, "z_good.json", GOOD)
    code, recs, err = _run(["crop", "--elements", good1, bad, good2], capsys)
    assert code == 2
    assert [r["source"] for r in recs] == [str(good1), str(good2)]
    lines = err.strip().splitlines()
    assert len(lines) == 1 and str(bad) in lines[0] and field in lines[0], err
    assert "Traceback" not in err


def test_missing_file_and_directory(tmp_path, capsys):
    code, recs, err = _run(["crop", "--elements", tmp_path / "nope.json", tmp_path], capsys)
    assert code == 2 and recs == []
    assert "no such file" in err and "is a directory" in err and "Traceback" not in err


@pytest.mark.parametrize("argv", [
    ["crop", "--elements", "x.json", "--min-scale", "0"],
    ["crop", "--elements", "x.json", "--min-scale", "abc"],
    ["crop", "--elements", "x.json", "--aspect", "16x9"],
    ["crop", "--elements", "x.json", "--aspect", "0:1"],
    ["crop", "--elements", "x.json", "--top-k", "-1"],
    ["crop"],
    [],
])
def test_bad_arguments_exit_2_without_traceback(argv):
    proc = subprocess.run([sys.executable, "-m", "adapters.cli", *argv], capture_output=True, text=True,
                          cwd=REPO, timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and proc.stderr.strip()


def _demo_frames(tmp_path, stems) -> Path:
    """A frames folder with these samples (elements file and picture) and a broken elements file."""
    frames = tmp_path / "frames"
    frames.mkdir()
    for stem in stems:
        shutil.copy(SAMPLES / f"{stem}.json", frames)
        shutil.copy(SAMPLES / f"{stem}.png", frames)
    _write(frames, "broken.json", "{")
    return frames


def test_demo_writes_pictures_and_keeps_going_past_a_bad_file(tmp_path, capsys):
    frames = _demo_frames(tmp_path, ("synthetic_seascape", "astronaut"))
    _write(frames, "no_picture.json", GOOD)  # drawn on a blank canvas
    out = tmp_path / "out"
    code = main(["demo", "--frames", str(frames), "--out", str(out)])
    _, err = capsys.readouterr()
    assert code == 2 and "broken.json" in err and "Traceback" not in err
    for stem, size in (("synthetic_seascape", (800, 450)), ("astronaut", (512, 512)), ("no_picture", (640, 480))):
        img = cv2.imread(str(out / f"{stem}_crop.png"))
        assert img is not None
        # overlay and the cropped frame side by side, 8 px apart
        assert img.shape[0] == size[1] and img.shape[1] == 2 * size[0] + 8
    recs = [json.loads(s) for s in (out / "crop.jsonl").read_text().splitlines()]
    assert len(recs) == 3


def test_demo_index_page_shows_every_picture_it_wrote(tmp_path, capsys):
    import html.parser

    frames = _demo_frames(tmp_path, ("synthetic_seascape", "rocket"))
    out = tmp_path / "out"
    assert main(["demo", "--frames", str(frames), "--out", str(out)]) == 2
    log, _ = capsys.readouterr()
    assert f"every picture on one page -> {out / 'index.html'}" in log

    class Page(html.parser.HTMLParser):
        def __init__(self):
            super().__init__()
            self.images, self.headings, self._in_h2 = [], [], False

        def handle_starttag(self, tag, attrs):
            self._in_h2 = tag == "h2"
            if tag == "img":
                self.images.append(dict(attrs)["src"])

        def handle_data(self, data):
            if self._in_h2:
                self.headings.append(data)

    page = Page()
    page.feed((out / "index.html").read_text(encoding="utf-8"))
    written = sorted(p.name for p in out.glob("*.png"))
    assert sorted(page.images) == written and len(written) == 2 * 3 + 2  # crop, warp, retarget; detected
    assert all((out / src).is_file() for src in page.images)
    assert not any("broken" in h for h in page.headings)
    assert {h.split(" ")[0] for h in page.headings} == {"synthetic_seascape.json", "rocket.json",
                                                        "synthetic_seascape.png", "rocket.png"}


def test_demo_index_page_links_names_a_browser_would_misread(tmp_path):
    from urllib.parse import unquote

    from adapters.demo import _index_page

    page = _index_page(tmp_path, [("a#1 & <b>", "50% crop", ["a#1_crop.png", "b%20c.png"])], ["c?d_hints.avi"])
    text = page.read_text(encoding="utf-8")
    assert 'src="a%231_crop.png"' in text and 'src="b%2520c.png"' in text and 'href="c%3Fd_hints.avi"' in text
    assert unquote("a%231_crop.png") == "a#1_crop.png" and "a#1 &amp; &lt;b&gt;" in text


def test_demo_overlay_marks_the_chosen_crop(tmp_path, capsys):
    """The green crop rectangle is drawn where the JSON says the window is."""
    frames = tmp_path / "frames"
    frames.mkdir()
    _write(frames, "f.json", GOOD)
    out = tmp_path / "out"
    assert main(["demo", "--frames", str(frames), "--out", str(out)]) == 0
    rec = json.loads((out / "crop.jsonl").read_text())
    img = cv2.imread(str(out / "f_crop.png"))[:, :640]
    green = (img[..., 1] > 180) & (img[..., 0] < 120) & (img[..., 2] < 120)
    ys, xs = np.nonzero(green)
    c = rec["crop"]
    assert abs(xs.min() - c["x"]) <= 3 and abs(xs.max() - (c["x"] + c["w"])) <= 3
    assert abs(ys.min() - c["y"]) <= 3 and abs(ys.max() - (c["y"] + c["h"])) <= 3


def test_sample_frames_elements_are_valid():
    from adapters.files import elements_files, read_elements

    files = elements_files(SAMPLES)
    assert len(files) >= 5
    for f in files:
        el = read_elements(f)
        img = cv2.imread(str(f.with_suffix(".png")))
        assert img is not None and img.shape[:2] == (el.height, el.width), f


# ----------------------------------------------------------------------------------
# pictures: recompose elements, recompose crop --image
# ----------------------------------------------------------------------------------
def _exif_rotated_jpeg(img: np.ndarray, orientation: int) -> bytes:
    """A JPEG whose EXIF says to rotate it (orientation 6: 90° clockwise)."""
    import struct

    ok, buf = cv2.imencode(".jpg", img)
    jpg = buf.tobytes()
    tiff = b"II*\x00" + struct.pack("<I", 8) + struct.pack("<H", 1) + \
        struct.pack("<HHII", 0x0112, 3, 1, orientation) + struct.pack("<I", 0)
    app1 = b"Exif\x00\x00" + tiff
    return jpg[:2] + b"\xff\xe1" + struct.pack(">H", len(app1) + 2) + app1 + jpg[2:]


def test_elements_output_feeds_back_into_crop(tmp_path, capsys):
    img = SAMPLES / "synthetic_seascape.png"
    code, (rec,), err = _run(["elements", img, "--saliency", "gbvs", "--save-saliency", tmp_path / "sal"], capsys)
    assert code == 0, err
    assert rec["schema"] == 1 and rec["source"] == str(img)
    assert (rec["width"], rec["height"]) == (800, 450)
    assert rec["objects"] and all({"polygon", "bbox", "centroid", "area", "saliency"} <= o.keys() for o in rec["objects"])
    assert all({"p0", "p1", "saliency", "kind"} <= ln.keys() for ln in rec["lines"])
    # the horizon of the generated seascape lies at y = 262
    horiz = [ln for ln in rec["lines"] if ln["kind"] == "horizontal"]
    assert horiz and any(abs((ln["p0"][1] + ln["p1"][1]) / 2 - 262) < 6 for ln in horiz)
    sal = cv2.imread(str(tmp_path / "sal" / "synthetic_seascape.png"), cv2.IMREAD_UNCHANGED)
    assert sal.shape == (450, 800) and sal.dtype == np.uint8 and sal.max() == 255
    saved = _write(tmp_path, "el.json", rec)
    code, (crop,), _ = _run(["crop", "--elements", saved], capsys)
    assert code == 0
    code, (direct,), _ = _run(["crop", "--image", img], capsys)
    assert code == 0
    assert direct["crop"] == pytest.approx(crop["crop"], rel=1e-6)
    assert direct["elements"]["objects"] == rec["objects"]
    stages = direct["timings_ms"].keys()
    assert {"saliency", "objects", "lines", "crop"} <= stages


def test_elements_backends_and_faces_flag(capsys):
    img = SAMPLES / "astronaut.png"
    for backend in ("spectral", "finegrained"):
        code, (rec,), _ = _run(["elements", img, "--saliency", backend, "--no-faces"], capsys)
        assert code == 0 and rec["faces"] == 0
    code, (rec,), _ = _run(["elements", img], capsys)
    assert code == 0 and rec["faces"] >= 1
    code, recs, err = _run(["elements", img, "--saliency", "nope"], capsys)
    assert code == 2 and recs == [] and "saliency" in err and "Traceback" not in err


def test_bad_pictures_one_line_each_and_the_good_still_print(tmp_path, capsys):
    good = SAMPLES / "synthetic_road.png"
    data = (SAMPLES / "astronaut.png").read_bytes()
    bad = {
        "empty.png": b"",
        "text.jpg": b"this is not a picture",
        "truncated.png": data[: len(data) // 3],
    }
    paths = []
    for name, content in bad.items():
        p = tmp_path / name
        p.write_bytes(content)
        paths.append(p)
    code, recs, err = _run(["elements", good, *paths, tmp_path / "missing.png", good], capsys)
    assert code == 2 and len(recs) == 2
    lines = err.strip().splitlines()
    assert len(lines) == 4 and "Traceback" not in err and "libpng" not in err.split(":", 1)[0]
    for name in [*bad, "missing.png"]:
        assert sum(name in line for line in lines) == 1


def test_odd_pictures_give_sensible_results(tmp_path, capsys):
    frame = cv2.imread(str(SAMPLES / "synthetic_road.png"))
    grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
    cases = {
        "one.png": np.zeros((1, 1, 3), np.uint8),
        "two.png": np.full((2, 2), 200, np.uint8),
        "black.png": np.zeros((120, 160, 3), np.uint8),
        "white.png": np.full((120, 160, 3), 255, np.uint8),
        "grey16.png": grey.astype(np.uint16) * 257,
        "rgba.png": np.dstack([frame, np.full(grey.shape, 255, np.uint8)]),
    }
    for name, img in cases.items():
        cv2.imwrite(str(tmp_path / name), img)
    pal = tmp_path / "palette.png"
    pal.write_bytes(_palette_png(grey))
    code, recs, err = _run(["crop", "--image", *sorted(tmp_path.iterdir())], capsys)
    assert code == 0, err
    by = {Path(r["source"]).name: r for r in recs}
    for name in ("one.png", "two.png", "black.png", "white.png"):
        r = by[name]
        assert r["elements"]["objects"] == [] and r["reason"]
        assert (r["crop"]["w"], r["crop"]["h"]) == (r["input"]["width"], r["input"]["height"])
    assert by["grey16.png"]["elements"]["lines"] and by["rgba.png"]["elements"]["lines"]
    assert by["palette.png"]["input"] == {"width": 640, "height": 480}


def _palette_png(grey: np.ndarray) -> bytes:
    """An 8-bit palette PNG (colour type 3), written by hand."""
    import struct
    import zlib

    h, w = grey.shape
    q = (grey // 16).astype(np.uint8)
    raw = b"".join(b"\x00" + q[r].tobytes() for r in range(h))

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    palette = b"".join(bytes([16 * i, 16 * i, 16 * i]) for i in range(16))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 3, 0, 0, 0))
            + chunk(b"PLTE", palette) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


def test_exif_orientation_is_applied(tmp_path, capsys):
    img = cv2.imread(str(SAMPLES / "synthetic_road.png"))  # 640 x 480
    p = tmp_path / "rotated.jpg"
    p.write_bytes(_exif_rotated_jpeg(img, 6))
    code, (rec,), _ = _run(["elements", p, "--no-faces"], capsys)
    assert code == 0 and (rec["width"], rec["height"]) == (480, 640)


def test_demo_leaves_the_hand_marked_labels_alone(tmp_path, capsys):
    """``sample_frames/labels.json`` (the subjects marked by hand) is not an elements file:
    the demo neither reads it as one nor calls it bad input."""
    frames = tmp_path / "frames"
    frames.mkdir()
    for name in ("synthetic_seascape.json", "synthetic_seascape.png", "labels.json"):
        shutil.copy(SAMPLES / name, frames)
    code = main(["demo", "--frames", str(frames), "--out", str(tmp_path / "out")])
    _, err = capsys.readouterr()
    assert code == 0 and "labels.json" not in err, err
    assert len((tmp_path / "out" / "crop.jsonl").read_text().splitlines()) == 1
