"""A cardiac model: a strain energy (:mod:`mefx.solid.materials`), an active stress
(:mod:`mefx.solid.active`) and a volumetric treatment.

Incompressible (Taylor–Hood: P2/P1 on simplices, Q2/Q1 on hexahedra; unknowns u, p):

    S = 2 ∂Ψ/∂C − p J C⁻¹ + S_a,    ∫ F S : ∇v dX = (loads),    ∫ q (J − 1) dX = 0.

Nearly incompressible (``Penalty(κ)``, displacement only): Ψ(C̄) + κ/2 (J − 1)² with the
isochoric C̄ = J^(−2/3) C, so the reference state is stress-free for every material and the
answer differs from the incompressible one by O(μ/κ):

    S = 2 ∂Ψ(C̄)/∂C + κ (J − 1) J C⁻¹ + S_a.

Compressible (``Compressible()``, displacement only): the material carries its own
volumetric energy (``material.compressible``, e.g. the elastodynamics benchmark's
:class:`~mefx.solid.materials.BenchmarkHolzapfelOgden` with its κ/4 (J² − 1 − 2 ln J)), so
its Ψ is read on C itself and nothing is added:

    S = 2 ∂Ψ(C)/∂C + S_a.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from mefx.checks import integer, positive
from mefx.solid.active import ActiveStress
from mefx.solid.materials import MooneyRivlin, pk2


@dataclass(frozen=True)
class Incompressible:
    """Taylor–Hood of displacement degree ``degree`` (pressure degree − 1)."""

    degree: int = 2

    def __post_init__(self):
        integer("Incompressible", "degree", self.degree, 1)
        if self.degree < 2:
            raise ValueError(f"Taylor–Hood needs displacement degree >= 2, got {self.degree}")


@dataclass(frozen=True)
class Penalty:
    """Ψ(C̄) + κ/2 (J − 1)², κ in the material's stress units; Lagrange of ``degree``."""

    kappa: float
    degree: int = 2

    def __post_init__(self):
        positive("Penalty", "kappa", self.kappa)
        integer("Penalty", "degree", self.degree, 1)


@dataclass(frozen=True)
class Compressible:
    """Ψ(C) as the material writes it, with its own volumetric term (module docstring);
    Lagrange of ``degree``, displacement only."""

    degree: int = 2

    def __post_init__(self):
        integer("Compressible", "degree", self.degree, 1)


VOLUMETRIC = (Incompressible, Penalty, Compressible)


@dataclass(frozen=True)
class CardiacModel:
    """``material`` + ``active`` (None: passive) + ``volumetric``. The paper's slab is the
    default: Mooney–Rivlin (6, 2) with the hydrostatic T_a J C⁻¹, incompressible."""

    material: object = field(default_factory=MooneyRivlin)
    active: ActiveStress | None = field(default_factory=ActiveStress)
    volumetric: Incompressible | Penalty | Compressible = field(default_factory=Incompressible)

    def __post_init__(self):
        if not callable(getattr(self.material, "strain_energy", None)):
            raise ValueError(f"CardiacModel.material must be a material with a strain_energy "
                             f"(got {type(self.material).__name__})")
        if not (self.active is None or isinstance(self.active, ActiveStress)):
            raise ValueError(f"CardiacModel.active must be an ActiveStress or None "
                             f"(got {type(self.active).__name__})")
        if not isinstance(self.volumetric, VOLUMETRIC):
            raise ValueError(f"CardiacModel.volumetric must be Incompressible(), Penalty(kappa) "
                             f"or Compressible() (got {type(self.volumetric).__name__})")
        if isinstance(self.volumetric, Compressible) \
                and not getattr(self.material, "compressible", False):
            raise ValueError(f"CardiacModel.volumetric: Compressible() adds no volumetric term "
                             f"and {type(self.material).__name__} has none of its own; use "
                             f"Penalty(kappa) or Incompressible()")

    @property
    def incompressible(self) -> bool:
        return isinstance(self.volumetric, Incompressible)

    @property
    def active_kind(self) -> str | None:
        return None if self.active is None else self.active.kind

    @property
    def tension_moves_solid(self) -> bool:
        """False where T_a only shifts the pressure (a hydrostatic S_a on an incompressible
        solid): then the state is a function of the load alone (the load-path scheme)."""
        return not (self.active is None or (self.incompressible and self.active.kind == "J-Cinv"))

    def pk2(self, F, p, Ta, fibres):
        """The total S of (F, p, T_a): passive, volumetric and active parts (module
        docstring); ``fibres`` (f0, s0, n0) UFL vectors or None."""
        import ufl

        J = ufl.det(F)
        if self.incompressible:
            S = pk2(self.material, F, fibres) - p * J * ufl.inv(F.T * F)
        elif isinstance(self.volumetric, Compressible):
            S = pk2(self.material, F, fibres)
        else:
            C = ufl.variable(F.T * F)
            Cbar = ufl.det(C) ** (-1.0 / ufl.shape(C)[0]) * C
            S = ufl.sym(2 * ufl.diff(self.material.strain_energy(Cbar, fibres), C))
            S = S + self.volumetric.kappa * (J - 1) * J * ufl.inv(F.T * F)
        if self.active is not None:
            f0 = fibres[0] if fibres else None
            if f0 is None and self.active.kind == "fibre":
                raise ValueError("a fibre active stress needs fibres")
            S = S + self.active.pk2(F, Ta, f0)
        return S
