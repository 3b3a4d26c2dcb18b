"""Reproductions of the paper's experiments, ``mefx reproduce NAME``.

Each experiment is a module with ``NAME``, ``TITLE``, ``ITEM`` (its number in the paper's
list, docs: reproduction, §The experiments; ``spec_item`` in its results) and ``run(ctx) ->
dict``; its runs are cases of sweeps (:mod:`mefx.experiments.sweep`: parallel, resumable).
:func:`reproduce` runs one (or ``all``), writes ``DIR/NAME/results.json`` and rewrites
``DIR/report.md`` from every results.json in DIR.

Each run of an experiment is an *attempt*, kept in ``DIR/NAME/attempts.json`` (when it
started, its wall time, the cases it ran and skipped, whether it was interrupted) and in
its results.json: ``wall_s`` is this attempt's, ``wall_total_s`` the sum over the attempts
whose cases these results use (a resumed experiment's cost is not only its last part).
"""

from __future__ import annotations

import json
import time
import traceback
from datetime import datetime, timezone
from pathlib import Path

from mpi4py import MPI

from mefx import __version__
from mefx.io import atomic
from mefx.registry import BENCHMARKS, MODULES, NAMES, ORDER  # noqa: F401 (the package's names)

SIZED = ("spiral-drift", "chirality")
"""The experiments that run on a slab of another side (``length``)."""
SCALED = ("baseline-cv", "s1s2", "spiral-drift", "chirality")
"""The experiments that run under a stress scale (``stress_scale``)."""


def module(name: str):
    from importlib import import_module

    return import_module(f"mefx.experiments.{MODULES[name]}")


ATTEMPTS_FILE = "attempts.json"


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def attempt(ctx, started: str, wall_s: float, interrupted=None) -> dict:
    """One run of an experiment: when, how long, the cases it ran (run_now + failed) and
    skipped, from ``ctx.tally`` and, for the sweep an interruption cut short, from the
    :class:`~mefx.experiments.sweep.Interrupted` it raised."""
    ran = sum(t["run_now"] + t["failed"] for t in ctx.tally.values())
    skipped = sum(t["skipped"] for t in ctx.tally.values())
    if interrupted is not None:
        ran += getattr(interrupted, "ran", 0) + getattr(interrupted, "failed", 0)
        skipped += max(getattr(interrupted, "done", 0) - getattr(interrupted, "ran", 0), 0)
    return {"started": started, "wall_s": wall_s, "cases_run": ran, "cases_skipped": skipped,
            "interrupted": interrupted is not None, "mode": ctx.mode.name}


def record_attempt(folder: Path, this: dict) -> list[dict]:
    """Appends ``this`` attempt to ``folder/attempts.json`` and returns the list. The
    earlier attempts are kept when this one reused their work (skipped a finished case) in
    the same mode; an attempt that reused nothing, or in another mode, starts it afresh."""
    path = Path(folder) / ATTEMPTS_FILE
    try:
        before = json.loads(path.read_text())
        if not isinstance(before, list):
            before = []
    except (OSError, ValueError):
        before = []
    keep = this["cases_skipped"] > 0 or this["cases_run"] == 0
    attempts = [a for a in before if keep and a.get("mode") == this["mode"]] + [this]
    atomic.write_json(path, attempts, end="", indent=1)
    return attempts


def executor_words(executor) -> str:
    """How the cases ran, in a reader's words (the results and the report say it): on a
    pool of worker processes, on the ranks of an ``mpiexec`` launch, or in one process."""
    if executor is None:
        return "one process"
    if hasattr(executor, "describe"):          # a Dask executor (mefx.experiments.executors)
        return executor.describe()
    if type(executor).__module__.startswith("mpi4py"):
        return "MPI ranks"
    workers = getattr(executor, "_max_workers", None)
    return f"{workers} worker processes" if workers else "worker processes"


def stamped(res: dict, ctx, wall_s: float, attempts: list[dict] | None = None) -> dict:
    """An experiment's results with how, where and when they were computed; ``attempts``:
    every run of it that these results use (this one last), ``wall_total_s`` their sum."""
    attempts = attempts or [{"wall_s": wall_s}]
    return res | {"mode": ctx.mode.as_dict(), "quick": ctx.mode.quick, "wall_s": wall_s,
                  "wall_total_s": sum(a["wall_s"] for a in attempts), "attempts": attempts,
                  "sweeps": ctx.tally,
                  "case_wall_s": sum(t["case_wall_s"] for t in ctx.tally.values()),
                  "finished": _now(),
                  "mefx": __version__, "ranks": MPI.COMM_WORLD.size,
                  "executor": executor_words(ctx.executor)}


APD_MS = 157.4
CV_CM_PER_MS = 0.04506
S2_TO_T2_MS = 50.0


def sized(name: str, mode, length: float | None = None, stress_scale: float | None = None):
    """``mode`` on a slab of side ``length`` cm and under a stress scale, or ValueError
    naming why it cannot be.

    On a slab other than the paper's the S2 (the lower-left quadrant, half the side) is
    timed so that the S1 waveback stands at x = L/2 when it comes, and the spiral's tip
    forms at the slab's centre: t_S2 = APD + L / (2 CV), with the unloaded slab's APD
    (157.4 ms) and CV (0.4506 m/s) at the paper's h; the load starts 50 ms later (the
    paper's spiral runs: S2 ≈ 200 ms, t2 = 250 ms). On the paper's slab t_S2 = 200 ms and
    t2 = 250 ms are kept."""
    if length is not None:
        if name not in SIZED:
            raise ValueError(f"--length: only {' and '.join(SIZED)} run on another slab, not {name}")
        if not length >= 6 * mode.h_cm:      # the S1 strip is 3 h, the S2 quadrant half the side
            raise ValueError(f"--length must be at least {6 * mode.h_cm:g} cm (6 h), got {length:g}")
        mode = mode.with_(length_cm=float(length))
        if not mode.paper_length:
            t_s2 = round(APD_MS + length / (2 * CV_CM_PER_MS), 1)
            mode = mode.with_(spiral_s2_ms=t_s2, spiral_t2_ms=t_s2 + S2_TO_T2_MS)
    if stress_scale is not None:
        if name not in SCALED:
            raise ValueError(f"--stress-scale: only {', '.join(SCALED)} run under a stress scale, "
                             f"not {name}")
        if not stress_scale >= 0:
            raise ValueError(f"--stress-scale must be >= 0, got {stress_scale:g}")
        mode = mode.with_(stress_scale=float(stress_scale))
    return mode


def reproduce(name: str, out: Path, quick: bool = False, workers: int | None = None,
              mode=None, progress: bool = True, length: float | None = None,
              stress_scale: float | None = None, where=None) -> dict | None:
    """Run experiment ``name`` (or ``all``, in the order of ``ORDER``) into ``out``. ``mode``
    overrides the sizes (:mod:`mefx.experiments.modes`); ``quick`` picks ``QUICK``.
    Returns {name: results} on rank 0 (None on the ranks of an mpiexec launch that
    only run cases). Under ``all`` an experiment that raises is recorded (``error`` in its
    results.json and the report) and the next one runs; alone, it raises. Interrupted
    (KeyboardInterrupt: SIGINT, or SIGTERM through the CLI's handler), the attempt is
    recorded in ``attempts.json``, the running cases are ended and
    :class:`~mefx.experiments.sweep.Interrupted` is raised, saying how many cases of the
    sweep it cut short are done (a rerun goes on from there). ``length``: the
    side of the slab (cm) of a spiral study (``SIZED``) at the mode's h; its results go to
    ``out/NAME-L<side>``, beside the paper's 6.2 cm ones; ``stress_scale`` likewise
    (``SCALED``, ``out/NAME-s<scale>``). ``where``: a
    :class:`~mefx.experiments.executors.Where` (a Dask scheduler or cluster, MPI ranks per
    case) instead of the local pool of ``workers``."""
    from mefx import report
    from mefx.experiments import results
    from mefx.experiments.context import WORKER_RANK, Context, session_executor
    from mefx.experiments.modes import FULL, QUICK
    from mefx.experiments.sweep import Interrupted

    if name not in NAMES:
        raise ValueError(f"unknown experiment {name!r}; known: {', '.join(NAMES)}")
    mode = mode or (QUICK if quick else FULL)
    if length is not None or stress_scale is not None:
        mode = sized(name, mode, length, stress_scale)
    out = Path(out)
    todo = ORDER if name == "all" else (name,)
    done = {}
    from mefx.experiments.executors import open_executor

    with (session_executor(workers) if where is None else open_executor(where)) as pool:
        if pool is WORKER_RANK:
            return None
        out.mkdir(parents=True, exist_ok=True)
        ctx = Context(out, mode, pool, progress)
        t_all = time.perf_counter()
        for exp in todo:
            mod = module(exp)
            started, t0 = _now(), time.perf_counter()
            ctx.tally = {}
            try:
                res = mod.run(ctx)
            except KeyboardInterrupt as exc:
                record_attempt(ctx.folder(exp),
                               attempt(ctx, started, time.perf_counter() - t0, exc))
                if isinstance(exc, Interrupted):
                    raise
                # stopped between sweeps: the counts are those of the sweeps that ended
                done = sum(t["run_now"] + t["skipped"] for t in ctx.tally.values())
                raise Interrupted(exp, done, sum(t["cases"] for t in ctx.tally.values())) from None
            except Exception as exc:
                if name != "all":
                    raise
                # one experiment's failure must not cost the others: say so in the report
                res = {"experiment": exp, "title": mod.TITLE, "spec_item": mod.ITEM,
                       "rows": [], "claims": [], "figures": [], "options": {},
                       "error": f"{type(exc).__name__}: {exc}",
                       "traceback": traceback.format_exc(),
                       "notes": [f"FAILED: {type(exc).__name__}: {exc}"]}
            wall = time.perf_counter() - t0
            attempts = record_attempt(ctx.folder(exp), attempt(ctx, started, wall))
            res = stamped(res, ctx, wall, attempts) | {"folder": ctx.folder(exp).name}
            results.write(ctx.folder(exp), res)
            report.write(out)
            done[exp] = res
        if name == "all":
            (out / "all_wall_s.txt").write_text(f"{time.perf_counter() - t_all:.1f}\n")
            report.write(out)
    return done
