"""Reading and writing the project's files: elements JSON, pictures, JSON lines."""

from __future__ import annotations

import json
import math
import os
import stat
import tempfile
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from engine import Elements, ElementsError

from . import MAX_IMAGE_PIXELS
from ._common import QuietStderr

__all__ = ["InputError", "Inputs", "regular_file", "read_elements", "read_image", "write_image", "json_line",
           "MAX_ELEMENTS_BYTES", "MAX_IMAGE_BYTES", "MAX_IMAGE_PIXELS", "IMAGE_SUFFIXES", "IMAGE_WRITE_SUFFIXES"]

#: Endings of the pictures a folder is searched for, and that outputs may have
#: (OpenCV's writers for these are in every wheel; EXR is not, by default).
IMAGE_SUFFIXES = IMAGE_WRITE_SUFFIXES = (".png", ".jpg", ".jpeg", ".webp", ".bmp", ".tif", ".tiff")

#: The largest elements file read (a frame's elements are a few kB; a mask-heavy file
#: of a 4K frame a few MB).
MAX_ELEMENTS_BYTES = 64 * 2**20
#: The largest picture file read.
MAX_IMAGE_BYTES = 512 * 2**20


class InputError(Exception):
    """A user's input file cannot be used; the message is one line for stderr."""

    def __init__(self, source: str | os.PathLike, message: str) -> None:
        super().__init__(f"{source}: {message}")
        self.source = str(source)


class Inputs:
    """The inputs of a batch, each read with ``read``: the bad ones get one line through
    ``err`` and are skipped, the others yield ``(path, value)``; one bad file never stops
    the rest. ``status`` is then 0, or 2 if anything was bad.

    Examples
    --------
    >>> inputs = Inputs(["a.json"], read_elements, err=lambda m: None)
    >>> list(inputs), inputs.status
    ([], 2)
    """

    def __init__(self, paths, read, err) -> None:
        self.paths, self.read, self.err = list(paths), read, err
        self.bad = 0

    def fail(self, message: str) -> None:
        """Report a problem with the current input (or its output)."""
        self.err(message)
        self.bad += 1

    def __iter__(self):
        for path in self.paths:
            try:
                value = self.read(path)
            except InputError as e:
                self.fail(str(e))
                continue
            yield path, value

    @property
    def status(self) -> int:
        return 2 if self.bad else 0


def regular_file(path: str | os.PathLike, what: str, *, max_bytes: int | None = None) -> int:
    """Check that ``path`` is a regular file that can be read, before reading it.

    A FIFO, a device (``/dev/zero``) or a socket would hang or never end, so they are
    refused without being opened. Returns the file's size in bytes.

    Raises
    ------
    InputError
        Missing, a folder, not a regular file, unreadable, empty or over ``max_bytes``.
    """
    p = Path(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise InputError(p, "no such file") from None
    except OSError as e:
        raise InputError(p, f"cannot be read ({e.strerror or e})") from None
    if stat.S_ISDIR(st.st_mode):
        raise InputError(p, f"is a directory, expected {what}")
    if not stat.S_ISREG(st.st_mode):
        kind = "a FIFO (named pipe)" if stat.S_ISFIFO(st.st_mode) else "a device or socket"
        raise InputError(p, f"is {kind}, not a regular file; expected {what}")
    if not os.access(p, os.R_OK):
        raise InputError(p, "cannot be read (permission denied)")
    if st.st_size == 0:
        raise InputError(p, "is empty (0 bytes)")
    if max_bytes is not None and st.st_size > max_bytes:
        raise InputError(p, f"is {st.st_size / 2**20:.0f} MiB, over the limit of {max_bytes / 2**20:.0f} MiB "
                            f"for {what}")
    return int(st.st_size)


#: The hand-marked subjects of a folder of pictures (issue 11): not an elements file.
LABELS_FILE = "labels.json"


def elements_files(folder: str | os.PathLike) -> list[Path]:
    """The elements files of a folder: every ``*.json`` but :data:`LABELS_FILE`."""
    return sorted(p for p in Path(folder).glob("*.json") if p.name != LABELS_FILE)


def read_elements(path: str | os.PathLike) -> Elements:
    """Read an elements file; raise :class:`InputError` naming the file and the field.

    The file must be a regular file of at most :data:`MAX_ELEMENTS_BYTES`; its counts
    and sizes are checked against the limits of :mod:`engine.elements` before anything
    is decoded.
    """
    p = Path(path)
    regular_file(p, "an elements JSON file", max_bytes=MAX_ELEMENTS_BYTES)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(p, f"cannot be read ({e.__class__.__name__}: {e})") from None
    if not text.strip():
        raise InputError(p, "is empty, expected an elements JSON object")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise InputError(p, f"is not valid JSON (line {e.lineno}, column {e.colno}: {e.msg})") from None
    except RecursionError:
        raise InputError(p, "is nested too deeply to be an elements file") from None
    except ValueError as e:  # e.g. an integer of more than 4300 digits
        raise InputError(p, f"is not usable JSON ({e})") from None
    try:
        return Elements.from_dict(data)
    except ElementsError as e:
        raise InputError(p, f"{e.field}: {e.message}") from None
    except RecursionError:
        raise InputError(p, "is nested too deeply to be an elements file") from None


_SIGNATURES = (b"\x89PNG", b"\xff\xd8", b"GIF8", b"BM", b"II*\x00", b"MM\x00*", b"RIFF", b"P1", b"P2", b"P3",
               b"P4", b"P5", b"P6", b"\x00\x00\x00\x0cjP")


def _to_bgr8(img: np.ndarray, p: Path) -> np.ndarray:
    """A decoded picture of any depth as (H, W, 3) uint8 BGR, or InputError saying why.

    8- and 16-bit pictures keep their scale. Other depths are mapped by their range:
    float pictures in [0, 1] as they are, in [0, 255] as 8-bit values, in [0, 65535] as
    16-bit values; integers in [0, 255] or [0, 65535] likewise; anything else (negative
    values, larger ranges) is stretched from its minimum to its maximum.
    """
    from engine.validate import as_bgr8

    if img.ndim == 3 and img.shape[2] not in (1, 3, 4):
        raise InputError(p, f"has {img.shape[2]} channels; expected 1 (grey), 3 (colour) or 4 (with alpha)")
    if img.dtype not in (np.uint8, np.uint16, bool):
        a = img.astype(np.float64)
        if not np.all(np.isfinite(a)):
            raise InputError(p, f"has NaN or infinite pixel values ({img.dtype} picture)")
        lo, hi = float(a.min()), float(a.max())
        floats = np.issubdtype(img.dtype, np.floating)
        if lo >= 0 and hi <= 1 and floats:
            pass
        elif lo >= 0 and hi <= 255:
            a = a / 255.0
        elif lo >= 0 and hi <= 65535:
            a = a / 65535.0
        else:
            a = (a - lo) / (hi - lo) if hi > lo else np.zeros_like(a)
        img = a.astype(np.float32)
    try:
        return as_bgr8(img, name=str(p))
    except ValueError as e:  # a shape or depth no conversion above covers
        raise InputError(p, str(e).removeprefix(f"{p} ")) from None


def read_image(path: str | os.PathLike, *, note=None) -> np.ndarray:
    """Read a picture as (H, W, 3) uint8 BGR with its EXIF orientation applied.

    Grey, palette, RGBA, 16-bit, float and signed pictures are converted (see
    :func:`_to_bgr8`); unreadable, truncated, empty, oversized and non-image files and
    non-regular files (a FIFO, a device) raise :class:`InputError` with a one-line
    reason. ``note``, if given, is called with a one-line remark when only part of the
    file is used (the first frame of an animation or a multi-page TIFF).
    """
    p = Path(path)
    regular_file(p, "a picture", max_bytes=MAX_IMAGE_BYTES)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise InputError(p, f"cannot be read ({e.strerror or e})") from None
    if not data:
        raise InputError(p, "is empty (0 bytes)")
    if not data.startswith(_SIGNATURES):
        raise InputError(p, "is not a picture OpenCV can read (PNG, JPEG, TIFF, BMP, WebP, PNM, JPEG 2000)")
    buf = np.frombuffer(data, np.uint8)
    # ANYDEPTH keeps 16 bits; COLOR makes 3 channels and applies the EXIF orientation;
    # UNCHANGED then reads what COLOR cannot convert (a one-channel float TIFF)
    for flags in (cv2.IMREAD_COLOR | cv2.IMREAD_ANYDEPTH, cv2.IMREAD_UNCHANGED):
        with QuietStderr() as quiet:
            try:
                img = cv2.imdecode(buf, flags)
            except cv2.error as e:
                if "MAX_IMAGE_PIXELS" in str(e):
                    limit = int(os.environ.get("OPENCV_IO_MAX_IMAGE_PIXELS", MAX_IMAGE_PIXELS))
                    raise InputError(p, f"declares more than {limit / 1e6:.0f} million pixels, over the limit for "
                                        "a picture") from None
                img = None
        if img is not None:
            break
    if img is None:
        detail = quiet.text.splitlines()[-1] if quiet.text else "the decoder gave up"
        raise InputError(p, f"cannot be decoded: truncated or corrupt ({detail})")
    if quiet.text and any(w in quiet.text.lower() for w in ("premature", "corrupt", "truncat", "error")):
        raise InputError(p, f"is truncated or corrupt ({quiet.text.splitlines()[-1]})")
    if note is not None:
        try:
            with QuietStderr():
                pages = cv2.imcount(str(p))
        except cv2.error:
            pages = 1
        if pages > 1:
            kind = "pages" if p.suffix.lower() in (".tif", ".tiff") else "frames"
            note(f"{p}: has {pages} {kind}; only the first is used")
    return _to_bgr8(img, p)


def _clean(value: Any) -> Any:
    """JSON cannot hold NaN or infinity: write them as null rather than invalid JSON."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, np.generic):
        return _clean(value.item())
    return value


def json_line(obj: dict) -> str:
    """One compact JSON object on one line, strict JSON (no NaN)."""
    return json.dumps(_clean(obj), separators=(", ", ": "), allow_nan=False)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_image(path: str | os.PathLike, image: np.ndarray) -> None:
    """Write a picture atomically: a half-written file never takes the final name."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    ext = p.suffix or ".png"
    ok, buf = cv2.imencode(ext, image)
    if not ok:
        raise OSError(f"cannot encode {p.name} as {ext}")
    fd, tmp = tempfile.mkstemp(prefix=f".{p.stem}.", suffix=ext, dir=p.parent)
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes 0600; a plain open() follows the umask
        with os.fdopen(fd, "wb") as f:
            f.write(buf.tobytes())
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
