"""Accuracy of the element stage on generated scenes with known truth, and on the
hand-marked photos.

    python tools/eval_elements.py [--scenes N] [--saliency gbvs|onnx|...] [--seed S] [--labels]

Prints the share of scenes whose subject is found with box IoU >= 0.6 (by the most
salient object, and by the best-matching one) and whose horizon is found within 2% of
the height and 2 degrees. ``--labels`` also measures the pictures of
``sample_frames/labels.json`` (issue 11): the most salient object's and the kept set's
box IoU with the marked subject, how often the crop takes 95 % or more of the frame, and
how often it cuts a marked subject.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from engine.detect import ElementDetector
from engine.elements import LineKind
from engine.saliency.registry import make_saliency
from engine.synthetic import make_scene


def box_iou(a, b) -> float:
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def horizon_error(elements, truth, width, height):
    """(|dy| / H, |d angle| in degrees) of the most salient horizontal line, or None."""
    lines = [ln for ln in elements.lines if ln.kind is LineKind.HORIZONTAL and not ln.extra.get("from_object")]
    if not lines:
        return None
    ln = max(lines, key=lambda l: l.weight)
    (x0, y0), (x1, y1) = ln.p0, ln.p1
    if x1 == x0:
        return None
    y_mid = y0 + (width / 2 - x0) * (y1 - y0) / (x1 - x0)
    angle = math.degrees(math.atan2(y1 - y0, x1 - x0))
    if angle > 90:
        angle -= 180
    if angle < -90:
        angle += 180
    return abs(y_mid - truth.horizon_y) / height, abs(angle - truth.horizon_angle_deg)


def evaluate(n: int, saliency: str = "gbvs", seed: int = 2376609660):
    rng = np.random.RandomState(seed)
    det = ElementDetector(make_saliency(saliency))
    top_hits = best_hits = hz_hits = 0
    times = []
    for _ in range(n):
        frame, truth = make_scene(rng)
        t0 = time.perf_counter()
        res = det.detect(frame)
        times.append(time.perf_counter() - t0)
        objs = res.elements.objects
        ious = [box_iou(o.bbox, truth.subject_bbox) for o in objs]
        top_hits += bool(ious) and ious[0] >= 0.6
        best_hits += bool(ious) and max(ious) >= 0.6
        h = horizon_error(res.elements, truth, frame.shape[1], frame.shape[0])
        hz_hits += h is not None and h[0] <= 0.02 and h[1] <= 2.0
    return dict(scenes=n, subject_top=top_hits / n, subject_best=best_hits / n, horizon=hz_hits / n,
                median_ms=float(np.median(times) * 1e3))


REPO = Path(__file__).resolve().parents[1]


def _union(boxes):
    b = np.asarray(boxes, np.float64)
    return (b[:, 0].min(), b[:, 1].min(), b[:, 2].max(), b[:, 3].max())


def labelled_pictures(labels_path=REPO / "sample_frames" / "labels.json"):
    """(key, picture path, subject boxes) of every labelled picture that has subjects
    and is here (``shared/`` is the repo's parent's)."""
    doc = json.loads(Path(labels_path).read_text(encoding="utf-8"))
    for key, rec in doc["pictures"].items():
        path = (REPO.parent / key) if key.startswith("shared/") else (REPO / key)
        if rec.get("subjects") and path.is_file():
            yield key, path, [s["box"] for s in rec["subjects"]]


def evaluate_labels(saliency: str = "gbvs", side: int = 640) -> dict:
    """The element stage and the crop against the hand-marked subjects."""
    from engine.crop import CropSolver

    det = ElementDetector(make_saliency(saliency))
    rows = []
    for key, path, boxes in labelled_pictures():
        img = cv2.imread(str(path))
        h, w = img.shape[:2]
        k = min(1.0, side / max(h, w))
        small = cv2.resize(img, (round(w * k), round(h * k)), interpolation=cv2.INTER_AREA) if k < 1 else img
        el = det.detect(small).elements
        truth = [tuple(v * k for v in b) for b in boxes]
        row = {"key": key, "objects": len(el.objects)}
        if el.objects:
            top = max(el.objects, key=lambda o: o.weight)
            row["top_iou"] = max(box_iou(top.bbox, t) for t in truth)
            row["set_iou"] = box_iou(_union([o.bbox for o in el.objects]), _union(truth))
        win = CropSolver().update(el).window
        W, H = small.shape[1], small.shape[0]
        row["crop_share"] = win.w * win.h / (W * H)
        x0, y0, x1, y1 = win.x, win.y, win.x + win.w, win.y + win.h
        tol = 0.01 * max(W, H)
        row["cut"] = any(not (t[0] >= x0 - tol and t[1] >= y0 - tol and t[2] <= x1 + tol and t[3] <= y1 + tol)
                         and (t[2] > x0 and t[0] < x1 and t[3] > y0 and t[1] < y1) for t in truth)
        rows.append(row)
    n = len(rows)
    return dict(pictures=n, rows=rows,
                top=sum(r.get("top_iou", 0) >= 0.6 for r in rows) / n,
                kept=sum(max(r.get("top_iou", 0), r.get("set_iou", 0)) >= 0.6 for r in rows) / n,
                full=sum(r["crop_share"] >= 0.95 for r in rows) / n, cut=sum(r["cut"] for r in rows) / n)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=200)
    ap.add_argument("--saliency", default="gbvs")
    ap.add_argument("--seed", type=int, default=2376609660)
    ap.add_argument("--labels", action="store_true", help="also the hand-marked photos (sample_frames/labels.json)")
    a = ap.parse_args(argv)
    if a.labels:
        r = evaluate_labels(a.saliency)
        print(f"{r['pictures']} hand-marked pictures with a subject, saliency {a.saliency}:")
        for row in r["rows"]:
            print(f"  {row['key']:<40} objects {row['objects']:>2}  top IoU {row.get('top_iou', 0):.2f}  "
                  f"set IoU {row.get('set_iou', 0):.2f}  crop {row['crop_share']:.0%}{'  CUTS the subject' if row['cut'] else ''}")
        print(f"  most salient object IoU >= 0.6:            {r['top']:.1%}")
        print(f"  it or the kept set IoU >= 0.6:             {r['kept']:.1%}")
        print(f"  crop of 95 % of the frame or more:         {r['full']:.1%}")
        print(f"  crop cutting a marked subject:             {r['cut']:.1%}")
    if a.scenes <= 0:
        return 0
    r = evaluate(a.scenes, a.saliency, a.seed)
    print(f"{r['scenes']} generated scenes, saliency {a.saliency}:")
    print(f"  subject found (box IoU >= 0.6), most salient object: {r['subject_top']:.1%}")
    print(f"  subject found (box IoU >= 0.6), best object:         {r['subject_best']:.1%}")
    print(f"  horizon within 2% of the height and 2 degrees:       {r['horizon']:.1%}")
    print(f"  median element stage: {r['median_ms']:.1f} ms per frame")
    return 0


if __name__ == "__main__":
    sys.exit(main())
