"""Mechano-electric feedback at the nodes: the stretch-activated current and the active
tension (docs: model, §Mechano-electric feedback), advanced with the ionic model in Step 1 of the
time loop (docs: model, §Time stepping).

Both are written, as in the paper, for a potential u from 0 (rest) to 1 (peak). For a
cell model in other units (a gotranx or CellML model in mV) a ``potential_range``
(V_rest, V_peak) maps its potential V onto that scale, ũ = (V − V_rest)/(V_peak − V_rest):
T_a follows ũ, and the SAC enters the model's own potential equation as

    dV/dt = … + (V_peak − V_rest) G_s H(λ − 1)(λ − 1)(u_sac − ũ)      [V units / ms]

i.e. the paper's nondimensional current in the model's potential per ms, the same
units as the stimulus and the ionic currents of dV/dt (with [tissue], currents per area
over C_m). The default range (0, 1) is the identity (Fenton–Karma).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from mefx.checks import finite, nonnegative, positive


@dataclass(frozen=True)
class StretchActivatedCurrent:
    r"""I_sac = G_s H(λ − 1) (λ − 1) (u_sac − u)   [1/ms, nondimensional u]

    λ = abs(F f0) the fibre stretch (√C11 for f0 = e1), G_s ∈ [0, 0.25] (paper), u_sac = 0.4;
    for a model in other potential units see the module's docstring.
    """

    gs: float = 0.0
    u_sac: float = 0.4

    def __post_init__(self):
        # G_s < 0 would make the channel pull u away from u_sac: not a conductance
        nonnegative("StretchActivatedCurrent", "gs", self.gs)
        finite("StretchActivatedCurrent", "u_sac", self.u_sac)

    def current(self, lam: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.gs * np.maximum(lam - 1.0, 0.0) * (self.u_sac - u)


@dataclass(frozen=True)
class ActiveTension:
    r"""dT_a/dt = ε(u) (k_Ta u − T_a),  ε = ε0 for u < u_switch, 10 ε0 otherwise

    k_Ta = 9.58 (stress units), ε0 = 0.1 /ms, u_switch = 0.005, T_a(0) = 0.2. Forward
    Euler from the values at t^n.

    k_Ta ≥ 0 (0: no active tension; a negative one would push where the muscle pulls),
    ε0 > 0 (a rate: T_a relaxes towards k_Ta u, and blows up for ε0 < 0), u_switch and
    T_a(0) finite.
    """

    k_ta: float = 9.58
    eps0: float = 0.1
    u_switch: float = 0.005
    initial: float = 0.2

    def __post_init__(self):
        nonnegative("ActiveTension", "k_ta", self.k_ta)
        positive("ActiveTension", "eps0", self.eps0)
        finite("ActiveTension", "u_switch", self.u_switch)
        finite("ActiveTension", "initial", self.initial)


@numba.njit(cache=True, nogil=True)
def _mef_step(u, lam, ta, i_ext, dt, gs, u_sac, k_ta, eps0, u_switch, v_rest, v_span, i_extra):
    """i_extra = I_ext + I_sac(λ^n, u^n); T_a advanced in place."""
    for i in range(u.shape[0]):
        ui = (u[i] - v_rest) / v_span
        stretch = lam[i] - 1.0
        i_extra[i] = i_ext[i] + (v_span * gs * stretch * (u_sac - ui) if stretch > 0.0 else 0.0)
        eps = eps0 if ui < u_switch else 10.0 * eps0
        ta[i] += dt * eps * (k_ta * ui - ta[i])


class FeedbackStep:
    """The MEF part of Step 1 (compiled once): adds I_sac to the applied current and
    advances T_a, both from u^n and λ^n."""

    def __init__(self, sac: StretchActivatedCurrent, active: ActiveTension,
                 potential_range: tuple[float, float] = (0.0, 1.0)):
        self.sac, self.active = sac, active
        v_rest, v_peak = map(float, potential_range)
        if not v_peak > v_rest:
            raise ValueError(f"potential range needs rest < peak, got {potential_range}")
        self._args = (float(sac.gs), float(sac.u_sac), float(active.k_ta), float(active.eps0),
                      float(active.u_switch), v_rest, v_peak - v_rest)
        one = np.ones(1)
        _mef_step(one, one.copy(), one.copy(), one.copy(), 0.1, *self._args, one.copy())

    def __call__(self, u, lam, ta, i_ext, dt, i_extra) -> None:
        _mef_step(u, lam, ta, i_ext, dt, *self._args, i_extra)


CASES: dict[str, dict[str, float]] = {
    "A": {"d1": 0.0, "gs": 0.0},
    "B": {"d1": -0.75e-4, "gs": 0.0},
    "C": {"d1": 0.0, "gs": 0.125},
    "D": {"d1": -0.75e-4, "gs": 0.125},
}
"""The paper's cases (docs: reproduction, §The experiments, item 3, the S1-S2 table): SAD
strength D1 and SAC conductance G_s."""
