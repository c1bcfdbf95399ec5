"""Reading and writing the project's files: elements JSON, pictures, JSON lines."""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from engine import Elements, ElementsError

__all__ = ["InputError", "read_elements", "write_image", "json_line"]


class InputError(Exception):
    """A user's input file cannot be used; the message is one line for stderr."""

    def __init__(self, source: str | os.PathLike, message: str) -> None:
        super().__init__(f"{source}: {message}")
        self.source = str(source)


def read_elements(path: str | os.PathLike) -> Elements:
    """Read an elements file; raise :class:`InputError` naming the file and the field."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(p, "no such file") from None
    except IsADirectoryError:
        raise InputError(p, "is a directory, expected an elements JSON file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(p, f"cannot be read ({e.__class__.__name__}: {e})") from None
    if not text.strip():
        raise InputError(p, "is empty, expected an elements JSON object")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise InputError(p, f"is not valid JSON (line {e.lineno}, column {e.colno}: {e.msg})") from None
    try:
        return Elements.from_dict(data)
    except ElementsError as e:
        raise InputError(p, f"{e.field}: {e.message}") from None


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
        with os.fdopen(fd, "wb") as f:
            f.write(buf.tobytes())
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
