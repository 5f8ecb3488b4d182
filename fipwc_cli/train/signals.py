"""SIGINT and SIGTERM during training: a flag checked between steps (or ES generations), never an exception.

Installed explicitly whatever disposition was inherited, so a run started under ``nohup`` (or by a script's
``cmd &``, where SIGINT is ignored) still stops on Ctrl-C, and a scheduler's SIGTERM at a time limit saves a
checkpoint instead of ending the run at once. The handler only sets a flag: raising KeyboardInterrupt inside
numba-compiled code was what crashed ES (a segfault in ``draw_runs``: the exception surfaced while numba
unboxed a random generator). A second signal restores the default disposition and re-sends itself, which ends
the process at once, as a kill would: the last complete checkpoint stays usable (it is written atomically).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from contextlib import contextmanager

SIGNALS = tuple(s for s in (getattr(signal, "SIGINT", None), getattr(signal, "SIGTERM", None)) if s is not None)


class StopFlag:
    def __init__(self) -> None:
        self.signum: int | None = None

    def __bool__(self) -> bool:
        return self.signum is not None

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name if self.signum else ""


@contextmanager
def stop_on_signals(what: str = "the current step"):
    """Yield a :class:`StopFlag` that becomes true on the first SIGINT or SIGTERM (module docstring)."""
    flag = StopFlag()
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def handler(signum, frame) -> None:
        if flag.signum is not None:  # the second one: stop now, as a kill would
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return
        flag.signum = signum
        print(f"\n{signal.Signals(signum).name}: saving a checkpoint after {what}, then stopping "
              f"(send it again to stop at once)", file=sys.stderr, flush=True)

    old = {s: signal.signal(s, handler) for s in SIGNALS}
    try:
        yield flag
    finally:
        for s, h in old.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)
