"""Worker processes that stop when their job does.

``concurrent.futures.ProcessPoolExecutor`` used as a context manager waits, on the way out, for
every job already submitted, and its workers outlive a parent killed by a signal: a benchmark
whose first round raised went on to play all the others before the error was reported, and a
``kill`` of ``gpd dataset sim`` left its two workers labelling scenes for minutes.

:func:`process_pool` is that executor (``spawn`` start method, every worker one process) with
both ends closed: leaving its block by an exception (a job's error, Ctrl-C, SIGTERM under
:func:`sigterm_interrupts`) cancels the jobs not started and terminates the workers, and each
worker exits by itself within :data:`PARENT_POLL` seconds once its parent is gone (a parent
killed by SIGKILL runs no cleanup).
"""
from __future__ import annotations

import contextlib
import functools
import os
import signal
import threading
import time

#: Seconds between a worker's checks that the process that started it is still its parent.
PARENT_POLL = 1.0

#: Seconds :func:`process_pool` waits for a terminated worker before it kills it.
TERMINATE_GRACE = 5.0


class Terminated(KeyboardInterrupt):
    """Raised in the main thread by SIGTERM under :func:`sigterm_interrupts`: an interrupt, so
    whatever cleans up after Ctrl-C (temporary files, worker processes) runs for it too."""


#: Interrupts that arrived inside :func:`_uninterrupted` sections, raised when the outermost ends.
_held: list = []
_depth = [0]


@contextlib.contextmanager
def sigterm_interrupts():
    """Within the block, SIGTERM raises :class:`Terminated` in the main thread instead of ending
    the process on the spot, and SIGINT raises KeyboardInterrupt as usual; either waits until a
    worker being started has been handed all it needs (:func:`process_pool`), since an
    exception in the middle of that leaves the new process a cut-short start-up message and a
    traceback on stderr. The previous handlers are restored after. Outside the main thread
    (where Python cannot install handlers) the block runs unchanged."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        exc = Terminated(f"signal {signum}") if signum == signal.SIGTERM else KeyboardInterrupt()
        if _depth[0]:
            _held.append(exc)
            return
        raise exc

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


@contextlib.contextmanager
def _uninterrupted():
    """Hold the interrupts :func:`sigterm_interrupts` turns into exceptions until the block
    ends, then raise the first of them."""
    _depth[0] += 1
    try:
        yield
    finally:
        _depth[0] -= 1
        if not _depth[0] and _held:
            exc = _held[0]
            _held.clear()
            raise exc


def _watch_parent(parent: int, poll: float) -> None:
    while True:
        time.sleep(poll)
        if os.getppid() != parent:
            os._exit(1)


def _start_worker(parent: int, poll: float, initializer, initargs) -> None:
    threading.Thread(target=_watch_parent, args=(parent, poll), name="gpd-parent-watch", daemon=True).start()
    if initializer is not None:
        initializer(*initargs)


def _stop(executor) -> None:
    """Cancel the jobs not started and end the workers now (terminate, then kill after
    :data:`TERMINATE_GRACE` seconds)."""
    # The executor names its processes only privately before Python 3.14 (terminate_workers).
    processes = list((getattr(executor, "_processes", None) or {}).values())
    executor.shutdown(wait=False, cancel_futures=True)
    for p in processes:
        if p.is_alive():
            p.terminate()
    deadline = time.monotonic() + TERMINATE_GRACE
    for p in processes:
        p.join(max(0.0, deadline - time.monotonic()))
        if p.is_alive():
            p.kill()
            p.join()


@functools.lru_cache(maxsize=None)
def _executor_class():
    """The executor class, made on first use (importing multiprocessing is no work for import time)."""
    from concurrent.futures import ProcessPoolExecutor

    class Executor(ProcessPoolExecutor):
        """``submit`` starts a worker when one is missing; it runs uninterrupted (:func:`_uninterrupted`)."""

        def submit(self, fn, /, *args, **kwargs):
            with _uninterrupted():
                return super().submit(fn, *args, **kwargs)

    return Executor


@contextlib.contextmanager
def process_pool(workers: int, initializer=None, initargs: tuple = (), poll: float = PARENT_POLL):
    """A ``ProcessPoolExecutor`` of ``workers`` spawned processes, each running
    ``initializer(*initargs)`` first. Leaving the block normally waits for the submitted jobs, as
    the executor does; leaving it by any exception cancels the jobs not started, terminates the
    workers and re-raises. Each worker also exits by itself within ``poll`` seconds of its
    parent's death."""
    import multiprocessing

    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"process_pool: workers must be a positive integer, got {workers!r}")
    with _uninterrupted():
        executor = _executor_class()(workers, mp_context=multiprocessing.get_context("spawn"), initializer=_start_worker,
                                     initargs=(os.getpid(), float(poll), initializer, tuple(initargs)))
    try:
        yield executor
    except BaseException:
        _stop(executor)
        raise
    executor.shutdown(wait=True)


__all__ = ["PARENT_POLL", "TERMINATE_GRACE", "Terminated", "process_pool", "sigterm_interrupts"]
