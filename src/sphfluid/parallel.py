"""Run a Numba pass over particle ranges on all cores, from a persistent thread pool.

Why not ``numba.njit(parallel=True)``: on this project's reference machine (2 cores)
the parfor pipeline roughly triples compile time (measured: the force pass takes
2.8 s to compile serially and 7.2 s with ``parallel=True``), which breaks the
first-run budget of a few seconds. Instead every hot pass is a serial
``@njit(nogil=True)`` function over a particle range ``[start, stop)``; this module
splits the particles into one contiguous range per thread and runs the ranges
concurrently (Numba releases the GIL). Each particle's result depends only on its own
neighbour loop, never on the chunking, so results are bitwise identical for any
thread count.

The thread count is ``SPHFLUID_THREADS`` if set, else the number of usable cores.
"""

from __future__ import annotations

import os
import queue
import threading
import time
from typing import Any, Callable

# below this many particles, threading costs more than it saves
SERIAL_BELOW = 2048
# polls (each yields the GIL with sleep(0)) an idle worker makes before it blocks: a step's
# hand-off then finds it awake (docs/developer/performance.md)
SPIN = 300
_STOP = object()


def _default_threads() -> int:
    env = os.environ.get("SPHFLUID_THREADS")
    if env:
        return max(1, int(env))
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


class _Worker:
    """One persistent thread fed through a queue (lighter than concurrent.futures per call)."""

    def __init__(self, index: int):
        self.tasks: queue.SimpleQueue = queue.SimpleQueue()
        self.results: queue.SimpleQueue = queue.SimpleQueue()
        self.thread = threading.Thread(target=self._loop, name=f"sphfluid-{index}", daemon=True)
        self.thread.start()

    def _loop(self) -> None:
        while True:
            # spin (yielding the GIL) for a moment before sleeping: the next pass of a step
            # usually follows within a fraction of a millisecond, and waking a sleeping
            # thread costs tens of microseconds, which is most of a small pass
            item = None
            for _ in range(SPIN):
                try:
                    item = self.tasks.get_nowait()
                    break
                except queue.Empty:
                    time.sleep(0)
            if item is None:
                item = self.tasks.get()
            if item is _STOP:
                return
            func, args = item
            try:
                self.results.put((True, func(*args)))
            except BaseException as exc:  # handed to the caller, re-raised there
                self.results.put((False, exc))

    def stop(self) -> None:
        self.tasks.put(_STOP)
        self.thread.join()


_threads = _default_threads()
_workers: list[_Worker] = []
_lock = threading.Lock()


def threads() -> int:
    return _threads


def set_threads(n: int) -> None:
    """Change the number of threads (1 runs everything in the calling thread)."""
    global _threads, _workers
    n = max(1, int(n))
    with _lock:
        if n != _threads:
            for w in _workers:
                w.stop()
            _workers = []
        _threads = n


def ranges(n: int, parts: int) -> list[tuple[int, int]]:
    parts = max(1, min(parts, n)) if n else 1
    edges = [n * k // parts for k in range(parts + 1)]
    return [(edges[k], edges[k + 1]) for k in range(parts)]


def run(func: Callable[..., Any], n: int, *args: Any) -> list[Any]:
    """Call ``func(*args, start, stop)`` over [0, n) split across threads; results in range order."""
    return _run(func, n, args, False)


def run_indexed(func: Callable[..., Any], n: int, *args: Any) -> list[Any]:
    """As :func:`run`, calling ``func(*args, k, start, stop)`` with k the range's index (0 .. ranges - 1):
    for a pass that appends a variable number of records per particle into a region of its own (at most
    :func:`threads` ranges)."""
    return _run(func, n, args, True)


def _run(func, n, args, indexed):
    global _workers
    if _threads == 1 or n < SERIAL_BELOW or threading.current_thread() is not threading.main_thread():
        return [func(*args, 0, 0, n) if indexed else func(*args, 0, n)]
    if len(_workers) != _threads - 1:
        with _lock:
            while len(_workers) < _threads - 1:
                _workers.append(_Worker(len(_workers)))
    parts = ranges(n, _threads)
    for k, (w, (a, b)) in enumerate(zip(_workers, parts[1:])):
        w.tasks.put((func, args + ((k + 1, a, b) if indexed else (a, b))))
    first = func(*args, 0, *parts[0]) if indexed else func(*args, *parts[0])  # the calling thread takes a share too
    out = [first]
    error = None
    for w in _workers[: len(parts) - 1]:
        ok, value = w.results.get()
        if not ok and error is None:
            error = value
        out.append(value)
    if error is not None:
        raise error
    return out
