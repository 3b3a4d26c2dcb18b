"""From a validated scenario to a finished run folder: fields, figures, summary.json."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Sequence

import numpy as np
from mpi4py import MPI

from mefx import __version__
from mefx.analysis.activation import ActivationTimes
from mefx.analysis.apd import ProbeTrace
from mefx.analysis import registry
from mefx.analysis.base import Outputs, RunFolder
from mefx.analysis.cv import centre_line_nodes, planar_cv
from mefx.coupling import ElectroSetup, MechanicsSetup, Simulation
from mefx.errors import RunFolderError
from mefx.geometry import Block, Slab
from mefx import preflight
from mefx.io import checkpoint, figures
from mefx.io.fields import FieldWriter, write_static
from mefx.progress import progress_bar
from mefx.scenario import Scenario, StripStimulus
from mefx import signals
from mefx.telemetry import machine, versions


def mechanics_setup(sc: Scenario) -> MechanicsSetup | None:
    """The solid's setup, as the scenario's validation built it."""
    return sc.mechanics_setup()


def electro_setup(sc: Scenario) -> ElectroSetup:
    from mefx.impact import scenario_geometry

    return ElectroSetup(geometry=scenario_geometry(sc), ionic=sc.ionic.cell_model(),
                        diffusion=sc.diffusion_value(), dt=sc.time.dt, stimuli=sc.stimuli(),
                        mass=sc.monodomain.mass, solver=sc.monodomain.linear_solver(),
                        mechanics=mechanics_setup(sc), ionic_current=sc.ionic.current)


def simulation(sc, comm: MPI.Comm = MPI.COMM_WORLD) -> Simulation:
    """The one coupled run of a scenario: built by the scenario itself where it couples
    more than the paper's feedback (a beat: the ventricle's coupling), else the EP and the
    feedback of :func:`electro_setup`."""
    build = getattr(sc, "simulation", None)
    return build(comm) if build is not None else Simulation(electro_setup(sc), comm)


def has_planar_s1(sc: Scenario) -> bool:
    return any(isinstance(s, StripStimulus) and s.edge == "left" for s in sc.stimulus)


def local_displacement(sim) -> np.ndarray:
    """The displacement φ at this rank's P1 nodes, (n_local, gdim); zero without a solid."""
    fb = sim.feedback
    d = sim.mesh.geometry.dim
    if fb is None:
        return np.zeros((len(sim.u.x.array), d))
    return fb.displacement().x.array.reshape(-1, d)


def analysis_observers(sc: Scenario, sim=None, out: Path | None = None,
                       needs_folder: bool = False) -> list:
    """The optional observers ``sc`` asks for, as their declarations build them
    (:mod:`mefx.analysis.registry`), in the registry's order: those for any run, or with
    ``needs_folder`` those built only for a run with an output folder."""
    ctx = registry.RunContext(sim, out, local_displacement)
    return [obs for spec in registry.specs()
            if spec.needs_folder == needs_folder and spec.declared_in(sc.analysis)
            for obs in spec.build(sc, ctx)]


#: What a run writes into its folder besides its observers' files (``clear_outputs``
#: removes these and those of :func:`outputs`, nothing else).
OWN_OUTPUTS = ("summary.json", "final.npz", "activation.npz", "activation*.png", "probe.png",
               "fields.bp", "fields-*.bp", "fibres.bp", "frames", "checkpoint")


def outputs() -> tuple[str, ...]:
    """Every file (glob pattern) a run may write: its own and its observers'."""
    return (*OWN_OUTPUTS, *registry.outputs())


def clear_outputs(out: Path) -> list[str]:
    """Remove a previous run's outputs from ``out`` (``--force``), leaving any other file:
    a rerun must not leave frames or checkpoints of the old one beside its own."""
    import shutil

    removed = []
    for pattern in outputs():
        for path in sorted(Path(out).glob(pattern)):
            shutil.rmtree(path) if path.is_dir() else path.unlink()
            removed.append(path.name)
    return removed


def prepare_folder(out: Path, force: bool = False, resume: bool = False,
                   comm: MPI.Comm = MPI.COMM_WORLD) -> None:
    """The guards of a run folder, for the command line and the Python API alike: a
    finished run is replaced only with ``force`` (its outputs removed first), a killed one
    or one stopped by a signal (its summary.json says so) is continued with ``resume`` or
    replaced with ``force``."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise RunFolderError(f"{out}: exists and is not a folder")
    finished = (out / "summary.json").exists() and not _stopped_by_signal(out)
    if resume:
        if finished:
            raise RunFolderError(f"{out}: the run is finished (summary.json); nothing to resume")
        return
    if not force:
        if finished:
            raise RunFolderError(f"{out}: holds a finished run (summary.json); use --force "
                                 "(force=True) to replace it")
        meta = checkpoint.read_meta(out)
        if meta is not None:
            raise RunFolderError(f"{out}: holds an unfinished run (checkpoint at t = "
                                 f"{meta['t_ms']:g} ms): --resume to continue it, --force to "
                                 "start over")
        if (out / "summary.json").exists():      # stopped by a signal (else finished)
            raise RunFolderError(f"{out}: holds a run stopped by a signal before any "
                                 "checkpoint (output.checkpoint_interval): --force to start over")
        return
    if comm.rank == 0 and out.is_dir():
        clear_outputs(out)
    comm.barrier()


def _stopped_by_signal(out: Path) -> bool:
    """Whether ``out/summary.json`` is that of a run stopped by SIGINT/SIGTERM (unfinished:
    ``--resume`` continues it, and its own summary replaces this one)."""
    try:
        return signals.is_signal_stop(json.loads((out / "summary.json").read_text()))
    except (OSError, ValueError):
        return False


def _write_json(path: Path, data: dict) -> None:
    from mefx.io import atomic

    atomic.write_json(path, data, indent=2, default=float)


def _warn(message: str, show: bool) -> None:
    if show and MPI.COMM_WORLD.rank == 0:
        print(f"mefx: warning: {message}", file=sys.stderr, flush=True)


def run(sc: Scenario, out: Path | None, show_progress: bool = True,
        stop_when_cv_measured: bool = False, comm: MPI.Comm = MPI.COMM_WORLD,
        resume: bool = False, extra_observers=(), start_from: Path | None = None,
        force: bool = False, source: str | None = None, overrides: Sequence[str] = ()) -> dict:
    """Run one scenario. With ``out`` None nothing is written (measurements only). With
    ``resume`` the run continues from the last checkpoint in ``out``; a folder holding a
    finished (or a killed) run is refused unless ``force`` (``RunFolderError``).

    Before the first step the scenario is checked on the built mesh and cell model
    (:mod:`mefx.preflight`): what cannot run raises ``ScenarioError`` before anything is
    written; warnings go to stderr (with ``show_progress``) and to ``warnings`` in the
    summary. A run that stops (a guard, or any exception in the loop) returns its summary
    with ``stopped`` and leaves readable partial outputs; one stopped by SIGINT/SIGTERM
    inside :func:`mefx.signals.stop_on_signals` (at the next step, or before the first
    when the signal came during the set-up) writes a last checkpoint and summary.json with
    ``stopped`` of kind ``signal`` (the signal, t, steps, wall time, the files so far),
    then raises :class:`mefx.signals.RunInterrupted` (its ``summary``); ``resume``
    continues it.

    ``extra_observers`` watch the run besides the scenario's own. ``start_from``: a
    folder holding a checkpoint written by *another* run whose state this scenario shares
    at that time (the S1 wave before S2 starts, the unloaded slab before t2): the run
    starts from that state, not from rest; its observers start fresh. The caller vouches
    for the sharing (see :mod:`mefx.experiments.prefix`).

    ``overrides``: the ``section.key=value`` lines already applied to ``sc`` (``mefx run
    --set``), recorded in the summary as ``overrides`` and said before the first step.

    A problem that runs itself (``sc.runs_itself``: the elastodynamics benchmark,
    mechanics only) is handed the same arguments (``sc.run``)."""
    if getattr(sc, "runs_itself", False):
        return sc.run(None if out is None else Path(out), show_progress=show_progress, comm=comm,
                   force=force, resume=resume, overrides=overrides, source=source)
    if out is not None:
        prepare_folder(out, force, resume, comm)
    t0 = time.perf_counter()
    with simulation(sc, comm) as sim:
        warnings = preflight.check(sc, sim, source or f"scenario {sc.name!r}")
        for w in warnings:
            _warn(w, show_progress)
        result = _run(sim, sc, None if out is None else Path(out), time.perf_counter() - t0,
                      show_progress, stop_when_cv_measured, resume, extra_observers, start_from,
                      warnings, list(overrides))
    for w in result.get("warnings", [])[len(warnings):]:    # found during and after the run
        _warn(w, show_progress)
    return result


def _restore(sim: Simulation, out, fp: str, resume: bool, start_from):
    """(observer states to restore, resumed-from time, the start_from checkpoint's meta)."""
    if resume:
        meta, states = checkpoint.restore(sim, out, fp)
        return states, meta["t_ms"], None
    if start_from is not None:
        meta = checkpoint.read_meta(start_from)
        if meta is None:
            raise checkpoint.CannotResume(f"{start_from}: no complete checkpoint to start from")
        checkpoint.restore(sim, start_from, meta["fingerprint"])
        return None, None, meta
    return None, None, None


def _writers(sc: Scenario, sim: Simulation, out: Path, resumed_from) -> list:
    """The output observers: fields (one VTX file per interval) and PNG frames."""
    writers = []
    groups = preflight.field_groups(sc, sim)
    for interval, names in groups.items():
        stem = "fields" if interval == sc.output.field_interval or len(groups) == 1 \
            else f"fields-{interval:g}ms"
        if resumed_from is not None:
            stem += f"-from-{resumed_from:g}ms"
        writers.append(FieldWriter(out / f"{stem}.bp", names, interval, sc.output.mesh,
                                   sc.output.field_precision))
    if sc.output.snapshots:
        writers.append(figures.Snapshots(out / "frames", sc.output.snapshots))
    return writers


def _run(sim: Simulation, sc: Scenario, out: Path | None, setup_s: float, show_progress: bool,
         stop_when_cv_measured: bool, resume: bool, extra_observers, start_from,
         warnings: list[str], overrides: list[str]) -> dict:
    comm = sim.comm
    fp = checkpoint.fingerprint(sc.model_dump(mode="json"))
    restore_states, resumed_from, shared = _restore(sim, out, fp, resume, start_from)
    resumed_meta = checkpoint.read_meta(out) if resumed_from is not None else None
    geometry = sim.setup.geometry
    slab = geometry if isinstance(geometry, (Slab, Block)) else None     # CV on (3D) slabs
    lo, hi = sim.domain.bounds()
    # one activation map per wave: crossings from a stimulus' start to the next one's
    starts = sorted({s.start for s in sim.setup.stimuli}) or [0.0]
    starts[0] = 0.0
    maps = [ActivationTimes(sc.analysis.activation_threshold, a, b,
                            "activation" if k == 0 else f"activation_{k}", draw=True,
                            primary=k == 0)
            for k, (a, b) in enumerate(zip(starts, starts[1:] + [np.inf]))]
    activation = maps[0]
    probe = ProbeTrace(sc.analysis.probe or tuple(0.5 * (lo + hi)), sc.analysis.apd_threshold,
                       figures.Potential.of(sim.setup.ionic, sc.mef.potential_range),
                       "the default probe, the bounding box's centre,")
    moved = probe.place(sim.V)          # a given probe outside the mesh: refused by preflight
    if moved is not None:
        warnings.append(moved)
        _warn(moved, show_progress)
    extra = [*analysis_observers(sc, sim, out), *extra_observers]
    observers = [*maps, probe, *extra]
    if out is not None:
        written = analysis_observers(sc, sim, out, needs_folder=True)   # after the caller's
        extra += written
        observers += written
        if comm.rank == 0:
            out.mkdir(parents=True, exist_ok=True)
        comm.barrier()
        if sim.fibres and resumed_from is None:
            write_static(out / "fibres.bp", sim.fibres.values())
        observers += _writers(sc, sim, out, resumed_from)

    stop = None
    want_cv = sc.analysis.planar_cv and has_planar_s1(sc) and slab is not None
    if stop_when_cv_measured and want_cv:
        fit_nodes = centre_line_nodes(sim.coords, slab.lx, slab.ly)
        stop = lambda s: activation.all_activated(fit_nodes)  # noqa: E731

    checkpointer = None
    if out is not None and sc.output.checkpoint_interval:
        checkpointer = checkpoint.Checkpointer(out, sc.output.checkpoint_interval, fp, observers)
        checkpointer.wall_before = setup_s + ((resumed_meta or {}).get("wall_s") or 0.0)
        observers.append(checkpointer)
    if overrides and show_progress and comm.rank == 0:
        print(f"{sc.name}: " + " ".join(f"--set {a}" for a in overrides), file=sys.stderr, flush=True)
    with progress_bar(sc.time.duration, sc.name, show_progress, start=sim.t) as update:
        summary = sim.run(sc.time.duration, observers, progress=update, stop=stop,
                          restore_states=restore_states)
    if sim.interrupted:
        _interrupted(sim, sc, out, checkpointer, summary, setup_s, resumed_meta, warnings, overrides)
    summary["setup_s"] = setup_s
    if resumed_from is not None:     # the wall time of every attempt, to its last checkpoint
        before = resumed_meta.get("wall_s")
        summary["wall_s_all_attempts"] = None if before is None else before + setup_s + summary["wall_s"]
    summary["warnings"] = [*warnings, *summary.get("warnings", [])]
    if resumed_from is not None:
        summary["resumed_from_ms"] = resumed_from
    if shared is not None:
        summary["started_from"] = {"folder": str(start_from), "t_ms": shared["t_ms"]}

    if out is not None:
        for obs in extra:                     # collective writers first, then rank 0's files
            if isinstance(obs, Outputs):
                obs.write_fields(out)
    g = sim.gatherer
    deformed = sim.deformed_coords()
    final = {f.name: g.gather(f.x.array) for f in (sim.u, *sim.states.values(), sim.Ta, sim.lam)}
    if want_cv and g.is_root:
        ref = planar_cv(g.coords, activation.map, slab.lx, slab.ly)
        phys = planar_cv(g.coords, activation.map, slab.lx, slab.ly, positions=deformed)
        summary["planar_cv"] = phys.as_dict()
        summary["planar_cv_reference"] = ref.as_dict()
        summary["cv_m_per_s"] = phys.cv_m_per_s
        summary["cv_reference_m_per_s"] = ref.cv_m_per_s
        summary["propagated"] = phys.cv_m_per_s is not None
        if not summary["propagated"]:
            summary["reason"] = phys.reason
    stopped = summary.get("stopped")
    if stopped and stopped["kind"] == "indefinite-diffusion" and sim.setup.mechanics \
            and sim.setup.mechanics.on_indefinite == "record":
        summary["propagated"] = False
        summary["reason"] = "no propagation: indefinite diffusion"
    if g.is_root and summary.get("activation", {}).get("activated_fraction") == 0.0 \
            and sim.setup.stimuli:
        summary["warnings"].append(f"no node reached the activation threshold "
                                   f"{sc.analysis.activation_threshold:g} by t = {sim.t:g} ms")
    result = {"mefx": __version__, "scenario": sc.model_dump(mode="json"), "overrides": overrides,
              **summary, "h_cm": slab.h if slab is not None else sim.domain.h_min(),
              "geometry": sim.domain.source, "versions": versions(), "machine": machine()}
    if sc.tissue is not None:
        t = sc.tissue.build()
        result["tissue"] = {"d_l_cm2_per_ms": t.d_l, "d_t_cm2_per_ms": t.d_t,
                            "d_n_cm2_per_ms": t.d_n, "sigma_l_S_per_cm": t.sigma_l,
                            "sigma_t_S_per_cm": t.sigma_t, "chi_per_cm": t.chi,
                            "cm_uF_per_cm2": t.cm,
                            "stimulus_rates_per_ms": [s.amplitude for s in sim.setup.stimuli]}
    if out is not None and g.is_root:
        _write_outputs(out, sc, sim, result, maps, probe, extra, deformed, final, lo, hi)
    return result if g.is_root else {}


def _interrupted(sim: Simulation, sc: Scenario, out: Path | None, checkpointer, summary: dict,
                 setup_s: float, resumed_meta: dict | None, warnings: list[str],
                 overrides: list[str]) -> None:
    """A run stopped by a signal: a checkpoint at the stop (one stopped before its first
    step has none of its own yet), summary.json with ``stopped`` (the signal, t, steps,
    this attempt's wall time and all attempts', the checkpoint, the files so far) and no
    other final output, then :class:`mefx.signals.RunInterrupted`. Collective."""
    comm = sim.comm
    meta = None
    if out is not None:
        meta = comm.bcast(checkpoint.read_meta(out) if comm.rank == 0 else None, root=0)
        if checkpointer is not None and (meta is None or meta["n"] != sim.n):
            checkpointer.write(sim)
            meta = comm.bcast(checkpoint.read_meta(out) if comm.rank == 0 else None, root=0)
    wall = setup_s + summary["wall_s"]
    before = (resumed_meta or {}).get("wall_s") or 0.0
    stopped = summary["stopped"] | {
        "wall_s": wall, "wall_s_all_attempts": before + wall,
        "checkpoint": None if meta is None else {"t_ms": meta["t_ms"], "n": meta["n"]}}
    result = {"mefx": __version__, "scenario": sc.model_dump(mode="json"), "overrides": overrides,
              **summary, "stopped": stopped, "setup_s": setup_s,
              "warnings": [*warnings, *summary.get("warnings", [])],
              "geometry": sim.domain.source, "versions": versions(), "machine": machine()}
    if resumed_meta is not None:
        result["resumed_from_ms"] = resumed_meta["t_ms"]
    if out is not None and comm.rank == 0:
        files = sorted(p for p in out.iterdir() if p.name != "summary.json")
        stopped["files"] = result["files"] = [p.name for p in files]
        result["output_bytes"] = {p.name: _size(p) for p in files}
        _write_json(out / "summary.json", result)
    comm.barrier()
    raise signals.RunInterrupted(sim.interrupted, sim.t, meta is not None, result)


def _write_outputs(out: Path, sc: Scenario, sim: Simulation, result: dict, maps, probe, extra,
                   deformed, final, lo, hi) -> None:
    """Figures, arrays and summary.json on rank 0. A figure that cannot be drawn is a
    warning in the summary, never a lost summary."""
    g = sim.gatherer
    activation = maps[0]

    def guarded(name, draw, *args, **kwargs):
        try:
            draw(*args, **kwargs)
        except Exception as e:                              # noqa: BLE001 (reported)
            result["warnings"].append(f"{name}: not written ({type(e).__name__}: {e})")

    run = RunFolder(out, g.coords, g.cells, deformed if sim.feedback is not None else None,
                    sim.t, lo, hi, sc.output.isochrone_step, guarded)
    for obs in (*maps, *extra, probe):
        if isinstance(obs, Outputs):
            guarded(type(obs).__name__, obs.write_outputs, run)
    np.savez_compressed(out / "activation.npz", coords=g.coords, cells=g.cells,
                        activation_ms=activation.map, deformed_coords=deformed,
                        **{f"activation_{k}_ms": m.map for k, m in enumerate(maps) if k})
    np.savez_compressed(out / "final.npz", coords=g.coords, deformed_coords=deformed,
                        t_ms=sim.t, **final)
    files = sorted(p for p in out.iterdir() if p.name != "summary.json")
    result["files"] = [p.name for p in files]
    result["output_bytes"] = {p.name: _size(p) for p in files}
    _write_json(out / "summary.json", result)


def _size(path: Path) -> int:
    if path.is_dir():
        return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())
    return path.stat().st_size
