"""The ``mefx`` command line. Thin: parse, build a scenario, call the library, print."""

from __future__ import annotations

import inspect
import json
import os
import sys
import time
from pathlib import Path
from typing import Annotated, Optional

import typer
from mpi4py import MPI

from mefx import scenario as scn
from mefx.io.sizes import size_text

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Cardiac electromechanics with mechano-electric feedback (FEniCSx).")


def _version(value: bool) -> None:
    if value:
        from mefx.telemetry import versions

        v = versions()
        commit = f", commit {v['commit'][:12]}{' (modified)' if v.get('dirty') else ''}" \
            if v.get("commit") else ""
        typer.echo(f"mefx {v['mefx']}{commit} (dolfinx {v['dolfinx']}, PETSc {v['petsc']}, "
                   f"Python {v['python']})")
        raise typer.Exit()


@app.callback()
def _main(version: Annotated[bool, typer.Option(
        "--version", callback=_version, is_eager=True,
        help="print the versions of mefx, dolfinx, PETSc and Python, and exit")] = False):
    """Cardiac electromechanics with mechano-electric feedback (FEniCSx)."""

_root = MPI.COMM_WORLD.rank == 0


def _fail(message: str, code: int = 2) -> None:
    if _root:
        for line in message.splitlines():
            typer.echo(f"mefx: error: {line}", err=True)
    raise typer.Exit(code)


def _check_folder(out: Path | None) -> None:
    if out is not None and out.exists() and not out.is_dir():
        _fail(f"--out {out}: exists and is not a folder")


def _report(result: dict, as_json: bool, out: Path | None) -> None:
    if not _root:
        return
    if as_json:
        typer.echo(json.dumps(result, default=float))
        for w in result.get("warnings", []):       # without --json the run printed them
            typer.echo(f"mefx: warning: {w}", err=True)
        return
    cv = result.get("cv_m_per_s")
    apd = (result.get("probe") or {}).get("apd_ms")
    typer.echo(f"{result['steps']} steps in {result['wall_s']:.1f} s "
               f"({result['ms_per_step']:.3f} ms/step on {result['ranks']} rank(s))")
    if cv is not None:
        typer.echo(f"planar CV: {cv:.4f} m/s")
    if apd is not None:
        typer.echo(f"APD at the probe: {apd:.1f} ms")
    mech = result.get("mechanics")
    if mech and "pv" in mech:                  # a beat (a biventricle's: pv per cavity)
        pvs = mech["pv"] if "lv" in mech["pv"] else {"": mech["pv"]}
        for which, pv in pvs.items():
            typer.echo(f"beat{' ' + which.upper() if which else ''}: EDV {pv['EDV_mL']:.4g} mL, "
                       f"ESV {pv['ESV_mL']:.4g} mL, EF {100 * (pv['EF'] or 0):.1f} %, peak "
                       f"{pv['peak_pressure_mmHg']:.1f} mmHg"
                       + ("" if pv["ejected"] else " (no ejection yet)"))
    elif mech:
        typer.echo(f"mechanics: {mech['scheme']} scheme ({mech['scheme_reason']})")
        if mech.get("fallback"):
            typer.echo(f"  fell back to literal: {mech['fallback']}")
    if out is not None:
        sizes = result.get("output_bytes", {})
        big = sorted(sizes.items(), key=lambda kv: -kv[1])[:2]
        typer.echo(f"wrote {out}/summary.json and {len(sizes)} outputs, {size_text(sum(sizes.values()))}"
                   + (" (" + ", ".join(f"{k} {size_text(v)}" for k, v in big) + ")" if big else ""))


def _run_cli(sc, out: Path, as_json: bool, source: str, force: bool = False,
             resume: bool = False, overrides=()) -> dict:
    """runner.run under the command line's contract: one ``mefx: error`` line (code 2) for
    a scenario or folder that cannot run, a clean resumable stop on SIGINT/SIGTERM (a
    checkpoint and summary.json saying so, one line, code 128 + the signal), code 4 for a
    run that stopped."""
    from mefx.signals import RunInterrupted, stop_on_signals

    try:
        with stop_on_signals():
            from mefx import runner
            from mefx.geometry import GeometryError
            from mefx.io.checkpoint import CannotResume

            try:
                result = runner.run(sc, out, show_progress=not as_json, resume=resume,
                                    force=force, source=source, overrides=overrides)
            except runner.RunFolderError as e:
                _fail(f"--out {e}")
            except (CannotResume, GeometryError, scn.ScenarioError) as e:
                _fail(str(e))
    except typer.Exit:
        raise
    except Exception as e:                 # noqa: BLE001 (a bug's one line; the traceback on demand)
        if os.environ.get("MEFX_TRACEBACK"):
            raise
        _fail(f"{type(e).__name__}: {e} (MEFX_TRACEBACK=1 shows the traceback)", code=1)
    except RunInterrupted as e:
        at = ((e.summary or {}).get("stopped") or {}).get("checkpoint") or {"t_ms": e.t}
        how = (f"continue with --resume (checkpoint at t = {at['t_ms']:g} ms)" if e.checkpoint
               else "no checkpoint was written (output.checkpoint_interval): rerun with --force")
        if _root:
            typer.echo(f"mefx: {e} (summary.json says so); {how}" if out is not None else
                       f"mefx: {e}; {how}", err=True)
        raise typer.Exit(e.exit_code)
    _report(result, as_json, out)
    _exit_if_stopped(result)
    return result


_Sets = Annotated[Optional[list[str]], typer.Option(
    "--set", metavar="KEY=VALUE",
    help="change one key of the scenario, e.g. --set mesh.h=0.5 --set stimulus[0].radius=0.2 "
         "(a TOML value; repeatable, a later one wins)")]


@app.command()
def run(scenario: Annotated[Path, typer.Argument(help="scenario TOML file")],
        out: Annotated[Path, typer.Option("--out", "-o", help="output folder")] = Path("out/run"),
        as_json: Annotated[bool, typer.Option("--json", help="print one JSON line, no progress bar")] = False,
        force: Annotated[bool, typer.Option("--force", help="overwrite a finished run in --out")] = False,
        resume: Annotated[bool, typer.Option("--resume", help="continue from the last checkpoint in --out")] = False,
        sets: _Sets = None):
    """Run a scenario file and write fields, figures and summary.json to --out.
    SIGINT/SIGTERM stop it at the next step with a checkpoint: --resume continues.
    --set section.key=value changes a key of the file (repeatable; checked as if written
    there, recorded in summary.json)."""
    from mefx.signals import stop_on_signals

    with stop_on_signals():           # from here a signal stops the run cleanly, set-up included
        try:
            sc = scn.load(scenario, sets or ())
        except scn.ScenarioError as e:
            _fail(str(e))
        _run_cli(sc, out, as_json, str(scenario), force=force, resume=resume, overrides=sets or ())


def _exit_if_stopped(result: dict) -> None:
    """A run that stopped for a reason other than a recorded 'no propagation' is an error."""
    stopped = MPI.COMM_WORLD.bcast(result.get("stopped") if _root else None, root=0)
    recorded = MPI.COMM_WORLD.bcast(result.get("reason") if _root else None, root=0)
    if stopped and not (recorded or "").startswith("no propagation"):
        where = " (traceback in summary.json)" if stopped.get("traceback") else ""
        _fail(f"the run stopped at t = {stopped['t_ms']:g} ms: {stopped['message']}{where}", code=4)


def _resumable(call):
    """``call()`` (a sweep: reproduce, restitution) under
    :func:`mefx.experiments.sweep.interrupt_on_signals`: SIGINT/SIGTERM end it with one line
    saying how far it got and code 128 + the signal; a rerun resumes."""
    from mefx.experiments.sweep import Interrupted, interrupt_on_signals

    with interrupt_on_signals() as got:
        try:
            return call()
        except KeyboardInterrupt as exc:
            counts = (f" ({exc.done} of {exc.total} cases done)"
                      if isinstance(exc, Interrupted) and exc.total else "")
            if _root:
                typer.echo(f"mefx: interrupted; rerun the same command to resume{counts}", err=True)
            raise typer.Exit(128 + (got["signum"] or getattr(exc, "signum", 0) or 2)) from None


@app.command()
def demo(out: Annotated[Path, typer.Option("--out", "-o", help="output folder (a previous demo "
                                                             "there is replaced)")] = Path("out/demo"),
         as_json: Annotated[bool, typer.Option("--json", help="print one JSON line, no progress")] = False,
         show: Annotated[bool, typer.Option("--show", help="print the scenario and exit")] = False,
         sets: _Sets = None):
    """The built-in default: unloaded slab, S1 planar wave, then a point stimulus."""
    if show:
        typer.echo(scn.builtin_text("demo"))
        return
    import tomllib

    from mefx.overrides import apply_overrides

    try:
        sc = scn.from_dict(apply_overrides(tomllib.loads(scn.builtin_text("demo")), sets or ()),
                           "<built-in demo>")
    except scn.ScenarioError as e:
        _fail(str(e))
    t0 = time.perf_counter()
    _run_cli(sc, out, as_json, "<built-in demo>", force=True, overrides=sets or ())
    if _root and not as_json:
        typer.echo(f"demo: {time.perf_counter() - t0:.0f} s all told")


@app.command()
def cv(n: Annotated[int, typer.Option(help="squares per side")] = 100,
       dt: Annotated[float, typer.Option(help="time step, ms")] = 0.1,
       length: Annotated[float, typer.Option(help="slab side, cm")] = 6.2,
       mass: Annotated[str, typer.Option(help="consistent | lumped")] = "consistent",
       solver: Annotated[str, typer.Option(help="cg | lu")] = "cg",
       rtol: Annotated[float, typer.Option(help="CG relative tolerance")] = 1e-10,
       preset: Annotated[str, typer.Option(help="Fenton-Karma parameter set")] = "paper",
       loading: Annotated[str, typer.Option(help="static loading (none: the unloaded slab)")] = "none",
       case: Annotated[Optional[str], typer.Option(help="paper case A-D (sets d1, gs)")] = None,
       d1: Annotated[Optional[float], typer.Option(help="SAD D1")] = None,
       d2: Annotated[float, typer.Option(help="SAD D2 (with --d2-rule table)")] = 1e-5,
       d2_rule: Annotated[str, typer.Option(help="table | tenth (D1/10) | zero")] = "table",
       gs: Annotated[Optional[float], typer.Option(help="SAC conductance G_s")] = None,
       pullback: Annotated[str, typer.Option(help="exact | paper")] = "exact",
       trace: Annotated[str, typer.Option(help="plane-strain | 2d")] = "plane-strain",
       record_indefinite: Annotated[bool, typer.Option(
           help="for sweeps: an indefinite D is 'no propagation', not an error")] = False,
       duration: Annotated[Optional[float], typer.Option(help="ms (default 60 ms per cm)")] = None,
       solid_coarsening: Annotated[int, typer.Option(
           help="the solid on n/k squares per side (non-matching meshes)")] = 1,
       dim: Annotated[int, typer.Option(help="2: the slab; 3: the slab extruded to nz cubes "
                                             "of side h in z, tetrahedra")] = 2,
       nz: Annotated[int, typer.Option(help="with --dim 3: cells through the thickness")] = 1,
       z_faces: Annotated[str, typer.Option(
           help="with --dim 3: plane (u_z = 0 on both z faces) | free")] = "plane",
       as_json: Annotated[bool, typer.Option("--json", help="print one JSON line, no progress")] = False):
    """Planar conduction velocity (S1 from the left edge), unloaded or under a static
    loading with SAD and SAC: deformed-frame (physical) and reference-frame CV."""
    if dim not in (2, 3):
        _fail(f"--dim must be 2 or 3, got {dim}")
    if nz < 1:
        _fail(f"--nz must be >= 1, got {nz}")
    h = length / n
    mesh = ({"length": length, "n": n} if dim == 2 else
            {"kind": "box", "size": [length, length, nz * h], "h": h})
    data = {"name": "planar-cv", "mesh": mesh,
            "time": {"dt": dt, "duration": duration or 60.0 * length},
            "ionic": {"preset": preset},
            "monodomain": {"mass": mass, "solver": solver, "rtol": rtol},
            "stimulus": [{"region": "strip", "edge": "left", "cells": 3}],
            "output": {"fields": False}}
    if loading != "none":
        data["mechanics"] = {"loading": loading, "trace": trace, "solid_coarsening": solid_coarsening}
        if dim == 3:
            data["mechanics"]["z_faces"] = z_faces
    mef = {"case": case, "d1": d1, "d2": d2, "d2_rule": d2_rule, "gs": gs, "pullback": pullback,
           "on_indefinite": "record" if record_indefinite else "error"}
    data["mef"] = {k: v for k, v in mef.items() if v is not None}
    try:
        sc = scn.from_dict(data, "mefx cv")
    except scn.ScenarioError as e:
        _fail(str(e).replace("mesh.", "--").replace("time.", "--").replace("monodomain.", "--")
              .replace("ionic.", "--").replace("mef.", "--").replace("mechanics.", "--")
              .replace("solid_coarsening", "solid-coarsening").replace("z_faces", "z-faces"))
    from mefx import runner

    result = runner.run(sc, None, show_progress=not as_json, stop_when_cv_measured=True)
    _exit_if_stopped(result)
    if not _root:
        return
    line = {"cv_m_per_s": result.get("cv_m_per_s"),
            "cv_reference_m_per_s": result.get("cv_reference_m_per_s"),
            "propagated": result.get("propagated", False), "reason": result.get("reason"),
            "loading": loading, "mef": sc.mef.values() | {"d2": sc.mef.sad(sc.diffusion.d0).d2,
                                                          "pullback": pullback},
            "mechanics": result.get("mechanics"), "n": n, "h_cm": result["h_cm"], "dt_ms": dt,
            "length_cm": length, "dim": dim, "nz": nz if dim == 3 else None,
            "solid_coarsening": solid_coarsening, "mass": mass, "solver": solver, "rtol": rtol, "preset": preset,
            "fit": result.get("planar_cv"), "steps": result["steps"], "wall_s": result["wall_s"],
            "ms_per_step": result["ms_per_step"], "ranks": result["ranks"]}
    if as_json:
        typer.echo(json.dumps(line))
    elif not line["propagated"]:
        typer.echo(line["reason"] if line["reason"].startswith("no propagation") else f"no propagation: {line['reason']}")
    else:
        typer.echo(f"planar CV = {line['cv_m_per_s']:.4f} m/s (n = {n}, h = {result['h_cm']:.4f} cm, "
                   f"dt = {dt} ms, {mass} mass, {solver}, loading {loading})")
        if loading != "none":
            typer.echo(f"  reference-frame CV = {line['cv_reference_m_per_s']:.4f} m/s")


@app.command()
def mechanics(loading: Annotated[str, typer.Option(help="loading preset (mefx mechanics --list)")] = "cv-static",
              n: Annotated[int, typer.Option(help="squares per side")] = 100,
              length: Annotated[float, typer.Option(help="slab side, cm")] = 6.2,
              amplitude: Annotated[Optional[float], typer.Option(
                  help="displacement as a fraction of L, or traction (default: the preset's)")] = None,
              t: Annotated[Optional[float], typer.Option(
                  help="time (ms) at which to evaluate the load's time law (default: full load)")] = None,
              trace: Annotated[str, typer.Option(help="plane-strain | 2d")] = "plane-strain",
              active: Annotated[str, typer.Option(help="J-Cinv | Cinv | fibre")] = "J-Cinv",
              ta: Annotated[float, typer.Option("--ta", help="uniform active tension T_a")] = 0.0,
              linear: Annotated[str, typer.Option(help="mumps | bicgstab-ilu")] = "mumps",
              continuation: Annotated[bool, typer.Option(help="cut the load increment on divergence")] = True,
              max_it: Annotated[int, typer.Option(help="Newton iterations per load step")] = 25,
              d1: Annotated[float, typer.Option(help="SAD D1 for the reported eigenvalue of D")] = 0.0,
              d2: Annotated[float, typer.Option(help="SAD D2")] = 1e-5,
              pullback: Annotated[str, typer.Option(help="exact | paper")] = "exact",
              out: Annotated[Optional[Path], typer.Option("--out", "-o",
                  help="write state.bp (ParaView), state.png and mechanics.json here")] = None,
              as_json: Annotated[bool, typer.Option("--json", help="print one JSON line")] = False,
              list_: Annotated[bool, typer.Option("--list", help="list the loading presets")] = False):
    """Solve one mechanical state of the slab (from rest) and print its numbers."""
    from mefx import loading as ld

    if list_:
        for name, item in ld.PRESETS.items():
            typer.echo(f"{name:32s} {item.description}")
        return
    _check_folder(out)
    try:
        load = ld.preset(loading)
        if amplitude is not None:
            load = load.with_(amplitude=amplitude)
        from mefx.diffusion import StressAssistedDiffusion
        from mefx.geometry import Slab
        from mefx.solid import ActiveStress, CardiacModel, MooneyRivlin, SolverPolicy
        from mefx.static import StaticProblem

        problem = StaticProblem(load, Slab.square(length, n),
                                CardiacModel(MooneyRivlin(trace=trace), ActiveStress(active)),
                                SolverPolicy(linear=linear, continuation=continuation, max_it=max_it),
                                StressAssistedDiffusion(d1=d1, d2=d2, pullback=pullback), t)
    except (KeyError, ValueError) as e:
        _fail(str(e).strip("'\""))
    from mefx import static

    result = static.solve(problem, out=out, active_tension=ta)
    line = result.numbers
    if _root:
        if as_json:
            typer.echo(json.dumps(line))
        elif line["converged"]:
            s = line["sigma_centre"]
            typer.echo(f"{loading}: converged in {line['newton_iterations']} Newton iterations "
                       f"({line['load_cuts']} cuts), {line['wall_s']:.2f} s, {line['dofs']} dofs")
            typer.echo(f"  sigma at the centre: [[{s[0][0]:.4g}, {s[0][1]:.3g}], [{s[1][0]:.3g}, {s[1][1]:.4g}]]")
            typer.echo(f"  J in [{line['J_min']:.4f}, {line['J_max']:.4f}] (interior "
                       f"[{line['interior']['J_min']:.6f}, {line['interior']['J_max']:.6f}]), "
                       f"lambda max {line['lambda_max']:.4f}, max |u| {line['max_displacement_cm']:.4f} cm")
    if not line["converged"]:
        _fail(line["error"], code=3)


@app.command()
def reproduce(name: Annotated[str, typer.Argument(help="baseline-cv | cv-sweep | s1s2 | point | corners | "
                                                 "spiral-drift | chirality | ambiguities | calibration | all (the paper), or "
                                                 "niederer | land (the EP and mechanics benchmarks) | "
                                                 "lv-beat | biv-beat (one beat of the ventricle or the "
                                                 "biventricle per feedback) | commotio (a blow "
                                                 "timed on the T wave)")],
              out: Annotated[Path, typer.Option("--out", "-o", help="reproduction folder")] = Path("out/reproduce"),
              quick: Annotated[bool, typer.Option("--quick", help="coarse mesh, short runs: every step, in minutes")] = False,
              workers: Annotated[Optional[int], typer.Option(
                  help="processes running cases (default: the cores; 1: here, serially)")] = None,
              length: Annotated[Optional[float], typer.Option(
                  "--length", help="spiral-drift, chirality: side of the slab in cm at the paper's h "
                                   "(12.4: 200 × 200); results in DIR/NAME-L<side>")] = None,
              stress_scale: Annotated[Optional[float], typer.Option(
                  "--stress-scale", help="baseline-cv, s1s2, spiral-drift, chirality: every stress in D "
                                         "scaled by s (D1 → sD1, D2 → s²D2); DIR/NAME-s<s>")] = None,
              scheduler: Annotated[Optional[str], typer.Option(
                  help="run the cases on a Dask scheduler: tcp://HOST:PORT or its scheduler "
                       "file (docs: reproduction, §Sweeps on a cluster)")] = None,
              cluster: Annotated[Optional[str], typer.Option(
                  help="start a Dask cluster for the sweep: slurm | pbs (dask-jobqueue) | local")] = None,
              cluster_jobs: Annotated[int, typer.Option(help="--cluster slurm/pbs: batch jobs")] = 1,
              cluster_option: Annotated[Optional[list[str]], typer.Option(
                  help="--cluster slurm/pbs: KEY=VALUE for the job (cores=, memory=, walltime=, "
                       "queue=, account=, ...); repeatable")] = None,
              ranks_per_case: Annotated[int, typer.Option(
                  help="run each case as an MPI job of k ranks (mpiexec -n k)")] = 1,
              launcher: Annotated[Optional[str], typer.Option(
                  help="with --ranks-per-case: the command that starts the ranks (default: the "
                       "venv's mpiexec; e.g. 'srun --mpi=pmix')")] = None):
    """Reproduce an experiment of the paper (docs: reproduction) or a community benchmark
    (docs: benchmarks): DIR/NAME/results.json, figures, and DIR/report.md over everything run
    so far. Resumable: a rerun skips finished cases.
    Under mpiexec the cases run on the ranks. SIGINT/SIGTERM stop it quietly (the running
    cases ended, the finished ones kept; exit code 130/143): rerun the same command to
    resume."""
    from mefx import experiments

    if name not in experiments.NAMES:
        _fail(f"unknown experiment {name!r}; known: {', '.join(experiments.NAMES)}")
    if workers is not None and workers < 1:
        _fail("--workers must be >= 1")
    if length is not None or stress_scale is not None:
        from mefx.experiments.modes import FULL, QUICK

        try:
            experiments.sized(name, QUICK if quick else FULL, length, stress_scale)
        except ValueError as e:
            _fail(str(e))
    where = _where(workers, scheduler, cluster, cluster_jobs, cluster_option, ranks_per_case,
                   launcher)
    _check_folder(out)
    from mefx.experiments.executors import ExecutorError

    try:
        done = _resumable(lambda: experiments.reproduce(name, out, quick=quick, workers=workers,
                                                        length=length, stress_scale=stress_scale,
                                                        where=where))
    except ExecutorError as e:
        _fail(str(e))
    if done is None:
        return
    for exp, res in done.items():
        n = len(res.get("attempts", ()))
        wall = (f"{res['wall_s']:.0f} s" if n < 2 else
                f"{res['wall_s']:.0f} s ({res['wall_total_s']:.0f} s over {n} attempts)")
        if res.get("benchmark"):
            typer.echo(f"{exp}: {len(res['runs'])} runs, {wall} -> {out / res.get('folder', exp)}/results.json")
            for note in res["notes"][:2]:
                typer.echo(f"  {note}")
            if res["failed"]:
                res["error"] = f"{len(res['failed'])} run(s) failed: {', '.join(res['failed'])}"
            continue
        bad = sum(r["verdict"] == "mismatch" for r in res["rows"])
        ok = sum(r["verdict"] == "match" for r in res["rows"])
        typer.echo(f"{exp}: {ok} match, {bad} mismatch, {wall} -> "
                   f"{out / res.get('folder', exp)}/results.json"
                   + (f"  FAILED: {res['error']}" if res.get("error") else ""))
    typer.echo(f"report: {out / 'report.md'}")
    failed = [exp for exp, res in done.items() if res.get("error")]
    if failed:
        _fail(f"failed: {', '.join(failed)} (tracebacks in their results.json)", code=4)


def _where(workers, scheduler, cluster, cluster_jobs, cluster_option, ranks_per_case, launcher):
    """The sweep flags as a :class:`mefx.experiments.executors.Where`, or None for the
    local pool of ``--workers`` (as before); a bad combination fails in one line."""
    from mefx.experiments.executors import Where, parse_options

    if (scheduler, cluster, cluster_option, launcher) == (None, None, None, None) \
            and (cluster_jobs, ranks_per_case) == (1, 1):
        return None
    try:
        return Where(workers=workers, scheduler=scheduler, cluster=cluster,
                     cluster_jobs=cluster_jobs, cluster_options=parse_options(cluster_option),
                     ranks_per_case=ranks_per_case,
                     launcher=launcher)
    except ValueError as e:
        _fail(str(e))


@app.command("report")
def report_(folder: Annotated[Path, typer.Argument(help="a reproduction folder (mefx reproduce --out)")],
            html: Annotated[bool, typer.Option("--html", help="print the HTML report's path instead")] = False):
    """Rewrite DIR/report.md and the self-contained DIR/report.html (figures embedded) from
    every DIR/NAME/results.json."""
    from mefx import report

    if not folder.is_dir():
        _fail(f"{folder}: no such folder")
    path = report.write(folder)
    if _root:
        typer.echo(path.with_suffix(".html") if html else path)


@app.command()
def restitution(
        model: Annotated[str, typer.Option(help="a Fenton-Karma preset (paper, fk1998-br, ...) or an "
                                               ".ode model (tentusscher-panfilov-2006-epi, a path)")] = "paper",
        potential: Annotated[Optional[str], typer.Option(help="the .ode model's potential (default V)")] = None,
        protocol: Annotated[str, typer.Option(help="s1s2 | dynamic")] = "s1s2",
        bcl: Annotated[float, typer.Option(help="S1 basic cycle length, ms (dynamic: the longest BCL)")] = 1000.0,
        s1_count: Annotated[int, typer.Option(help="s1s2: S1 stimuli before the S2")] = 10,
        ci_max: Annotated[Optional[float], typer.Option(help="s1s2: longest coupling interval, ms (default: BCL)")] = None,
        ci_min: Annotated[Optional[float], typer.Option(help="s1s2: shortest coupling interval, ms (default: BCL/5)")] = None,
        ci_step: Annotated[float, typer.Option(help="s1s2: coupling interval step, ms")] = 25.0,
        bcl_min: Annotated[Optional[float], typer.Option(help="dynamic: shortest BCL, ms (default: BCL/4)")] = None,
        bcl_step: Annotated[float, typer.Option(help="dynamic: BCL step, ms")] = 50.0,
        beats: Annotated[int, typer.Option(help="dynamic: beats per BCL (the last is measured)")] = 10,
        tissue: Annotated[str, typer.Option(help="cell | cable")] = "cell",
        length: Annotated[float, typer.Option(help="cable: length, cm")] = 2.0,
        h: Annotated[float, typer.Option("--h", help="cable: mesh spacing, cm")] = 0.025,
        ny: Annotated[int, typer.Option(help="cable: cells across")] = 2,
        d0: Annotated[Optional[float], typer.Option(help="cable: diffusivity D0, cm²/ms (default the scenario's, 1e-3)")] = None,
        dt: Annotated[Optional[float], typer.Option(help="time step, ms (default 0.01 cell, 0.05 cable)")] = None,
        stim_amplitude: Annotated[Optional[float], typer.Option(
            help="pulse amplitude, potential per ms (default: 2 × the cell's capture amplitude; 5 × in a cable)")] = None,
        stim_duration: Annotated[float, typer.Option(help="pulse duration, ms")] = 2.0,
        threshold: Annotated[Optional[float], typer.Option(
            help="activation threshold (default: halfway from rest to the cell's AP peak)")] = None,
        loading: Annotated[str, typer.Option(help="cable: static loading (none: unloaded), as mefx cv")] = "none",
        case: Annotated[Optional[str], typer.Option(help="with --loading: paper case A-D (SAD, SAC)")] = None,
        workers: Annotated[Optional[int], typer.Option(help="processes running points (default: the cores; 1: here)")] = None,
        out: Annotated[Path, typer.Option("--out", "-o", help="output folder")] = Path("out/restitution"),
        as_json: Annotated[bool, typer.Option("--json", help="print the curve's numbers as one JSON line")] = False):
    """APD (and, in a cable, CV) restitution by an S1-S2 or a dynamic protocol (docs:
    restitution): DIR/results.json (every point: interval, DI, APD90, CV, propagated; the
    maximal slope, the shortest interval eliciting/propagating an AP) and the figures
    apd90_vs_di.png, cv_vs_di.png. One sweep case per interval: a rerun skips finished points."""
    from mefx import scenario as scn_
    from mefx.analysis.restitution import Cable, Dynamic, ProtocolError, Pulse, S1S2, downward
    from mefx.experiments import restitution as er

    def option(field: str) -> str:
        return {"coupling": "--ci-min"}.get(field, "--" + field.replace("_", "-"))

    if protocol not in ("s1s2", "dynamic"):
        _fail(f"--protocol must be s1s2 or dynamic, got {protocol!r}")
    if tissue not in ("cell", "cable"):
        _fail(f"--tissue must be cell or cable, got {tissue!r}")
    if workers is not None and workers < 1:
        _fail("--workers must be >= 1")
    cable_run = tissue == "cable"
    try:
        cable = Cable(length, h, ny) if cable_run else None
        if bcl <= 0:
            raise ProtocolError("bcl", f"must be > 0, got {bcl:g}")
        if protocol == "s1s2":
            intervals = downward(bcl if ci_max is None else ci_max, bcl / 5 if ci_min is None else ci_min,
                                 ci_step, "ci")
        else:
            intervals = downward(bcl, bcl / 4 if bcl_min is None else bcl_min, bcl_step, "bcl")
        trial = Pulse(1.0, stim_duration)        # the protocol's checks before the model's
        (S1S2(bcl, s1_count, intervals, trial) if protocol == "s1s2" else
         Dynamic(intervals, beats, trial))
        time_step = dt if dt is not None else (er.CABLE_DT_MS if cable_run else er.CELL_DT_MS)
        if not time_step > 0:
            raise ProtocolError("dt", f"must be > 0, got {time_step:g}")
        cell = er.load_model(model, potential)
        pulse = (Pulse(stim_amplitude, stim_duration) if stim_amplitude is not None else
                 er.default_pulse(cell, cable_run, stim_duration))
        proto = (S1S2(bcl, s1_count, intervals, pulse) if protocol == "s1s2" else
                 Dynamic(intervals, beats, pulse))
        thr = threshold if threshold is not None else er.activation_threshold(
            cell, pulse if not cable_run else er.default_pulse(cell, False, stim_duration))
        setup = er.Setup(model, proto, time_step, thr, potential, cable, d0,
                         None if loading == "none" else loading, case)
        if cable_run:           # the scenario's own checks (loading, case, D0) before any run
            scn_.from_dict(er.cable_scenario(setup, 1.0, [0.0], "restitution"), "mefx restitution")
    except ProtocolError as e:
        _fail(f"{option(e.field)}: {e.message}")
    except scn_.ScenarioError as e:
        _fail(str(e).replace("mefx restitution: ", "").replace("mechanics.loading", "--loading")
              .replace("mef.case", "--case").replace("diffusion.d0", "--d0"))
    _check_folder(out)
    res = _resumable(lambda: er.run(setup, out, workers=workers, progress=not as_json))
    if res is None:
        return
    figures = er.write(res, out)
    line = {"points": len(res["points"]), "failed": len(res["failed"]),
            "max_slope": res["max_slope"]["finite_difference"],
            "max_slope_fit": res["max_slope"]["fit"],
            "shortest_elicited_ms": res["elicited"]["shortest_ms"],
            "shortest_propagated_ms": (res.get("propagated") or {}).get("shortest_ms"),
            "results": str(out / "results.json"), "figures": figures}
    if as_json:
        typer.echo(json.dumps(line))
    else:
        name = "coupling interval" if protocol == "s1s2" else "BCL"
        slope = line["max_slope"]
        typer.echo(f"restitution: {line['points']} points -> {out / 'results.json'}, "
                   + ", ".join(figures))
        typer.echo(f"  max slope of APD90(DI): "
                   + (f"{slope:.3g} (finite differences, at DI {res['max_slope']['at_di_ms']:.1f} ms)"
                      if slope is not None else res["max_slope"]["reason"]))
        typer.echo(f"  shortest {name} eliciting an AP: {line['shortest_elicited_ms']} ms"
                   + (f"; propagating to the far end: {line['shortest_propagated_ms']} ms"
                      if cable_run else ""))
    if res["failed"]:
        _fail(f"{len(res['failed'])} point(s) failed: {', '.join(res['failed'])} "
              "(tracebacks in their cases/*/error.json)", code=4)


def _flowing(doc: str) -> str:
    """A docstring as flowing paragraphs: each paragraph one line (the source's line breaks
    gone, blank lines between paragraphs kept), for the help formatter to wrap to the
    terminal; the command list shows a command's help with its line breaks otherwise."""
    paragraphs = inspect.cleandoc(doc).split("\n\n")
    return "\n\n".join(" ".join(p.split()) for p in paragraphs)


for _info in app.registered_commands:
    if _info.help is None and _info.callback.__doc__:
        _info.help = _flowing(_info.callback.__doc__)


def main() -> None:
    try:
        app()
    except KeyboardInterrupt:
        sys.exit(130)


if __name__ == "__main__":
    main()
