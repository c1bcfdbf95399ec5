"""sample_frames/labels.json: the hand-marked main subjects of every picture.

A key is <folder>/<file>: "sample_frames/..." is relative to the repo root, "shared/..." to the
repo root's parent (../shared/photos), a folder that may be absent: its pictures are then
skipped, not failed.
"""

import json
from pathlib import Path

import cv2
import pytest

from adapters.files import IMAGE_SUFFIXES
from conftest import REPO, SAMPLES

LABELS = SAMPLES / "labels.json"
BASES = {"sample_frames": REPO, "shared": REPO.parent}
FOLDERS = ("sample_frames", "shared/photos")

DOC = json.loads(LABELS.read_text())
PICTURES = DOC["pictures"]


def _path(key: str) -> Path:
    return BASES[key.split("/", 1)[0]] / key


def _folder(key: str) -> str:
    return key.rsplit("/", 1)[0]


def test_header():
    assert DOC["schema"] == 1
    assert "x0 y0 x1 y1" in DOC["coordinates"]
    assert "shared" in DOC["paths"] and "parent" in DOC["paths"]
    assert PICTURES


@pytest.mark.parametrize("key", sorted(PICTURES))
def test_entry_is_well_formed(key):
    e = PICTURES[key]
    assert _folder(key) in FOLDERS, key
    assert Path(key).suffix.lower() in IMAGE_SUFFIXES
    assert isinstance(e["width"], int) and isinstance(e["height"], int)
    assert e["width"] > 0 and e["height"] > 0
    if e["subjects"] is None:
        assert isinstance(e.get("note"), str) and e["note"], "a null subject says why"
        return
    assert isinstance(e["subjects"], list) and e["subjects"]
    for s in e["subjects"]:
        assert isinstance(s["what"], str) and s["what"]
        box = s["box"]
        assert len(box) == 4 and all(isinstance(v, int) for v in box), box
        x0, y0, x1, y1 = box
        assert 0 <= x0 < x1 <= e["width"], box
        assert 0 <= y0 < y1 <= e["height"], box


@pytest.mark.parametrize("key", sorted(PICTURES))
def test_picture_exists_with_its_size(key):
    folder = _path(_folder(key))
    if not folder.is_dir():
        pytest.skip(f"{folder} is absent")
    p = _path(key)
    assert p.is_file(), f"{key}: no {p}"
    img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    assert img is not None, p
    assert (PICTURES[key]["width"], PICTURES[key]["height"]) == (img.shape[1], img.shape[0])


@pytest.mark.parametrize("folder", FOLDERS)
def test_no_picture_forgotten(folder):
    d = _path(folder)
    if not d.is_dir():
        pytest.skip(f"{d} is absent")
    on_disk = {f"{folder}/{p.name}" for p in d.iterdir()
               if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES}
    labelled = {k for k in PICTURES if _folder(k) == folder}
    assert on_disk - labelled == set(), "pictures with no labels"
    assert labelled - on_disk == set(), "labels of no picture"
