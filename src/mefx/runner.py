"""From a validated scenario to a finished run folder: fields, figures, summary.json."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from mefx import __version__
from mefx.analysis.activation import ActivationTimes
from mefx.analysis.apd import ProbeTrace
from mefx.analysis.cv import centre_line_nodes, planar_cv
from mefx.analysis.tips import SpiralTips, write_tips_csv
from mefx.analysis.filaments import ScrollFilaments
from mefx.analysis.wavelength import WavelengthAt
from mefx.coupling import ElectroSetup, MechanicsSetup, Simulation
from mefx.feedback import LoadPathSettings
from mefx.geometry import Block, Slab
from mefx.io import checkpoint, figures
from mefx.io.fields import FieldWriter
from mefx.progress import progress_bar
from mefx.scenario import Scenario, StripStimulus
from mefx.telemetry import machine


def mechanics_setup(sc: Scenario) -> MechanicsSetup | None:
    m = sc.mechanics
    if m is None:
        return None
    return MechanicsSetup(m.build_loading(), m.material(), m.newton(), sc.mef.sad(sc.diffusion.d0),
                          sc.mef.sac(), sc.mef.active_tension(), sc.mef.on_indefinite, m.scheme,
                          LoadPathSettings(**m.load_path.model_dump()), m.solid_coarsening,
                          m.z_faces, m.fibre, sc.potential_range())


def electro_setup(sc: Scenario) -> ElectroSetup:
    return ElectroSetup(geometry=sc.mesh.geometry(), ionic=sc.ionic.cell_model(),
                        diffusion=sc.diffusion_value(), dt=sc.time.dt, stimuli=sc.stimuli(),
                        mass=sc.monodomain.mass, solver=sc.monodomain.linear_solver(),
                        mechanics=mechanics_setup(sc), ionic_current=sc.ionic.current)


def has_planar_s1(sc: Scenario) -> bool:
    return any(isinstance(s, StripStimulus) and s.edge == "left" for s in sc.stimulus)


def local_displacement(sim) -> np.ndarray:
    """The displacement φ at this rank's P1 nodes, (n_local, gdim); zero without a solid."""
    fb = sim.feedback
    d = sim.mesh.geometry.dim
    if fb is None:
        return np.zeros((len(sim.u.x.array), d))
    return fb.displacement().x.array.reshape(-1, d)


def analysis_observers(sc: Scenario) -> list:
    """The optional observers of ``[analysis]``: spiral tips, scroll filaments, AP wavelength."""
    a, out = sc.analysis, []
    if a.spiral_tips:
        out.append(SpiralTips(every=a.tips_every, t_from=a.tips_from_ms,
                              displacement=local_displacement))
    if a.scroll_filaments:
        out.append(ScrollFilaments(every=a.tips_every, t_from=a.tips_from_ms))
    if a.wavelength_at_ms is not None:
        out.append(WavelengthAt(a.wavelength_at_ms, a.wavelength_threshold, local_displacement))
        out.append(WavelengthAt(a.wavelength_at_ms, a.wavelength_threshold,
                                label="wavelength_reference"))
    return out


#: What a run writes into its folder (``clear_outputs`` removes these and nothing else).
OUTPUTS = ("summary.json", "final.npz", "activation.npz", "activation*.png", "probe.png",
           "tips.csv", "tips.png", "filaments.csv", "fields.bp", "fields-from-*ms.bp", "frames", "checkpoint")


def clear_outputs(out: Path) -> list[str]:
    """Remove a previous run's outputs from ``out`` (``--force``), leaving any other file:
    a rerun must not leave frames or checkpoints of the old one beside its own."""
    import shutil

    removed = []
    for pattern in OUTPUTS:
        for path in sorted(Path(out).glob(pattern)):
            shutil.rmtree(path) if path.is_dir() else path.unlink()
            removed.append(path.name)
    return removed


def _write_json(path: Path, data: dict) -> None:
    path.write_text(json.dumps(data, indent=2, default=float) + "\n")


def run(sc: Scenario, out: Path | None, show_progress: bool = True,
        stop_when_cv_measured: bool = False, comm: MPI.Comm = MPI.COMM_WORLD,
        resume: bool = False, extra_observers=(), start_from: Path | None = None) -> dict:
    """Run one scenario. With ``out`` None nothing is written (measurements only). With
    ``resume`` the run continues from the last checkpoint in ``out``.

    ``extra_observers`` watch the run besides the scenario's own. ``start_from``: a
    folder holding a checkpoint written by *another* run whose state this scenario shares
    at that time (the S1 wave before S2 starts, the unloaded slab before t2): the run
    starts from that state, not from rest; its observers start fresh. The caller vouches
    for the sharing (see :mod:`mefx.experiments.prefix`)."""
    t0 = time.perf_counter()
    with Simulation(electro_setup(sc), comm) as sim:
        return _run(sim, sc, out, time.perf_counter() - t0, show_progress, stop_when_cv_measured,
                    resume, extra_observers, start_from)


def _run(sim: Simulation, sc: Scenario, out: Path | None, setup_s: float, show_progress: bool,
         stop_when_cv_measured: bool, resume: bool, extra_observers, start_from) -> dict:
    comm = sim.comm
    fp = checkpoint.fingerprint(sc.model_dump(mode="json"))
    restore_states, resumed_from = None, None
    if resume:
        meta, restore_states = checkpoint.restore(sim, out, fp)
        resumed_from = meta["t_ms"]
    elif start_from is not None:
        meta = checkpoint.read_meta(start_from)
        if meta is None:
            raise checkpoint.CannotResume(f"{start_from}: no complete checkpoint to start from")
        checkpoint.restore(sim, start_from, meta["fingerprint"])
    geometry = sim.setup.geometry
    slab = geometry if isinstance(geometry, (Slab, Block)) else None     # CV on (3D) slabs
    lo, hi = sim.domain.bounds()
    # one activation map per wave: crossings from a stimulus' start to the next one's
    starts = sorted({s.start for s in sim.setup.stimuli}) or [0.0]
    starts[0] = 0.0
    maps = [ActivationTimes(sc.analysis.activation_threshold, a, b,
                            "activation" if k == 0 else f"activation_{k}")
            for k, (a, b) in enumerate(zip(starts, starts[1:] + [np.inf]))]
    activation = maps[0]
    probe = ProbeTrace(sc.analysis.probe or tuple(0.5 * (lo + hi)), sc.analysis.apd_threshold)
    extra = [*analysis_observers(sc), *extra_observers]
    observers = [*maps, probe, *extra]
    if out is not None:
        out = Path(out)
        if comm.rank == 0:
            out.mkdir(parents=True, exist_ok=True)
        comm.barrier()
        if sc.output.fields:
            names = ("u", *sim.states) if sim.feedback is None else (
                "u", *sim.states, "T_a", "lambda", "J", "p", "D_min_eigenvalue", "D_max_eigenvalue")
            name = "fields.bp" if resumed_from is None else f"fields-from-{resumed_from:g}ms.bp"
            observers.append(FieldWriter(out / name, names, sc.output.field_interval))
        if sc.output.snapshots:
            observers.append(figures.Snapshots(out / "frames", sc.output.snapshots))

    stop = None
    want_cv = sc.analysis.planar_cv and has_planar_s1(sc) and slab is not None
    if stop_when_cv_measured and want_cv:
        fit_nodes = centre_line_nodes(sim.coords, slab.lx, slab.ly)
        stop = lambda s: activation.all_activated(fit_nodes)  # noqa: E731

    if out is not None and sc.output.checkpoint_interval:
        observers.append(checkpoint.Checkpointer(out, sc.output.checkpoint_interval, fp, observers))

    with progress_bar(sc.time.duration, sc.name, show_progress) as update:
        summary = sim.run(sc.time.duration, observers, progress=update, stop=stop,
                          restore_states=restore_states)
    summary["setup_s"] = setup_s
    if resumed_from is not None:
        summary["resumed_from_ms"] = resumed_from
    if start_from is not None and not resume:
        summary["started_from"] = {"folder": str(start_from), "t_ms": meta["t_ms"]}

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
    result = {"mefx": __version__, "scenario": sc.model_dump(mode="json"), **summary,
              "h_cm": slab.h if slab is not None else sim.domain.h_min(),
              "geometry": sim.domain.source, "machine": machine()}
    flat = g.is_root and g.cells.shape[1] == 3 and g.coords.shape[1] == 2   # isochrones: triangles
    if out is not None and g.is_root:
        for k, m in enumerate(maps if flat else ()):
            name = "activation.png" if k == 0 else f"activation_{k}.png"
            figures.isochrones(out / name, g.coords, g.cells, m.map, sc.output.isochrone_step,
                               f"Activation from t = {m.t_from:g} ms")
        if sim.feedback is not None and flat:
            figures.isochrones(out / "activation_deformed.png", deformed, g.cells, activation.map,
                               sc.output.isochrone_step, "Activation on the deformed slab")
        if g.is_root and g.coords.shape[1] == 3 and not np.all(np.isnan(activation.map)):
            figures.surfaces(out / "activation.png", g.coords, activation.map,
                             "Activation on the faces of the box", step_ms=sc.output.isochrone_step)
            if sim.feedback is not None:
                figures.surfaces(out / "activation_deformed.png", g.coords, activation.map,
                                 "Activation on the deformed faces", positions=deformed,
                                 step_ms=sc.output.isochrone_step)
        for obs in extra:
            if isinstance(obs, ScrollFilaments):
                obs.write_csv(out / "filaments.csv")
                figures.filaments(out / "filaments.png", obs.series, obs.frames, lo, hi)
            if isinstance(obs, SpiralTips):
                write_tips_csv(out / "tips.csv", obs.trajectories)
                figures.tip_trajectories(obs.trajectories, out / "tips.png",
                                         tuple((hi - lo)[:2]))
        figures.trace(out / "probe.png", probe.t, probe.u, sc.analysis.apd_threshold,
                      "u at the node nearest (" + ", ".join(f"{c:.3f}" for c in probe.node) + ") cm")
        np.savez_compressed(out / "activation.npz", coords=g.coords, cells=g.cells,
                            activation_ms=activation.map, deformed_coords=deformed,
                           **{f"activation_{k}_ms": m.map for k, m in enumerate(maps) if k})
        np.savez_compressed(out / "final.npz", coords=g.coords, deformed_coords=deformed,
                            t_ms=sim.t, **final)
        result["files"] = sorted(str(p.relative_to(out)) for p in out.iterdir())
        _write_json(out / "summary.json", result)
    return result if g.is_root else {}
