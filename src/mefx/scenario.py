"""Scenario files: TOML validated into typed, immutable objects.

Every field has the paper's value as its default, so a scenario states only what differs.
Unknown keys, wrong types and out-of-range values are rejected with a message that names
the field (``ScenarioError``), before anything is computed or written.

Reading and checking a scenario imports no dolfinx, PETSc or UFL: what it validates
against (geometries, materials, boundary conditions, the mechanics setup) are plain
descriptions, and the solvers are imported by the methods that build them (a test keeps it
so: tests/test_config_light.py).
"""

from __future__ import annotations

import re
import tomllib
from importlib import resources
from pathlib import Path
from typing import Annotated, Literal, Sequence, Union

import numpy as np
from pydantic import (BaseModel, ConfigDict, Discriminator, Field, PrivateAttr, Tag,
                      ValidationError, field_validator, model_validator)

from mefx import ionic, tissue
from mefx import loading as ld
from mefx.diffusion import D2_RULES, PULLBACKS, StressAssistedDiffusion
from mefx.errors import ScenarioError
from mefx import geometry as geo
from mefx.geometry import DIAGONALS, Slab
from mefx.geometry.fibres import ConstantFibres, FibreFile, RotatingFibres
from mefx.solid import (ACTIVE_KINDS as ACTIVE_TERMS, BC_KINDS, MATERIALS, TRACES, ActiveStress,
                        CardiacModel, Incompressible, MooneyRivlin, Penalty, SolverPolicy)
from mefx.mef import CASES, ActiveTension, StretchActivatedCurrent
from mefx.solver_options import CURRENTS, MASS_KINDS, PRECONDITIONERS, SOLVERS
from mefx import stimulus as stim

PositiveFloat = Annotated[float, Field(gt=0)]
NonNegFloat = Annotated[float, Field(ge=0)]


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, use_attribute_docstrings=True)


class SlabMesh(_Section):
    """The slab: ``length`` × ``height`` cm in ``n`` × ``ny`` squares (paper: 6.2 cm, 100²),
    triangles along ``diagonal`` or quadrilaterals (``cell``). The default ``kind``."""

    kind: Literal["slab"] = "slab"
    """``slab`` (the default mesh kind)."""
    length: PositiveFloat = 6.2
    """Side along x, cm (paper: 6.2)."""
    height: PositiveFloat | None = None
    """Side along y, cm; ``length`` when not given."""
    n: int = Field(100, ge=2)
    """Squares along x (paper: 100)."""
    ny: int | None = Field(None, ge=1)
    """Squares along y; ``n`` when not given."""
    diagonal: Literal[DIAGONALS] = "right"
    """How each square is cut into two triangles."""
    cell: Literal[geo.CELLS[2]] = "triangle"
    """``triangle`` or ``quadrilateral`` cells."""

    def slab(self) -> Slab:
        return Slab(self.length, self.height or self.length, self.n,
                    self.ny or self.n, self.diagonal, self.cell)

    def geometry(self) -> Slab:
        return self.slab()


class BoxMesh(_Section):
    """A 3D block (0, size) cm in cubes of side ``h`` (which must divide each side), as
    tetrahedra or hexahedra; its boundary planes are the regions x0, x1, y0, y1, z0, z1."""

    kind: Literal["box"]
    """``box``: a 3D block."""
    size: tuple[PositiveFloat, PositiveFloat, PositiveFloat]
    """Sides (x, y, z) of the block, cm."""
    h: PositiveFloat
    """Side of the cubes, cm; must divide each side."""
    cell: Literal[geo.CELLS[3]] = "tetrahedron"
    """``tetrahedron`` (six per cube) or ``hexahedron`` cells."""

    @model_validator(mode="after")
    def _divides(self):
        try:
            self.geometry()
        except ValueError as e:
            raise ValueError(str(e)) from None
        return self

    def geometry(self) -> geo.Block:
        return geo.Block.with_spacing(*self.size, self.h, self.cell)


class FileMesh(_Section):
    """A mesh file (``path``: gmsh .msh or XDMF, relative to the scenario file), its
    coordinates in ``unit``; XDMF tags from the grids ``cell_tags`` / ``facet_tags`` and
    regions named by ``cell_regions`` / ``facet_regions`` (name = tag value). A .msh file
    names its regions by its physical groups."""

    kind: Literal["file"]
    """``file``: a mesh read from disk."""
    path: str
    """The mesh file (.msh or .xdmf), relative to the scenario file."""
    unit: str = "cm"
    """Length unit of the file's coordinates (any pint length: mm, um, cm, m)."""
    mesh_name: str = "mesh"
    """Name of the mesh grid inside an XDMF file."""
    cell_tags: str | None = None
    """Name of the XDMF grid of cell tags, if any."""
    facet_tags: str | None = None
    """Name of the XDMF grid of facet tags, if any."""
    cell_regions: dict[str, int] = Field(default_factory=dict)
    """Region names for cell tag values (name = value)."""
    facet_regions: dict[str, int] = Field(default_factory=dict)
    """Region names for facet tag values (name = value)."""

    @model_validator(mode="after")
    def _readable(self):
        try:
            self.geometry()
        except geo.GeometryError as e:
            raise ValueError(str(e)) from None
        return self

    def geometry(self) -> geo.MeshFile:
        return geo.MeshFile(self.path, self.unit, self.mesh_name, self.cell_tags, self.facet_tags,
                            tuple(self.cell_regions.items()), tuple(self.facet_regions.items()))


class EllipsoidMesh(_Section):
    """The truncated ellipsoid of Land et al. 2015 (:class:`mefx.geometry.shapes.
    TruncatedEllipsoid`), in cm: the shell between the ellipsoids of semi-axes ``endo`` and
    ``epi`` (r_s, r_l), cut by the base plane z = ``base_z``, tetrahedra of size ``h``
    (gmsh). Regions: base, endo, epi (facets), wall (cells)."""

    kind: Literal["ellipsoid"]
    """``ellipsoid``: the truncated ellipsoid."""
    endo: tuple[PositiveFloat, PositiveFloat] = (0.7, 1.7)
    """Endocardial semi-axes (r_s, r_l), cm (Land: 7, 17 mm)."""
    epi: tuple[PositiveFloat, PositiveFloat] = (1.0, 2.0)
    """Epicardial semi-axes (r_s, r_l), cm (Land: 10, 20 mm)."""
    base_z: float = 0.5
    """The base plane z, cm (Land: 5 mm)."""
    h: PositiveFloat = 0.3
    """Cell size, cm."""

    @model_validator(mode="after")
    def _nested(self):
        if not (self.epi[0] > self.endo[0] and self.epi[1] > self.endo[1]):
            raise ValueError("epi must enclose endo: both semi-axes larger")
        if not -self.endo[1] < self.base_z < self.epi[1]:
            raise ValueError("base_z must cut the ellipsoids (between -endo[1] and epi[1])")
        return self

    def geometry(self):
        from mefx.geometry.shapes import TruncatedEllipsoid

        return TruncatedEllipsoid(tuple(self.endo), tuple(self.epi), self.base_z, self.h)


class LvEllipsoidMesh(_Section):
    """The left ventricle (:class:`mefx.geometry.ventricle.LeftVentricle`), in cm: the wall
    between the ellipsoids of semi-axes ``endo`` and ``epi`` (r_s, r_l), cut by the base plane
    z = ``base_z``, tetrahedra of size ``h`` (gmsh), straight (``order`` 1) or curved (2)
    cells. Regions: endocardium, epicardium, base (facets; also endo, epi), wall (cells).
    Its fibres: ``[mechanics.fibres]`` or ``[tissue.fibres]`` with ``kind = "helix"``."""

    kind: Literal["lv-ellipsoid"]
    """``lv-ellipsoid``: the left ventricle."""
    endo: tuple[float, float] = (0.7, 1.7)
    """Endocardial semi-axes (r_s, r_l), cm (Land et al. 2015: 7, 17 mm)."""
    epi: tuple[float, float] = (1.0, 2.0)
    """Epicardial semi-axes (r_s, r_l), cm, both larger than ``endo``'s (Land: 10, 20 mm)."""
    base_z: float = 0.5
    """The base plane z, cm, within ±endo[1] (Land: 5 mm)."""
    h: float = 0.25
    """Cell size, cm (> 0)."""
    order: int = 2
    """Geometry order of the cells: 1 (straight) or 2 (curved, the surfaces to O(h³))."""

    @model_validator(mode="after")
    def _sizes(self):
        try:
            self.geometry()
        except geo.GeometryError as e:                  # the ventricle's own rules, named as here
            raise ValueError(str(e).replace("ventricle.", "")) from None
        return self

    def geometry(self):
        from mefx.geometry.ventricle import LeftVentricle

        return LeftVentricle(tuple(self.endo), tuple(self.epi), self.base_z, self.h, self.order)


BOUNDARY_REGIONS = {"ellipsoid": ("base", "endo", "epi"),
                    "lv-ellipsoid": ("endocardium", "epicardium", "base", "endo", "epi")}
"""The facet regions of the meshes gmsh builds, where a boundary condition may act."""


def _mesh_kind(v) -> str:
    return v.get("kind", "slab") if isinstance(v, dict) else getattr(v, "kind", "slab")


MeshConfig = Annotated[Union[Annotated[SlabMesh, Tag("slab")], Annotated[BoxMesh, Tag("box")],
                             Annotated[FileMesh, Tag("file")],
                             Annotated[EllipsoidMesh, Tag("ellipsoid")],
                             Annotated[LvEllipsoidMesh, Tag("lv-ellipsoid")]],
                       Discriminator(_mesh_kind)]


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


class _StimulusBase(_Section):
    """``amplitude``: added to du/dt (the model's potential per ms), or with [tissue] a
    current per volume with its unit ("50000 uA/cm^3", divided by χ C_m)."""

    start: NonNegFloat = 0.0
    """Onset, ms."""
    duration: PositiveFloat = 2.0
    """Length of each pulse, ms."""
    amplitude: float | str = 2.0
    """Added to du/dt (potential per ms), or a current per volume with its unit (needs [tissue])."""
    period: PositiveFloat | None = None
    """Time between pulses of a train, ms."""
    count: int = Field(1, ge=1)
    """Number of pulses."""

    @model_validator(mode="after")
    def _train(self):
        if self.count > 1 and (self.period is None or self.period < self.duration):
            raise ValueError("a pacing train (count > 1) needs period >= duration")
        return self

    @field_validator("amplitude")
    @classmethod
    def _amplitude_unit(cls, v):
        if not isinstance(v, str) and v < 0:
            raise ValueError("Input should be greater than or equal to 0")
        if isinstance(v, str):
            try:
                tissue.quantity(v, "stimulus")
            except tissue.UnitError as e:
                raise ValueError(str(e)) from None
        return v

    def rate(self, t: tissue.Tissue | None) -> float:
        if not isinstance(self.amplitude, str):
            return float(self.amplitude)
        return t.stimulus_rate(tissue.quantity(self.amplitude, "stimulus"))

    def build(self, slab: Slab, t: tissue.Tissue | None = None) -> stim.Stimulus:
        return stim.Stimulus(self.region_for(slab), self.start, self.duration, self.rate(t),
                             self.period, self.count)


class StripStimulus(_StimulusBase):
    """A band along one edge; width in cm, or ``cells`` × h (S1: left edge, 3 cells)."""

    region: Literal["strip"]
    """``strip``: a band along one edge of the slab."""
    edge: Literal["left", "right", "bottom", "top"] = "left"
    """The edge the band lies along."""
    width: PositiveFloat | None = None
    """Width of the band, cm."""
    cells: int | None = Field(None, ge=0)
    """Width of the band in mesh cells (3 when neither width nor cells is given)."""

    def region_for(self, slab):
        width = self.width if self.width is not None else (3 if self.cells is None else self.cells) * slab.h
        return stim.strip(self.edge, width, slab.lx, slab.ly)


class QuadrantStimulus(_StimulusBase):
    """S2: a quarter of the slab (lower-left by default, docs: model, §Stimulation)."""

    region: Literal["quadrant"]
    """``quadrant``: a quarter of the slab."""
    quadrant: Literal["lower-left", "upper-left", "lower-right", "upper-right"] = "lower-left"
    """Which quarter."""

    def region_for(self, slab):
        return stim.quadrant(self.quadrant, slab.lx, slab.ly)


class BoxStimulus(_StimulusBase):
    """[x] × [y] (× [z] in 3D; all of z when not given), cm."""

    region: Literal["box"]
    """``box``: an axis-aligned box."""
    x: tuple[float, float]
    """[low, high] along x, cm."""
    y: tuple[float, float]
    """[low, high] along y, cm."""
    z: tuple[float, float] | None = None
    """[low, high] along z, cm (all of z when not given)."""

    @field_validator("x", "y", "z")
    @classmethod
    def _ordered(cls, v):
        if v is not None and v[0] > v[1]:
            raise ValueError("must be [low, high]")
        return v

    def region_for(self, slab):
        z = self.z if self.z is not None else (-float("inf"), float("inf"))
        return stim.Box(self.x[0], self.x[1], self.y[0], self.y[1], *z)


class BallStimulus(_StimulusBase):
    """‖X − centre‖ ≤ radius, cm (2D or 3D)."""

    region: Literal["ball"]
    """``ball``: a disc in 2D, a ball in 3D."""
    centre: tuple[float, float] | tuple[float, float, float]
    """Centre, cm (2 or 3 components)."""
    radius: PositiveFloat
    """Radius, cm."""

    def region_for(self, slab):
        return stim.Ball(tuple(self.centre), self.radius)


class TaggedStimulus(_StimulusBase):
    """The nodes of the geometry's region ``name`` (a physical group of a .msh file, a
    named XDMF tag value, a boundary plane of a box or the slab)."""

    region: Literal["tagged"]
    """``tagged``: a named region of the geometry."""
    name: str
    """The region's name."""

    def region_for(self, slab):
        return stim.Tagged(self.name)


class DiscStimulus(_StimulusBase):
    """A disc; ``centre`` defaults to the slab centre (point stimulation, radius ~0.1 cm)."""

    region: Literal["disc"]
    """``disc``: a disc on the slab."""
    centre: tuple[float, float] | None = None
    """Centre, cm; the slab centre when not given."""
    radius: PositiveFloat = 0.1
    """Radius, cm."""

    def region_for(self, slab):
        cx, cy = self.centre if self.centre is not None else slab.centre
        return stim.Disc(cx, cy, self.radius)


StimulusConfig = Annotated[
    Union[StripStimulus, QuadrantStimulus, BoxStimulus, DiscStimulus, BallStimulus,
          TaggedStimulus],
    Field(discriminator="region"),
]


class OutputConfig(_Section):
    """What a run writes besides summary.json, final.npz and the activation maps."""

    fields: bool | Literal["all"] | tuple[str, ...] | dict[str, PositiveFloat] = True
    """Fields for ParaView (VTX, ``fields.bp``): ``true`` writes the potential V (and with
    [mechanics] T_a, lambda, J, p and the eigenvalues of D; the displacement u is written
    beside them whatever is named) every ``field_interval``; ``"all"`` adds every state of
    the cell model; a list names the fields, by the names of ``docs/outputs.rst``
    (:mod:`mefx.io.names`); a table gives each named
    field its own interval in ms (``{ V = 1.0, Ca_i = 5.0 }``: fields sharing an interval
    share a file, ``fields.bp`` for ``field_interval``'s, ``fields-<interval>ms.bp`` for
    the others); ``false`` writes none. The mesh is written once (see ``mesh``)."""
    mesh: Literal["reference", "deformed"] = "reference"
    """With [mechanics]: ``reference`` writes the reference mesh once and the displacement
    u beside the fields (the deformed state x = X + u: ParaView's Warp By Vector on u,
    scale factor 1); ``deformed`` writes every frame on the moving mesh x = X + u (its
    geometry again in each frame: a larger file). Without mechanics the mesh is written
    once either way."""
    field_interval: PositiveFloat = 2.0
    """Time between field outputs, ms."""
    snapshots: tuple[NonNegFloat, ...] = ()
    """Times, ms, of PNG frames of the potential V (``frames/V_<t>ms.png``)."""
    isochrone_step: PositiveFloat = 10.0
    """Spacing of the isochrone lines of the activation map, ms."""
    checkpoint_interval: PositiveFloat | None = 100.0
    """Time between checkpoints for ``--resume``, ms (none: no checkpoints)."""

    @field_validator("fields")
    @classmethod
    def _named_once(cls, v):
        if isinstance(v, (tuple, dict)) and not v:
            raise ValueError("name at least one field, or give false for none")
        if isinstance(v, tuple) and len(set(v)) < len(v):
            raise ValueError("a field is named twice")
        from mefx.io.names import RENAMED

        for old in RENAMED.keys() & set(v if isinstance(v, (tuple, dict)) else ()):
            raise ValueError(f"{old!r} is now {RENAMED[old]!r} (the potential; u names the "
                             f"displacement, written with [mechanics] by itself)")
        return v

    def field_groups(self, default: tuple[str, ...], every: tuple[str, ...]) -> dict[float, tuple[str, ...]]:
        """Interval (ms) → the fields written at it; ``default`` is what ``true`` writes,
        ``every`` what ``"all"`` does."""
        f = self.fields
        if f is False:
            return {}
        if isinstance(f, dict):
            groups: dict[float, tuple[str, ...]] = {}
            for name, interval in f.items():
                groups[interval] = (*groups.get(interval, ()), name)
            return groups
        names = default if f is True else every if f == "all" else f
        return {self.field_interval: tuple(names)}


class EcgConfig(_Section):
    """The pseudo-ECG (:mod:`mefx.analysis.ecg`): φ(x₀) = 1/(4π σ_b) ∫ (−σ∇V)·(x₀ − x)/abs(x₀ − x)³
    dΩ with σ = χ C_m D, at named electrodes in an infinite bath around the tissue;
    ``ecg.csv`` (t_ms and a column per electrode, and the twelve leads when electrodes RA,
    LA, LL (and V1–V6) are named), ``ecg.png``, QRS and QT in the summary."""

    electrodes: dict[str, tuple[float, float] | tuple[float, float, float]]
    """Name → position, cm (names are yours; RA, LA, LL, V1–V6 also give the twelve leads).
    On the 2D slab a third component is the height above its plane z = 0. An electrode
    inside the tissue is refused."""
    sigma_b: str = "2 mS/cm"
    """Conductivity of the bath around the tissue, with its unit (0.2 S/m: a torso's order)."""
    frame: Literal["reference", "deformed"] = "reference"
    """With [mechanics]: the sources where the tissue was (``reference``) or where it is."""
    interval: PositiveFloat = 1.0
    """Time between samples, ms."""

    @field_validator("sigma_b", mode="before")
    @classmethod
    def _conductivity(cls, v):
        try:
            tissue.quantity(v, "sigma")
        except tissue.UnitError as e:
            raise ValueError(str(e)) from None
        return v

    @field_validator("electrodes")
    @classmethod
    def _some(cls, v):
        if not v:
            raise ValueError("name at least one electrode")
        return v

    def settings(self, chi_cm: float):
        from mefx.analysis.ecg import EcgSettings

        return EcgSettings({k: tuple(p) for k, p in self.electrodes.items()},
                           sigma_b=1e3 * tissue.quantity(self.sigma_b, "sigma"), chi_cm=chi_cm,
                           frame=self.frame, interval=self.interval)


class AnalysisConfig(_Section):
    """What a run measures. Thresholds are in the cell model's potential: 0.5 and 0.1 of
    the nondimensional Fenton–Karma u by default; for a model in mV say so (e.g. 0.0 for
    activation, as the Niederer benchmark does). ``spiral_tips``: track the tips (u = 0.5, ∂u/∂t = 0, docs: model, §Measurements)
    every ``tips_every`` steps from ``tips_from_ms`` on (tips.csv, tips.png).
    ``wavelength_at_ms``: the AP wavelength (u > ``wavelength_threshold`` on the centre
    line, docs: model, §Measurements) at that time, deformed and reference."""

    activation_threshold: float = 0.5
    """Potential at which a node counts as activated."""
    probe: tuple[float, float] | tuple[float, float, float] | None = None
    """Where the action potential is recorded, cm (default: the mesh centre)."""
    apd_threshold: float = 0.1
    """Potential that ends the action potential at the probe (APD)."""
    planar_cv: bool = True
    """Measure the planar conduction velocity (slab only)."""
    spiral_tips: bool = False
    """Track spiral-wave tips (tips.csv, tips.png)."""
    scroll_filaments: bool = False
    """Track scroll-wave filaments on a 3D mesh of tetrahedra (filaments.csv)."""
    tips_every: int = Field(10, ge=1)
    """Steps between tip (and filament) searches."""
    tips_from_ms: NonNegFloat = 0.0
    """Time the tip search starts, ms."""
    wavelength_at_ms: NonNegFloat | None = None
    """Time at which the AP wavelength is measured, ms."""
    wavelength_threshold: float = Field(0.1, gt=0, lt=1)
    """Potential above which a node is inside the action potential (wavelength)."""
    ecg: EcgConfig | None = None
    """The pseudo-ECG at named electrodes ([analysis.ecg])."""
    maps: bool = True
    """Activation, 90 % repolarisation, APD90 and fixed-threshold APD per node for a run
    with an output folder (maps.bp for ParaView, maps.npz, apd90.png, repolarisation.png)."""


class TimeLawConfig(_Section):
    """Load factor in time: constant | step | sin2 | rise, τ = t − t2 unless ``absolute``."""

    kind: Literal[ld.LAWS] = "constant"
    """Shape of the load factor in time."""
    t2: NonNegFloat = 250.0
    """Onset of the load, ms (the S2 time of the paper)."""
    period: PositiveFloat = 400.0
    """Period of ``sin2``, ms."""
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


class Scenario(_Section):
    name: str = "scenario"
    """A name for the run (in summary.json)."""
    description: str = ""
    """Free text."""
    mesh: MeshConfig = SlabMesh()
    """The geometry: ``slab``, ``box``, ``file``, ``ellipsoid`` or ``lv-ellipsoid``."""
    time: TimeConfig = TimeConfig()
    """Time step and duration."""
    ionic: IonicConfig = IonicConfig()
    """The cell model."""
    diffusion: DiffusionConfig = DiffusionConfig()
    """The diffusion tensor in nondimensional units (without [tissue])."""
    monodomain: MonodomainConfig = MonodomainConfig()
    """The monodomain solve."""
    stimulus: tuple[StimulusConfig, ...] = ()
    """The stimuli ([[stimulus]] tables, one per stimulus)."""
    output: OutputConfig = OutputConfig()
    """What a run writes."""
    analysis: AnalysisConfig = AnalysisConfig()
    """What a run measures."""
    mechanics: MechanicsConfig | None = None
    """The solid (absent: electrophysiology only)."""
    mef: MefConfig = MefConfig()
    """Mechano-electric feedback: SAD, SAC and active tension."""
    tissue: TissueConfig | None = None
    """Tissue in physical units (replaces [diffusion])."""
    _mechanics_setup: object = PrivateAttr(None)

    @model_validator(mode="after")
    def _isotropic_with_mechanics(self):
        if self.mechanics is not None and self.diffusion.tensor is not None:
            raise ValueError("diffusion.tensor cannot be combined with [mechanics]: stress-"
                             "assisted diffusion starts from an isotropic diffusion.d0")
        if self.tissue is not None:
            if self.diffusion.model_fields_set:
                raise ValueError("[tissue] gives the diffusion tensor: remove [diffusion]")
            if self.mechanics is not None:
                raise ValueError("[tissue] cannot be combined with [mechanics] yet: stress-"
                                 "assisted diffusion starts from an isotropic diffusion.d0")
        elif any(isinstance(s.amplitude, str) for s in self.stimulus):
            raise ValueError("a stimulus amplitude with a unit needs [tissue] (χ and C_m)")
        return self

    def diffusion_value(self):
        """D0 or the constant tensor of [diffusion] (cm²/ms), or the tissue's tensor on
        its fibres (built on the mesh)."""
        if self.tissue is not None:
            return tissue.FibreDiffusion(self.tissue.build(), self.tissue.fibre_field(self.mesh))
        return self.diffusion.value()

    @model_validator(mode="after")
    def _slab_stimuli(self):
        """Strips and quadrants are drawn on the slab, or on a box through all of z (the
        paper's protocol on a 3D slab); the solid runs on either, of simplices."""
        if self.mesh.kind == "slab":
            return self
        for k, s in enumerate(self.stimulus):
            if (self.mesh.kind != "box" and isinstance(s, (StripStimulus, QuadrantStimulus))) or (
                    isinstance(s, DiscStimulus) and s.centre is None):
                raise ValueError(f"stimulus[{k}]: a {s.region} is drawn on the slab; on a "
                                 f"{self.mesh.kind} mesh use box, ball or tagged")
        m = self.mechanics
        if m is not None and self.mesh.kind == "box" and self.mesh.cell != "tetrahedron":
            raise ValueError(f"[mechanics] runs on simplices: a box of tetrahedra, not of "
                             f"{self.mesh.cell}")
        if m is not None and self.mesh.kind not in ("slab", "box") and m.bcs is None:
            raise ValueError(f"mechanics.bcs: the {self.mesh.kind} mesh has no slab edges for a "
                             "loading; give the boundary conditions by region")
        regions = BOUNDARY_REGIONS.get(self.mesh.kind)
        if m is not None and m.bcs is not None and regions is not None:
            for k, bc in enumerate(m.bcs):
                if bc.region not in regions:
                    raise ValueError(f"mechanics.bcs[{k}].region: the {self.mesh.kind} has no "
                                     f"boundary region {bc.region!r}; it has {', '.join(regions)}")
        return self

    @model_validator(mode="after")
    def _helix_on_its_surfaces(self):
        if self.mesh.kind == "lv-ellipsoid":
            return self
        for where, section in (("mechanics", self.mechanics), ("tissue", self.tissue)):
            f = section.fibres if section is not None else None
            if f is not None and f.kind == "helix" and (f.endo is None or f.epi is None):
                raise ValueError(f"{where}.fibres: the helix rule takes its surfaces from an "
                                 f"lv-ellipsoid mesh; on a {self.mesh.kind} mesh give endo and epi")
        return self

    @model_validator(mode="after")
    def _potential_scale_known(self):
        if (self.mechanics is not None and self.ionic.model is not None
                and self.mef.potential_range is None):
            raise ValueError("mef.potential_range: the SAC and T_a are written for a potential "
                             "from 0 (rest) to 1 (peak); give [rest, peak] of "
                             f"{self.ionic.model!r}'s {self.ionic.potential!r}")
        return self

    def potential_range(self) -> tuple[float, float]:
        return self.mef.potential_range or (0.0, 1.0)

    def vectors(self) -> list[tuple[str, tuple[float, ...]]]:
        """Every point or direction the scenario gives, by field: each must have as many
        components as the mesh has dimensions."""
        out = []
        if self.mechanics is not None and self.mechanics.fibre is not None:
            out.append(("mechanics.fibre", self.mechanics.fibre))
        for k, bc in enumerate((self.mechanics.bcs or ()) if self.mechanics is not None else ()):
            for name in ("vector", "value"):
                v = getattr(bc, name)
                if isinstance(v, tuple):
                    out.append((f"mechanics.bcs[{k}].{name}", v))
        if self.tissue is not None and "fibre" in self.tissue.model_fields_set:
            out.append(("tissue.fibre", self.tissue.fibre))
        if self.analysis.probe is not None:
            out.append(("analysis.probe", self.analysis.probe))
        for k, s in enumerate(self.stimulus):
            if isinstance(s, BallStimulus):
                out.append((f"stimulus[{k}].centre", s.centre))
        return out

    def check_dimensions(self, dim: int, what: str) -> None:
        """Refuse a vector whose length is not the mesh's dimension ``dim`` (``what``:
        the mesh, for the message)."""
        for name, v in self.vectors():
            if len(v) != dim:
                raise ValueError(f"{name}: {len(v)} components on {what} ({dim}D); give {dim}")
        for k, s in enumerate(self.stimulus):
            if isinstance(s, BoxStimulus) and s.z is not None and dim == 2:
                raise ValueError(f"stimulus[{k}].z: the mesh is 2D; leave z out")

    @model_validator(mode="after")
    def _vectors_fit_the_mesh(self):
        dim = {"slab": 2, "box": 3}.get(self.mesh.kind)
        if dim is not None:          # a mesh file's dimension is known once it is read
            self.check_dimensions(dim, f"a {self.mesh.kind} mesh")
        f = self.mechanics.fibre if self.mechanics is not None else None
        if f is not None and not any(f):
            raise ValueError("mechanics.fibre: the zero vector has no direction")
        return self

    @model_validator(mode="after")
    def _tensor_fits_the_mesh(self):
        t = self.diffusion.tensor
        dim = {"slab": 2, "box": 3}.get(self.mesh.kind)
        if t is not None and dim is not None and len(t) != dim:
            raise ValueError(f"diffusion.tensor: a {len(t)}×{len(t)} tensor on a {dim}D "
                             f"{self.mesh.kind} mesh; give {dim}×{dim}")
        return self

    @model_validator(mode="after")
    def _coarsening_divides(self):
        k = self.mechanics.solid_coarsening if self.mechanics is not None else 1
        if k > 1 and self.mesh.kind in ("slab", "box"):
            g = self.mesh.geometry()
            nx, ny = g.nx, g.ny
            if nx % k or ny % k:
                raise ValueError(f"mechanics.solid_coarsening: {k} must divide the slab's "
                                 f"{nx} × {ny} squares")
        return self

    @model_validator(mode="after")
    def _filaments_in_3d(self):
        mesh = self.mesh
        if self.analysis.scroll_filaments and (mesh.kind == "slab" or (
                mesh.kind == "box" and mesh.cell != "tetrahedron")):
            raise ValueError("analysis.scroll_filaments: filaments need a 3D mesh of tetrahedra "
                             "(a box of tetrahedra or a mesh file)")
        return self

    @model_validator(mode="after")
    def _mechanics_builds(self):
        """The solid's setup is built here, once, and the run uses it: its rules (those of
        :class:`mefx.feedback.MechanicsSetup` and of what it holds: the scheme against the
        active term, one fibre source, a held boundary under a fibre stress) refuse the
        scenario before anything is built, named by the field they concern."""
        if self.mechanics is None:
            return self
        try:
            self._mechanics_setup = self._build_mechanics()
        except ValueError as e:
            raise ValueError(_named(str(e), _SETUP_FIELDS, "mechanics")) from None
        return self

    def _build_mechanics(self):
        from mefx.feedback_setup import LoadPathSettings, MechanicsSetup

        m = self.mechanics
        mef = self.mef
        return MechanicsSetup(m.build_loading(), m.model(), m.newton(), mef.sad(self.diffusion.d0),
                              mef.sac(), mef.active_tension(), mef.on_indefinite, m.scheme,
                              LoadPathSettings(**m.load_path.model_dump()), m.solid_coarsening,
                              m.z_faces, m.fibre, self.potential_range(),
                              bcs=m.build_bcs(), fibres=m.fibre_field(self.mesh))

    def mechanics_setup(self):
        """The :class:`mefx.feedback.MechanicsSetup` of [mechanics] and [mef] (None without a
        solid): the one validation built."""
        return self._mechanics_setup

    def stimuli(self) -> tuple[stim.Stimulus, ...]:
        slab = self.mesh.geometry() if self.mesh.kind in ("slab", "box") else None
        t = self.tissue.build() if self.tissue is not None else None
        return tuple(s.build(slab, t) for s in self.stimulus)


_SETUP_FIELDS = (("load-path scheme", "mechanics.scheme", "; use scheme = literal or auto"),
                 ("fibre axis or a fibre field", "mechanics.fibres",
                  " (mechanics.fibre or [mechanics.fibres])"),
                 ("hold no boundary", "mechanics.bcs", ""),
                 ("different time laws", "mechanics.bcs", ""))
"""The field a MechanicsSetup refusal concerns (by the words that say it) and a hint."""


def _named(message: str, fields, section: str) -> str:
    for words, field, hint in fields:
        if words in message:
            return f"{field}: {message}{hint}"
    return f"{section}: {message}"


def _location(loc) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif (part in _STIMULI and out.startswith("stimulus") or part in _MESHES and out == "mesh"
              or part in _FIBRES and out.endswith(".fibres")):
            continue  # the union tag pydantic inserts; the user never wrote it
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)"


_STIMULI = {"strip": StripStimulus, "quadrant": QuadrantStimulus, "box": BoxStimulus,
            "disc": DiscStimulus, "ball": BallStimulus, "tagged": TaggedStimulus}
_FIBRES = ("rule", "file", "ellipsoid", "helix")
_MESHES = {"slab": SlabMesh, "box": BoxMesh, "file": FileMesh, "ellipsoid": EllipsoidMesh,
           "lv-ellipsoid": LvEllipsoidMesh}


def _section_at(loc) -> type[BaseModel] | None:
    """The model class that holds the last element of a pydantic error location."""
    cls: type[BaseModel] | None = Scenario
    prev = None
    for part in loc[:-1]:
        after, prev = prev, part
        if isinstance(part, int):
            continue
        if after == "mesh" and part in _MESHES:
            cls = _MESHES[part]
            continue
        if part in _STIMULI:
            cls = _STIMULI[part]
            continue
        info = cls.model_fields.get(part) if cls else None
        ann = info.annotation if info else None
        cls = ann if isinstance(ann, type) and issubclass(ann, BaseModel) else None
    return cls


def _message(err) -> str:
    kind, where = err["type"], _location(err["loc"])
    if kind == "extra_forbidden":
        cls = _section_at(err["loc"])
        allowed = f"; allowed: {', '.join(cls.model_fields)}" if cls else ""
        return f"{where}: unknown field{allowed}"
    msg = err["msg"].removeprefix("Value error, ")
    if kind == "union_tag_invalid":
        msg = ("kind must be one of " + ", ".join(f"'{k}'" for k in _MESHES) if where == "mesh" else
               "region must be one of " + ", ".join(f"'{k}'" for k in _STIMULI))
    if "input" in err and kind not in ("missing",) and not isinstance(err["input"], dict):
        msg += f" (got {err['input']!r})"
    if where == "(top level)" and re.match(r"[\w.\[\]]+: ", msg):
        return msg                    # a rule across sections names its own field
    return f"{where}: {msg}"


def from_dict(data: dict, source: str = "scenario") -> Scenario:
    try:
        return Scenario.model_validate(data)
    except ValidationError as e:
        raise ScenarioError("\n".join(f"{source}: {_message(err)}" for err in e.errors())) from None


def load(path: str | Path, overrides: Sequence[str] = ()) -> Scenario:
    """The scenario of a TOML file, with ``overrides`` (``section.key=value`` lines, see
    :mod:`mefx.overrides`) applied to it before it is validated. A beat file (``kind =
    "beat"``, :mod:`mefx.beat.config`) gives a :class:`mefx.beat.problem.BeatProblem`,
    which the runner runs as it runs a scenario."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise ScenarioError(f"{path}: cannot read ({e.strerror})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{path}: invalid TOML: {e}") from None
    from mefx.beat.config import is_beat_scenario

    if is_beat_scenario(data):                  # a beat: the ventricle's coupling runs it
        from mefx.beat import config
        from mefx.beat.problem import BeatProblem

        return BeatProblem(config.load(path, overrides), str(path))
    if overrides:
        from mefx.overrides import apply_overrides

        data = apply_overrides(data, overrides)
    for section, key in (("ionic", "model"), ("mesh", "path")):
        value = data.get(section, {}).get(key) if isinstance(data.get(section), dict) else None
        if isinstance(value, str) and (path.parent / value).is_file():
            data[section][key] = str((path.parent / value).resolve())
    fibres = data.get("tissue", {}).get("fibres") if isinstance(data.get("tissue"), dict) else None
    if isinstance(fibres, dict) and isinstance(fibres.get("path"), str) \
            and (path.parent / fibres["path"]).is_file():
        fibres["path"] = str((path.parent / fibres["path"]).resolve())
    return from_dict(data, str(path))


def builtin(name: str = "demo") -> Scenario:
    """A scenario shipped with mefx (``mefx demo`` runs ``demo``)."""
    text = resources.files("mefx").joinpath("scenarios", f"{name}.toml").read_text()
    return from_dict(tomllib.loads(text), f"<built-in {name}>")


def builtin_text(name: str = "demo") -> str:
    return resources.files("mefx").joinpath("scenarios", f"{name}.toml").read_text()
