"""A rich progress bar that degrades to nothing when disabled or not on a terminal."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager


@contextmanager
def progress_bar(description: str, total: int, enabled: bool = True) -> Iterator[Callable[[int], None]]:
    """Yield ``advance(n)``; shows run-steps done, rate and time left on stderr."""
    if not enabled:
        yield lambda n: None
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    console = Console(stderr=True)
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("run-steps"), TimeRemainingColumn(), console=console,
                  transient=not console.is_terminal, disable=not console.is_terminal) as prog:
        task = prog.add_task(description, total=total)
        pending = [0]

        def advance(n: int) -> None:
            # Batch refreshes: rich's per-call overhead is small but not free at 1000 calls/chunk.
            pending[0] += n
            if pending[0] >= total // 200 or pending[0] >= total:
                prog.advance(task, pending[0])
                pending[0] = 0

        yield advance
