"""Stress-assisted diffusion (docs: model, §Mechano-electric feedback).

Spatial tensor, σ the Cauchy stress:

    d = D_tissue + D1 σ + D2 σ²                               [cm²/ms]
    D_tissue = D0 I (the paper), or D0 I + (D_f − D0) f ⊗ f along the deformed fibre
               f = F f0 / λ, λ = |F f0| (``d_fibre`` = D_f)

pulled back to the reference configuration, S the total second Piola–Kirchhoff stress
(F⁻¹ f ⊗ f F⁻ᵀ = f0 ⊗ f0 / λ²):

    exact:  D = J F⁻¹ d F⁻ᵀ = J D0 C⁻¹ + J (D_f − D0) f0⊗f0/λ² + D1 S + (D2/J) S C S
            (default)
    paper:  D = D0 C⁻¹ + (D_f − D0) f0⊗f0/λ² + (D1/J) S + (D2/J²) S²
            (the paper's eq., its typo D1 → D2 in the last term fixed)

D1 in cm²/ms per stress unit, D2 per stress unit². d must stay symmetric positive definite;
:func:`check_positive_definite` finds where it does not.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mefx.errors import IndefiniteDiffusion  # noqa: F401 (its old home)

PULLBACKS = ("exact", "paper")
D2_RULES = ("table", "tenth", "zero")


@dataclass(frozen=True)
class StressAssistedDiffusion:
    d0: float = 1e-3
    d1: float = 0.0
    d2: float = 1e-5
    pullback: str = "exact"
    d_fibre: float | None = None

    def __post_init__(self):
        if self.pullback not in PULLBACKS:
            raise ValueError(f"pull-back must be one of {PULLBACKS}, got {self.pullback!r}")
        if not self.d0 > 0:
            raise ValueError(f"D0 must be > 0, got {self.d0}")
        if self.d_fibre is not None and not self.d_fibre > 0:
            raise ValueError(f"D along the fibre must be > 0, got {self.d_fibre}")

    @classmethod
    def with_d2_rule(cls, d0: float, d1: float, rule: str = "table", d2: float = 1e-5,
                     pullback: str = "exact", d_fibre: float | None = None
                     ) -> "StressAssistedDiffusion":
        """D2 by its [choice] (docs: reproduction, §The ambiguities): ``table`` (D2 as
        given, default +1e-5), ``tenth`` (D2 = D1/10, the text's "one order of magnitude
        smaller") or ``zero``."""
        if rule not in D2_RULES:
            raise ValueError(f"D2 rule must be one of {D2_RULES}, got {rule!r}")
        value = {"table": d2, "tenth": d1 / 10, "zero": 0.0}[rule]
        return cls(d0, d1, value, pullback, d_fibre)

    def unloaded(self, f0: tuple[float, ...], dim: int):
        """D of the reference state with no stress: D0, or the fibre tensor as a matrix."""
        if self.d_fibre is None:
            return self.d0
        f = np.asarray(f0, dtype=float)
        return (self.d0 * np.eye(dim) + (self.d_fibre - self.d0) * np.outer(f, f)).tolist()

    @property
    def is_stress_free(self) -> bool:
        return self.d1 == 0.0 and self.d2 == 0.0

    def spatial(self, sigma):
        import ufl

        I = ufl.Identity(ufl.shape(sigma)[0])
        return self.d0 * I + self.d1 * sigma + self.d2 * sigma * sigma

    def reference(self, F, S, f0=None):
        import ufl

        C = F.T * F
        J = ufl.det(F)
        Cinv = ufl.inv(C)
        tissue = self.d0 * Cinv
        if self.d_fibre is not None:
            tissue += (self.d_fibre - self.d0) * ufl.outer(f0, f0) / ufl.inner(f0, C * f0)
        if self.pullback == "exact":
            return J * tissue + self.d1 * S + (self.d2 / J) * S * C * S
        return tissue + (self.d1 / J) * S + (self.d2 / J ** 2) * S * S

    def spatial_array(self, sigma: np.ndarray) -> np.ndarray:
        """d for an array of stresses (..., d, d)."""
        I = np.eye(sigma.shape[-1])
        return self.d0 * I + self.d1 * sigma + self.d2 * sigma @ sigma


def symmetric_eigenvalues(T: np.ndarray) -> np.ndarray:
    """Eigenvalues (ascending) of the symmetric parts of an array of 2 × 2 (closed form)
    or 3 × 3 tensors."""
    if T.shape[-1] != 2:
        return np.linalg.eigvalsh(0.5 * (T + np.swapaxes(T, -1, -2)))
    a, d = T[..., 0, 0], T[..., 1, 1]
    b = 0.5 * (T[..., 0, 1] + T[..., 1, 0])
    mean, radius = 0.5 * (a + d), np.hypot(0.5 * (a - d), b)
    return np.stack([mean - radius, mean + radius], axis=-1)


@dataclass(frozen=True)
class Definiteness:
    """The smallest eigenvalue of a tensor field, where it is, and how much of the domain
    is indefinite."""

    min_eigenvalue: float
    location: tuple[float, ...]
    indefinite_fraction: float

    @property
    def ok(self) -> bool:
        return self.min_eigenvalue > 0

    def describe(self, what: str = "D") -> str:
        where = ", ".join(f"{c:.4g}" for c in self.location)
        return (f"{what} is not positive definite: smallest eigenvalue "
                f"{self.min_eigenvalue:.4g} at ({where}) cm (reference), "
                f"{100 * self.indefinite_fraction:.3g} % of the slab indefinite")


def check_positive_definite(T: np.ndarray, midpoints: np.ndarray, areas: np.ndarray,
                            comm=None) -> Definiteness:
    """Over cells (owned ones only: pass those), collective when ``comm`` is given."""
    lam = symmetric_eigenvalues(T)[..., 0] if len(T) else np.empty(0)
    i = int(np.argmin(lam)) if len(lam) else -1
    local = (float(lam[i]) if i >= 0 else np.inf,
             tuple(map(float, midpoints[i])) if i >= 0 else (np.nan,) * midpoints.shape[-1])
    bad, total = float(areas[lam <= 0].sum()), float(areas.sum())
    if comm is not None and comm.size > 1:
        candidates = comm.allgather(local)
        local = min(candidates, key=lambda c: c[0])
        bad, total = comm.allreduce(bad), comm.allreduce(total)
    return Definiteness(local[0], local[1], bad / total if total else 0.0)
