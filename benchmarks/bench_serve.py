"""``recompose serve``: the round trip of one 640×480 frame through the WebSocket.

Run with::

    python -m pytest benchmarks/bench_serve.py --benchmark-enable -q \
        --benchmark-columns=median,mean,min,max,rounds

Each round sends one JPEG frame of the sample clip (``sample_frames/clips/pan.avi``
resized to 640×480, quality 80 as the page sends it) to an in-process server over a
real WebSocket on localhost and waits for its ``hints`` answer: the JSON, the
WebSocket, the decode and the engine, not the browser's encoding and drawing.
``extra_info`` has the p50 and p95 of the rounds and the server's own time per frame.

The figures the page itself measures (encode, send, engine, answer, draw) come from a
real browser::

    python benchmarks/bench_serve.py --saliency gbvs --seconds 60
    python benchmarks/bench_serve.py --saliency onnx --seconds 600 --json out/serve_soak_onnx.json

which runs ``recompose serve`` in a subprocess, opens the page in Debian's chromium
with the fake camera fed from the clip (tests/test_serve_browser.py's helpers), and
prints the page's round trip p50 and p95, the sustained frames per second and the
server's resident memory every ``--every`` seconds.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import struct
import sys
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
CLIP = REPO / "sample_frames" / "clips" / "pan.avi"


def clip_jpegs(size_wh=(640, 480), quality=80) -> list[bytes]:
    from adapters.video import read_frames

    with read_frames(CLIP) as reader:
        frames = [cv2.resize(f, size_wh, interpolation=cv2.INTER_AREA) for _, f in reader]
    return [cv2.imencode(".jpg", f, [cv2.IMWRITE_JPEG_QUALITY, quality])[1].tobytes() for f in frames]


class _Loop:
    """An asyncio loop on a thread of its own: the server runs there, the rounds wait on it."""

    def __init__(self) -> None:
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self.thread.start()

    def run(self, coro, timeout=60.0):
        return asyncio.run_coroutine_threadsafe(coro, self.loop).result(timeout)

    def close(self) -> None:
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(10)
        self.loop.close()


@pytest.mark.parametrize("saliency", ["gbvs", "onnx"])
def test_bench_serve_round_trip(benchmark, saliency):
    from aiohttp.test_utils import TestClient, TestServer

    from adapters.serve import KIND_FRAME, ServeSettings, make_app

    frames = clip_jpegs()
    settings = ServeSettings(argparse.Namespace(saliency=saliency, faces=True, mode="hints", width_scale=None))
    loop = _Loop()

    async def start():
        client = TestClient(TestServer(make_app(settings)))
        await client.start_server()
        return client, await client.ws_connect("/ws")

    client, ws = loop.run(start())
    served: list[float] = []
    walls: list[float] = []
    k = iter(range(10**9))

    async def one():
        i = next(k)
        await ws.send_bytes(struct.pack(">BI", KIND_FRAME, i) + frames[i % len(frames)])
        return json.loads((await ws.receive(timeout=30)).data)

    def step():
        t0 = time.perf_counter()
        msg = loop.run(one())
        walls.append((time.perf_counter() - t0) * 1e3)
        served.append(msg["server_ms"])
        return msg

    try:
        for _ in range(10):
            step()
        walls.clear()
        served.clear()
        msg = benchmark.pedantic(step, rounds=100, iterations=1)
        assert msg["type"] == "hints" and (msg["width"], msg["height"]) == (640, 480)
    finally:
        async def stop():
            await ws.close()
            await client.close()

        loop.run(stop())
        loop.close()
    benchmark.extra_info.update({"p50_ms": float(np.percentile(walls, 50)), "p95_ms": float(np.percentile(walls, 95)),
                                 "server_p50_ms": float(np.percentile(served, 50)),
                                 "server_p95_ms": float(np.percentile(served, 95))})


# ----------------------------------------------------------------------------------
# the page's own figures, in a real browser
# ----------------------------------------------------------------------------------
def _browser_helpers():
    """tests/test_serve_browser.py (its y4m writer, server and browser launch)."""
    import importlib.util

    tests = REPO / "tests"
    sys.path.insert(0, str(tests))  # it imports conftest by name, as pytest lets it
    spec = importlib.util.spec_from_file_location("_recompose_serve_browser", tests / "test_serve_browser.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def measure_in_browser(saliency: str, seconds: float, every: float, log=print) -> dict:
    """Stream the fake camera through the page for ``seconds``; the page's round trips,
    the frames per second and the server's memory (MiB) every ``every`` seconds."""
    import tempfile

    from playwright.sync_api import sync_playwright

    h = _browser_helpers()
    with tempfile.TemporaryDirectory() as tmp:
        y4m = Path(tmp) / "pan.y4m"
        h.write_y4m(CLIP, y4m)
        server = h.Server("--saliency", saliency)
        rtts, samples, last = [], [], 0
        try:
            with sync_playwright() as p:
                browser = h.launch(p, y4m)
                page = h.open_viewfinder(browser, server.url)
                t0 = time.perf_counter()
                while time.perf_counter() - t0 < seconds:
                    time.sleep(every)
                    new = page.evaluate(f"viewfinder.log.filter(e => e.id > {last}).map(e => [e.id, e.rtt])")
                    if new:
                        last = new[-1][0]
                        rtts += [r for _, r in new]
                    samples.append((round(time.perf_counter() - t0, 1), len(rtts), round(server.rss_mib(), 1)))
                    log(f"  {samples[-1][0]:6.1f} s  {samples[-1][1]:6d} frames  server RSS {samples[-1][2]:.1f} MiB")
                browser.close()
        finally:
            server.stop()
    t, n, rss = (np.array(v, float) for v in zip(*samples))
    return {"saliency": saliency, "size": [640, 480], "seconds": float(t[-1]), "frames": int(n[-1]),
            "fps": float(n[-1] / t[-1]), "rtt_ms_p50": float(np.percentile(rtts, 50)),
            "rtt_ms_p95": float(np.percentile(rtts, 95)), "rss_mib": rss.tolist(), "t_s": t.tolist(),
            "rss_growth_mib_after_first_sample": float(rss[-1] - rss[0])}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--saliency", default="gbvs")
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--every", type=float, default=10.0, help="seconds between samples (default 10)")
    ap.add_argument("--json", default=None, help="also write the figures here")
    args = ap.parse_args(argv)
    report = measure_in_browser(args.saliency, args.seconds, args.every)
    print(f"{args.saliency}: round trip as the page measures it p50 {report['rtt_ms_p50']:.1f} ms, "
          f"p95 {report['rtt_ms_p95']:.1f} ms; {report['fps']:.1f} fps sustained over {report['seconds']:.0f} s; "
          f"server RSS {report['rss_mib'][0]:.1f} -> {report['rss_mib'][-1]:.1f} MiB")
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
