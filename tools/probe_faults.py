"""Every reproduction of issue 8, run as a new user would, with its result as a table.

    python tools/probe_faults.py [--only WORD] [--markdown]

Each case makes its input in a fresh temporary folder, runs ``recompose`` in a new
process (3 GiB address-space limit, 120 s timeout, no stdin), and reports: the exit
code, the first line of stderr, the seconds it took, whether any input file changed,
and whether a hidden ``.part`` temporary file was left behind. Interruption cases
start ``video`` or ``live``, wait until some frames are done, send the signal, and
count what was kept (frames in the video, whole lines in the JSONL).

Nothing here asserts: the permanent checks are ``tests/test_faults*.py``; this is the
table a person reads.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import resource
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
SAMPLES = REPO / "sample_frames"
MEMORY = 3 * 2**30


# --------------------------------------------------------------------------------------
# inputs
# --------------------------------------------------------------------------------------
def _pole_picture(x0=300, x1=340, size=(640, 480)) -> np.ndarray:
    W, H = size
    img = np.full((H, W, 3), 30, np.uint8)
    img[:, x0:x1] = 230
    return img


def _pole_clip(path: Path, n=30, *, x0=300, step=8) -> None:
    """A 40-px pole moving right over light blue sky and dark ground (class 2)."""
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 15, (640, 480))
    for k in range(n):
        img = np.zeros((480, 640, 3), np.uint8)
        img[:240] = (235, 206, 135)
        img[240:] = (40, 50, 45)
        img[:, x0 + step * k:x0 + step * k + 40] = 245
        w.write(img)
    w.release()


def _pan_clip(path: Path, picture: Path, n=30, size=(640, 480), seed=0) -> None:
    """A hand-held pan from left to right over a picture (:func:`engine.synthetic.pan_clip`)."""
    from engine.synthetic import pan_clip

    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 15, size)
    for frame in pan_clip(cv2.imread(str(picture)), n, frame_wh=size, seed=seed):
        out.write(frame)
    out.release()


def _long_clip(path: Path, n=400) -> None:
    src = cv2.VideoCapture(str(SAMPLES / "clips" / "pan.avi"))
    frames = []
    while True:
        ok, f = src.read()
        if not ok:
            break
        frames.append(cv2.resize(f, (320, 240)))
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 15, (320, 240))
    for k in range(n):
        w.write(frames[k % len(frames)] if (k // len(frames)) % 2 == 0 else frames[-1 - k % len(frames)])
    w.release()


def _zeroed_clip(path: Path) -> None:
    _long_clip(path, n=30)
    data = bytearray(path.read_bytes())
    mid = len(data) // 2
    data[mid:mid + 3 * len(data) // 30] = bytes(3 * len(data) // 30)
    path.write_bytes(bytes(data))


def _write_json(path: Path, obj) -> Path:
    path.write_text(obj if isinstance(obj, str) else json.dumps(obj))
    return path


def _boxes(n, seed=5):
    rng = np.random.RandomState(seed)
    out = []
    for _ in range(n):
        x, y = rng.uniform(0, 500), rng.uniform(0, 400)
        out.append({"bbox": [x, y, x + rng.uniform(10, 100), y + rng.uniform(10, 70)], "saliency": 0.5})
    return out


def _clone(master: Path, dst: Path) -> None:
    """A fresh copy of the inputs for one case (FIFOs made anew: copying one would hang)."""
    import shutil
    import stat

    for p in master.rglob("*"):
        q = dst / p.relative_to(master)
        mode = p.lstat().st_mode
        if stat.S_ISDIR(mode):
            q.mkdir(parents=True, exist_ok=True)
        elif stat.S_ISFIFO(mode):
            q.parent.mkdir(parents=True, exist_ok=True)
            os.mkfifo(q)
        else:
            q.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(p, q)


def setup(d: Path, photos: Path) -> None:
    """Every input file the cases below name."""
    rng = np.random.RandomState(0)
    a = cv2.imread(str(SAMPLES / "coffee.png"))
    a = cv2.resize(a, (320, 240))
    for name in ("a.png", "c.png"):
        cv2.imwrite(str(d / name), a)
    cv2.imwrite(str(d / "p640.png"), rng.randint(0, 256, (480, 640, 3)).astype(np.uint8))
    cv2.imwrite(str(d / "pole.png"), _pole_picture())
    (d / "d1").mkdir()
    (d / "d2").mkdir()
    cv2.imwrite(str(d / "d1" / "x.png"), a)
    cv2.imwrite(str(d / "d2" / "x.png"), a[:, ::-1])
    _setup_elements(d)
    _setup_pictures(d, a)
    _setup_media(d, photos, rng)


def _setup_elements(d: Path) -> None:
    """The elements files: good, degenerate, huge and malformed."""
    el = {"width": 640, "height": 480, "objects": [{"bbox": [300, 200, 360, 260], "saliency": 0.9}]}
    line = {"p0": [100, 240], "p1": [500, 250]}
    _write_json(d / "two_identical.json", {**el, "lines": [line, line]})
    _write_json(d / "fifty.json", {**el, "lines": [line] * 50})
    _write_json(d / "edge_line.json", {**el, "lines": [{"p0": [0, 0], "p1": [640, 0]}]})
    _write_json(d / "shared_end.json", {**el, "lines": [line, {"p0": [500, 250], "p1": [600, 100]}]})
    for k, eps in enumerate((1e-4, 1e-6, 1e-8)):
        _write_json(d / f"near_edge_{k}.json", {"width": 640, "height": 480,
                                                "lines": [{"p0": [eps, 200], "p1": [640 - eps, 260]}]})
    _write_json(d / "n400.json", {**el, "objects": _boxes(400)})
    _write_json(d / "n800.json", {**el, "objects": _boxes(800)})
    _write_json(d / "mask_bomb.json", {"width": 640, "height": 480, "objects": [
        {"mask": {"origin": [0, 0], "size": [30000, 30000], "rle": [0, 900000000]}}]})
    _write_json(d / "big_int.json", '{"width": 640, "height": 480, "objects": [{"bbox": [1, 2, 3, %s]}]}' % ("9" * 400))
    _write_json(d / "nested.json", "[" * 100000 + "]" * 100000)
    _write_json(d / "origin.json", {"width": 640, "height": 480, "objects": [
        {"mask": {"origin": [1e20, 0], "size": [2, 2], "rle": [0, 4]}}]})
    _write_json(d / "coord.json", '{"width": 640, "height": 480, "objects": [{"bbox": [1, 2, 3, 1e200]}]}')
    _write_json(d / "width.json", '{"width": 1e308, "height": 480, "objects": [{"bbox": [1, 2, 3, 4]}]}')
    _write_json(d / "bowtie.json", {"width": 640, "height": 480, "objects": [
        {"polygon": [[10, 10], [300, 300], [300, 10], [10, 320]]}]})
    _write_json(d / "good.json", el)


def _setup_pictures(d: Path, a: np.ndarray) -> None:
    """Pictures of every kind the reader meets: a decompression bomb, float and integer
    TIFFs (one with a NaN), a very wide one, several pages, an animation."""
    from engine.synthetic import png_declaring

    (d / "bomb.png").write_bytes(png_declaring(60000, 60000))
    base = a.astype(np.float32)
    cv2.imwrite(str(d / "f32.tif"), base)
    cv2.imwrite(str(d / "i16.tif"), base.astype(np.int16) - 100)
    cv2.imwrite(str(d / "i32.tif"), base.astype(np.int32))
    nan = base.copy()
    nan[5, 5, 0] = np.nan
    cv2.imwrite(str(d / "fnan.tif"), nan)
    cv2.imwrite(str(d / "f1.tif"), base[..., 0] / 255.0)
    cv2.imwrite(str(d / "wide.png"), np.full((20, 20000, 3), 90, np.uint8))
    cv2.imwritemulti(str(d / "pages.tif"), [a, a[::-1], a[:, ::-1]])
    anim = cv2.Animation()
    anim.frames, anim.durations = [a, a[::-1], a[:, ::-1]], [100, 100, 100]
    cv2.imwriteanimation(str(d / "anim.gif"), anim)


def _setup_media(d: Path, photos: Path, rng: np.random.RandomState) -> None:
    """Inputs that are not plain files (fifos, a folder), the clips, broken models, tiny and
    random pictures."""
    os.mkfifo(d / "fifo.png")
    os.mkfifo(d / "fifo.json")
    (d / "adir").mkdir()
    (d / "afile").write_text("x")
    _pole_clip(d / "pole.avi")
    _pan_clip(d / "seascape.avi", SAMPLES / "synthetic_seascape.png")
    lake = photos / "misty_lake.jpg"
    if lake.is_file():
        _pan_clip(d / "lake.avi", lake, n=60)
    _long_clip(d / "m.avi")
    _zeroed_clip(d / "zeroed.avi")
    w = cv2.VideoWriter(str(d / "empty.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 15, (64, 48))
    w.release()
    from engine.synthetic import broken_saliency_model

    for kind in ("fails", "nan"):
        (d / f"{kind}.onnx").write_bytes(broken_saliency_model(kind))
    for n, (h, w_) in (("tiny1.png", (1, 1)), ("tiny2.png", (1, 640))):
        cv2.imwrite(str(d / n), np.zeros((h, w_, 3), np.uint8) + 128)
    for k in range(4):
        img = rng.randint(0, 255, (rng.randint(20, 90), rng.randint(20, 90), 3)).astype(np.uint8)
        cv2.imwrite(str(d / f"rand{k}.png"), img)


# --------------------------------------------------------------------------------------
# running
# --------------------------------------------------------------------------------------
def _limits():
    os.umask(0o022)
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY, MEMORY))


def _env():
    env = {k: v for k, v in os.environ.items() if k != "RECOMPOSE_DEBUG"}
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _command(args: str) -> list[str]:
    import shlex

    return [sys.executable, "-m", "adapters.cli", *shlex.split(args)]


def _digests(d: Path) -> dict:
    out = {}
    for p in d.rglob("*"):
        if p.is_file() and not p.is_symlink():
            out[str(p.relative_to(d))] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


@dataclass
class Result:
    case: str
    command: str
    code: object
    seconds: float
    stderr: str
    changed: list
    leftovers: list
    kept: str = ""


def _frames_in(path: Path) -> int:
    cap = cv2.VideoCapture(str(path))
    n = 0
    while cap.read()[0]:
        n += 1
    return n


def run_case(case: str, args: str, d: Path, inputs: dict, *, signal_after: float | None = None,
             sig=signal.SIGINT, shell: str | None = None) -> Result:
    """Run one case; ``inputs`` are the digests of the files :func:`setup` made."""
    t0 = time.perf_counter()
    if shell is not None:
        p = subprocess.Popen(shell.replace("RECOMPOSE", " ".join(_command(""))), shell=True, cwd=d, env=_env(),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
                             preexec_fn=_limits, text=True)
    else:
        p = subprocess.Popen(_command(args), cwd=d, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             stdin=subprocess.DEVNULL, preexec_fn=_limits, text=True)
    try:
        if signal_after is not None:
            time.sleep(signal_after)
            p.send_signal(sig)
        out, err = p.communicate(timeout=120)
        code = p.returncode
        if code is not None and code < 0:
            code = f"killed by {signal.Signals(-code).name}"
    except subprocess.TimeoutExpired:
        p.kill()
        out, err = p.communicate()
        code = "hung (killed after 120 s)"
    secs = time.perf_counter() - t0
    after = _digests(d)
    changed = sorted(k for k, v in inputs.items() if after.get(k) != v)
    leftovers = sorted(str(q.relative_to(d)) for q in d.rglob(".*part*"))
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("note: the sound")]
    first = next((ln for ln in lines if "sound track" not in ln), "")
    return Result(case, shell or f"recompose {args}", code, secs, first[:160] + (" [+%d lines]" % (len(lines) - 1)
                                                                                 if len(lines) > 1 else ""),
                  changed, leftovers)


def _kept(d: Path, video: str | None, jsonl: str | None) -> str:
    parts = []
    if video:
        v = d / video
        parts.append(f"{video}: {_frames_in(v)} frames" if v.is_file() else f"{video}: none")
    if jsonl:
        j = d / jsonl
        if j.is_file():
            lines = j.read_text().splitlines()
            whole = sum(1 for ln in lines if ln.strip().startswith("{") and ln.strip().endswith("}"))
            frames = [json.loads(ln)["frame"] for ln in lines if ln.strip()]
            parts.append(f"{jsonl}: {whole} lines" + (f", frames {frames[0]}..{frames[-1]}" if frames else ""))
        else:
            parts.append(f"{jsonl}: none")
    return "; ".join(parts)


CASES = [
    # class, case, args, extra
    ("1 segfault", "pole.png --aspect 16:9 (x6)", "image pole.png --aspect 16:9 --out-dir o1", {"repeat": 6}),
    ("1 segfault", "two identical lines", "image p640.png --elements two_identical.json --out-dir o1", {}),
    ("1 segfault", "50 copies of one line", "image p640.png --elements fifty.json --out-dir o1", {}),
    ("1 segfault", "line along the frame edge", "image p640.png --elements edge_line.json --out-dir o1", {}),
    ("1 segfault", "two lines sharing an end", "image p640.png --elements shared_end.json --out-dir o1", {}),
    ("1 segfault", "random small pictures 1:1", "image rand0.png rand1.png rand2.png rand3.png --aspect 1:1 "
                                                "--out-dir o1", {}),
    ("1 segfault", "random small pictures 16:9", "image rand0.png rand1.png rand2.png rand3.png --aspect 16:9 "
                                                 "--out-dir o2", {}),
    ("2 singular", "pole clip, recompose mode", "video pole.avi -o pole_out.avi --mode recompose "
                                                "--jsonl pole.jsonl", {"kept": ("pole_out.avi", "pole.jsonl")}),
    ("2 singular", "seascape pan, recompose", "video seascape.avi -o sea_out.avi --mode recompose "
                                              "--jsonl sea.jsonl", {"kept": ("sea_out.avi", "sea.jsonl")}),
    ("2 singular", "misty lake pan, recompose", "video lake.avi -o lake_out.avi --mode recompose",
     {"kept": ("lake_out.avi", None), "needs": "lake.avi"}),
    ("2 singular", "line 1e-4 px from the edge", "image p640.png --elements near_edge_0.json --out-dir o3", {}),
    ("2 singular", "line 1e-6 px from the edge", "image p640.png --elements near_edge_1.json --out-dir o3", {}),
    ("2 singular", "line 1e-8 px from the edge", "image p640.png --elements near_edge_2.json --out-dir o3", {}),
    ("3 interrupt", "video, SIGINT", "video m.avi -o i1.avi --jsonl i1.jsonl --saliency spectral",
     {"signal": (signal.SIGINT, 4.0), "kept": ("i1.avi", "i1.jsonl")}),
    ("3 interrupt", "video, SIGTERM", "video m.avi -o i2.avi --jsonl i2.jsonl --saliency spectral",
     {"signal": (signal.SIGTERM, 4.0), "kept": ("i2.avi", "i2.jsonl")}),
    ("3 interrupt", "video, SIGHUP", "video m.avi -o i3.avi --jsonl i3.jsonl --saliency spectral",
     {"signal": (signal.SIGHUP, 4.0), "kept": ("i3.avi", "i3.jsonl")}),
    ("3 interrupt", "live, SIGINT", "live --source m.avi --out l1.avi --jsonl l1.jsonl --saliency spectral",
     {"signal": (signal.SIGINT, 4.0), "kept": ("l1.avi", "l1.jsonl")}),
    ("3 interrupt", "live, SIGTERM", "live --source m.avi --out l2.avi --jsonl l2.jsonl --saliency spectral",
     {"signal": (signal.SIGTERM, 4.0), "kept": ("l2.avi", "l2.jsonl")}),
    ("3 interrupt", "--jsonl - | head -1", None,
     {"shell": "RECOMPOSE video m.avi -o h.avi --jsonl - --saliency spectral | head -1 > /dev/null",
      "kept": ("h.avi", None)}),
    ("4 overwrite", "image a.png -o a.png", "image a.png -o a.png", {}),
    ("4 overwrite", "image c.png --json c.png", "image c.png --json c.png", {}),
    ("4 overwrite", "image a.png --mesh-out a.png", "image a.png --mesh-out a.png", {}),
    ("4 overwrite", "elements a.png --save-saliency .", "elements a.png --save-saliency .", {}),
    ("4 overwrite", "video m.avi -o m.avi", "video m.avi -o m.avi", {}),
    ("4 overwrite", "video m.avi --jsonl m.avi", "video m.avi -o v.avi --jsonl m.avi", {}),
    ("4 overwrite", "-o s.avi --jsonl s.avi", "video m.avi -o s.avi --jsonl s.avi", {}),
    ("4 overwrite", "d1/x.png d2/x.png --out-dir o", "image d1/x.png d2/x.png --out-dir o", {}),
    ("5 bombs", "400 overlapping boxes", "crop --elements n400.json", {}),
    ("5 bombs", "800 overlapping boxes", "crop --elements n800.json", {}),
    ("5 bombs", "mask [30000, 30000] in 123 bytes", "crop --elements mask_bomb.json", {}),
    ("5 bombs", "74-byte PNG declaring 60000x60000", "elements bomb.png a.png", {}),
    ("5 bombs", "a FIFO as input", "crop --elements fifo.json", {}),
    ("5 bombs", "a FIFO picture", "image fifo.png", {}),
    ("5 bombs", "/dev/zero", "elements /dev/zero", {}),
    ("6 internal", "float32 TIFF 0-255", "elements f32.tif", {}),
    ("6 internal", "int16 TIFF", "elements i16.tif", {}),
    ("6 internal", "int32 TIFF", "elements i32.tif", {}),
    ("6 internal", "float TIFF with NaN, then a good one", "elements fnan.tif a.png", {}),
    ("6 internal", "400-digit integer", "crop --elements big_int.json good.json", {}),
    ("6 internal", "100,000 nested [", "crop --elements nested.json good.json", {}),
    ("6 internal", "mask origin 1e20", "crop --elements origin.json good.json", {}),
    ("6 internal", "coordinate 1e200", "crop --elements coord.json good.json", {}),
    ("6 internal", "width 1e308", "crop --elements width.json good.json", {}),
    ("6 internal", "--aspect 1:1e9", "crop --elements good.json --aspect 1:1e9", {}),
    ("6 internal", "--aspect 1e-300:1", "crop --elements good.json --aspect 1e-300:1", {}),
    ("6 internal", "-o out.txt", "image a.png -o out.txt", {}),
    ("6 internal", "-o x.exr", "image a.png -o x.exr", {}),
    ("6 internal", "video -o adir/", "video m.avi -o adir/", {}),
    ("6 internal", "live --out x.txt", "live --source m.avi --out x.txt", {}),
    ("6 internal", "bench --frames 0", "bench --frames 0", {}),
    ("6 internal", "bench --frames -5", "bench --frames -5", {}),
    ("6 internal", "live --camera -1", "live --camera -1", {}),
    ("6 internal", "demo --out afile", "demo --out afile", {}),
    ("6 internal", "--json /dev/full", "image a.png --json /dev/full --out-dir o4", {}),
    ("6 internal", "unwritable --out-dir", "image a.png c.png --out-dir afile/o", {}),
    ("6 internal", "ONNX model fails at inference", "elements a.png c.png --saliency onnx:fails.onnx", {}),
    ("7 tiny frames", "1x1 then a normal frame (image)", "image tiny1.png a.png --out-dir o5", {}),
    ("7 tiny frames", "1x640 then a normal frame (image)", "image tiny2.png a.png --out-dir o5", {}),
    ("8 silent", "self-intersecting polygon", "crop --elements bowtie.json", {}),
    ("8 silent", "ONNX model outputs NaN", "elements a.png --saliency onnx:nan.onnx", {}),
    ("8 silent", "zeroed bytes mid-video", "video zeroed.avi -o z.avi --jsonl z.jsonl --saliency spectral",
     {"kept": ("z.avi", "z.jsonl")}),
    ("9 smaller", "20000x20 PNG", "elements wide.png", {}),
    ("9 smaller", "1-channel float TIFF", "elements f1.tif", {}),
    ("9 smaller", "0-frame video", "video empty.avi -o e.avi --jsonl e.jsonl", {"kept": ("e.avi", "e.jsonl")}),
    ("9 smaller", "--no-warp --mesh-out", "image a.png --no-warp --mesh-out m.json", {}),
    ("9 smaller", "animated GIF", "elements anim.gif", {}),
    ("9 smaller", "multi-page TIFF", "elements pages.tif", {}),
    ("9 smaller", "picture output mode (umask 022)", "image a.png --out-dir o6", {"mode": "o6/a_recomposed.png"}),
]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default=None, help="run only the cases whose class or name has this word")
    ap.add_argument("--markdown", action="store_true", help="print a Markdown table")
    ap.add_argument("--photos", type=Path, default=REPO.parent / "shared" / "photos",
                    help="the shared photographs (for the misty-lake pan)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="recompose-probe-") as tmp:
        master = Path(tmp) / "inputs"
        master.mkdir()
        setup(master, args.photos)
        inputs = _digests(master)
        rows = []
        for n, (klass, case, cmd, extra) in enumerate(CASES):
            if args.only and args.only.lower() not in f"{klass} {case}".lower():
                continue
            if extra.get("needs") and not (master / extra["needs"]).exists():
                continue
            d = Path(tmp) / f"case{n:02d}"  # every case on its own copy: no case sees another's damage
            _clone(master, d)
            sig = extra.get("signal")
            results = [run_case(case, cmd, d, inputs, signal_after=sig[1] if sig else None,
                                sig=sig[0] if sig else signal.SIGINT, shell=extra.get("shell"))
                       for _ in range(extra.get("repeat", 1))]
            r = results[0]
            if len(results) > 1:
                codes = [x.code for x in results]
                r.code = ", ".join(map(str, codes))
            if "kept" in extra:
                r.kept = _kept(d, *extra["kept"])
            if "mode" in extra and (d / extra["mode"]).is_file():
                r.kept = f"mode {oct((d / extra['mode']).stat().st_mode & 0o777)}"
            rows.append((klass, r))
            print(f"{klass:<14} {case:<38} exit {str(r.code):<10} {r.seconds:6.1f} s  {r.stderr[:90]}"
                  + (f"  kept: {r.kept}" if r.kept else "") + (f"  CHANGED: {r.changed}" if r.changed else "")
                  + (f"  LEFT: {r.leftovers}" if r.leftovers else ""), file=sys.stderr, flush=True)
        if args.markdown:
            print("| class | reproduction | command | exit | s | stderr (first line) | kept | input changed | "
                  "temp left |")
            print("|---|---|---|---|---|---|---|---|---|")
            for klass, r in rows:
                err, cmd, case = (t.replace("|", "\\|") for t in (r.stderr, r.command, r.case))
                print(f"| {klass} | {case} | `{cmd}` | {r.code} | {r.seconds:.1f} | {err} | {r.kept} | "
                      f"{'yes: ' + ', '.join(r.changed) if r.changed else 'no'} | "
                      f"{', '.join(r.leftovers) if r.leftovers else 'none'} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
