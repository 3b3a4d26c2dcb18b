"""A progress bar with the simulated time and the rate, on rank 0 only (rich)."""

from __future__ import annotations

import contextlib

from mpi4py import MPI
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn


@contextlib.contextmanager
def progress_bar(t_end: float, label: str = "simulating", enabled: bool = True, every: int = 25):
    """Yields ``update(t)``; draws nothing when disabled or off rank 0."""
    if not enabled or MPI.COMM_WORLD.rank != 0:
        yield None
        return
    columns = (TextColumn("[bold]{task.description}"), BarColumn(),
               TextColumn("t = {task.completed:7.1f} / {task.total:g} ms"),
               TextColumn("{task.fields[rate]}"), TimeElapsedColumn(), TextColumn("eta"),
               TimeRemainingColumn())
    with Progress(*columns, console=Console(stderr=True), transient=False) as bar:
        task = bar.add_task(label, total=t_end, rate="")
        calls = 0

        def update(t: float):
            nonlocal calls
            calls += 1
            if calls % every == 0 or t >= t_end:
                speed = bar.tasks[0].speed
                rate = f"{speed:6.1f} ms/s" if speed else ""
                bar.update(task, completed=t, rate=rate)

        yield update
        bar.update(task, completed=bar.tasks[0].completed)
