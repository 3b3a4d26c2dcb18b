"""The solid's sections: ``[mechanics]`` (loading or boundary conditions, material, fibres,
Newton) and its tables, and ``[mef]`` (the mechano-electric feedback)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, field_validator, model_validator

from mefx import loading as ld
from mefx.diffusion import D2_RULES, PULLBACKS, StressAssistedDiffusion
from mefx.mef import CASES, ActiveTension, StretchActivatedCurrent
from mefx.scenario._base import NonNegFloat, PositiveFloat, _Section
from mefx.scenario.electro import FibreConfig
from mefx.solid import (ACTIVE_KINDS as ACTIVE_TERMS, BC_KINDS, MATERIALS, TRACES, ActiveStress,
                        CardiacModel, Compressible, Incompressible, MooneyRivlin, Penalty,
                        SolverPolicy)


class TimeLawConfig(_Section):
    """Load factor in time: constant | step | sin2 | rise | pulse, τ = t − t2 unless
    ``absolute``."""

    kind: Literal[ld.LAWS] = "constant"
    """Shape of the load factor in time."""
    t2: NonNegFloat = 250.0
    """Onset of the load, ms (the S2 time of the paper)."""
    period: PositiveFloat = 400.0
    """Period of ``sin2``, length of the one ``pulse``, ms."""
    tau: PositiveFloat = 5.0
    """Rise time of ``rise``, ms."""
    absolute: bool = False
    """Measure time from 0 instead of from ``t2``."""


class DisplacedConfig(_Section):
    edge: Literal[ld.EDGE_NAMES]
    """The edge whose displacement is prescribed."""
    x: float | None = 0.0
    """Displacement along x, cm (none: free)."""
    y: float | None = 0.0
    """Displacement along y, cm (none: free)."""


class TractionConfig(_Section):
    edge: Literal[ld.EDGE_NAMES]
    """The edge the traction acts on."""
    scale: float = 1.0
    """Multiplies the loading's amplitude on this edge."""


class LoadPathConfig(_Section):
    """Refinement of the load-path table (see :class:`mefx.feedback.LoadPathSettings`):
    an interval is halved while linear interpolation misses its solved midpoint by more
    than ``tol_D`` (relative, D) or ``tol_lambda`` (λ), at most ``max_depth`` times."""

    initial_nodes: int = Field(9, ge=2)
    """Load factors of the first table (evenly spaced)."""
    tol_D: PositiveFloat = 1e-3
    """Largest relative interpolation error of D at a midpoint."""
    tol_lambda: PositiveFloat = 1e-4
    """Largest interpolation error of the stretch λ at a midpoint."""
    max_depth: int = Field(10, ge=1)
    """Most halvings of one interval."""


BC_FIELDS = {"fixed": {"components"}, "displacement": {"value", "law"},
             "traction": {"vector", "normal", "law"}, "pressure": {"value", "law"},
             "spring": {"stiffness", "normal_only"}}


class BcConfig(_Section):
    """A boundary condition of the solid on a named region of the mesh
    (:mod:`mefx.solid.bcs`), scaled by its time law ``law`` (none: the load factor 1):
    ``fixed`` (``components``, all when not given), ``displacement`` (``value``: one entry
    per component, mesh units; none leaves it free), ``traction`` (dead, per reference
    area: ``vector``, or ``normal`` along the outward normal), ``pressure`` (a follower
    pressure ``value`` on the deformed surface, against its outward normal) or ``spring``
    (traction −``stiffness`` u, or only its normal part with ``normal_only``)."""

    kind: Literal[tuple(BC_KINDS)]
    """``fixed``, ``displacement``, ``traction``, ``pressure`` or ``spring``."""
    region: str
    """The mesh region it acts on (slab: left, right, bottom, top; box: x0 … z1; ellipsoid:
    base, endo, epi; a mesh file: its named regions)."""
    components: tuple[Annotated[int, Field(ge=0, le=2)], ...] | None = None
    """``fixed``: the components held (0, 1, 2 for x, y, z; all when not given)."""
    value: float | tuple[float | None, ...] | None = None
    """``displacement``: the prescribed displacement per component (mesh units; none: free);
    ``pressure``: the pressure (stress units of the material)."""
    vector: tuple[float, ...] | None = None
    """``traction``: the traction vector per reference area (stress units)."""
    normal: float | None = None
    """``traction``: the traction along the outward reference normal (stress units)."""
    stiffness: PositiveFloat | None = None
    """``spring``: the stiffness k (stress units per length)."""
    normal_only: bool = False
    """``spring``: act on the normal displacement only."""
    law: TimeLawConfig | None = None
    """The load factor in time (none: 1 at every t)."""

    @model_validator(mode="after")
    def _fields_of_its_kind(self):
        extra = sorted(set(self.model_fields_set) - {"kind", "region"} - BC_FIELDS[self.kind])
        if extra:
            raise ValueError(f"{extra[0]} does not apply to a {self.kind} condition (it takes "
                             f"{', '.join(sorted(BC_FIELDS[self.kind])) or 'no other field'})")
        if self.kind == "pressure" and not isinstance(self.value, (int, float)):
            raise ValueError("value: a pressure is one number")
        if self.kind == "displacement" and not isinstance(self.value, tuple):
            raise ValueError("value: a displacement has one entry per component")
        if self.kind == "spring" and self.stiffness is None:
            raise ValueError("stiffness: a spring needs its stiffness")
        try:
            self.build()
        except (TypeError, ValueError) as e:
            raise ValueError(str(e)) from None
        return self

    def build(self):
        law = ld.TimeLaw(**self.law.model_dump()) if self.law is not None else None
        cls = BC_KINDS[self.kind]
        if self.kind == "fixed":
            return cls(self.region, self.components)
        if self.kind in ("displacement", "pressure"):
            return cls(self.region, self.value, law)
        if self.kind == "traction":
            return cls(self.region, self.vector, self.normal, law)
        return cls(self.region, self.stiffness, self.normal_only)


class MechanicsConfig(_Section):
    """The solid: a ``loading`` preset (``mefx mechanics --list``) or ``custom`` with
    ``clamped`` / ``displaced`` / ``tractions`` on the slab's edges (``amplitude`` and
    ``law`` override the preset's), or boundary conditions by region (``[[mechanics.bcs]]``,
    on any mesh). Material, active stress, fibres and Newton options with the paper's
    defaults (docs: model, §The solid, §One solid for every problem)."""

    loading: str = "cv-static"
    """A loading preset (docs: model, §Loadings: ``mefx mechanics --list``) or ``custom``."""
    amplitude: float | None = None
    """Replaces the preset's load amplitude (stress or displacement units)."""
    law: TimeLawConfig | None = None
    """Replaces the preset's load factor in time."""
    clamped: tuple[str, ...] | None = None
    """Edges held fixed (custom loading)."""
    displaced: tuple[DisplacedConfig, ...] | None = None
    """Edges with a prescribed displacement (custom loading)."""
    tractions: tuple[TractionConfig, ...] | None = None
    """Edges with a traction (custom loading)."""
    bcs: tuple[BcConfig, ...] | None = None
    """Boundary conditions on named regions (``[[mechanics.bcs]]`` tables), instead of
    ``loading``: the way to load a box, a mesh file or the ellipsoid."""
    material: Literal[tuple(MATERIALS)] = "mooney-rivlin"
    """The strain energy (:mod:`mefx.solid.materials`): ``mooney-rivlin`` (``c1``, ``c2``,
    ``trace``: the paper's), ``neo-hookean``, ``guccione`` or ``holzapfel-ogden``."""
    parameters: dict[str, float] = Field(default_factory=dict)
    """The material's parameters by name (stress units of the problem; defaults: the
    material's own): neo-hookean mu; guccione C, b_f, b_t, b_fs; holzapfel-ogden a, b, a_f,
    b_f, a_s, b_s, a_fs, b_fs. Mooney–Rivlin takes ``c1`` and ``c2`` instead."""
    kappa: PositiveFloat | None = None
    """Nearly incompressible: the penalty κ/2 (J − 1)² on the isochoric energy (stress
    units), displacement only; none: incompressible Taylor–Hood (the paper's)."""
    transverse: float = Field(0.0, ge=0, le=1)
    """With ``active = "fibre"``: the fraction η of T_a across the fibres, S_a = T_a (f0⊗f0
    + η (I − f0⊗f0))."""
    fibres: FibreConfig | None = None
    """A fibre field for the solid (``[mechanics.fibres]``: a ``rule``, a ``file``, the
    Land ``ellipsoid`` rule or the ventricle's ``helix``), built on the solid's mesh and
    renormalised where it is evaluated (replaces ``fibre``)."""
    c1: PositiveFloat = 6.0
    """Mooney–Rivlin c1 (paper: 6)."""
    c2: NonNegFloat = 2.0
    """Mooney–Rivlin c2 (paper: 2)."""
    trace: Literal[TRACES] = "plane-strain"
    """Which trace of C enters the 2D strain energy: ``plane-strain`` or ``2d``."""
    active: Literal[ACTIVE_TERMS] = "J-Cinv"
    """Active stress term: ``J-Cinv`` (T_a J C⁻¹), ``Cinv`` (paper literal) or ``fibre``."""
    linear: Literal["mumps", "bicgstab-ilu"] = "mumps"
    """Linear solver of Newton's steps."""
    jacobian: Literal["modified", "full"] = "modified"
    """``modified`` (reused) or ``full`` Newton Jacobian."""
    rtol: float = Field(1e-6, gt=0, lt=1)
    """Relative residual tolerance of Newton."""
    continuation: bool = True
    """Cut a load step that fails to converge."""
    max_cuts: int = Field(8, ge=0)
    """Most cuts of one load step."""
    max_it: int = Field(25, ge=1)
    """Newton iterations per load step."""
    scheme: Literal["auto", "literal", "load-path"] = "auto"
    """``auto``, ``literal`` (a solve per step) or ``load-path`` (a table along the load)."""
    load_path: LoadPathConfig = LoadPathConfig()
    """Refinement of the load-path table."""
    solid_coarsening: int = Field(1, ge=1)
    """The solid on the slab with k times fewer squares per side than the EP's (k divides
    them; D, λ and T_a cross by non-matching interpolation; a box also gets max(1, nz // k)
    cubes through its thickness). 1: the EP's mesh."""
    fibre: tuple[float, float] | tuple[float, float, float] | None = None
    """The solid's fibre axis f0 (normalised; e1 when not given): λ = abs(F f0) in the SAC,
    the direction of ``active = "fibre"`` and of the tissue's ``mef.d_fibre``."""
    z_faces: Literal["plane", "free"] = "plane"
    """A box mesh (3D slab): ``plane`` holds u_z = 0 on both z faces (the 2D plane-strain
    slab extruded), ``free`` leaves them traction-free."""

    @field_validator("loading")
    @classmethod
    def _known_loading(cls, v):
        if v != "custom" and v not in ld.PRESETS:
            raise ValueError(f"unknown loading; known: {', '.join(ld.PRESETS)}, custom")
        return v

    @model_validator(mode="after")
    def _buildable(self):
        slab_fields = {"loading", "amplitude", "law", "clamped", "displaced", "tractions"}
        if self.bcs is not None:
            given = sorted(slab_fields & self.model_fields_set)
            if given:
                raise ValueError(f"{given[0]} loads the slab's edges; with bcs (by region) "
                                 "leave it out")
            if not self.bcs:
                raise ValueError("bcs: give at least one boundary condition")
        if self.material != "mooney-rivlin":
            given = sorted({"c1", "c2", "trace"} & self.model_fields_set)
            if given:
                raise ValueError(f"{given[0]} is a Mooney–Rivlin parameter; the {self.material} "
                                 "material takes parameters")
        elif self.parameters:
            raise ValueError("parameters: Mooney–Rivlin takes c1 and c2")
        known = set(MATERIALS[self.material].__dataclass_fields__) - {"trace"}
        bad = sorted(set(self.parameters) - known)
        if bad:
            raise ValueError(f"parameters: {bad[0]!r} is not a {self.material} parameter; "
                             f"it has {', '.join(sorted(known))}")
        if self.transverse and self.active != "fibre":
            raise ValueError("transverse: a transverse part needs active = \"fibre\"")
        needed = getattr(MATERIALS[self.material], "fibres_needed", 0)
        if needed > 1 and not (self.fibres is not None and self.fibres.kind != "ellipsoid"):
            raise ValueError(f"fibres: the {self.material} material needs the fibre and sheet "
                             "directions, from a [mechanics.fibres] rule or file")
        try:
            self.build_loading()
            self.model()
        except ValueError as e:
            raise ValueError(str(e)) from None
        return self

    def build_loading(self) -> ld.Loading | None:
        """The slab's loading (None with ``bcs``)."""
        if self.bcs is not None:
            return None
        base = ld.Loading("custom") if self.loading == "custom" else ld.PRESETS[self.loading]
        changes = {}
        if self.amplitude is not None:
            changes["amplitude"] = self.amplitude
        if self.law is not None:
            changes["law"] = ld.TimeLaw(**self.law.model_dump())
        if self.clamped is not None:
            changes["clamped"] = tuple(self.clamped)
        if self.displaced is not None:
            changes["displaced"] = tuple(ld.Displaced(**d.model_dump()) for d in self.displaced)
        if self.tractions is not None:
            changes["tractions"] = tuple(ld.Traction(**t.model_dump()) for t in self.tractions)
        return base.with_(**changes) if changes else base

    def build_bcs(self) -> tuple | None:
        return None if self.bcs is None else tuple(b.build() for b in self.bcs)

    def fibre_field(self, mesh=None):
        """The solid's fibres (``mesh``: as :meth:`TissueConfig.fibre_field`)."""
        return None if self.fibres is None else self.fibres.build(mesh)

    def model(self) -> CardiacModel:
        if self.material == "mooney-rivlin":
            material = MooneyRivlin(self.c1, self.c2, self.trace)
        else:
            material = MATERIALS[self.material](**self.parameters)
        if self.kappa is None and getattr(material, "compressible", False):
            volumetric = Compressible()      # its own volumetric term, read on C
        else:
            volumetric = Incompressible() if self.kappa is None else Penalty(self.kappa)
        return CardiacModel(material, ActiveStress(self.active, self.transverse), volumetric)

    def newton(self) -> SolverPolicy:
        return SolverPolicy(rtol=self.rtol, max_it=self.max_it, linear=self.linear,
                            jacobian=self.jacobian, continuation=self.continuation,
                            max_cuts=self.max_cuts)


class MefConfig(_Section):
    """Mechano-electric feedback. ``case`` (A–D of the paper) sets d1 and gs unless they
    are given. D0 is ``diffusion.d0``. ``d2_rule``: table (D2 = d2, default +1e-5) |
    tenth (D2 = D1/10) | zero. ``on_indefinite``: error | record (sweeps)."""

    case: Literal[tuple(CASES)] | None = None
    """A case of the paper (A–D) that sets d1 and gs."""
    d1: float | None = None
    """SAD coefficient D1 of σ in D (replaces the case's)."""
    d2: float = 1e-5
    """SAD coefficient D2 of σ² in D (with ``d2_rule = table``)."""
    d2_rule: Literal[D2_RULES] = "table"
    """How D2 is chosen: ``table``, ``tenth`` (D1/10) or ``zero``."""
    pullback: Literal[PULLBACKS] = "exact"
    """How the stress enters D: ``exact`` or ``paper``."""
    d_fibre: PositiveFloat | None = None
    """Tissue diffusivity along the deformed fibre F f0 / abs(F f0), cm²/ms: the stress-free
    part of D becomes D0 I + (d_fibre − D0) f ⊗ f (not given: D0 I, the paper's)."""
    gs: NonNegFloat | None = None
    """SAC conductance G_s (replaces the case's)."""
    u_sac: Annotated[float, Field(allow_inf_nan=False)] = 0.4
    """SAC reversal potential u_sac."""
    k_ta: NonNegFloat = 9.58
    """Active tension gain k_Ta."""
    eps0: PositiveFloat = 0.1
    """Active tension rate ε0, 1/ms."""
    ta0: Annotated[float, Field(allow_inf_nan=False)] = 0.2
    """Initial active tension T_a(0)."""
    on_indefinite: Literal["error", "record"] = "error"
    """What an indefinite D does: ``error`` stops the run, ``record`` notes it (sweeps)."""
    potential_range: tuple[float, float] | None = None
    """(V_rest, V_peak) of the cell model's potential, which the SAC and T_a see as 0 and 1
    (the paper's scale); the SAC enters dV/dt scaled by V_peak − V_rest. Fenton–Karma: (0, 1)
    when not given; another ``ionic.model`` with [mechanics] needs it."""

    @field_validator("potential_range")
    @classmethod
    def _rest_below_peak(cls, v):
        if v is not None and not v[1] > v[0]:
            raise ValueError("must be [rest, peak] with rest < peak")
        return v

    def values(self) -> dict:
        base = CASES[self.case] if self.case else {"d1": 0.0, "gs": 0.0}
        return {"d1": base["d1"] if self.d1 is None else self.d1,
                "gs": base["gs"] if self.gs is None else self.gs}

    def sad(self, d0: float) -> StressAssistedDiffusion:
        return StressAssistedDiffusion.with_d2_rule(d0, self.values()["d1"], self.d2_rule,
                                                    self.d2, self.pullback, self.d_fibre)

    def sac(self) -> StretchActivatedCurrent:
        return StretchActivatedCurrent(self.values()["gs"], self.u_sac)

    def active_tension(self) -> ActiveTension:
        return ActiveTension(self.k_ta, self.eps0, initial=self.ta0)
