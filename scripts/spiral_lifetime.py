#!/usr/bin/env python
"""How large a slab must be for an unloaded spiral of the paper's model to live 4 s.

For each side L (cm, at the paper's h = 0.062 cm), the S1-S2 protocol of the spiral study
(S1 left strip at 0 ms, S2 lower-left quadrant at ``--t-s2``, or with ``--centred`` at the
time ``mefx reproduce spiral-drift --length L`` uses: t_S2 = APD + L/(2 CV), the tip forming
at the centre) on the unloaded slab, run
for ``--duration`` ms with the tips tracked. Prints one JSON line per L: lifetime of the
tips after S2, the rotation period, drift and meander (mefx.analysis.meander, last 3 s),
the planar CV and the AP wavelength at 100 ms after S1 (u > 0.1 on the centre line), and
rotation period × CV, the wavelength of the rotating wave. Runs in parallel (``--workers``).

    .venv/bin/python scripts/spiral_lifetime.py --lengths 6.2 9.3 12.4 --centred --out out/lifetime
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

H = 0.062


def one(length: float, t_s2: float, duration: float, out: Path) -> dict:
    import numpy as np

    import mefx
    from mefx.analysis.meander import trajectory_metrics
    from mefx.analysis.tips import read_tips_csv

    n = int(round(length / H))
    sc = mefx.scenario_from_dict({
        "name": f"lifetime-L{length:g}", "mesh": {"length": length, "n": n},
        "time": {"dt": 0.1, "duration": duration},
        "stimulus": [{"region": "strip", "cells": 3},
                     {"region": "quadrant", "quadrant": "lower-left", "start": t_s2}],
        "analysis": {"spiral_tips": True, "tips_every": 10, "tips_from_ms": t_s2,
                     "wavelength_at_ms": 100.0},
        "output": {"fields": False, "checkpoint_interval": None}})
    folder = out / f"L{length:g}"
    s = mefx.run(sc, folder, show_progress=False)
    series = s["spiral_tips"]["series"]
    t, tips = np.asarray(series["t"]), np.asarray(series["tips"])
    alive = t[tips > 0]
    tracks = read_tips_csv(folder / "tips.csv") if (folder / "tips.csv").exists() else []
    longest = max(tracks, key=lambda tr: tr.duration_ms, default=None)
    m = (trajectory_metrics(longest.t, longest.X[:, 0], longest.X[:, 1], 3000.0)
         if longest is not None else trajectory_metrics([], [], [], 3000.0))
    cv = s.get("cv_m_per_s")
    period = m.get("rotation_period_ms")
    return {"length_cm": length, "n": n, "t_s2_ms": t_s2, "duration_ms": duration,
            "lifetime_ms": float(alive.max() - t_s2) if len(alive) else 0.0,
            "lives_to_end": bool(len(alive) and alive.max() >= duration - 20.0),
            "cv_m_per_s": cv, "wavelength_100ms_cm": (s.get("wavelength_reference") or {}).get("wavelength_cm"),
            "wavelength_at_edge": (s.get("wavelength_reference") or {}).get("at_edge"),
            "rotation_period_ms": period,
            "rotating_wavelength_cm": None if period is None or cv is None else period * cv / 10.0,
            "core_hull_area_cm2": m["core_hull_area_cm2"], "meander": m["meander"],
            "drift_speed_cm_per_s": m["drift_speed_cm_per_s"], "wall_s": s["wall_s"]}


def centred(length: float) -> float:
    from mefx.experiments import APD_MS, CV_CM_PER_MS

    return round(APD_MS + length / (2 * CV_CM_PER_MS), 1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lengths", type=float, nargs="+", default=[6.2, 9.3, 12.4])
    ap.add_argument("--t-s2", type=float, default=200.0)
    ap.add_argument("--centred", action="store_true", help="t_S2 = APD + L/(2 CV) per L")
    ap.add_argument("--duration", type=float, default=4000.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("out/lifetime"))
    a = ap.parse_args()
    with ProcessPoolExecutor(a.workers) as pool:
        futures = [pool.submit(one, L, centred(L) if a.centred else a.t_s2, a.duration, a.out)
                   for L in sorted(a.lengths, reverse=True)]
        for f in futures:
            print(json.dumps(f.result()), flush=True)


if __name__ == "__main__":
    main()
