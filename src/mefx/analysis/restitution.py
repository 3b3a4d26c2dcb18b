"""Restitution (docs: restitution): pacing protocols, the APD90 and the diastolic interval
of each beat of a trace, and what EP users read off a restitution curve — its maximal
slope and the shortest interval that still elicits (and, in tissue, still propagates) an
action potential. Pure analysis: numpy and scipy, no simulation (that is
:mod:`mefx.experiments.restitution`).

Definitions, for one trace V(t) paced by stimuli starting at s_0 < s_1 < …, the beat k
being what follows s_k up to s_{k+1} (or the end of the trace):

- *activation* t_act: the first upward crossing of the activation threshold V_act after
  s_k, linearly interpolated between samples;
- *V_rest*: the lowest potential between the previous beat's peak (or the start of the
  trace) and s_k — the diastolic potential the beat takes off from;
- *V_peak*: the beat's maximum between s_k and s_{k+1};
- *90 % repolarisation* t_90: the first downward crossing of V_rest + 0.1 (V_peak − V_rest)
  after the peak, interpolated;
- APD90 = t_90 − t_act;  DI = t_act − t_90 of the previous beat.

A stimulus *elicits an action potential* when its beat crosses V_act upward after the
beat before has repolarised to 90 % (DI > 0), itself repolarises to 90 % before the next
stimulus (or the end of the trace), and its amplitude V_peak − V_rest is at least
:data:`AMPLITUDE_FRACTION` (50 %) of the reference beat's (the first activated beat of the
trace: the last S1 for S1–S2, the first beat for the dynamic protocol). An S2 that only
nudges refractory tissue, or a graded response, is not an action potential.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import asdict, dataclass, field

import numpy as np

from mefx.errors import ProtocolError

AMPLITUDE_FRACTION = 0.5
"""An elicited action potential reaches at least this fraction of the reference beat's
amplitude V_peak − V_rest."""
REPOLARISATION = 0.9
"""APD90: repolarisation to V_rest + (1 − 0.9)(V_peak − V_rest)."""
MIN_CABLE_CELLS = 5
"""At least this many mesh cells between the two CV measuring points."""
MIN_CABLE_LENGTH_CM = 0.5
"""The shortest cable a CV is measured on: the stimulated strip and the electrotonic
spread of the front (a few space constants, ~1 mm) must lie well before the first point."""


@dataclass(frozen=True)
class Pulse:
    """A rectangular stimulus: ``amplitude`` added to dV/dt (the model's potential per ms)
    for ``duration`` ms from each stimulus time."""

    amplitude: float
    duration: float = 2.0

    def __post_init__(self):
        if not (self.amplitude > 0 and math.isfinite(self.amplitude)):
            raise ProtocolError("stim_amplitude", f"must be > 0, got {self.amplitude:g}")
        if not (self.duration > 0 and math.isfinite(self.duration)):
            raise ProtocolError("stim_duration", f"must be > 0, got {self.duration:g}")


def _positive(name: str, value: float) -> None:
    if not (value > 0 and math.isfinite(value)):
        raise ProtocolError(name, f"must be > 0, got {value:g}")


def downward(start: float, stop: float, step: float, name: str = "interval") -> tuple[float, ...]:
    """start, start − step, … ≥ stop (to 1e-9 ms), rounded to 1e-6 ms."""
    _positive(f"{name}_step", step)
    if stop > start:
        raise ProtocolError(f"{name}_min", f"{stop:g} ms is above the longest interval "
                            f"({name}_max) {start:g} ms: the sweep runs downward")
    n = int(math.floor((start - stop) / step + 1e-9))
    return tuple(round(start - k * step, 6) for k in range(n + 1))


@dataclass(frozen=True)
class S1S2:
    """S1–S2 protocol: ``n_s1`` S1 stimuli every ``bcl`` ms (from t = 0), then one S2 at
    ``coupling`` ms after the *last* S1 (its start to the S2's start); one run per coupling
    interval, the intervals swept downward. The S1 train is the same for every S2, so it is
    run once and every S2 run starts from its state at the last S1.

    The S2 must come after the last S1 has ended (coupling > the pulse's duration);
    ``tail``: how long a run goes on after the S2 (default: one BCL)."""

    bcl: float
    n_s1: int
    intervals: tuple[float, ...]
    pulse: Pulse
    tail: float | None = None

    kind = "s1s2"

    def __post_init__(self):
        _positive("bcl", self.bcl)
        if self.n_s1 < 1:
            raise ProtocolError("s1_count", f"must be >= 1, got {self.n_s1}")
        if self.bcl <= self.pulse.duration:
            raise ProtocolError("bcl", f"{self.bcl:g} ms is not longer than the stimulus "
                                f"({self.pulse.duration:g} ms): the S1 pulses would overlap")
        if not self.intervals:
            raise ProtocolError("coupling", "no coupling interval to run")
        for ci in sorted(self.intervals):
            if not math.isfinite(ci) or ci <= self.pulse.duration:
                raise ProtocolError("coupling", f"a coupling interval of {ci:g} ms puts the S2 "
                                    "at or before the end of the last S1 (its pulse lasts "
                                    f"{self.pulse.duration:g} ms): it must be > "
                                    f"{self.pulse.duration:g} ms")
        object.__setattr__(self, "intervals", tuple(sorted(map(float, self.intervals), reverse=True)))
        if self.tail is not None:
            _positive("tail", self.tail)

    @property
    def last_s1(self) -> float:
        return (self.n_s1 - 1) * self.bcl

    def s1_times(self) -> tuple[float, ...]:
        return tuple(k * self.bcl for k in range(self.n_s1))

    def s2_time(self, coupling: float) -> float:
        return self.last_s1 + coupling

    def times(self, coupling: float) -> tuple[float, ...]:
        return (*self.s1_times(), self.s2_time(coupling))

    def end(self, coupling: float) -> float:
        return self.s2_time(coupling) + (self.tail if self.tail is not None else self.bcl)

    def as_dict(self) -> dict:
        return {"kind": self.kind, "bcl_ms": self.bcl, "s1_count": self.n_s1,
                "coupling_ms": list(self.intervals), "stim_amplitude": self.pulse.amplitude,
                "stim_duration_ms": self.pulse.duration, "tail_ms": self.tail}


@dataclass(frozen=True)
class Dynamic:
    """Dynamic (steady-state) protocol: for each BCL of ``bcls`` (swept downward), ``beats``
    stimuli every BCL from rest (the model's initial state); the last beat is measured
    (its APD90, and its DI from the beat before). Each BCL is a run of its own."""

    bcls: tuple[float, ...]
    beats: int
    pulse: Pulse

    kind = "dynamic"

    def __post_init__(self):
        if not self.bcls:
            raise ProtocolError("bcl", "no BCL to run")
        for b in self.bcls:
            _positive("bcl", b)
            if b <= self.pulse.duration:
                raise ProtocolError("bcl", f"{b:g} ms is not longer than the stimulus "
                                    f"({self.pulse.duration:g} ms)")
        if self.beats < 2:
            raise ProtocolError("beats", f"must be >= 2 (the last beat's DI needs the one "
                                f"before), got {self.beats}")
        object.__setattr__(self, "bcls", tuple(sorted(map(float, self.bcls), reverse=True)))

    @property
    def intervals(self) -> tuple[float, ...]:
        return self.bcls

    def times(self, bcl: float) -> tuple[float, ...]:
        return tuple(k * bcl for k in range(self.beats))

    def end(self, bcl: float) -> float:
        return self.beats * bcl

    def as_dict(self) -> dict:
        return {"kind": self.kind, "bcl_ms": list(self.bcls), "beats": self.beats,
                "stim_amplitude": self.pulse.amplitude, "stim_duration_ms": self.pulse.duration}


@dataclass(frozen=True)
class Cable:
    """A thin slab [0, length] × [0, height] with ``round(length / h)`` squares along x and
    ``ny`` across, paced by a strip of ``stimulus_cells`` cells at the left edge. The CV of
    a beat is measured between the nodes nearest x1 = ``x1_fraction`` · length and
    x2 = ``x2_fraction`` · length on the centre line: (x2 − x1) / (t_act(x2) − t_act(x1));
    the beat *propagated* when it elicits an action potential at the far end (x = length).
    Refused: a cable shorter than :data:`MIN_CABLE_LENGTH_CM`, fewer than
    :data:`MIN_CABLE_CELLS` cells between x1 and x2, or x1 within two cells of the strip."""

    length: float = 2.0
    h: float = 0.025
    ny: int = 2
    x1_fraction: float = 1 / 3
    x2_fraction: float = 2 / 3
    stimulus_cells: int = 3

    def __post_init__(self):
        _positive("length", self.length)
        _positive("h", self.h)
        if self.ny < 1:
            raise ProtocolError("ny", f"must be >= 1, got {self.ny}")
        if not 0 < self.x1_fraction < self.x2_fraction < 1:
            raise ProtocolError("x1_fraction", "the measuring points need 0 < x1 < x2 < length")
        if self.h > self.length:
            raise ProtocolError("h", f"{self.h:g} cm is longer than the cable ({self.length:g} cm)")
        if self.length < MIN_CABLE_LENGTH_CM:
            raise ProtocolError("length", f"a {self.length:g} cm cable is too short for a CV: "
                                f"at least {MIN_CABLE_LENGTH_CM:g} cm")
        gap = (self.x2 - self.x1) / self.cell
        if gap < MIN_CABLE_CELLS - 1e-9:
            raise ProtocolError("length", f"a {self.length:g} cm cable at h = {self.cell:g} cm is "
                                f"too short for a CV: its measuring points x = {self.x1:.4g} and "
                                f"{self.x2:.4g} cm are {gap:.3g} cells apart (at least "
                                f"{MIN_CABLE_CELLS}: lengthen the cable or refine h)")
        if self.x1 < (self.stimulus_cells + 2) * self.cell - 1e-9:
            raise ProtocolError("length", f"the first measuring point x = {self.x1:.4g} cm lies "
                                f"within two cells of the stimulated strip "
                                f"({self.stimulus_cells} cells of {self.cell:g} cm)")

    @property
    def n(self) -> int:
        return max(int(round(self.length / self.h)), 1)

    @property
    def cell(self) -> float:
        """The mesh spacing along x, length / n (h rounded to fit the cable)."""
        return self.length / self.n

    @property
    def height(self) -> float:
        return self.ny * self.cell

    @property
    def x1(self) -> float:
        return self.x1_fraction * self.length

    @property
    def x2(self) -> float:
        return self.x2_fraction * self.length

    def points(self) -> dict[str, tuple[float, float]]:
        """The probes: the two CV points and the far end, on the centre line."""
        y = 0.5 * self.height
        return {"x1": (self.x1, y), "x2": (self.x2, y), "far": (self.length, y)}

    def mesh(self) -> dict:
        """The scenario's ``[mesh]``."""
        return {"length": self.length, "height": self.height, "n": self.n, "ny": self.ny}

    def as_dict(self) -> dict:
        return {"length_cm": self.length, "h_cm": self.cell, "n": self.n, "ny": self.ny,
                "height_cm": self.height, "x1_cm": self.x1, "x2_cm": self.x2,
                "stimulus_cells": self.stimulus_cells}


# ------------------------------------------------------------------------- beats


@dataclass(frozen=True)
class Beat:
    """What followed one stimulus (times in ms, potentials in the model's unit); None where
    the beat has no such time (no activation, no repolarisation before the next stimulus)."""

    stimulus: float
    activation: float | None
    rest: float
    peak: float
    peak_time: float
    repolarisation: float | None
    apd90: float | None
    di: float | None
    amplitude: float
    elicited: bool = False

    def as_dict(self) -> dict:
        return asdict(self)


def _cross_up(t, v, level, i0, i1):
    """First upward crossing of ``level`` in samples [i0, i1), interpolated; None if none."""
    seg = v[i0:i1]
    above = seg >= level
    k = np.flatnonzero(~above[:-1] & above[1:])
    if seg.size and above[0] and i0 > 0 and v[i0 - 1] < level:
        k = np.concatenate([[-1], k])
    if not len(k):
        return None
    j = i0 + int(k[0])
    return float(t[j] + (level - v[j]) * (t[j + 1] - t[j]) / (v[j + 1] - v[j]))


def _cross_down(t, v, level, i0, i1):
    seg = v[i0:i1]
    above = seg > level
    k = np.flatnonzero(above[:-1] & ~above[1:])
    if not len(k):
        return None
    j = i0 + int(k[0])
    return float(t[j] + (level - v[j]) * (t[j + 1] - t[j]) / (v[j + 1] - v[j]))


def measure_beats(t, v, stimuli, threshold: float, rest_before: float | None = None,
                  reference_amplitude: float | None = None,
                  previous_repolarisation: float | None = None) -> list[Beat]:
    """The beats of ``v(t)`` after each of ``stimuli`` (start times, ms) by the module's
    definitions. ``rest_before``: V_rest of the first beat when the trace starts at its
    stimulus (the minimum before it lies in an earlier trace); ``previous_repolarisation``:
    t_90 of the beat before the first (for its DI). ``reference_amplitude``: the amplitude
    an elicited beat is compared with (default: the first beat's)."""
    t, v = np.asarray(t, float), np.asarray(v, float)
    stimuli = sorted(float(s) for s in stimuli)
    beats: list[Beat] = []
    prev_peak_i = 0
    prev_repol = previous_repolarisation
    ref = reference_amplitude
    open_ = False
    for k, s in enumerate(stimuli):
        i0 = int(np.searchsorted(t, s - 1e-9))
        i1 = int(np.searchsorted(t, stimuli[k + 1] - 1e-9)) if k + 1 < len(stimuli) else len(t)
        if i0 >= len(t) - 1:
            break
        j = min(i0 + 1, len(t))
        rest = float(v[prev_peak_i:j].min())
        if k == 0 and rest_before is not None:
            rest = min(rest, float(rest_before))
        seg = v[i0:i1]
        ip = i0 + int(np.argmax(seg))
        peak = float(v[ip])
        act = _cross_up(t, v, threshold, i0, i1)
        level = rest + (1.0 - REPOLARISATION) * (peak - rest)
        repol = _cross_down(t, v, level, ip, i1) if act is not None else None
        apd = repol - act if (repol is not None and act is not None) else None
        # DI from the last repolarisation; none while the beat before is still depolarised
        di = (act - prev_repol if (act is not None and prev_repol is not None and not open_)
              else None)
        amplitude = peak - rest
        if ref is None and act is not None:
            ref = amplitude
        # a new action potential needs the one before to have repolarised first
        recovered = not beats and previous_repolarisation is None or di is not None
        elicited = (act is not None and repol is not None and recovered
                    and amplitude >= AMPLITUDE_FRACTION * ref)
        beats.append(Beat(s, act, rest, peak, float(t[ip]), repol, apd, di, amplitude, elicited))
        prev_peak_i = ip
        open_ = act is not None and repol is None
        if repol is not None:
            prev_repol = repol
    return beats


# --------------------------------------------------------------------- the curve


@dataclass(frozen=True)
class Point:
    """One point of a restitution curve: the ``interval`` run (coupling interval or BCL,
    ms) and what its measured beat gave; in a cable, DI and APD90 at x1, the CV between x1
    and x2 (m/s) and whether the beat reached the far end."""

    interval: float
    di: float | None
    apd90: float | None
    elicited: bool
    cv: float | None = None
    propagated: bool | None = None
    reason: str | None = None
    extra: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        out = {"interval_ms": self.interval, "di_ms": self.di, "apd90_ms": self.apd90,
               "elicited": self.elicited, "cv_m_per_s": self.cv, "propagated": self.propagated,
               "reason": self.reason}
        return out | self.extra


def max_slope(points) -> dict:
    """The maximal slope of APD90 against DI over the points that elicited an action
    potential (and propagated, in a cable), two ways:

    - ``finite_difference``: sorted by DI, the largest ΔAPD90/ΔDI between neighbouring
      points (``at_di_ms``: the midpoint of that pair) — the curve as measured;
    - ``fit``: APD90 = a − b exp(−DI/τ) fitted by least squares (b, τ > 0: monotone,
      concave); its derivative (b/τ) exp(−DI/τ) is largest at the shortest DI measured.

    None (with ``reason``) where fewer than two (four, for the three-parameter fit) points
    are usable."""
    usable = sorted((p.di, p.apd90) for p in points if p.elicited and p.propagated is not False
                    and p.di is not None and p.apd90 is not None)
    out = {"finite_difference": None, "at_di_ms": None, "fit": None, "fit_params": None,
           "points": len(usable), "reason": None}
    if len(usable) < 2:
        out["reason"] = f"{len(usable)} usable point(s): a slope needs two"
        return out
    di = np.array([u[0] for u in usable])
    apd = np.array([u[1] for u in usable])
    ddi = np.diff(di)
    ok = ddi > 1e-9
    if ok.any():
        slopes = np.diff(apd)[ok] / ddi[ok]
        k = int(np.argmax(slopes))
        mids = 0.5 * (di[1:] + di[:-1])[ok]
        out["finite_difference"] = float(slopes[k])
        out["at_di_ms"] = float(mids[k])
    if len(usable) >= 4:
        out.update(_exp_fit(di, apd))
    return out


def _exp_fit(di, apd) -> dict:
    from scipy.optimize import curve_fit

    def f(x, a, b, tau):
        return a - b * np.exp(-x / tau)

    span = max(float(di.max() - di.min()), 1.0)
    p0 = (float(apd.max()), max(float(apd.max() - apd.min()), 1e-3) * np.exp(di.min() / (span / 3)),
          span / 3)
    try:
        with warnings.catch_warnings():          # an exact fit has no covariance: not our concern
            warnings.simplefilter("ignore")
            (a, b, tau), _ = curve_fit(f, di, apd, p0=p0, bounds=([-np.inf, 0, 1e-3], np.inf),
                                       maxfev=20000)
    except (RuntimeError, ValueError) as e:
        return {"fit": None, "fit_params": None, "fit_reason": f"no fit: {e}"}
    rms = float(np.sqrt(np.mean((f(di, a, b, tau) - apd) ** 2)))
    return {"fit": float(b / tau * np.exp(-di.min() / tau)),
            "fit_params": {"a_ms": float(a), "b_ms": float(b), "tau_ms": float(tau),
                           "rms_ms": rms, "at_di_ms": float(di.min())}}


def shortest(points, key: str = "elicited") -> dict:
    """Scanning the intervals downward: the shortest that still gives ``key`` (elicited, or
    propagated) before the first that does not, and the longest that does not — the
    refractory boundary lies between them. ``None`` where every interval (or none) did."""
    ordered = sorted(points, key=lambda p: -p.interval)
    last_ok, first_bad = None, None
    for p in ordered:
        if getattr(p, key):
            last_ok = p.interval
        else:
            first_bad = p.interval
            break
    return {"shortest_ms": last_ok, "longest_failed_ms": first_bad}


def summary(points, cable: bool) -> dict:
    """The curve's numbers: max slope, the shortest interval eliciting (and, in a cable,
    propagating) an action potential."""
    out = {"max_slope": max_slope(points), "elicited": shortest(points, "elicited")}
    if cable:
        out["propagated"] = shortest(points, "propagated")
    return out
