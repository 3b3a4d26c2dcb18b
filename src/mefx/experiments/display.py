"""Progress of a sweep as it runs: one bar for its cases and one for each case running
(its simulated time), drawn on rank 0's stderr.

Cases run in other processes (or on other ranks), so each case writes its progress to a
small file in its folder (:class:`ProgressFile`, an observer) and the scheduling process
draws the bars from those files and from the ``result.json`` / ``error.json`` that the
sweep engine writes when a case ends (:class:`LiveProgress`).
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

from rich.console import Console
from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                           TimeElapsedColumn, TimeRemainingColumn)

from mefx.experiments.sweep import ERROR_FILE, RESULT_FILE
from mefx.io import atomic

PROGRESS_FILE = "progress.json"


class ProgressFile:
    """Observer: writes {"t_ms", "t_end_ms", "wall_s"} to ``path`` at most every
    ``interval_s`` seconds of wall time, and at the end."""

    category = "output"

    def __init__(self, path: Path, t_end: float, interval_s: float = 0.5):
        self.path, self.t_end, self.interval = Path(path), float(t_end), interval_s

    def start(self, sim):
        self._t0 = self._last = time.perf_counter()
        self._write(sim.t)

    def _write(self, t: float):
        atomic.write_json(self.path, {"t_ms": t, "t_end_ms": self.t_end,
                                      "wall_s": time.perf_counter() - self._t0}, end="")

    def after_step(self, sim):
        now = time.perf_counter()
        if now - self._last >= self.interval:
            self._last = now
            self._write(sim.t)

    def finish(self, sim):
        self._write(sim.t)
        return {}


class LiveProgress:
    """Context manager drawing the bars of the sweep over ``keys`` in ``folder`` (a
    thread polls the case folders every ``poll_s`` seconds). Disabled: draws nothing."""

    def __init__(self, folder: Path, keys, label: str, enabled: bool = True,
                 poll_s: float = 0.5):
        self.folder, self.keys, self.label = Path(folder), list(keys), label
        self.enabled, self.poll_s = enabled, poll_s
        self._stop = threading.Event()

    def __enter__(self):
        if not self.enabled:
            return self
        self._since = time.time()
        columns = (TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                   TextColumn("{task.fields[info]}"), TimeElapsedColumn(), TextColumn("eta"),
                   TimeRemainingColumn())
        self._bar = Progress(*columns, console=Console(stderr=True), transient=False)
        self._bar.start()
        self._sweep = self._bar.add_task(self.label, total=len(self.keys), info="cases")
        self._running: dict[str, int] = {}
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc):
        if not self.enabled:
            return False
        self._stop.set()
        self._thread.join()
        self._refresh()
        for task in self._running.values():
            self._bar.remove_task(task)
        self._bar.stop()
        return False

    def _loop(self):
        while not self._stop.wait(self.poll_s):
            try:
                self._refresh()
            except Exception:   # a half-written file, a folder being emptied: next time
                pass

    def _refresh(self):
        done = 0
        for key in self.keys:
            d = self.folder / key
            finished = (d / RESULT_FILE).exists() or (d / ERROR_FILE).exists()
            prog = d / PROGRESS_FILE
            if finished:
                done += 1
            if finished or not prog.exists() or prog.stat().st_mtime < self._since:
                if key in self._running:
                    self._bar.remove_task(self._running.pop(key))
                continue
            p = json.loads(prog.read_text())
            if key not in self._running:
                self._running[key] = self._bar.add_task(f"  {key}", total=p["t_end_ms"],
                                                        info="ms")
            self._bar.update(self._running[key], completed=p["t_ms"], total=p["t_end_ms"])
        self._bar.update(self._sweep, completed=done)
