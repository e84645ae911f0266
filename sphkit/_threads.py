r"""Threads of the compiled loops: nogil kernels over index ranges, on one pool.

Every threaded loop of sphkit (the engine's density, h and force passes, the
neighbour search, the direct sum, the tree walk) is a numba function compiled
with ``nogil=True`` whose last two arguments are an index range
``[lo, hi)``; :func:`run` splits ``[0, n)`` into chunks and calls the kernel
on a pool of Python threads, which run it in parallel because it releases
the GIL. The pool (:class:`_Pool`) hands each call to its threads with one
lock per thread each way, no futures or queues: an empty threaded call
costs 45-78 us on this project's 2-core VM instead of 102-117 us with
``concurrent.futures.ThreadPoolExecutor`` (medians of 2000, in turns), and
the default collision makes about six such calls per step. There is one
pool per thread count, kept once made, so that callers on several Python
threads with different counts never find their pool shut down; a caller
that finds its pool busy (another thread's call, or a kernel calling
:func:`run` again) runs the kernel on its own thread, with the same
results. Each item (a particle, a leaf, a group) writes only its own
outputs, so the results do not depend on the number of threads or on the
chunks. The engine's passes cut their chunks by work (the neighbour
lists' lengths), not by particle count: in a collision's debris a few
particles with a thousand neighbours each would otherwise land in one
chunk, and the other thread would wait.

Why not numba's ``parallel=True`` (``prange``): compiling a parallel loop
costs several times more than compiling the same loop serially, and the
compile is paid on the first run after installing. Timed with the tree
walk from a cold cache (benchmarks/README.md, "Timings formerly in
docstrings"): several times the compile of ``nogil`` and this pool, at
the same speed afterwards and with bit-identical results.

The thread count: :func:`set_threads` (``sphkit.set_threads``), else the
environment variable ``SPHKIT_THREADS``, else every core this process may
use. ``sphkit run --threads N`` sets it.
"""
from __future__ import annotations

import os
import threading
import weakref

from .errors import ParameterError

__all__ = ["set_threads", "threads", "max_threads", "run"]

_wanted: int | None = None
#: the pools by number of worker threads: made on first use and kept (a few
#: daemon threads each), so that a caller never finds its pool shut down by
#: another thread's call with another thread count
_pools: dict = {}
_lock = threading.Lock()
#: the chunks of the last call with ``cost``: (weak reference to the cost
#: array, n, chunks, bounds)
_last_cut = (None, 0, 0, None)


def max_threads() -> int:
    """Cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _env_threads():
    raw = os.environ.get("SPHKIT_THREADS")
    if raw is None or raw.strip() == "":
        return None
    try:
        n = int(raw)
    except ValueError:
        raise ParameterError(f"SPHKIT_THREADS = {raw!r}; expected a whole number >= 1") from None
    if n < 1:
        raise ParameterError(f"SPHKIT_THREADS = {raw!r}; expected a whole number >= 1")
    return n


def set_threads(n: int | None) -> None:
    """Number of threads of the compiled loops (``None``: every core).

    Overrides ``SPHKIT_THREADS``. Results do not depend on it.
    """
    global _wanted
    import numbers
    if n is not None and (isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 1):
        raise ParameterError(f"threads = {n!r}; expected a whole number >= 1 or None")
    if n is not None and int(n) > max_threads():
        raise ParameterError(f"threads = {n}; this machine allows at most {max_threads()}")
    _wanted = None if n is None else int(n)


#: the O(N) passes over particles (the force pass's table, the drift, the
#: wrap, the reorderings) run on one thread below this many particles: at 1200
#: the table's pass is ~0.05 ms of work, while handing it to the pool costs
#: several times that on this project's machine (measured for the table, not
#: pass by pass for the others, which are of the same kind)
PARTICLES_SERIAL_BELOW = 20_000


def threads_for(n: int) -> int:
    """Threads for an O(n) pass over particles: one below :data:`PARTICLES_SERIAL_BELOW`,
    else :func:`threads`. The results are the same either way (each particle's
    values are computed alone)."""
    return 1 if n < PARTICLES_SERIAL_BELOW else threads()


def threads() -> int:
    """Threads the compiled loops will use."""
    n = _wanted if _wanted is not None else _env_threads()
    top = max_threads()
    if n is None:
        return top
    if n > top:
        raise ParameterError(f"threads = {n} (SPHKIT_THREADS); this machine allows at most {top}")
    return n


class _Pool:
    """``n`` worker threads that each run the same job, handed over by locks.

    Lighter than :class:`concurrent.futures.ThreadPoolExecutor` (no futures,
    queues or condition variables per call): each worker blocks on its own
    ``go`` lock, runs the job and releases its ``done`` lock. On this
    project's 2-core VM a threaded call of an empty kernel took 70-210 us
    with the executor (most of it the submit and the wait for the result).
    One caller at a time (:func:`run` takes :attr:`busy`; a second caller
    meanwhile, or a kernel calling :func:`run` again, runs on its own thread).
    """

    def __init__(self, n):
        self.n = n
        self.broken = False
        self.busy = threading.Lock()
        self.job = None
        self.errors = [None] * n
        self.go = [threading.Lock() for _ in range(n)]
        self.done = [threading.Lock() for _ in range(n)]
        for lock in self.go + self.done:
            lock.acquire()
        for w in range(n):
            threading.Thread(target=self._loop, args=(w,), name=f"sphkit-{w}",
                             daemon=True).start()

    def _loop(self, w):
        while True:
            self.go[w].acquire()
            try:
                self.job()
            except BaseException as exc:  # handed to the caller
                self.errors[w] = exc
            finally:
                self.done[w].release()

    def call(self, job):
        """Run ``job()`` on every worker and in the calling thread; returns when
        all have finished, raising the first exception any of them raised."""
        self.job = job
        for lock in self.go:
            lock.release()
        first = None
        try:
            job()
        except BaseException as exc:
            first = exc
        try:
            for lock in self.done:
                lock.acquire()
        except BaseException:
            # interrupted (Ctrl-C) while workers still run: their locks are now
            # out of step, so this pool is never used again (its threads finish
            # the chunk in hand and then wait forever, as daemons)
            self.broken = True
            raise
        errors, self.errors = self.errors, [None] * self.n
        self.job = None
        for exc in [first] + errors:
            if exc is not None:
                raise exc


def _forget_pool():
    """In a forked child: the parent's pool threads do not exist there."""
    global _pools, _lock
    _pools = {}
    _lock = threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_pool)


def _get_pool(n):
    """The pool of ``n`` worker threads (made on first use; a pool whose call
    was interrupted is replaced)."""
    with _lock:
        pool = _pools.get(n)
        if pool is None or pool.broken:
            pool = _pools[n] = _Pool(n)
        return pool


def run(kernel, n: int, *args, nthreads: int | None = None, chunks_per_thread: int = 4,
        cost=None) -> None:
    """Call ``kernel(*args, lo, hi)`` over ``[0, n)`` on ``nthreads`` threads.

    ``nthreads`` defaults to :func:`threads`; with one thread (or ``n`` too
    small to split) the kernel runs once, in the calling thread, over the
    whole range. Otherwise ``[0, n)`` is cut into ``chunks_per_thread`` chunks
    per thread, which the calling thread and ``nthreads - 1`` pool threads
    take one after the other (uneven work balances across them); the call
    returns when every chunk has finished, and an exception in a chunk is
    raised here.

    ``cost`` (optional, length ``n + 1``, non-decreasing): the cumulative work
    up to each item, e.g. a CSR neighbour list's offsets. The chunks then
    carry equal work instead of equal numbers of items: a few particles with
    a thousand neighbours each (a planet's debris) no longer land in one
    chunk. The results are the same for any chunks.
    """
    nt = threads() if nthreads is None else int(nthreads)
    if nt <= 1 or n < 2:
        kernel(*args, 0, n)
        return
    k = min(n, nt * chunks_per_thread)
    if cost is not None and cost[n] > cost[0]:
        global _last_cut
        last = _last_cut
        if last[0] is not None and last[0]() is cost and last[1] == n and last[2] == k:
            # the same cost array again (the density and force passes over one
            # set of lists): the same chunks; were the array changed in place
            # since, the chunks would only balance worse, the results the same
            bounds = last[3]
        else:
            import numpy as np
            total = float(cost[n] - cost[0])
            marks = cost[0] + total * np.arange(k + 1) / k
            bounds = np.searchsorted(cost[:n + 1], marks).tolist()
            bounds[0], bounds[-1] = 0, n
            try:
                _last_cut = (weakref.ref(cost), n, k, bounds)   # (not kept alive here)
            except TypeError:                                   # a list, say
                _last_cut = (None, 0, 0, None)
    else:
        bounds = [n * c // k for c in range(k + 1)]
    chunks = iter(range(k))          # shared: each thread takes the next chunk

    def take():
        for c in chunks:
            if bounds[c + 1] > bounds[c]:
                kernel(*args, bounds[c], bounds[c + 1])

    pool = _get_pool(nt - 1)
    if not pool.busy.acquire(blocking=False):
        # another thread's call holds the pool (e.g. two simulations in one
        # process): run here, on this thread alone (the same results)
        kernel(*args, 0, n)
        return
    try:
        # the calling thread works too: nt - 1 pool threads help it
        pool.call(take)
    finally:
        pool.busy.release()
