"""The beat loop: the paper's staggered scheme (docs: model, §Time stepping, Steps 1–3)
on the left ventricle, with the Land 2017 contraction and a circulation in it.

Per EP step Δt (Step 1): the monodomain with TP06 (:class:`mefx.coupling.Simulation`,
its stimulus on the endocardium's nodes, the tissue's D in physical units along the
helix fibres), the SAC from the fibre stretch λ of the last mechanics step where it is
on, then the Land 2017 model at every node with the new Ca_i (TP06's mM × 1000 = µM) and
λ of the last mechanics step held.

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

A beat between mechanics steps is its :meth:`Beat.state` (partition-free, see
:mod:`mefx.io.checkpoint`): ``save``/``load`` resume it on any number of ranks.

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
averages are checked positive definite (an indefinite D stops the beat naming where).

``ep_refinement`` r > 0 puts the EP on the solid's mesh refined r times (nested,
:mod:`mefx.beat.meshes`): Land runs at the solid's nodes on the EP's Ca_i there (every
solid vertex is an EP vertex), λ reaches the EP interpolated, and D is written on the EP
mesh with its own fibres and the solid's F and S as coarse cell averages (DG0).
"""

from __future__ import annotations

import logging
import math
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Callable, Protocol, Sequence

import numpy as np
import ufl
from mpi4py import MPI

import dolfinx

from mefx import signals
from mefx.circulation import MMHG, Circulation, CirculationError, Windkessel
from mefx.circulation.phases import CirculationState
from mefx.circulation.monolithic import MonolithicStep, NotConverged
from mefx.contraction import Land2017
from mefx.diffusion import IndefiniteDiffusion, StressAssistedDiffusion, check_positive_definite
from mefx.geometry.ventricle import CavityVolume, LeftVentricle, check_regions
from mefx.io import names as output_names
from mefx.kinematics import cell_geometry
from mefx.mef import ActiveTension, FeedbackStep, StretchActivatedCurrent
from mefx.projection import CellAverage, LumpedProjection
from mefx.solid import (ActiveStress, CardiacModel, Fixed, HolzapfelOgden, Pressure, Solid,
                        SolidDiverged, SolverPolicy, Spring)
from mefx.stimulus import Box, Stimulus, Tagged
from mefx.tissue import Tissue

log = logging.getLogger(__name__)

FEEDBACKS = ("none", "geometric", "sad", "sac", "sad+sac")
SUPPORTS = ("fixed-base", "springs")
EXCITATIONS = ("endocardium", "wall-apex-to-base")
COUPLINGS = ("monolithic", "secant")
CONTRACTIONS = ("land-implicit", "land-no-rate")
TP06 = "tentusscher-panfilov-2006-epi"

PAPER_TA_PEAK = 9.58
"""k_Ta, the peak of the paper's nondimensional T_a (mefx.mef.ActiveTension)."""
TA_REFERENCE_KPA = 60.0
"""The T_a (kPa) that the paper's peak T_a stands for when its SAD coefficients are carried
to the ventricle in kPa (``BeatSetup.sad``): one paper stress unit = 60/9.58 kPa."""


class BeatStopped(RuntimeError):
    """The beat cannot go on; the message names the phase, the time and why."""


@dataclass(frozen=True)
class _Built:
    """A geometry whose Domain is already built (so the solid and the EP share the mesh)."""

    built: object
    cell: str = "tetrahedron"

    def domain(self, comm=None):
        return self.built


def _number(v) -> bool:
    """A finite real number (not a bool)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def default_circulation(ventricle: LeftVentricle, filling_ms: float) -> Circulation:
    """The human Windkessel defaults scaled to the ventricle's cavity (ratio V0/120 mL:
    the same pressures), p_ed 8 mmHg, p_atrial 6 mmHg."""
    return Circulation(Windkessel().scaled(ventricle.cavity_volume() / 120.0),
                       filling_ms=filling_ms, volume_rtol=5e-7)


@dataclass(frozen=True)
class BeatSetup:
    """One beat. Times in ms, lengths in cm, stresses and pressures in kPa, volumes in mL.

    ``mech_every`` N: the solid every N EP steps (Δt_mech = N ``dt``).
    ``stimulus_ms``: when the endocardium is excited (after the filling ramp; the beat
    runs to ``duration``). ``material``: Holzapfel–Ogden with the parameters of Holzapfel &
    Ogden 2009, Table 1 (kPa) by default. ``supports``: ``fixed-base`` (u = 0 on the base:
    the base stays planar, so the cavity volume closed by it is exact) or ``springs``
    (``spring_kpa_per_cm`` on the base, all components, and normal-only on the
    epicardium). ``sad_d1``, ``sad_d2``: D1 (cm²/ms per kPa) and D2 (per kPa²) of the
    ``sad`` feedbacks; by default the paper's case-B ratios D1/D0 = −0.075 and D2/D0 =
    0.01 per paper stress unit, one unit taken as ``TA_REFERENCE_KPA``/``PAPER_TA_PEAK``
    kPa, with D0 the tissue's cross-fibre D. ``gs``: the SAC's G_s (the paper's case C/D
    0.125 /ms) on TP06's potential mapped onto [0, 1] by ``potential_range`` (mV).
    ``p_arterial``: the Windkessel's pressure at the start (kPa). ``contraction``:
    ``land-implicit`` (λ and its rate: the distortions ζ_s, ζ_w of Land 2017 solved with the
    solid, ζ(λ) = ζⁿ e^(−cΔt_mech) + A (λ − λⁿ)(1 − e^(−cΔt_mech))/(cΔt_mech) inside
    T_a(λ) = h(λ) T_ref/r_s ((1 + ζ_s) XS + ζ_w XW) in the solid's residual; module
    docstring) or ``land-no-rate`` (λ only). The rate taken explicitly instead (the last
    step's difference quotient fed to the EP-rate steps) made T_a oscillate between
    mechanics steps (max T_a 3.0, 0.8, 31, 1.2, 55, 2.4, 68.5 kPa on consecutive steps at
    Δt_mech = 2 ms, h = 0.4 cm) and is gone.
    ``coupling``: ``monolithic`` (the cavity pressure an unknown of the solid's Newton, one
    solve per step) or ``secant`` (the circulation's secant over whole solid solves).
    ``ep_refinement``: the EP on the solid's mesh refined uniformly this many times (8^r
    times the cells; :mod:`mefx.beat.meshes`), 0 the one mesh of both."""

    ventricle: LeftVentricle = LeftVentricle(h=0.3)
    feedback: str = "none"
    ionic_model: str = TP06
    tissue: Tissue = Tissue()
    material: object = field(default_factory=HolzapfelOgden)
    supports: str = "fixed-base"
    spring_kpa_per_cm: float = 10.0
    dt: float = 0.05
    mech_every: int = 20
    duration: float = 800.0
    stimulus_ms: float = 100.0
    stimulus_amplitude: float = 50.0          # mV/ms for 2 ms on the endocardial nodes
    stimulus_duration: float = 2.0
    excite: str = "endocardium"
    excite_speed: float = 0.05                # cm/ms, wall-apex-to-base
    excite_band: float = 0.2                  # cm
    circulation: Circulation | None = None    # None: default_circulation(ventricle, stimulus_ms)
    p_arterial: float = 80.0 * MMHG
    sad_d1: float | None = None
    sad_d2: float | None = None
    gs: float = 0.125
    potential_range: tuple[float, float] = (-85.23, 40.0)
    contraction_parameters: tuple[tuple[str, float], ...] = ()
    contraction: str = "land-implicit"
    coupling: str = "monolithic"
    policy: SolverPolicy = SolverPolicy(rtol=1e-8, reference_scale=True, modified_max_it=4,
                                        quadrature_degree=4, max_cuts=10)
    progress_every_ms: float = 50.0
    ep_refinement: int = 0

    def __post_init__(self):
        if self.feedback not in FEEDBACKS:
            raise ValueError(f"beat.feedback must be one of {FEEDBACKS}, got {self.feedback!r}")
        if self.supports not in SUPPORTS:
            raise ValueError(f"beat.supports must be one of {SUPPORTS}, got {self.supports!r}")
        if self.excite not in EXCITATIONS:
            raise ValueError(f"beat.excite must be one of {EXCITATIONS}, got {self.excite!r}")
        if self.coupling not in COUPLINGS:
            raise ValueError(f"beat.coupling must be one of {COUPLINGS}, got {self.coupling!r}")
        if self.contraction not in CONTRACTIONS:
            raise ValueError(f"beat.contraction must be one of {CONTRACTIONS}, "
                             f"got {self.contraction!r}")
        if not (isinstance(self.mech_every, int) and self.mech_every >= 1):
            raise ValueError(f"beat.mech_every must be an integer >= 1, got {self.mech_every!r}")
        for name in ("dt", "duration", "spring_kpa_per_cm", "stimulus_duration"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"beat.{name} must be > 0, got {getattr(self, name)!r}")
        if not 0 <= self.stimulus_ms < self.duration:
            raise ValueError(f"beat.stimulus_ms must lie in [0, duration), got {self.stimulus_ms}")
        steps = self.duration / (self.dt * self.mech_every)
        if abs(steps - round(steps)) > 1e-9:
            raise ValueError(f"beat.duration ({self.duration:g} ms) must be a whole number of "
                             f"mechanics steps ({self.dt * self.mech_every:g} ms)")
        if not self.gs >= 0:
            raise ValueError(f"beat.gs must be >= 0, got {self.gs}")
        r = self.ep_refinement
        if not (isinstance(r, int) and not isinstance(r, bool) and 0 <= r <= 3):
            raise ValueError(f"beat.ep_refinement must be an integer from 0 to 3, got {r!r}")
        self._check_objects()

    def _check_objects(self) -> None:
        """The fields that hold objects or numbers read only once the beat runs: refused
        here, naming the field, instead of failing later inside ``Beat.run``."""
        from mefx.cells.ode import CellModelError, resolve

        if self.circulation is not None and not isinstance(self.circulation, Circulation):
            hint = (" (a Windkessel is the load inside one: Circulation(windkessel=...))"
                    if isinstance(self.circulation, Windkessel) else "")
            raise ValueError(f"beat.circulation must be a mefx.circulation.Circulation or "
                             f"None, got {type(self.circulation).__name__}{hint}")
        for name, kind in (("ventricle", LeftVentricle), ("tissue", Tissue),
                           ("policy", SolverPolicy)):
            if not isinstance(getattr(self, name), kind):
                raise ValueError(f"beat.{name} must be a {kind.__name__}, got "
                                 f"{type(getattr(self, name)).__name__}")
        if not callable(getattr(self.material, "strain_energy", None)):
            raise ValueError(f"beat.material must be a material of mefx.solid (a strain_energy), "
                             f"got {type(self.material).__name__}")
        for name in ("excite_speed", "excite_band", "progress_every_ms"):
            if not (_number(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"beat.{name} must be > 0, got {getattr(self, name)!r}")
        if not (_number(self.stimulus_amplitude) and self.stimulus_amplitude >= 0):
            raise ValueError(f"beat.stimulus_amplitude must be >= 0, got "
                             f"{self.stimulus_amplitude!r}")
        for name in ("p_arterial", "sad_d1", "sad_d2"):
            v = getattr(self, name)
            if not (_number(v) or (v is None and name != "p_arterial")):
                raise ValueError(f"beat.{name} must be a finite number, got {v!r}")
        lo_hi = self.potential_range
        if not (isinstance(lo_hi, (tuple, list)) and len(lo_hi) == 2 and all(map(_number, lo_hi))
                and lo_hi[0] < lo_hi[1]):
            raise ValueError(f"beat.potential_range must be (low, high) mV with low < high, "
                             f"got {lo_hi!r}")
        pairs = self.contraction_parameters
        if not (isinstance(pairs, tuple) and all(
                isinstance(p, tuple) and len(p) == 2 and isinstance(p[0], str) and _number(p[1])
                for p in pairs)):
            raise ValueError(f"beat.contraction_parameters must be ((name, value), ...), "
                             f"got {pairs!r}")
        try:
            resolve(self.ionic_model)
        except CellModelError as e:
            raise ValueError(f"beat.ionic_model: {e}") from None

    @property
    def dt_mech(self) -> float:
        return self.dt * self.mech_every

    @property
    def implicit_rate(self) -> bool:
        return self.contraction == "land-implicit"

    @property
    def sees_solid(self) -> bool:
        return self.feedback != "none"

    @property
    def has_sad(self) -> bool:
        return "sad" in self.feedback

    @property
    def has_sac(self) -> bool:
        return "sac" in self.feedback

    def sad(self) -> StressAssistedDiffusion:
        """The tissue's D (cross-fibre d_t, along the fibres d_l) with this feedback's
        stress terms."""
        d_t, d_l = self.tissue.d_t, self.tissue.d_l
        unit = TA_REFERENCE_KPA / PAPER_TA_PEAK
        d1 = self.sad_d1 if self.sad_d1 is not None else -0.075 * d_t / unit
        d2 = self.sad_d2 if self.sad_d2 is not None else 0.01 * d_t / unit ** 2
        if not self.has_sad:
            d1 = d2 = 0.0
        return StressAssistedDiffusion(d0=d_t, d1=d1, d2=d2, d_fibre=d_l)

    def circ(self) -> Circulation:
        return self.circulation or default_circulation(self.ventricle, self.stimulus_ms)

    def describe(self) -> dict:
        s = self.sad()
        return {"feedback": self.feedback, "ventricle": asdict(self.ventricle),
                "material": {"name": type(self.material).__name__, **asdict(self.material),
                             "source": "Holzapfel & Ogden 2009, Table 1" if
                             isinstance(self.material, HolzapfelOgden) else None},
                "active_stress": "fibre (T_a f0 (x) f0)", "supports": self.supports,
                "spring_kpa_per_cm": self.spring_kpa_per_cm if self.supports == "springs" else None,
                "dt_ms": self.dt, "mech_every": self.mech_every, "dt_mech_ms": self.dt_mech,
                "duration_ms": self.duration, "stimulus_ms": self.stimulus_ms,
                "excite": self.excite, "ionic_model": self.ionic_model,
                "D_t": s.d0, "D_l": s.d_fibre, "D1": s.d1, "D2": s.d2,
                "G_s": self.gs if self.has_sac else 0.0, "contraction": self.contraction,
                "coupling": self.coupling, "ep_refinement": self.ep_refinement,
                "circulation": {**asdict(self.circ())}, "p_arterial0_kPa": self.p_arterial}


def stimuli(setup: BeatSetup) -> tuple[Stimulus, ...]:
    """``endocardium``: the endocardium's nodes at ``stimulus_ms``; ``wall-apex-to-base``:
    every node of the wall, in bands of ``excite_band`` cm in z, each at ``stimulus_ms`` +
    (z_band − z_apex)/``excite_speed`` (for meshes too coarse for the wave to cross the
    wall: the activation is then prescribed, not propagated)."""
    s = setup
    if s.excite == "endocardium":
        return (Stimulus(Tagged("endocardium"), s.stimulus_ms, s.stimulus_duration,
                         s.stimulus_amplitude),)
    z_apex, z_base = -s.ventricle.epi[1], s.ventricle.base_z
    n = max(1, int(math.ceil((z_base - z_apex) / s.excite_band)))
    edges = np.linspace(z_apex - 1e-3, z_base + 1e-3, n + 1)
    big = 10 * max(s.ventricle.epi)
    return tuple(Stimulus(Box(-big, big, -big, big, float(lo), float(hi) - 1e-9),
                          s.stimulus_ms + float(lo - edges[0]) / s.excite_speed,
                          s.stimulus_duration, s.stimulus_amplitude)
                 for lo, hi in zip(edges[:-1], edges[1:]))


class BeatObserver(Protocol):
    """What reads a beat as it runs (outputs, maps, checks), without being wired into the
    loop: ``start`` before the first step, ``after_mechanics`` after each accepted
    mechanics step (Steps 2–3 done, the solid at the step's pressure), ``finish`` once at
    the end, returning what goes into the run's result under the observer's ``name``."""

    name: str

    def start(self, beat: "Beat") -> None: ...

    def after_mechanics(self, beat: "Beat", state) -> None: ...

    def finish(self, beat: "Beat") -> dict | None: ...


class Beat:
    """The coupled ventricle of ``setup`` (see the module). :meth:`run` returns the record
    (per mechanics step: ``t_ms``, ``phase``, ``cavity_pressure_kPa``, ``cavity_volume_mL``,
    ..., the names of :mod:`mefx.io.names`) and the run's numbers."""

    def __init__(self, setup: BeatSetup, comm: MPI.Comm = MPI.COMM_WORLD,
                 progress: Callable[[str], None] | None = None,
                 observers: Sequence[BeatObserver] = ()):
        from mefx.analysis.maps import RepolarisationMaps
        from mefx.beat.meshes import beat_meshes
        from mefx.cells import OdeModel
        from mefx.coupling import ElectroSetup, Simulation
        from mefx.feedback import solid_fibres

        self.setup, self.comm, self.progress = setup, comm, progress
        self.observers = tuple(observers)
        t0 = time.perf_counter()
        self.circulation = setup.circ()
        domain = setup.ventricle.domain(comm)
        check_regions(domain)
        self.domain = domain
        mesh = domain.mesh
        V = dolfinx.fem.functionspace(mesh, ("Lagrange", 1))
        fibres = solid_fibres(setup.ventricle.fibres(), mesh)      # P2, unit where evaluated
        bcs = [Pressure("endocardium", 1.0)]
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
        self.cavity = CavityVolume(domain, self.solid.u)
        self.monolithic = (MonolithicStep(self.solid, self.cavity, self.circulation)
                           if setup.coupling == "monolithic" else None)
        self.fallbacks = 0
        self._project = LumpedProjection(V)
        sad = self.sad = setup.sad()
        I = ufl.Identity(3)
        # the EP's mesh: the solid's (identity transfers) or the solid's refined
        self.meshes = beat_meshes(domain, setup.ep_refinement, setup.ventricle.fibres(), V)
        f0 = self.meshes.fibre(self.solid.f0)
        if setup.sees_solid:
            D = sad.reference(*self.meshes.state(self.solid.F, self.solid.S, setup.has_sad), f0)
        else:
            D = sad.d0 * I + (sad.d_fibre - sad.d0) * ufl.outer(f0, f0)
        self.D_expr = D
        ionic = OdeModel.load(setup.ionic_model)
        self.sim = Simulation(ElectroSetup(geometry=_Built(self.meshes.ep_domain), ionic=ionic,
                                           diffusion=D, dt=setup.dt, stimuli=stimuli(setup)),
                              comm)
        # on one mesh the EP's P1 space and the solid's are the same layout: no transfer
        assert setup.ep_refinement or np.array_equal(self.sim.V.dofmap.list, V.dofmap.list)
        if setup.has_sac:       # the SAC of Step 1 from λ^n (FeedbackStep; its T_a unused)
            self.sim.mef = FeedbackStep(StretchActivatedCurrent(setup.gs), ActiveTension(),
                                        setup.potential_range)
        assert setup.ep_refinement or len(self.sim.u.x.array) == n
        self.Ta = np.zeros(n)
        self.lam = dolfinx.fem.Function(V, name="lambda")
        self.lam.x.array[:] = 1.0
        self.dlam = np.zeros(n)
        self.ca = self.sim.states["Ca_i"].x.array
        self.maps = RepolarisationMaps(-40.0, -40.0, ionic.initial_values[ionic.potential])
        self._average = CellAverage(mesh)
        self._cells = cell_geometry(mesh)
        self.record: list[dict] = []
        self.newton_iterations = 0
        self.solves = 0
        self.cuts = 0
        self.circ_state = None
        self.stopped = None
        self.wall_s = 0.0
        self._next_say = 0.0
        self._observing = False
        self._spaces: dict = {}
        self.maps.start(self.sim)
        self.timings = {"ep": 0.0, "contraction": 0.0, "solid": 0.0, "circulation": 0.0,
                        "feedback": 0.0}
        self.setup_s = time.perf_counter() - t0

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
        t0 = time.perf_counter()
        try:
            report = self.solid.solve(p, t=t)
        except SolidDiverged as e:
            raise BeatStopped(f"{phase} at t = {t:g} ms: the solid cannot carry the cavity "
                              f"pressure {p:.4g} kPa ({p / MMHG:.4g} mmHg) with max T_a "
                              f"{self.Ta.max():.4g} kPa: {str(e).split(';')[0]}") from None
        finally:
            self.timings["solid"] += time.perf_counter() - t0
        self.solves += 1
        self.newton_iterations += report.iterations
        self.cuts += report.cuts
        log.debug("solid at t = %g ms, p = %.6g kPa: %d Newton iterations, %d cuts, %d "
                  "Jacobians, %.2f s", t, p, report.iterations, report.cuts, report.jacobians,
                  report.wall_s)
        self._check_cells(p, t, phase)
        return self.cavity()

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
            raise BeatStopped(f"{phase} at t = {t:g} ms: the cavity pressure {p:.4g} kPa "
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
        s, sim = self.setup, self.sim
        self._start_step()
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
            raise BeatStopped(str(e)) from None
        t0 = time.perf_counter()
        old = self.lam.x.array.copy()
        self._project("lambda", self.solid.fibre_stretch, self.lam)
        if s.implicit_rate:
            self._advance_distortions(old)
        if s.sees_solid:
            self.meshes.update()                     # the solid's F, S onto the EP mesh
            if s.has_sad:
                cells = self.meshes.ep_average("D", self.D_expr)
                mid, size, n_owned = self.meshes.ep_cells
                check = check_positive_definite(cells[:n_owned], mid[:n_owned], size[:n_owned],
                                                self.comm)
                if not check.ok:
                    raise BeatStopped(str(IndefiniteDiffusion(check, sim.t)))
            sim.monodomain.rebuild()
            if s.has_sac:
                self.meshes.to_ep(self.lam.x.array, sim.lam.x.array)
        self.timings["feedback"] += time.perf_counter() - t0
        return new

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

    def _say(self, text: str) -> None:
        if self.progress is not None and self.comm.rank == 0:
            self.progress(text)

    def _begin(self) -> None:
        """The unloaded ventricle filled from p = 0 (the state before the first step)."""
        self.circ_state = self.circulation.initial_state(self._initial_volume,
                                                         self.setup.p_arterial)
        self.record.append(self._row(self.circ_state))

    @property
    def done(self) -> bool:
        """The beat has reached its duration or stopped."""
        n_mech = int(round(self.setup.duration / self.setup.dt_mech))
        return self.stopped is not None or len(self.record) - 1 >= n_mech

    def run(self, until: float | None = None, checkpoint=None) -> dict:
        """Run the beat to its duration, or (``until``, ms) to the first mechanics step at
        or after that time: a beat to go on by another run() or to be saved
        (:meth:`state`) and resumed in another Beat (:meth:`restore`). The maps and the
        observers' results come with the call that ends the beat.

        SIGINT/SIGTERM (:func:`mefx.signals.stop_on_signals`, all ranks agreeing) stop it
        at the end of the mechanics step in progress (before the first one where a
        ``stop_on_signals`` block around the Beat's construction recorded the signal
        there): the beat is saved to the folder ``checkpoint`` (:meth:`save`, a
        previous save there replaced; :meth:`load` continues it) with ``stopped.json``
        beside it, rank 0 says one line on stderr, and
        :class:`mefx.signals.RunInterrupted` is raised, its ``summary`` this call's result
        with ``stopped`` of kind ``signal``. Uncaught, it ends the program with status
        128 + the signal and no traceback. ``checkpoint`` None: the stop is recorded and
        said, nothing is saved."""
        with signals.stop_on_signals():
            return self._run(until, checkpoint)

    def _run(self, until, checkpoint) -> dict:
        s, sim = self.setup, self.sim
        wall0 = time.perf_counter()
        if self.circ_state is None:
            self._begin()
        if not self._observing:
            for o in self.observers:
                o.start(self)
            self._observing = True
        n_mech = int(round(s.duration / s.dt_mech))
        state = self.circ_state
        asked = signals.agree(self.comm)               # during the set-up: before any step
        try:
            while not asked and self.stopped is None and len(self.record) - 1 < n_mech:
                if until is not None and state.t >= until - 1e-9:
                    break
                k = len(self.record) - 1
                t0 = time.perf_counter()
                for _ in range(s.mech_every):
                    sim.step()                                      # Step 1
                    self.maps.after_step(sim)
                    t1 = time.perf_counter()
                    self.land.step(self.land_states, 1000.0 * self.meshes.to_solid(self.ca),
                                   self.lam.x.array, self.dlam, sim.t - s.dt, s.dt, self.Ta,
                                   hold_distortions=s.implicit_rate)
                    self.timings["contraction"] += time.perf_counter() - t1
                sim.check_finite()
                self.timings["ep"] += time.perf_counter() - t0
                state = self.circ_state = self._mechanics(state)    # Steps 2-3
                self.record.append(self._row(state))
                for o in self.observers:
                    o.after_mechanics(self, state)
                changed = state.phase != self.record[-2]["phase"]
                if changed or state.t >= self._next_say - 1e-9 or k == n_mech - 1:
                    r = self.record[-1]
                    self._say(f"lv-beat {s.feedback}: t = {state.t:6.1f} ms  {state.phase:<22} "
                              f"cavity {state.pressure:6.2f} kPa ({state.pressure / MMHG:5.1f} "
                              f"mmHg), {state.volume:.4f} mL  T_a max {r['T_a_max']:.1f} kPa")
                    self._next_say = state.t + s.progress_every_ms
                asked = signals.agree(self.comm)       # after a whole step: stop here
        except BeatStopped as e:
            self.stopped = {"t_ms": sim.t, "phase": state.phase, "message": str(e)}
            self._say(f"lv-beat {s.feedback}: stopped: {e}")
        except Exception as e:      # e.g. RunStopped (non-finite EP)
            self.stopped = {"t_ms": sim.t, "phase": state.phase,
                            "message": f"{type(e).__name__}: {e}"}
            self._say(f"lv-beat {s.feedback}: stopped: {self.stopped['message']}")
        self.wall_s += time.perf_counter() - wall0
        if asked and self.stopped is None:
            self._interrupted(asked, state, checkpoint)
        summary, outputs = {}, {}
        if self.done:
            summary = self.maps.finish(sim)
            outputs = {o.name: o.finish(self) for o in self.observers}
        return self._result(self.stopped, summary, outputs)

    def _interrupted(self, signum: int, state, checkpoint) -> None:
        """A stop asked for by a signal, between mechanics steps: save, record, say, raise
        (:meth:`run`). Collective."""
        import json
        import shutil
        from pathlib import Path

        stopped = signals.stopped_record(
            signum, self.sim.t, self.sim.n, mechanics_steps=len(self.record) - 1,
            phase=state.phase, wall_s=self.wall_s + self.setup_s,
            checkpoint=None if checkpoint is None else str(checkpoint))
        if checkpoint is not None:
            folder = Path(checkpoint)
            new = folder.with_name(folder.name + ".new")
            self.save(new)
            if self.comm.rank == 0:
                (new / "stopped.json").write_text(json.dumps(stopped, indent=1) + "\n")
                if folder.is_dir():
                    shutil.rmtree(folder)
                new.rename(folder)
            self.comm.barrier()
        how = (f"checkpoint in {checkpoint} (Beat.load continues it)" if checkpoint is not None
               else "nothing saved (Beat.run(checkpoint=...) saves it)")
        if self.comm.rank == 0:
            print(f"mefx: lv-beat {self.setup.feedback} {stopped['message']} "
                  f"({state.phase}); {how}", file=sys.stderr, flush=True)
        raise signals.RunInterrupted(signum, self.sim.t, checkpoint is not None,
                                     self._result(stopped, {}, {}))

    def _result(self, stopped, summary: dict, outputs: dict) -> dict:
        s, sim = self.setup, self.sim
        wall = self.wall_s
        steps = max(sim.n, 1)
        return {"setup": s.describe(), "record": self.record, "stopped": stopped,
                "wall_s": wall, "setup_s": self.setup_s, "ep_steps": sim.n,
                "mechanics_steps": len(self.record) - 1, "solid_solves": self.solves,
                "newton_iterations": self.newton_iterations,
                "fallbacks": self.fallbacks, "split_s": dict(self.timings),
                "ms_per_ep_step": 1e3 * wall / steps, "maps": summary.get("maps"),
                "dofs": {"ep": sim.V.dofmap.index_map.size_global, "solid": self.solid.dofs},
                "outputs": outputs}

    # -- checkpoints ------------------------------------------------------------------
    def state(self) -> dict:
        """The beat's state between mechanics steps, for :func:`mefx.io.checkpoint.
        write_state` (fields partition-free, the rest plain data): the EP (u, TP06's states,
        the CG predictor, the SAC's λ), the maps, Land's states (ζ_s, ζ_w among them), T_a,
        λ and dλ/dt, the solid (u, p, its load and last converged T_a), with the implicit
        rate the inputs of the last step's T_a(F) (T_a's Land states and the displacement
        at its start: the solid's stress, so D, is the accepted one's), the circulation's
        state and the record. Drops the solid's factorisation
        (:meth:`Solid.checkpoint_state`), so the run that goes on and the one resumed from
        here take the same arithmetic path (the tolerance's scale is fixed at construction
        for the same reason).
        Collective."""
        from mefx.io.checkpoint import Nodal

        V = self.lam.function_space
        step = {}
        if self.setup.implicit_rate:    # the accepted step's T_a(F) inputs (D reads them)
            step = {"step_inputs": {k: Nodal(f) for k, f in self._step_inputs.items()},
                    "u_step": Nodal(self._u_step)}
        return {**step, "simulation": self.sim.checkpoint_state(),
                "maps": self.maps.checkpoint_state(),
                "land": [Nodal(V, x) for x in self.land_states],
                "T_a": Nodal(V, self.Ta), "lambda": Nodal(self.lam),
                "dlambda_dt": Nodal(V, self.dlam), "solid": self.solid.checkpoint_state(),
                "circulation": asdict(self.circ_state) if self.circ_state else None,
                "record": list(self.record),
                "counters": {"solves": self.solves, "newton_iterations": self.newton_iterations,
                             "cuts": self.cuts, "fallbacks": self.fallbacks,
                             "next_say": self._next_say}}

    def restore(self, state: dict) -> None:
        """Go on from ``state`` (:meth:`state`, maybe of a run on other ranks, read into
        this beat's own :meth:`state` as the template). Collective."""
        self.sim.restore_state(state["simulation"])
        self.maps.restore_state(state["maps"])
        for x, saved in zip(self.land_states, state["land"]):
            x[:] = saved
        self.Ta[:], self.dlam[:] = state["T_a"], state["dlambda_dt"]
        self.lam.x.array[:] = state["lambda"]
        self.solid.restore_state(state["solid"])
        if self.setup.implicit_rate:
            for k, f in self._step_inputs.items():
                f.x.array[:] = state["step_inputs"][k]
            self._u_step.x.array[:] = state["u_step"]
        else:
            self.solid.Ta.x.array[:] = self.Ta
        self.circ_state = CirculationState(**state["circulation"])
        self.record = [output_names.upgraded(r, output_names.RECORD)     # older checkpoints too
                       for r in state["record"]]
        c = state["counters"]
        self.solves, self.newton_iterations = c["solves"], c["newton_iterations"]
        self.cuts, self.fallbacks, self._next_say = c["cuts"], c["fallbacks"], c["next_say"]
        if self.setup.sees_solid:       # D is the solid's: the operator of the restored one
            self.meshes.update()
            self.sim.monodomain.rebuild()

    def _name_dofs(self) -> None:
        """The connectivity the checkpoint's partition-free dof names need (vertex -> cell)
        on the solid's mesh and the EP's."""
        for mesh in {id(m): m for m in (self.domain.mesh, self.sim.mesh)}.values():
            mesh.topology.create_connectivity(0, mesh.topology.dim)

    def save(self, folder) -> None:
        """:meth:`state` written to ``folder`` (:func:`mefx.io.checkpoint.write_state`)."""
        from pathlib import Path

        from mefx.io.checkpoint import write_state

        self._name_dofs()
        write_state(Path(folder), self.state(), self.comm, self._spaces)

    def load(self, folder) -> None:
        """:meth:`restore` from a folder that :meth:`save` wrote (any number of ranks)."""
        from pathlib import Path

        from mefx.io.checkpoint import StateReader

        self._name_dofs()
        self.restore(StateReader(Path(folder), self.comm).fill("", self.state()))

    def close(self) -> None:
        self.sim.close()
        self.solid.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def with_feedback(setup: BeatSetup, feedback: str) -> BeatSetup:
    return replace(setup, feedback=feedback)
