"""Reproductions of the paper's experiments (SPEC §9), ``mefx reproduce NAME``.

Each experiment is a module with ``NAME``, ``TITLE``, ``SPEC_ITEM`` and ``run(ctx) ->
dict``; its runs are cases of sweeps (:mod:`mefx.experiments.sweep`: parallel,
resumable). :func:`reproduce` runs one (or ``all``), writes ``DIR/NAME/results.json``
and rewrites ``DIR/report.md`` from every results.json in DIR.
"""

from __future__ import annotations

import time
import traceback
from datetime import datetime, timezone
from pathlib import Path

from mpi4py import MPI

from mefx import __version__

ORDER = ("baseline-cv", "cv-sweep", "s1s2", "point", "corners", "spiral-drift", "chirality",
         "ambiguities")
BENCHMARKS = ("niederer", "land")
"""Community benchmarks: reproduced by name only (not part of ``all``, which is the paper)."""
NAMES = (*ORDER, *BENCHMARKS, "all")


def module(name: str):
    from importlib import import_module

    mod = {"baseline-cv": "baseline_cv", "cv-sweep": "cv_sweep", "s1s2": "s1s2",
           "point": "point", "corners": "corners", "spiral-drift": "spiral_drift",
           "chirality": "chirality", "ambiguities": "ambiguities", "niederer": "niederer", "land": "land"}[name]
    return import_module(f"mefx.experiments.{mod}")


def reproduce(name: str, out: Path, quick: bool = False, workers: int | None = None,
              mode=None, progress: bool = True) -> dict | None:
    """Run experiment ``name`` (or ``all``, in SPEC order) into ``out``. ``mode``
    overrides the sizes (:mod:`mefx.experiments.modes`); ``quick`` picks ``QUICK``.
    Returns {name: results} on rank 0 (None on the ranks of an mpiexec launch that
    only run cases). Under ``all`` an experiment that raises is recorded (``error`` in its
    results.json and the report) and the next one runs; alone, it raises."""
    from mefx import report
    from mefx.experiments import results
    from mefx.experiments.context import WORKER_RANK, Context, session_executor
    from mefx.experiments.modes import FULL, QUICK

    if name not in NAMES:
        raise ValueError(f"unknown experiment {name!r}; known: {', '.join(NAMES)}")
    mode = mode or (QUICK if quick else FULL)
    out = Path(out)
    todo = ORDER if name == "all" else (name,)
    done = {}
    with session_executor(workers) as pool:
        if pool is WORKER_RANK:
            return None
        out.mkdir(parents=True, exist_ok=True)
        ctx = Context(out, mode, pool, progress)
        t_all = time.perf_counter()
        for exp in todo:
            mod = module(exp)
            t0 = time.perf_counter()
            ctx.tally = {}
            try:
                res = mod.run(ctx)
            except Exception as exc:
                if name != "all":
                    raise
                # one experiment's failure must not cost the others: say so in the report
                res = {"experiment": exp, "title": mod.TITLE, "spec_item": mod.SPEC_ITEM,
                       "rows": [], "claims": [], "figures": [], "options": {},
                       "error": f"{type(exc).__name__}: {exc}",
                       "traceback": traceback.format_exc(),
                       "notes": [f"FAILED: {type(exc).__name__}: {exc}"]}
            res |= {"mode": mode.as_dict(), "quick": mode.quick, "wall_s": time.perf_counter() - t0,
                    "sweeps": ctx.tally,
                    "case_wall_s": sum(t["case_wall_s"] for t in ctx.tally.values()),
                    "finished": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                    "mefx": __version__, "ranks": MPI.COMM_WORLD.size,
                    "executor": type(pool).__name__ if pool is not None else "serial"}
            results.write(ctx.folder(exp), res)
            report.write(out)
            done[exp] = res
        if name == "all":
            (out / "all_wall_s.txt").write_text(f"{time.perf_counter() - t_all:.1f}\n")
            report.write(out)
    return done
