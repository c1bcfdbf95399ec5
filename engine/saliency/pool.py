"""Threads for GBVS's exact graph step: a shared pool and on-demand block jobs.

:func:`shared_pool` is one process-wide :class:`~concurrent.futures.ThreadPoolExecutor`,
created on first use. A :class:`BlockJob` splits one computation into numbered blocks
that any number of threads claim one at a time; the calling thread always joins in,
so a pool thread that is slow to be scheduled costs nothing.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from concurrent.futures import Executor, ThreadPoolExecutor

__all__ = ["BlockJob", "shared_pool", "usable_cores"]


def usable_cores() -> int:
    """Cores this process may run on (its affinity mask), at least 1.

    Examples
    --------
    >>> usable_cores() >= 1
    True
    """
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not on Linux
        return max(1, os.cpu_count() or 1)


_POOL_LOCK = threading.Lock()
_POOL: ThreadPoolExecutor | None = None
_POOL_SIZE = 0


def shared_pool(n: int) -> ThreadPoolExecutor:
    """A process-wide pool of at least n threads, created on first use.

    Callers also work on their own thread, so ``n - 1`` workers would do;
    the spare keeps concurrent callers from queueing behind each other.
    Asking for more threads than the pool has replaces it (the old one
    finishes its queued work and is shut down).

    Examples
    --------
    >>> shared_pool(2) is shared_pool(1)
    True
    """
    global _POOL, _POOL_SIZE
    with _POOL_LOCK:
        if _POOL is None or _POOL_SIZE < n:
            old = _POOL
            _POOL = ThreadPoolExecutor(max_workers=n, thread_name_prefix="gbvs")
            _POOL_SIZE = n
            if old is not None:
                old.shutdown(wait=False)
        return _POOL


class BlockJob:
    """Blocks ``0 .. n_blocks - 1`` of one computation, claimed on demand.

    Any number of threads call :meth:`work`; each claims the next unclaimed
    block until none is left. The caller joins in and then waits only for
    blocks already claimed, so a pool thread that is slow to be scheduled
    (another process holds the second core) costs nothing: the caller
    simply does all the blocks. Each block runs exactly once, so the result
    does not depend on which thread ran which block as long as blocks write
    disjoint outputs.

    Parameters
    ----------
    n_blocks : int
    make_worker : callable
        Called once per thread that gets at least one block, on that thread;
        returns ``run(i)``, which computes block ``i`` (per-thread scratch
        buffers live in its closure).

    Examples
    --------
    >>> out = [0] * 5
    >>> def make_worker():
    ...     def run(i):
    ...         out[i] = i * i
    ...     return run
    >>> BlockJob(5, make_worker).run(shared_pool(2), n_workers=2)
    >>> out
    [0, 1, 4, 9, 16]
    """

    def __init__(
        self, n_blocks: int, make_worker: Callable[[], Callable[[int], None]]
    ) -> None:
        self.n_blocks = n_blocks
        self._make_worker = make_worker
        self._lock = threading.Lock()
        self._next = 0
        self._done = 0
        self._finished = threading.Event()
        self._error: BaseException | None = None
        if n_blocks <= 0:
            self._finished.set()

    def _claim(self) -> int | None:
        with self._lock:
            if self._next >= self.n_blocks or self._error is not None:
                return None
            i = self._next
            self._next += 1
            return i

    def _finish(self) -> None:
        with self._lock:
            self._done += 1
            if self._done == self.n_blocks:
                self._finished.set()

    def work(self) -> None:
        """Claim and run blocks on this thread until none is left."""
        run = None
        try:
            while (i := self._claim()) is not None:
                if run is None:
                    run = self._make_worker()
                run(i)
                self._finish()
        except BaseException as exc:  # handed to the waiting caller
            with self._lock:
                self._error = exc
            self._finished.set()
            raise

    def wait(self) -> None:
        """Block until every block is done; re-raise a worker's exception."""
        self._finished.wait()
        if self._error is not None:
            raise self._error

    def run(self, executor: Executor | None = None, n_workers: int = 1) -> None:
        """Run every block: ``n_workers - 1`` helpers from ``executor`` and the caller.

        Parameters
        ----------
        executor : concurrent.futures.Executor, optional
            None, or ``n_workers`` <= 1, or a single block: the calling thread
            does everything.
        n_workers : int, optional
            Threads in all, the caller included.
        """
        if executor is not None and n_workers > 1 and self.n_blocks > 1:
            for _ in range(n_workers - 1):
                executor.submit(self.work)
        self.work()
        self.wait()
