"""The beat's coupling: Steps 2–3 of the one coupled run (:class:`mefx.coupling.Simulation`)
on the left ventricle, with the Land 2017 contraction and a circulation in it (docs: model,
§Time stepping, Steps 1–3). A coupling of :mod:`mefx.couplings.protocol`, composed of its
parts: the contraction with its stretch rate (:mod:`mefx.couplings.contraction`), the
cavity against the circulation (:mod:`mefx.couplings.cavities`) and the EP's mesh beside
the solid's (:mod:`mefx.mesh_pair`); what stays here is the order of the steps, the
feedback on the ventricle (D, the SAC), the record and the checkpoint.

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

import time
import weakref
from dataclasses import asdict, dataclass
from typing import Callable

import numpy as np
import ufl
from mpi4py import MPI

import dolfinx

from mefx.beat.setup import BeatSetup, stimuli
from mefx.circulation import MMHG
from mefx.circulation.phases import CirculationState
from mefx.coupling import ElectroSetup, RunStopped
from mefx.couplings.cavities import CavitySolver, OneCavity
from mefx.couplings.contraction import LandContraction
from mefx.diffusion import IndefiniteDiffusion, check_positive_definite
from mefx.geometry.ventricle import CavityVolume, check_regions
from mefx.io import names as output_names
from mefx.mef import ActiveTension, FeedbackStep, StretchActivatedCurrent
from mefx.solid import ActiveStress, CardiacModel, Fixed, Pressure, Solid, Spring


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
    which calls :meth:`attach` and, after every EP step, :meth:`update`. Its parts:
    ``contraction`` (:class:`~mefx.couplings.contraction.LandContraction`), ``circuit`` (the
    cavity against the circulation, :class:`~mefx.couplings.cavities.OneCavity`, its solves
    by :class:`~mefx.couplings.cavities.CavitySolver`) and ``meshes`` (the EP's mesh and the
    solid's, :mod:`mefx.mesh_pair`).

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
        self.circuit = OneCavity(self._solver, self.cavity, self.circulation, setup.coupling,
                                 setup.dt_mech)

    def _build(self, domain, fibre_field, pressure_regions, ep_refinement: int) -> None:
        """What every ventricle's coupling holds: the solid on ``domain`` (fibres of
        ``fibre_field``, a follower pressure on each of ``pressure_regions``, the setup's
        supports), the contraction at its nodes, its solves, the EP's mesh (the solid's
        refined ``ep_refinement`` times) with its D, the cell model and the record."""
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
        self.contraction = LandContraction(V, setup.contraction_parameters, setup.implicit_rate,
                                           setup.dt_mech)
        tension = self.contraction.tension(model.volumetric.degree, fibres[0])
        self.solid = Solid(domain, model, bcs, setup.policy, fibres=fibres, V1=V,
                           tension=tension)
        # the tolerance's scale: the full pressure on the reference at T_a = 0, fixed here
        # (computed lazily it would hold the T_a of a resumed beat's first solve)
        self.solid.reference_residual()
        self.timings = {"contraction": 0.0, "solid": 0.0, "circulation": 0.0, "feedback": 0.0}
        self._solver = CavitySolver(self.solid, mesh, self.comm, self.timings, self._stop,
                                    self.contraction.Ta)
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
        self.record: list[dict] = []
        self.circ_state = None
        self.stepped = False
        self._next_say = 0.0

    # -- the parts' state, by the names it has always had ---------------------------------
    @property
    def land(self):
        return self.contraction.land

    @property
    def land_states(self):
        return self.contraction.states

    @property
    def Ta(self) -> np.ndarray:
        return self.contraction.Ta

    @property
    def lam(self) -> dolfinx.fem.Function:
        return self.contraction.lam

    @property
    def dlam(self) -> np.ndarray:
        return self.contraction.dlam

    @property
    def solves(self) -> int:
        return self._solver.solves

    @property
    def newton_iterations(self) -> int:
        return self._solver.newton_iterations

    @property
    def cuts(self) -> int:
        return self._solver.cuts

    @property
    def fallbacks(self) -> int:
        return self._solver.fallbacks

    @property
    def monolithic(self):
        """The bordered Newton step (:class:`mefx.circulation.monolithic.MonolithicStep`),
        None where the coupling is secant."""
        return getattr(self.circuit, "monolithic", None)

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
        self.circ_state = self.circuit.initial_state(s.p_arterial)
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
        self.contraction.step(1000.0 * self.meshes.to_solid(self.ca), t - s.dt, s.dt)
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

    # -- Steps 2-3 --------------------------------------------------------------------
    def _mechanics(self, state):
        """Steps 2-3: the solid at the circulation's pressure of the step, then λ, ζ, D."""
        self.contraction.start_step(self.solid)
        new = self.circuit.step(state, self.sim.t)
        self._after_solid()
        return new

    def _after_solid(self) -> None:
        """After the solid's step: λ, dλ/dt, ζ and T_a at the nodes, D where the feedback
        sees the solid (checked positive definite with stress terms), the SAC's λ."""
        s, sim = self.setup, self.sim
        t0 = time.perf_counter()
        self.contraction.after_solid(self.solid)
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

        land = self.contraction.checkpoint_state()
        rate = land.pop("dlambda_dt")          # the file's layout as it has been: λ_ep first
        return {**land, "lambda_ep": Nodal(self.lam_ep), "dlambda_dt": rate,
                "solid": self.solid.checkpoint_state(),
                "circulation": asdict(self.circ_state),
                "record": list(self.record),
                "counters": {**self._solver.counters(), "next_say": self._next_say}}

    def restore_state(self, state: dict) -> None:
        """Go on from ``state`` (:meth:`checkpoint_state`, maybe of a run on other ranks);
        :meth:`after_restore` then brings the diffusion operator to it."""
        self.contraction.restore_state(state)
        self.lam_ep.x.array[:] = state["lambda_ep"]
        self.solid.restore_state(state["solid"])
        self.contraction.restore_step(state, self.solid)
        self._restore_circulation(state)
        self.record = [output_names.upgraded(r, output_names.RECORD)     # older checkpoints too
                       for r in state["record"]]
        self._solver.restore_counters(state["counters"])
        self._next_say = state["counters"]["next_say"]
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
