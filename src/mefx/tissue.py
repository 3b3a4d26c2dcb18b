"""Tissue in physical units: the monodomain diffusion tensor from conductivities.

    χ C_m ∂V/∂t = ∇·(σ ∇V) − χ C_m I_ion + I_stim          (per volume)
    ⇒  ∂V/∂t = ∇·(D ∇V) − I_ion + I_stim / (χ C_m),   D = σ / (χ C_m)

with σ = σ_t I + (σ_l − σ_t) f0 ⊗ f0 for a fibre direction f0 (σ_l f0⊗f0 + σ_t s0⊗s0 +
σ_n n0⊗n0 with a sheet conductivity σ_n and the sheet and normal directions), and each monodomain
conductivity either given or the harmonic mean σ_i σ_e / (σ_i + σ_e) of an intracellular
and an extracellular one. Units: χ in 1/cm, C_m in µF/cm², σ in S/cm (any unit pint can
convert, given as strings such as "0.17 S/m"), D in cm²/ms, a volume stimulus in µA/cm³
becomes µA/µF (= mV/ms, the unit of dV/dt of a model in mV and ms).

The paper's nondimensional Fenton–Karma path does not use this: it states D0 directly.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from mefx.checks import finite, positive
from mefx.errors import UnitError

UNITS = {"chi": "1/cm", "cm": "uF/cm**2", "sigma": "S/cm", "stimulus": "uA/cm**3"}
WHAT = {"chi": "a surface-to-volume ratio", "cm": "a capacitance per area",
        "sigma": "a conductivity", "stimulus": "a current per volume"}


@lru_cache(maxsize=1)
def _registry():
    import pint

    return pint.UnitRegistry()


def quantity(text: str, kind: str) -> float:
    """``text`` (a number and a unit) in mefx's unit for ``kind`` (see ``UNITS``)."""
    import pint

    if not isinstance(text, str):
        raise UnitError(f"give a value with its unit, e.g. \"{_example(kind)}\"")
    try:
        q = _registry().Quantity(text)
    except (pint.errors.UndefinedUnitError, pint.errors.DefinitionSyntaxError, ValueError,
            AttributeError, TypeError) as e:
        raise UnitError(f"cannot read as a quantity: {e}") from None
    try:
        value = float(q.to(UNITS[kind]).magnitude)
    except pint.errors.DimensionalityError:
        raise UnitError(f"not {WHAT[kind]} (a unit like {UNITS[kind]})") from None
    if not value > 0:
        raise UnitError("must be > 0")
    return value


def _example(kind: str) -> str:
    return {"chi": "1400 /cm", "cm": "1 uF/cm^2", "sigma": "0.17 S/m",
            "stimulus": "50000 uA/cm^3"}[kind]


def harmonic(sigma_i: float, sigma_e: float) -> float:
    """The monodomain conductivity of an intracellular/extracellular pair."""
    return sigma_i * sigma_e / (sigma_i + sigma_e)


@dataclass(frozen=True)
class Tissue:
    r"""Monodomain tissue: D = (σ_t I + (σ_l − σ_t) f0⊗f0) / (χ C_m)   [cm²/ms]

    χ [1/cm], C_m [µF/cm²], σ_l, σ_t [S/cm] along and across the fibre f0. Defaults: the
    Niederer et al. 2011 benchmark (σ the harmonic means of 0.17/0.62 and 0.019/0.24 S/m,
    χ = 1400 /cm, C_m = 1 µF/cm²).
    """

    chi: float = 1400.0
    cm: float = 1.0
    sigma_l: float = harmonic(0.17, 0.62) / 100
    sigma_t: float = harmonic(0.019, 0.24) / 100
    fibre: tuple[float, ...] = (1.0, 0.0)
    sigma_n: float | None = None

    def __post_init__(self):
        for name in ("chi", "cm", "sigma_l", "sigma_t") + (("sigma_n",) if self.sigma_n is not None else ()):
            positive("Tissue", name, getattr(self, name))
        if not (isinstance(self.fibre, (tuple, list, np.ndarray)) and len(self.fibre) in (2, 3)):
            raise ValueError(f"Tissue.fibre must be 2 or 3 components (got {self.fibre!r})")
        for k, c in enumerate(self.fibre):
            finite("Tissue", f"fibre[{k}]", c)
        if not np.linalg.norm(self.fibre) > 0:
            raise ValueError(f"Tissue.fibre must not be zero (got {self.fibre!r})")

    @property
    def _scale(self) -> float:
        """1/(χ C_m) with S/µF = 1e3 /ms: D [cm²/ms] = 1e3 σ [S/cm] / (χ C_m)."""
        return 1e3 / (self.chi * self.cm)

    @property
    def d_l(self) -> float:
        return self.sigma_l * self._scale

    @property
    def d_t(self) -> float:
        return self.sigma_t * self._scale

    @property
    def d_n(self) -> float | None:
        return None if self.sigma_n is None else self.sigma_n * self._scale

    def tensor(self) -> np.ndarray:
        if self.sigma_n is not None:
            raise ValueError("a sheet conductivity needs the sheet directions: use a fibre "
                             "field (FibreDiffusion)")
        f = np.asarray(self.fibre, dtype=float)
        f = f / np.linalg.norm(f)
        return self.d_t * np.eye(len(f)) + (self.d_l - self.d_t) * np.outer(f, f)

    def stimulus_rate(self, per_volume: float) -> float:
        """A stimulus current per volume [µA/cm³] as a rate of V [µA/µF = mV/ms]."""
        return per_volume / (self.chi * self.cm)


@dataclass(frozen=True)
class FibreDiffusion:
    """The tissue's D on a fibre field (:mod:`mefx.geometry.fibres`): built on the mesh,

        D = d_t I + (d_l − d_t) f̂⊗f̂          or   d_l f̂⊗f̂ + d_t ŝ⊗ŝ + d_n n̂⊗n̂ (σ_n given),

    with the nodal fields interpolated and renormalised at the quadrature points."""

    tissue: Tissue
    fibres: object

    def on_mesh(self, V) -> tuple[object, dict]:
        """(the UFL tensor, the fibre Functions by name) on V's mesh."""
        import ufl

        fields = self.fibres.build(V)
        named = {f.name: f for f in fields}
        t = self.tissue
        unit = [f / ufl.sqrt(ufl.inner(f, f)) for f in fields]
        f = unit[0]
        gdim = V.mesh.geometry.dim
        if t.sigma_n is None:
            return t.d_t * ufl.Identity(gdim) + (t.d_l - t.d_t) * ufl.outer(f, f), named
        if len(unit) < 3:
            raise ValueError("a sheet conductivity (sigma_n) needs fibres with s0 and n0")
        s, n = unit[1], unit[2]
        return (t.d_l * ufl.outer(f, f) + t.d_t * ufl.outer(s, s) + t.d_n * ufl.outer(n, n),
                named)
