"""Accuracy of the element stage on generated scenes with known truth, and on the
hand-marked photos.

    python tools/eval_elements.py [--scenes N] [--hard N] [--pasted N] [--saliency gbvs|onnx|...]
                                  [--seed S] [--labels] [--sheet DIR] [--failures DIR]

Prints the share of scenes whose subject is found with box IoU >= 0.6 (by the most
salient object, and by the best-matching one) and whose horizon is found within 2% of
the height and 2 degrees. ``--hard N`` does the same on N harder generated scenes
(``engine.synthetic.make_hard_scene``: stripes, several subjects, a subject on the
horizon or cut by the border, low contrast, busy backgrounds), with the shares per trait;
``--pasted N`` on N photographs of ``../shared/photos/*.jpg`` with generated subjects
pasted on them (``paste_subjects``; no horizon there; not on the three photos of an
animal, whose own subject a person would pick). The subject is the main one.
``--sheet DIR`` writes contact sheets of the first 24 hard and 12 pasted scenes with
their truth boxes (main red, others yellow) to DIR/hard_scenes.png and
DIR/pasted_scenes.png. ``--failures DIR`` writes a contact sheet per set measured
(``hard_failures.png``, ``pasted_failures.png``, ``labels_failures.png``) of its misses: the
scenes and photos whose most salient object misses the subject, and the photos whose crop
cuts one, with the truth red, the most salient object's outline cyan (its IoU written
under it), the other objects magenta and the crop green. ``--labels`` also measures the pictures of
``sample_frames/labels.json`` (issue 11): the most salient object's and the crop's kept set's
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
from types import SimpleNamespace

import cv2
import numpy as np

from engine.detect import ElementDetector
from engine.elements import LineKind
from engine.geometry import box_iou
from engine.saliency.registry import make_saliency
from engine.synthetic import FRAME_SIZES, make_hard_scene, make_scene, paste_subjects


REPO = Path(__file__).resolve().parents[1]


def horizon_error(elements, truth, width, height):
    """(|dy| / H, |d angle| in degrees) of the most salient horizontal line, or None
    (also where the scene has no known horizon)."""
    if truth.horizon_y is None:
        return None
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


def measure(det, scenes, failures: list | None = None) -> list[dict]:
    """Run an element detector on generated scenes and score each against its truth.

    Parameters
    ----------
    det : object with ``detect(frame)``
        An :class:`engine.detect.ElementDetector`, or anything whose ``detect`` returns
        a result with ``.elements`` (objects most salient first, and lines).
    scenes : iterable of (frame, SceneTruth)
        As :func:`hard_scenes` or :func:`pasted_scenes` yield them.
    failures : list, optional
        Gets ``(frame, truth, objects)`` of every scene whose most salient object misses
        the main subject (IoU under 0.6), for :func:`contact_sheet`.

    Returns
    -------
    rows : list of dict, one per scene
        ``top`` and ``best``: the most salient object's and the best object's box IoU
        with the main subject (0.0 if no object); ``horizon``: whether the horizon was
        found within 2 % of the height and 2 degrees (None where the scene has none);
        ``s``: the element stage's seconds; ``traits``: the scene's traits.
    """
    rows = []
    for frame, truth in scenes:
        t0 = time.perf_counter()
        res = det.detect(frame)
        dt = time.perf_counter() - t0
        ious = [box_iou(o.bbox, truth.subject_bbox) for o in res.elements.objects]  # most salient first
        if truth.horizon_y is None:
            hz = None
        else:
            h = horizon_error(res.elements, truth, frame.shape[1], frame.shape[0])
            hz = h is not None and h[0] <= 0.02 and h[1] <= 2.0
        rows.append(dict(top=ious[0] if ious else 0.0, best=max(ious, default=0.0), horizon=hz, s=dt,
                         traits=truth.traits))
        if failures is not None and rows[-1]["top"] < 0.6:
            failures.append((frame, truth, tuple(res.elements.objects)))
    return rows


def _summary(rows) -> dict:
    n = len(rows)
    with_horizon = [r["horizon"] for r in rows if r["horizon"] is not None]
    traits = sorted({t for r in rows for t in r["traits"]})
    by_trait = {}
    for t in traits:
        sub = [r for r in rows if t in r["traits"]]
        by_trait[t] = (len(sub), sum(r["top"] >= 0.6 for r in sub) / len(sub), sum(r["best"] >= 0.6 for r in sub) / len(sub))
    return dict(scenes=n, subject_top=sum(r["top"] >= 0.6 for r in rows) / n,
                subject_best=sum(r["best"] >= 0.6 for r in rows) / n,
                horizon=sum(with_horizon) / len(with_horizon) if with_horizon else None,
                median_ms=float(np.median([r["s"] for r in rows]) * 1e3), by_trait=by_trait)


def hard_scenes(n: int, seed: int = 2376609660):
    """The n harder generated scenes of ``seed``: (frame, truth) pairs."""
    rng = np.random.RandomState(seed)
    for _ in range(n):
        yield make_hard_scene(rng)


PHOTOS = REPO.parent / "shared" / "photos"
#: Photos whose own subject (an animal filling much of the frame) a person would pick
#: over a pasted one: not used as backgrounds.
OWN_SUBJECT = ("baboon.jpg", "butterfly.jpg", "squirrel.jpg")


def _backgrounds(photos_dir) -> list[Path]:
    return [p for p in sorted(Path(photos_dir).glob("*.jpg")) if p.name not in OWN_SUBJECT]


def pasted_scenes(n: int, seed: int = 2376609660, photos_dir=PHOTOS):
    """The n scenes of ``seed`` with subjects pasted on the photos of ``photos_dir``
    (but :data:`OWN_SUBJECT`): a photo and a frame size drawn per scene, each a random
    crop of it."""
    paths = _backgrounds(photos_dir)
    if not paths:
        return
    cache = {}
    rng = np.random.RandomState(seed)
    for _ in range(n):
        i = rng.randint(len(paths))
        if i not in cache:
            cache[i] = cv2.imread(str(paths[i]))
        size_wh = FRAME_SIZES[rng.randint(len(FRAME_SIZES))]
        yield paste_subjects(cache[i], rng, size_wh=size_wh)


def evaluate_hard(n: int, saliency: str = "gbvs", seed: int = 2376609660, det=None, failures=None) -> dict:
    """:func:`evaluate`'s figures on :func:`hard_scenes`, and ``by_trait``:
    {trait: (scenes, most salient share, best share)}; ``failures`` as :func:`measure`'s."""
    det = det or ElementDetector(make_saliency(saliency))
    return _summary(measure(det, hard_scenes(n, seed), failures))


def evaluate_pasted(n: int, saliency: str = "gbvs", seed: int = 2376609660, photos_dir=PHOTOS, det=None,
                    failures=None):
    """:func:`evaluate_hard`'s figures on :func:`pasted_scenes` (``horizon`` None), or
    None if ``photos_dir`` holds no JPEG."""
    if not _backgrounds(photos_dir):
        return None
    det = det or ElementDetector(make_saliency(saliency))
    return _summary(measure(det, pasted_scenes(n, seed, photos_dir), failures))


def contact_sheet(scenes, *, columns: int = 6, tile_w: int = 320, found=None, windows=None) -> np.ndarray:
    """One picture of the scenes side by side, truth boxes drawn (main red, others
    yellow), the horizon green, the traits written under each.

    ``found``, one tuple of objects per scene, draws what the detector found over the
    truth: the most salient object's outline cyan, with its box IoU with the main
    subject written under the tile, the others magenta. ``windows``, one ``(x, y, w, h)``
    or None per scene, draws a crop window green.
    """
    tiles = []
    for i, (frame, truth) in enumerate(scenes):
        k = tile_w / max(frame.shape[:2])
        img = cv2.resize(frame, (round(frame.shape[1] * k), round(frame.shape[0] * k)), interpolation=cv2.INTER_AREA)
        if truth.horizon_y is not None:
            W = frame.shape[1]
            slope = math.tan(math.radians(truth.horizon_angle_deg))
            ya, yb = truth.horizon_y - W / 2 * slope, truth.horizon_y + W / 2 * slope
            cv2.line(img, (0, round(ya * k)), (img.shape[1] - 1, round(yb * k)), (0, 200, 0), 1)
        for j, b in enumerate(truth.subject_boxes):
            cv2.rectangle(img, (round(b[0] * k), round(b[1] * k)), (round(b[2] * k) - 1, round(b[3] * k) - 1),
                          (0, 0, 255) if j == 0 else (0, 230, 255), 2 if j == 0 else 1)
        text = " ".join(sorted(t.replace("_", " ") for t in truth.traits if t != "pasted"))
        if found is not None:
            objects = found[i]
            for j in reversed(range(len(objects))):  # the most salient drawn last, on top
                o = objects[j]
                pts = o.polygon if o.polygon is not None else np.array(
                    [[o.bbox[0], o.bbox[1]], [o.bbox[2], o.bbox[1]], [o.bbox[2], o.bbox[3]], [o.bbox[0], o.bbox[3]]])
                cv2.polylines(img, [np.round(np.asarray(pts) * k).astype(np.int32)], True,
                              (255, 255, 0) if j == 0 else (255, 0, 255), 2 if j == 0 else 1, cv2.LINE_AA)
            # the main subject's (a generated scene's first box), or any one's (marked photos)
            boxes = truth.subject_boxes if getattr(truth, "equal_subjects", False) else truth.subject_boxes[:1]
            top = max(box_iou(objects[0].bbox, b) for b in boxes) if objects else 0.0
            text = f"IoU {top:.2f}, {len(objects)} object{'s' * (len(objects) != 1)}: {text}"
        if windows is not None and windows[i] is not None:
            x, y, w, h = windows[i]
            cv2.rectangle(img, (round(x * k), round(y * k)), (round((x + w) * k) - 1, round((y + h) * k) - 1),
                          (0, 220, 0), 2)
        tile = np.full((tile_w + 40, tile_w + 4, 3), 255, np.uint8)  # a square for any frame, text under it
        tile[:img.shape[0], :img.shape[1]] = img
        for r, chunk in enumerate((text[:52], text[52:104])):
            cv2.putText(tile, chunk, (3, tile_w + 15 + 15 * r), cv2.FONT_HERSHEY_SIMPLEX, 0.38,
                        (0, 0, 0), 1, cv2.LINE_AA)
        tiles.append(tile)
    while len(tiles) % columns:
        tiles.append(np.full_like(tiles[0], 255))
    rows = [np.hstack(tiles[i:i + columns]) for i in range(0, len(tiles), columns)]
    return np.vstack(rows)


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


def evaluate_labels(saliency: str = "gbvs", side: int = 640, failures: list | None = None) -> dict:
    """The element stage and the crop against the hand-marked subjects. ``failures``
    gets ``(picture, truth, objects, window)`` of every picture whose most salient object
    misses its marked subjects (IoU under 0.6) or whose crop cuts one, for
    :func:`contact_sheet`."""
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
        crop = CropSolver().update(el)
        win = crop.window
        if el.objects:
            top = max(el.objects, key=lambda o: o.weight)
            row["top_iou"] = max(box_iou(top.bbox, t) for t in truth)
            kept = el.objects if crop.kept is None else [el.objects[i] for i in crop.kept]
            row["set_iou"] = box_iou(_union([o.bbox for o in kept]), _union(truth))  # what the crop keeps
            row["left_out"] = 0 if crop.left_out is None else len(crop.left_out)
        W, H = small.shape[1], small.shape[0]
        row["crop_share"] = win.w * win.h / (W * H)
        # the least window of the crop's aspect that holds every marked subject: a
        # subject that fills the frame (a close-up) leaves no smaller composition
        u = _union(truth)
        aspect = win.h / win.w
        need = min(W, max(u[2] - u[0], (u[3] - u[1]) / aspect))
        row["needs_full"] = need * min(H, aspect * need) / (W * H) >= 0.95
        x0, y0, x1, y1 = win.x, win.y, win.x + win.w, win.y + win.h
        tol = 0.01 * max(W, H)
        overlaps = [t[2] > x0 and t[0] < x1 and t[3] > y0 and t[1] < y1 for t in truth]
        row["cut"] = any(not (t[0] >= x0 - tol and t[1] >= y0 - tol and t[2] <= x1 + tol and t[3] <= y1 + tol)
                         and o for t, o in zip(truth, overlaps))
        row["misses"] = not any(overlaps)  # the crop holds none of the marked subjects
        rows.append(row)
        if failures is not None and (row.get("top_iou", 0.0) < 0.6 or row["cut"]):
            name = key.rsplit("/", 1)[-1] + ("  CUT" if row["cut"] else "")
            failures.append((small, SimpleNamespace(horizon_y=None, subject_boxes=truth, traits=[name],
                                                    equal_subjects=True),
                             tuple(el.objects), (win.x, win.y, win.w, win.h)))
    n = len(rows)
    return dict(pictures=n, rows=rows,
                top=sum(r.get("top_iou", 0) >= 0.6 for r in rows) / n,
                kept=sum(max(r.get("top_iou", 0), r.get("set_iou", 0)) >= 0.6 for r in rows) / n,
                full=sum(r["crop_share"] >= 0.95 for r in rows) / n, cut=sum(r["cut"] for r in rows) / n,
                need_full=sum(r["needs_full"] for r in rows),
                full_needless=sum(r["crop_share"] >= 0.95 and not r["needs_full"] for r in rows)
                / max(1, sum(not r["needs_full"] for r in rows)),
                misses=sum(r["misses"] for r in rows) / n)


def _print_set(title: str, r: dict, saliency: str) -> None:
    print(f"{title}, saliency {saliency}:")
    print(f"  subject found (box IoU >= 0.6), most salient object: {r['subject_top']:.1%}")
    print(f"  subject found (box IoU >= 0.6), best object:         {r['subject_best']:.1%}")
    if r["horizon"] is not None:
        print(f"  horizon within 2% of the height and 2 degrees:       {r['horizon']:.1%}")
    print(f"  median element stage: {r['median_ms']:.1f} ms per frame")
    print("  by trait (scenes: most salient / best):")
    for t, (k, top, best) in r["by_trait"].items():
        print(f"    {t:<16} {k:>4}: {top:6.1%} / {best:6.1%}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=200)
    ap.add_argument("--saliency", default="gbvs")
    ap.add_argument("--seed", type=int, default=2376609660)
    ap.add_argument("--labels", action="store_true", help="also the hand-marked photos (sample_frames/labels.json)")
    ap.add_argument("--hard", type=int, default=0, help="also N harder generated scenes (make_hard_scene)")
    ap.add_argument("--pasted", type=int, default=0, help="also N photos of ../shared/photos with pasted subjects")
    ap.add_argument("--sheet", default=None, help="write contact sheets of hard and pasted scenes to this folder")
    ap.add_argument("--failures", default=None, metavar="DIR",
                    help="write contact sheets of the misses of --hard, --pasted and --labels to this folder: "
                         "truth red, the most salient object cyan, the others magenta, the crop green")
    a = ap.parse_args(argv)
    missed = {}  # set -> its misses, when --failures
    if a.labels:
        r = evaluate_labels(a.saliency, failures=missed.setdefault("labels", []) if a.failures else None)
        print(f"{r['pictures']} hand-marked pictures with a subject, saliency {a.saliency}:")
        for row in r["rows"]:
            print(f"  {row['key']:<40} objects {row['objects']:>2}  top IoU {row.get('top_iou', 0):.2f}  "
                  f"kept-set IoU {row.get('set_iou', 0):.2f}  left out {row.get('left_out', 0)}  "
                  f"crop {row['crop_share']:.0%}{' (needs it)' if row['needs_full'] else ''}{'  CUTS the subject' if row['cut'] else ''}"
                  f"{'  MISSES the subject' if row['misses'] else ''}")
        print(f"  most salient object IoU >= 0.6:            {r['top']:.1%}")
        print(f"  it or the kept set IoU >= 0.6:             {r['kept']:.1%}")
        print(f"  crop of 95 % of the frame or more:         {r['full']:.1%}")
        print(f"  ... where the marked subjects fit in less:  {r['full_needless']:.1%} "
              f"(the other {r['need_full']} need 95 % or more)")
        print(f"  crop cutting a marked subject:             {r['cut']:.1%}")
        print(f"  crop holding none of the marked subjects:  {r['misses']:.1%}")
    if a.scenes > 0:
        r = evaluate(a.scenes, a.saliency, a.seed)
        print(f"{r['scenes']} generated scenes, saliency {a.saliency}:")
        print(f"  subject found (box IoU >= 0.6), most salient object: {r['subject_top']:.1%}")
        print(f"  subject found (box IoU >= 0.6), best object:         {r['subject_best']:.1%}")
        print(f"  horizon within 2% of the height and 2 degrees:       {r['horizon']:.1%}")
        print(f"  median element stage: {r['median_ms']:.1f} ms per frame")
    det = ElementDetector(make_saliency(a.saliency)) if a.hard > 0 or a.pasted > 0 else None
    if a.hard > 0:
        r = evaluate_hard(a.hard, a.saliency, a.seed, det=det, failures=missed.setdefault("hard", []) if a.failures else None)
        _print_set(f"{a.hard} harder generated scenes", r, a.saliency)
    if a.pasted > 0:
        r = evaluate_pasted(a.pasted, a.saliency, a.seed, det=det,
                            failures=missed.setdefault("pasted", []) if a.failures else None)
        if r is None:
            print(f"no photographs in {PHOTOS}: the pasted scenes are skipped")
        else:
            _print_set(f"{a.pasted} photographs with pasted subjects", r, a.saliency)
    if a.sheet:
        out = Path(a.sheet)
        out.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(out / "hard_scenes.png"), contact_sheet(hard_scenes(24, a.seed)))
        pasted = list(pasted_scenes(12, a.seed))
        if pasted:
            cv2.imwrite(str(out / "pasted_scenes.png"), contact_sheet(pasted, columns=4))
        print(f"contact sheets written to {out}")
    if a.failures:
        write_failure_sheets(missed, Path(a.failures))
    return 0


def write_failure_sheets(missed: dict, out: Path) -> list[Path]:
    """One contact sheet per set of ``missed`` (``{set name: failures}``, as
    :func:`measure` and :func:`evaluate_labels` collect them), ``<set>_failures.png`` in
    ``out``; a set with none gets no sheet. Returns the sheets written."""
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, items in missed.items():
        if not items:
            print(f"{name}: no misses, no sheet")
            continue
        windows = [it[3] for it in items] if len(items[0]) > 3 else None
        sheet = contact_sheet([it[:2] for it in items], columns=6, found=[it[2] for it in items], windows=windows)
        path = out / f"{name}_failures.png"
        cv2.imwrite(str(path), sheet)
        written.append(path)
        print(f"{name}: {len(items)} misses -> {path}")
    return written


if __name__ == "__main__":
    sys.exit(main())
