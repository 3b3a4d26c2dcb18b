"""Cavities against a circulation: the solid's cavity pressures found each mechanics step
so that its cavity volumes are the circulation's (docs: model, §Time stepping, Step 2).

- :class:`CavitySolver`: the solid under given cavity pressures, one solve at a time,
  timed (``timings["solid"]``) and counted; a solid that diverges, or a pressure that
  inverts cells (min cell J ≤ 0.05), stops the run naming the phase, the time and the
  pressure.
- :class:`OneCavity`: one cavity (its endocardium closed by the base plane) against a
  circulation of phases (:mod:`mefx.circulation`, the Windkessel): ``coupling =
  "monolithic"``, the pressure p an unknown of the solid's own Newton system beside the
  circulation's equation of its phase (:mod:`mefx.circulation.monolithic`, one Newton solve
  per step; where it fails, the step again by the other way), or ``"secant"``, the
  circulation solving the solid at trial pressures (``volume(p)``: solve, then the cavity
  volume; about 7 solves a step), the solid then left at the accepted pressure.
- :class:`LoopCavities`: N cavities of one solid in a closed loop
  (:class:`~mefx.circulation.closed_loop.BiventricularLoop`): each step the loop's
  quasi-Newton over whole solid solves finds the N pressures whose volumes are its own, then
  advances its ODEs; at t = 0 the solid is filled to the given pressures in increments and
  the loop's volumes set to the solid's.
"""

from __future__ import annotations

import logging
import time
from typing import Callable, Sequence

import numpy as np
from mpi4py import MPI

from mefx.circulation import MMHG, CirculationError
from mefx.solid import SolidDiverged

log = logging.getLogger(__name__)

FILLING = (1 / 64, 1 / 16, 0.25, 0.5, 0.75, 1.0)
"""The fractions of the filling pressures the loop's solid is filled through at t = 0. From
the reference Newton converges at 1/64 of 8 mmHg, not at 1/16 (continuation cuts 1/4 to
1/64), and then at most ×4 per increment: on the biventricle at h = 0.8 cm 6 solves, 56
Newton iterations and no cut, where (1/4, 1/2, 3/4, 1) took 4 cuts and 145 iterations (20.5
against 9.2 s of CPU) for the same volumes to 1e-14."""


class CavitySolver:
    """Solves of ``solid`` (on ``mesh``) under cavity pressures; ``timings`` (s, its
    ``"solid"`` entry grows), ``stop(kind, message)`` the run's stop to raise, ``Ta`` the
    nodal active tension its messages quote. Counters: ``solves``, ``newton_iterations``,
    ``cuts``, ``fallbacks`` (monolithic steps done again the other way)."""

    def __init__(self, solid, mesh, comm: MPI.Comm, timings: dict,
                 stop: Callable[[str, str], Exception], Ta: np.ndarray):
        from mefx.kinematics import cell_geometry
        from mefx.projection import CellAverage

        self.solid, self.comm, self.timings, self.stop, self.Ta = solid, comm, timings, stop, Ta
        self._average = CellAverage(mesh)
        self._cells = cell_geometry(mesh)
        self.solves = self.newton_iterations = self.cuts = self.fallbacks = 0

    def solve(self, solve, pressure: str, t: float, phase: str):
        """One solid solve (``solve()``), timed and counted; a solid that diverges stops
        the run naming the phase, the time and the ``pressure`` it could not carry."""
        t0 = time.perf_counter()
        try:
            report = solve()
        except SolidDiverged as e:
            raise self.stop("mechanics-diverged",
                            f"{phase} at t = {t:g} ms: the solid cannot carry the cavity "
                            f"{pressure} with max T_a {self.Ta.max():.4g} kPa: "
                            f"{str(e).split(';')[0]}") from None
        finally:
            self.timings["solid"] += time.perf_counter() - t0
        self.solves += 1
        self.newton_iterations += report.iterations
        self.cuts += report.cuts
        log.debug("solid at t = %g ms, %s: %d Newton iterations, %d cuts, %d Jacobians, "
                  "%.2f s", t, pressure, report.iterations, report.cuts, report.jacobians,
                  report.wall_s)
        return report

    def check_cells(self, p: float, t: float, phase: str) -> None:
        """Stop the run where a cell's mean J is 0.05 or less under the pressure p."""
        J = self._average("J", self.solid.J)[: self._cells[2]]
        jmin = self.comm.allreduce(float(J.min(initial=np.inf)), op=MPI.MIN)
        if not jmin > 0.05:
            raise self.stop("inverted-cells",
                            f"{phase} at t = {t:g} ms: the cavity pressure {p:.4g} kPa "
                            f"inverts cells (min cell J = {jmin:.3g})")

    def counters(self) -> dict:
        return {"solves": self.solves, "newton_iterations": self.newton_iterations,
                "cuts": self.cuts, "fallbacks": self.fallbacks}

    def restore_counters(self, c: dict) -> None:
        self.solves, self.newton_iterations = c["solves"], c["newton_iterations"]
        self.cuts, self.fallbacks = c["cuts"], c["fallbacks"]


class OneCavity:
    """``cavity`` (a :class:`~mefx.geometry.ventricle.CavityVolume` of the solid) against
    ``circulation`` (a circulation of phases), by ``coupling`` ("monolithic" or "secant",
    module docstring), mechanics steps of ``dt_mech`` ms, the solid's solves by ``solver``."""

    def __init__(self, solver: CavitySolver, cavity, circulation, coupling: str,
                 dt_mech: float):
        from mefx.circulation.monolithic import MonolithicStep

        self.solver, self.cavity, self.circulation = solver, cavity, circulation
        self.dt_mech = dt_mech
        self.monolithic = (MonolithicStep(solver.solid, cavity, circulation)
                           if coupling == "monolithic" else None)

    def volume(self, p: float, t: float, phase: str) -> float:
        """The cavity's volume (mL) with the solid under the pressure p (kPa)."""
        sv = self.solver
        sv.solve(lambda: sv.solid.solve(p, t=t), f"pressure {p:.4g} kPa ({p / MMHG:.4g} mmHg)",
                 t, phase)
        sv.check_cells(p, t, phase)
        return self.cavity()

    def initial_state(self, p_arterial: float):
        """The circulation's state at t = 0, its cavity the solid's under the filling
        pressure (by the bordered solve where monolithic, falling back to the continuation)."""
        return self.circulation.initial_state(self._initial_volume, p_arterial)

    def _initial_volume(self, p: float) -> float:
        from mefx.circulation.monolithic import NotConverged

        sv = self.solver
        if self.monolithic is not None:
            t0 = time.perf_counter()
            try:
                return self.monolithic.solve_at(p)
            except NotConverged:
                sv.fallbacks += 1
            finally:
                sv.timings["solid"] += time.perf_counter() - t0
        return self.volume(p, 0.0, "filling")

    def step(self, state, t: float):
        """The circulation's step from ``state`` (the solid's step ends at t) and the solid
        at its pressure; a circulation that cannot step stops the run."""
        sv = self.solver
        new = None
        try:
            if self.monolithic is not None:
                new = self._monolithic(state)
            if new is None:
                t0 = time.perf_counter()
                solid_before = sv.timings["solid"]
                new = self.circulation.step(state, self.dt_mech,
                                            lambda p: self.volume(p, t, state.phase))
                sv.timings["circulation"] += (time.perf_counter() - t0
                                              - (sv.timings["solid"] - solid_before))
                if sv.solid.factors[0] != new.pressure:     # the accepted pressure
                    self.volume(new.pressure, t, "re-solve")
        except CirculationError as e:
            raise sv.stop("circulation", str(e)) from None
        return new

    def _monolithic(self, state):
        """The step as one bordered Newton solve (None where it did not converge)."""
        from mefx.circulation.monolithic import NotConverged

        sv = self.solver
        t0 = time.perf_counter()
        try:
            new, report = self.monolithic.step(state, self.dt_mech)
        except NotConverged as e:
            log.info("%s; the step again by the solid's continuation", e)
            sv.fallbacks += 1
            return None
        finally:
            sv.timings["solid"] += time.perf_counter() - t0
        sv.solves += report.solves
        sv.newton_iterations += report.iterations
        sv.check_cells(new.pressure, new.t, new.phase)
        return new


class LoopCavities:
    """``cavities`` ({name: CavityVolume of the solid}, in the loop's order) in ``loop`` (a
    :class:`~mefx.circulation.closed_loop.BiventricularLoop`), filled at t = 0 to
    ``filling_kpa`` (one pressure per cavity) through :data:`FILLING`; mechanics steps of
    ``dt_mech`` ms, the solid's solves by ``solver``."""

    def __init__(self, solver: CavitySolver, cavities: dict, loop, filling_kpa: Sequence[float],
                 dt_mech: float):
        self.solver, self.cavities, self.loop = solver, cavities, loop
        self.filling_kpa, self.dt_mech = tuple(filling_kpa), dt_mech

    def volumes(self, p, t: float, phase: str = "") -> np.ndarray:
        """The solid's cavity volumes (mL) under the pressures p (kPa), the current T_a."""
        sv = self.solver
        p = np.asarray(p, dtype=float)
        sv.solid.set_factors(p)
        sv.solve(sv.solid.solve, "pressures " + ", ".join(
            f"p_{c.upper()} {x:.4g}" for c, x in zip(self.cavities, p)) + " kPa", t, phase)
        sv.check_cells(float(p.max()), t, phase)
        return np.array([v() for v in self.cavities.values()])

    def initial_state(self, p_arterial=None):
        """t = 0: the solid filled to ``filling_kpa`` in :data:`FILLING` increments, the
        loop's ventricles set to its volumes (``p_arterial`` is the loop's own)."""
        from mefx.circulation.closed_loop import LoopStep

        p = np.array(self.filling_kpa)
        for f in FILLING:
            V = self.volumes(f * p, 0.0, "filling")
        loop = self.loop
        loop.set_volumes(V)
        loop.pressures = p.copy()
        var = loop.model.update_static_variables(0.0, loop.model.state)
        flows = {n: float(var[i]) for n, i in (("Q_MV", 4), ("Q_AV", 5), ("Q_TV", 6),
                                                ("Q_PV", 7))}
        y = loop.model.state
        return LoopStep(0.0, (float(p[0]), float(p[1])), (float(V[0]), float(V[1])),
                        ("filling", "filling"), flows, (float(y[4] * MMHG),
                                                        float(y[6] * MMHG)), 1, 0)

    def step(self, state, t: float):
        """The loop's step: the pressures of the solid's volumes, the solid left at them."""
        sv = self.solver
        t0 = time.perf_counter()
        solid_before = sv.timings["solid"]
        try:
            new = self.loop.step(self.dt_mech, lambda p: self.volumes(p, t, "loop"))
        except CirculationError as e:
            raise sv.stop("circulation", str(e)) from None
        sv.timings["circulation"] += (time.perf_counter() - t0
                                      - (sv.timings["solid"] - solid_before))
        if not np.array_equal(sv.solid.factors, np.array(new.pressure)):
            self.volumes(new.pressure, t, "re-solve")      # the accepted pressures
        return new
