"""Log lines that also reach Hydra's ``<job>.log``: progress at a modest rate, summaries, output paths.

Under Hydra the ``fipwc`` logger writes to the console (plain message, stdout) and to the job's log
file (time-stamped); ``conf/config.yaml`` sets that up. A record logged with ``file_only=True`` skips the
console: on a terminal the progress bar already shows what the log file gets as lines. Outside Hydra
(library use, tests) nothing is configured and INFO lines are dropped, as for any library.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

log = logging.getLogger("fipwc")


class ConsoleFilter(logging.Filter):
    """Drops records meant for the log file only (``extra={"file_only": True}``) from a console handler."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not getattr(record, "file_only", False)


def info(msg: str, file_only: bool = False) -> None:
    log.info(msg, extra={"file_only": file_only})


class ProgressLog:
    """Progress as log lines: one each time another ``every`` share of ``total`` is done, or after
    ``interval`` seconds without a line, and one at the end. Cluster jobs get a readable log, not a bar."""

    def __init__(self, what: str, total: int, unit: str, to_console: bool, every: float = 0.1,
                 interval: float = 30.0, clock: Callable[[], float] = time.monotonic) -> None:
        self.what, self.total, self.unit, self.file_only = what, max(1, int(total)), unit, not to_console
        self.step = max(1, int(self.total * every))
        self.interval, self.clock = interval, clock
        self.t0 = self.last_t = clock()
        self.next_mark = self.step
        self.done = 0
        self.start: int | None = None  # the first count reported: work done before this session (resumption)

    def update(self, done: int) -> None:
        """Report ``done`` units out of ``total`` (a line only if a mark or the interval was passed)."""
        if self.start is None:
            self.start = int(done)
        self.done = int(done)
        now = self.clock()
        if self.done >= self.next_mark or self.done >= self.total or now - self.last_t >= self.interval:
            if self.done == self.start and self.done < self.total:
                # The work a resumed run already had: no line for it, the next one at the next mark.
                self.next_mark = (self.done // self.step + 1) * self.step
                return
            self.next_mark = (self.done // self.step + 1) * self.step
            self.last_t = now
            rate = (self.done - self.start) / max(now - self.t0, 1e-9)
            left = (self.total - self.done) / rate if rate > 0 else float("nan")
            eta = f", about {left:,.0f} s left" if self.done < self.total and left == left else ""
            info(f"{self.what}: {self.done:,}/{self.total:,} {self.unit} ({100 * self.done / self.total:.0f}%)"
                 f"{eta}", file_only=self.file_only)
