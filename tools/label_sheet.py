"""Label sheets: a picture with a labelled coordinate grid and its hand-marked boxes.

    python tools/label_sheet.py [names...] [--region X0,Y0,X1,Y1] [--step S] [--scale F]

For each picture writes out/labels/<stem>.png: the picture (scaled by F for viewing; the grid
and its numbers are always in the picture's own full-resolution pixels) with lines every S px
(default 50; every 10 with --region), the numbers on all four edges, and the boxes of
sample_frames/labels.json drawn on top with their index and "what". --region draws only that
part of the picture (enlarged), for checking that a box edge is tight; the sheet is then
out/labels/<stem>_<x0>_<y0>_<x1>_<y1>.png.

A name is a labels key ("sample_frames/astronaut.png", "shared/photos/squirrel.jpg"), a file
name ("squirrel.jpg") or a stem ("squirrel"). No names: every picture of both folders.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cv2
import numpy as np

from adapters.files import IMAGE_SUFFIXES

ROOT = Path(__file__).resolve().parent.parent
LABELS = ROOT / "sample_frames" / "labels.json"
OUT = ROOT / "out" / "labels"
# a key's first component -> the folder it is relative to ("shared/..." is ../shared/...)
BASES = {"sample_frames": ROOT, "shared": ROOT.parent}
FOLDERS = ("sample_frames", "shared/photos")

MARGIN = 44
BOX_COLOURS = [(0, 0, 255), (0, 200, 0), (255, 80, 0), (0, 200, 255), (255, 0, 255)]


def key_path(key: str) -> Path:
    """The file a labels key names."""
    head = key.split("/", 1)[0]
    return BASES[head] / key


def all_keys() -> list[str]:
    """Every picture of both folders (clips and non-pictures left out), as labels keys."""
    keys = []
    for folder in FOLDERS:
        d = key_path(folder)
        if d.is_dir():
            keys += [f"{folder}/{p.name}" for p in sorted(d.iterdir())
                     if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES]
    return keys


def load_labels() -> dict:
    if LABELS.exists():
        return json.loads(LABELS.read_text())["pictures"]
    return {}


def resolve(name: str, keys: list[str]) -> str:
    if name in keys:
        return name
    hits = [k for k in keys if k.rsplit("/", 1)[1] == name or Path(k).stem == name]
    if len(hits) != 1:
        raise SystemExit(f"label_sheet: {name!r} names {len(hits)} pictures: {hits}")
    return hits[0]


def _text(img, s, org, scale=0.45, colour=(255, 255, 255), thick=1):
    cv2.putText(img, s, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), thick + 2, cv2.LINE_AA)
    cv2.putText(img, s, org, cv2.FONT_HERSHEY_SIMPLEX, scale, colour, thick, cv2.LINE_AA)


def sheet(img: np.ndarray, label: dict | None, region=None, step=None, scale=None) -> np.ndarray:
    """The sheet of one picture (BGR uint8)."""
    if img.ndim == 2:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    elif img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
    H, W = img.shape[:2]
    x0, y0, x1, y1 = region if region else (0, 0, W, H)
    x0, y0 = max(0, x0), max(0, y0)
    x1, y1 = min(W, x1), min(H, y1)
    part = img[y0:y1, x0:x1]
    if step is None:
        step = 10 if region else 50
    if scale is None:  # the longer side of the drawn part about 1000 px
        scale = 1000.0 / max(x1 - x0, y1 - y0)
    pw, ph = round((x1 - x0) * scale), round((y1 - y0) * scale)
    interp = cv2.INTER_NEAREST if scale > 2 else (cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)
    big = cv2.resize(part, (pw, ph), interpolation=interp)

    def X(x):  # picture x -> sheet x
        return MARGIN + round((x - x0) * scale)

    def Y(y):
        return MARGIN + round((y - y0) * scale)

    out = np.full((ph + 2 * MARGIN, pw + 2 * MARGIN, 3), 40, np.uint8)
    out[MARGIN:MARGIN + ph, MARGIN:MARGIN + pw] = big
    grid = out.copy()
    major = step * 2
    for gx in range((x0 // step + 1) * step if x0 % step else x0, x1 + 1, step):
        c = (0, 255, 255) if gx % major == 0 else (255, 255, 0)
        cv2.line(grid, (X(gx), MARGIN), (X(gx), MARGIN + ph), c, 1)
        for yy, dy in ((MARGIN - 8, 0), (MARGIN + ph + 20, 0)):
            s = str(gx)
            tw = cv2.getTextSize(s, cv2.FONT_HERSHEY_SIMPLEX, 0.4, 1)[0][0]
            _text(out, s, (X(gx) - tw // 2, yy), 0.4, c)
    for gy in range((y0 // step + 1) * step if y0 % step else y0, y1 + 1, step):
        c = (0, 255, 255) if gy % major == 0 else (255, 255, 0)
        cv2.line(grid, (MARGIN, Y(gy)), (MARGIN + pw, Y(gy)), c, 1)
        s = str(gy)
        tw = cv2.getTextSize(s, cv2.FONT_HERSHEY_SIMPLEX, 0.4, 1)[0][0]
        _text(out, s, (MARGIN - 4 - tw, Y(gy) + 4), 0.4, c)
        _text(out, s, (MARGIN + pw + 4, Y(gy) + 4), 0.4, c)
    inner = (slice(MARGIN, MARGIN + ph), slice(MARGIN, MARGIN + pw))
    out[inner] = cv2.addWeighted(grid[inner], 0.55, out[inner], 0.45, 0)

    if label and label.get("subjects"):
        for i, s in enumerate(label["subjects"]):
            bx0, by0, bx1, by1 = s["box"]
            c = BOX_COLOURS[i % len(BOX_COLOURS)]
            cv2.rectangle(out, (X(bx0), Y(by0)), (X(bx1), Y(by1)), c, 2)
            caption = f"{i}: {s.get('what', '')} {s['box']}"
            (tw, th), _ = cv2.getTextSize(caption, cv2.FONT_HERSHEY_SIMPLEX, 0.5, 1)
            tx = min(max(X(bx0), MARGIN) + 4, max(out.shape[1] - tw - 4, 0))
            ty = min(max(Y(by0), MARGIN) + th + 6 + 20 * i, out.shape[0] - 4)
            cv2.rectangle(out, (tx - 2, ty - th - 4), (tx + tw + 2, ty + 4), (0, 0, 0), -1)
            cv2.putText(out, caption, (tx, ty), cv2.FONT_HERSHEY_SIMPLEX, 0.5, c, 1, cv2.LINE_AA)
    elif label is not None and "subjects" in label and label["subjects"] is None:
        _text(out, "subject: null", (MARGIN + 6, MARGIN + 20), 0.6, (0, 0, 255))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("names", nargs="*")
    ap.add_argument("--region", help="X0,Y0,X1,Y1: draw only that part, enlarged")
    ap.add_argument("--step", type=int, help="grid step in picture px (50; 10 with --region)")
    ap.add_argument("--scale", type=float, help="drawing scale (default: longer side ~1000 px)")
    ap.add_argument("--no-boxes", action="store_true")
    a = ap.parse_args(argv)
    keys = all_keys()
    labels = load_labels()
    keys += [k for k in labels if k not in keys]
    chosen = [resolve(n, keys) for n in a.names] if a.names else keys
    region = tuple(int(v) for v in a.region.split(",")) if a.region else None
    OUT.mkdir(parents=True, exist_ok=True)
    for k in chosen:
        p = key_path(k)
        img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
        if img is None:
            print(f"label_sheet: cannot read {p}", file=sys.stderr)
            continue
        lab = None if a.no_boxes else labels.get(k)
        out = sheet(img, lab, region, a.step, a.scale)
        name = Path(k).stem + ("_" + "_".join(map(str, region)) if region else "")
        dst = OUT / f"{name}.png"
        cv2.imwrite(str(dst), out)
        print(dst.relative_to(ROOT), f"{img.shape[1]}x{img.shape[0]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
