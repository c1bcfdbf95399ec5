"""Accuracy of the element stage on generated scenes with known truth.

    python tools/eval_elements.py [--scenes N] [--saliency gbvs|onnx|...] [--seed S]

Prints the share of scenes whose subject is found with box IoU >= 0.6 (by the most
salient object, and by the best-matching one) and whose horizon is found within 2% of
the height and 2 degrees.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=200)
    ap.add_argument("--saliency", default="gbvs")
    ap.add_argument("--seed", type=int, default=2376609660)
    a = ap.parse_args(argv)
    r = evaluate(a.scenes, a.saliency, a.seed)
    print(f"{r['scenes']} generated scenes, saliency {a.saliency}:")
    print(f"  subject found (box IoU >= 0.6), most salient object: {r['subject_top']:.1%}")
    print(f"  subject found (box IoU >= 0.6), best object:         {r['subject_best']:.1%}")
    print(f"  horizon within 2% of the height and 2 degrees:       {r['horizon']:.1%}")
    print(f"  median element stage: {r['median_ms']:.1f} ms per frame")
    return 0


if __name__ == "__main__":
    sys.exit(main())
