"""docs/schema.md and the records the command line really writes cannot drift apart.

The doc's tables are parsed; ``recompose crop/elements/image/video/live/bench`` run on
the sample frames; every record must hold the fields its table marks ``always`` and no
top-level (or documented nested) field its table does not list.
"""

from __future__ import annotations

import contextlib
import io
import json
import re
from pathlib import Path

import pytest

from adapters.cli import main
from adapters.records import SCHEMA

pytestmark = pytest.mark.slow  # runs the command line on the sample frames (pytest -m "not slow" leaves it out)

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "schema.md"
SAMPLES = ROOT / "sample_frames"
CLIP = SAMPLES / "clips" / "pan.avi"

_SECTION = re.compile(r"^## `([a-z_]+)`\s*$")
_NESTED = re.compile(r"^### `([a-z_]+(?:\.[a-z_]+(?:\[\])?|\.\*)+)`\s*$")
_ROW = re.compile(r"^\|\s*`([A-Za-z_0-9]+)`\s*\|(.*)\|\s*$")


def parse_doc(text: str) -> tuple[dict[str, dict[str, str]], dict[str, dict[str, str]]]:
    """``(records, nested)``: per record name (or nested path), ``{field: present}``
    from the first table under its heading."""
    records: dict[str, dict[str, str]] = {}
    nested: dict[str, dict[str, str]] = {}
    current = None
    for line in text.splitlines():
        if line.startswith("#"):
            current = None
            m = _SECTION.match(line)
            if m:
                current = records.setdefault(m.group(1), {})
            m = _NESTED.match(line)
            if m:
                current = nested.setdefault(m.group(1), {})
            continue
        m = _ROW.match(line)
        if current is not None and m:
            cells = [c.strip() for c in m.group(2).split("|")]
            assert len(cells) == 4, f"a row of 5 columns (Field, Type, Unit, Present, Meaning): {line}"
            current[m.group(1)] = cells[2]
    return records, nested


RECORDS, NESTED = parse_doc(DOC.read_text(encoding="utf-8"))


def always(fields: dict[str, str]) -> set[str]:
    return {f for f, present in fields.items() if present == "always"}


def _run(*argv) -> tuple[int, str]:
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        code = main([str(a) for a in argv])
    return code, out.getvalue()


def _lines(text: str) -> list[dict]:
    return [json.loads(line) for line in text.splitlines() if line.strip()]


@pytest.fixture(scope="module")
def written(tmp_path_factory) -> dict[str, list[tuple[str, dict]]]:
    """Per record name, ``(how it was made, record)`` of real runs on the samples."""
    tmp = tmp_path_factory.mktemp("records")
    got: dict[str, list[tuple[str, dict]]] = {}

    def add(kind, how, recs):
        assert recs, f"{how} wrote no record"
        got.setdefault(kind, []).extend((how, r) for r in recs)

    code, out = _run("crop", "--elements", SAMPLES / "rocket.json", SAMPLES / "coffee.json")
    assert code == 0
    add("crop", "crop --elements", _lines(out))
    code, out = _run("crop", "--image", SAMPLES / "rocket.png", "--saliency", "spectral")
    assert code == 0
    add("crop", "crop --image", _lines(out))
    code, out = _run("elements", SAMPLES / "rocket.png", SAMPLES / "chelsea.png", "--saliency", "spectral")
    assert code == 0
    add("elements", "elements", _lines(out))

    code, _ = _run("image", SAMPLES / "rocket.png", SAMPLES / "chelsea.png", "--out-dir", tmp / "img",
                   "--json", tmp / "image.jsonl", "--mesh-out", tmp / "mesh", "--saliency", "spectral")
    assert code == 0
    add("image", "image --mesh-out", _lines((tmp / "image.jsonl").read_text()))
    code, _ = _run("image", SAMPLES / "rocket.png", "-o", tmp / "nw.png", "--no-warp", "--json",
                   tmp / "image_nw.jsonl", "--saliency", "spectral")
    assert code == 0
    add("image", "image --no-warp", _lines((tmp / "image_nw.jsonl").read_text()))
    add("mesh", "image --mesh-out", [json.loads(p.read_text()) for p in sorted((tmp / "mesh").iterdir())])

    for mode in ("hints", "recompose"):
        code, _ = _run("video", CLIP, "-o", tmp / f"{mode}.avi", "--mode", mode, "--jsonl", tmp / f"{mode}.jsonl",
                       "--saliency", "spectral")
        assert code == 0
        add("frame", f"video --mode {mode}", _lines((tmp / f"{mode}.jsonl").read_text()))
    code, _ = _run("live", "--source", CLIP, "--frames", 3, "--jsonl", tmp / "live.jsonl", "--saliency", "spectral")
    assert code == 0
    add("frame", "live", _lines((tmp / "live.jsonl").read_text()))

    code, _ = _run("bench", "--frames", 8, "--saliency", "spectral", "--json", tmp / "bench.json")
    assert code == 0
    add("bench", "bench", [json.loads((tmp / "bench.json").read_text())])
    return got


def test_the_doc_lists_every_record_with_a_table():
    assert set(RECORDS) == {"crop", "elements", "image", "mesh", "frame", "bench"}
    for name, fields in RECORDS.items():
        assert fields.get("schema") == "always", name
    for path, fields in NESTED.items():
        assert path.split(".")[0] in RECORDS and fields, path


def test_the_doc_parser_reads_rows_and_conditions():
    doc = ("## `thing`\n\n| Field | Type | Unit | Present | Meaning |\n|---|---|---|---|---|\n"
           "| `a` | integer | — | always | A. |\n| `b` | string | — | with `--x` | B. |\n"
           "\n### `thing.a[]`\n\n| Field | Type | Unit | Present | Meaning |\n|---|---|---|---|---|\n"
           "| `z` | number | px | always | Z. |\n\n## Prose\n\n| `q` | ignored | — | always | not a record |\n")
    records, nested = parse_doc(doc)
    assert records == {"thing": {"a": "always", "b": "with `--x`"}}
    assert nested == {"thing.a[]": {"z": "always"}}


@pytest.mark.parametrize("kind", ["crop", "elements", "image", "mesh", "frame", "bench"])
def test_records_hold_exactly_the_documented_top_level_fields(written, kind):
    documented = RECORDS[kind]
    for how, rec in written[kind]:
        keys = set(rec)
        assert keys <= set(documented), f"{how}: undocumented fields {sorted(keys - set(documented))}"
        assert always(documented) <= keys, f"{how}: missing fields {sorted(always(documented) - keys)}"
        assert rec["schema"] == SCHEMA == 1


def test_conditional_fields_appear_when_the_doc_says(written):
    crops = written["crop"]
    assert all(("elements" in r) == (how == "crop --image") for how, r in crops)
    images = written["image"]
    for how, r in images:
        assert ("output_size" in r) == (r["warp"] is None or r["warp"].get("ok") is False), how
        if how == "image --no-warp":
            assert r["warp"] is None and "mesh_file" not in r
        elif r["warp"] is not None and r["warp"].get("ok", True):
            assert Path(r["mesh_file"]).is_file()
        assert all("kept" in o for o in r["elements"]["objects"])
    frames = written["frame"]
    assert all(("dropped" in r) == (how == "live") for how, r in frames)
    assert all((r["warp"] is None) == (how != "video --mode recompose") for how, r in frames)
    for _, r in written["elements"]:
        assert "min_scale" not in r  # detection sets none


def _at(value, parts: list[str]) -> list:
    """The values at a documented path below a record (``[]``: list items, ``*``: dict values)."""
    if not parts:
        return [value]
    if value is None:
        return []
    head, rest = parts[0], parts[1:]
    if head == "*":
        return [v for x in value.values() for v in _at(x, rest)]
    many = head.endswith("[]")
    child = value.get(head.removesuffix("[]"))
    if child is None:
        return []
    if many:
        return [v for x in child for v in _at(x, rest)]
    return _at(child, rest)


@pytest.mark.parametrize("path", sorted(NESTED))
def test_nested_objects_hold_the_documented_fields(written, path):
    kind, *parts = path.split(".")
    fields = NESTED[path]
    seen = 0
    for how, rec in written[kind]:
        for obj in _at(rec, parts):
            assert isinstance(obj, dict), f"{how}: {path} is {type(obj).__name__}"
            keys = set(obj)
            assert keys <= set(fields), f"{how}: {path} has undocumented {sorted(keys - set(fields))}"
            assert always(fields) <= keys, f"{how}: {path} lacks {sorted(always(fields) - keys)}"
            seen += 1
    assert seen, f"no run wrote {path}: the test checks nothing there"
