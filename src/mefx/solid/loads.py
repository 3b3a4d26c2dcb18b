"""The solid's load factors: each loaded boundary condition's data is its base value times
a factor (set directly, as one common factor, or by the conditions' time laws at t), the
factors of the last converged state, and the boundary data they give."""

from __future__ import annotations

import numpy as np


class LoadFactors:
    """Mixin of :class:`~mefx.solid.problem.Solid` over its ``_loads``: [(bc, [(Constant,
    base value, label)])], one entry per loaded condition in the order of ``bcs``."""

    def set_factors(self, factors) -> None:
        """Each loaded condition's factor (in the order of ``bcs``); no solve."""
        self.factors = np.array(factors, dtype=float).reshape(len(self._loads))
        for f, (bc, consts) in zip(self.factors, self._loads):
            for c, base, _ in consts:
                c.value = f * base

    def set_load(self, s: float) -> None:
        """Every loaded condition at load factor s (no solve)."""
        self.set_factors(np.full(len(self._loads), float(s)))

    def factors_at(self, t: float) -> np.ndarray:
        """The factors of the conditions' time laws at t (law None: 1)."""
        return np.array([bc.law.factor(t) if bc.law is not None else 1.0 for bc, _ in self._loads])

    def set_time(self, t: float) -> None:
        """Every loaded condition at its time law's factor at t (no solve)."""
        self.set_factors(self.factors_at(t))

    @staticmethod
    def _scalar(factors: np.ndarray) -> float:
        if len(factors) == 0:
            return 0.0
        return float(factors[0]) if np.all(factors == factors[0]) else float("nan")

    @property
    def load(self) -> float:
        """The common load factor (nan when the conditions' factors differ)."""
        return self._scalar(self.factors)

    @property
    def converged_load(self) -> float:
        return self._scalar(self.converged_factors)

    @converged_load.setter
    def converged_load(self, s: float) -> None:
        self.converged_factors = np.full(len(self._loads), float(s))

    def boundary_data(self) -> dict:
        """The loaded conditions' current values by ``region.component`` (``.traction``,
        ``.pressure``)."""
        return {label: np.asarray(c.value).tolist() for _, consts in self._loads
                for c, _, label in consts}
