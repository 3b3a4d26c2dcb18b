"""The electrophysiology's sections: ``[time]``, ``[ionic]`` (the cell model),
``[diffusion]``, ``[tissue]`` (physical units) and its fibres, ``[monodomain]``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal, Union

import numpy as np
from pydantic import Field, field_validator, model_validator

from mefx import geometry as geo
from mefx import ionic, tissue
from mefx.geometry.fibres import ConstantFibres, FibreFile, RotatingFibres
from mefx.scenario._base import PositiveFloat, _Section
from mefx.solver_options import CURRENTS, MASS_KINDS, PRECONDITIONERS, SOLVERS


class TimeConfig(_Section):
    dt: PositiveFloat = 0.1
    """Time step, ms."""
    duration: PositiveFloat = 500.0
    """Simulated time, ms."""


class IonicConfig(_Section):
    """The cell model. Default: a named Fenton–Karma parameter set (``preset``, any field
    changed in ``overrides``) on the hand-written kernel. Or ``model``: a gotranx ``.ode``
    file (a path, relative to the scenario file, or a built-in name such as
    ``fenton-karma``) compiled into one kernel, with ``potential`` the state that
    diffuses, ``parameters`` replacing the file's values and ``rush_larsen`` the states
    advanced by Rush–Larsen ("auto": those whose derivative is linear in themselves; []:
    forward Euler for all). ``current``: where the ionic current enters the diffusion
    solve, ``nodal`` or at the ``quadrature`` points (:mod:`mefx.ionic_current`)."""

    preset: Literal[tuple(ionic.PRESETS)] = "paper"
    """Named Fenton–Karma parameter set."""
    overrides: dict[str, float] = Field(default_factory=dict)
    """Fenton–Karma parameters changed from the preset (name = value)."""
    model: str | None = None
    """A gotranx ``.ode`` or CellML file, or a built-in model name; replaces the Fenton–Karma kernel."""
    potential: str = "V"
    """The state of ``model`` that diffuses (the membrane potential)."""
    parameters: dict[str, float] = Field(default_factory=dict)
    """Parameters of ``model`` replaced (name = value)."""
    rush_larsen: Literal["auto"] | tuple[str, ...] = "auto"
    """States advanced by Rush–Larsen: ``auto`` or a list of names ([] for forward Euler)."""
    current: Literal[CURRENTS] = "nodal"
    """Where the ionic current enters the diffusion solve: ``nodal`` or ``quadrature``."""
    v_table: tuple[float, float, float] | None = None
    """``model`` through lookup tables over the potential, ``[V_low, V_high, ΔV]`` in its unit
    (the rates, gate updates and current factors of V alone, interpolated linearly; exact
    outside the range); none: exact evaluation. TP06 at [-100, 80, 0.05] mV: an AP within
    5e-4 mV of the exact one (:mod:`mefx.cells.fast`)."""

    @model_validator(mode="after")
    def _one_kind(self):
        if self.model is None:
            if self.v_table is not None:
                raise ValueError("v_table needs a model (a .ode file); the Fenton-Karma kernel "
                                 "is exact")
            return self
        if self.overrides or "preset" in self.model_fields_set:
            raise ValueError("give either model (a .ode file) or preset/overrides (Fenton-Karma), "
                             "not both")
        from mefx.cells.ode import CellModelError, OdeModel

        try:
            OdeModel.load(self.model, self.potential, self.parameters, self.rush_larsen,
                          self.v_table)
        except CellModelError as e:
            raise ValueError(str(e)) from None
        return self

    @field_validator("overrides")
    @classmethod
    def _known(cls, v):
        known = set(ionic.FentonKarma.__dataclass_fields__)
        bad = sorted(set(v) - known)
        if bad:
            raise ValueError(f"unknown Fenton-Karma parameter(s) {bad}; allowed: {sorted(known)}")
        return v

    def cell_model(self):
        if self.model is not None:
            from mefx.cells.ode import OdeModel

            return OdeModel.load(self.model, self.potential, self.parameters, self.rush_larsen,
                                 self.v_table)
        return ionic.preset(self.preset).with_(**self.overrides)


class DiffusionConfig(_Section):
    """Isotropic ``d0`` (cm²/ms), or a constant symmetric positive-definite ``tensor``."""

    d0: PositiveFloat = 1e-3
    """Isotropic diffusivity D0, cm²/ms (paper: 1e-3)."""
    tensor: (tuple[tuple[float, float], tuple[float, float]]
             | tuple[tuple[float, float, float], tuple[float, float, float],
                     tuple[float, float, float]] | None) = None
    """A constant symmetric positive-definite diffusion tensor, 2×2 (the slab) or 3×3 (a 3D
    mesh), cm²/ms (replaces d0)."""

    @field_validator("tensor")
    @classmethod
    def _spd(cls, t):
        if t is None:
            return t
        T = np.asarray(t, dtype=float)
        if np.abs(T - T.T).max() > 1e-14 * max(np.abs(T).max(), 1e-300):
            raise ValueError("must be symmetric")
        if not np.linalg.eigvalsh(T).min() > 0:
            raise ValueError("must be positive definite")
        return t

    def value(self):
        return [list(r) for r in self.tensor] if self.tensor is not None else self.d0


class FibreRuleConfig(_Section):
    """The fibre angle turning linearly through the thickness along ``axis`` from
    ``angle_deg[0]`` at ``bounds[0]`` to ``angle_deg[1]`` at ``bounds[1]`` cm
    (:class:`mefx.geometry.fibres.RotatingFibres`)."""

    kind: Literal["rule"]
    """``rule``: the fibre angle turns linearly through the wall."""
    axis: Literal["x", "y", "z"] = "z"
    """Axis across the wall."""
    bounds: tuple[float, float]
    """Positions of the two walls along ``axis``, cm."""
    angle_deg: tuple[float, float] = (60.0, -60.0)
    """Fibre angle at the two walls, degrees, in the plane across ``axis``: measured from the
    first of the other two axes towards the second (x → y for axis z, y → z for axis x,
    x → z for axis y)."""

    @model_validator(mode="after")
    def _ordered(self):
        if not self.bounds[1] > self.bounds[0]:
            raise ValueError("bounds must be [low, high]")
        return self

    def build(self, mesh=None):
        return RotatingFibres(self.axis, self.bounds, self.angle_deg)


class FibreFileConfig(_Section):
    """Fibre vectors at points from an ``.npz`` (``points``, ``f0``, optionally ``s0``,
    ``n0``; :class:`mefx.geometry.fibres.FibreFile`), points in ``unit``."""

    kind: Literal["file"]
    """``file``: fibre vectors read from an ``.npz``."""
    path: str
    """The ``.npz`` file (points, f0, optionally s0, n0), relative to the scenario file."""
    unit: str = "cm"
    """Length unit of the file's points."""
    tolerance: PositiveFloat = 1e-6
    """Largest distance, cm, between a mesh node and its point in the file."""

    @model_validator(mode="after")
    def _exists(self):
        if not Path(self.path).is_file():
            raise ValueError(f"no such file {self.path}")
        try:
            geo.meshfile.length_in_cm(self.unit)
        except geo.GeometryError as e:
            raise ValueError(str(e)) from None
        return self

    def build(self, mesh=None):
        return FibreFile(self.path, geo.meshfile.length_in_cm(self.unit), self.tolerance)


class EllipsoidFibreConfig(_Section):
    """The fibre rule of Land et al. 2015, problem 3 (:class:`mefx.geometry.fibres.
    EllipsoidFibres`): on the family of ellipsoids through the wall, the angle α from
    ``angle_deg[0]`` (endocardium) to ``angle_deg[1]`` (epicardium) between the
    circumferential and the longitudinal direction."""

    kind: Literal["ellipsoid"]
    """``ellipsoid``: the Land benchmark's rule."""
    endo: tuple[PositiveFloat, PositiveFloat] = (0.7, 1.7)
    """Endocardial semi-axes (r_s, r_l), cm, as the mesh's."""
    thickness: PositiveFloat = 0.3
    """Wall thickness, cm (epi minus endo semi-axes)."""
    angle_deg: tuple[float, float] = (90.0, -90.0)
    """Fibre angle at the endocardium and the epicardium, degrees."""

    def build(self, mesh=None):
        from mefx.geometry.fibres import EllipsoidFibres

        return EllipsoidFibres(tuple(self.endo), self.thickness, tuple(self.angle_deg))


class HelixFibreConfig(_Section):
    """The ventricle's helix rule (:class:`mefx.geometry.ventricle.HelixFibres`): on the
    family of ellipsoids through the wall, f0 = cos α e_c + sin α e_l with the helix angle α
    turning linearly from ``helix_deg[0]`` at the endocardium to ``helix_deg[1]`` at the
    epicardium (e_c circumferential, e_l towards the base); the sheet s0 transmural."""

    kind: Literal["helix"]
    """``helix``: the ventricle's rule-based fibres."""
    helix_deg: tuple[float, float] = (60.0, -60.0)
    """Helix angle at the endocardium and the epicardium, degrees, each within ±180."""
    endo: tuple[PositiveFloat, PositiveFloat] | None = None
    """Endocardial semi-axes (r_s, r_l), cm; the mesh's on an ``lv-ellipsoid`` mesh."""
    epi: tuple[PositiveFloat, PositiveFloat] | None = None
    """Epicardial semi-axes (r_s, r_l), cm; the mesh's on an ``lv-ellipsoid`` mesh."""

    @model_validator(mode="after")
    def _angles(self):
        try:
            self.build()
        except geo.GeometryError as e:
            raise ValueError(str(e).replace("fibres.", "")) from None
        return self

    def build(self, mesh=None):
        """The rule, its surfaces those of ``mesh`` (an :class:`LvEllipsoidMesh`) where not
        given."""
        from mefx.geometry.ventricle import HelixFibres

        endo = self.endo or (mesh.endo if mesh is not None else HelixFibres.endo)
        epi = self.epi or (mesh.epi if mesh is not None else HelixFibres.epi)
        return HelixFibres(tuple(endo), tuple(epi), tuple(self.helix_deg))


FibreConfig = Annotated[Union[FibreRuleConfig, FibreFileConfig, EllipsoidFibreConfig,
                              HelixFibreConfig], Field(discriminator="kind")]


class TissueConfig(_Section):
    """Tissue in physical units (see :mod:`mefx.tissue`): ``chi`` and ``cm``, and either the
    monodomain ``sigma_l``, ``sigma_t`` or the pairs ``sigma_il``/``sigma_el`` and
    ``sigma_it``/``sigma_et`` (harmonic mean per direction); each a string with its unit
    ("0.17 S/m", "1400 /cm", "1 uF/cm^2"). ``fibre``: the fibre direction. It replaces
    [diffusion]: D = σ/(χ C_m), and a stimulus ``amplitude`` may then be a current per
    volume ("50000 uA/cm^3")."""

    chi: str = "1400 /cm"
    """Membrane surface-to-volume ratio χ, with its unit."""
    cm: str = "1 uF/cm^2"
    """Membrane capacitance C_m per area, with its unit."""
    sigma_l: str | None = None
    """Monodomain conductivity along the fibres, with its unit."""
    sigma_t: str | None = None
    """Monodomain conductivity across the fibres, with its unit."""
    sigma_il: str | None = None
    """Intracellular conductivity along the fibres (with ``sigma_el``: harmonic mean)."""
    sigma_el: str | None = None
    """Extracellular conductivity along the fibres."""
    sigma_it: str | None = None
    """Intracellular conductivity across the fibres."""
    sigma_et: str | None = None
    """Extracellular conductivity across the fibres."""
    sigma_n: str | None = None
    """Conductivity across the sheets (needs [tissue.fibres] with sheets)."""
    fibre: tuple[float, float] | tuple[float, float, float] = (1.0, 0.0)
    """A constant fibre direction (2 or 3 components; normalised)."""
    fibres: Annotated[Union[FibreRuleConfig, FibreFileConfig, HelixFibreConfig],
                      Field(discriminator="kind")] | None = None
    """A fibre field: a ``rule``, a ``file`` or the ventricle's ``helix`` (replaces ``fibre``)."""

    @field_validator("chi", "cm", "sigma_l", "sigma_t", "sigma_il", "sigma_el", "sigma_it",
                     "sigma_et", "sigma_n", mode="before")
    @classmethod
    def _has_unit(cls, v, info):
        if v is None:
            return v
        kind = info.field_name if info.field_name in ("chi", "cm") else "sigma"
        try:
            tissue.quantity(v, kind)
        except tissue.UnitError as e:
            raise ValueError(str(e)) from None
        return v

    @model_validator(mode="after")
    def _one_way(self):
        mono = (self.sigma_l, self.sigma_t)
        pairs = (self.sigma_il, self.sigma_el, self.sigma_it, self.sigma_et)
        if any(v is not None for v in mono) and any(v is not None for v in pairs):
            raise ValueError("give sigma_l/sigma_t or the intra/extracellular pairs, not both")
        if any(v is not None for v in pairs) and not all(v is not None for v in pairs):
            raise ValueError("the pairs need all of sigma_il, sigma_el, sigma_it, sigma_et")
        if any(v is not None for v in mono) and not all(v is not None for v in mono):
            raise ValueError("give both sigma_l and sigma_t")
        if not any(v is not None for v in (*mono, *pairs)):
            raise ValueError("give the conductivities: sigma_l and sigma_t, or sigma_il, "
                             "sigma_el, sigma_it, sigma_et")
        if not sum(c * c for c in self.fibre) > 0:
            raise ValueError("fibre must not be zero")
        if self.fibres is not None and "fibre" in self.model_fields_set:
            raise ValueError("give fibre (a constant direction) or [tissue.fibres], not both")
        if self.sigma_n is not None and self.fibres is None:
            raise ValueError("sigma_n (across the sheets) needs [tissue.fibres] with sheets")
        return self

    def fibre_field(self, mesh=None):
        """The fibres (``mesh``: the scenario's mesh section, whose surfaces a ``helix`` rule
        takes where it gives none)."""
        if self.fibres is None:
            return ConstantFibres(tuple(self.fibre))
        return self.fibres.build(mesh)

    def build(self) -> tissue.Tissue:
        q = tissue.quantity
        if self.sigma_l is not None:
            sl, st = q(self.sigma_l, "sigma"), q(self.sigma_t, "sigma")
        else:
            sl = tissue.harmonic(q(self.sigma_il, "sigma"), q(self.sigma_el, "sigma"))
            st = tissue.harmonic(q(self.sigma_it, "sigma"), q(self.sigma_et, "sigma"))
        sn = q(self.sigma_n, "sigma") if self.sigma_n is not None else None
        return tissue.Tissue(q(self.chi, "chi"), q(self.cm, "cm"), sl, st, tuple(self.fibre), sn)


class MonodomainConfig(_Section):
    """The EP solve: ``mass`` consistent | lumped; ``solver`` cg | lu (MUMPS); CG's
    ``rtol`` and ``preconditioner`` jacobi | icc (see :class:`mefx.monodomain.LinearSolver`)."""

    mass: Literal[MASS_KINDS] = "consistent"
    """``consistent`` or ``lumped`` mass matrix."""
    solver: Literal[SOLVERS] = "cg"
    """Linear solver of each step: ``cg`` or ``lu`` (MUMPS)."""
    rtol: float = Field(1e-10, gt=0, lt=1)
    """Relative tolerance of CG."""
    preconditioner: Literal[PRECONDITIONERS] = "jacobi"
    """Preconditioner of CG: ``jacobi`` or ``icc``."""

    def linear_solver(self):
        from mefx.monodomain import LinearSolver

        return LinearSolver(self.solver, self.rtol, preconditioner=self.preconditioner)
