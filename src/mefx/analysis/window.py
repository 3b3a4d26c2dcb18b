"""Vulnerable window (docs: model, §Measurements): the range of t_S2 for which an S1–S2
protocol makes a spiral, found by a coarse scan and bisection of each boundary, and the
stated criterion of "makes a spiral" applied to a run's
:class:`~mefx.analysis.tips.SpiralTips` summary."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from mefx.io import names


@dataclass(frozen=True)
class SpiralVerdict:
    spiral: bool
    t_check_ms: float
    tips: int | None
    u_max: float | None
    reason: str

    def as_dict(self) -> dict:
        return {"spiral": self.spiral, "t_check_ms": self.t_check_ms, "tips": self.tips,
                "u_max": self.u_max, "reason": self.reason}


@dataclass(frozen=True)
class SpiralCriterion:
    """A run made a spiral when, at t_check = t_S2 + ``delay_ms``, there is activity
    (max u > ``u_active``) and at least ``min_tips`` tips (after clustering, see
    :class:`~mefx.analysis.tips.SpiralTips`), and tips were present in every sample of
    [t_check − ``hold_ms``, t_check]. A run whose samples end before t_check (stopped
    once quiescent) made none.

    Default delay 100 ms, a *formation* reading. On the 6.2 cm slab (100², Δt 0.1,
    consistent mass, S1 left strip, S2 lower-left quadrant; measured with this code at
    t_S2 = 150, 170, 180, 190, …, 230, 235, 240, 250 ms) the re-entrant tip forms 7–73 ms
    after S2 and leaves through the edge 127–191 ms after S2; the free end of an S2 wave
    that fails to re-enter (t_S2 = 150, 170) is gone 61–63 ms after S2; t_S2 ≥ 240 gives
    no tip at all. So at +100 ms a tip means re-entry, and the window there is
    t_S2 ∈ (170, 180] … [235, 240). The *survival* reading (a tip 1 s after S2,
    :meth:`survival`) gives no window on that slab, where every spiral is gone ~500 ms
    after S2. max u is a weak test of activity before ~S2 + 450 ms: S2 on refractory
    tissue leaves u ≈ 4 there, decaying for ~400 ms; the tips decide.
    """

    delay_ms: float = 100.0
    min_tips: int = 1
    u_active: float = 0.5
    hold_ms: float = 0.0
    label: str = "spiral_tips"

    @classmethod
    def survival(cls, delay_ms: float = 1000.0, **kw) -> "SpiralCriterion":
        return cls(delay_ms=delay_ms, **kw)

    def verdict(self, summary: Mapping, t_s2: float) -> SpiralVerdict:
        """``summary``: a run's summary (with the observer's ``label`` key) or that entry."""
        entry = summary.get(self.label, summary)
        series = entry["series"]                    # older summaries' names read too
        t = np.asarray(names.read(series, "t_ms", names.TIPS_SERIES), float)
        tips = np.asarray(series["tips"], int)
        umax = np.asarray(names.read(series, "V_max", names.TIPS_SERIES), float)
        t_check = float(t_s2) + self.delay_ms
        if not len(t) or t[-1] < t_check - 1e-6:
            return SpiralVerdict(False, t_check, None, None, "the run ended before t_check")
        i = int(np.argmin(np.abs(t - t_check)))
        n, u = int(tips[i]), float(umax[i])
        window = (t >= t_check - self.hold_ms - 1e-6) & (t <= t[i] + 1e-6)
        if u <= self.u_active:
            return SpiralVerdict(False, t_check, n, u, f"no activity (max u ≤ {self.u_active:g})")
        if n < self.min_tips:
            return SpiralVerdict(False, t_check, n, u, f"{n} tips at t_check")
        if np.any(tips[window] < self.min_tips):
            return SpiralVerdict(False, t_check, n, u, f"tips missing within {self.hold_ms:g} ms")
        return SpiralVerdict(True, t_check, n, u, "tip present at t_check")

    def __call__(self, summary: Mapping, t_s2: float) -> bool:
        return self.verdict(summary, t_s2).spiral


@dataclass(frozen=True)
class WindowResult:
    """``lower``/``upper``: the first and last t_S2 evaluated True, each within
    ``resolution`` of its boundary (the boundary lies in the bracket (last False, first
    True] resp. [last True, first False)); None when no scanned t_S2 made a spiral.
    ``intervals`` lists every run of True; ``lower``/``upper`` span them all.
    ``open_lower``/``open_upper``: True already at the end of the scan range, so the
    window may extend past it. ``evaluations``: every (t_S2, result), sorted."""

    lower: float | None
    upper: float | None
    resolution: float
    evaluations: tuple[tuple[float, bool], ...]
    intervals: tuple[tuple[float, float], ...]
    brackets: tuple[tuple[float, float], ...]
    open_lower: bool = False
    open_upper: bool = False

    @property
    def found(self) -> bool:
        return self.lower is not None

    @property
    def calls(self) -> int:
        return len(self.evaluations)

    @property
    def width(self) -> float | None:
        return None if self.lower is None else self.upper - self.lower

    def as_dict(self) -> dict:
        return {"found": self.found, "lower_ms": self.lower, "upper_ms": self.upper,
                "width_ms": self.width, "resolution_ms": self.resolution,
                "open_lower": self.open_lower, "open_upper": self.open_upper,
                "intervals_ms": [list(i) for i in self.intervals],
                "brackets_ms": [list(b) for b in self.brackets], "calls": self.calls,
                "evaluations": [[t, v] for t, v in self.evaluations]}


def vulnerable_window(makes_spiral: Callable[[float], bool], start: float, stop: float,
                      step: float, resolution: float = 1.0, snap: bool = True) -> WindowResult:
    """Scan t_S2 = start, start + step, …, ≤ stop, then bisect every change of the answer
    until its bracket is ≤ ``resolution`` wide. ``makes_spiral`` is called at most once
    per t_S2. With ``snap`` the bisection points lie on the grid start + k·resolution
    (when the scan points do), so t_S2 stays e.g. a whole number of ms. A True run
    narrower than ``step`` can fall between scan points and be missed."""
    if not (step > 0 and resolution > 0 and stop >= start):
        raise ValueError("need step > 0, resolution > 0 and stop >= start")
    cache: dict[float, bool] = {}

    def ask(t: float) -> bool:
        key = round(float(t), 9)
        if key not in cache:
            cache[key] = bool(makes_spiral(key))
        return cache[key]

    def middle(a: float, b: float) -> float:
        m = 0.5 * (a + b)
        if snap:
            g = start + round((m - start) / resolution) * resolution
            if a + 1e-9 < g < b - 1e-9:
                return g
        return m

    scan = start + step * np.arange(int(np.floor((stop - start) / step + 1e-9)) + 1)
    values = [ask(t) for t in scan]
    brackets = []
    for a, b, va, vb in zip(scan[:-1], scan[1:], values[:-1], values[1:]):
        if va == vb:
            continue
        lo, hi = float(a), float(b)
        while hi - lo > resolution + 1e-9:
            m = middle(lo, hi)
            if ask(m) == va:
                lo = m
            else:
                hi = m
        brackets.append((lo, hi))

    evaluations = tuple(sorted(cache.items()))
    intervals, run = [], None
    for t, v in evaluations:
        if v:
            run = (run[0], t) if run else (t, t)
        elif run:
            intervals.append(run)
            run = None
    if run:
        intervals.append(run)
    if not intervals:
        return WindowResult(None, None, resolution, evaluations, (), tuple(brackets))
    return WindowResult(intervals[0][0], intervals[-1][1], resolution, evaluations,
                        tuple(intervals), tuple(brackets), values[0], values[-1])
