"""What an impact did (commotio cordis, :mod:`mefx.experiments.commotio`), classified from
the run itself by a stated rule.

The record (:class:`ImpactActivations`, an observer): from t_impact on, how many times each
node is activated, an activation being u crossing ``threshold`` upwards between two steps
(the crossing of the paced beat in progress at t_impact happened before it and is not
counted). With f₁ the fraction of nodes activated at least once and f₂ at least twice, and
the spiral tips (:class:`mefx.analysis.tips.SpiralTips`, sampled from t_impact on):

- ``none``: f₁ < ``beat_fraction`` (no propagated response);
- ``premature``: f₁ ≥ ``beat_fraction``, f₂ < ``reentry_fraction`` (one ectopic beat: each
  node activated at most once; without pacing after the impact nothing else activates it);
- ``reentry``: f₂ ≥ ``reentry_fraction`` (the wave came back to tissue it had activated)
  and no tip at t_impact + ``n_cycles`` × cycle length (the re-entry died, or the run fell
  quiescent before);
- ``sustained``: f₂ ≥ ``reentry_fraction`` and at least one tip at that time.

The T wave's peak of a pseudo-ECG beat (:func:`t_wave_peak`): the largest abs(φ) after the
tissue's activation is complete (the last node activated: the end of the QRS) and before
the beat's end.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

OUTCOMES = ("none", "premature", "reentry", "sustained")
"""From no response to sustained re-entry, in order of severity."""


@dataclass(frozen=True)
class OutcomeRule:
    """The rule of the module's docstring: ``beat_fraction`` of the nodes activated makes a
    beat, ``reentry_fraction`` activated twice makes re-entry, tips ``n_cycles`` cycles of
    ``cycle_ms`` after the impact make it sustained."""

    cycle_ms: float
    n_cycles: float = 2.0
    beat_fraction: float = 0.1
    reentry_fraction: float = 0.01

    def __post_init__(self):
        if not (self.cycle_ms > 0 and self.n_cycles > 0):
            raise ValueError("OutcomeRule.cycle_ms and n_cycles must be > 0")
        if not (0 < self.reentry_fraction <= 1 and 0 < self.beat_fraction <= 1):
            raise ValueError("OutcomeRule fractions must be in (0, 1]")

    def t_check(self, t_impact: float) -> float:
        return float(t_impact) + self.n_cycles * self.cycle_ms

    def classify(self, activations: dict, tips_t, tips_n, t_impact: float) -> "Outcome":
        """``activations``: an :class:`ImpactActivations` record (``fraction_once``,
        ``fraction_twice``); ``tips_t``, ``tips_n``: the tip samples (ms, counts)."""
        f1, f2 = float(activations["fraction_once"]), float(activations["fraction_twice"])
        t_check = self.t_check(t_impact)
        tips_t, tips_n = np.asarray(tips_t, float), np.asarray(tips_n, int)
        if f1 < self.beat_fraction:
            return Outcome("none", f1, f2, None, f"{100 * f1:.1f} % of nodes activated "
                           f"(< {100 * self.beat_fraction:g} %)")
        if f2 < self.reentry_fraction:
            return Outcome("premature", f1, f2, None, f"{100 * f1:.1f} % activated once, "
                           f"{100 * f2:.2f} % twice (< {100 * self.reentry_fraction:g} %)")
        reached = len(tips_t) and tips_t[-1] >= t_check - 1e-6
        tips = int(tips_n[int(np.argmin(np.abs(tips_t - t_check)))]) if reached else 0
        if reached and tips > 0:
            return Outcome("sustained", f1, f2, tips, f"{tips} tip(s) at t_impact + "
                           f"{self.n_cycles * self.cycle_ms:g} ms")
        why = (f"no tip at t_impact + {self.n_cycles * self.cycle_ms:g} ms" if reached else
               f"activity ended before t_impact + {self.n_cycles * self.cycle_ms:g} ms")
        return Outcome("reentry", f1, f2, tips, f"{100 * f2:.1f} % activated twice; {why}")

    def of_summary(self, summary: dict, t_impact: float) -> "Outcome":
        """The outcome of a run's summary (with ``impact_activations`` and ``spiral_tips``)."""
        series = (summary.get("spiral_tips") or {}).get("series") or {}
        t = series.get("t_ms", series.get("t", []))
        return self.classify(summary["impact_activations"], t, series.get("tips", []), t_impact)


@dataclass(frozen=True)
class Outcome:
    kind: str
    fraction_once: float
    fraction_twice: float
    tips_at_check: int | None
    reason: str

    @property
    def severity(self) -> int:
        return OUTCOMES.index(self.kind)

    def as_dict(self) -> dict:
        return {"outcome": self.kind, "fraction_once": self.fraction_once,
                "fraction_twice": self.fraction_twice, "tips_at_check": self.tips_at_check,
                "reason": self.reason}


def count_crossings(u_old: np.ndarray, u_new: np.ndarray, threshold: float) -> np.ndarray:
    """1 where u crossed ``threshold`` upwards from u_old to u_new, else 0."""
    return ((u_old < threshold) & (u_new >= threshold)).astype(np.int64)


class ImpactActivations:
    """Observer: activations per node from ``t_from`` on (the module's rule); its record
    in the summary under ``impact_activations``: ``fraction_once``, ``fraction_twice``,
    ``max_count``, ``first_ms`` and ``last_ms`` (the first and last activation, None
    without one) and ``lambda_max``, the largest fibre stretch seen from the start."""

    category = "analysis"

    def __init__(self, t_from: float, threshold: float = 0.5):
        self.t_from, self.threshold = float(t_from), float(threshold)

    def start(self, sim):
        self._old = sim.u.x.array.copy()
        self._n = sim.gatherer.n_owned
        self.counts = np.zeros(len(self._old), dtype=np.int64)
        self.first = self.last = None
        self.lam_max = 1.0

    def after_step(self, sim):
        u = sim.u.x.array
        if sim.t > self.t_from + 1e-9:
            hit = count_crossings(self._old, u, self.threshold)
            if hit[: self._n].any():
                self.counts += hit
                self.first = sim.t if self.first is None else self.first
                self.last = sim.t
        self._old[:] = u
        lam = sim.lam.x.array[: self._n]
        if len(lam):
            self.lam_max = max(self.lam_max, float(lam.max()))

    def record(self, comm) -> dict:
        from mpi4py import MPI

        own = self.counts[: self._n]
        total = comm.allreduce(len(own), op=MPI.SUM)
        once = comm.allreduce(int((own >= 1).sum()), op=MPI.SUM)
        twice = comm.allreduce(int((own >= 2).sum()), op=MPI.SUM)
        firsts = [f for f in comm.allgather(self.first) if f is not None]
        lasts = [f for f in comm.allgather(self.last) if f is not None]
        return {"t_from_ms": self.t_from, "threshold": self.threshold, "nodes": total,
                "fraction_once": once / total, "fraction_twice": twice / total,
                "max_count": comm.allreduce(int(own.max()) if len(own) else 0, op=MPI.MAX),
                "first_ms": min(firsts) if firsts else None,
                "last_ms": max(lasts) if lasts else None,
                "lambda_max": comm.allreduce(self.lam_max, op=MPI.MAX)}

    def finish(self, sim):
        return {"impact_activations": self.record(sim.comm)}


def t_wave_peak(t, phi, qrs_end: float, beat_end: float) -> dict:
    """The T wave's peak of one beat of a pseudo-ECG lead: the largest abs(φ) on
    (qrs_end, beat_end) (``qrs_end``: the tissue's activation complete). Returns its time
    (ms), φ there and its sign; ValueError where the interval holds no sample."""
    t, phi = np.asarray(t, float), np.asarray(phi, float)
    inside = (t > qrs_end) & (t < beat_end)
    if not inside.any():
        raise ValueError(f"no ECG sample between {qrs_end:g} and {beat_end:g} ms")
    k = np.flatnonzero(inside)[int(np.argmax(np.abs(phi[inside])))]
    return {"t_ms": float(t[k]), "phi": float(phi[k]), "sign": int(np.sign(phi[k])),
            "qrs_end_ms": float(qrs_end), "beat_end_ms": float(beat_end)}
