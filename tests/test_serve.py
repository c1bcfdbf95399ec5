"""``recompose serve`` at the server's level: the page, the WebSocket protocol, its limits
and faults, the token, TLS and the QR code (aiohttp's test client; a few runs of the
command itself in a subprocess). The browser test is tests/test_serve_browser.py."""

from __future__ import annotations

import argparse
import asyncio
import gc
import json
import re
import socket
import ssl
import struct
import subprocess
import sys
import time
import weakref

import cv2
import numpy as np
import pytest

from adapters.serve import (KIND_FRAME, KIND_PHOTO, WEB_DIR, ServeSettings, declared_size, fingerprint, make_app,
                            self_signed_context)
from conftest import REPO, sample_photo

SALIENCY = "spectral"  # the quickest backend: these tests are about the server, not the saliency


def jpeg(img, quality=85) -> bytes:
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
    assert ok
    return buf.tobytes()


def message(kind: int, pid: int, data: bytes) -> bytes:
    return struct.pack(">BI", kind, pid) + data


def settings(**kw) -> ServeSettings:
    args = argparse.Namespace(saliency=SALIENCY, faces=False, mode="hints", width_scale=None)
    logged: list[str] = []
    s = ServeSettings(args, log=logged.append, **kw)
    s.logged = logged
    return s


def run(coro):
    return asyncio.run(coro)


async def _client(s: ServeSettings):
    from aiohttp.test_utils import TestClient, TestServer

    client = TestClient(TestServer(make_app(s)))
    await client.start_server()
    return client


async def _receive_json(ws, timeout=30.0) -> dict:
    msg = await ws.receive(timeout=timeout)
    assert msg.type.name == "TEXT", msg
    return json.loads(msg.data)


@pytest.fixture(scope="module")
def frame640():
    return cv2.resize(sample_photo("coffee"), (640, 480), interpolation=cv2.INTER_AREA)


# ----------------------------------------------------------------------------------
# the page and nothing else
# ----------------------------------------------------------------------------------
def test_the_page_and_its_assets_are_served_from_the_package_and_need_nothing_online():
    async def go():
        client = await _client(settings())
        try:
            got = {}
            for path in ("/", "/viewfinder.js", "/style.css"):
                r = await client.get(path)
                got[path] = (r.status, r.content_type, await r.read())
            return got
        finally:
            await client.close()

    got = run(go())
    assert got["/"][:2] == (200, "text/html")
    assert got["/viewfinder.js"][:2] == (200, "text/javascript")
    assert got["/style.css"][:2] == (200, "text/css")
    assert got["/viewfinder.js"][2] == (WEB_DIR / "viewfinder.js").read_bytes()
    page = got["/"][2].decode()
    # no CDN, no framework: every src/href is the page's own (or a data: URL)
    refs = re.findall(r'(?:src|href)="([^"]*)"', page)
    assert refs and all(not re.match(r"[a-z]+://|//", r) or r.startswith("data:") for r in refs), refs
    assert "getUserMedia" in got["/viewfinder.js"][2].decode()


def _raw_get(port: int, path: str) -> tuple[int, bytes]:
    """A GET with the path sent exactly as written (no client normalises it)."""
    with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
        s.sendall(f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\r\n".encode())
        data = b""
        while chunk := s.recv(65536):
            data += chunk
    status = int(data.split(b" ", 2)[1])
    return status, data.split(b"\r\n\r\n", 1)[-1]


ESCAPES = ["/../serve.py", "/../../pyproject.toml", "/%2e%2e/%2e%2e/pyproject.toml", "/web/index.html",
           "/adapters/web/viewfinder.js", "/viewfinder.js/../../serve.py", "//etc/passwd", "/..%2fserve.py",
           "/static/../../README.md", "/index.html", "/serve.py", "/favicon.ico", "/style.css%00.py",
           "/%5c..%5cserve.py"]


def test_no_path_escapes_the_page_and_its_assets():
    secrets_on_disk = [(REPO / "adapters" / "serve.py").read_bytes()[:200], (REPO / "pyproject.toml").read_bytes()[:60],
                       b"root:"]

    async def go():
        client = await _client(settings())
        try:
            port = client.server.port
            loop = asyncio.get_running_loop()
            return [(p, *(await loop.run_in_executor(None, _raw_get, port, p))) for p in ESCAPES]
        finally:
            await client.close()

    for path, status, body in run(go()):
        assert status in (400, 403, 404), (path, status)
        assert not any(s in body for s in secrets_on_disk), path


# ----------------------------------------------------------------------------------
# the token
# ----------------------------------------------------------------------------------
def test_a_token_guards_the_page_its_assets_and_the_websocket():
    token = "s3cret-token_42"

    async def go():
        client = await _client(settings(token=token))
        try:
            out = {}
            for path in ("/", "/?token=wrong-token", f"/?token={token}", "/viewfinder.js", f"/style.css?token={token}"):
                r = await client.get(path)
                out[path] = (r.status, await r.text())
            upgrade = {"Connection": "Upgrade", "Upgrade": "websocket", "Sec-WebSocket-Version": "13",
                       "Sec-WebSocket-Key": "x3JJHMbDL1EzLkh9GBhXDw=="}
            r = await client.get("/ws", headers=upgrade)
            out["ws"] = r.status
            ws = await client.ws_connect(f"/ws?token={token}")
            await ws.send_str(json.dumps({"type": "ping", "t": 7}))
            out["pong"] = await _receive_json(ws)
            await ws.close()
            return out
        finally:
            await client.close()

    out = run(go())
    assert out["/"][0] == 403 and "token" in out["/"][1]
    assert out["/?token=wrong-token"][0] == 403
    assert out["/viewfinder.js"][0] == 403
    assert out[f"/style.css?token={token}"][0] == 200
    status, page = out[f"/?token={token}"]
    assert status == 200
    # the page asks for its assets with the token
    assert f'src="viewfinder.js?token={token}"' in page and f'href="style.css?token={token}"' in page
    assert out["ws"] == 403
    assert out["pong"] == {"type": "pong", "t": 7}


def test_a_websocket_from_another_sites_page_is_refused():
    async def go():
        client = await _client(settings())
        try:
            from aiohttp import WSServerHandshakeError

            with pytest.raises(WSServerHandshakeError) as e:
                await client.ws_connect("/ws", headers={"Origin": "http://evil.example"})
            ws = await client.ws_connect("/ws", headers={"Origin": f"http://127.0.0.1:{client.server.port}"})
            await ws.close()
            return e.value.status
        finally:
            await client.close()

    assert run(go()) == 403


# ----------------------------------------------------------------------------------
# frames, photos, and what goes wrong
# ----------------------------------------------------------------------------------
def test_a_frame_gets_the_hint_a_stream_engine_of_its_own_gives(frame640):
    from adapters.stream_cli import make_engine

    data = jpeg(frame640)
    decoded = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    s = settings()

    async def go():
        client = await _client(s)
        try:
            ws = await client.ws_connect("/ws")
            answers = []
            for pid in (11, 12, 13):
                await ws.send_bytes(message(KIND_FRAME, pid, data))
                answers.append(await _receive_json(ws))
            await ws.close()
            return answers
        finally:
            await client.close()

    answers = run(go())
    # the same frames through an engine made here, the way `recompose live` makes one
    engine = make_engine(s.engine_args, pytest.fail)
    expected = [engine.update(decoded).hint for _ in range(3)]
    for pid, a, hint in zip((11, 12, 13), answers, expected):
        assert a["type"] == "hints" and a["id"] == pid and (a["width"], a["height"]) == (640, 480)
        assert a["frame"]["schema"] == 1 and a["dropped"] == 0
        got = a["frame"]["hint"]
        assert (got["state"], got["text"]) == (hint.state, hint.text)
        if hint.target is not None:
            assert got["target"]["x"] == pytest.approx(hint.target.x, abs=1e-6)
            assert got["target"]["w"] == pytest.approx(hint.target.w, abs=1e-6)
    assert [a["frame"]["frame"] for a in answers] == [0, 1, 2]  # one engine, kept across the frames


def _png_header(w: int, h: int) -> bytes:
    return b"\x89PNG\r\n\x1a\n" + struct.pack(">I", 13) + b"IHDR" + struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0) + \
        b"\0" * 40


def test_each_bad_message_gets_an_error_and_the_connection_goes_on(frame640):
    good = jpeg(frame640)
    rng = np.random.RandomState(2376609660)
    s = settings(max_frame_bytes=200_000, max_photo_bytes=400_000)
    bad = [
        ("text", "{not json", "bad_json", None),
        ("text", json.dumps({"type": "explode"}), "bad_message", None),
        ("text", json.dumps([1, 2]), "bad_message", None),
        ("bytes", b"\x46\x00", "bad_message", None),
        ("bytes", b"Zxxxxjunk", "bad_message", None),
        ("bytes", message(KIND_FRAME, 1, b"\xff\xd8\xff" + rng.bytes(300_000)), "too_large", 1),
        ("bytes", message(KIND_FRAME, 2, b"GIF89a" + rng.bytes(500)), "not_image", 2),
        ("bytes", message(KIND_FRAME, 3, good[:len(good) // 3]), "not_image", 3),  # truncated
        ("bytes", message(KIND_FRAME, 4, _png_header(60000, 60000)), "too_large", 4),  # declares 3.6 Gpx
        ("bytes", message(KIND_PHOTO, 5, b"%PDF-1.4 hello"), "not_image", 5),
    ]

    async def go():
        client = await _client(s)
        try:
            ws = await client.ws_connect("/ws")
            replies = []
            for how, payload, _, _ in bad:
                await (ws.send_str(payload) if how == "text" else ws.send_bytes(payload))
                replies.append(await _receive_json(ws))
            await ws.send_bytes(message(KIND_FRAME, 99, good))
            last = await _receive_json(ws)
            await ws.close()
            return replies, last
        finally:
            await client.close()

    replies, last = run(go())
    for (_, _, code, pid), r in zip(bad, replies):
        assert r["type"] == "error" and r["code"] == code and r["id"] == pid, r
        assert r["message"]
    assert last["type"] == "hints" and last["id"] == 99


def test_a_message_over_the_hard_limit_closes_only_that_connection(frame640):
    s = settings(max_frame_bytes=100_000, max_photo_bytes=100_000)  # the hard limit: 200 kB

    async def go():
        client = await _client(s)
        try:
            ws = await client.ws_connect("/ws", max_msg_size=0)
            await ws.send_bytes(message(KIND_FRAME, 1, b"\xff\xd8\xff" + b"\0" * 300_000))
            closed = await ws.receive(timeout=10)
            ws2 = await client.ws_connect("/ws")
            await ws2.send_bytes(message(KIND_FRAME, 2, jpeg(frame640)))
            ok = await _receive_json(ws2)
            await ws2.close()
            return closed, ok
        finally:
            await client.close()

    closed, ok = run(go())
    assert closed.type.name in ("CLOSE", "CLOSED") and closed.data == 1009
    assert ok["type"] == "hints" and ok["id"] == 2


def test_the_newest_frame_wins_when_a_client_sends_too_fast(frame640):
    frames = [jpeg(np.roll(frame640, 8 * k, axis=1)) for k in range(6)]

    async def go():
        client = await _client(settings())
        try:
            ws = await client.ws_connect("/ws")
            for pid, data in enumerate(frames, 1):
                await ws.send_bytes(message(KIND_FRAME, pid, data))
            answers = []
            while not answers or answers[-1]["id"] != len(frames):
                answers.append(await _receive_json(ws))
            await ws.send_str(json.dumps({"type": "ping"}))
            after = await _receive_json(ws)  # nothing else was queued behind the last answer
            await ws.close()
            return answers, after
        finally:
            await client.close()

    answers, after = run(go())
    ids = [a["id"] for a in answers]
    assert ids == sorted(ids) and ids[-1] == 6 and len(ids) < 6
    assert answers[-1]["dropped"] == 6 - len(ids)
    assert after["type"] == "pong"


def test_max_clients_refuses_the_next_viewer_clearly_and_a_leaving_one_frees_its_place(frame640):
    s = settings(max_clients=1)

    async def go():
        client = await _client(s)
        try:
            first = await client.ws_connect("/ws")
            second = await client.ws_connect("/ws")
            refused = await _receive_json(second)
            closed = await second.receive(timeout=10)
            await first.close()
            for _ in range(100):
                if s.clients == 0:
                    break
                await asyncio.sleep(0.02)
            third = await client.ws_connect("/ws")
            await third.send_bytes(message(KIND_FRAME, 5, jpeg(frame640)))
            ok = await _receive_json(third)
            await third.close()
            return refused, closed, ok
        finally:
            await client.close()

    refused, closed, ok = run(go())
    assert refused["type"] == "error" and refused["code"] == "busy"
    assert "--max-clients 1" in refused["message"]
    assert closed.data == 1013
    assert ok["type"] == "hints"
    assert any("refused a viewer" in line for line in s.logged)


def test_a_client_that_vanishes_frees_its_engine(frame640):
    s = settings()

    async def go():
        client = await _client(s)
        try:
            ws = await client.ws_connect("/ws")
            await ws.send_bytes(message(KIND_FRAME, 1, jpeg(frame640)))
            await _receive_json(ws)
            (session,) = s.sessions
            engine_ref = weakref.ref(session.engine)
            thread_name = session.executor._thread_name_prefix
            del session
            # gone without a closing handshake: the TCP connection is cut
            ws._response.connection.transport.abort()
            for _ in range(200):
                if s.clients == 0:
                    break
                await asyncio.sleep(0.02)
            return engine_ref, thread_name
        finally:
            await client.close()

    engine_ref, thread_name = run(go())
    assert s.clients == 0 and not s.sessions
    for _ in range(50):
        gc.collect()
        if engine_ref() is None:
            break
        time.sleep(0.05)
    assert engine_ref() is None
    import threading

    assert not [t for t in threading.enumerate() if t.name.startswith(thread_name)]


def test_a_photo_is_recomposed_by_the_chain_of_recompose_image(tmp_path):
    from adapters.cli import main

    photo = sample_photo("rocket")
    data = jpeg(photo, quality=95)
    decoded = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)

    async def go():
        client = await _client(settings())
        try:
            ws = await client.ws_connect("/ws", max_msg_size=0)
            await ws.send_bytes(message(KIND_PHOTO, 77, data))
            meta = await _receive_json(ws, timeout=60)
            picture = await ws.receive(timeout=60)
            await ws.close()
            return meta, picture.data
        finally:
            await client.close()

    meta, picture = run(go())
    assert meta["type"] == "photo" and meta["id"] == 77
    assert picture[0] == KIND_PHOTO and struct.unpack(">I", picture[1:5])[0] == 77
    out = cv2.imdecode(np.frombuffer(picture[5:], np.uint8), cv2.IMREAD_COLOR)
    assert out.shape[:2] == decoded.shape[:2] == (meta["height"], meta["width"])
    assert meta["input"] == [decoded.shape[1], decoded.shape[0]]
    # the same picture through `recompose image`
    cv2.imwrite(str(tmp_path / "still.png"), decoded)
    code = main(["image", str(tmp_path / "still.png"), "-o", str(tmp_path / "r.png"), "--json",
                 str(tmp_path / "r.jsonl"), "--saliency", SALIENCY, "--no-faces"])
    assert code == 0
    rec = json.loads((tmp_path / "r.jsonl").read_text())
    for k in ("x", "y", "w", "h"):
        assert meta["image"]["crop"][k] == pytest.approx(rec["crop"][k], abs=1e-6)
    assert (meta["image"]["warp"] or {}).get("fallback") == (rec["warp"] or {}).get("fallback")
    expected = cv2.imread(str(tmp_path / "r.png"))
    assert np.abs(out.astype(int) - expected.astype(int)).mean() < 3.0  # JPEG against PNG of one picture


@pytest.mark.parametrize("encode, size", [(".png", (37, 21)), (".jpg", (640, 480)), (".jpg", (1, 3)),
                                          (".webp", (300, 200)), (".png", (4096, 2))])
def test_the_declared_size_is_read_from_the_header(encode, size):
    w, h = size
    img = np.random.RandomState(w * 7 + h).randint(0, 255, (h, w, 3)).astype(np.uint8)
    ok, buf = cv2.imencode(encode, img)
    assert ok
    assert declared_size(buf.tobytes()) == size
    assert declared_size(buf.tobytes()[:5]) is None


# ----------------------------------------------------------------------------------
# the command: URL, token, QR code, TLS
# ----------------------------------------------------------------------------------
class Served:
    """``recompose serve ...`` in a subprocess, stopped at the end; ``lines``: what it
    printed on stdout up to its "Ctrl-C" line."""

    def __init__(self, *argv: str) -> None:
        self.proc = subprocess.Popen([sys.executable, "-m", "adapters.cli", "serve", "--port", "0",
                                      "--saliency", SALIENCY, *argv], cwd=REPO, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True)
        self.lines = []
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))
            if "Ctrl-C" in line:
                break
        assert self.lines and self.lines[0].startswith("recompose serve: open "), self.lines
        self.url = self.lines[0].split("open ", 1)[1]
        self.port = int(re.search(r":(\d+)/", self.url).group(1))

    def stop(self) -> str:
        self.proc.terminate()
        _, errs = self.proc.communicate(timeout=20)
        return errs


def _qr_text(lines: list[str]) -> str:
    """Decode the QR code drawn with half blocks in the terminal, with OpenCV."""
    rows = []
    for line in lines:
        if line and set(line) <= set(" ▀▄█"):
            top = [c in "█▀" for c in line]
            bottom = [c in "█▄" for c in line]
            rows += [top, bottom]
    assert rows, "no QR code was printed"
    # segno draws the light modules (for a dark terminal): light = drawn
    light = np.array(rows, bool)
    img = np.where(light, 255, 0).astype(np.uint8)
    img = np.pad(img, 4, constant_values=255)
    img = cv2.resize(img, None, fx=8, fy=8, interpolation=cv2.INTER_NEAREST)
    text, _, _ = cv2.QRCodeDetector().detectAndDecode(img)
    return text


@pytest.mark.slow  # runs the command in a subprocess
def test_a_host_that_is_not_loopback_needs_the_token_in_the_printed_url_and_its_qr_code():
    import urllib.error
    import urllib.request

    served = Served("--host", "0.0.0.0")
    try:
        m = re.search(r"\?token=([A-Za-z0-9_-]+)$", served.url)
        assert m and len(m.group(1)) >= 16, served.url
        assert _qr_text(served.lines) == served.url
        base = f"http://127.0.0.1:{served.port}/"
        with pytest.raises(urllib.error.HTTPError) as e:
            urllib.request.urlopen(base, timeout=10)
        assert e.value.code == 403
        e.value.close()
        with urllib.request.urlopen(f"{base}?token={m.group(1)}", timeout=10) as r:
            assert r.status == 200 and b"viewfinder.js" in r.read()
    finally:
        errs = served.stop()
    assert "stopped" in errs and "Traceback" not in errs


@pytest.mark.slow  # runs the command in a subprocess
def test_a_stopped_server_closes_its_viewers_and_ends():
    async def viewer(port):
        import aiohttp

        async with aiohttp.ClientSession() as http:
            async with http.ws_connect(f"http://127.0.0.1:{port}/ws") as ws:
                await ws.send_str(json.dumps({"type": "ping"}))
                assert (await _receive_json(ws))["type"] == "pong"
                served.proc.terminate()
                msg = await ws.receive(timeout=20)
                return msg.type.name, msg.data

    served = Served("--no-qr")
    try:
        kind, code = run(viewer(served.port))
        _, errs = served.proc.communicate(timeout=20)
    finally:
        if served.proc.poll() is None:
            served.proc.kill()
            served.proc.communicate()
    assert (kind, code) == ("CLOSE", 1001)
    assert served.proc.returncode == 0 and "viewer 1 left" in errs and "stopped after 1 viewer" in errs


@pytest.mark.slow  # runs the command in a subprocess
def test_self_signed_prints_the_fingerprint_of_the_certificate_it_serves():
    served = Served("--self-signed", "--no-qr")
    try:
        assert served.url.startswith("https://127.0.0.1:")
        printed = next(l for l in served.lines if "fingerprint" in l).split(": ", 1)[1]
        ctx = ssl.create_default_context()
        ctx.check_hostname, ctx.verify_mode = False, ssl.CERT_NONE
        with socket.create_connection(("127.0.0.1", served.port), timeout=10) as raw:
            with ctx.wrap_socket(raw, server_hostname="127.0.0.1") as tls:
                der = tls.getpeercert(binary_form=True)
                tls.sendall(b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n")
                head = tls.recv(64)
    finally:
        served.stop()
    import hashlib

    assert printed == ":".join(f"{b:02X}" for b in hashlib.sha256(der).digest())
    assert head.startswith(b"HTTP/1.1 200")


def test_the_self_signed_certificate_names_the_host_and_loopback():
    from cryptography import x509

    _, der = self_signed_context("192.168.7.9")
    cert = x509.load_der_x509_certificate(der)
    san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    ips = {str(i) for i in san.get_values_for_type(x509.IPAddress)}
    assert {"127.0.0.1", "192.168.7.9"} <= ips
    assert "localhost" in san.get_values_for_type(x509.DNSName)
    assert fingerprint(der).count(":") == 31


@pytest.mark.slow  # runs the command in a subprocess
def test_tls_cert_and_key_serve_that_certificate(tmp_path):
    import datetime
    import hashlib

    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "mine")])
    now = datetime.datetime.now(datetime.timezone.utc)
    cert = (x509.CertificateBuilder().subject_name(name).issuer_name(name).public_key(key.public_key())
            .serial_number(7).not_valid_before(now).not_valid_after(now + datetime.timedelta(days=1))
            .sign(key, hashes.SHA256()))
    (tmp_path / "c.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    (tmp_path / "k.pem").write_bytes(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                                       serialization.NoEncryption()))
    served = Served("--tls-cert", str(tmp_path / "c.pem"), "--tls-key", str(tmp_path / "k.pem"), "--no-qr")
    try:
        printed = next(l for l in served.lines if "fingerprint" in l).split(": ", 1)[1]
    finally:
        served.stop()
    der = cert.public_bytes(serialization.Encoding.DER)
    assert served.url.startswith("https://")
    assert printed == ":".join(f"{b:02X}" for b in hashlib.sha256(der).digest())


def test_frames_go_uncompressed_even_when_the_client_offers_deflate():
    async def go():
        client = await _client(settings())
        try:
            ws = await client.ws_connect("/ws", compress=15)  # offers permessage-deflate
            offered = ws._response.headers.get("Sec-WebSocket-Extensions")
            compress = ws.compress
            await ws.close()
            return offered, compress
        finally:
            await client.close()

    offered, compress = run(go())
    assert offered is None and compress == 0


@pytest.mark.parametrize("argv, says", [
    (["--tls-cert", "nope.pem"], "--tls-cert and --tls-key go together"),
    (["--tls-cert", "nope.pem", "--tls-key", "nope.key"], "--tls-cert nope.pem --tls-key nope.key: cannot be used"),
    (["--token", "short"], "--token must be"),
    (["--saliency", "onnx:/no/such/model.onnx"], "--saliency onnx:/no/such/model.onnx"),
    (["--port", "70000"], "port number"),
    (["--max-clients", "0"], "number of viewers"),
    (["--self-signed", "--tls-cert", "a.pem", "--tls-key", "b.pem"], "not allowed with"),
])
def test_bad_options_are_one_line_and_exit_2(argv, says, capsys):
    from adapters.cli import main

    try:
        code = main(["serve", "--port", "0", *argv])
    except SystemExit as e:  # argparse's usage errors
        code = e.code
    err = capsys.readouterr().err
    assert code == 2
    assert says in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err


@pytest.mark.slow  # runs the command in a subprocess
def test_a_port_in_use_is_one_line_and_exit_2():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        r = subprocess.run([sys.executable, "-m", "adapters.cli", "serve", "--port", str(port), "--saliency",
                            SALIENCY], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and f"cannot listen on 127.0.0.1:{port}" in r.stderr, r
