"""Worker processes for a Monte Carlo study, and its Ctrl-C handling.

* :func:`sigint_after_chunk`: the first Ctrl-C becomes a flag the study checks between chunks; a second aborts.
* :func:`run_parallel`: jobs in spawned worker processes that die with their parent (:func:`die_with_parent`);
  after a first Ctrl-C the queued jobs are cancelled, the running ones finish and are kept.

Nothing here knows what a job does: the task is a module-level function (pickled by name), so this module
imports nothing of fipwc's.
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Callable, Iterable
from contextlib import contextmanager


@contextmanager
def sigint_after_chunk():
    """Turn the first Ctrl-C into a flag checked between chunks; a second one aborts at once."""
    state = {"hit": False}
    if not hasattr(signal, "SIGINT") or signal.getsignal(signal.SIGINT) is None:
        yield state
        return

    def handler(signum, frame):
        if state["hit"]:
            raise KeyboardInterrupt
        state["hit"] = True
        print("\nInterrupted: finishing the current chunk (Ctrl-C again to abort now)...", file=sys.stderr)

    try:
        old = signal.signal(signal.SIGINT, handler)
    except ValueError:  # not the main thread (e.g. a launcher's worker thread)
        yield state
        return
    try:
        yield state
    finally:
        signal.signal(signal.SIGINT, old)


def die_with_parent(parent: int) -> None:
    """Worker-process initializer: end this worker when its parent dies (a SIGKILL of ``fipwc mc`` leaves no
    orphan writing parts), and leave Ctrl-C to the parent (it stops the study after the running chunks)."""
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG: the kernel kills us with the parent
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)

    def watch() -> None:  # every platform: poll the parent's pid
        import time

        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="fipwc-parent-watch", daemon=True).start()


def threads_per_worker(workers: int) -> int:
    """Each worker's share of ``FIPWC_THREADS`` (default: the CPU count), at least one."""
    return max(1, int(os.environ.get("FIPWC_THREADS", os.cpu_count() or 1)) // workers)


def run_parallel(task: Callable, jobs: Iterable[tuple], workers: int, sig: dict, on_result: Callable,
                 stop: Callable[[], None]) -> None:
    """``task(*job)`` for every job in ``workers`` spawned processes; ``on_result(result)`` in this process as
    each one finishes. Once ``sig["hit"]`` (a first Ctrl-C), the jobs not started are cancelled, those running
    finish (their results are passed on too) and ``stop()`` is called."""
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    # spawn, not fork: torch and numba keep thread pools that do not survive a fork.
    with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=die_with_parent,
                             initargs=(os.getpid(),)) as ex:
        pending = {ex.submit(task, *job) for job in jobs}
        while pending:
            done, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
            for f in done:
                on_result(f.result())
            if sig["hit"] and pending:
                for f in pending:
                    f.cancel()
                for f in wait(pending).done:
                    if not f.cancelled() and f.exception() is None:
                        on_result(f.result())
                stop()
