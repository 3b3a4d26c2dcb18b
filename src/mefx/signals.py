"""SIGINT and SIGTERM as a request to stop at the next step, not a crash.

Inside :func:`stop_on_signals` the first SIGINT or SIGTERM is only recorded; the loop in
progress (:meth:`mefx.coupling.Simulation.run`, :meth:`mefx.beat.Beat.run`) sees it after
its step (all ranks agree on the step, :func:`agree`), lets its observers finish, writes a
last checkpoint and a ``stopped`` record (:func:`stopped_record`; ``mefx run`` puts it in
summary.json) and ends as :class:`RunInterrupted`, resumable. A signal that comes during
the set-up is honoured before the first step. A second signal interrupts at once.
"""

from __future__ import annotations

import contextlib
import signal
import threading

from mpi4py import MPI

_requested = 0
_depth = 0            # stop_on_signals blocks open (nested ones share the first one's handlers)
_elsewhere = 0        # > 0: another owner handles the signals (a sweep): stop_on_signals is a no-op

KIND = "signal"
"""``stopped["kind"]`` of a run stopped by SIGINT/SIGTERM (resumable, not finished)."""


def requested() -> int:
    """The signal number that asked the run to stop, or 0."""
    return _requested


def agree(comm: MPI.Comm) -> int:
    """The signal any rank was asked to stop by (the largest number), the same on every
    rank, or 0. Collective (one reduction where there are several ranks)."""
    return comm.allreduce(_requested, op=MPI.MAX) if comm.size > 1 else _requested


def name(signum: int) -> str:
    """``SIGTERM`` for 15."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def stopped_record(signum: int, t: float, steps: int, **extra) -> dict:
    """What a run stopped by ``signum`` at ``t`` ms after ``steps`` steps records: kind
    ``"signal"`` (resumable), the signal's name and number, the time, the steps, a message;
    ``extra`` (wall time, checkpoint, files) as given."""
    return {"kind": KIND, "signal": name(signum), "signum": signum, "t_ms": t, "steps": steps,
            "message": f"interrupted by {name(signum)} at t = {t:g} ms", "where_cm": None,
            **extra}


def is_signal_stop(summary) -> bool:
    """Whether a summary (or a result) is that of a run stopped by a signal: unfinished,
    resumable, not done."""
    stopped = summary.get("stopped") if isinstance(summary, dict) else None
    return isinstance(stopped, dict) and stopped.get("kind") == KIND


class RunInterrupted(SystemExit, KeyboardInterrupt):
    """A run stopped by SIGINT/SIGTERM at ``t`` ms; ``checkpoint``: whether one was written
    there (so it resumes from ``t``); ``summary``: what the run recorded (with
    ``stopped``), or None.

    A :class:`KeyboardInterrupt` (what catches a Ctrl-C catches it) and, uncaught, the
    end of the program with status 128 + the signal and no traceback, as ``mefx run``."""

    def __init__(self, signum: int, t: float, checkpoint: bool, summary: dict | None = None):
        super().__init__(128 + signum)
        self.signum, self.t, self.checkpoint, self.summary = signum, t, checkpoint, summary

    def __str__(self) -> str:
        return f"interrupted by {name(self.signum)} at t = {self.t:g} ms"

    def __reduce__(self):                      # crosses processes (a sweep's workers) whole
        return (type(self), (self.signum, self.t, self.checkpoint, self.summary))

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


def _record(signum, frame):
    global _requested
    if _requested:
        raise KeyboardInterrupt
    _requested = signum


@contextlib.contextmanager
def handled_elsewhere():
    """Inside the block SIGINT/SIGTERM are someone else's to handle (a sweep ends its
    cases its own way, :func:`mefx.experiments.sweep.interrupt_on_signals`):
    :func:`stop_on_signals` in it does nothing, so a case neither swaps the handlers nor
    says a line of its own."""
    global _elsewhere
    _elsewhere += 1
    try:
        yield
    finally:
        _elsewhere -= 1


def leave_to_the_parent() -> None:
    """For a worker process whose parent ends it (a sweep's pool): from now on
    :func:`stop_on_signals` does nothing here and SIGTERM keeps its default."""
    global _elsewhere
    _elsewhere += 1


@contextlib.contextmanager
def stop_on_signals():
    """Record SIGINT/SIGTERM while the block runs (main thread only; elsewhere a no-op).
    Nested blocks share the outer one's request. A signal the process ignores (a sweep's
    pool workers ignore SIGINT, ``nohup`` SIGHUP's kin) stays ignored; inside
    :func:`handled_elsewhere` (a sweep) the block does nothing."""
    global _requested, _depth
    if threading.current_thread() is not threading.main_thread() or _depth or _elsewhere:
        yield
        return
    _requested = 0
    previous = {}
    for s in (signal.SIGINT, signal.SIGTERM):
        if signal.getsignal(s) is not signal.SIG_IGN:
            previous[s] = signal.signal(s, _record)
    _depth += 1
    try:
        yield
    finally:
        _depth -= 1
        for s, handler in previous.items():
            signal.signal(s, signal.SIG_DFL if handler is None else handler)
        _requested = 0
