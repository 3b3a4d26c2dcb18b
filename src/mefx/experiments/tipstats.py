"""Numbers that describe a spiral run's tips: how long a tip lived, how far it wandered,
which way it turned, and how far two runs' tips are apart once mapped by a symmetry."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mefx.analysis.tips import Trajectory, read_tips_csv
from mefx.io import names


def load_tracks(case_dir: Path) -> list[Trajectory]:
    path = Path(case_dir) / "tips.csv"
    if not path.exists() or len(path.read_text().splitlines()) < 2:     # no tip ever
        return []
    return read_tips_csv(path)


def points(tracks: list[Trajectory], t_from: float = -np.inf) -> tuple[np.ndarray, np.ndarray]:
    """All tip samples (t, X) at t ≥ t_from, sorted by time."""
    if not tracks:
        return np.empty(0), np.empty((0, 2))
    t = np.concatenate([tr.t for tr in tracks])
    X = np.concatenate([tr.X for tr in tracks])
    keep = t >= t_from - 1e-9
    order = np.argsort(t[keep], kind="stable")
    return t[keep][order], X[keep][order]


def stats(summary: dict, tracks: list[Trajectory], t_from: float, label: str = "spiral_tips") -> dict:
    """``lifetime_ms``: from t_from to the last sample with a tip (0: none);
    ``extent_cm``: radius of gyration of every tip position since t_from (reference
    frame); ``path_speed_cm_per_ms``: the longest track's path length over its duration;
    ``charge``: of the longest track (+1: counter-clockwise); ``gone``: no tip in the last
    sample (the spiral left, or died); ``chirality``: the sign of the tips' charge summed
    over every sample (+1: counter-clockwise), the rotation of a spiral whose tracker
    splits its tip into many short tracks."""
    series = (summary.get(label) or {}).get("series") or {"t_ms": [], "tips": []}
    t = np.asarray(names.read(series, "t_ms", names.TIPS_SERIES), float)    # older ones' too
    n = np.asarray(series["tips"], int)
    on = t[(n > 0) & (t >= t_from - 1e-9)]
    tp, X = points(tracks, t_from)
    longest = max(tracks, key=lambda tr: tr.duration_ms, default=None)
    speed = None
    if longest is not None and longest.duration_ms > 0:
        speed = float(np.sum(np.linalg.norm(np.diff(longest.X, axis=0), axis=1)) / longest.duration_ms)
    summaries = (summary.get(label) or {}).get("tracks", [])
    main = next((tk for tk in summaries if longest is not None and tk["tip_id"] == longest.tip_id),
                None)
    net = sum(tk["charge"] * tk["points"] for tk in summaries if tk["t_last_ms"] >= t_from - 1e-9)
    return {"lifetime_ms": float(on.max() - t_from) if len(on) else 0.0,
            "last_tip_ms": float(on.max()) if len(on) else None,
            "extent_cm": float(np.sqrt(np.mean(np.sum((X - X.mean(axis=0)) ** 2, axis=1))))
            if len(X) > 1 else None,
            "bbox_cm": [float(v) for v in (*X.min(axis=0), *X.max(axis=0))] if len(X) else None,
            "path_speed_cm_per_ms": speed, "tracks": len(tracks),
            "longest_track_ms": longest.duration_ms if longest is not None else 0.0,
            "charge": main["charge"] if main else None, "chirality": int(np.sign(net)),
            "gone": bool(len(n) and n[-1] == 0), "t_end_ms": float(t[-1]) if len(t) else None}


def separation(a: list[Trajectory], b: list[Trajectory], mapping, t_from: float) -> dict:
    """Distance from each tip of run ``a``, mapped by ``mapping`` (X → X'), to the
    nearest tip of run ``b`` at the same sample time; max and mean over the times both
    have tips, the first time it exceeds 0.1 cm, and the times only one has tips."""
    ta, Xa = points(a, t_from)
    tb, Xb = points(b, t_from)
    Xa = mapping(Xa) if len(Xa) else Xa
    times = np.intersect1d(np.round(ta, 6), np.round(tb, 6))
    d = []
    for t in times:
        pa, pb = Xa[np.abs(ta - t) < 1e-6], Xb[np.abs(tb - t) < 1e-6]
        d.append(float(np.max(np.min(np.linalg.norm(pa[:, None] - pb[None], axis=2), axis=1))))
    d = np.asarray(d)
    only = len(np.setxor1d(np.round(ta, 6), np.round(tb, 6)))
    apart = times[d > 0.1] if len(d) else np.empty(0)
    return {"common_samples": int(len(times)), "samples_one_run_only": int(only),
            "max_cm": float(d.max()) if len(d) else None, "mean_cm": float(d.mean()) if len(d) else None,
            "first_apart_ms": float(apart[0]) if len(apart) else None}
