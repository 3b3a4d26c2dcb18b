"""The beat's coupling: Steps 2–3 of the one coupled run (:class:`mefx.coupling.Simulation`)
on the left ventricle, with the Land 2017 contraction and a circulation in it (docs: model,
§Time stepping, Steps 1–3).

Per EP step Δt (after Step 1, which :class:`~mefx.coupling.Simulation` takes: TP06 with the
stimulus on the endocardium's nodes, the tissue's D in physical units along the helix
fibres, the SAC from the fibre stretch λ of the last mechanics step where it is on): the
Land 2017 model at every node with the new Ca_i (TP06's mM × 1000 = µM) and λ of the last
mechanics step held.

The stretch rate (``contraction="land-implicit"``, the default): Land's distortions ζ_s,
ζ_w (dζ/dt = A dλ/dt − c ζ) are advanced with the solid, not by the EP-rate steps. Over
a mechanics step, λ going from λⁿ to the solid's unknown λ = |F f0| at the constant rate
(λ − λⁿ)/Δt_mech, their exact solution is

    ζ(λ) = ζⁿ e^(−cΔt_mech) + A (λ − λⁿ) (1 − e^(−cΔt_mech))/(cΔt_mech)

(:class:`mefx.contraction.Distortion`), and the solid's active tension is the model's own

    T_a(λ) = h(λ) T_ref/r_s ((1 + ζ_s(λ)) XS + ζ_w(λ) XW),

XS, XW of the EP-rate steps held over the step, λⁿ of the displacement at the step's start
at the same quadrature points: a UFL expression of F in the solid's residual (the
``tension`` of :class:`mefx.solid.Solid`), so Newton — the solid's and the bordered one —
sees ∂T_a/∂F. After the step, ζ of the new nodal λ is stored at the nodes (P1, with the
other Land states) and the EP-rate steps between hold it, with dλ/dt = (λ^(n+1) − λⁿ)/
Δt_mech where other equations hold the rate (Land 2017: none). ``"land-no-rate"``: λ only,
the rate never enters (ζ stays 0); T_a the nodal field of the EP-rate steps.

Every N EP steps (Δt_mech = N Δt, Steps 2–3): the solid (one mesh with the EP: the P1 EP
space is the solid's P1 space, so T_a and λ need no transfer) with the new T_a along
the fibres, loaded by the cavity pressure p on the endocardium (a follower pressure),
p an unknown of the solid's own Newton system beside the circulation's equation of its
phase (``coupling="monolithic"``, :mod:`mefx.circulation.monolithic`: one Newton solve per
step; where it fails, the step again by the other way), or found by the circulation
solving the solid at trial pressures (``"secant"``: ``volume(p)``, solve, then the cavity
volume closed by the base plane; about 7 solves a step); then λ, dλ/dt, ζ and, where the
feedback sees the solid, D. Between mechanics steps the solid's stress is the accepted
step's (its T_a inputs are copies made at the step's start), so D and the outputs read
the state the step accepted.

The feedback (``FEEDBACKS``), the paper's cases on the ventricle:

- ``none``: the EP never sees the solid: D the tissue's fibre tensor of the reference
  state, no SAC (the EP equals the EP run alone: tests/test_beat.py);
- ``geometric``: D = J F⁻¹ d F⁻ᵀ with d the tissue's tensor along the deformed fibres
  (:class:`mefx.diffusion.StressAssistedDiffusion` with D1 = D2 = 0): what deformation
  alone does (the paper's case A);
- ``sad``: the same with D1 σ + D2 σ² (case B);
- ``sac``: geometric D and the SAC on the fibre stretch (case C);
- ``sad+sac``: both (case D).

D enters the monodomain as the UFL expression of the solid's state (one mesh), so the
operator is reassembled after each mechanics step; where it has stress terms its cell
averages are checked positive definite (an indefinite D stops the run naming where).

``ep_refinement`` r > 0 puts the EP on the solid's mesh refined r times (nested,
:mod:`mefx.beat.meshes`): Land runs at the solid's nodes on the EP's Ca_i there (every
solid vertex is an EP vertex), λ reaches the EP interpolated, and D is written on the EP
mesh with its own fibres and the solid's F and S as coarse cell averages (DG0).

The coupling's state between any two EP steps is :meth:`VentricleCoupling.checkpoint_state`
(partition-free, :mod:`mefx.io.checkpoint`), so a run stopped anywhere resumes on any
number of ranks.
"""

from __future__ import annotations

import logging
import time
import weakref
from dataclasses import asdict, dataclass
from typing import Callable

import numpy as np
import ufl
from mpi4py import MPI

import dolfinx

from mefx.beat.setup import BeatSetup, stimuli
from mefx.circulation import MMHG, CirculationError
from mefx.circulation.monolithic import MonolithicStep, NotConverged
from mefx.circulation.phases import CirculationState
from mefx.contraction import Land2017
from mefx.coupling import ElectroSetup, RunStopped
from mefx.diffusion import IndefiniteDiffusion, check_positive_definite
from mefx.geometry.ventricle import CavityVolume, check_regions
from mefx.io import names as output_names
from mefx.kinematics import cell_geometry
from mefx.mef import ActiveTension, FeedbackStep, StretchActivatedCurrent
from mefx.projection import CellAverage, LumpedProjection
from mefx.solid import ActiveStress, CardiacModel, Fixed, Pressure, Solid, SolidDiverged, Spring

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class _Built:
    """A geometry whose Domain is already built (so the solid and the EP share the mesh)."""

    built: object
    cell: str = "tetrahedron"

    def domain(self, comm=None):
        return self.built


class VentricleCoupling:
    """The beat of ``setup`` as the coupling of a :class:`~mefx.coupling.Simulation` (see the
    module): build it, then ``Simulation(coupling.electro_setup(), comm, coupling=coupling)``,
    which calls :meth:`attach` and, after every EP step, :meth:`update`.

    Public state: ``record`` (per mechanics step: ``t_ms``, ``phase``,
    ``cavity_pressure_kPa``, ``cavity_volume_mL``, ..., the names of :mod:`mefx.io.names`),
    ``circ_state`` (the circulation's), ``solid``, ``land`` and ``land_states``, ``Ta`` (T_a
    at the solid's nodes, kPa), ``lam`` (λ, the solid's P1), ``dlam``, ``meshes``,
    ``cavity``, ``stepped`` (the EP step just taken ended a mechanics step), the counters
    ``solves``, ``newton_iterations``, ``cuts``, ``fallbacks`` and ``timings`` (s)."""

    label = "lv-beat"
    """What its progress and stop lines begin with."""

    category = "mechanics"
    scheme = "beat"

    def __init__(self, setup: BeatSetup, comm: MPI.Comm = MPI.COMM_WORLD,
                 progress: Callable[[str], None] | None = None):
        self.setup, self.comm, self.progress = setup, comm, progress
        self.circulation = setup.circ()
        domain = setup.ventricle.domain(comm)
        check_regions(domain)
        self._build(domain, setup.ventricle.fibres(domain), ("endocardium",),
                    setup.ep_refinement)
        self.cavity = CavityVolume(domain, self.solid.u)
        self.monolithic = (MonolithicStep(self.solid, self.cavity, self.circulation)
                           if setup.coupling == "monolithic" else None)

    def _build(self, domain, fibre_field, pressure_regions, ep_refinement: int) -> None:
        """What every ventricle's coupling holds: the solid on ``domain`` (fibres of
        ``fibre_field``, a follower pressure on each of ``pressure_regions``, the setup's
        supports), Land's states, the EP's mesh (the solid's refined ``ep_refinement``
        times) with its D, the cell model, the fields and the counters."""
        from mefx.beat.meshes import beat_meshes
        from mefx.cells import OdeModel
        from mefx.feedback import solid_fibres

        setup = self.setup
        self.domain = domain
        mesh = domain.mesh
        V = dolfinx.fem.functionspace(mesh, ("Lagrange", 1))
        fibres = solid_fibres(fibre_field, mesh)             # P2, unit where evaluated
        bcs = [Pressure(region, 1.0) for region in pressure_regions]
        if setup.supports == "fixed-base":
            bcs.append(Fixed("base"))
        else:
            k = setup.spring_kpa_per_cm
            bcs += [Spring("base", k), Spring("epicardium", k, normal_only=True)]
        model = CardiacModel(setup.material, ActiveStress("fibre"))
        self.land = Land2017.load(dict(setup.contraction_parameters))
        n = V.dofmap.index_map.size_local + V.dofmap.index_map.num_ghosts
        self.land_states = self.land.initial_states(n)
        self._land_index = {k: i for i, k in enumerate(self.land.state_names)}
        tension = self._implicit_tension(V, model, fibres[0]) if setup.implicit_rate else None
        self.solid = Solid(domain, model, bcs, setup.policy, fibres=fibres, V1=V,
                           tension=tension)
        # the tolerance's scale: the full pressure on the reference at T_a = 0, fixed here
        # (computed lazily it would hold the T_a of a resumed beat's first solve)
        self.solid.reference_residual()
        self.fallbacks = 0
        self._project = LumpedProjection(V)
        sad = self.sad = setup.sad()
        I = ufl.Identity(3)
        # the EP's mesh: the solid's (identity transfers) or the solid's refined
        self.meshes = beat_meshes(domain, ep_refinement, fibre_field, V)
        f0 = self.meshes.fibre(self.solid.f0)
        if setup.sees_solid:
            D = sad.reference(*self.meshes.state(self.solid.F, self.solid.S, setup.has_sad), f0)
        else:
            D = sad.d0 * I + (sad.d_fibre - sad.d0) * ufl.outer(f0, f0)
        self.D = D
        self.ionic = OdeModel.load(setup.ionic_model)
        self.Ta = np.zeros(n)
        self.lam = dolfinx.fem.Function(V, name="lambda")
        self.lam.x.array[:] = 1.0
        self.dlam = np.zeros(n)
        self._average = CellAverage(mesh)
        self._cells = cell_geometry(mesh)
        self.record: list[dict] = []
        self.newton_iterations = 0
        self.solves = 0
        self.cuts = 0
        self.circ_state = None
        self.stepped = False
        self._next_say = 0.0
        self.timings = {"contraction": 0.0, "solid": 0.0, "circulation": 0.0, "feedback": 0.0}

    def electro_setup(self) -> ElectroSetup:
        """Step 1's setup: TP06 (or the setup's cell model) on the EP's mesh with the
        coupling's D and the beat's stimuli."""
        s = self.setup
        return ElectroSetup(geometry=_Built(self.meshes.ep_domain), ionic=self.ionic,
                            diffusion=self.D, dt=s.dt, stimuli=stimuli(s))

    def attach(self, sim) -> None:
        """Join the run ``sim`` (its EP built): the EP-side fields (λ for the SAC, T_a and
        the displacement for the outputs), the SAC of Step 1, the filled state at t = 0."""
        s = self.setup
        n = len(self.Ta)
        self._sim = weakref.ref(sim)        # the run holds the coupling: no cycle back
        # on one mesh the EP's P1 space and the solid's are the same layout: no transfer
        assert s.ep_refinement or np.array_equal(sim.V.dofmap.list,
                                                 self.lam.function_space.dofmap.list)
        assert s.ep_refinement or len(sim.u.x.array) == n
        self.ca = sim.states["Ca_i"].x.array
        self.lam_ep = sim._function("lambda", 1.0)
        self.Ta_ep = sim._function("T_a", 0.0)
        gdim = sim.mesh.geometry.dim
        self.ep_displacement = dolfinx.fem.Function(
            dolfinx.fem.functionspace(sim.mesh, ("Lagrange", 1, (gdim,))),
            name=output_names.DISPLACEMENT)
        self._u_p1 = dolfinx.fem.Function(
            dolfinx.fem.functionspace(self.domain.mesh, ("Lagrange", 1, (gdim,))))
        self.output: dict = {}           # T_a and λ are the run's own (Ta_ep, lam_ep)
        # the SAC of Step 1 from λ^n (FeedbackStep; its T_a is a scratch field: Land's is T_a)
        self.step_current = None
        if s.has_sac:
            sac = FeedbackStep(StretchActivatedCurrent(s.gs), ActiveTension(), s.potential_range)
            scratch = np.zeros(len(sim.u.x.array))

            def current(u, lam, ta, i_ext, dt, i_extra):
                sac(u, lam, scratch, i_ext, dt, i_extra)
            self.step_current = current
        self.circ_state = self.circulation.initial_state(self._initial_volume, s.p_arterial)
        self.record = [self._row(self.circ_state)]

    @property
    def sim(self):
        """The run this coupling is attached to."""
        return self._sim()

    # -- after each EP step ---------------------------------------------------------------
    def update(self, t: float, monodomain) -> None:
        """After the EP step that ended at t: Land with the new Ca_i, and every
        ``mech_every``-th step the solid, the circulation and the feedback (Steps 2–3)."""
        sim, s = self.sim, self.setup
        self.stepped = False
        if sim.n == 0:                   # the run's construction: the filled state is set
            return
        t1 = time.perf_counter()
        self.land.step(self.land_states, 1000.0 * self.meshes.to_solid(self.ca),
                       self.lam.x.array, self.dlam, t - s.dt, s.dt, self.Ta,
                       hold_distortions=s.implicit_rate)
        self.meshes.to_ep(self.Ta, self.Ta_ep.x.array)
        self.timings["contraction"] += time.perf_counter() - t1
        if sim.n % s.mech_every:
            return
        state = self.circ_state = self._mechanics(self.circ_state)     # Steps 2-3
        self.stepped = True
        changed = self._record(state)
        n_mech = int(round(s.duration / s.dt_mech))
        if changed or state.t >= self._next_say - 1e-9 or len(self.record) - 1 == n_mech:
            self._say(self._progress_line(state))
            self._next_say = state.t + s.progress_every_ms

    def _record(self, state) -> bool:
        """The step's row(s); whether a phase changed."""
        self.record.append(self._row(state))
        return state.phase != self.record[-2]["phase"]

    def _progress_line(self, state) -> str:
        return (f"{self.label} {self.setup.feedback}: t = {state.t:6.1f} ms  {state.phase:<22} "
                f"cavity {state.pressure:6.2f} kPa ({state.pressure / MMHG:5.1f} mmHg), "
                f"{state.volume:.4f} mL  T_a max {self.record[-1]['T_a_max']:.1f} kPa")

    def _say(self, text: str) -> None:
        if self.progress is not None and self.comm.rank == 0:
            self.progress(text)

    def _stop(self, kind: str, message: str):
        phase = self.circ_state.phase if self.circ_state is not None else "filling"
        stop = RunStopped(kind, message, self.sim.t)
        stop.phase = phase
        return stop

    # -- the stretch rate implicitly ------------------------------------------------------
    def _implicit_tension(self, V, model, f0):
        """T_a(F) of the step (module docstring): Land's own expression of λ = |F f0|, the
        held XS, XW, and ζ(λ) from ζⁿ and λⁿ = |Fⁿ f0| of ``_u_step``, the displacement
        at the step's start. The fields it reads (``_step_inputs``: T_a's states at the
        step's start, and ``_u_step``) are set by :meth:`_start_step`."""
        from mefx.solid.problem import fibre_stretch

        mesh = V.mesh
        gdim = mesh.geometry.dim
        self._u_step = dolfinx.fem.Function(dolfinx.fem.functionspace(
            mesh, ("Lagrange", model.volumetric.degree, (gdim,))), name="u_step_start")
        names = self.land.tension_states
        self._step_inputs = {k: dolfinx.fem.Function(V, name=f"{k}_step") for k in names}
        lam_n = fibre_stretch(ufl.Identity(gdim) + ufl.grad(self._u_step), f0)
        dt, land, held = self.setup.dt_mech, self.land, self._step_inputs

        def tension(F):
            lam = fibre_stretch(F, f0)
            zeta = {d.state: d.after(held[d.state], lam, lam_n, dt) for d in land.distortions}
            return land.tension(lam, {**held, **zeta}, backend="ufl")
        return tension

    def _start_step(self) -> None:
        """The step's inputs of T_a(F): the Land states of now, the displacement of now."""
        if not self.setup.implicit_rate:
            self.solid.Ta.x.array[:] = self.Ta
            return
        for k, f in self._step_inputs.items():
            f.x.array[:] = self.land_states[self._land_index[k]]
        self._u_step.interpolate(self.solid.displacement_part())

    def _advance_distortions(self, lam_old: np.ndarray) -> None:
        """After an accepted step: ζ of the new nodal λ, dλ/dt, and T_a at the nodes from
        the model's expression (the EP-rate steps hold ζ until the next step)."""
        lam, dt, index = self.lam.x.array, self.setup.dt_mech, self._land_index
        for d in self.land.distortions:
            zeta = self.land_states[index[d.state]]
            zeta[:] = d.after(zeta, lam, lam_old, dt)
        self.dlam[:] = (lam - lam_old) / dt
        self.Ta[:] = self.land.tension(lam, {k: self.land_states[i] for k, i in index.items()})

    # -- the solid under a trial pressure ---------------------------------------------
    def _volume(self, p: float, t: float, phase: str) -> float:
        self._solve(lambda: self.solid.solve(p, t=t),
                    f"pressure {p:.4g} kPa ({p / MMHG:.4g} mmHg)", t, phase)
        self._check_cells(p, t, phase)
        return self.cavity()

    def _solve(self, solve, pressure: str, t: float, phase: str):
        """One solid solve (``solve()``), timed and counted; a solid that diverges stops
        the run naming the phase, the time and the ``pressure`` it could not carry."""
        t0 = time.perf_counter()
        try:
            report = solve()
        except SolidDiverged as e:
            raise self._stop("mechanics-diverged",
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

    def _initial_volume(self, p: float) -> float:
        if self.monolithic is not None:
            t0 = time.perf_counter()
            try:
                return self.monolithic.solve_at(p)
            except NotConverged:
                self.fallbacks += 1
            finally:
                self.timings["solid"] += time.perf_counter() - t0
        return self._volume(p, 0.0, "filling")

    def _solve_at(self, p: float) -> None:
        """The solid at pressure p with the current T_a (the state the step accepted)."""
        if self.solid.factors[0] != p:
            self._volume(p, self.sim.t, "re-solve")

    def _check_cells(self, p: float, t: float, phase: str) -> None:
        J = self._average("J", self.solid.J)[: self._cells[2]]
        jmin = self.comm.allreduce(float(J.min(initial=np.inf)), op=MPI.MIN)
        if not jmin > 0.05:
            raise self._stop("inverted-cells",
                             f"{phase} at t = {t:g} ms: the cavity pressure {p:.4g} kPa "
                             f"inverts cells (min cell J = {jmin:.3g})")

    def _monolithic(self, state):
        """The step as one bordered Newton solve (None where it did not converge)."""
        t0 = time.perf_counter()
        try:
            new, report = self.monolithic.step(state, self.setup.dt_mech)
        except NotConverged as e:
            log.info("%s; the step again by the solid's continuation", e)
            self.fallbacks += 1
            return None
        finally:
            self.timings["solid"] += time.perf_counter() - t0
        self.solves += report.solves
        self.newton_iterations += report.iterations
        self._check_cells(new.pressure, new.t, new.phase)
        return new

    # -- Steps 2-3 --------------------------------------------------------------------
    def _mechanics(self, state):
        """Steps 2-3: the solid at the circulation's pressure of the step, then λ, ζ, D."""
        self._start_step()
        new = self._pressures(state)
        self._after_solid()
        return new

    def _pressures(self, state):
        """The circulation's step and the solid at its pressure."""
        s, sim = self.setup, self.sim
        new = None
        try:
            if self.monolithic is not None:
                new = self._monolithic(state)
            if new is None:
                t0 = time.perf_counter()
                solid_before = self.timings["solid"]
                new = self.circulation.step(state, s.dt_mech,
                                            lambda p: self._volume(p, sim.t, state.phase))
                self.timings["circulation"] += (time.perf_counter() - t0
                                                - (self.timings["solid"] - solid_before))
                self._solve_at(new.pressure)
        except CirculationError as e:
            raise self._stop("circulation", str(e)) from None
        return new

    def _after_solid(self) -> None:
        """After the solid's step: λ, dλ/dt, ζ and T_a at the nodes, D where the feedback
        sees the solid (checked positive definite with stress terms), the SAC's λ."""
        s, sim = self.setup, self.sim
        t0 = time.perf_counter()
        old = self.lam.x.array.copy()
        self._project("lambda", self.solid.fibre_stretch, self.lam)
        if s.implicit_rate:
            self._advance_distortions(old)
        if s.sees_solid:
            self.meshes.update()                     # the solid's F, S onto the EP mesh
            if s.has_sad:
                cells = self.meshes.ep_average("D", self.D)
                mid, size, n_owned = self.meshes.ep_cells
                check = check_positive_definite(cells[:n_owned], mid[:n_owned], size[:n_owned],
                                                self.comm)
                if not check.ok:
                    raise self._stop("indefinite-diffusion",
                                     str(IndefiniteDiffusion(check, sim.t)))
            sim.monodomain.rebuild()
        self.meshes.to_ep(self.lam.x.array, self.lam_ep.x.array)    # the SAC's λ of Step 1
        self.timings["feedback"] += time.perf_counter() - t0

    def _row(self, state) -> dict:
        owned = self.lam.function_space.dofmap.index_map.size_local     # the solid's nodes
        lam = self.lam.x.array[:owned]
        c = self.comm
        # the names of mefx.io.names (RECORD)
        return {"t_ms": state.t, "phase": state.phase, "cavity_pressure_kPa": state.pressure,
                "cavity_volume_mL": state.volume, "arterial_pressure_kPa": state.p_arterial,
                "outflow_mL_per_ms": state.flow,
                "solves": self.solves, "newton_iterations": self.newton_iterations,
                "lambda_min": c.allreduce(float(lam.min(initial=np.inf)), op=MPI.MIN),
                "lambda_max": c.allreduce(float(lam.max(initial=-np.inf)), op=MPI.MAX),
                "T_a_max": c.allreduce(float(self.Ta[:owned].max(initial=0.0)), op=MPI.MAX),
                "V_max": c.allreduce(float(np.max(self.sim.u.x.array[:self.sim.gatherer.n_owned],
                                                  initial=-np.inf)), op=MPI.MAX)}

    # -- what the run and its observers read ---------------------------------------------
    @property
    def mech(self) -> Solid:
        return self.solid

    @property
    def done(self) -> bool:
        """The beat has reached its duration."""
        return len(self.record) - 1 >= int(round(self.setup.duration / self.setup.dt_mech))

    def displacement(self, prepared: bool = False) -> dolfinx.fem.Function:
        """φ of the last mechanics step at the EP's nodes (a P1 vector field on the EP
        mesh): the solid's field at its vertices, carried to a refined EP mesh P1-wise
        (exact at the solid's vertices)."""
        self._u_p1.interpolate(self.solid.displacement_part())
        gdim = self._u_p1.function_space.mesh.geometry.dim
        at_solid = self._u_p1.x.array.reshape(-1, gdim)
        out = self.ep_displacement.x.array.reshape(-1, gdim)
        column = np.empty(len(out))
        for k in range(gdim):
            self.meshes.to_ep(np.ascontiguousarray(at_solid[:, k]), column)
            out[:, k] = column
        return self.ep_displacement

    def prepare_output(self) -> None:
        """The solid's state is the last accepted step's already (T_a and λ on the EP mesh
        are brought there by every step)."""

    def refresh_output(self) -> None:
        self.prepare_output()
        self.displacement()

    def checkpoint_state(self) -> dict:
        """The coupling's state after any EP step, for :func:`mefx.io.checkpoint.
        write_state` (fields partition-free, the rest plain data): Land's states (ζ_s, ζ_w
        among them), T_a, λ and dλ/dt, the SAC's λ on the EP mesh, the solid (u, p, its load
        and last converged T_a), with the implicit rate the inputs of the last step's
        T_a(F) (T_a's Land states and the displacement at its start: the solid's stress,
        so D, is the accepted one's), the circulation's state and the record. Drops the
        solid's factorisation (:meth:`Solid.checkpoint_state`), so the run that goes on
        and the one resumed from here take the same arithmetic path (the tolerance's
        scale is fixed at construction for the same reason)."""
        from mefx.io.checkpoint import Nodal

        V = self.lam.function_space
        step = {}
        if self.setup.implicit_rate:    # the accepted step's T_a(F) inputs (D reads them)
            step = {"step_inputs": {k: Nodal(f) for k, f in self._step_inputs.items()},
                    "u_step": Nodal(self._u_step)}
        return {**step, "land": [Nodal(V, x) for x in self.land_states],
                "T_a": Nodal(V, self.Ta), "lambda": Nodal(self.lam),
                "lambda_ep": Nodal(self.lam_ep),
                "dlambda_dt": Nodal(V, self.dlam), "solid": self.solid.checkpoint_state(),
                "circulation": asdict(self.circ_state),
                "record": list(self.record),
                "counters": {"solves": self.solves, "newton_iterations": self.newton_iterations,
                             "cuts": self.cuts, "fallbacks": self.fallbacks,
                             "next_say": self._next_say}}

    def restore_state(self, state: dict) -> None:
        """Go on from ``state`` (:meth:`checkpoint_state`, maybe of a run on other ranks);
        :meth:`after_restore` then brings the diffusion operator to it."""
        for x, saved in zip(self.land_states, state["land"]):
            x[:] = saved
        self.Ta[:], self.dlam[:] = state["T_a"], state["dlambda_dt"]
        self.lam.x.array[:] = state["lambda"]
        self.lam_ep.x.array[:] = state["lambda_ep"]
        self.solid.restore_state(state["solid"])
        if self.setup.implicit_rate:
            for k, f in self._step_inputs.items():
                f.x.array[:] = state["step_inputs"][k]
            self._u_step.x.array[:] = state["u_step"]
        else:
            self.solid.Ta.x.array[:] = self.Ta
        self._restore_circulation(state)
        self.record = [output_names.upgraded(r, output_names.RECORD)     # older checkpoints too
                       for r in state["record"]]
        c = state["counters"]
        self.solves, self.newton_iterations = c["solves"], c["newton_iterations"]
        self.cuts, self.fallbacks, self._next_say = c["cuts"], c["fallbacks"], c["next_say"]
        self.meshes.to_ep(self.Ta, self.Ta_ep.x.array)

    def _restore_circulation(self, state: dict) -> None:
        self.circ_state = CirculationState(**state["circulation"])

    def after_restore(self, monodomain, t: float) -> None:
        if self.setup.sees_solid:       # D is the solid's: the operator of the restored one
            self.meshes.update()
            monodomain.rebuild()

    def name_dofs(self) -> None:
        """The connectivity the checkpoint's partition-free dof names need (vertex -> cell)
        on the solid's mesh and the EP's."""
        for mesh in {id(m): m for m in (self.domain.mesh, self.sim.mesh)}.values():
            mesh.topology.create_connectivity(0, mesh.topology.dim)

    def summary(self) -> dict:
        """The beat's numbers for the run's summary: its record, the pressure-volume
        metrics (:func:`mefx.beat.metrics.pv_metrics`), the solver's counts and times."""
        from mefx.beat.metrics import pv_metrics

        return {"scheme": self.scheme, "setup": self.setup.describe(), "record": self.record,
                "pv": pv_metrics(self.record), "mechanics_steps": len(self.record) - 1,
                "solid_solves": self.solves, "newton_iterations": self.newton_iterations,
                "cuts": self.cuts, "fallbacks": self.fallbacks, "split_s": dict(self.timings),
                "solid_dofs": self.solid.dofs}

    def close(self) -> None:
        self.solid.close()
