"""An elastodynamics benchmark scenario file (``kind = "elastodynamics"``): the cardiac
elastodynamics benchmark (Aróstica et al. 2025, docs: elastodynamics) on mefx's
monoventricle, mechanics only, every parameter under the benchmark's own name, in SI
units (m, Pa, s, kg/m³), each a key ``mefx run FILE --set section.key=value`` changes.

Sections: ``[mesh]`` (the monoventricle: h, order, degree), ``[material]`` (a, b, a_f,
b_f, a_s, b_s, a_fs, b_fs, k, kappa, eta, rho), ``[active]`` (the Bestel active stress
τ(t) along the fibres: sigma_0, t_sys, t_dias, gamma, alpha_max, alpha_min; sigma_0 = 0:
no activation, case 0B), ``[pressure]`` (the endocardial pressure p(t): sigma_pre,
sigma_mid, alpha_pre, alpha_mid, t_sys_pre, t_dias_pre, gamma, alpha_max, alpha_min;
sigma_pre = sigma_mid = 0: no pressure, case 0A), ``[boundary]`` (alpha_epi, beta_epi:
the epicardium's normal spring and damper; alpha_base, beta_base: the base's full one),
``[time]`` (dt, t_end, alpha_m, alpha_f: generalised α), ``[solver]`` (Newton),
``[output]`` (progress) and ``[analysis]`` (``points``: the tracked points' observer,
:mod:`mefx.analysis.declarations.points`).

Reading and checking imports no dolfinx, PETSc or UFL.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, Field, field_validator, model_validator

from mefx.analysis.declarations.points import PointsConfig
from mefx.scenario._base import NonNegFloat, PositiveFloat, _Section

KIND = "elastodynamics"


def is_elastodynamics_scenario(data) -> bool:
    return isinstance(data, dict) and data.get("kind") == KIND


class MeshConfig(_Section):
    kind: Literal["monoventricle"] = "monoventricle"
    """The benchmark's truncated ellipsoid (:class:`mefx.geometry.monoventricle.Monoventricle`;
    the biventricle's mesh is not vendored)."""
    h: PositiveFloat = 0.005
    """Cell size, m (the benchmark's reference 5 mm; cells from h to h/2)."""
    order: Literal[1, 2] = 1
    """Geometry order: 1 straight cells (the benchmark's codes), 2 curved."""
    degree: int = Field(2, ge=1, le=3)
    """Lagrange degree of the displacement (the benchmark's 2)."""
    alpha_endo_deg: float = Field(-60.0, ge=-180, le=180)
    """Fibre helix angle at the endocardium, degrees (the benchmark's convention)."""
    alpha_epi_deg: float = Field(60.0, ge=-180, le=180)
    """Fibre helix angle at the epicardium, degrees."""

    def geometry(self):
        from mefx.geometry.monoventricle import Monoventricle

        return Monoventricle(h=self.h, order=self.order,
                             alpha_deg=(self.alpha_endo_deg, self.alpha_epi_deg))


class MaterialConfig(_Section):
    """The benchmark's Holzapfel–Ogden law (Pa; b's and k nondimensional), its viscosity
    and density."""

    a: PositiveFloat = 59.0
    """Isotropic stiffness a, Pa."""
    b: PositiveFloat = 8.023
    a_f: NonNegFloat = 18472.0
    """Fibre stiffness a_f, Pa."""
    b_f: PositiveFloat = 16.026
    a_s: NonNegFloat = 2481.0
    """Sheet stiffness a_s, Pa."""
    b_s: PositiveFloat = 11.12
    a_fs: NonNegFloat = 216.0
    """Fibre–sheet stiffness a_fs, Pa."""
    b_fs: PositiveFloat = 11.436
    k: PositiveFloat = 100.0
    """The smoothed Heaviside's steepness k."""
    kappa: PositiveFloat = 1e6
    """The volumetric penalty κ of κ/4 (J² − 1 − 2 ln J), Pa."""
    eta: NonNegFloat = 100.0
    """Viscosity η of Ψ_v = η/2 tr(Ė²), Pa·s."""
    rho: NonNegFloat = 1000.0
    """Density ρ, kg/m³."""

    def material(self):
        from mefx.solid.materials import BenchmarkHolzapfelOgden

        return BenchmarkHolzapfelOgden(**self.model_dump(exclude={"eta", "rho"}))


class ActiveConfig(_Section):
    """The Bestel active stress τ (Pa) along the fibres
    (:class:`mefx.elastodynamics.laws.BestelActiveStress`)."""

    sigma_0: NonNegFloat = 150e3
    """Contractility σ₀, Pa (0: no activation, case 0B)."""
    t_sys: float = 0.16
    """Onset of systole, s."""
    t_dias: float = 0.484
    """Onset of diastole, s."""
    gamma: PositiveFloat = 0.005
    """Width of the switches, s."""
    alpha_max: float = 5.0
    """Activation rate in systole, 1/s."""
    alpha_min: float = -30.0
    """Activation rate outside systole, 1/s."""

    def law(self):
        from mefx.elastodynamics.laws import BestelActiveStress

        return BestelActiveStress(**self.model_dump())


class PressureConfig(_Section):
    """The endocardial cavity pressure p (Pa) (:class:`mefx.elastodynamics.laws.BestelPressure`;
    the defaults the monoventricle's)."""

    sigma_pre: NonNegFloat = 7e3
    """Preload σ_pre, Pa (with sigma_mid = 0: no pressure, case 0A)."""
    sigma_mid: NonNegFloat = 16e3
    """Systolic level σ_mid, Pa."""
    alpha_pre: float = 5.0
    """Preload rate, 1/s."""
    alpha_mid: float = 1.0
    """Systolic rate offset, 1/s."""
    t_sys_pre: float = 0.17
    """Onset of the pressure's systole, s."""
    t_dias_pre: float = 0.484
    """Onset of its diastole, s."""
    gamma: PositiveFloat = 0.005
    """Width of the switches, s."""
    alpha_max: float = 5.0
    """Rate in systole, 1/s."""
    alpha_min: float = -30.0
    """Rate outside systole, 1/s."""

    def law(self):
        from mefx.elastodynamics.laws import BestelPressure

        return BestelPressure(**self.model_dump())


class BoundaryConfig(_Section):
    """The Robin conditions: a spring α (Pa/m) and a damper β (Pa·s/m)."""

    alpha_epi: PositiveFloat = 1e8
    """Epicardium, normal only (no tangential traction), Pa/m."""
    beta_epi: NonNegFloat = 5e3
    """Epicardium's damper, normal only, Pa·s/m."""
    alpha_base: PositiveFloat = 1e5
    """Base, every component, Pa/m."""
    beta_base: NonNegFloat = 5e3
    """Base's damper, Pa·s/m."""

    def bcs(self, pressure: float = 1.0):
        """The solid's conditions: the endocardial follower pressure (base value
        ``pressure``, its factor the law's p(t)) and the two springs."""
        from mefx.solid.bcs import Pressure, Spring

        return (Pressure("endo", pressure),
                Spring("epi", self.alpha_epi, normal_only=True, damping=self.beta_epi),
                Spring("base", self.alpha_base, damping=self.beta_base))


class TimeConfig(_Section):
    dt: PositiveFloat = 1e-3
    """Time step, s (the benchmark's 1 ms)."""
    t_end: PositiveFloat = 1.0
    """End time, s."""
    alpha_m: float = 0.2
    """Generalised α's α_m."""
    alpha_f: float = 0.4
    """Generalised α's α_f (α_m ≤ α_f ≤ ½)."""

    @property
    def duration(self) -> float:
        """t_end in ms (mefx's run clock)."""
        return 1e3 * self.t_end

    @model_validator(mode="after")
    def _stable(self):
        if not self.alpha_m <= self.alpha_f <= 0.5:
            raise ValueError(f"time.alpha_f: must lie in [alpha_m, 1/2] (got alpha_m "
                             f"{self.alpha_m}, alpha_f {self.alpha_f})")
        if self.dt > self.t_end:
            raise ValueError(f"time.dt: must not exceed t_end ({self.t_end:g} s)")
        return self


class SolverConfig(_Section):
    rtol: float = Field(1e-8, gt=0, lt=1)
    """Newton: ‖R‖ ≤ rtol ‖R₀‖ of each step."""
    atol: NonNegFloat = 1e-10
    """Newton: or ‖R‖ ≤ atol (N)."""
    max_it: int = Field(25, ge=1)
    """Newton iterations per step."""
    jacobian: Literal["modified", "full"] = "modified"
    """``full``: a fresh Jacobian every iteration; ``modified``: the last factorisation first."""
    linear: Literal["mumps", "bicgstab-ilu"] = "mumps"
    """Linear solver."""
    quadrature_degree: int = Field(4, ge=1, le=12)
    """Quadrature degree of the forms (and of the fibres)."""
    max_cuts: int = Field(4, ge=0)
    """Cuts of a step's (load, T_a) continuation."""

    def policy(self):
        from mefx.solid.policy import SolverPolicy

        return SolverPolicy(rtol=self.rtol, atol=self.atol, reference_scale=False,
                            max_it=self.max_it, linear=self.linear, jacobian=self.jacobian,
                            max_cuts=self.max_cuts, quadrature_degree=self.quadrature_degree)


class OutputConfig(_Section):
    progress_every_s: PositiveFloat = 30.0
    """A progress line at least this often (wall time, s)."""


class AnalysisConfig(_Section):
    points: PointsConfig | None = None
    """Tracked points and the cavity volume (points.csv; mesh_unit_m = 1: the mesh is in m)."""


class ElastodynamicsScenario(_Section):
    """The file's tables (module docstring)."""

    kind: Literal["elastodynamics"] = KIND
    name: str = "elastodynamics"
    """A name for the run."""
    description: str = ""
    case: Literal["0A", "0B", "1", "custom"] = "custom"
    """The benchmark's case the file states (a label in the summary and the figures)."""
    mesh: MeshConfig = MeshConfig()
    material: MaterialConfig = MaterialConfig()
    active: ActiveConfig = ActiveConfig()
    pressure: PressureConfig = PressureConfig()
    boundary: BoundaryConfig = BoundaryConfig()
    time: TimeConfig = TimeConfig()
    solver: SolverConfig = SolverConfig()
    output: OutputConfig = OutputConfig()
    analysis: AnalysisConfig = AnalysisConfig()

    @field_validator("name")
    @classmethod
    def _name(cls, v):
        if not v.strip():
            raise ValueError("give a name")
        return v

    @model_validator(mode="after")
    def _buildable(self):
        for section, build in (("active", self.active.law), ("pressure", self.pressure.law),
                               ("material", self.material.material)):
            try:
                build()
            except ValueError as e:
                raise ValueError(f"{section}: {e}") from None
        try:
            self.mesh.geometry()
        except Exception as e:               # GeometryError: one line naming the field
            raise ValueError(f"mesh: {e}") from None
        return self


def _message(err) -> str:
    """One pydantic error as ``section.key: message``; an unknown key lists the table's."""
    loc = [str(p) for p in err["loc"]]
    where = ".".join(loc) or "(top level)"
    if err["type"] == "extra_forbidden":
        cls = ElastodynamicsScenario
        for part in loc[:-1]:
            info = cls.model_fields.get(part)
            ann = info.annotation if info else None
            ann = next((a for a in getattr(ann, "__args__", ()) if isinstance(a, type)
                        and issubclass(a, BaseModel)), ann)
            cls = ann if isinstance(ann, type) and issubclass(ann, BaseModel) else None
            if cls is None:
                break
        allowed = f"; allowed: {', '.join(cls.model_fields)}" if cls else ""
        return f"{where}: unknown field{allowed}"
    msg = err["msg"].removeprefix("Value error, ")
    if "input" in err and err["type"] != "missing" and not isinstance(err["input"], dict):
        msg += f" (got {err['input']!r})"
    if where == "(top level)" and ":" in msg.split(" ")[0]:
        return msg                     # a rule across sections names its own key
    return f"{where}: {msg}"


def validate(data: dict, source: str = "elastodynamics scenario") -> ElastodynamicsScenario:
    """The scenario of parsed TOML ``data``; ScenarioError naming each bad key."""
    from pydantic import ValidationError

    from mefx.errors import ScenarioError

    try:
        return ElastodynamicsScenario.model_validate(data)
    except ValidationError as e:
        raise ScenarioError("\n".join(f"{source}: {_message(err)}" for err in e.errors())) \
            from None
