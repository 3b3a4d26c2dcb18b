"""Meander of one spiral tip: how large its core is, how fast it drifts, how often it
turns and what shape its path has (circular, epicycloidal/hypocycloidal "flower", or
erratic), from a trajectory t (ms), x, y (cm) such as :class:`mefx.analysis.tips.Trajectory`
holds. Pure numpy/scipy.

Rows with a NaN (the tip was lost) are dropped; z = x + i y. A step longer than
``GAP_FACTOR`` (3) times the median step is a gap. Uniform series (step: the median step)
interpolate linearly; no period window that touches a gap is used, and the periodogram
sees zeros inside gaps.

Metrics (T: the span of the samples)
------------------------------------
- ``hull_area_cm2``: area of the convex hull of the points (0 for < 3 or collinear
  points); ``comoving_hull_area_cm2``: the same for z − v (t − t₀), the path in the frame
  moving with the drift v (the core itself when the tip drifts).
- Winding: θ = unwrapped arg(z − ℓ(t)), ℓ(t) first the least-squares line a + b t of
  z(t), then (twice) the centre line c̄ + v t below (an incomplete last turn tilts the
  line of z). Over the steps R that are not gaps: ω = Σ_R Δθ / Σ_R Δt (rad/ms),
  ``period_ms`` P = 2π/|ω|, ``direction`` = sign ω (+1 counter-clockwise),
  ``turns`` = |ω| T / 2π, ``rotation_coherence`` κ = |Σ_R Δθ| / Σ_R |Δθ| (1: the tip never
  turns back about its centre; a Brownian walk gives κ ≲ 0.1).
- Drift: the centre c(τ) = (1/P) ∫_{τ−P/2}^{τ+P/2} z dt (running mean over one period,
  which cancels the rotation) on the uniform grid τ ∈ [t₀ + P/2, t_end − P/2];
  c̄ + v t its least-squares line, v = (vx, vy) in cm/s, ``drift_speed`` |v|. Without a
  period (fewer than 2 turns), or when 2P > T, the least-squares line of z(t) itself.
- Shape, on the drift-corrected ζ = z − (c̄ + v t): ``radius_mean_cm`` = mean |ζ|,
  ``radius_cv`` = std |ζ| / mean |ζ|. Spectral lines: K = 1, 2 times, take the peak of the
  Hann-windowed, zero-padded periodogram of the residual among |f| ≥ MIN_TURNS / T (a
  line turns at least twice in the window; slower wandering stays unexplained), refined
  by a parabola through log power, and refit ζ ≈ m + Σ_k A_k exp(2πi f_k t) by least
  squares on the samples; ``line1_power_fraction`` E₁ and ``line2_power_fraction`` E₂ =
  1 − Σ|residual|² / Σ|ζ − ζ̄|². A circle has E₁ = 1; a flower R₁e^{iω₁t} + R₂e^{iω₂t}
  has E₁ = R₁²/(R₁² + R₂²), E₂ = 1; a random walk, whose power lies mostly below 2/T,
  has both small. ``secondary_period_ms`` = 1/|f₂| and ``frequency_ratio`` = f₂/f₁
  (> 0 epicycloid, < 0 hypocycloid) are given only when E₂ − E₁ ≥ ``SECONDARY_MIN``
  (0.001, petals of R₂/R₁ ≳ 0.03).

Classification (thresholds: the module constants)
-------------------------------------------------
- ``none``: fewer than ``MIN_POINTS`` (16) valid samples, no motion, or a coherent
  rotation (κ ≥ ``MIN_COHERENCE``, 0.5) seen for fewer than ``MIN_TURNS`` (2) turns;
  only ``hull_area_cm2`` is then reported.
- ``circular``: κ ≥ 0.5, E₁ ≥ ``CIRCULAR_E1`` (0.9) and radius CV ≤ ``CIRCULAR_CV`` (0.1);
  a flower with R₂/R₁ = ρ has CV ≈ ρ/√2, so ρ ≲ 0.14 still counts as circular.
- ``epicycloidal``: κ ≥ 0.5, not circular, E₂ ≥ ``EPICYCLOIDAL_E2`` (0.9).
- ``erratic``: the rest (no coherent rotation, or the power spread over many frequencies).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import NamedTuple

import numpy as np
from scipy.spatial import ConvexHull, QhullError

MIN_POINTS = 16
MIN_TURNS = 2.0
MIN_COHERENCE = 0.5
CIRCULAR_E1 = 0.9
CIRCULAR_CV = 0.1
EPICYCLOIDAL_E2 = 0.9
SECONDARY_MIN = 1e-3
GAP_FACTOR = 3.0
_MAX_UNIFORM = 1 << 16
_PAD = 8                      # zero padding of the periodogram: peak to ~1/8 bin, then refined


class Drift(NamedTuple):
    """Drift velocity of the tip's centre (cm/s) and its speed."""

    vx: float
    vy: float
    speed: float


@dataclass(frozen=True)
class Meander:
    """Classification of one trajectory and the metrics it used (see the module docstring);
    metrics that need a rotation are None for kind ``none``."""

    kind: str
    points: int
    duration_ms: float
    hull_area_cm2: float
    comoving_hull_area_cm2: float | None = None
    period_ms: float | None = None
    direction: int = 0
    turns: float | None = None
    rotation_coherence: float | None = None
    drift_velocity_cm_per_s: tuple[float, float] | None = None
    drift_speed_cm_per_s: float | None = None
    radius_mean_cm: float | None = None
    radius_cv: float | None = None
    line1_power_fraction: float | None = None
    line2_power_fraction: float | None = None
    secondary_period_ms: float | None = None
    frequency_ratio: float | None = None

    def as_dict(self) -> dict:
        d = asdict(self)
        v = d.pop("drift_velocity_cm_per_s")
        d["drift_velocity_cm_per_s"] = None if v is None else [float(c) for c in v]
        return {k: (None if isinstance(x, float) and not math.isfinite(x) else x)
                for k, x in d.items()}


def _clean(t, x, y) -> tuple[np.ndarray, np.ndarray]:
    """Finite rows, sorted by time, one per time: t (n,), z = x + iy (n,)."""
    t, x, y = (np.asarray(a, float).ravel() for a in (t, x, y))
    ok = np.isfinite(t) & np.isfinite(x) & np.isfinite(y)
    t, z = t[ok], x[ok] + 1j * y[ok]
    t, first = np.unique(t, return_index=True)
    return t, z[first]


def _line(t: np.ndarray, z: np.ndarray) -> tuple[complex, complex]:
    """Least-squares a + b t through z(t)."""
    if len(t) < 2 or np.ptp(t) == 0:
        return complex(np.mean(z)), 0j
    tm = t.mean()
    b = np.sum((t - tm) * (z - z.mean())) / np.sum((t - tm) ** 2)
    return complex(z.mean() - b * tm), complex(b)


def _uniform(t: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """z linearly interpolated on a uniform grid whose step is the median step (at most
    ``_MAX_UNIFORM`` samples)."""
    dt = max(float(np.median(np.diff(t))), float(t[-1] - t[0]) / (_MAX_UNIFORM - 1))
    tau = t[0] + dt * np.arange(int(np.floor((t[-1] - t[0]) / dt + 1e-9)) + 1)
    return tau, np.interp(tau, t, z.real) + 1j * np.interp(tau, t, z.imag)


def core_hull_area(x, y) -> float:
    """Area (cm²) of the convex hull of the finite points (x, y); 0 for fewer than three
    points or collinear ones."""
    p = np.column_stack([np.asarray(x, float).ravel(), np.asarray(y, float).ravel()])
    p = np.unique(p[np.all(np.isfinite(p), axis=1)], axis=0)
    if len(p) < 3:
        return 0.0
    try:
        return float(ConvexHull(p).volume)     # in 2-D, "volume" is the area
    except QhullError:                          # collinear (or numerically so)
        return 0.0


class _Winding(NamedTuple):
    omega: float          # rad/ms, signed
    turns: float
    coherence: float


def _winding(t: np.ndarray, z: np.ndarray, centre: np.ndarray) -> _Winding | None:
    theta = np.unwrap(np.angle(z - centre))
    dt, dth = np.diff(t), np.diff(theta)
    regular = dt <= GAP_FACTOR * np.median(dt)
    total = float(np.sum(np.abs(dth[regular])))
    if total == 0.0:
        return None
    omega = float(np.sum(dth[regular]) / np.sum(dt[regular]))
    return _Winding(omega, abs(omega) * float(t[-1] - t[0]) / (2 * np.pi),
                    abs(float(np.sum(dth[regular]))) / total)


def _moving(t: np.ndarray, z: np.ndarray) -> bool:
    a, b = _line(t, z)
    return bool(np.max(np.abs(z - (a + b * t))) > 1e-12 * max(1.0, float(np.max(np.abs(z)))))


class _Rotation(NamedTuple):
    winding: _Winding | None
    period: float | None      # ms; None below MIN_TURNS turns
    c0: complex               # centre line c0 + v t (cm, cm/ms)
    v: complex


def _rotation(t: np.ndarray, z: np.ndarray) -> _Rotation:
    """Winding about the least-squares line of z, then twice about the drift-corrected
    centre line (the line of z is tilted by an incomplete last turn)."""
    c0, v = _line(t, z)
    w, period = _winding(t, z, c0 + v * t), None
    for _ in range(2):
        if w is None or w.turns < MIN_TURNS:
            break
        period = 2 * np.pi / abs(w.omega)
        c0, v = _drift(t, z, period)
        w = _winding(t, z, c0 + v * t) or w
    if w is not None and w.turns >= MIN_TURNS:
        period = 2 * np.pi / abs(w.omega)
    return _Rotation(w, period, c0, v)


def rotation_period_ms(t, x, y) -> float | None:
    """Period (ms) of the tip's rotation about its (linearly drifting) centre, from the
    rate of its unwrapped polar angle; None with fewer than ``MIN_POINTS`` samples, no
    motion, or fewer than ``MIN_TURNS`` turns in the trajectory."""
    t, z = _clean(t, x, y)
    if len(t) < MIN_POINTS or not _moving(t, z):
        return None
    return _rotation(t, z).period


def _touches_gap(t: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Whether each interval [lo, hi] overlaps a gap of the samples t (a step over
    GAP_FACTOR times the median step)."""
    dt = np.diff(t)
    i = np.flatnonzero(dt > GAP_FACTOR * np.median(dt))
    start, end = t[i], t[i + 1]
    k = np.searchsorted(end, lo, side="right")          # the first gap that ends after lo
    hit = np.zeros(len(lo), bool)
    some = k < len(start)
    hit[some] = start[k[some]] < hi[some]
    return hit


def _drift(t: np.ndarray, z: np.ndarray, period: float | None) -> tuple[complex, complex]:
    """(c̄, v) with c̄ + v t the least-squares line of the centre; v in cm/ms. Only windows
    free of gaps count (linear interpolation across a gap is no orbit)."""
    if period is None or not period > 0 or 2 * period > t[-1] - t[0]:
        return _line(t, z)
    tau, zu = _uniform(t, z)
    dt = tau[1] - tau[0]
    cum = np.concatenate([[0], np.cumsum(0.5 * dt * (zu[1:] + zu[:-1]))])
    mid = tau[(tau >= tau[0] + period / 2) & (tau <= tau[-1] - period / 2)]
    mid = mid[~_touches_gap(t, mid - period / 2, mid + period / 2)]
    if len(mid) < 2:
        return _line(t, z)

    def integral(s: np.ndarray) -> np.ndarray:
        return np.interp(s, tau, cum.real) + 1j * np.interp(s, tau, cum.imag)

    centre = (integral(mid + period / 2) - integral(mid - period / 2)) / period
    return _line(mid, centre)


def drift_velocity(t, x, y, period_ms: float | None = None) -> Drift:
    """Drift of the tip's centre: the running mean of the position over one rotation
    period (``period_ms``; estimated by :func:`rotation_period_ms` when None), fitted by
    a straight line in time. Without a period, or when the trajectory is shorter than two
    periods, the straight-line fit of the positions themselves. NaN with < 2 samples."""
    t, z = _clean(t, x, y)
    if len(t) < 2 or t[-1] == t[0]:
        return Drift(math.nan, math.nan, math.nan)
    if period_ms is not None:
        v = _drift(t, z, period_ms)[1]
    elif len(t) >= MIN_POINTS and _moving(t, z):
        v = _rotation(t, z).v
    else:
        v = _line(t, z)[1]
    v *= 1e3
    return Drift(float(v.real), float(v.imag), float(abs(v)))


def _lines(t: np.ndarray, zeta: np.ndarray, f_min: float, k_max: int = 2
           ) -> tuple[list[float], list[float]]:
    """Greedy spectral lines of ζ (see the module docstring): frequencies (1/ms) and the
    cumulative explained power fractions E_1..E_k. The fits and E use the samples
    themselves; only the peak search uses the uniform series, zero inside gaps."""
    tm = t.mean()
    zeta0 = zeta - zeta.mean()
    total = float(np.vdot(zeta0, zeta0).real)
    if total == 0.0:
        return [0.0] * k_max, [1.0] * k_max
    tau = _uniform(t, zeta)[0]
    taper = np.hanning(len(tau)) * ~_touches_gap(t, tau, tau)
    nfft = 1 << int(np.ceil(np.log2(_PAD * len(tau))))
    freq = np.fft.fftfreq(nfft, d=tau[1] - tau[0])
    allowed = np.abs(freq) >= f_min
    basis, freqs, fractions, resid = [np.ones(len(t), complex)], [], [], zeta0
    for _ in range(k_max):
        ru = np.interp(tau, t, resid.real) + 1j * np.interp(tau, t, resid.imag)
        power = np.where(allowed, np.abs(np.fft.fft(ru * taper, nfft)) ** 2, 0.0)
        i = int(np.argmax(power))
        f = float(freq[i])
        lo, hi = power[i - 1], power[(i + 1) % nfft]
        if lo > 0 and hi > 0:                   # parabola through log power: sub-bin peak
            a, b, c = np.log(lo), np.log(power[i]), np.log(hi)
            if a - 2 * b + c < 0:
                f += 0.5 * (a - c) / (a - 2 * b + c) * (freq[1] - freq[0])
        freqs.append(float(f))
        basis.append(np.exp(2j * np.pi * f * (t - tm)))
        B = np.column_stack(basis)
        resid = zeta - B @ np.linalg.lstsq(B, zeta, rcond=None)[0]
        fractions.append(1.0 - float(np.vdot(resid, resid).real) / total)
    return freqs, fractions


def classify_meander(t, x, y) -> Meander:
    """The meander of one tip trajectory (t ms, x, y cm), with the metrics used."""
    t, z = _clean(t, x, y)
    n = len(t)
    duration = float(t[-1] - t[0]) if n else 0.0
    hull = core_hull_area(z.real, z.imag)
    none = Meander("none", n, duration, hull)
    if n < MIN_POINTS or duration <= 0 or not _moving(t, z):
        return none
    w, period, c0, v = _rotation(t, z)
    if w is None or (w.coherence >= MIN_COHERENCE and w.turns < MIN_TURNS):
        return none
    zeta = z - (c0 + v * t)
    r = np.abs(zeta)
    cv = float(np.std(r) / np.mean(r)) if np.mean(r) > 0 else math.inf
    freqs, (e1, e2) = _lines(t, zeta, MIN_TURNS / duration)
    rotating = w.coherence >= MIN_COHERENCE
    second = e2 - e1 >= SECONDARY_MIN and freqs[1] != 0
    if rotating and e1 >= CIRCULAR_E1 and cv <= CIRCULAR_CV:
        kind = "circular"
    elif rotating and e2 >= EPICYCLOIDAL_E2:
        kind = "epicycloidal"
    else:
        kind = "erratic"
    comoving = z - v * (t - t[0])
    return Meander(kind, n, duration, hull,
                   comoving_hull_area_cm2=core_hull_area(comoving.real, comoving.imag),
                   period_ms=period, direction=int(np.sign(w.omega)), turns=w.turns,
                   rotation_coherence=w.coherence,
                   drift_velocity_cm_per_s=(1e3 * v.real, 1e3 * v.imag),
                   drift_speed_cm_per_s=1e3 * abs(v), radius_mean_cm=float(np.mean(r)),
                   radius_cv=cv, line1_power_fraction=e1, line2_power_fraction=e2,
                   secondary_period_ms=1.0 / abs(freqs[1]) if second else None,
                   frequency_ratio=freqs[1] / freqs[0] if second and freqs[0] else None)


def trajectory_metrics(t, x, y, window_ms: float = 3000.0) -> dict:
    """:func:`classify_meander` of the last ``window_ms`` of a trajectory (lost tips, NaN,
    dropped) as a JSON-serialisable dict: ``core_hull_area_cm2``,
    ``drift_velocity_cm_per_s`` ([vx, vy]), ``drift_speed_cm_per_s``,
    ``rotation_period_ms``, ``meander`` (the kind) and the other metrics of
    :class:`Meander`; None where undefined (all of them for an empty trajectory)."""
    t, z = _clean(t, x, y)
    if len(t):
        keep = t >= t[-1] - window_ms
        t, z = t[keep], z[keep]
    m = classify_meander(t, z.real, z.imag).as_dict()
    hull = m.pop("hull_area_cm2")
    out = {"core_hull_area_cm2": hull if len(t) else None,
           "drift_velocity_cm_per_s": m.pop("drift_velocity_cm_per_s"),
           "drift_speed_cm_per_s": m.pop("drift_speed_cm_per_s"),
           "rotation_period_ms": m.pop("period_ms"), "meander": m.pop("kind"),
           "window_ms": float(window_ms)}
    return {**out, **m}
