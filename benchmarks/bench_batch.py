"""``recompose batch``: throughput with 1 and 2 Ray workers, and Ray's cost per item.

Run with::

    python -m pytest benchmarks/bench_batch.py --benchmark-enable -q -s \
        --benchmark-columns=median,min,max,rounds

Two workloads, each a whole ``recompose batch`` into a fresh ``--out`` per round:
``photos`` (24 pictures at 640 px on the long side: the sample frames and generated
scenes, ``--mode crop``) and ``videos`` (2 clips of 60 frames at 320x240, ``--mode
hints``). Each runs three ways in the same session:

- ``plain``: the same work with no Ray, in this process, one item after the other
  (:func:`adapters.batch.process_photos` over the photos in one chunk,
  :func:`adapters.batch.process_video` per clip): what one core does;
- ``ray-1`` and ``ray-2``: the command on an embedded Ray with 1 and 2 worker CPUs
  (started once per group, outside the timing; a warm-up round lets the workers
  import the engine first, as a long batch amortises it).

The last test prints photos/s and frames/s of each, the 2-worker speed-up (the
machine has 2 cores) and Ray's overhead per item, two ways: (median ``ray-1`` −
median ``plain``) / items, against a plain loop (this process's threads are not a
worker's: Ray sets ``OMP_NUM_THREADS=1`` in its workers), and, within the same
``ray-1`` rounds, (the batch's wall time − the items' own time in the worker, from
the manifest) / items: tasks, scheduling, records through the object store, the
manifest and the driver's polling. ``extra_info`` holds the rates per benchmark.
"""

from __future__ import annotations

import contextlib
import io
import itertools
import json
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from adapters.batch import MANIFEST, Job, collect, process_photos, process_video
from adapters.cli import main
from adapters.video import VideoSink, read_frames

ray = pytest.importorskip("ray")

SAMPLES = Path(__file__).resolve().parents[1] / "sample_frames"
PHOTOS, FRAMES = 24, 60
#: Per (workload, runner): every round's seconds (kept here too, so that the summary
#: works with --benchmark-disable, where the plugin keeps no statistics).
SECONDS: dict[tuple[str, str], list[float]] = {}
COUNTS: dict[str, dict[str, int]] = {}
FAILED: dict[str, int] = {}
#: Per (workload, runner): every round's sum of the items' own seconds (their manifest's
#: ``timings_ms.total``, measured inside the task).
WORK: dict[tuple[str, str], list[float]] = {}


def _small(img: np.ndarray, side: int) -> np.ndarray:
    k = side / max(img.shape[:2])
    return cv2.resize(img, (round(img.shape[1] * k), round(img.shape[0] * k)), interpolation=cv2.INTER_AREA)


@pytest.fixture(scope="module")
def corpus(tmp_path_factory) -> dict[str, Path]:
    from engine.synthetic import camera_clip, make_scene

    root = tmp_path_factory.mktemp("bench_batch")
    photos, clips = root / "photos", root / "clips"
    photos.mkdir(), clips.mkdir()
    files = sorted(p for p in SAMPLES.iterdir() if p.suffix in (".png", ".jpg"))
    rng = np.random.RandomState(2376609660)
    for k in range(PHOTOS):
        img = cv2.imread(str(files[k])) if k < len(files) else make_scene(rng, size_wh=(800, 600))[0]
        cv2.imwrite(str(photos / f"p{k:02d}.png"), _small(img, 640))
    with read_frames(SAMPLES / "clips" / "pan.avi") as r:
        pan = [cv2.resize(f, (320, 240), interpolation=cv2.INTER_AREA) for _, f in r]
    hand, _ = camera_clip(cv2.imread(str(SAMPLES / "astronaut.png")), (20.0, 60.0, 360.0), (150.0, 120.0, 300.0),
                          n=FRAMES, frame_wh=(320, 240))
    for name, frames in (("pan", (pan + pan[::-1])[:FRAMES]), ("hand", hand)):
        with VideoSink(clips / f"{name}.avi", fps=15.0) as sink:
            for f in frames:
                sink.write(f)
    COUNTS.update(photos={"items": PHOTOS, "photos": PHOTOS, "frames": 0},
                  videos={"items": 2, "photos": 0, "frames": 2 * FRAMES})
    return {"root": root, "photos": photos, "videos": clips}


@pytest.fixture(scope="module", params=["plain", "ray-1", "ray-2"])
def runner(request):
    """No Ray, or an embedded Ray with 1 or 2 CPUs for the tests of this group."""
    if request.param != "plain":
        ray.init(address="local", num_cpus=int(request.param[-1]), include_dashboard=False, object_store_memory=80 * 2**20,
                 log_to_driver=False, logging_level="ERROR")
    yield request.param
    if request.param != "plain":
        ray.shutdown()


def _batch_once(kind: str, source: Path, out: Path, how: str) -> float:
    """One whole batch; every input gets its manifest record (a picture the engine
    refuses is a failed record, and still counted: its work was done)."""
    mode = "crop" if kind == "photos" else "hints"
    if how == "plain":
        job = Job(out=str(out), mode=mode)
        items, _ = collect([source], out)
        recs = process_photos(job, items) if kind == "photos" else [process_video(job, i) for i in items]
    else:
        with contextlib.redirect_stderr(io.StringIO()):
            assert main(["batch", str(source), "--out", str(out), "--mode", mode]) in (0, 2)
        recs = [json.loads(line) for line in (out / MANIFEST).read_text().splitlines()]
    assert len(recs) == COUNTS[kind]["items"] and {r["status"] for r in recs} <= {"done", "failed"}
    FAILED[kind] = sum(r["status"] == "failed" for r in recs)
    return sum(r["timings_ms"]["total"] for r in recs) / 1e3  # the items' own time in their workers


@pytest.mark.parametrize("kind", ["photos", "videos"])
def test_bench_batch(benchmark, corpus, runner, kind):
    counter = itertools.count()
    times = SECONDS.setdefault((kind, runner), [])
    work = WORK.setdefault((kind, runner), [])

    def setup():
        return (kind, corpus[kind], corpus["root"] / f"out-{runner}-{kind}-{next(counter)}", runner), {}

    def run(*args):
        t0 = time.perf_counter()
        work.append(_batch_once(*args))
        times.append(time.perf_counter() - t0)

    if runner != "plain":
        run(*setup()[0])  # warm-up: the workers import the engine and build the saliency backend
        times.clear(), work.clear()
    benchmark.pedantic(run, setup=setup, rounds=3, iterations=1)
    med = float(np.median(times))
    benchmark.extra_info.update(seconds_p50=med, items=COUNTS[kind]["items"], failed=FAILED[kind],
                                photos_per_s=COUNTS[kind]["photos"] / med, frames_per_s=COUNTS[kind]["frames"] / med)


def test_bench_batch_summary():
    """The figures README quotes (printed with -s); nothing is timed here."""
    if len(SECONDS) < 6:
        pytest.skip("runs after the six benchmarks of this module")
    med = {k: float(np.median(v)) for k, v in SECONDS.items()}
    lines = []
    for kind, rate in (("photos", "photos/s"), ("videos", "frames/s")):
        n = COUNTS[kind]["photos"] or COUNTS[kind]["frames"]
        r = {how: n / med[(kind, how)] for how in ("plain", "ray-1", "ray-2")}
        items = COUNTS[kind]["items"]
        overhead = (med[(kind, "ray-1")] - med[(kind, "plain")]) / items * 1e3
        # the same run's wall time less the items' own time in the one worker: what Ray adds
        inside = float(np.median(np.subtract(SECONDS[(kind, "ray-1")], WORK[(kind, "ray-1")]))) / items * 1e3
        lines.append(f"{kind}: plain {r['plain']:.2f}, ray-1 {r['ray-1']:.2f}, ray-2 {r['ray-2']:.2f} {rate}; "
                     f"2 workers / 1 = {r['ray-2'] / r['ray-1']:.2f}; Ray's overhead per item: {overhead:.0f} ms "
                     f"(median ray-1 - median plain) / items, {inside:.0f} ms (ray-1's wall - its items' own "
                     f"time) / items; medians of 3 rounds")
    lines.append(f"(inputs the engine refused, still counted: {FAILED})")
    print("\n" + "\n".join(lines))
    assert all(v > 0 for v in med.values())
