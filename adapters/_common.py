"""What every command shares: exit codes, the one-line error, and the checks made on
output paths before any work starts.

The rules (issue 8): never write over an input, never write two outputs to one path,
and refuse an output that cannot be written before any work, with exit code 2.
"""

from __future__ import annotations

import os
import stat
import sys
from pathlib import Path
from typing import Iterable

__all__ = [
    "EXIT_OK",
    "EXIT_INTERNAL",
    "EXIT_BAD_INPUT",
    "EXIT_INTERRUPTED",
    "UsageError",
    "err",
    "same_path",
    "check_output_file",
    "check_output_dir",
    "check_outputs",
]

EXIT_OK, EXIT_INTERNAL, EXIT_BAD_INPUT = 0, 1, 2
#: 128 + SIGINT, the shell's convention for a run stopped by Ctrl-C.
EXIT_INTERRUPTED = 130
PROG = "recompose"


class UsageError(Exception):
    """The command line asks for something that cannot be done; one line, exit 2."""


def err(message: str) -> None:
    """One line on stderr, prefixed with the program's name."""
    print(f"{PROG}: {message}", file=sys.stderr, flush=True)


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
