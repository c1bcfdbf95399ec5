"""``recompose serve``: the viewfinder in a phone's browser (issue 13).

One page (``adapters/web/``: ``index.html``, ``viewfinder.js``, ``style.css``; no
framework, no CDN, works offline) and one WebSocket, ``/ws``, served by aiohttp. The
page opens the camera, sends frames downscaled to about 640 px as JPEG, and draws what
comes back over the preview: the coach's hint of :class:`engine.stream.StreamEngine`
(the target window, the thirds grid, the level, the text, "looks good"). A photo is
recomposed by the whole chain of ``recompose image`` (:class:`engine.pipeline.Recomposer`:
detect, crop, warp, render) and sent back as a picture. The messages are described in
``docs/schema.md`` ("The viewfinder's WebSocket").

Rules the server keeps:

- one :class:`~engine.stream.StreamEngine` per connection, worked on one thread of its
  own; at most ``--max-clients`` connections (the others get a ``busy`` error and are
  closed with code 1013, "try again later");
- the newest frame wins: the page sends a frame only when the answer to the last one
  is back, and should a client send more, a frame still waiting is replaced by the
  newer one (counted in ``dropped``): no queue grows;
- a frame over :data:`MAX_FRAME_BYTES` (a photo over :data:`MAX_PHOTO_BYTES`), a
  payload that is not a JPEG, PNG or WebP picture, a picture declaring too many pixels,
  bad JSON and unknown messages each get an ``error`` message on that connection, and
  the connection goes on; a message over twice the photo limit closes that connection
  (1009), and the server goes on;
- a client that goes away frees its engine (its thread ends after the frame in hand);
- nothing is served but the page and its two assets, read once at the start: no
  request path reaches the file system;
- a token (``?token=``) is required whenever the host is not loopback (one is made up
  when ``--token`` is not given) and whenever ``--token`` is given; a WebSocket whose
  ``Origin`` is another site's is refused;
- browsers open the camera only on https or on localhost: ``--self-signed`` makes a
  certificate at the start (with ``cryptography``) and prints its SHA-256 fingerprint,
  or ``--tls-cert``/``--tls-key`` use yours. The URL to open, token included, is
  printed, with a QR code of it (``segno``).
"""

from __future__ import annotations

import argparse
import asyncio
import hmac
import html
import ipaddress
import json
import re
import secrets
import signal
import socket
import struct
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import quote, urlsplit

from ._common import EXIT_BAD_INPUT, EXIT_OK, UsageError, add_detect_options, command, err, int_at_least
from .files import json_line

__all__ = ["MAX_FRAME_BYTES", "MAX_PHOTO_BYTES", "MAX_FRAME_PIXELS", "MAX_PHOTO_PIXELS", "KIND_FRAME", "KIND_PHOTO",
           "WEB_DIR", "ServeSettings", "make_app", "declared_size", "self_signed_context", "fingerprint",
           "cmd_serve", "add_parser"]

#: The largest streamed frame the server takes, in bytes (a 640 px JPEG is ~30-80 KiB).
MAX_FRAME_BYTES = 2 * 2**20
#: The largest photo, in bytes.
MAX_PHOTO_BYTES = 16 * 2**20
#: The most pixels a streamed frame may declare (2560 x 1440).
MAX_FRAME_PIXELS = 2560 * 1440
#: The most pixels a photo may declare (24 megapixels).
MAX_PHOTO_PIXELS = 24 * 10**6
#: The first byte of a binary message: a streamed frame ("F") or a photo ("P").
KIND_FRAME, KIND_PHOTO = 0x46, 0x50
_HEADER = struct.Struct(">BI")  # kind, then the client's id of the picture (uint32, big-endian)
#: The page and its assets: the only things served.
WEB_DIR = Path(__file__).with_name("web")
_ASSETS = {"/": ("index.html", "text/html"), "/viewfinder.js": ("viewfinder.js", "text/javascript"),
           "/style.css": ("style.css", "text/css")}
_TOKEN_RE = re.compile(r"[A-Za-z0-9_-]{8,128}")
_PHOTO_QUALITY = 92  # the recomposed photo's JPEG quality


@dataclass
class ServeSettings:
    """What one server is set to; what :func:`make_app` serves.

    Attributes
    ----------
    engine_args : argparse.Namespace
        ``saliency``, ``faces`` (and ``mode``, set to ``'hints'``): what
        :func:`adapters.stream_cli.make_engine` builds each connection's engine from.
    token : str or None
        Required on the page and the WebSocket when set.
    max_clients : int
        Connections served at once.
    max_frame_bytes, max_photo_bytes : int
        Limits of the pictures a client sends.
    clients, served : int
        Viewers connected now; viewers served since the start.
    sessions : set
        The connections open now (each holds its engine).
    log : callable, optional
        Where the server's lines go (default: one line on stderr, :func:`err`).
    """

    engine_args: argparse.Namespace
    token: str | None = None
    max_clients: int = 4
    max_frame_bytes: int = MAX_FRAME_BYTES
    max_photo_bytes: int = MAX_PHOTO_BYTES
    clients: int = 0
    served: int = 0
    sessions: set = field(default_factory=set)
    log: object = None

    def say(self, message: str) -> None:
        """One line on stderr (through ``log`` when set)."""
        (self.log or err)(message)


# ----------------------------------------------------------------------------------
# pictures from the client
# ----------------------------------------------------------------------------------
def declared_size(data: bytes) -> tuple[int, int] | None:
    """The ``(width, height)`` a JPEG, PNG or WebP file declares in its header, before
    anything is decoded; None when ``data`` is none of these (or its header is cut).

    Examples
    --------
    >>> import cv2, numpy as np
    >>> ok, buf = cv2.imencode(".jpg", np.zeros((30, 40, 3), np.uint8))
    >>> declared_size(buf.tobytes())
    (40, 30)
    >>> declared_size(b"GIF89a...") is None
    True
    """
    if data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) >= 24 and data[12:16] == b"IHDR":
        return struct.unpack(">II", data[16:24])
    if data[:4] == b"RIFF" and data[8:12] == b"WEBP" and len(data) >= 30:
        return _webp_size(data)
    if data[:3] == b"\xff\xd8\xff":
        return _jpeg_size(data)
    return None


def _webp_size(data: bytes) -> tuple[int, int] | None:
    chunk = data[12:16]
    if chunk == b"VP8 " and data[23:26] == b"\x9d\x01\x2a":
        w, h = struct.unpack("<HH", data[26:30])
        return w & 0x3FFF, h & 0x3FFF
    if chunk == b"VP8L" and data[20] == 0x2F:
        b = int.from_bytes(data[21:25], "little")
        return (b & 0x3FFF) + 1, ((b >> 14) & 0x3FFF) + 1
    if chunk == b"VP8X":
        return int.from_bytes(data[24:27], "little") + 1, int.from_bytes(data[27:30], "little") + 1
    return None


def _jpeg_size(data: bytes) -> tuple[int, int] | None:
    i = 2
    while i + 9 < len(data):
        if data[i] != 0xFF:
            return None
        marker = data[i + 1]
        if marker == 0xFF:  # fill bytes
            i += 1
            continue
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):  # a start of frame
            h, w = struct.unpack(">HH", data[i + 5:i + 9])
            return w, h
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:  # no length
            i += 2
            continue
        i += 2 + struct.unpack(">H", data[i + 2:i + 4])[0]
    return None


class _Refused(Exception):
    """A message the connection answers with an error, and goes on: ``code``, ``message``."""

    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code


def _decode(data: bytes, *, max_pixels: int, what: str):
    """The picture in ``data`` as (H, W, 3) uint8 BGR, or :class:`_Refused`."""
    import cv2
    import numpy as np

    size = declared_size(data)
    if size is None:
        raise _Refused("not_image", f"the {what} is not a JPEG, PNG or WebP picture")
    w, h = size
    if w < 1 or h < 1 or w * h > max_pixels:
        raise _Refused("too_large", f"the {what} declares {w}x{h} pixels; at most {max_pixels / 1e6:.1f} million")
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise _Refused("not_image", f"the {what} cannot be decoded: truncated or corrupt")
    return img


# ----------------------------------------------------------------------------------
# one connection
# ----------------------------------------------------------------------------------
class _Session:
    """One viewer: its engine, its thread, and the newest frame waiting for it."""

    def __init__(self, ws, settings: ServeSettings, number: int) -> None:
        self.ws, self.settings, self.number = ws, settings, number
        self.executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix=f"recompose-viewer-{number}")
        self.engine = None
        self.recomposer = None
        self.frame: tuple[int, bytes] | None = None  # the newest frame not yet worked on
        self.photo: tuple[int, bytes] | None = None
        self.wake = asyncio.Event()
        self.send_lock = asyncio.Lock()
        self.frames = 0
        self.dropped = 0
        self.started = time.perf_counter()

    async def send(self, *messages) -> None:
        """Send text (dict) and binary (bytes) messages, in order, none interleaved."""
        async with self.send_lock:
            for m in messages:
                if self.ws.closed:
                    return
                if isinstance(m, (bytes, bytearray)):
                    await self.ws.send_bytes(bytes(m))
                else:
                    await self.ws.send_str(json_line(m))

    async def error(self, code: str, message: str, *, id=None) -> None:
        await self.send({"type": "error", "code": code, "message": message, "id": id})

    async def run(self) -> None:
        """Read messages until the client goes; a worker task answers the pictures."""
        from aiohttp import WSMsgType

        worker = asyncio.create_task(self._work())
        try:
            async for msg in self.ws:
                if msg.type == WSMsgType.TEXT:
                    await self._text(msg.data)
                elif msg.type == WSMsgType.BINARY:
                    await self._binary(msg.data)
                elif msg.type == WSMsgType.ERROR:
                    break
        finally:
            worker.cancel()
            try:
                await worker
            except (asyncio.CancelledError, Exception):
                pass
            # the frame in hand finishes on the thread; then the engine goes with it
            self.executor.shutdown(wait=False, cancel_futures=True)
            self.engine = self.recomposer = None

    async def _text(self, data: str) -> None:
        try:
            msg = json.loads(data)
        except ValueError as e:
            await self.error("bad_json", f"a text message must be JSON: {e}")
            return
        kind = msg.get("type") if isinstance(msg, dict) else None
        if kind == "reset":  # a new camera: the next frame is a first frame
            self.frame = None
            if self.engine is not None:
                await asyncio.get_running_loop().run_in_executor(self.executor, self.engine.reset)
            await self.send({"type": "reset"})
        elif kind == "ping":
            await self.send({"type": "pong", "t": msg.get("t")})
        else:
            await self.error("bad_message", f"unknown message type {kind!r}; expected 'reset' or 'ping', or a "
                                            "binary picture")

    async def _binary(self, data: bytes) -> None:
        if len(data) < _HEADER.size or data[0] not in (KIND_FRAME, KIND_PHOTO):
            await self.error("bad_message", "a binary message is one byte 'F' (frame) or 'P' (photo), a 4-byte id, "
                                            "then a JPEG, PNG or WebP picture")
            return
        kind, pid = _HEADER.unpack_from(data)
        limit = self.settings.max_frame_bytes if kind == KIND_FRAME else self.settings.max_photo_bytes
        if len(data) - _HEADER.size > limit:
            what = "frame" if kind == KIND_FRAME else "photo"
            await self.error("too_large", f"the {what} is {len(data) - _HEADER.size} bytes; at most {limit}", id=pid)
            return
        if kind == KIND_PHOTO:
            self.photo = (pid, data[_HEADER.size:])
        else:
            if self.frame is not None:
                self.dropped += 1  # the newest frame wins
            self.frame = (pid, data[_HEADER.size:])
        self.wake.set()

    async def _work(self) -> None:
        loop = asyncio.get_running_loop()
        while True:
            await self.wake.wait()
            self.wake.clear()
            while self.photo is not None or self.frame is not None:
                if self.photo is not None:
                    (pid, data), self.photo = self.photo, None
                    job, what = self._photo_job, "photo"
                else:
                    (pid, data), self.frame = self.frame, None
                    job, what = self._frame_job, "frame"
                try:
                    replies = await loop.run_in_executor(self.executor, job, pid, data)
                except _Refused as e:
                    replies = ({"type": "error", "code": e.code, "message": str(e), "id": pid},)
                except (ValueError, ArithmeticError) as e:  # the engine refused this picture
                    replies = ({"type": "error", "code": "bad_frame", "message": f"the {what}: {e}", "id": pid},)
                except Exception as e:  # a bug of ours: said on both ends, and the viewer goes on
                    self.settings.say(f"serve: viewer {self.number}: internal error on a {what}: "
                                      f"{e.__class__.__name__}: {e}")
                    replies = ({"type": "error", "code": "internal", "id": pid,
                                "message": f"internal error on the {what}: {e.__class__.__name__}: {e}"},)
                await self.send(*replies)

    def _frame_job(self, pid: int, data: bytes) -> tuple[dict]:
        """On the session's thread: one frame through the engine; its ``hints`` message."""
        from .records import frame_record
        from .stream_cli import make_engine

        t0 = time.perf_counter()
        frame = _decode(data, max_pixels=MAX_FRAME_PIXELS, what="frame")
        if self.engine is None:
            problems = []
            self.engine = make_engine(self.settings.engine_args, problems.append)
            if self.engine is None:
                raise _Refused("engine", "; ".join(problems) or "the engine could not be made")
        res = self.engine.update(frame)
        self.frames += 1
        h, w = frame.shape[:2]
        return ({"type": "hints", "id": pid, "width": w, "height": h, "dropped": self.dropped,
                 "server_ms": (time.perf_counter() - t0) * 1e3, "frame": frame_record(res)},)

    def _photo_job(self, pid: int, data: bytes) -> tuple[dict, bytes]:
        """On the session's thread: a still through the whole chain (``recompose image``);
        its ``photo`` message and the recomposed picture (binary, JPEG)."""
        import cv2

        from .records import image_record

        t0 = time.perf_counter()
        frame = _decode(data, max_pixels=MAX_PHOTO_PIXELS, what="photo")
        if self.recomposer is None:
            self.recomposer = _recomposer(self.settings.engine_args)
        res = self.recomposer.run(frame)
        ok, jpeg = cv2.imencode(".jpg", res.image, [cv2.IMWRITE_JPEG_QUALITY, _PHOTO_QUALITY])
        if not ok:
            raise ValueError("the recomposed picture could not be encoded")
        rec = image_record("photo", None, res)
        if rec.get("warp"):
            rec["warp"].pop("mesh", None)  # hundreds of vertices the page has no use for
        h, w = res.image.shape[:2]
        meta = {"type": "photo", "id": pid, "width": w, "height": h, "input": [frame.shape[1], frame.shape[0]],
                "server_ms": (time.perf_counter() - t0) * 1e3, "bytes": len(jpeg), "image": rec}
        return meta, _HEADER.pack(KIND_PHOTO, pid) + jpeg.tobytes()


def _recomposer(engine_args):
    """The chain of ``recompose image``: the element detector the flags ask for, the
    crop with its default options, the warp and the render."""
    from engine.detect import DetectConfig, ElementDetector
    from engine.pipeline import Recomposer
    from engine.saliency.registry import make_saliency

    detector = ElementDetector(make_saliency(engine_args.saliency), DetectConfig(faces=engine_args.faces))
    return Recomposer(detector=detector)


# ----------------------------------------------------------------------------------
# the application
# ----------------------------------------------------------------------------------
def _token_ok(request, token: str | None) -> bool:
    if token is None:
        return True
    given = request.query.get("token", "")
    return hmac.compare_digest(given.encode(), token.encode())


def _same_origin(request) -> bool:
    """A browser's WebSocket from another site's page says so in ``Origin``."""
    origin = request.headers.get("Origin")
    if not origin or origin == "null":
        return origin is None
    return urlsplit(origin).netloc.lower() == request.host.lower()


def _page_handlers(settings: ServeSettings, web):
    """The handlers of the page and its assets, read once from :data:`WEB_DIR`."""
    files = {}
    for route, (name, ctype) in _ASSETS.items():
        files[route] = ((WEB_DIR / name).read_bytes(), ctype)
    if settings.token is not None:  # the page asks for its assets with the token
        q = html.escape(quote(settings.token, safe=""))
        page, ctype = files["/"]
        files["/"] = (page.replace(b"?token=", f"?token={q}".encode()), ctype)

    def handler(route):
        body, ctype = files[route]

        async def serve(request):
            if not _token_ok(request, settings.token):
                return web.Response(status=403, text="recompose serve: this page needs its token: open the URL "
                                                     "the server printed (with ?token=...)\n")
            return web.Response(body=body, content_type=ctype, charset="utf-8",
                                headers={"Cache-Control": "no-store", "X-Content-Type-Options": "nosniff"})
        return serve
    return {route: handler(route) for route in files}


def make_app(settings: ServeSettings):
    """The aiohttp application: ``GET /``, ``/viewfinder.js``, ``/style.css`` and
    ``/ws``; every other path is 404."""
    from aiohttp import web

    app = web.Application()
    for route, handler in _page_handlers(settings, web).items():
        app.router.add_get(route, handler)

    async def websocket(request):
        if not _token_ok(request, settings.token):
            return web.Response(status=403, text="recompose serve: a wrong or missing token\n")
        if not _same_origin(request):
            return web.Response(status=403, text="recompose serve: a page of another site may not connect\n")
        ws = web.WebSocketResponse(compress=False, max_msg_size=2 * settings.max_photo_bytes + 64, heartbeat=30.0)
        await ws.prepare(request)
        if settings.clients >= settings.max_clients:
            msg = (f"the viewfinder already has {settings.clients} viewer{'s' if settings.clients != 1 else ''} "
                   f"(--max-clients {settings.max_clients}); try again when one leaves")
            await ws.send_str(json.dumps({"type": "error", "code": "busy", "message": msg, "id": None}))
            await ws.close(code=1013, message=b"busy")
            settings.say(f"serve: refused a viewer from {request.remote}: {msg}")
            return ws
        await _run_session(ws, settings, request.remote)
        return ws

    async def going_away(_app):  # a stopped server closes its viewers' sockets rather than wait for them
        from aiohttp import WSCloseCode

        for session in list(settings.sessions):
            await session.ws.close(code=WSCloseCode.GOING_AWAY, message=b"the server stopped")

    app.router.add_get("/ws", websocket)
    app.on_shutdown.append(going_away)
    return app


async def _run_session(ws, settings: ServeSettings, remote) -> None:
    settings.clients += 1
    settings.served += 1
    session = _Session(ws, settings, settings.served)
    settings.sessions.add(session)
    settings.say(f"serve: viewer {session.number} connected from {remote} ({settings.clients} of "
                 f"{settings.max_clients})")
    try:
        await session.run()
    finally:
        settings.clients -= 1
        settings.sessions.discard(session)
        secs = time.perf_counter() - session.started
        settings.say(f"serve: viewer {session.number} left after {session.frames} frames in {secs:.0f} s "
                     f"({session.frames / max(secs, 1e-9):.1f} fps), {session.dropped} dropped")


# ----------------------------------------------------------------------------------
# TLS
# ----------------------------------------------------------------------------------
def _names(host: str) -> tuple[list[str], list[str]]:
    """DNS names and IP addresses the certificate is good for."""
    dns, ips = ["localhost", socket.gethostname()], ["127.0.0.1", "::1"]
    for h in (host, _lan_address()):
        if not h:
            continue
        try:
            ip = ipaddress.ip_address(h)
        except ValueError:
            dns.append(h)
            continue
        if not ip.is_unspecified:
            ips.append(str(ip))
    return list(dict.fromkeys(dns)), list(dict.fromkeys(ips))


def self_signed_context(host: str, *, days: int = 30):
    """A server ``ssl.SSLContext`` with a new self-signed certificate (an EC P-256 key)
    for ``host``, ``localhost`` and this machine's LAN address, and the certificate's
    DER bytes.

    Returns
    -------
    (ssl.SSLContext, bytes)
    """
    import datetime
    import os
    import ssl
    import tempfile

    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    key = ec.generate_private_key(ec.SECP256R1())
    dns, ips = _names(host)
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "recompose serve")])
    now = datetime.datetime.now(datetime.timezone.utc)
    san = [x509.DNSName(d) for d in dns] + [x509.IPAddress(ipaddress.ip_address(i)) for i in ips]
    cert = (x509.CertificateBuilder().subject_name(name).issuer_name(name).public_key(key.public_key())
            .serial_number(x509.random_serial_number()).not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=days))
            .add_extension(x509.SubjectAlternativeName(san), critical=False)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .sign(key, hashes.SHA256()))
    ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
    with tempfile.TemporaryDirectory(prefix="recompose-tls-") as d:  # load_cert_chain reads files
        cert_path, key_path = os.path.join(d, "cert.pem"), os.path.join(d, "key.pem")
        with open(cert_path, "wb") as f:
            f.write(cert.public_bytes(serialization.Encoding.PEM))
        with open(os.open(key_path, os.O_WRONLY | os.O_CREAT, 0o600), "wb") as f:
            f.write(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                      serialization.NoEncryption()))
        ctx.load_cert_chain(cert_path, key_path)
    return ctx, cert.public_bytes(serialization.Encoding.DER)


def fingerprint(der: bytes) -> str:
    """The SHA-256 fingerprint of a DER certificate, as browsers show it.

    Examples
    --------
    >>> fingerprint(b"x")[:11]
    '2D:71:16:42'
    """
    import hashlib

    return ":".join(f"{b:02X}" for b in hashlib.sha256(der).digest())


def _tls(args):
    """The SSL context the flags ask for, with the certificate's fingerprint; (None, None)
    for plain http. Raises UsageError for files that cannot be used."""
    import ssl

    if args.self_signed:
        return self_signed_context(args.host)
    if not args.tls_cert:
        return None, None
    ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
    try:
        ctx.load_cert_chain(args.tls_cert, args.tls_key)
        der = ssl.PEM_cert_to_DER_cert(Path(args.tls_cert).read_text(encoding="ascii", errors="replace"))
    except (OSError, ssl.SSLError, ValueError) as e:
        raise UsageError(f"--tls-cert {args.tls_cert} --tls-key {args.tls_key}: cannot be used "
                         f"({getattr(e, 'strerror', None) or e})") from None
    return ctx, der


# ----------------------------------------------------------------------------------
# the command
# ----------------------------------------------------------------------------------
def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _lan_address() -> str | None:
    """This machine's address on its network (no packet is sent), or None."""
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.connect(("192.0.2.1", 9))  # TEST-NET-1: a route is looked up, nothing leaves
            return s.getsockname()[0]
    except OSError:
        return None


def _url(args, port: int, tls: bool) -> str:
    host = args.host
    if host in ("0.0.0.0", "::", ""):
        host = _lan_address() or "localhost"
    if ":" in host:
        host = f"[{host}]"
    query = f"?token={quote(args.token, safe='')}" if args.token else ""
    return f"{'https' if tls else 'http'}://{host}:{port}/{query}"


def _check_args(args) -> None:
    """What can be refused before the server starts; makes up the token when one is
    needed and not given."""
    if bool(args.tls_cert) != bool(args.tls_key):
        raise UsageError("serve: --tls-cert and --tls-key go together")
    if args.token is not None and not _TOKEN_RE.fullmatch(args.token):
        raise UsageError("serve: --token must be 8 to 128 letters, digits, '-' or '_'")
    if args.token is None and not _is_loopback(args.host):
        args.token = secrets.token_urlsafe(18)


def _announce(args, url: str, der: bytes | None, out=None) -> None:
    """The URL to open (and its QR code), the certificate's fingerprint, and what to do."""
    out = out or sys.stdout
    print(f"recompose serve: open {url}", file=out)
    if der is not None:
        print(f"  certificate SHA-256 fingerprint: {fingerprint(der)}", file=out)
        if args.self_signed:
            print("  (self-signed: the browser warns once; check the fingerprint, then accept it)", file=out)
    elif not _is_loopback(args.host):
        print("  note: over plain http a phone's browser will not open the camera; add --self-signed", file=out)
    if args.qr:
        import segno

        segno.make(url, error="m").terminal(out=out, compact=True, border=2)
    print("  Ctrl-C stops the server", file=out, flush=True)


async def _serve(args, settings: ServeSettings, ssl_ctx, der) -> int:
    from aiohttp import web

    runner = web.AppRunner(make_app(settings), access_log=None, handle_signals=False)
    await runner.setup()
    try:
        site = web.TCPSite(runner, args.host, args.port, ssl_context=ssl_ctx)
        try:
            await site.start()
        except OSError as e:
            err(f"serve: cannot listen on {args.host}:{args.port} ({e.strerror or e})")
            return EXIT_BAD_INPUT
        port = runner.addresses[0][1]
        _announce(args, _url(args, port, ssl_ctx is not None), der)
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            try:
                loop.add_signal_handler(sig, stop.set)
            except (NotImplementedError, RuntimeError, ValueError):
                pass
        await stop.wait()
        err(f"serve: stopped after {settings.served} viewer{'s' if settings.served != 1 else ''}")
        return EXIT_OK
    finally:
        await runner.cleanup()


def cmd_serve(args) -> int:
    """``recompose serve``."""
    from engine.saliency.registry import make_saliency

    _check_args(args)
    try:
        make_saliency(args.saliency)  # a bad backend fails now, not on the first viewer
    except (ValueError, OSError) as e:
        err(f"--saliency {args.saliency}: {e}")
        return EXIT_BAD_INPUT
    ssl_ctx, der = _tls(args)
    engine_args = argparse.Namespace(saliency=args.saliency, faces=args.faces, mode="hints", width_scale=None)
    settings = ServeSettings(engine_args, token=args.token, max_clients=args.max_clients)
    try:
        return asyncio.run(_serve(args, settings, ssl_ctx, der))
    except KeyboardInterrupt:
        return EXIT_OK


_port = int_at_least(0, "a port number from 0 to 65535 (0: any free port)")
_clients = int_at_least(1, "a number of viewers >= 1")


def _port_number(text: str) -> int:
    v = _port(text)
    if v > 65535:
        raise argparse.ArgumentTypeError(f"expected a port number from 0 to 65535, got {v}")
    return v


def add_parser(sub) -> None:
    """Register ``recompose serve`` on the main parser's subparsers."""
    with command(sub, "serve", cmd_serve, options=(add_detect_options,),
                 help="the viewfinder in a phone's browser: a page and a WebSocket",
                 description="""
                     Serve the viewfinder page: open the printed URL (or scan the QR code) on a phone on the same
                     network, allow the camera, and the page draws the coach's hints over the live preview; the
                     photo button returns a still recomposed by the whole chain. Browsers open the camera only on
                     https or on localhost: from a phone, add --self-signed (or --tls-cert/--tls-key). A token is
                     required whenever the host is not loopback (one is made up unless --token is given).
                     Ctrl-C stops it.
                     """) as p:
        p.add_argument("--host", default="127.0.0.1",
                       help="address to listen on (default 127.0.0.1; 0.0.0.0 for every network)")
        p.add_argument("--port", type=_port_number, default=8765, help="port (default 8765; 0: any free port)")
        tls = p.add_mutually_exclusive_group()
        tls.add_argument("--self-signed", action="store_true",
                         help="https with a certificate made at the start; its SHA-256 fingerprint is printed")
        tls.add_argument("--tls-cert", metavar="C", default=None, help="https with this certificate (PEM)")
        p.add_argument("--tls-key", metavar="K", default=None, help="the private key of --tls-cert (PEM)")
        p.add_argument("--token", metavar="T", default=None,
                       help="the token the URL must carry (default: none on loopback, else a random one)")
        p.add_argument("--max-clients", type=_clients, default=4, metavar="N",
                       help="viewers served at once, one engine each (default 4)")
        p.add_argument("--qr", action=argparse.BooleanOptionalAction, default=True,
                       help="print the URL as a QR code too (default on)")
