r"""The cardiac elastodynamics benchmark's two prescribed time laws (Aróstica, Nolte et al.,
*A software benchmark for cardiac elastodynamics*, CMAME 435 (2025) 117485): the Bestel
active stress τ(t) along the fibres and the cavity pressure p(t). Both are scalar,
linear relaxation equations

.. math::

    \dot y(t) = -\lambda(t)\,y(t) + s(t), \qquad y(0) = 0,

with a rate λ ≥ 0 (1/s) and a source s (Pa/s) built from smoothed switches

.. math::

    S^\pm(\Delta) = \tfrac12\left(1 \pm \tanh(\Delta/\gamma)\right).

:class:`BestelActiveStress` and :class:`BestelPressure` hold the benchmark's parameters
(each a field with the benchmark's name and default); ``rhs(t, y)`` is the right-hand side
and ``integrate(times)`` the solution at given times.

The integrator (:meth:`integrate`): the exponential midpoint rule, the exact solution of
the equation with λ and s frozen at the middle of each step,

.. math::

    y_{n+1} = e^{-\lambda_{n+1/2} h}\,y_n + h\,\varphi_1(-\lambda_{n+1/2} h)\,s_{n+1/2},
    \qquad \varphi_1(z) = (e^z - 1)/z,

second order in h, unconditionally stable and sign-preserving (y ≥ 0 from y₀ ≥ 0 with
s ≥ 0, whatever the step), at h ≤ 1 ms by default (the benchmark's Δt), with a step
ending on each time the rate's sign changes (where |·| and |·|₊ bend: :meth:`kinks`). The FEniCS
implementation of the benchmark (github.com/finsberg/cardiac_benchmark,
``activation_model.py`` and ``pressure_model.py``) integrates the same equations once over
[0, 1] s with scipy's Radau at its default tolerances and samples them at the
generalised-α times t_{n+1} − α_f Δt (α_f = 0.4, Δt = 1 ms): a solver that loads at those
times passes them to :meth:`integrate`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from mefx.checks import finite, nonnegative, positive

BENCHMARK_DT = 1e-3
"""The benchmark's time step (s)."""


def switch_on(delta, gamma: float):
    """S⁺(Δ) = ½ (1 + tanh(Δ/γ)): 0 before, 1 after Δ = 0, over a few γ (s)."""
    return 0.5 * (1.0 + np.tanh(np.asarray(delta, float) / gamma))


def switch_off(delta, gamma: float):
    """S⁻(Δ) = ½ (1 − tanh(Δ/γ)) = 1 − S⁺(Δ)."""
    return 0.5 * (1.0 - np.tanh(np.asarray(delta, float) / gamma))


def _phi1(z: np.ndarray) -> np.ndarray:
    """(e^z − 1)/z, 1 at z = 0, without the cancellation."""
    small = np.abs(z) < 1e-8
    safe = np.where(small, 1.0, z)
    return np.where(small, 1.0 + z / 2.0, np.expm1(safe) / safe)


class _Relaxation:
    """ẏ = −λ(t) y + s(t): the shared right-hand side and integrator; a law defines
    ``rates(t) -> (λ, s)`` and ``rate_sign(t)``, the signed rate (λ its absolute value)."""

    def rates(self, t):  # pragma: no cover - each law defines it
        raise NotImplementedError

    def rate_sign(self, t):  # pragma: no cover - each law defines it
        raise NotImplementedError

    def _check(self) -> None:
        owner = type(self).__name__
        for f in fields(self):
            finite(owner, f.name, getattr(self, f.name))
        positive(owner, "gamma", self.gamma)

    def rhs(self, t, y):
        """dy/dt = −λ(t) y + s(t) at time t (s), y in Pa; in Pa/s."""
        lam, src = self.rates(t)
        return -lam * np.asarray(y, float) + src

    def integrate(self, times, dt: float = BENCHMARK_DT, y0: float = 0.0) -> np.ndarray:
        """y at ``times`` (s, non-decreasing), starting from ``y0`` (Pa) at ``times[0]``,
        by the exponential midpoint rule at steps of at most ``dt`` (s): each interval
        between two sample times, and between them and the :meth:`kinks`, is cut into
        equal steps."""
        owner = type(self).__name__
        times = np.asarray(times, float)
        if times.ndim != 1 or times.size == 0 or not np.all(np.isfinite(times)):
            raise ValueError(f"{owner}.integrate: times must be a non-empty 1-D array of "
                             f"finite numbers (got shape {times.shape})")
        if np.any(np.diff(times) < 0):
            raise ValueError(f"{owner}.integrate: times must be non-decreasing")
        positive(owner, "integrate dt", dt)
        finite(owner, "integrate y0", y0)
        kinks = self.kinks(times[0], times[-1])
        # the segments between sample times and sign changes, each cut into equal steps
        pts = np.unique(np.r_[times, kinks])
        length = np.diff(pts)
        n = np.maximum(1, np.ceil(length / dt - 1e-9)).astype(int)
        h = np.repeat(length / n, n)
        first = np.repeat(np.cumsum(n) - n, n)
        mid = np.repeat(pts[:-1], n) + (np.arange(n.sum()) - first + 0.5) * h
        lam, src = (np.broadcast_to(x, mid.shape) for x in self.rates(mid))
        decay = np.exp(-lam * h)
        gain = h * _phi1(-lam * h) * src
        at_pts = np.empty(pts.size)
        at_pts[0] = y = float(y0)
        ends = set((np.cumsum(n) - 1).tolist())
        k = 1
        for i, (e, g) in enumerate(zip(decay.tolist(), gain.tolist())):
            y = e * y + g
            if i in ends:
                at_pts[k] = y
                k += 1
        return at_pts[np.searchsorted(pts, times)]

    def kinks(self, t0: float, t1: float) -> np.ndarray:
        """The times in (t0, t1) where the law's rate changes sign (s): there |·| and
        |·|₊ bend, and :meth:`integrate` ends a step on each, so that every step sees
        smooth coefficients (its second order holds across them). Sign changes are
        sought on a grid of γ/8 and refined by bisection to 1e-14 s."""
        if not t1 > t0:
            return np.empty(0)
        grid = np.linspace(t0, t1, max(2, math.ceil((t1 - t0) / (self.gamma / 8)) + 1))
        r = self.rate_sign(grid)
        found = grid[1:-1][r[1:-1] == 0.0].tolist()
        for i in np.flatnonzero(np.sign(r[:-1]) * np.sign(r[1:]) < 0):
            lo, hi = grid[i], grid[i + 1]
            s_lo = np.sign(r[i])
            while hi - lo > 1e-14:
                mid = 0.5 * (lo + hi)
                if np.sign(self.rate_sign(mid)) == s_lo:
                    lo = mid
                else:
                    hi = mid
            found.append(0.5 * (lo + hi))
        return np.asarray(sorted(found))


@dataclass(frozen=True)
class BestelActiveStress(_Relaxation):
    r"""The benchmark's active stress τ (Pa) along the fibres (Bestel, Clément and Sorine
    2001):

    .. math::

        \dot\tau = -|a(t)|\,\tau + \sigma_0\,|a(t)|_+, \qquad
        a(t) = \alpha_{max} f(t) + \alpha_{min} (1 - f(t)), \qquad
        f(t) = S^+(t - t_{sys})\, S^-(t - t_{dias}),

    |a|₊ = max(a, 0). Fields: ``t_sys``, ``t_dias`` (s), the switches' width ``gamma``
    (s), the rates ``alpha_max``, ``alpha_min`` (1/s) and the contractility ``sigma_0``
    (Pa). In systole (f ≈ 1) τ rises toward σ₀ at the rate α_max; elsewhere a ≈ α_min < 0
    and τ decays at the rate |α_min|; τ peaks where a(t) crosses zero, just before t_dias.
    """

    t_sys: float = 0.16
    t_dias: float = 0.484
    gamma: float = 0.005
    alpha_max: float = 5.0
    alpha_min: float = -30.0
    sigma_0: float = 150e3

    def __post_init__(self):
        self._check()
        nonnegative(type(self).__name__, "sigma_0", self.sigma_0)
        if not self.t_sys < self.t_dias:
            raise ValueError(f"BestelActiveStress.t_dias must be after t_sys "
                             f"(got t_sys={self.t_sys!r}, t_dias={self.t_dias!r})")

    def f(self, t):
        """The systole indicator f(t) = S⁺(t − t_sys) S⁻(t − t_dias), in [0, 1]."""
        return switch_on(np.asarray(t, float) - self.t_sys, self.gamma) * \
            switch_off(np.asarray(t, float) - self.t_dias, self.gamma)

    def a(self, t):
        """The activation rate a(t) = α_max f + α_min (1 − f) (1/s)."""
        f = self.f(t)
        return self.alpha_max * f + self.alpha_min * (1.0 - f)

    def rate_sign(self, t):
        return self.a(t)

    def rates(self, t):
        a = self.a(t)
        return np.abs(a), self.sigma_0 * np.maximum(a, 0.0)


@dataclass(frozen=True)
class BestelPressure(_Relaxation):
    r"""The benchmark's cavity pressure p (Pa), a Bestel-like law with a preload:

    .. math::

        \dot p = -|b(t)|\,p + \sigma_{mid}\,|b(t)|_+ + \sigma_{pre}\,|g_{pre}(t)|,
        \qquad b(t) = a_{pre}(t) + \alpha_{pre}\, g_{pre}(t) + \alpha_{mid},

        a_{pre} = \alpha_{max} f_{pre} + \alpha_{min} (1 - f_{pre}), \quad
        f_{pre} = S^+(t - t_{sys,pre})\, S^-(t - t_{dias,pre}), \quad
        g_{pre} = S^-(t - t_{dias,pre}).

    Fields: ``t_sys_pre``, ``t_dias_pre``, ``gamma`` (s), ``alpha_max``, ``alpha_min``,
    ``alpha_pre``, ``alpha_mid`` (1/s), ``sigma_pre``, ``sigma_mid`` (Pa); the defaults are
    the monoventricle's (:meth:`monoventricle`). Before systole b ≈ α_min + α_pre + α_mid
    and p settles toward the preload σ_pre/|b|; in systole b ≈ α_max + α_pre + α_mid and p
    rises toward σ_mid + σ_pre/b; after t_dias_pre it decays at the rate |α_min + α_mid|.
    """

    t_sys_pre: float = 0.17
    t_dias_pre: float = 0.484
    gamma: float = 0.005
    alpha_max: float = 5.0
    alpha_min: float = -30.0
    alpha_pre: float = 5.0
    alpha_mid: float = 1.0
    sigma_pre: float = 7e3
    sigma_mid: float = 16e3

    def __post_init__(self):
        self._check()
        nonnegative(type(self).__name__, "sigma_pre", self.sigma_pre)
        nonnegative(type(self).__name__, "sigma_mid", self.sigma_mid)
        if not self.t_sys_pre < self.t_dias_pre:
            raise ValueError(f"BestelPressure.t_dias_pre must be after t_sys_pre "
                             f"(got t_sys_pre={self.t_sys_pre!r}, t_dias_pre={self.t_dias_pre!r})")

    @classmethod
    def monoventricle(cls) -> "BestelPressure":
        """The monoventricle's cavity (the defaults): σ_pre 7 kPa, σ_mid 16 kPa, α_pre 5,
        α_mid 1."""
        return cls()

    @classmethod
    def biventricle_lv(cls) -> "BestelPressure":
        """The biventricle's left cavity: σ_pre 12 kPa, σ_mid 16 kPa, α_pre 5, α_mid 15."""
        return cls(alpha_pre=5.0, alpha_mid=15.0, sigma_pre=12e3, sigma_mid=16e3)

    @classmethod
    def biventricle_rv(cls) -> "BestelPressure":
        """The biventricle's right cavity: σ_pre 3 kPa, σ_mid 4 kPa, α_pre 1, α_mid 10 (as
        the FEniCS implementation's ``default_rv_parameters_benchmark2`` has them; its
        docstring prints α_pre 5)."""
        return cls(alpha_pre=1.0, alpha_mid=10.0, sigma_pre=3e3, sigma_mid=4e3)

    def f_pre(self, t):
        """f_pre(t) = S⁺(t − t_sys_pre) S⁻(t − t_dias_pre), in [0, 1]."""
        t = np.asarray(t, float)
        return (switch_on(t - self.t_sys_pre, self.gamma)
                * switch_off(t - self.t_dias_pre, self.gamma))

    def g_pre(self, t):
        """g_pre(t) = S⁻(t − t_dias_pre): 1 until diastole, then 0."""
        return switch_off(np.asarray(t, float) - self.t_dias_pre, self.gamma)

    def b(self, t):
        """The rate b(t) = a_pre + α_pre g_pre + α_mid (1/s)."""
        f = self.f_pre(t)
        a_pre = self.alpha_max * f + self.alpha_min * (1.0 - f)
        return a_pre + self.alpha_pre * self.g_pre(t) + self.alpha_mid

    def rate_sign(self, t):
        return self.b(t)

    def rates(self, t):
        b = self.b(t)
        source = self.sigma_mid * np.maximum(b, 0.0) + self.sigma_pre * np.abs(self.g_pre(t))
        return np.abs(b), source
