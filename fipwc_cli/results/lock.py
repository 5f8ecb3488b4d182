"""One writer per folder: an exclusive ``flock`` on ``<folder>/.lock``, which holds the writer's pid.

A second writer of the same study (or training run) waits for the first to finish, saying once which process
it waits for, and then sees its finished work (a complete study is reused). Readers take no lock. The lock is
the kernel's: it is released when its process ends, however it ends, so a killed writer never leaves a stale
lock. Where ``fcntl`` is missing (Windows) or the file system ignores ``flock`` (some network file systems),
there is no lock.
"""

from __future__ import annotations

import os
import time
from contextlib import contextmanager
from pathlib import Path

from fipwc_cli.errors import UserError
from fipwc_cli.logs import info

LOCK = ".lock"  # hidden: pyarrow and the catalog skip it
POLL_S = 0.2


def holder(path: Path) -> str:
    """The pid written into a lock file (or 'an unknown process')."""
    try:
        pid = Path(path).read_text().strip()
    except OSError:
        pid = ""
    return f"process {pid}" if pid.isdigit() else "an unknown process"


@contextmanager
def exclusive(folder: Path, what: str, wait: bool = True):
    """Hold the lock of ``folder`` for the ``with`` block. If another process holds it: wait for it (saying so)
    when ``wait``, else raise a one-line :class:`UserError` naming the holder's pid."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / LOCK
    fh = open(path, "a+")  # closed in finally (that releases the lock)
    try:
        said = False
        while True:
            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if not wait:
                    raise UserError(f"{what} {folder} is being written by {holder(path)}; wait for it to finish "
                                    f"(or stop it) and rerun") from None
                if not said:
                    info(f"{what} {folder.name} is being written by {holder(path)}; waiting for it to finish "
                         f"(Ctrl-C stops waiting)")
                    said = True
                time.sleep(POLL_S)
        fh.seek(0)
        fh.truncate()
        fh.write(f"{os.getpid()}\n")
        fh.flush()
        yield
    finally:
        fh.close()
