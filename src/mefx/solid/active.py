"""Active stress: the second Piola–Kirchhoff stress S_a of an active tension T_a (stress units
of the material; the paper's T_a is nondimensional, mefx.mef).

- ``J-Cinv``: S_a = T_a J C⁻¹, a Cauchy T_a I, hydrostatic (the paper's reading; on an
  incompressible solid the pressure takes it all, so T_a does not move the solid);
- ``Cinv``: S_a = T_a C⁻¹ (the paper's literal Step 2; hydrostatic too while J = 1);
- ``fibre``: S_a = T_a (f0⊗f0 + η (I − f0⊗f0)), η = ``transverse`` (0: along the fibres
  only; Land et al. 2015 problem 3: η = 0).
"""

from __future__ import annotations

from dataclasses import dataclass


ACTIVE_KINDS = ("J-Cinv", "Cinv", "fibre")
HYDROSTATIC = ("J-Cinv", "Cinv")


@dataclass(frozen=True)
class ActiveStress:
    """S_a of T_a (a UFL scalar, the solid's T_a field) by ``kind`` (module docstring)."""

    kind: str = "J-Cinv"
    transverse: float = 0.0

    def __post_init__(self):
        if self.kind not in ACTIVE_KINDS:
            raise ValueError(f"active stress must be one of {ACTIVE_KINDS}, got {self.kind!r}")
        if self.kind != "fibre" and self.transverse != 0.0:
            raise ValueError(f"a transverse part needs the fibre active stress, not {self.kind!r}")
        if not 0.0 <= self.transverse <= 1.0:
            raise ValueError(f"the transverse fraction must be in [0, 1], got {self.transverse}")

    @property
    def hydrostatic(self) -> bool:
        return self.kind in HYDROSTATIC

    def pk2(self, F, Ta, f0):
        import ufl

        C = F.T * F
        if self.kind == "J-Cinv":
            return Ta * ufl.det(F) * ufl.inv(C)
        if self.kind == "Cinv":
            return Ta * ufl.inv(C)
        ff = ufl.outer(f0, f0)
        if self.transverse == 0.0:
            return Ta * ff
        return Ta * (ff + self.transverse * (ufl.Identity(ufl.shape(F)[0]) - ff))
