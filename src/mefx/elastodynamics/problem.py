"""The elastodynamics benchmark as ``mefx run`` runs it: a scenario file of
:mod:`mefx.elastodynamics.config`, mechanics only (no EP), on the monoventricle.

The problem (SI units: the mesh in m, stresses in Pa, time in s, so ρ in kg/m³ enters
as is, density_in(ρ, length_m=1)):

    ρ ü − ∇·(F S) = 0,   S = S_HO(C) + τ(t) f0⊗f0 + η Ė           in the wall,
    F S N = −p(t) J F⁻ᵀ N                                         on the endocardium,
    F S N = −(α_epi u·N + β_epi u̇·N) N                            on the epicardium,
    F S N = −(α_base u + β_base u̇)                                on the base,

S_HO the benchmark's Holzapfel–Ogden law with its own volumetric term
(:class:`~mefx.solid.materials.BenchmarkHolzapfelOgden`, read on C:
:class:`~mefx.solid.model.Compressible`), τ the Bestel active stress and p the cavity
pressure of :mod:`mefx.elastodynamics.laws`, each integrated once over the run's step
times t_n = n Δt by its exponential midpoint rule; generalised α (α_m, α_f) steps the
solid (:meth:`mefx.solid.problem.Solid.step`), τ and p at t_{n+1} given, their
generalised midpoint (1 − α_f) y_{n+1} + α_f y_n entering the step (the FEniCS
implementation samples the laws at t_{n+1} − α_f Δt: the two differ by O(Δt²)).

The run writes ``summary.json`` (the case, the parameters, the steps, Newton iterations,
wall time split, extrema of the tracked points and the volume) and, with
``[analysis.points]``, ``points.csv``. A run that cannot go on (Newton fails after its
cuts) keeps the rows so far and says so in ``stopped``. Not yet: checkpoints and
``--resume`` (refused), more than one rank's points being summarised (the file is the
same on every rank count).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Sequence

import numpy as np
from mpi4py import MPI

from mefx.elastodynamics.config import ElastodynamicsScenario

OUTPUTS = ("summary.json", "points.csv")


class ElastodynamicsProblem:
    """A validated elastodynamics scenario, as the runner and the command line read it:
    ``name``, ``time.duration`` (ms), ``analysis``, :meth:`model_dump` and :meth:`run`."""

    runs_itself = True        # mefx.runner.run hands it the run (no EP coupling)

    def __init__(self, scenario: ElastodynamicsScenario, source: str = "elastodynamics scenario"):
        self.scenario, self.source = scenario, source
        self.name, self.time, self.analysis = scenario.name, scenario.time, scenario.analysis

    def model_dump(self, mode: str = "json") -> dict:
        return self.scenario.model_dump(mode=mode)

    def step_times(self) -> np.ndarray:
        """t_n = n Δt, n = 0 … N, N = round(t_end / Δt) (s)."""
        n = int(round(self.time.t_end / self.time.dt))
        return self.time.dt * np.arange(n + 1)

    def build(self, comm: MPI.Comm = MPI.COMM_WORLD) -> "ElastodynamicsRun":
        return ElastodynamicsRun(self, comm)

    def run(self, out: Path | None, show_progress: bool = True, comm: MPI.Comm = MPI.COMM_WORLD,
            force: bool = False, resume: bool = False, overrides: Sequence[str] = (),
            source: str | None = None) -> dict:
        """Run the case to t_end; write the outputs into ``out`` (None: nothing written).
        Returns the summary on rank 0 ({} elsewhere)."""
        from mefx.errors import ScenarioError
        from mefx.runner import prepare_folder

        if resume:
            raise ScenarioError(f"{source or self.source}: an elastodynamics run has no "
                                "checkpoints yet; nothing to --resume")
        if out is not None:
            prepare_folder(Path(out), force, False, comm)
        t0 = time.perf_counter()
        run = self.build(comm)
        setup_s = time.perf_counter() - t0
        if overrides and show_progress and comm.rank == 0:
            print(f"{self.name}: " + " ".join(f"--set {a}" for a in overrides),
                  file=sys.stderr, flush=True)
        summary = run.advance(show_progress)
        summary["setup_s"] = setup_s
        return run.write(None if out is None else Path(out), summary, list(overrides))


class ElastodynamicsRun:
    """The built problem: ``domain``, ``solid`` (``mechanics`` for the observers),
    ``cavity`` (the cavity volume, m³), the laws' values ``tau`` and ``pressure`` at the
    step times, the clock ``t_s`` (s; ``t`` in ms) and the step count ``n``."""

    def __init__(self, problem: ElastodynamicsProblem, comm: MPI.Comm):
        from mefx.analysis import registry
        from mefx.analysis.declarations import points as points_decl
        from mefx.geometry.monoventricle import AxialCavityVolume
        from mefx.solid import ActiveStress, CardiacModel, Compressible, Dynamics, Solid
        from mefx.solid.dynamics import density_in

        sc = problem.scenario
        self.problem, self.sc, self.comm = problem, sc, comm
        self.times = problem.step_times()
        self.tau = sc.active.law().integrate(self.times)
        self.pressure = sc.pressure.law().integrate(self.times)
        geometry = sc.mesh.geometry()
        self.domain = geometry.domain(comm)
        qd = sc.solver.quadrature_degree
        fibres = geometry.fibres(self.domain).at_quadrature(self.domain.mesh, qd)
        model = CardiacModel(sc.material.material(), ActiveStress("fibre"),
                             Compressible(sc.mesh.degree))
        dynamics = Dynamics(density_in(sc.material.rho, length_m=1.0), sc.material.eta,
                            sc.time.alpha_m, sc.time.alpha_f)
        self.solid = Solid(self.domain, model, sc.boundary.bcs(), sc.solver.policy(),
                           fibres=fibres, dynamics=dynamics)
        self.mechanics = self.solid
        self.cavity = AxialCavityVolume(self.domain, self.solid.displacement_part(),
                                        quadrature_degree=qd)
        self.reference_volume_m3 = self.cavity()
        self.n, self.t_s = 0, 0.0
        ctx = registry.RunContext(self, None, lambda sim: None)
        self.observers = points_decl.build(problem, ctx)
        if sc.analysis.points is not None:
            problems = points_decl.preflight(problem, self)
            if problems:
                from mefx.errors import ScenarioError

                raise ScenarioError("; ".join(problems))

    @property
    def t(self) -> float:
        """The run's time in ms (mefx's clock)."""
        return 1e3 * self.t_s

    def step(self):
        """One generalised-α step from t_n to t_{n+1}: T_a ← τ(t_{n+1}), p(t_{n+1})."""
        k = self.n + 1
        self.solid.Ta.x.array[:] = self.tau[k]
        report = self.solid.step(self.sc.time.dt, factors=[self.pressure[k]])
        self.n, self.t_s = k, float(self.times[k])
        return report

    def advance(self, show_progress: bool = True) -> dict:
        """Every step to t_end with the observers; the run's numbers (rank 0's)."""
        from mefx.progress import progress_bar
        from mefx.solid.policy import SolidDiverged

        iterations, jacobians, cuts, volumes = [], 0, 0, [self.reference_volume_m3]
        stopped = None
        for obs in self.observers:
            obs.start(self)
        steps = len(self.times) - 1
        wall0 = time.perf_counter()
        with progress_bar(1e3 * self.times[-1], self.sc.name, show_progress) as update:
            for _ in range(steps):
                try:
                    report = self.step()
                except SolidDiverged as e:
                    stopped = {"kind": "mechanics-diverged", "message": str(e),
                               "t_ms": 1e3 * float(self.times[self.n + 1])}
                    break
                iterations.append(report.iterations)
                jacobians += report.jacobians
                cuts += report.cuts
                volumes.append(self.cavity())
                for obs in self.observers:
                    obs.after_step(self)
                if update is not None:
                    update(self.t)
        wall = time.perf_counter() - wall0
        summary = {"t_end_ms": self.t, "steps": self.n, "wall_s": wall,
                   "ms_per_step": 1e3 * wall / max(self.n, 1), "ranks": self.comm.size,
                   "dofs": self.solid.dofs, "cells": self._cells(),
                   "newton": {"iterations": int(sum(iterations)),
                              "per_step": float(np.mean(iterations)) if iterations else None,
                              "max_per_step": int(max(iterations)) if iterations else None,
                              "jacobians": jacobians, "cuts": cuts},
                   "split_s": dict(self.solid.timings.total)}
        v = np.array(volumes) * 1e6
        summary["elastodynamics"] = {
            "case": self.sc.case, "h_m": self.sc.mesh.h, "degree": self.sc.mesh.degree,
            "dt_s": self.sc.time.dt, "t_end_s": self.sc.time.t_end,
            "volume_ml": {"reference": float(v[0]), "min": float(v.min()),
                          "t_min_s": float(self.times[int(np.argmin(v))]),
                          "max": float(v.max()), "t_max_s": float(self.times[int(np.argmax(v))])},
            "tau_max_pa": float(self.tau.max()), "pressure_max_pa": float(self.pressure.max())}
        if stopped is not None:
            summary["stopped"] = stopped
        for obs in self.observers:
            summary.update(obs.finish(self))
        return summary

    def _cells(self) -> int:
        tdim = self.domain.mesh.topology.dim
        return int(self.domain.mesh.topology.index_map(tdim).size_global)

    def write(self, out: Path | None, summary: dict, overrides: list[str]) -> dict:
        """points.csv and summary.json into ``out`` (rank 0); the result on rank 0."""
        from mefx import __version__
        from mefx.telemetry import machine, versions

        rows = self.observers[0].rows if self.observers else []
        if rows:
            summary["elastodynamics"]["points"] = _extrema(self.observers[0].header(), rows)
        result = {"mefx": __version__, "kind": "elastodynamics",
                  "scenario": self.problem.model_dump(mode="json"), "overrides": overrides,
                  **summary, "geometry": self.domain.source, "warnings": [],
                  "versions": versions(), "machine": machine()}
        if out is not None and self.comm.rank == 0:
            from mefx.io import atomic

            out.mkdir(parents=True, exist_ok=True)
            folder = SimpleNamespace(folder=out)
            for obs in self.observers:
                obs.write_outputs(folder)
            files = sorted(p for p in out.iterdir() if p.name != "summary.json")
            result["files"] = [p.name for p in files]
            result["output_bytes"] = {p.name: p.stat().st_size for p in files}
            atomic.write_json(out / "summary.json", result, indent=2, default=float)
        self.comm.barrier()
        return result if self.comm.rank == 0 else {}


def _extrema(header: list[str], rows) -> dict:
    """Each column's least and greatest value and when (SI: m, mL; t in s)."""
    a = np.asarray(rows, float)
    t = a[:, 0]
    out = {}
    for j, name in enumerate(header[1:], start=1):
        col = a[:, j]
        if not np.all(np.isfinite(col)):
            continue
        i, k = int(np.argmin(col)), int(np.argmax(col))
        out[name] = {"min": float(col[i]), "t_min_s": float(t[i]),
                     "max": float(col[k]), "t_max_s": float(t[k])}
    return out


def load(path: str | Path, overrides: Sequence[str] = ()) -> ElastodynamicsProblem:
    """The problem of an elastodynamics TOML file with ``overrides`` (``section.key=value``
    lines, :mod:`mefx.overrides`) applied before it is validated."""
    import tomllib

    path = Path(path)
    return from_dict(tomllib.loads(path.read_text()), str(path), overrides)


def from_dict(data: dict, source: str = "elastodynamics scenario",
              overrides: Sequence[str] = ()) -> ElastodynamicsProblem:
    """The problem of parsed TOML ``data``; ScenarioError, one line per error naming the
    key, for what does not validate."""
    from mefx.elastodynamics.config import validate

    if overrides:
        from mefx.overrides import apply_overrides

        data = apply_overrides(data, overrides)
    return ElastodynamicsProblem(validate(data, source), source)
