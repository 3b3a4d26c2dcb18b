"""Run the cases of an experiment in parallel and resumably, on executors that already
exist (no scheduler of our own).

A *case* is one simulation: one (D1, G_s) point of a CV sweep, one t_S2 of a window
search. :func:`run_cases` runs ``fn(params, case_dir)`` once per :class:`Case`, each in
its own folder ``<folder>/<key>/``, and keeps what it returned in
``<folder>/<key>/result.json`` (written to a temporary file, then renamed over, so the
file is complete or absent), together with the params it was run with:

* a rerun skips every case whose ``result.json`` holds the same params (compared as
  canonical JSON) and reads its result back; one whose params differ is recomputed, with a
  warning on the ``mefx.experiments.sweep`` logger;
* a case that was killed (no ``result.json``) starts over: its folder is emptied before
  ``fn`` runs, so ``fn`` always starts from an empty ``case_dir`` — but for its
  ``resume/`` folder (``RESUME``), where a long case keeps what lets it go on from where
  it was killed (a checkpoint);
* a case whose result says it was stopped by a signal (``stopped`` of kind ``signal``,
  :mod:`mefx.signals`) is not done: it is kept as failed (below) and a rerun runs it;
* a case that raises is kept as ``{"error", "traceback", ...}`` in
  ``<folder>/<key>/error.json``, does not stop the others, and appears in the results as
  ``{"failed": True, "error": ..., "traceback": ...}``; a rerun retries it.

Where the cases run:

* ``workers=1``: here, one after the other, no pool (for tests and debugging);
* the program was started as ``mpiexec -n N ...`` with N > 1:
  :class:`mpi4py.futures.MPICommExecutor` on ``MPI.COMM_WORLD``: rank 0 schedules and
  writes the bookkeeping, ranks 1..N-1 run the cases (N-1 at a time; ``workers`` other
  than 1 is ignored). Every rank must call :func:`run_cases`; it returns the results on
  rank 0 and ``None`` on the others, once the sweep is over;
* otherwise a :class:`concurrent.futures.ProcessPoolExecutor` of ``workers`` (default
  ``os.cpu_count()``, never more than the cases to run) processes started with *spawn*:
  dolfinx, PETSc and MPI do not survive ``fork``. A worker process is a fresh interpreter
  (a singleton MPI process) that runs several cases in turn;
* ``executor=``: the caller's own :class:`concurrent.futures.Executor`, used as it is and
  left open: e.g. :class:`mefx.experiments.executors.DaskExecutor`, the workers of a Dask
  scheduler (:mod:`mefx.experiments.executors` builds one, or a pool, from the CLI's
  ``--scheduler``/``--cluster``). The executor only decides where a case runs: the
  folders, the resumption and the results are the same on every one.

Each case may be an MPI job of ``ranks_per_case`` ranks
(:class:`mefx.experiments.executors.MPIRanks`: the process that holds the case launches
them with ``mpiexec -n k`` and waits; the case function builds on
:func:`mefx.experiments.executors.case_comm` and says so with
:func:`~mefx.experiments.executors.on_case_comm`, else it runs on one rank, with a
warning); the default is the executor's ``ranks_per_case`` attribute, else 1.

What this asks of ``fn``: a top-level function of an importable module (it is pickled by
name; a script's own functions work when the script guards its body with
``if __name__ == "__main__":``), taking the params (a JSON copy) and the case folder
(it exists and is empty but for ``resume/``), writing only inside that folder, and returning a dict that JSON
can hold (numpy scalars and arrays are turned into numbers and lists). It must build its
meshes and solvers on ``MPI.COMM_SELF``: on a worker rank of an ``mpiexec`` run,
``COMM_WORLD`` also holds the scheduler and the other workers, and a collective on it
hangs. It should run without a progress bar of its own (the workers' bars would draw over
the sweep's).

Progress (``progress=True``, rank 0's stderr): on a terminal a bar; otherwise (output to a
file, a pipe, a batch job) one plain line per case as it ends, with the cases left and an
estimate of the time to go from the finished cases' wall times and the number of workers.

Interrupted (SIGINT, or a SIGTERM handler that raises :class:`KeyboardInterrupt`): the
cases not started are cancelled, the running ones ended (a process pool's workers are
terminated; they ignore SIGINT, so that a Ctrl-C at a terminal reaches only the parent),
the pool shut down, and :func:`run_cases` raises :class:`Interrupted` (a
:class:`KeyboardInterrupt`) saying how many cases are done. The finished cases are in
their ``result.json``: a rerun skips them; the ones ended midway start over.

One sweep folder is meant for one :func:`run_cases` at a time; two at once on the same
folder would run, and empty, the same cases.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import json
import logging
import multiprocessing
import os
import pickle
import re
import shutil
import signal
import socket
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from pathlib import Path

from mpi4py import MPI
from rich.console import Console
from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                           TimeElapsedColumn, TimeRemainingColumn)

from mefx import signals
from mefx.io import atomic

__all__ = ["Case", "SweepResult", "SweepSummary", "Interrupted", "run_cases", "RESULT_FILE",
           "ERROR_FILE", "interrupt_on_signals", "ignore_sigint", "new_pool", "on_terminal", "terminate_pool"]

log = logging.getLogger(__name__)

RESULT_FILE = "result.json"
ERROR_FILE = "error.json"

_KEY = re.compile(r"[A-Za-z0-9][A-Za-z0-9._=+-]{0,199}")


def _canonical(obj) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"))


def _json_default(obj):
    if hasattr(obj, "tolist"):  # numpy scalars and arrays
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"Object of type {type(obj).__name__} is not JSON serializable")


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


class Interrupted(KeyboardInterrupt):
    """A sweep stopped by SIGINT/SIGTERM: ``done`` of its ``total`` cases have their
    ``result.json`` (``ran`` of them, and ``failed`` more, run by this call); ``signum``:
    the signal where a case's own stop (:class:`mefx.signals.RunInterrupted`) said it, or 0."""

    def __init__(self, label: str, done: int, total: int, ran: int = 0, failed: int = 0,
                 signum: int = 0):
        super().__init__(f"{label or 'sweep'} interrupted: {done} of {total} cases done")
        self.label, self.done, self.total, self.ran, self.failed = label, done, total, ran, failed
        self.signum = signum


@contextlib.contextmanager
def interrupt_on_signals():
    """Inside the block SIGINT and SIGTERM raise :class:`KeyboardInterrupt` in the main
    thread (a waiting sweep then ends its cases and raises :class:`Interrupted`); a second
    signal while that stop is under way is ignored, so that it finishes quietly. Yields a
    dict whose ``"signum"`` is the signal that came (0: none); the exit code is then
    ``128 + signum``. A case's :func:`mefx.signals.stop_on_signals` (a beat's) defers to
    this block. Outside the main thread: a no-op."""
    got = {"signum": 0}
    if threading.current_thread() is not threading.main_thread():
        yield got
        return

    def handler(signum, frame):
        if got["signum"]:
            return
        got["signum"] = signum
        raise KeyboardInterrupt

    previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        with signals.handled_elsewhere():      # a case's own stop_on_signals defers to this
            yield got
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def ignore_sigint() -> None:
    """A pool worker's initializer: SIGINT (a Ctrl-C reaches the whole process group) is
    the parent's to handle; it ends the workers itself. Without this every worker prints
    its own KeyboardInterrupt traceback. A case's :func:`mefx.signals.stop_on_signals`
    (a beat's) does nothing here either: the parent ends the workers (SIGTERM)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signals.leave_to_the_parent()


def terminate_pool(pool: cf.ProcessPoolExecutor) -> None:
    """Ends a process pool's workers now (SIGTERM; the cases they were running are lost and
    start over on a rerun) and shuts the pool down, its pending futures cancelled.
    (Python 3.14 has ``ProcessPoolExecutor.terminate_workers``; 3.12 does not.)"""
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        with contextlib.suppress(Exception):
            proc.terminate()
    pool.shutdown(wait=True, cancel_futures=True)


def new_pool(workers: int) -> cf.ProcessPoolExecutor:
    """A process pool of ``workers`` started with *spawn*, its workers ignoring SIGINT."""
    return cf.ProcessPoolExecutor(max_workers=workers, initializer=ignore_sigint,
                                  mp_context=multiprocessing.get_context("spawn"))


def _duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


@dataclass(frozen=True)
class Case:
    """One simulation of a sweep.

    ``key`` names the case and its folder: unique within the sweep (also ignoring case, for
    case-insensitive file systems), 1–200 characters from ``A-Z a-z 0-9 . _ = + -``, the
    first a letter or digit (e.g. ``"D1=0.05_Gs=0.2"``). ``params`` is what ``fn`` gets:
    kept as its JSON round trip (tuples become lists, keys strings), so that a fresh run
    and a rerun compare and see the same thing. Hashing uses the key only.
    """

    key: str
    params: dict = field(default_factory=dict, hash=False)

    def __post_init__(self):
        if not isinstance(self.key, str) or not _KEY.fullmatch(self.key):
            raise ValueError(f"case key {self.key!r} is not a safe folder name: use 1-200 "
                             "characters from A-Z a-z 0-9 . _ = + -, starting with a letter "
                             "or digit")
        if not isinstance(self.params, Mapping):
            raise TypeError(f"case {self.key!r}: params must be a dict, "
                            f"not {type(self.params).__name__}")
        try:
            text = json.dumps(dict(self.params), allow_nan=True)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"case {self.key!r}: params are not JSON-serialisable: {exc}") from None
        object.__setattr__(self, "params", json.loads(text))


@dataclass(frozen=True)
class SweepSummary:
    """What one :func:`run_cases` call did. ``done``: cases run now that succeeded;
    ``skipped``: cases read back from an earlier ``result.json`` with the same params;
    ``failed``: cases run now that raised (or whose worker died); ``done + skipped + failed
    == total``. ``changed``: keys of the cases that were run again because their params
    differed from the stored ones (counted in ``done`` or ``failed``). ``workers``: how
    many processes or ranks ran cases (0 when all were skipped; ``None`` for a caller's
    executor of unknown size); ``executor``: ``"serial"``, ``"process-pool"``, ``"mpi"``
    or the class name of the caller's executor. ``wall_s``: the call's wall-clock time.
    ``ranks_per_case``: the MPI ranks of each case run now (1: the case ran in the
    worker itself)."""

    total: int
    done: int
    skipped: int
    failed: int
    changed: tuple[str, ...]
    wall_s: float
    workers: int | None
    executor: str
    ranks_per_case: int = 1

    @property
    def ok(self) -> bool:
        return self.failed == 0

    def as_dict(self) -> dict:
        return {**asdict(self), "changed": list(self.changed)}


@dataclass(frozen=True)
class SweepResult(Mapping):
    """The sweep's results, a read-only mapping ``key -> result dict`` in the order of the
    cases (a failed case maps to ``{"failed": True, "error": ..., "traceback": ...}``),
    with ``.results`` (the plain dict) and ``.summary`` (:class:`SweepSummary`)."""

    results: dict
    summary: SweepSummary

    def __getitem__(self, key: str) -> dict:
        return self.results[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self.results)

    def __len__(self) -> int:
        return len(self.results)

    @property
    def failed(self) -> dict:
        """The failed cases, ``key -> {"failed": True, "error", "traceback"}``."""
        return {k: v for k, v in self.results.items() if v.get("failed") is True}


# ---------------------------------------------------------------- the worker's side


def _write_atomic(path: Path, text: str) -> None:
    atomic.write_text(path, text, fsync=True)


RESUME = "resume"
"""The one folder of a case that survives its rerun (what the case keeps to go on)."""


def _empty(folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for p in folder.iterdir():
        if p.name == RESUME and p.is_dir():
            continue
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        else:
            p.unlink()


def _failure(exc: BaseException, tb: str | None = None) -> dict:
    if tb is None:
        tb = "".join(traceback.format_exception(exc))
    return {"failed": True, "error": f"{type(exc).__name__}: {exc}", "traceback": tb}


def _write_error(case_dir: Path, key: str, params: dict, failure: dict, extra: dict) -> None:
    record = {"key": key, "params": params, "error": failure["error"],
              "traceback": failure["traceback"], **extra}
    case_dir.mkdir(parents=True, exist_ok=True)
    _write_atomic(case_dir / ERROR_FILE, json.dumps(record, indent=1, default=repr))


class NotFinished(RuntimeError):
    """A case whose result says it was stopped by a signal (``stopped`` of kind
    ``signal``): kept as failed, never as done, so that a rerun runs it."""


def _run_case(fn: Callable[[dict, Path], dict], key: str, params: dict, case_dir: str) -> dict:
    """Runs one case where it is called (in-process, a pool process or a worker rank):
    empties its folder, calls ``fn``, writes ``result.json`` or ``error.json``, and returns
    ``{"ok": True, "result": ...}`` or ``{"ok": False, "failed": True, "error", "traceback"}``
    (plus ``wall_s``)."""
    path = Path(case_dir)
    _empty(path)
    where = {"host": socket.gethostname(), "pid": os.getpid(), "rank": MPI.COMM_WORLD.rank,
             "started": _now()}
    t0 = time.perf_counter()
    try:
        result = fn(json.loads(json.dumps(params)), path)
        if not isinstance(result, Mapping):
            raise TypeError(f"fn returned {type(result).__name__}, not a dict")
        result = json.loads(json.dumps(dict(result), default=_json_default))
        if signals.is_signal_stop(result):
            raise NotFinished(f"the case was stopped by {result['stopped'].get('signal')} at "
                              f"t = {result['stopped'].get('t_ms')} ms: not done, a rerun runs it")
        wall = time.perf_counter() - t0
        text = json.dumps({"key": key, "params": params, "result": result, "wall_s": wall,
                           **where, "finished": _now()}, indent=1)
    except Exception as exc:
        wall = time.perf_counter() - t0
        failure = _failure(exc, traceback.format_exc())
        _write_error(path, key, params, failure, {"wall_s": wall, **where, "finished": _now()})
        return {"ok": False, **failure, "wall_s": wall}
    _write_atomic(path / RESULT_FILE, text)
    return {"ok": True, "result": result, "wall_s": wall}


# ------------------------------------------------------------- the scheduler's side


class _Sweep:
    """The bookkeeping on the scheduling rank: what is stored, the bar, the counts."""

    def __init__(self, cases: list[Case], folder: Path, progress: bool, label: str):
        self.cases, self.folder = cases, folder
        self.results: dict[str, dict] = {}
        self.done = self.skipped = self.failed = 0
        self.changed: list[str] = []
        self.workers: int | None = 0
        self.executor = ""
        self.ranks_per_case = 1
        self._progress = progress and MPI.COMM_WORLD.rank == 0
        self._lines = self._progress and not on_terminal()
        self._label = label or "sweep"
        self._bar = self._task = None
        self._walls: list[float] = []
        self._t0 = time.perf_counter()

    def case_dir(self, case: Case) -> Path:
        return self.folder / case.key

    def scan(self) -> list[Case]:
        """Reads back the cases already done with the same params; returns the others."""
        self.folder.mkdir(parents=True, exist_ok=True)
        todo = []
        for case in self.cases:
            path = self.case_dir(case) / RESULT_FILE
            if not path.is_file():
                todo.append(case)
                continue
            try:
                stored = json.loads(path.read_text())
                result, params = stored["result"], stored["params"]
            except (OSError, ValueError, KeyError, TypeError) as exc:
                log.warning("case %s: unreadable %s (%s): recomputing", case.key, path, exc)
                todo.append(case)
                continue
            if _canonical(params) == _canonical(case.params):
                self.results[case.key] = result
                self.skipped += 1
            else:
                log.warning("case %s: params changed since %s was written: recomputing "
                            "(was %s, now %s)", case.key, path, _canonical(params),
                            _canonical(case.params))
                self.changed.append(case.key)
                todo.append(case)
        return todo

    @contextlib.contextmanager
    def bar(self):
        if not self._progress:
            yield
            return
        if self._lines:
            todo = len(self.cases) - self.skipped
            workers = (f" on {self.workers} worker{'s' * (self.workers > 1)}" if self.workers
                       else "")
            self._say(f"{len(self.cases)} cases, {self.skipped} done before, {todo} to run"
                      f"{workers}")
            yield
            self._say(f"{self._finished()}/{len(self.cases)} cases in "
                      f"{_duration(time.perf_counter() - self._t0)} ({self._status()})")
            return
        columns = (TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                   TextColumn("cases  {task.fields[status]}"), TimeElapsedColumn(),
                   TextColumn("eta"), TimeRemainingColumn())
        with Progress(*columns, console=Console(stderr=True), transient=False) as bar:
            self._bar = bar
            self._task = bar.add_task(self._label, total=len(self.cases),
                                      completed=self.skipped, status=self._status())
            try:
                yield
            finally:
                self._bar = None

    def _status(self) -> str:
        return f"{self.done} run · {self.skipped} skipped · {self.failed} failed"

    def _finished(self) -> int:
        return self.done + self.skipped + self.failed

    def _say(self, text: str) -> None:
        print(f"{self._label}: {text}", file=sys.stderr, flush=True)

    def _line(self, case: Case, outcome: dict) -> None:
        """One plain line for a case that ended: which, how long, what is left and about
        how long it will take (the mean wall time of the cases run so far, in rounds of
        ``workers`` cases at once)."""
        wall = outcome.get("wall_s")
        how = "done" if outcome.get("ok") else "FAILED"
        took = f", {_duration(wall)}" if wall is not None else ""
        left = len(self.cases) - self._finished()
        text = f"case {self._finished()}/{len(self.cases)} {how} ({case.key}{took})"
        if left and self._walls:
            rounds = -(-left // max(self.workers or 1, 1))
            text += f"; {left} left, about {_duration(rounds * sum(self._walls) / len(self._walls))} to go"
        elif left:
            text += f"; {left} left"
        self._say(text)

    def record(self, case: Case, outcome: dict) -> None:
        if outcome.get("ok"):
            self.results[case.key] = outcome["result"]
            self.done += 1
        else:
            self.results[case.key] = {k: outcome[k] for k in ("failed", "error", "traceback")}
            self.failed += 1
            log.warning("case %s failed: %s", case.key, outcome["error"])
        if outcome.get("wall_s") is not None:
            self._walls.append(float(outcome["wall_s"]))
        if self._bar is not None:
            self._bar.update(self._task, advance=1, status=self._status())
        elif self._lines:
            self._line(case, outcome)

    def _stored(self, case: Case) -> bool:
        """Whether the case's result.json holds its params (written, and complete)."""
        try:
            stored = json.loads((self.case_dir(case) / RESULT_FILE).read_text())
            return _canonical(stored["params"]) == _canonical(case.params)
        except (OSError, ValueError, KeyError, TypeError):
            return False

    def interrupted(self, signum: int = 0) -> Interrupted:
        """What an interruption leaves: the cases done counted on disk, since a worker
        writes its result.json before this process hears of it."""
        late = sum(1 for c in self.cases if c.key not in self.results and self._stored(c))
        return Interrupted(self._label, self.done + self.skipped + late, len(self.cases),
                           self.done + late, self.failed, signum)

    def lost(self, case: Case, exc: BaseException) -> dict:
        """A case whose future raised: the worker died, or fn/params did not pickle."""
        failure = _failure(exc)
        try:
            _write_error(self.case_dir(case), case.key, case.params, failure,
                         {"finished": _now(), "lost": True})
        except OSError as err:
            log.warning("case %s: could not write %s: %s", case.key, ERROR_FILE, err)
        return {"ok": False, **failure}

    def outcome(self) -> SweepResult:
        ordered = {c.key: self.results[c.key] for c in self.cases}
        summary = SweepSummary(total=len(self.cases), done=self.done, skipped=self.skipped,
                               failed=self.failed, changed=tuple(self.changed),
                               wall_s=time.perf_counter() - self._t0, workers=self.workers,
                               executor=self.executor, ranks_per_case=self.ranks_per_case)
        return SweepResult(ordered, summary)


def _run_serial(sweep: _Sweep, fn, todo: list[Case]) -> None:
    for case in todo:
        sweep.record(case, _run_case(fn, case.key, case.params, str(sweep.case_dir(case))))


def _run_on(sweep: _Sweep, fn, todo: list[Case], executor: cf.Executor) -> None:
    futures = {executor.submit(_run_case, fn, c.key, c.params, str(sweep.case_dir(c))): c
               for c in todo}
    try:
        for fut in cf.as_completed(futures):
            case = futures[fut]
            try:
                outcome = fut.result()
            except (Exception, signals.RunInterrupted) as exc:  # BrokenProcessPool, a pickling
                outcome = sweep.lost(case, exc)   # error, a worker stopped by its own signal
            sweep.record(case, outcome)
    except BaseException:
        for fut in futures:
            fut.cancel()
        raise


def on_terminal() -> bool:
    """Whether stderr is a terminal (where a bar draws; elsewhere plain lines)."""
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):   # replaced or closed
        return False


def _check_picklable(fn) -> None:
    try:
        pickle.dumps(fn)
    except Exception as exc:
        raise TypeError(f"fn {fn!r} cannot be sent to worker processes ({exc}): pass a "
                        "top-level function of an importable module, or workers=1") from None


def _check_keys(cases: list[Case]) -> None:
    seen: dict[str, str] = {}
    for case in cases:
        if not isinstance(case, Case):
            raise TypeError(f"expected Case, got {type(case).__name__}")
        other = seen.get(case.key.lower())
        if other is not None:
            raise ValueError(f"duplicate case key {case.key!r}"
                             + ("" if other == case.key else f" (clashes with {other!r})"))
        seen[case.key.lower()] = case.key


def run_cases(cases: Iterable[Case], fn: Callable[[dict, Path], dict], folder: str | Path,
              workers: int | None = None, executor: cf.Executor | None = None,
              progress: bool = True, label: str = "",
              ranks_per_case: int | None = None) -> SweepResult | None:
    """Runs ``fn(case.params, folder/case.key)`` for every case not already done, in
    parallel, and returns a :class:`SweepResult` (results in the order of ``cases``, and a
    :class:`SweepSummary`). See the module's docstring for the files, the resumption, the
    executors and what ``fn`` must do.

    ``workers``: 1 runs the cases here, serially; otherwise the size of the spawned process
    pool (default ``os.cpu_count()``). Under ``mpiexec -n N`` (N > 1) every rank must call
    this; ranks 1..N-1 run the cases, rank 0 gets the result and the others ``None``; with
    ``workers=1`` rank 0 runs them all itself and the others return ``None`` at once.
    ``executor``: run on this executor instead (left open; on an interruption its futures
    are cancelled, and ending its running cases is the caller's). ``progress``: on rank 0's
    stderr, a bar of the cases finished (skipped ones count as finished) on a terminal, else
    a line per case with an estimate of the time left. ``label``: the bar's title, the
    lines' prefix. ``ranks_per_case``: run each case as an MPI job of that many ranks
    (:class:`~mefx.experiments.executors.MPIRanks`; default: the executor's
    ``ranks_per_case`` attribute, else 1; not under ``mpiexec``). SIGINT (or
    KeyboardInterrupt from a signal handler) raises :class:`Interrupted`.
    """
    cases = list(cases)
    _check_keys(cases)
    folder = Path(folder)
    sweep = _Sweep(cases, folder, progress, label)
    k = ranks_per_case if ranks_per_case is not None else getattr(executor, "ranks_per_case", 1)
    if not isinstance(k, int) or k < 1:
        raise ValueError(f"ranks_per_case must be an integer >= 1, not {k!r}")
    if k > 1 and not getattr(fn, "on_case_comm", False):
        log.warning("%s: %s does not build on executors.case_comm (not marked on_case_comm): "
                    "its cases run on 1 rank each, not %d", label or "sweep",
                    getattr(fn, "__qualname__", fn), k)
        k = 1
    if k > 1:
        if MPI.COMM_WORLD.size > 1:
            raise ValueError("ranks_per_case > 1 under mpiexec: a rank cannot launch ranks of "
                             "its own; run the sweep as one process")
        from mefx.experiments.executors import MPIRanks

        fn = MPIRanks(fn, k, tuple(getattr(executor, "launcher", None) or ()))
        sweep.ranks_per_case = k
    try:
        return _run_cases(sweep, fn, workers, executor)
    except Interrupted:
        raise
    except KeyboardInterrupt as exc:      # a signal here, or a case stopped by it (serially)
        raise sweep.interrupted(getattr(exc, "signum", 0)) from None


def _run_cases(sweep: _Sweep, fn, workers: int | None, executor: cf.Executor | None):
    comm = MPI.COMM_WORLD

    if executor is not None:
        sweep.executor = type(executor).__name__
        todo = sweep.scan()
        sweep.workers = getattr(executor, "_max_workers", None) if todo else 0
        with sweep.bar():
            _run_on(sweep, fn, todo, executor)
        return sweep.outcome()

    if workers == 1:
        if comm.rank != 0:
            return None
        sweep.executor = "serial"
        todo = sweep.scan()
        sweep.workers = 1 if todo else 0
        with sweep.bar():
            _run_serial(sweep, fn, todo)
        return sweep.outcome()

    if workers is not None and workers < 1:
        raise ValueError(f"workers must be >= 1, not {workers}")
    _check_picklable(fn)

    if comm.size > 1:
        from mpi4py.futures import MPICommExecutor

        with MPICommExecutor(comm, root=0) as pool:
            if pool is None:  # a worker rank: it served cases until rank 0 shut down
                return None
            sweep.executor = "mpi"
            todo = sweep.scan()
            sweep.workers = comm.size - 1 if todo else 0
            with sweep.bar():
                _run_on(sweep, fn, todo, pool)
        return sweep.outcome()

    sweep.executor = "process-pool"
    todo = sweep.scan()
    n = min(workers or os.cpu_count() or 1, len(todo))
    sweep.workers = n
    with sweep.bar():
        if todo:
            pool = new_pool(n)
            try:
                _run_on(sweep, fn, todo, pool)
            except BaseException:
                terminate_pool(pool)
                raise
            pool.shutdown(wait=True)
    return sweep.outcome()
