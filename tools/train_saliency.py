"""Distil the project's GBVS into a tiny convolutional network and ship it as ONNX.

    pip install -e ".[train]"        # torch and onnx; never needed at run time
    python tools/train_saliency.py   # writes engine/saliency/models/recompose_tiny_saliency.onnx

No model hub is reachable, so the project makes its own model: the teacher is
``engine.saliency.GBVS`` and the student sees only what ``OnnxSaliency`` will
feed it (the frame resized to 128 x 96, BGR, normalised). Data:

* generated photographs (``engine.synthetic.make_scene``), each also once
  augmented;
* the pictures in ``sample_frames/``, many times augmented.

Augmentations are horizontal and vertical flips, random crops (area and
aspect), colour jitter (brightness, contrast, saturation, per-channel gain,
gamma), blur and noise. The GBVS target is computed on every augmented picture
itself, so no augmentation has to commute with GBVS.

Training runs on the CPU in a few minutes, seeded and deterministic for a
given ``--threads``. The network is written to ONNX by hand with
``onnx.helper`` (its few operators map one to one), checked against torch, and
evaluated end to end through ``OnnxSaliency`` against GBVS at the frame size
on generated scenes whose seeds were never trained on (and on any extra
held-out picture given with ``--holdout``).
"""

from __future__ import annotations

import argparse
import hashlib
import multiprocessing as mp
import sys
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from engine.saliency import GBVS  # noqa: E402
from engine.saliency.onnx import OnnxSaliency, resize_for_model, shipped_model_path  # noqa: E402
from engine.synthetic import make_scene  # noqa: E402

INPUT_WH = (128, 96)  # model input; a 4:3 frame at 1/5 of 640 x 480
OUTPUT_WH = (32, 24)  # model output: GBVS's own working lattice for 4:3 frames
TRAIN_SEED0 = 100_000  # generated training scenes use seeds TRAIN_SEED0 + i
HELDOUT_SEEDS = range(60)  # never trained on (tests/test_onnx_saliency.py uses 1000+)
SAMPLE_FRAMES = ROOT / "sample_frames"
DEFAULT_HOLDOUT = ROOT.parent / "shared" / "gbvs_reference" / "motorcycle_left.png"

_GBVS: GBVS | None = None


def _gbvs(frame: np.ndarray) -> np.ndarray:
    global _GBVS
    if _GBVS is None:
        _GBVS = GBVS(n_threads=1)  # one per worker process
    return _GBVS(frame)


# ---------------------------------------------------------------------------
# Data
# ---------------------------------------------------------------------------
def augment(frame: np.ndarray, rng: np.random.RandomState) -> np.ndarray:
    """A random crop, flip and colour change of ``frame`` (BGR uint8)."""
    H, W = frame.shape[:2]
    # crop: 35-100 % of the area, aspect between 1:2 and 2:1
    area = rng.uniform(0.35, 1.0) * H * W
    aspect = np.exp(rng.uniform(np.log(0.5), np.log(2.0)))
    cw = int(min(W, max(32, round(np.sqrt(area * aspect)))))
    ch = int(min(H, max(32, round(np.sqrt(area / aspect)))))
    x0, y0 = rng.randint(0, W - cw + 1), rng.randint(0, H - ch + 1)
    img = frame[y0:y0 + ch, x0:x0 + cw]
    if rng.rand() < 0.5:
        img = img[:, ::-1]
    if rng.rand() < 0.2:
        img = img[::-1]
    # output size: longer side 320-800 px, as frames arrive
    side = rng.uniform(320, 800)
    s = side / max(cw, ch)
    size = (max(16, round(cw * s)), max(16, round(ch * s)))
    img = cv2.resize(np.ascontiguousarray(img), size, interpolation=cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR)
    x = img.astype(np.float32) / 255.0
    # colour jitter
    grey = x.mean(axis=2, keepdims=True)
    x = grey + (x - grey) * rng.uniform(0.5, 1.5)  # saturation
    x = x * rng.uniform(0.85, 1.15, 3)[None, None, :]  # white balance
    x = (x - x.mean()) * rng.uniform(0.6, 1.4) + x.mean()  # contrast
    x = x * rng.uniform(0.7, 1.3)  # brightness
    x = np.clip(x, 0, 1) ** rng.uniform(0.7, 1.4)  # gamma
    if rng.rand() < 0.25:
        x = cv2.GaussianBlur(x, (0, 0), rng.uniform(0.5, 2.0))
    if rng.rand() < 0.3:
        x = x + rng.normal(0, rng.uniform(0.005, 0.04), x.shape).astype(np.float32)
    return np.clip(np.round(x * 255), 0, 255).astype(np.uint8)


def _sample(frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(model input as uint8 BGR, GBVS target at OUTPUT_WH)."""
    target = cv2.resize(_gbvs(frame), OUTPUT_WH, interpolation=cv2.INTER_AREA)
    return resize_for_model(frame, INPUT_WH), target.astype(np.float32)


def _scene_job(i: int):
    rng = np.random.RandomState(TRAIN_SEED0 + i)
    frame, _ = make_scene(rng)
    return [_sample(frame), _sample(augment(frame, rng))]


def _photo_job(args):
    path, k = args
    frame = cv2.imread(str(path), cv2.IMREAD_COLOR)
    rng = np.random.RandomState(int(hashlib.sha256(f"{path.name}:{k}".encode()).hexdigest()[:8], 16))
    return [_sample(frame if k == 0 else augment(frame, rng))]


def build_dataset(n_scenes: int, n_aug: int, photos: list[Path], workers: int):
    jobs_photo = [(p, k) for p in photos for k in range(n_aug)]
    with mp.get_context("fork").Pool(workers) as pool:
        parts = pool.map(_scene_job, range(n_scenes), chunksize=8)
        parts += pool.map(_photo_job, jobs_photo, chunksize=8)
    pairs = [s for part in parts for s in part]
    x = np.stack([p[0] for p in pairs])  # (N, h, w, 3) uint8
    y = np.stack([p[1] for p in pairs])[:, None]  # (N, 1, h, w) float32
    return x, y


# ---------------------------------------------------------------------------
# The network
# ---------------------------------------------------------------------------
# (name, in, out, stride, dilation) of the 3x3 convolutions, in graph order
ENCODER = [("c1", 3, 16, 2, 1), ("c2", 16, 24, 2, 1), ("c3", 24, 32, 2, 1), ("c4", 32, 32, 2, 1)]
CONTEXT = ("c5", 32, 32, 1, 2)
DECODER = [("d1", 32 + 32, 16, 1, 1), ("d2", 16 + 24, 16, 1, 1)]


def make_net():
    import torch
    import torch.nn.functional as F
    from torch import nn

    class TinySaliency(nn.Module):
        """Encoder to 1/16, dilated context plus a global term, two skip decoders, 1/4 output."""

        def __init__(self):
            super().__init__()
            layers = ENCODER + [CONTEXT] + DECODER
            conv = {n: nn.Conv2d(i, o, 3, stride=s, padding=d, dilation=d) for n, i, o, s, d in layers}
            self.convs = nn.ModuleDict(conv)
            self.glob = nn.Conv2d(32, 32, 1)  # global average -> added to the context layer
            self.head = nn.Conv2d(16, 1, 1)
            # a learned prior map on the output lattice (GBVS favours the centre)
            self.prior = nn.Parameter(torch.zeros(1, 1, OUTPUT_WH[1], OUTPUT_WH[0]))

        def forward(self, x):
            c = self.convs
            e1 = F.relu(c["c1"](x))
            e2 = F.relu(c["c2"](e1))
            e3 = F.relu(c["c3"](e2))
            e4 = F.relu(c["c4"](e3))
            g = self.glob(e4.mean(dim=(2, 3), keepdim=True))
            e5 = F.relu(c["c5"](e4) + g)
            u = F.interpolate(e5, size=e3.shape[2:], mode="bilinear", align_corners=False)
            d1 = F.relu(c["d1"](torch.cat([u, e3], 1)))
            u = F.interpolate(d1, size=e2.shape[2:], mode="bilinear", align_corners=False)
            d2 = F.relu(c["d2"](torch.cat([u, e2], 1)))
            return self.head(d2) + self.prior  # logits; sigmoid is applied by the backend

    return TinySaliency()


def export_onnx(net, mean, std, path: Path, extra_meta: dict[str, str]) -> bytes:
    """Write the network as an ONNX graph built node by node (opset 17)."""
    import onnx
    from onnx import TensorProto, helper

    sd = {k: v.detach().cpu().numpy().astype(np.float32) for k, v in net.state_dict().items()}
    w, h = INPUT_WH
    nodes, inits = _onnx_nodes(sd)
    graph = helper.make_graph(
        nodes, "recompose_tiny_saliency",
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, h, w])],
        [helper.make_tensor_value_info("saliency_logits", TensorProto.FLOAT, [1, 1, OUTPUT_WH[1], OUTPUT_WH[0]])],
        inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)],
                              producer_name="recompose tools/train_saliency.py")
    model.ir_version = 8  # readable by onnxruntime >= 1.14
    model.doc_string = ("Tiny saliency network distilled from recompose's GBVS. Input: BGR frame resized to "
                        f"{w}x{h}, (pixel/255 - mean)/std, NCHW. Output: logits at {OUTPUT_WH[0]}x{OUTPUT_WH[1]}.")
    meta = {
        "recompose.input_size": f"{w},{h}",
        "recompose.layout": "NCHW",
        "recompose.color": "BGR",
        "recompose.scale": "0-1",
        "recompose.mean": ",".join(f"{v:.4f}" for v in mean),
        "recompose.std": ",".join(f"{v:.4f}" for v in std),
        "recompose.activation": "sigmoid",
        "recompose.output": "0",
        **extra_meta,
    }
    helper.set_model_props(model, meta)
    onnx.checker.check_model(model, full_check=True)
    data = model.SerializeToString()
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return data


def _onnx_nodes(sd: dict[str, np.ndarray]) -> tuple[list, list]:
    """The graph's nodes and initialisers (from the state dict ``sd``), layer by layer in
    the order ``TinySaliency.forward`` runs them."""
    from onnx import helper, numpy_helper

    w, h = INPUT_WH
    inits, nodes = [], []

    def init(name, arr):
        inits.append(numpy_helper.from_array(np.ascontiguousarray(arr), name))
        return name

    def conv(name, x, out, stride, dil, k=3):
        pad = dil * (k // 2)
        nodes.append(helper.make_node(
            "Conv", [x, init(f"{name}.w", sd[f"{name}.weight"]), init(f"{name}.b", sd[f"{name}.bias"])], [out],
            kernel_shape=[k, k], strides=[stride, stride], dilations=[dil, dil], pads=[pad] * 4, name=name))
        return out

    def relu(x, out):
        nodes.append(helper.make_node("Relu", [x], [out]))
        return out

    def up(x, ref_hw, out):
        sizes = init(f"{out}.sizes", np.array([1, sd_ch[x], *ref_hw], np.int64))
        nodes.append(helper.make_node("Resize", [x, "", "", sizes], [out], mode="linear",
                                      coordinate_transformation_mode="half_pixel"))
        return out

    sd_ch = {}
    hw = {"image": (h, w)}
    x = "image"
    for n, _, o, s, d in ENCODER:
        x = relu(conv(f"convs.{n}", x, f"{n}_pre", s, d), n)
        hw[n] = tuple((v + 2 - 3) // s + 1 for v in hw[list(hw)[-1]])
        sd_ch[n] = o
    n, _, o, s, d = CONTEXT
    nodes.append(helper.make_node("GlobalAveragePool", ["c4"], ["gap"]))
    conv("glob", "gap", "glob", 1, 1, k=1)
    conv(f"convs.{n}", "c4", "c5_conv", s, d)
    nodes.append(helper.make_node("Add", ["c5_conv", "glob"], ["c5_pre"]))
    relu("c5_pre", "c5")
    sd_ch["c5"] = o
    prev = "c5"
    for (n, _, o, s, d), skip in zip(DECODER, ["c3", "c2"]):
        u = up(prev, hw[skip], f"{n}_up")
        nodes.append(helper.make_node("Concat", [u, skip], [f"{n}_cat"], axis=1))
        prev = relu(conv(f"convs.{n}", f"{n}_cat", f"{n}_pre", s, d), n)
        sd_ch[n] = o
    conv("head", prev, "head", 1, 1, k=1)
    nodes.append(helper.make_node("Add", ["head", init("prior", sd["prior"])], ["saliency_logits"]))
    return nodes, inits


# ---------------------------------------------------------------------------
# Training and evaluation
# ---------------------------------------------------------------------------
def pearson(a: np.ndarray, b: np.ndarray) -> float:
    a = a.ravel().astype(np.float64) - a.mean()
    b = b.ravel().astype(np.float64) - b.mean()
    den = np.sqrt((a * a).sum() * (b * b).sum())
    return float((a * b).sum() / den) if den > 0 else 0.0


def train(x_u8, y, mean, std, *, epochs, batch, lr, seed, log):
    import torch

    torch.manual_seed(seed)
    net = make_net()
    gain = torch.tensor(1.0 / (255.0 * std), dtype=torch.float32).view(1, 3, 1, 1)
    bias = torch.tensor(-mean / std, dtype=torch.float32).view(1, 3, 1, 1)
    X = torch.from_numpy(np.ascontiguousarray(x_u8.transpose(0, 3, 1, 2)))
    Y = torch.from_numpy(y)
    n = len(X)
    steps = epochs * ((n + batch - 1) // batch)
    opt = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=steps, pct_start=0.15)
    gen = torch.Generator().manual_seed(seed)
    t0 = time.perf_counter()
    for epoch in range(epochs):
        perm = torch.randperm(n, generator=gen)
        total = 0.0
        for i in range(0, n, batch):
            idx = perm[i:i + batch]
            xb = X[idx].float() * gain + bias
            yb = Y[idx]
            pred = torch.sigmoid(net(xb))
            mse = ((pred - yb) ** 2).mean()
            p = pred.flatten(1) - pred.flatten(1).mean(1, keepdim=True)
            t = yb.flatten(1) - yb.flatten(1).mean(1, keepdim=True)
            r = (p * t).sum(1) / (p.norm(dim=1) * t.norm(dim=1) + 1e-6)
            loss = mse + (1 - r).mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            total += float(loss.detach()) * len(idx)
        log(f"  epoch {epoch + 1:3d}/{epochs}  loss {total / n:.4f}  ({time.perf_counter() - t0:.0f} s)")
    return net.eval()


def check_export(net, path: Path, x_u8, mean, std) -> float:
    """Largest |logit difference| between torch and onnxruntime on a few training inputs."""
    import onnxruntime as ort
    import torch

    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    xb = x_u8[:8].transpose(0, 3, 1, 2).astype(np.float32) / 255.0
    xb = (xb - mean[None, :, None, None]) / std[None, :, None, None]
    with torch.no_grad():
        ref = net(torch.from_numpy(xb.astype(np.float32))).numpy()
    got = np.concatenate([sess.run(None, {"image": xb[i:i + 1].astype(np.float32)})[0] for i in range(len(xb))])
    return float(np.abs(ref - got).max())


def evaluate(path: Path, frames: list[np.ndarray]) -> np.ndarray:
    """Pearson r of OnnxSaliency(path) vs GBVS at each frame's own size."""
    backend = OnnxSaliency(path)
    return np.array([pearson(backend(f), _gbvs(f)) for f in frames])


def _parse_args(argv) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=shipped_model_path())
    ap.add_argument("--scenes", type=int, default=700, help="generated training scenes (each also augmented once)")
    ap.add_argument("--augment", type=int, default=160, help="augmented copies of each sample frame")
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--lr", type=float, default=4e-3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2, help="torch threads (results are reproducible per value)")
    ap.add_argument("--holdout", type=Path, action="append", default=None,
                    help="extra held-out picture(s) to report (default: the GBVS reference motorcycle, if present)")
    ap.add_argument("--exclude", action="append", default=[], help="sample frame file name(s) to leave out")
    return ap.parse_args(argv)


def main(argv=None) -> int:
    args = _parse_args(argv)

    import torch

    torch.set_num_threads(args.threads)
    torch.use_deterministic_algorithms(True)
    log = print
    t_start = time.perf_counter()

    photos = sorted(p for p in SAMPLE_FRAMES.glob("*.png") if p.name not in args.exclude)
    log(f"data: {args.scenes} generated scenes x2, {len(photos)} sample frames x{args.augment} "
        f"({', '.join(p.name for p in photos)})")
    x_u8, y = build_dataset(args.scenes, args.augment, photos, workers=2)
    log(f"  {len(x_u8)} samples, input {INPUT_WH}, target {OUTPUT_WH}, {time.perf_counter() - t_start:.0f} s")

    mean = x_u8.reshape(-1, 3).mean(0) / 255.0  # BGR order, as the model sees it
    std = x_u8.reshape(-1, 3).std(0) / 255.0
    mean, std = np.round(mean, 4), np.round(std, 4)  # as written to the metadata

    net = train(x_u8, y, mean, std, epochs=args.epochs, batch=args.batch, lr=args.lr, seed=args.seed, log=log)

    held = [make_scene(np.random.RandomState(s))[0] for s in HELDOUT_SEEDS]
    extra = args.holdout if args.holdout is not None else ([DEFAULT_HOLDOUT] if DEFAULT_HOLDOUT.exists() else [])
    extra = [p for p in extra if p.name not in {q.name for q in photos}]

    # write once to measure, then again with the measured numbers in the metadata
    export_onnx(net, mean, std, args.out, {})
    diff = check_export(net, args.out, x_u8, mean, std)
    r = evaluate(args.out, held)
    r_extra = evaluate(args.out, [cv2.imread(str(p), cv2.IMREAD_COLOR) for p in extra])
    r_seen = evaluate(args.out, [cv2.imread(str(p), cv2.IMREAD_COLOR) for p in photos])
    meta = {
        "training.teacher": "engine.saliency.GBVS",
        "training.data": f"{args.scenes} generated scenes x2, sample_frames x{args.augment}",
        "training.seed": str(args.seed),
        "training.heldout_pearson_mean": f"{r.mean():.3f}",
        "training.heldout_pearson_min": f"{r.min():.3f}",
    }
    data = export_onnx(net, mean, std, args.out, meta)
    n_params = sum(p.numel() for p in net.parameters())

    log(f"export: {args.out} ({len(data) / 1024:.0f} KiB, {n_params} parameters, sha256 "
        f"{hashlib.sha256(data).hexdigest()[:16]}), torch vs onnxruntime max |diff| {diff:.2e}")
    seeds = f"seeds {HELDOUT_SEEDS.start}-{HELDOUT_SEEDS.stop - 1}"
    log(f"held-out generated scenes ({len(r)}, {seeds}): Pearson r vs GBVS "
        f"mean {r.mean():.3f}  median {np.median(r):.3f}  10th pct {np.percentile(r, 10):.3f}  min {r.min():.3f}")
    for p, v in zip(extra, r_extra):
        log(f"held-out picture {p.name}: r = {v:.3f}")
    log("sample frames (trained on, augmented): " + ", ".join(f"{p.stem} {v:.3f}" for p, v in zip(photos, r_seen)))
    log(f"total {time.perf_counter() - t_start:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
