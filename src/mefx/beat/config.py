"""Beat scenario files: one beating left ventricle (:class:`mefx.beat.BeatSetup`) written as
TOML and validated before anything is built or computed.

A beat file says ``kind = "beat"`` at its top (:func:`is_beat_scenario`; a slab scenario
has no top-level ``kind``), then the tables below, each optional: every default is
:class:`~mefx.beat.BeatSetup`'s own, so an empty beat file is ``BeatSetup()``. Units: ms,
cm, kPa, mL (resistances kPa·ms/mL, compliances mL/kPa). Bad input is refused with one
line naming the key (``time.duration``, ``circulation.R_c``, ``cavity[0].region``).

``[sizes.NAME]`` tables hold overrides, as TOML tables of the same keys (``[sizes.quick]``
with ``mesh.h = 0.4``): :func:`load` with ``size="quick"`` merges that table over the file,
then applies the ``--set`` overrides (:mod:`mefx.overrides`), so a ``--set`` wins. Every
size is validated with the file. ``[output]`` (but for ``progress_every_ms``) and
``[analysis]`` are kept as written for the run that writes the outputs; nothing here
reads them.

Nothing of dolfinx or PETSc is imported by this module: :meth:`BeatScenario.setup`
imports the beat (and the mesh's code) when it builds the :class:`~mefx.beat.BeatSetup`.
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal, Sequence, Union

from pydantic import (BaseModel, ConfigDict, Discriminator, Field, Tag, ValidationError,
                      field_validator, model_validator)

from mefx.beat.mesh_file import BeatMeshFile, check_file_beat, local_paths
from mefx.circulation import MMHG, Circulation, Windkessel
from mefx.tissue import Tissue, UnitError, quantity

# mirrored from mefx.beat.loop (which imports dolfinx); tests/test_beat_config.py pins them
FEEDBACKS = ("none", "geometric", "sad", "sac", "sad+sac")
SUPPORTS = ("fixed-base", "springs")
EXCITATIONS = ("endocardium", "wall-apex-to-base")
COUPLINGS = ("monolithic", "secant")
TP06 = "tentusscher-panfilov-2006-epi"
FACET_REGIONS = ("endocardium", "epicardium", "base", "endo", "epi")
"""The facet regions of the ``lv-ellipsoid`` mesh (mefx.scenario.BOUNDARY_REGIONS)."""
CAVITY_REGIONS = ("endocardium", "endo")
"""The facet regions a cavity of the beat may be: the beat loads the endocardium and
closes its volume with the base plane."""
BIV_FACET_REGIONS = ("lv_endocardium", "rv_endocardium", "epicardium", "base")
"""The facet regions of the ``biventricle`` mesh (mefx.geometry.biventricle.FACETS)."""
BIV_CAVITIES = {"lv": "lv_endocardium", "rv": "rv_endocardium"}
"""The biventricle's cavities: compartment → the facet region that bounds it
(mefx.geometry.biventricle.CAVITIES)."""

PositiveFloat = Annotated[float, Field(gt=0)]
NonNegFloat = Annotated[float, Field(ge=0)]

_WK, _CIRC, _TISSUE = Windkessel(), Circulation(), Tissue()


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, use_attribute_docstrings=True)


class BeatMesh(_Section):
    """The left ventricle (:class:`mefx.geometry.ventricle.LeftVentricle`), cm: the wall
    between the ellipsoids of semi-axes ``endo`` and ``epi`` (short r_s, long r_l), cut by
    the base plane z = ``base_z``, tetrahedra of size ``h`` (gmsh), straight (``order`` 1)
    or curved (2) cells, the fibres by the helix rule of ``helix_deg``. Facet regions:
    endocardium, epicardium, base (also endo, epi). The keys of the scenario's
    ``lv-ellipsoid`` mesh, with ``helix_deg`` (which a slab scenario gives in
    ``[tissue.fibres]``) here, and ``h`` 0.3 cm by default (the beat's)."""

    kind: Literal["lv-ellipsoid"] = "lv-ellipsoid"
    """``lv-ellipsoid``: the left ventricle (the only mesh of a beat)."""
    endo: tuple[float, float] = (0.7, 1.7)
    """Endocardial semi-axes (r_s, r_l), cm (Land et al. 2015: 7, 17 mm)."""
    epi: tuple[float, float] = (1.0, 2.0)
    """Epicardial semi-axes (r_s, r_l), cm, both larger than ``endo``'s (Land: 10, 20 mm)."""
    base_z: float = 0.5
    """The base plane z, cm, strictly within ±endo[1] (Land: 5 mm)."""
    h: PositiveFloat = 0.3
    """Cell size, cm, smaller than epi[0]."""
    order: Literal[1, 2] = 2
    """Geometry order of the cells: 1 (straight) or 2 (curved)."""
    helix_deg: tuple[float, float] = (60.0, -60.0)
    """The fibres' helix angle at the endocardium and at the epicardium, degrees (±180)."""

    @model_validator(mode="after")
    def _shape(self):
        # LeftVentricle's own rules (mefx.geometry.ventricle imports dolfinx), named as here
        for name in ("endo", "epi"):
            if not all(math.isfinite(a) and a > 0 for a in getattr(self, name)):
                raise ValueError(f"{name} must be two positive semi-axes (cm), got "
                                 f"{list(getattr(self, name))}")
        if not (self.epi[0] > self.endo[0] and self.epi[1] > self.endo[1]):
            raise ValueError(f"epi {list(self.epi)} must enclose endo {list(self.endo)} "
                             "(a wall thicker than 0 at the equator and at the apex)")
        if not (math.isfinite(self.base_z) and -self.endo[1] < self.base_z < self.endo[1]):
            raise ValueError(f"base_z ({self.base_z:g} cm) must cut the cavity: strictly "
                             f"between its apex and top, ±{self.endo[1]:g} cm")
        if not self.h < self.epi[0]:
            raise ValueError(f"h ({self.h:g} cm) must be smaller than the ventricle: its short "
                             f"epicardial semi-axis is {self.epi[0]:g} cm")
        for k, a in enumerate(self.helix_deg):
            if not (math.isfinite(a) and -180 <= a <= 180):
                raise ValueError(f"helix_deg[{k}] must be an angle within ±180°, got {a!r}")
        return self

    def geometry(self):
        from mefx.geometry.ventricle import LeftVentricle

        return LeftVentricle(tuple(self.endo), tuple(self.epi), self.base_z, self.h,
                             self.order, tuple(self.helix_deg))

    def cavity_volume(self) -> float:
        """The closed-form volume (mL) of the cavity below the base (LeftVentricle's)."""
        rs, rl = self.endo
        zb = self.base_z
        return math.pi * rs ** 2 * ((zb + rl) - (zb ** 3 + rl ** 3) / (3 * rl ** 2))


class BiventricleMesh(_Section):
    """The biventricle (:class:`mefx.geometry.biventricle.Biventricle`), cm: the left
    ventricle's shell between the spheroids ``lv_endo`` and ``lv_epi`` (short r_s, long r_l)
    about the origin, the right ventricle's between the ellipsoids ``rv_endo`` and
    ``rv_epi`` (x, y, z semi-axes) centred at (``rv_x``, 0, 0), wrapped around the septum
    on the +x side, cut by the base plane z = ``base_z``; tetrahedra of size ``h`` (gmsh),
    ``order`` 1 or 2, the fibres by the helix rule of ``helix_deg`` on a Laplace wall
    coordinate. Facet regions: lv_endocardium, rv_endocardium, epicardium, base. Its
    circulation is the ``regazzoni2020-biventricular`` closed loop, its cavities ``lv``
    (lv_endocardium) and ``rv`` (rv_endocardium); the EP runs on the solid's own mesh
    (``ep.refinement`` 0). Defaults: Biventricle's (cavities of 33.10 and 15.72 mL)."""

    kind: Literal["biventricle"] = "biventricle"
    """``biventricle``: both ventricles, one solid."""
    lv_endo: tuple[float, float] = (1.7, 4.0)
    """LV endocardial semi-axes (r_s, r_l), cm."""
    lv_epi: tuple[float, float] = (2.2, 4.5)
    """LV epicardial semi-axes (r_s, r_l), cm, each larger than ``lv_endo``'s."""
    rv_endo: tuple[float, float, float] = (2.6, 1.9, 3.8)
    """RV endocardial semi-axes (a_x, a_y, a_z), cm."""
    rv_epi: tuple[float, float, float] = (3.0, 2.3, 4.2)
    """RV epicardial semi-axes (a_x, a_y, a_z), cm, each larger than ``rv_endo``'s."""
    rv_x: float = 1.0
    """The RV ellipsoids' centre on the x axis, cm."""
    base_z: float = 1.0
    """The base plane z, cm, cutting both cavities (within ±lv_endo[1] and ±rv_endo[2])."""
    h: PositiveFloat = 0.4
    """Cell size, cm, smaller than lv_epi[0]."""
    order: Literal[1, 2] = 2
    """Geometry order of the cells: 1 (straight) or 2 (curved)."""
    helix_deg: tuple[float, float] = (60.0, -60.0)
    """The fibres' helix angle at the endocardium and at the epicardium, degrees (±180)."""

    @model_validator(mode="after")
    def _shape(self):
        # Biventricle's own rules, from the module of them that loads no dolfinx
        from mefx.errors import GeometryError
        from mefx.geometry.shape_rules import check_biventricle

        try:
            check_biventricle(self)
        except GeometryError as e:
            raise ValueError(str(e).replace("biventricle.", "")) from None
        return self

    def geometry(self):
        from mefx.geometry.biventricle import Biventricle

        return Biventricle(**{k: (tuple(v) if isinstance(v, (list, tuple)) else v)
                              for k, v in self.model_dump(exclude={"kind"}).items()})


def _kind(default: str):
    """A tagged union's tag: the table's ``kind``, ``default`` where it names none."""
    def tag(v):
        return v.get("kind", default) if isinstance(v, dict) else getattr(v, "kind", None)
    return Discriminator(tag)


MESHES = Annotated[Union[Annotated[BeatMesh, Tag("lv-ellipsoid")],
                         Annotated[BiventricleMesh, Tag("biventricle")],
                         Annotated[BeatMeshFile, Tag("file")]], _kind("lv-ellipsoid")]
"""The beat's ``[mesh]`` by its ``kind`` (none: ``lv-ellipsoid``)."""


class BeatTime(_Section):
    """The EP step ``dt`` and the mechanics every ``mech_every`` EP steps (Δt_mech =
    ``mech_every`` × ``dt``); the beat runs from 0 to ``duration``, a whole number of
    mechanics steps."""

    dt: PositiveFloat = 0.05
    """EP time step, ms."""
    duration: PositiveFloat = 800.0
    """The beat's length, ms; a whole number of mechanics steps."""
    mech_every: int = Field(20, ge=1)
    """The solid every this many EP steps."""


class BeatIonic(_Section):
    """The cell model at every EP node: a built-in model's name or a gotranx ``.ode`` /
    CellML file (relative to the beat file), whose calcium drives the contraction."""

    model: str = TP06
    """The cell model (ten Tusscher–Panfilov 2006, epicardial, by default)."""

    @field_validator("model")
    @classmethod
    def _known(cls, v):
        from mefx.cells.ode import CellModelError, resolve

        try:
            resolve(v)
        except CellModelError as e:
            raise ValueError(str(e)) from None
        return v


class BeatTissue(_Section):
    """The monodomain tissue (:class:`mefx.tissue.Tissue`): D = σ/(χ C_m) along and across
    the helix fibres. Each value a number in mefx's unit (1/cm, µF/cm², S/cm) or a string
    with its own unit ("0.17 S/m"). Defaults: the Niederer et al. 2011 benchmark (σ the
    harmonic means of 0.17/0.62 and 0.019/0.24 S/m)."""

    chi: float | str = _TISSUE.chi
    """Membrane surface-to-volume ratio χ, 1/cm."""
    cm: float | str = _TISSUE.cm
    """Membrane capacitance C_m, µF/cm²."""
    sigma_l: float | str = _TISSUE.sigma_l
    """Monodomain conductivity along the fibres, S/cm."""
    sigma_t: float | str = _TISSUE.sigma_t
    """Monodomain conductivity across the fibres, S/cm."""

    @field_validator("chi", "cm", "sigma_l", "sigma_t", mode="after")
    @classmethod
    def _in_units(cls, v, info):
        if isinstance(v, str):
            try:
                return quantity(v, info.field_name if info.field_name in ("chi", "cm") else "sigma")
            except UnitError as e:
                raise ValueError(str(e)) from None
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"must be > 0, got {v!r}")
        return v

    def build(self) -> Tissue:
        return Tissue(self.chi, self.cm, self.sigma_l, self.sigma_t)


class BeatStimulus(_Section):
    """How the beat is excited: ``endocardium`` (its nodes, ``amplitude`` mV/ms for
    ``duration`` ms at ``at_ms``) or ``wall-apex-to-base`` (every node of the wall, in bands
    of ``excite_band`` cm in z, each at ``at_ms`` + (z − z_apex)/``excite_speed``: the
    activation prescribed, for meshes too coarse for the wave to cross the wall)."""

    excite: Literal[EXCITATIONS] = "endocardium"
    """``endocardium`` or ``wall-apex-to-base``."""
    at_ms: NonNegFloat = 100.0
    """When the excitation starts, ms (after the filling ramp), before ``time.duration``."""
    amplitude: NonNegFloat = 50.0
    """Added to dV/dt, mV/ms."""
    duration: PositiveFloat = 2.0
    """How long each stimulus lasts, ms."""
    excite_speed: PositiveFloat = 0.05
    """``wall-apex-to-base``: the bands' speed, cm/ms."""
    excite_band: PositiveFloat = 0.2
    """``wall-apex-to-base``: the bands' height, cm."""


class BeatEP(_Section):
    """Where the EP is solved: the solid's mesh refined ``refinement`` times (nested, 8^r
    times the cells; :mod:`mefx.beat.meshes`), 0 the one mesh of both."""

    refinement: int = Field(0, ge=0, le=3)
    """Uniform refinements of the solid's mesh for the EP, 0 to 3."""


class BeatContraction(_Section):
    """The active tension: Land et al. 2017 at every node on the cell's Ca_i (µM) and the
    fibre stretch λ; ``rate``: with its stretch rate (the distortions solved with the
    solid: ``land-implicit``) or λ alone (``land-no-rate``)."""

    model: Literal["land-2017"] = "land-2017"
    """``land-2017``: the shipped Land 2017 model."""
    rate: bool = True
    """Whether the stretch rate enters (``land-implicit``); false: λ only."""
    parameters: dict[str, float] = Field(default_factory=dict)
    """Land parameters replacing the model file's (name = value: Tref, ktrpn, ...)."""

    @field_validator("parameters")
    @classmethod
    def _known(cls, v):
        bad = [k for k, x in v.items() if not math.isfinite(x)]
        if bad:
            raise ValueError(f"{bad[0]} must be a finite number, got {v[bad[0]]!r}")
        if v:
            from mefx.cells.ode import CellModelError
            from mefx.contraction import Land2017

            try:
                Land2017.load(v)
            except CellModelError as e:
                raise ValueError(str(e).split(": ", 1)[-1]) from None
        return v

    @property
    def name(self) -> str:
        return "land-implicit" if self.rate else "land-no-rate"


class BeatMaterial(_Section):
    """The passive wall (:class:`mefx.solid.HolzapfelOgden`), a in kPa, b nondimensional;
    defaults Holzapfel & Ogden 2009, Table 1. The active stress is T_a along the fibres."""

    kind: Literal["holzapfel-ogden"] = "holzapfel-ogden"
    """``holzapfel-ogden``."""
    a: PositiveFloat = 0.059
    """Isotropic matrix, kPa."""
    b: PositiveFloat = 8.023
    """Isotropic exponent."""
    a_f: NonNegFloat = 18.472
    """Fibre term, kPa (0 leaves it out)."""
    b_f: PositiveFloat = 16.026
    """Fibre exponent."""
    a_s: NonNegFloat = 2.481
    """Sheet term, kPa."""
    b_s: PositiveFloat = 11.120
    """Sheet exponent."""
    a_fs: NonNegFloat = 0.216
    """Fibre–sheet shear term, kPa."""
    b_fs: PositiveFloat = 11.436
    """Fibre–sheet exponent."""

    def build(self):
        from mefx.solid import HolzapfelOgden

        return HolzapfelOgden(**self.model_dump(exclude={"kind"}))


class BeatSupports(_Section):
    """What holds the ventricle: ``fixed-base`` (u = 0 on the base, which stays planar, so
    the cavity volume closed by it is exact) or ``springs`` (``spring_kpa_per_cm`` on the
    base, all components, and normal-only on the epicardium)."""

    kind: Literal[SUPPORTS] = "fixed-base"
    """``fixed-base`` or ``springs``."""
    spring_kpa_per_cm: PositiveFloat = 10.0
    """``springs``: their stiffness, kPa/cm."""


class BeatCirculation(_Section):
    """The load the cavity ejects into (:class:`mefx.circulation.Circulation`): a
    three-element Windkessel (``R_c``, ``R_p``, ``C``, ``p_venous``) behind the valves, the
    filling ramp to ``p_ed`` over ``filling_ms``, the mitral valve opening below
    ``p_atrial``. With ``scaled_to_cavity`` (the default) R_c, R_p, C are those of a
    ventricle of ``reference_volume`` mL (by default the human values, Westerhof et al.
    2009, for 120 mL) carried to this cavity's closed-form volume V0 (resistances ÷
    V0/``reference_volume``, C ×: the same pressures); false: R_c, R_p, C used as given."""

    kind: Literal["windkessel"] = "windkessel"
    """``windkessel``: the three-element Windkessel with the four phases."""
    scaled_to_cavity: bool = True
    """Whether R_c, R_p, C are scaled from ``reference_volume`` to the cavity's volume."""
    reference_volume: PositiveFloat = 120.0
    """With ``scaled_to_cavity``: the ventricle volume R_c, R_p, C are written for, mL."""
    R_c: PositiveFloat = _WK.R_c
    """Characteristic resistance, kPa·ms/mL (0.05 mmHg·s/mL)."""
    R_p: PositiveFloat = _WK.R_p
    """Peripheral resistance, kPa·ms/mL (1.0 mmHg·s/mL)."""
    C: PositiveFloat = _WK.C
    """Compliance, mL/kPa (1.5 mL/mmHg)."""
    p_venous: float = _WK.p_venous
    """The pressure the Windkessel drains to, kPa."""
    p_ed: PositiveFloat = _CIRC.p_ed
    """End-diastolic pressure the filling ramps to, kPa (8 mmHg); not below ``p_atrial``."""
    p_atrial: float = _CIRC.p_atrial
    """Atrial pressure below which the mitral valve opens, kPa (6 mmHg)."""
    filling_ms: PositiveFloat | None = None
    """The filling ramp's length, ms; not given: ``stimulus.at_ms``."""
    volume_rtol: PositiveFloat = 5e-7
    """Relative volume tolerance of the circulation's solves."""
    max_iterations: int = Field(_CIRC.max_iterations, ge=2)
    """Iteration limit of the circulation's solves."""
    p_arterial: float = 80.0 * MMHG
    """The Windkessel's pressure at the start, kPa (80 mmHg)."""

    @field_validator("p_venous", "p_atrial", "p_arterial")
    @classmethod
    def _finite(cls, v):
        if not math.isfinite(v):
            raise ValueError(f"must be a finite number, got {v!r}")
        return v

    @model_validator(mode="after")
    def _valves(self):
        if self.p_ed < self.p_atrial:
            raise ValueError(f"p_ed ({self.p_ed:g} kPa) must not be below p_atrial "
                             f"({self.p_atrial:g} kPa): the filling would close the mitral "
                             "valve it opened")
        return self

    def build(self, cavity_volume: float, stimulus_ms: float) -> Circulation:
        wk = Windkessel(self.R_c, self.R_p, self.C, self.p_venous)
        if self.scaled_to_cavity:
            wk = wk.scaled(cavity_volume / self.reference_volume)
        filling = self.filling_ms if self.filling_ms is not None else stimulus_ms
        return Circulation(wk, self.p_ed, self.p_atrial, filling, self.volume_rtol,
                           self.max_iterations)


class SystemicVessels(_Section):
    """The systemic arteries and veins of Regazzoni et al. 2020's loop, in the package's
    units (mmHg, mL, s) for its human heart, before ``scale``: resistances mmHg·s/mL,
    compliances mL/mmHg, inertances mmHg·s²/mL; defaults the package's."""

    R_AR: PositiveFloat = 0.733
    """Arterial resistance, mmHg·s/mL."""
    C_AR: PositiveFloat = 1.372
    """Arterial compliance, mL/mmHg."""
    R_VEN: PositiveFloat = 0.32
    """Venous resistance, mmHg·s/mL."""
    C_VEN: PositiveFloat = 11.363
    """Venous compliance, mL/mmHg."""
    L_AR: PositiveFloat = 0.005
    """Arterial inertance, mmHg·s²/mL."""
    L_VEN: PositiveFloat = 0.0005
    """Venous inertance, mmHg·s²/mL."""


class PulmonaryVessels(_Section):
    """The pulmonary arteries and veins of the loop, units as ``[circulation.systemic]``;
    defaults the package's."""

    R_AR: PositiveFloat = 0.046
    """Arterial resistance, mmHg·s/mL."""
    C_AR: PositiveFloat = 20.0
    """Arterial compliance, mL/mmHg."""
    R_VEN: PositiveFloat = 0.0015
    """Venous resistance, mmHg·s/mL."""
    C_VEN: PositiveFloat = 16.0
    """Venous compliance, mL/mmHg."""
    L_AR: PositiveFloat = 0.0005
    """Arterial inertance, mmHg·s²/mL."""
    L_VEN: PositiveFloat = 0.0005
    """Venous inertance, mmHg·s²/mL."""


class BiventricularCirculation(_Section):
    """Both cavities of the biventricle in Regazzoni et al. 2020's closed loop
    (:class:`mefx.circulation.closed_loop.BiventricularLoop`, the package ``circulation``):
    atria, valves, systemic and pulmonary arteries and veins around the two ventricles of
    the solid. Each mechanics step the loop finds (p_LV, p_RV) that make the solid's two
    cavity volumes its own (a quasi-Newton over whole solid solves, to ``volume_rtol``),
    its ODEs advanced by forward Euler sub-steps of at most ``substep_ms``. The package's
    human loop is sized to the LV's cavity (``scale`` = V_LV/``reference_volume``:
    volumes and compliances ×, resistances and elastances ÷, the same pressures) with
    ``scaled_to_cavity``. The beat starts filled: the solid at ``p_lv_filled``,
    ``p_rv_filled``, the loop's ventricles at the solid's volumes, its atria at those
    pressures. The chambers and valves are the package's."""

    kind: Literal["regazzoni2020-biventricular"] = "regazzoni2020-biventricular"
    """``regazzoni2020-biventricular``: the closed loop of both ventricles."""
    scaled_to_cavity: bool = True
    """Whether the package's loop is scaled to the LV's cavity (false: the human loop)."""
    reference_volume: PositiveFloat = 120.0
    """With ``scaled_to_cavity``: the LV volume the package's loop is written for, mL."""
    p_lv_filled: NonNegFloat = 8.0 * MMHG
    """The LV's pressure at t = 0, the solid filled to it, kPa (8 mmHg)."""
    p_rv_filled: NonNegFloat = 4.0 * MMHG
    """The RV's pressure at t = 0, kPa (4 mmHg)."""
    substep_ms: PositiveFloat = 0.5
    """The loop's forward Euler sub-steps, at most this long, ms."""
    volume_rtol: PositiveFloat = 1e-6
    """Relative tolerance on each cavity's volume, ``|V_solid − V_loop| ≤ rtol V``."""
    max_iterations: int = Field(20, ge=2)
    """Quasi-Newton iterations per mechanics step."""
    fd_kpa: PositiveFloat = 0.01
    """The pressure increment of the finite-difference compliance, kPa."""
    systemic: SystemicVessels = SystemicVessels()
    """The systemic vessels (``[circulation.systemic]``)."""
    pulmonary: PulmonaryVessels = PulmonaryVessels()
    """The pulmonary vessels (``[circulation.pulmonary]``)."""

    def vessels(self) -> tuple[tuple[str, str, float], ...]:
        """(side, name, value) of every vessel, side the package's ``SYS`` or ``PUL``."""
        return tuple((side, k, float(v)) for side, t in (("SYS", self.systemic),
                                                          ("PUL", self.pulmonary))
                     for k, v in t.model_dump().items())

    def loop_options(self) -> tuple[tuple[str, Any], ...]:
        """BiventricularLoop's keywords (:func:`mefx.beat.biventricle.default_loop`'s)."""
        return (("substep_ms", self.substep_ms), ("volume_rtol", self.volume_rtol),
                ("max_iterations", self.max_iterations), ("fd_kpa", self.fd_kpa))


CIRCULATIONS = Annotated[Union[Annotated[BeatCirculation, Tag("windkessel")],
                               Annotated[BiventricularCirculation,
                                         Tag("regazzoni2020-biventricular")]],
                         _kind("windkessel")]
"""The beat's ``[circulation]`` by its ``kind`` (none: ``windkessel``)."""
MESH_CIRCULATION = {"lv-ellipsoid": "windkessel", "biventricle": "regazzoni2020-biventricular"}
"""Each mesh's circulation kind (and default)."""


class BeatCavity(_Section):
    """A cavity the circulation loads: a facet region of the mesh (its pressure a follower
    load there, its volume closed by the base plane) and the circulation's compartment."""

    region: str = "endocardium"
    """The facet region that bounds the cavity: ``endocardium`` (or ``endo``) of the
    lv-ellipsoid; ``lv_endocardium``, ``rv_endocardium`` of the biventricle."""
    compartment: Literal["lv", "rv"] = "lv"
    """The circulation's compartment the cavity is: ``lv`` (the windkessel's one), ``lv``
    or ``rv`` (the biventricular loop's)."""


class BeatFeedback(_Section):
    """How the EP sees the solid (the paper's cases on the ventricle): ``none``,
    ``geometric`` (D pulled back by the deformation), ``sad`` (with D1 σ + D2 σ²), ``sac``
    (geometric D and the SAC on the fibre stretch), ``sad+sac``. ``mefx reproduce
    lv-beat`` runs all five whatever ``kind`` says."""

    kind: Literal[FEEDBACKS] = "none"
    """``none``, ``geometric``, ``sad``, ``sac`` or ``sad+sac``."""
    sad_d1: float | None = None
    """D1, cm²/ms per kPa; not given: the paper's case-B D1/D0 = −0.075 per paper stress
    unit (60/9.58 kPa), D0 the tissue's cross-fibre D."""
    sad_d2: float | None = None
    """D2, cm²/ms per kPa²; not given: the paper's D2/D0 = 0.01 per paper stress unit²."""
    gs: NonNegFloat = 0.125
    """The SAC's G_s, /ms (the paper's cases C, D)."""
    potential_range: tuple[float, float] = (-85.23, 40.0)
    """The cell's potential (mV) mapped onto [0, 1] for the SAC: (low, high), low < high."""

    @field_validator("sad_d1", "sad_d2")
    @classmethod
    def _finite(cls, v):
        if v is not None and not math.isfinite(v):
            raise ValueError(f"must be a finite number, got {v!r}")
        return v

    @field_validator("potential_range")
    @classmethod
    def _ordered(cls, v):
        if not (all(map(math.isfinite, v)) and v[0] < v[1]):
            raise ValueError(f"must be [low, high] mV with low < high, got {list(v)}")
        return v


class BeatSolver(_Section):
    """The solid's Newton (:class:`mefx.solid.SolverPolicy`) and how the cavity pressure is
    found: ``monolithic`` (an unknown of the solid's Newton, one solve per step) or
    ``secant`` (the circulation's secant over whole solid solves)."""

    coupling: Literal[COUPLINGS] = "monolithic"
    """``monolithic`` or ``secant`` (on a biventricle ``secant`` only, what its loop does;
    not given, the loop's)."""
    rtol: PositiveFloat = 1e-8
    """Newton converged when ‖R‖ ≤ rtol ‖R_ref‖ (or ‖R0‖ without ``reference_scale``)."""
    atol: NonNegFloat = 0.0
    """Or when ‖R‖ ≤ atol."""
    reference_scale: bool = True
    """R_ref: the residual of the full pressure on the reference state."""
    max_it: int = Field(25, ge=1)
    """Newton iterations per attempt."""
    linear: Literal["mumps", "bicgstab-ilu"] = "mumps"
    """The linear solver: ``mumps`` or ``bicgstab-ilu``."""
    jacobian: Literal["modified", "full"] = "modified"
    """``modified`` (chord Newton first, then full) or ``full``."""
    modified_max_it: int = Field(4, ge=1)
    """Chord iterations before falling back to full Newton."""
    continuation: bool = True
    """Whether a failed solve is retried in smaller increments."""
    max_cuts: int = Field(10, ge=0)
    """Increment halvings allowed in all."""
    steps: int = Field(1, ge=1)
    """Equal increments a solve starts with."""
    quadrature_degree: int = Field(4, ge=1)
    """Quadrature degree of the solid's forms."""

    def policy(self):
        from mefx.solid import SolverPolicy

        return SolverPolicy(**self.model_dump(exclude={"coupling"}))


class BeatOutput(BaseModel):
    """What the run reports and writes: ``progress_every_ms``; any other key is kept as
    written for the run that writes the outputs (not read here)."""

    model_config = ConfigDict(extra="allow", frozen=True, use_attribute_docstrings=True)

    progress_every_ms: PositiveFloat = 50.0
    """Beat time between progress lines, ms."""


class BeatScenario(_Section):
    """A beat scenario file (see the module): the sections below, each optional."""

    kind: Literal["beat"] = "beat"
    """``beat``: what marks a beat file (a slab scenario has no top-level ``kind``)."""
    name: str = "lv-beat"
    """The scenario's name."""
    description: str = ""
    """Free text."""
    mesh: MESHES = BeatMesh()
    """The ventricle: ``lv-ellipsoid`` (the left ventricle), ``biventricle`` or ``file``
    (your own, :mod:`mefx.beat.mesh_file`)."""
    time: BeatTime = BeatTime()
    """The EP step, the mechanics step and the beat's length."""
    ionic: BeatIonic = BeatIonic()
    """The cell model."""
    tissue: BeatTissue = BeatTissue()
    """The monodomain conductivities."""
    stimulus: BeatStimulus = BeatStimulus()
    """The excitation."""
    ep: BeatEP = BeatEP()
    """The EP's mesh."""
    contraction: BeatContraction = BeatContraction()
    """The active tension."""
    material: BeatMaterial = BeatMaterial()
    """The passive wall."""
    supports: BeatSupports = BeatSupports()
    """What holds the ventricle."""
    circulation: CIRCULATIONS = BeatCirculation()
    """The load behind the valves: the ``windkessel`` of the left ventricle or the
    ``regazzoni2020-biventricular`` loop of the biventricle (the mesh's by default)."""
    cavity: tuple[BeatCavity, ...] = (BeatCavity(),)
    """The cavities the circulation loads (``[[cavity]]``): the left ventricle's one (its
    endocardium), the biventricle's two (``lv`` on lv_endocardium, ``rv`` on
    rv_endocardium; those by default)."""
    feedback: BeatFeedback = BeatFeedback()
    """Mechano-electric feedback."""
    solver: BeatSolver = BeatSolver()
    """The solid's Newton and the pressure's coupling."""
    output: BeatOutput = BeatOutput()
    """Progress and outputs (kept for the run)."""
    analysis: dict[str, Any] = Field(default_factory=dict)
    """Kept as written for the run's analysis (not read here)."""
    sizes: dict[str, dict[str, Any]] = Field(default_factory=dict)
    """Named sets of overrides (``[sizes.quick]``: tables of this file's keys, e.g.
    ``mesh.h = 0.4``), merged over the file by ``load(..., size=NAME)``."""

    @model_validator(mode="before")
    @classmethod
    def _mesh_defaults(cls, data):
        """A biventricle's circulation and cavities where the file gives none (and a
        ``[circulation]`` without ``kind``: the mesh's)."""
        if not isinstance(data, dict):
            return data
        mesh = data.get("mesh")
        kind = mesh.get("kind", "lv-ellipsoid") if isinstance(mesh, dict) else \
            getattr(mesh, "kind", "lv-ellipsoid")
        if kind not in MESH_CIRCULATION or kind == "lv-ellipsoid":
            return data
        data = dict(data)
        circ = data.get("circulation")
        if circ is None:
            data["circulation"] = {"kind": MESH_CIRCULATION[kind]}
        elif isinstance(circ, dict) and "kind" not in circ:
            data["circulation"] = {"kind": MESH_CIRCULATION[kind], **circ}
        if kind == "biventricle" and "cavity" not in data:
            data["cavity"] = [{"compartment": c, "region": r} for c, r in BIV_CAVITIES.items()]
        return data

    def _check_cavities(self) -> None:
        mesh, circ, cav = self.mesh.kind, self.circulation.kind, self.cavity
        if MESH_CIRCULATION.get(mesh, circ) != circ:
            raise ValueError(f"circulation.kind: the {mesh} mesh is loaded by the "
                             f"{MESH_CIRCULATION[mesh]} circulation, not {circ}")
        facets = {"lv-ellipsoid": FACET_REGIONS, "biventricle": BIV_FACET_REGIONS}.get(mesh)
        compartments = ("lv",) if circ == "windkessel" else tuple(BIV_CAVITIES)
        for k, c in enumerate(cav):
            if facets is not None and c.region not in facets:
                raise ValueError(f"cavity[{k}].region: {c.region!r} is not a facet region of "
                                 f"the {mesh} mesh ({', '.join(facets)})")
            if c.compartment not in compartments:
                raise ValueError(f"cavity[{k}].compartment: {c.compartment!r} is not a "
                                 f"compartment of the {circ} circulation "
                                 f"({', '.join(compartments)})")
            if mesh == "lv-ellipsoid" and c.region not in CAVITY_REGIONS:
                raise ValueError(f"cavity[{k}].region: the beat's cavity is bounded by the "
                                 f"endocardium, not {c.region!r}")
            if mesh == "biventricle" and c.region != BIV_CAVITIES[c.compartment]:
                raise ValueError(f"cavity[{k}].region: the {c.compartment} cavity is bounded "
                                 f"by {BIV_CAVITIES[c.compartment]}, not {c.region!r}")
        if circ == "windkessel" and len(cav) > 1:
            raise ValueError(f"cavity: one cavity (the left ventricle's), got {len(cav)}")
        if circ == "regazzoni2020-biventricular" and \
                sorted(c.compartment for c in cav) != sorted(BIV_CAVITIES):
            raise ValueError(f"cavity: the {circ} circulation loads two cavities, lv and rv, "
                             f"one each; got {[c.compartment for c in cav]}")

    @model_validator(mode="after")
    def _across(self):
        t, s = self.time, self.stimulus
        step = t.dt * t.mech_every
        n = t.duration / step
        if abs(n - round(n)) > 1e-9:
            raise ValueError(f"time.duration ({t.duration:g} ms) must be a whole number of "
                             f"mechanics steps (time.dt × time.mech_every = {step:g} ms)")
        if not s.at_ms < t.duration:
            raise ValueError(f"stimulus.at_ms ({s.at_ms:g} ms) must come before time.duration "
                             f"({t.duration:g} ms)")
        if not self.cavity:
            raise ValueError(f"circulation: a {self.circulation.kind} needs a [[cavity]] to "
                             "load (region = \"endocardium\")")
        self._check_cavities()
        if self.mesh.kind == "file":
            check_file_beat(self)
        if self.mesh.kind == "biventricle" and self.ep.refinement != 0:
            raise ValueError(f"ep.refinement: must be 0 on a biventricle mesh (its fibres "
                             f"live on its own mesh), got {self.ep.refinement}")
        if self.mesh.kind == "biventricle" and "coupling" in self.solver.model_fields_set \
                and self.solver.coupling != "secant":
            # the loop's quasi-Newton over whole solid solves: no bordered Newton for two
            raise ValueError(f"solver.coupling: a biventricle's two pressures are found by "
                             f"the loop over whole solid solves, which is \"secant\"; got "
                             f"{self.solver.coupling!r} (one cavity's bordered Newton)")
        if self.circulation.kind == "windkessel" and self.circulation.filling_ms is None \
                and not s.at_ms > 0:
            raise ValueError("circulation.filling_ms: not given, the filling ramp lasts "
                             "stimulus.at_ms, which is 0: give circulation.filling_ms > 0")
        return self

    def setup(self, feedback: str | None = None):
        """The :class:`~mefx.beat.BeatSetup` of this file, with ``feedback`` (one of
        ``FEEDBACKS``) in place of ``[feedback] kind`` where given. The default circulation
        (scaled to the cavity, every other number BeatSetup's) is passed as None, which is
        how BeatSetup says it (``default_circulation``)."""
        from mefx.beat.loop import BeatSetup, default_circulation

        if feedback is not None and feedback not in FEEDBACKS:
            raise ValueError(f"feedback: must be one of {', '.join(FEEDBACKS)}, got {feedback!r}")
        if self.mesh.kind == "biventricle":
            return self._biventricle_setup(feedback)
        ventricle = self.mesh.geometry()
        circ = self.circulation.build(ventricle.cavity_volume(), self.stimulus.at_ms)
        # the default fills over stimulus.at_ms: none exists for an excitation at t = 0
        if self.stimulus.at_ms > 0 and circ == default_circulation(ventricle, self.stimulus.at_ms):
            circ = None
        return BeatSetup(ventricle=ventricle, circulation=circ,
                         p_arterial=self.circulation.p_arterial, **self._beat_keys(feedback))

    def _beat_keys(self, feedback: str | None) -> dict:
        """BeatSetup's keywords but the ventricle and its circulation."""
        s, fb = self.stimulus, self.feedback
        return dict(
            feedback=feedback or fb.kind, ionic_model=self.ionic.model,
            tissue=self.tissue.build(), material=self.material.build(),
            supports=self.supports.kind, spring_kpa_per_cm=self.supports.spring_kpa_per_cm,
            dt=self.time.dt, mech_every=self.time.mech_every, duration=self.time.duration,
            stimulus_ms=s.at_ms, stimulus_amplitude=s.amplitude, stimulus_duration=s.duration,
            excite=s.excite, excite_speed=s.excite_speed, excite_band=s.excite_band,
            sad_d1=fb.sad_d1,
            sad_d2=fb.sad_d2, gs=fb.gs, potential_range=tuple(fb.potential_range),
            contraction_parameters=tuple(sorted(self.contraction.parameters.items())),
            contraction=self.contraction.name, coupling=self.solver.coupling,
            policy=self.solver.policy(), progress_every_ms=self.output.progress_every_ms,
            ep_refinement=self.ep.refinement)

    def _biventricle_setup(self, feedback: str | None):
        """The :class:`~mefx.beat.biventricle.BiventricleSetup`: the BeatSetup of the
        file's EP, contraction, solid, feedback and times (its ventricle and circulation
        BeatSetup's defaults, not read), the biventricle, the loop's options."""
        from mefx.beat.biventricle import BiventricleSetup
        from mefx.beat.loop import BeatSetup

        biv, c = self.mesh.geometry(), self.circulation
        scale = biv.cavity_volume("lv") / c.reference_volume if c.scaled_to_cavity else 1.0
        return BiventricleSetup(BeatSetup(**self._beat_keys(feedback)), biv,
                                (c.p_lv_filled, c.p_rv_filled), c.loop_options(), scale,
                                c.vessels())


# -- reading files ----------------------------------------------------------------------

def is_beat_scenario(data: dict) -> bool:
    """Whether parsed TOML ``data`` is a beat file (``kind = "beat"`` at its top)."""
    return isinstance(data, dict) and data.get("kind") == "beat"


def _error(text: str) -> ValueError:
    from mefx.scenario import ScenarioError

    return ScenarioError(text)


def _members(info) -> dict[str, type[BaseModel]]:
    """A field's tables by their tag: ``{tag: model}`` for a tagged union, ``{"": model}``
    for one table (or an array of them), {} for a plain value."""
    import typing

    ann = info.annotation
    while typing.get_origin(ann) is Annotated:
        ann = typing.get_args(ann)[0]
    if typing.get_origin(ann) is tuple:                   # tuple[BeatCavity, ...]
        ann = typing.get_args(ann)[0]
    if typing.get_origin(ann) is Union:
        out = {}
        for member in typing.get_args(ann):
            model, *meta = typing.get_args(member)
            out.update({m.tag: model for m in meta if isinstance(m, Tag)})
        return out
    return {"": ann} if isinstance(ann, type) and issubclass(ann, BaseModel) else {}


def _walk(loc) -> tuple[tuple, type[BaseModel] | None]:
    """An error's location without the tags of tagged unions (``mesh.biventricle.h`` is
    ``mesh.h``) and the table its last part is in (None where that is not a table)."""
    cls, out, parts = BeatScenario, [], list(loc)
    while parts:
        part = parts.pop(0)
        out.append(part)
        if isinstance(part, int):
            continue
        info = cls.model_fields.get(part) if cls is not None else None
        members = _members(info) if info is not None else {}
        if parts and isinstance(parts[0], int):
            out.append(parts.pop(0))
        if "" in members:
            cls = members[""]
        elif parts and parts[0] in members:
            cls = members[parts.pop(0)]
        else:
            cls = None
    return tuple(out), cls


def _where(loc) -> str:
    out = ""
    for part in _walk(loc)[0]:
        out += f"[{part}]" if isinstance(part, int) else ("." if out else "") + str(part)
    return out or "(top level)"


def _section_at(loc) -> type[BaseModel] | None:
    """The table that holds ``loc``'s last part."""
    return _walk(loc[:-1])[1]


def _message(err) -> str:
    where, kind = _where(err["loc"]), err["type"]
    if kind == "union_tag_invalid":
        tags = ", ".join(err.get("ctx", {}).get("expected_tags", "").replace("'", "").split(", "))
        return f"{where}.kind: must be one of {tags} (got {err['ctx'].get('tag')!r})"
    if kind == "extra_forbidden":
        cls = _section_at(err["loc"])
        allowed = f"; allowed: {', '.join(cls.model_fields)}" if cls else ""
        return f"{where}: unknown field{allowed}"
    msg = err["msg"].removeprefix("Value error, ")
    if "input" in err and kind != "missing" and not isinstance(err["input"], (dict, list, tuple)) \
            and "got " not in msg:
        msg += f" (got {err['input']!r})"
    if where == "(top level)" or msg.startswith(f"{where}.") or msg.startswith(f"{where}["):
        return msg                    # a rule across sections names its own key
    first = re.match(r"(\w+)[\[ ]", msg)
    cls = _section_at((*err["loc"], None))
    if first and cls is not None and first.group(1) in cls.model_fields:
        return f"{where}.{msg}"       # a section's own rule on one of its keys
    return f"{where}: {msg}"


def merge(base: dict, over: dict) -> dict:
    """``over``'s keys set in a copy of ``base``, tables merged key by key (a size's
    ``mesh.h`` changes h and leaves the rest of ``[mesh]``)."""
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _validate(data: dict, source: str) -> BeatScenario:
    try:
        return BeatScenario.model_validate(data)
    except ValidationError as e:
        raise _error(f"{source}: {_message(e.errors()[0])}") from None


def _local_files(data: dict, folder: Path | None) -> dict:
    """An ``[ionic] model`` naming a file in ``folder`` (the beat file's) by its full path."""
    ionic = data.get("ionic")
    model = ionic.get("model") if isinstance(ionic, dict) else None
    if folder is not None and isinstance(model, str) and (folder / model).is_file():
        data = merge(data, {"ionic": {"model": str((folder / model).resolve())}})
    return local_paths(data, folder)


def from_dict(data: dict, source: str = "beat scenario", size: str | None = None,
              overrides: Sequence[str] = (), folder: Path | None = None) -> BeatScenario:
    """The beat of parsed TOML ``data``: its ``[sizes.SIZE]`` merged over it where ``size``
    is given, then ``overrides`` (``section.key=value`` lines, as ``--set``:
    :func:`mefx.overrides.apply_overrides`) applied, then validated; every size of the file
    is checked too (merged over the file as written). Refused with ScenarioError, one line
    naming the key."""
    if not isinstance(data, dict):
        raise _error(f"{source}: not a table")
    sizes = data.get("sizes", {})
    if not (isinstance(sizes, dict) and all(isinstance(t, dict) for t in sizes.values())):
        raise _error(f"{source}: sizes: must hold tables of overrides ([sizes.NAME])")
    if size is not None and size not in sizes:
        raise _error(f"{source}: no size {size!r} (its [sizes] tables: "
                     f"{', '.join(sizes) or 'none'})")
    for name, table in sizes.items():
        _validate(_local_files(merge(data, table), folder), f"{source}: sizes.{name}")
    chosen = merge(data, sizes[size]) if size is not None else data
    if overrides:
        from mefx.overrides import apply_overrides

        chosen = apply_overrides(chosen, overrides)
    return _validate(_local_files(chosen, folder), source)


def load(path: str | Path, overrides: Sequence[str] = (), size: str | None = None) -> BeatScenario:
    """The beat of a TOML file (:func:`from_dict`: ``size``, then ``overrides``); an
    ``[ionic] model`` that names a file beside the beat file is taken from there."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as e:
        raise _error(f"{path}: cannot read ({e.strerror})") from None
    except tomllib.TOMLDecodeError as e:
        raise _error(f"{path}: invalid TOML: {e}") from None
    return from_dict(data, str(path), size, overrides, path.parent)
