"""The staggered time loop (docs: model, §Time stepping)::

    Step 1  electrophysiology with D^n, λ^n: I_ion, I_sac(λ^n, u^n), I_ext, the gates and T_a
            explicit at the nodes, the diffusion implicit;
    Step 2  mechanics with T_a^{n+1} and the loading at t^{n+1};
    Step 3  D^{n+1} and λ^{n+1} from the new mechanical state.

Without mechanics Steps 2–3 are empty and D stays what it was (plain EP). Observers
(analysis, output) see the state after each step and never change it. A run that cannot go
on (indefinite D, NaN, a solid that does not converge) stops cleanly: observers finish, the
summary says when, where and why.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
from mpi4py import MPI

import dolfinx

from mefx import signals
from mefx.errors import RunStopped
from mefx.diffusion import IndefiniteDiffusion
from mefx.feedback import MechanicsSetup, make_feedback
from mefx.geometry import Slab
from mefx.io.names import POTENTIAL
from mefx.io.gather import P1Gatherer
from mefx.ionic import FentonKarma
from mefx.ionic_current import CURRENTS, QuadratureCurrent
from mefx.solid import Solid, SolidDiverged, unit_fibre
from mefx.mef import FeedbackStep
from mefx.monodomain import LinearSolver, Monodomain
from mefx.stimulus import Stimulus, StimulusField
from mefx.telemetry import Timings

@dataclass(frozen=True)
class ElectroSetup:
    """Everything that defines a run; ``mechanics`` None is plain EP."""

    geometry: object = Slab()         # mefx.geometry: Slab, Block or MeshFile
    ionic: object = FentonKarma()     # a cell model (mefx.cells): FentonKarma or an OdeModel
    diffusion: object = 1e-3          # D0 (isotropic, cm²/ms), a constant tensor, a UFL
                                      # expression or one built on the mesh (FibreDiffusion)
    dt: float = 0.1
    stimuli: tuple[Stimulus, ...] = ()
    mass: str = "consistent"
    solver: LinearSolver = field(default_factory=LinearSolver)
    mechanics: MechanicsSetup | None = None
    ionic_current: str = "nodal"      # or "quadrature" (mefx.ionic_current)

    def __post_init__(self):
        if self.ionic_current not in CURRENTS:
            raise ValueError(f"ionic_current must be one of {CURRENTS}, got {self.ionic_current!r}")


FULL_CHECK_EVERY = 20
"""Every field's finiteness is checked each this many steps, u's every step (_agree)."""


class Simulation:
    """The one coupled run: Step 1 (the EP) every step, then the coupling (Steps 2–3: the
    paper's feedback of ``setup.mechanics``, or ``coupling``, an object built outside, such
    as the beat's :class:`mefx.beat.coupling.VentricleCoupling`), then the observers.

    A coupling answers :class:`mefx.couplings.protocol.Coupling`: ``D`` (the diffusion the EP
    starts with), ``lam`` and ``Ta`` (EP fields), ``output`` (its output fields by name),
    ``update(t, monodomain)`` after each EP step, ``displacement()``, ``refresh_output()``,
    ``prepare_output()``, ``checkpoint_state()``, ``restore_state(state)``,
    ``after_restore(monodomain, t)``, ``summary()`` and ``close()``; one built outside
    (:class:`~mefx.couplings.protocol.BuiltOutside`) also ``attach(sim)`` (called once the
    EP exists), ``lam_ep`` and ``Ta_ep`` and ``step_current`` (the MEF part of Step 1, or
    None)."""

    def __init__(self, setup: ElectroSetup, comm: MPI.Comm = MPI.COMM_WORLD, coupling=None):
        self.setup = setup
        self.comm = comm
        self.timings = Timings()
        geometry = setup.geometry
        if setup.mechanics is not None and getattr(geometry, "cell", "triangle") not in (
                "triangle", "tetrahedron"):
            raise ValueError("the solid runs on simplices (triangles or tetrahedra): a "
                             f"{type(geometry).__name__} of {geometry.cell} takes no [mechanics]")
        self.domain = geometry.domain(comm)
        if setup.mechanics is not None and self.domain.mesh.topology.cell_type not in (
                dolfinx.mesh.CellType.triangle, dolfinx.mesh.CellType.tetrahedron):
            raise ValueError(f"the solid runs on simplices (triangles or tetrahedra), not on "
                             f"the {self.domain.mesh.topology.cell_type.name} of {self.domain.source}")
        self.mesh = self.domain.mesh
        self.V = dolfinx.fem.functionspace(self.mesh, ("Lagrange", 1))
        self.coords = self.V.tabulate_dof_coordinates()[:, : self.mesh.geometry.dim]
        m = setup.ionic
        initial = m.initial_values
        self.u = self._function(POTENTIAL, initial[m.potential])   # outputs call it V
        self.states = {name: self._function(name, initial[name]) for name in m.state_names}
        self._state_arrays = [f.x.array for f in self.states.values()]
        self._rhs = dolfinx.fem.Function(self.V)
        self._rhs_quadrature = dolfinx.fem.Function(self.V)
        self.i_ext = np.zeros_like(self.u.x.array)
        self.i_extra = np.zeros_like(self.u.x.array)
        self.reaction = m.reaction_step()
        self.quadrature_current = (QuadratureCurrent(self.V, self.reaction, len(self.states))
                                   if setup.ionic_current == "quadrature" else None)
        self.stimulus = StimulusField(setup.stimuli, self.coords,
                                      lambda name: self.domain.region_dofs(self.V, name))
        self.gatherer = P1Gatherer(self.V)
        self.t = 0.0
        self.n = 0
        ms = setup.mechanics
        self.feedback = None
        self.stopped: RunStopped | None = None
        if coupling is not None:
            if ms is not None:
                raise ValueError("a run has one coupling: setup.mechanics or coupling, not both")
            self.feedback = coupling
            diffusion = coupling.D
        elif ms is not None and ms.solves_mechanics:
            self.feedback = make_feedback(ms, geometry, self.domain, self.V, self.timings)
            diffusion = self.feedback.D
        else:
            dim = self.mesh.geometry.dim
            diffusion = (ms.sad.unloaded(unit_fibre(ms.fibre, dim), dim) if ms is not None
                         else setup.diffusion)
        self.fibres = {}
        if hasattr(diffusion, "on_mesh"):
            diffusion, self.fibres = diffusion.on_mesh(self.V)
        self.monodomain = Monodomain(self.V, diffusion, setup.dt, setup.mass, setup.solver)
        if coupling is not None:
            coupling.attach(self)
        if self.feedback is not None:
            try:
                self.feedback.update(self.t, self.monodomain)   # D^0, λ^0: equilibrium at t = 0
            except IndefiniteDiffusion as e:
                self.stopped = RunStopped("indefinite-diffusion", str(e), e.t, e.result.location)
        self.mef = (FeedbackStep(ms.sac, ms.active, ms.potential_range) if ms is not None
                    else getattr(coupling, "step_current", None))
        if coupling is not None:            # its own λ and T_a live on the solid's mesh
            self.lam, self.Ta = coupling.lam_ep, coupling.Ta_ep
        else:
            self.lam = self.feedback.lam if self.feedback else self._function("lambda", 1.0)
            self.Ta = self.feedback.Ta if self.feedback else self._function(
                "T_a", ms.active.initial if ms else 0.0)
        self.setup_split_s = dict(self.timings.total)
        self.timings.reset()

    def close(self) -> None:
        """Free the PETSc objects of the solvers (a sweep runs many simulations in one
        process; see :meth:`mefx.solid.Solid.close`)."""
        if self.feedback is not None:
            self.feedback.close()
        self.monodomain.close()

    def __enter__(self) -> "Simulation":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _function(self, name, value):
        f = dolfinx.fem.Function(self.V, name=name)
        f.x.array[:] = value
        return f

    @property
    def dt(self) -> float:
        return self.setup.dt

    @property
    def mechanics(self) -> Solid | None:
        """The solid. Under the load-path scheme its ``state`` is that of the current step
        only after ``feedback.prepare_output()`` (output and ``deformed_coords`` call it)."""
        return self.feedback.mech if self.feedback else None

    def checkpoint_state(self) -> dict:
        """The run's state for a checkpoint (:mod:`mefx.io.checkpoint`): the step, u and
        the cell model's states, and each solver's own (the monodomain's CG predictor; the
        feedback's D, T_a, λ and solid, or T_a and λ without mechanics)."""
        from mefx.io.checkpoint import Nodal

        state = {"n": self.n, "u": Nodal(self.u),
                 "states": {name: Nodal(f) for name, f in self.states.items()},
                 "monodomain": self.monodomain.checkpoint_state()}
        if self.feedback is None:
            return state | {"T_a": Nodal(self.Ta), "lambda": Nodal(self.lam)}
        return state | {"feedback": self.feedback.checkpoint_state()}

    def restore_state(self, state: dict) -> None:
        """Continue from ``state`` (:meth:`checkpoint_state`, maybe of another partition)."""
        own = [(self.u, state["u"]), *((f, state["states"][k]) for k, f in self.states.items())]
        if self.feedback is None:
            own += [(self.Ta, state["T_a"]), (self.lam, state["lambda"])]
        for f, saved in own:
            f.x.array[:] = saved
            f.x.scatter_forward()
        self.monodomain.restore_state(state["monodomain"])
        self.n = int(state["n"])
        self.t = self.n * self.dt
        if self.feedback is not None:
            self.feedback.restore_state(state["feedback"])
            self.feedback.after_restore(self.monodomain, self.t)

    def output_functions(self, names) -> list:
        known = {POTENTIAL: self.u, **self.states, "T_a": self.Ta, "lambda": self.lam,
                 **self.fibres}
        if self.feedback is not None:
            known |= self.feedback.output
        missing = [n for n in names if n not in known]
        if missing:
            raise KeyError(f"no output field(s) {missing}; this run has {sorted(known)}")
        return [known[n] for n in names]

    def deformed_coords(self) -> np.ndarray | None:
        """Node positions x = X + φ(X), gathered on rank 0 (X without mechanics). Collective."""
        g = self.gatherer
        if self.feedback is None:
            return g.coords
        d = self.mesh.geometry.dim
        disp = self.feedback.displacement().x.array.reshape(-1, d)
        parts = [g.gather(np.ascontiguousarray(disp[:, k])) for k in range(d)]
        return None if not g.is_root else g.coords + np.column_stack(parts)

    def step(self) -> None:
        tm, dt = self.timings, self.dt
        with tm("reaction"):                          # Step 1, explicit part at t^n
            self.stimulus.apply(self.t, self.i_ext)
            if self.mef is not None:
                self.mef(self.u.x.array, self.lam.x.array, self.Ta.x.array, self.i_ext, dt,
                         self.i_extra)
                i_extra = self.i_extra
            else:
                i_extra = self.i_ext
            load = None
            if self.quadrature_current is not None:   # f at the points, from u^n, s^n
                load = self.quadrature_current(self.u.x.array, self._state_arrays, self.t, dt)
            self.reaction(self.u.x.array, self._state_arrays, i_extra, self.t, dt,
                          self._rhs.x.array)
            if load is not None:                      # the nodal f leaves the rhs, its guess stays
                self._rhs_quadrature.x.array[:] = self.u.x.array + dt * i_extra
        with tm("ep_solve"):                          # Step 1, implicit diffusion with D^n
            if load is None:
                self.monodomain.solve(self._rhs, self.u)
            else:
                self.monodomain.solve(self._rhs_quadrature, self.u, load, guess_from=self._rhs)
        self.n += 1
        self.t = self.n * dt
        if self.feedback is not None:                 # Steps 2-3 at t^{n+1}
            self.feedback.update(self.t, self.monodomain)

    def check_finite(self) -> int:
        """Every field finite (else :class:`RunStopped` on every rank); returns the signal
        that asked for a stop, or 0, the same on every rank (:meth:`_agree`)."""
        return self._agree()

    def _agree(self) -> int:
        """Every rank learns, in one reduction, whether any field went non-finite (then all
        raise :class:`RunStopped`, naming where) and whether a stop was asked for
        (SIGINT/SIGTERM): returns that signal, or 0, the same on every rank."""
        fields = (*self.states.values(), self.Ta, self.lam, self.u)   # local ODE fields first: they say where
        owned = self.gatherer.n_owned
        # a NaN or inf anywhere makes the sum non-finite: one pass per field, then one
        # reduction. Every state feeds the current, so a non-finite state makes u non-finite
        # within a step: u alone is checked each step, every field each FULL_CHECK_EVERY-th
        # (the 22 passes were 7 % of a Niederer step) and whenever u has failed, so the
        # field named is still the one that went first.
        finite = bool(np.isfinite(np.add.reduce(self.u.x.array[:owned])))
        if not finite or self.n % FULL_CHECK_EVERY == 0:
            finite = finite and all(np.isfinite(np.add.reduce(f.x.array[:owned])) for f in fields)
        bits = (0 if finite else 1) | (2 if signals.requested() else 0)
        if self.comm.size > 1:
            bits = self.comm.allreduce(bits, op=MPI.BOR)
        if bits & 1:
            for f in fields:
                a = f.x.array
                bad = np.flatnonzero(~np.isfinite(a[:owned]))
                where = self.coords[bad[0]] if len(bad) else None
                found = self.comm.allgather(where)
                where = next((w for w in found if w is not None), None)
                if where is not None:
                    near = ", ".join(f"{c:.4g}" for c in where)
                    raise RunStopped("non-finite", f"{f.name} is not finite at t = {self.t:g} ms near "
                                     f"({near}) cm (reference)", self.t, where)
        return signals.agree(self.comm) if bits & 2 else 0

    def _stop_if_failed(self, failure: "RunStopped | None") -> None:
        """An observer's stop (its own RunStopped, or an exception) ends the run on every rank
        after this step: the ranks agree on it (one reduction in parallel)."""
        if self.comm.size == 1:
            if failure is not None:
                raise failure
            return
        if self.comm.allreduce(failure is not None, op=MPI.LOR):
            raise next(f for f in self.comm.allgather(failure) if f is not None)

    def run(self, t_end: float, observers: Sequence = (),
            progress: Callable[[float], None] | None = None,
            stop: Callable[["Simulation"], bool] | None = None,
            stop_every: int = 20, restore_states=None) -> dict:
        """Advance to t_end (or until ``stop(sim)``, checked every ``stop_every`` steps).
        Returns the observers' numbers merged with the run's own; ``stopped`` in it (and
        ``self.stopped``) when the run could not go on, including an exception raised by the
        step or an observer (kind ``error``, with its traceback); ``stopped`` of kind
        ``signal`` (and ``self.interrupted``, the signal) when SIGINT/SIGTERM asked it to
        stop (see :mod:`mefx.signals`): after the step in progress, or before the first one
        when the signal came during the set-up. Observers that started always finish.
        ``restore_states`` (what :func:`mefx.io.checkpoint.restore` returns) puts a
        checkpoint's observer states into the observers once they have started."""
        self.interrupted = 0
        started = []
        try:
            for obs in observers:
                obs.start(self)
                started.append(obs)
            if restore_states is not None:      # mefx.io.checkpoint.ObserverStates
                restore_states(observers)
        except Exception as e:
            self.stopped = RunStopped.from_exception(e, self.t, "starting the observers")
        steps = 0 if self.stopped else int(round((t_end - self.t) / self.dt))
        self.interrupted = signals.agree(self.comm)     # asked during the set-up: no step
        if self.interrupted:
            steps = 0
        wall0 = time.perf_counter()
        n0 = self.n
        try:
            for k in range(steps):
                self.step()
                asked = self._agree()
                failure = None
                for obs in observers:
                    with self.timings(getattr(obs, "category", "analysis")):
                        try:
                            obs.after_step(self)
                        except RunStopped as e:    # an observer that ends the run (quiescence)
                            failure = failure or e
                        except Exception as e:     # the others go on (their collectives match)
                            failure = failure or RunStopped.from_exception(e, self.t, type(obs).__name__)
                self._stop_if_failed(failure)
                if progress is not None:
                    progress(self.t)
                if asked:                        # after this step's observers: a whole step
                    self.interrupted = asked
                    break
                if stop is not None and (k + 1) % stop_every == 0 and stop(self):
                    break
        except IndefiniteDiffusion as e:
            self.stopped = RunStopped("indefinite-diffusion", str(e), e.t, e.result.location)
        except SolidDiverged as e:
            self.stopped = RunStopped("mechanics-diverged", str(e), self.t)
        except RunStopped as e:
            self.stopped = e
        except Exception as e:
            self.stopped = RunStopped.from_exception(e, self.t, "the time step")
        wall = time.perf_counter() - wall0
        steps_done = max(self.n - n0, 1)
        summary = {"t_end_ms": self.t, "steps": self.n, "wall_s": wall,
                   "ms_per_step": 1e3 * wall / steps_done,
                   "split_ms_per_step": self.timings.per_step_ms(steps_done),
                   "linear_iterations_per_step": self.monodomain.iterations / max(self.n, 1),
                   "ranks": self.comm.size, "dofs": self.V.dofmap.index_map.size_global,
                   "setup_split_s": self.setup_split_s}
        if self.feedback is not None:
            summary["mechanics"] = self.feedback.summary()
        if self.stopped is not None:
            summary["stopped"] = self.stopped.as_dict()
        elif self.interrupted:
            summary["stopped"] = signals.stopped_record(self.interrupted, self.t, self.n)
        for obs in started:
            try:
                summary.update(obs.finish(self))
            except Exception as e:
                summary.setdefault("warnings", []).append(
                    f"{type(obs).__name__} could not finish: {type(e).__name__}: {e}")
        return summary
