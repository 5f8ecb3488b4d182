"""A rich progress bar on a terminal, and rate-limited progress log lines everywhere (see :mod:`logs`)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager


@contextmanager
def progress_bar(description: str, total: int, enabled: bool = True, unit: str = "run-steps"
                 ) -> Iterator[Callable[[int], None]]:
    """Yield ``advance(n)``. On a terminal: a bar of ``unit`` done, rate and time left on stderr, and the
    same progress as lines in the log file only. Off a terminal (cluster jobs, pipes): no bar, and the
    lines go to the console too, about every 10% or 30 s."""
    if not enabled:
        yield lambda n: None
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    from fipwc_cli.logs import ProgressLog

    console = Console(stderr=True)
    plog = ProgressLog(description, total, unit, to_console=not console.is_terminal)
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TextColumn(unit), TimeRemainingColumn(), console=console,
                  transient=not console.is_terminal, disable=not console.is_terminal) as prog:
        task = prog.add_task(description, total=total)
        pending, done = [0], [0]

        def advance(n: int) -> None:
            # Batch refreshes: rich's per-call overhead is small but not free at 1000 calls/chunk.
            pending[0] += n
            if pending[0] >= total // 200 or done[0] + pending[0] >= total:
                prog.advance(task, pending[0])
                done[0] += pending[0]
                pending[0] = 0
                plog.update(done[0])

        yield advance
