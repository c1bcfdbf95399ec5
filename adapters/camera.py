"""A live camera as an iterator of frames, and the newest-frame-wins hand-over for a
viewfinder loop that is slower than the camera.

The engine runs on one thread (the consumer's); only the capture runs on the reader
thread of :class:`LatestFrame`.
"""

from __future__ import annotations

import threading
from collections import deque
from typing import Iterable, Iterator

import cv2
import numpy as np

from ._common import QuietStderr
from .files import InputError

__all__ = ["CameraError", "CameraStream", "iter_camera", "LatestFrame"]


class CameraError(InputError):
    """A camera cannot be opened; the message is one line for stderr."""

    def __init__(self, index, message: str) -> None:
        Exception.__init__(self, message)
        self.source = f"camera {index}"
        self.index = index


class CameraStream:
    """Frames of a live camera as ``(index, frame)``, until the camera stops.

    Parameters
    ----------
    source : int or capture
        A camera index for ``cv2.VideoCapture(index)``, or an object with the same
        ``isOpened()``, ``read()`` and ``release()`` (an opened capture, a test double).
    max_failures : int, optional
        Consecutive failed reads after which the camera counts as gone (a single
        dropped read is common on USB cameras).

    After the loop, ``lost`` says whether the camera went away (rather than the
    caller stopping), and ``reason`` says so in one line.

    Raises
    ------
    CameraError
        At construction: "no camera N" when the camera cannot be opened.
    """

    def __init__(self, source=0, *, max_failures: int = 5) -> None:
        if isinstance(max_failures, bool) or not isinstance(max_failures, int) or max_failures < 1:
            raise ValueError(f"max_failures must be an int >= 1, got {max_failures!r}")
        if isinstance(source, bool):
            raise ValueError(f"source must be a camera index or a capture, got {source!r}")
        self.max_failures = max_failures
        if isinstance(source, int):
            if source < 0:
                raise ValueError(f"source must be a camera index >= 0, got {source}")
            self.index = source
            with QuietStderr():  # OpenCV warns per backend it tries
                cap = cv2.VideoCapture(source)
            if not cap.isOpened():
                cap.release()
                raise CameraError(source, f"no camera {source} (cv2.VideoCapture({source}) cannot open it)")
            try:  # keep the driver's queue short: a viewfinder wants the newest frame
                cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)
            except cv2.error:
                pass
        else:
            self.index = getattr(source, "index", None)
            cap = source
            if not cap.isOpened():
                raise CameraError(self.index, f"no camera {self.index if self.index is not None else ''}"
                                  .rstrip() + " (the capture is not open)")
        self._cap = cap
        self.frames_read = 0
        self.lost = False
        self.reason: str | None = None

    def __iter__(self) -> "CameraStream":
        return self

    def __next__(self) -> tuple[int, np.ndarray]:
        if self._cap is None:
            raise StopIteration
        for _ in range(self.max_failures):
            ok, frame = self._cap.read()
            if ok and frame is not None:
                index = self.frames_read
                self.frames_read += 1
                return index, frame
        self.lost = True
        self.reason = (f"camera {self.index} stopped sending frames after {self.frames_read} "
                       f"({self.max_failures} failed reads in a row): unplugged or in use?")
        self.close()
        raise StopIteration

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None

    def __enter__(self) -> "CameraStream":
        return self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False


def iter_camera(index: int = 0, *, max_failures: int = 5) -> CameraStream:
    """Open camera ``index`` and iterate over its frames as ``(index, frame)``.

    Raises :class:`CameraError` ("no camera N") at once if it cannot be opened; when
    the camera disappears mid-stream the loop ends and ``stream.lost`` is true.
    """
    return CameraStream(index, max_failures=max_failures)


_END = object()


class LatestFrame:
    """Hand items from a fast producer to a slow consumer; the newest item wins.

    A reader thread pulls from ``items`` (a :class:`CameraStream`, say) into a queue of
    at most ``maxsize`` items; when it is full the oldest item is dropped and counted
    in ``dropped``. Iterating yields the items the consumer got, in order, and ends
    when the producer ends and the queue is empty. An exception in the producer is
    raised in the consumer.

    Examples
    --------
    >>> with LatestFrame(iter(range(3))) as latest:
    ...     got = list(latest)
    >>> got[-1], latest.received, latest.dropped + len(got)
    (2, 3, 3)
    """

    def __init__(self, items: Iterable, *, maxsize: int = 1) -> None:
        if maxsize not in (1, 2):
            raise ValueError(f"maxsize must be 1 or 2, got {maxsize!r}")
        self.maxsize = maxsize
        self.received = 0
        self.dropped = 0
        self._items = items
        self._queue: deque = deque()
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._done = False
        self._error: BaseException | None = None
        self._thread: threading.Thread | None = None

    def start(self) -> "LatestFrame":
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="LatestFrame", daemon=True)
            self._thread.start()
        return self

    def _run(self) -> None:
        it = iter(self._items)
        try:
            for item in it:
                if self._stop.is_set():
                    break
                with self._cond:
                    if len(self._queue) >= self.maxsize:
                        self._queue.popleft()
                        self.dropped += 1
                    self._queue.append(item)
                    self.received += 1
                    self._cond.notify()
        except BaseException as e:  # handed to the consumer, not lost on this thread
            self._error = e
        finally:
            close = getattr(it, "close", None)
            if close is not None:
                close()
            with self._cond:
                self._done = True
                self._cond.notify_all()

    def get(self, timeout: float | None = None):
        """The oldest item still queued (the newest, with ``maxsize=1``); wait for one.

        Raises ``StopIteration`` when the producer has ended and nothing is left, and
        ``TimeoutError`` when nothing came within ``timeout`` seconds.
        """
        self.start()
        with self._cond:
            if not self._cond.wait_for(lambda: self._queue or self._done, timeout):
                raise TimeoutError(f"no frame within {timeout} s")
            if self._queue:
                return self._queue.popleft()
        if self._error is not None:
            err, self._error = self._error, None
            raise err
        raise StopIteration

    def __iter__(self) -> Iterator:
        while True:
            try:
                yield self.get()
            except StopIteration:
                return

    def close(self, timeout: float = 2.0) -> None:
        """Ask the reader thread to stop and wait for it (it may be blocked in a read).

        The thread closes ``items`` (releases the camera) as it ends; ``alive`` says
        whether it is still running after ``timeout`` seconds.
        """
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)

    @property
    def alive(self) -> bool:
        """Whether the reader thread is still running."""
        return self._thread is not None and self._thread.is_alive()

    def __enter__(self) -> "LatestFrame":
        return self.start()

    def __exit__(self, *exc) -> bool:
        self.close()
        return False
