"""What every command shares: exit codes, the one-line error, and the checks made on
output paths before any work starts.

The rules (issue 8): never write over an input, never write two outputs to one path,
and refuse an output that cannot be written before any work, with exit code 2.
"""

from __future__ import annotations

import argparse
import os
import stat
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Iterable

__all__ = [
    "EXIT_OK",
    "EXIT_INTERNAL",
    "EXIT_BAD_INPUT",
    "EXIT_INTERRUPTED",
    "UsageError",
    "err",
    "QuietStderr",
    "same_path",
    "check_output_file",
    "check_output_dir",
    "check_outputs",
    "timed_crop",
    "number",
    "min_scale",
    "aspect",
    "top_k",
    "width_scale",
    "size_wh",
    "int_at_least",
    "command",
    "add_crop_options",
    "add_detect_options",
    "crop_config",
    "bgr8_frame",
]

EXIT_OK, EXIT_INTERNAL, EXIT_BAD_INPUT = 0, 1, 2
#: 128 + SIGINT, the shell's convention for a run stopped by Ctrl-C.
EXIT_INTERRUPTED = 130
PROG = "recompose"


class UsageError(Exception):
    """The command line asks for something that cannot be done; one line, exit 2."""


def err(message: str) -> None:
    """One line on stderr, prefixed with the program's name.

    A closed or missing stderr must not stop a run that is writing files (nor turn
    into a second error), so a failed write is dropped.
    """
    stream = sys.stderr
    if stream is None:  # pythonw, or a daemon that closed it: print(file=None) would go to stdout
        return
    try:
        print(f"{PROG}: {message}", file=stream, flush=True)
    except (OSError, ValueError):  # EPIPE/EBADF, or "I/O operation on closed file"
        pass


class QuietStderr:
    """Catch what C libraries (libpng, libjpeg, OpenCV's capture backends) print on
    file descriptor 2 while they work; ``text`` holds it afterwards.

    Examples
    --------
    >>> with QuietStderr() as quiet:
    ...     _ = os.write(2, b"libpng warning: hidden\\n")
    >>> quiet.text
    'libpng warning: hidden'
    """

    def __enter__(self) -> "QuietStderr":
        self.text = ""
        try:
            sys.stderr.flush()
            self._saved = os.dup(2)
            self._tmp = tempfile.TemporaryFile()
            os.dup2(self._tmp.fileno(), 2)
        except (OSError, AttributeError, ValueError):
            self._saved = None
        return self

    def __exit__(self, *exc) -> bool:
        if self._saved is not None:
            os.dup2(self._saved, 2)
            os.close(self._saved)
            self._tmp.seek(0)
            self.text = self._tmp.read().decode("utf-8", "replace").strip()
            self._tmp.close()
        return False


def _key(path: str | os.PathLike) -> str:
    return os.path.normcase(os.path.realpath(os.fspath(path)))


def same_path(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """True when ``a`` and ``b`` name one file: the same resolved path, or (for files
    that exist) the same inode, which also catches hard links.

    Examples
    --------
    >>> same_path("x/../y.png", "y.png")
    True
    """
    if _key(a) == _key(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def _is_stdout(path) -> bool:
    return str(path) == "-"


def _writable_parent(p: Path, option: str) -> None:
    """The nearest existing folder above ``p`` must be a writable folder."""
    parent = p.parent if str(p.parent) else Path(".")
    anc = parent
    while not anc.exists():
        if anc == anc.parent:
            break
        anc = anc.parent
    if anc.exists() and not anc.is_dir():
        raise UsageError(f"{option} {p}: {anc} is a file, not a folder")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise UsageError(f"{option} {p}: the folder {anc} is not writable")


def check_output_file(path: str | os.PathLike, option: str, *, suffixes: Iterable[str] | None = None,
                      what: str = "file") -> None:
    """Refuse, before any work, an output file that cannot be written.

    ``suffixes`` (lower case, with the dot) are the endings the writer knows; ``"-"``
    (stdout) always passes. A character device such as ``/dev/null`` is allowed; a
    folder, a FIFO or a socket is not.

    Raises
    ------
    UsageError
        Naming the option and saying why.
    """
    if _is_stdout(path):
        return
    p = Path(path)
    if str(path).endswith(os.sep) or (p.exists() and p.is_dir()):
        raise UsageError(f"{option} {path}: is a folder, expected a {what} name")
    if suffixes is not None:
        allowed = tuple(suffixes)
        if p.suffix.lower() not in allowed:
            raise UsageError(f"{option} {path}: a {what} must end in {', '.join(allowed)}")
    if p.exists():
        mode = os.stat(p).st_mode
        if stat.S_ISCHR(mode):
            return
        if not stat.S_ISREG(mode):
            raise UsageError(f"{option} {path}: is not a regular file")
        if not os.access(p, os.W_OK):
            raise UsageError(f"{option} {path}: is not writable")
    _writable_parent(p, option)


def check_output_dir(path: str | os.PathLike, option: str) -> None:
    """Refuse, before any work, an output folder that is a file or cannot be made."""
    p = Path(path)
    if p.exists():
        if not p.is_dir():
            raise UsageError(f"{option} {path}: is a file, expected a folder")
        if not os.access(p, os.W_OK | os.X_OK):
            raise UsageError(f"{option} {path}: the folder is not writable")
        return
    _writable_parent(p, option)


def check_outputs(inputs: Iterable[str | os.PathLike], outputs: Iterable[tuple[str, str | os.PathLike]]) -> None:
    """Refuse to write over an input, or two outputs to one path.

    Parameters
    ----------
    inputs : iterable of path
        Every file the command reads.
    outputs : iterable of (option, path)
        Every file the command would write, with the option as the user gave it (``"-o
        a.png"``, ``"--out-dir o"``), for the message; ``None`` paths and ``"-"``
        (stdout) are skipped.

    Raises
    ------
    UsageError

    Examples
    --------
    >>> check_outputs(["a.png"], [("-o b.png", "b.png"), ("--json -", "-")])
    >>> check_outputs(["a.png"], [("-o ./a.png", "./a.png")])
    Traceback (most recent call last):
    ...
    adapters._common.UsageError: -o ./a.png: would write over the input a.png
    >>> check_outputs(["d1/x.png", "d2/x.png"], [("--out-dir o", "o/x.png"), ("--out-dir o", "o/x.png")])
    Traceback (most recent call last):
    ...
    adapters._common.UsageError: --out-dir o: would write o/x.png twice; two outputs cannot share a path
    """
    ins = [i for i in inputs if i is not None and not _is_stdout(i)]
    seen: list[tuple[str, str | os.PathLike]] = []

    def what(option: str, path) -> str:
        # the option as given, and the file it means when that is not plain from it
        return option if option.endswith(str(path)) else f"{option} (writing {path})"

    for option, path in outputs:
        if path is None or _is_stdout(path):
            continue
        for i in ins:
            if same_path(path, i):
                raise UsageError(f"{what(option, path)}: would write over the input {i}")
        for other_option, other in seen:
            if same_path(path, other):
                if other_option == option:
                    raise UsageError(f"{option}: would write {path} twice; two outputs cannot share a path")
                raise UsageError(f"{what(option, path)}: is also written by {what(other_option, other)}; "
                                 "two outputs cannot share a path")
        seen.append((option, path))


def timed_crop(solver, elements):
    """Crop one frame's elements, in milliseconds; the inputs of a batch are unrelated,
    so the solver is reset after each (no warm start).

    Returns
    -------
    (CropResult, float)
    """
    t0 = time.perf_counter()
    result = solver.update(elements)
    ms = (time.perf_counter() - t0) * 1e3
    solver.reset()
    return result, ms


# ----------------------------------------------------------------------------------
# argument types: argparse turns their ArgumentTypeError into one usage line and exit 2
# ----------------------------------------------------------------------------------
def number(text: str) -> float:
    """A float, or a usage error naming what arrived.

    Examples
    --------
    >>> number("0.5")
    0.5
    """
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None


def min_scale(text: str) -> float:
    v = number(text)
    if not 0.0 < v <= 1.0:
        raise argparse.ArgumentTypeError(f"must lie in (0, 1], got {text}")
    return v


def aspect(text: str) -> tuple[float, float]:
    from engine import parse_aspect

    try:
        return parse_aspect(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def top_k(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if not 0 <= v <= 20:
        raise argparse.ArgumentTypeError(f"must lie in [0, 20], got {text}")
    return v


def width_scale(text: str) -> float:
    v = number(text)
    if not 0.2 <= v <= 5.0:
        raise argparse.ArgumentTypeError(f"must lie in [0.2, 5], got {text}")
    return v


def size_wh(text: str) -> tuple[int, int]:
    """``WxH`` in pixels.

    Examples
    --------
    >>> size_wh("800x600")
    (800, 600)
    """
    parts = text.lower().split("x")
    try:
        w, h = (int(v) for v in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must look like 800x600, got {text!r}") from None
    if len(parts) != 2 or w < 1 or h < 1 or w > 20000 or h > 20000:
        raise argparse.ArgumentTypeError(f"must be two positive integers up to 20000 like 800x600, got {text!r}")
    return (w, h)


def int_at_least(lo: int, what: str):
    """An argparse type: a whole number >= ``lo``, else a one-line usage error."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if v < lo:
            raise argparse.ArgumentTypeError(f"expected {what}, got {v}")
        return v

    parse.__name__ = what  # argparse names the type in some messages
    return parse


# ----------------------------------------------------------------------------------
# option groups shared by several commands
# ----------------------------------------------------------------------------------
@contextmanager
def command(sub, name: str, run, *, help: str, description: str, options=()):
    """Declare one subcommand: ``with command(...) as p:`` adds the command's own arguments.

    Parameters
    ----------
    sub : argparse subparsers action
        The main parser's ``add_subparsers()``.
    name, help, description : str
        The command's name, its line in the main ``--help`` and its own ``--help`` text.
    run : callable
        ``run(args)`` does the command (set as ``func``).
    options : sequence of callables, optional
        Shared option adders such as :func:`add_crop_options` and
        :func:`add_detect_options`, applied to the parser after the command's own
        arguments (so ``--help`` lists those first).
    """
    p = sub.add_parser(name, help=help, description=description)
    yield p
    for add in options:
        add(p)
    p.set_defaults(func=run)


def add_crop_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--min-scale", type=min_scale, default=None, metavar="S",
                   help="smallest window width as a fraction of the widest window that fits "
                        "(overrides the file's min_scale; default 0.5)")
    p.add_argument("--aspect", type=aspect, default=None, metavar="A:B",
                   help="target aspect ratio of the window, e.g. 1:1, 4:5, 16:9 (default: the frame's)")
    p.add_argument("--top-k", type=top_k, default=2, metavar="K",
                   help="number of alternative framings to report (default 2)")


def add_detect_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--saliency", default="gbvs", metavar="gbvs|spectral|finegrained|onnx[:PATH]",
                   help="saliency backend (default gbvs; onnx alone is the model shipped with recompose)")
    p.add_argument("--faces", action=argparse.BooleanOptionalAction, default=True,
                   help="detect faces and count them as salient objects (default on)")


def crop_config(args):
    """The CropConfig of the options :func:`add_crop_options` adds."""
    from engine import CropConfig

    return CropConfig(min_scale=args.min_scale, aspect_wh=args.aspect, top_k=args.top_k)


# ----------------------------------------------------------------------------------
# frames the adapters draw on or write
# ----------------------------------------------------------------------------------
def bgr8_frame(frame, *, name: str = "frame", channels: tuple[int, ...] = (1, 3, 4), min_side: int = 1,
               convert: bool = True):
    """``frame`` checked by :func:`engine.validate.check_frame` as a uint8 picture with
    ``channels`` (a 2-D ``frame`` counts as 1) and sides of at least ``min_side``, then,
    with ``convert``, made (H, W, 3) BGR by :func:`engine.validate.as_bgr8` (grey is
    repeated, alpha dropped); without, returned as is (C-contiguous).

    The adapters' one frame check: the video sink's, the hint overlay's and the check of
    the engine's picture before it is written.

    Raises
    ------
    ValueError
        ``<name> must be (H, W, 3) uint8, got <shape> <dtype>`` (or the type's name).

    Examples
    --------
    >>> import numpy as np
    >>> bgr8_frame(np.zeros((2, 3), np.uint8)).shape
    (2, 3, 3)
    >>> bgr8_frame(np.zeros((2, 3), np.float32))
    Traceback (most recent call last):
    ...
    ValueError: frame must be (H, W, 3) uint8, got (2, 3) float32
    """
    import numpy as np

    from engine.validate import as_bgr8, check_frame

    try:
        checked = check_frame(frame, name=name, channels=channels, dtypes=(np.uint8,), min_side=min_side)
        ok = checked.ndim == 3 or 1 in channels  # check_frame takes any (H, W)
    except ValueError:
        ok = False
    if not ok:
        got = f"{frame.shape} {frame.dtype}" if isinstance(frame, np.ndarray) else type(frame).__name__
        raise ValueError(f"{name} must be (H, W, 3) uint8, got {got}")
    return as_bgr8(checked, name=name) if convert else checked
