"""``recompose batch`` before any Ray: what the inputs name, the outputs' names, the
manifest's reading and skipping, the command line's refusals and docs/schema.md's table
of the manifest record. Nothing here starts Ray (it is checked)."""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from adapters.batch import MANIFEST, Item, Job, Manifest, collect, manifest_record, outputs_of
from adapters.cli import main

DOC = Path(__file__).resolve().parents[1] / "docs" / "schema.md"


def _run(*argv) -> tuple[int, str]:
    errs = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(errs):
        try:
            code = main([str(a) for a in argv])
        except SystemExit as e:  # argparse's usage errors
            code = e.code
    return code, errs.getvalue()


def _touch(path: Path, data: bytes = b"x") -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return path


def test_folders_globs_and_files_each_once_in_order(tmp_path):
    a = _touch(tmp_path / "shots" / "a.jpg")
    b = _touch(tmp_path / "shots" / "deep" / "b.png")
    c = _touch(tmp_path / "clips" / "c.mp4")
    _touch(tmp_path / "shots" / "notes.txt")  # not a picture: a folder walk passes it over
    _touch(tmp_path / "shots" / "out" / "a_crop.png")  # the batch's own output folder
    items, problems = collect([tmp_path / "shots", str(tmp_path / "clips" / "*.mp4"), a], tmp_path / "shots" / "out")
    assert problems == []
    assert [(i.input, i.kind, i.base) for i in items] == [
        (str(a), "photo", "shots/a"), (str(b), "photo", "shots/deep/b"), (str(c), "video", "c")]


def test_what_names_nothing_is_a_problem_with_a_reason(tmp_path):
    _touch(tmp_path / "empty" / "readme.txt")
    _touch(tmp_path / "doc.pdf")
    items, problems = collect([tmp_path / "missing.jpg", tmp_path / "doc.pdf", str(tmp_path / "*.mov"),
                               tmp_path / "empty"], tmp_path / "out")
    assert items == []
    reasons = dict(problems)
    assert reasons[str(tmp_path / "missing.jpg")] == "no such file or folder"
    assert reasons[str(tmp_path / "doc.pdf")].startswith("is neither a picture nor a video")
    assert reasons[str(tmp_path / "*.mov")] == "matches no picture or video"
    assert reasons[str(tmp_path / "empty")] == "a folder with no pictures or videos"


def test_inputs_that_would_share_outputs_get_names_apart(tmp_path):
    files = [_touch(tmp_path / "x" / "p" / "a.jpg"), _touch(tmp_path / "x" / "p" / "a.avi"),
             _touch(tmp_path / "y" / "p" / "a.jpg"), _touch(tmp_path / "y" / "p" / "z.png")]
    items, _ = collect([tmp_path / "x" / "p", tmp_path / "y" / "p"], tmp_path / "out")
    assert [i.base for i in items] == ["p/a_avi", "p/a_jpg", "p/a_jpg_2", "p/z"]
    assert {i.input for i in items} == {str(f) for f in files}
    outs = [o for i in items for o in outputs_of(i, "crop").values()]
    assert len(outs) == len(set(outs)) == 8


def test_outputs_by_mode_and_container():
    photo, video, webm = Item("/a.jpg", "photo", "a"), Item("/v.MKV", "video", "v"), Item("/w.webm", "video", "w")
    assert outputs_of(photo, "hints") == outputs_of(photo, "crop") == {"record": "a.crop.json",
                                                                       "picture": "a_crop.png"}
    assert outputs_of(photo, "recompose") == {"record": "a.image.json", "picture": "a_recomposed.png"}
    assert outputs_of(video, "crop")["video"] == "v_hints.mkv"
    assert outputs_of(webm, "recompose")["video"] == "w_recomposed.avi"  # no .webm writer: an .avi


def _done_manifest(tmp_path: Path, job: Job, item: Item) -> Manifest:
    for rel in outputs_of(item, job.mode).values():
        _touch(tmp_path / "out" / rel)
    m = Manifest(tmp_path / "out")
    m.add(manifest_record(job, item, status="done", outputs=outputs_of(item, job.mode).values()))
    m.rewrite([item.input])
    return Manifest(tmp_path / "out")


def test_a_done_input_is_skipped_until_it_or_its_outputs_or_the_settings_change(tmp_path):
    src = _touch(tmp_path / "a.jpg")
    job, item = Job(out=str(tmp_path / "out")), Item(str(src), "photo", "a")
    assert _done_manifest(tmp_path, job, item).done(job, item) is not None
    assert _done_manifest(tmp_path, job, item).done(Job(out=job.out, top_k=3), item) is None
    m = _done_manifest(tmp_path, job, item)
    (tmp_path / "out" / "a_crop.png").unlink()
    assert m.done(job, item) is None
    m = _done_manifest(tmp_path, job, item)
    os.utime(src, ns=(1, 1))
    assert m.done(job, item) is None


def test_the_manifest_keeps_the_last_line_of_each_input_and_passes_over_a_cut_line(tmp_path):
    job = Job(out=str(tmp_path))
    a, b = Item(str(tmp_path / "a.jpg"), "photo", "a"), Item(str(tmp_path / "b.jpg"), "photo", "b")
    lines = [manifest_record(job, a, status="failed", reason="first"), manifest_record(job, b, status="done"),
             manifest_record(job, a, status="done")]
    text = "".join(json.dumps(r) + "\n" for r in lines) + '{"schema": 1, "input": "/cut'
    (tmp_path / MANIFEST).write_text(text)
    m = Manifest(tmp_path)
    assert {k: r["status"] for k, r in m.records.items()} == {a.input: "done", b.input: "done"}
    m.rewrite([b.input, a.input])
    assert [json.loads(s)["input"] for s in (tmp_path / MANIFEST).read_text().splitlines()] == [b.input, a.input]


@pytest.mark.parametrize("extra, message", [
    (["--width-scale", "0.8"], "go with --mode recompose"),
    (["--mode", "recompose", "--size", "64x48"], "--size is for photos"),
    (["--saliency", "nonesuch"], "--saliency nonesuch"),
    (["--workers", "0"], "a number of workers >= 1"),
    (["--address", "127.0.0.1:1"], "no Ray cluster answers there"),
])
def test_command_line_mistakes_are_one_line_and_exit_2_before_any_work(tmp_path, extra, message):
    ray = pytest.importorskip("ray")
    img = tmp_path / "a.png"
    cv2.imwrite(str(img), np.zeros((8, 8, 3), np.uint8))
    _touch(tmp_path / "v.avi")
    code, errs = _run("batch", img, tmp_path / "v.avi", "--out", tmp_path / "out", *extra)
    assert code == 2 and message in errs
    assert len(errs.strip().splitlines()) == 1 and "Traceback" not in errs
    assert not ray.is_initialized() and not (tmp_path / "out" / MANIFEST).exists()


def test_an_out_that_is_a_file_is_refused(tmp_path):
    _touch(tmp_path / "a.png")
    code, errs = _run("batch", tmp_path / "a.png", "--out", _touch(tmp_path / "taken"))
    assert code == 2 and "is a file, expected a folder" in errs


def test_inputs_that_name_nothing_are_manifest_lines_and_start_no_ray(tmp_path):
    ray = pytest.importorskip("ray")
    code, errs = _run("batch", tmp_path / "gone.jpg", str(tmp_path / "*.png"), "--out", tmp_path / "out")
    assert code == 2 and not ray.is_initialized()
    recs = [json.loads(s) for s in (tmp_path / "out" / MANIFEST).read_text().splitlines()]
    assert [(r["status"], r["kind"], r["input"]) for r in recs] == [
        ("failed", None, str(tmp_path / "gone.jpg")), ("failed", None, str(tmp_path / "*.png"))]
    assert "batch: 0 done, 2 failed, 0 skipped" in errs and f"{tmp_path / 'gone.jpg'}: no such file" in errs


def _doc_table(heading: str) -> dict[str, str]:
    """``{field: present}`` of the first table under ``heading`` in docs/schema.md."""
    text = DOC.read_text(encoding="utf-8")
    section = text.split(heading + "\n", 1)[1].split("\n#", 1)[0]
    rows = re.findall(r"^\|\s*`([a-z_]+)`\s*\|[^|]*\|[^|]*\|\s*([^|]+?)\s*\|", section, re.M)
    return dict(rows)


def test_the_manifest_record_is_documented_field_by_field(tmp_path):
    job = Job(out=str(tmp_path))
    rec = manifest_record(job, Item(str(tmp_path / "a.jpg"), "photo", "a"), status="done")
    fields = _doc_table("## `manifest.jsonl`")
    assert set(rec) == set(fields) and all(p == "always" for p in fields.values())
    assert set(rec["settings"]) == set(_doc_table("### `manifest.jsonl` settings"))
    assert set(rec["worker"]) == set(_doc_table("### `manifest.jsonl` worker"))
