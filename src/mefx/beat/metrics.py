"""What a beat's pressure–volume record says. Units: kPa, mL, ms in; mmHg beside kPa out.

- EDV: the volume when the mitral valve closes (the last filling volume before the first
  isovolumic contraction; the largest volume when the beat never leaves filling);
- ESV: the smallest volume from then on; EF = (EDV − ESV)/EDV;
- stroke work: the work the wall does on the blood over the beat from end-diastole,
  W = −∫ p dV (trapezoidal, kPa·mL = mJ), the area of the PV loop when it closes;
- dP/dt max: the largest pressure rise over one mechanics step from end-diastole on
  (kPa/ms = 1000 kPa/s);
- the time spent in each phase and when each first began (a step that ends in a new
  phase began it: the phase starts at the step's start, the record's first phase at its
  first time); ``refilling_ms``: when the mitral valve opens again (filling after
  isovolumic relaxation), None where it does not.
"""

from __future__ import annotations

import numpy as np

from mefx.circulation import MMHG
from mefx.io import names


def pv_metrics(record: list[dict]) -> dict:
    """The metrics of the module's docstring from ``record``, rows of the beat's record
    (:data:`mefx.io.names.RECORD`: ``t_ms``, ``phase``, ``cavity_pressure_kPa``,
    ``cavity_volume_mL``; a stored record's older names read too)."""
    t = np.array([names.read(r, "t_ms", names.RECORD) for r in record])
    p = np.array([names.read(r, "cavity_pressure_kPa", names.RECORD) for r in record])
    V = np.array([names.read(r, "cavity_volume_mL", names.RECORD) for r in record])
    phases = [r["phase"] for r in record]
    ivc = [k for k in range(1, len(phases))
           if phases[k] != "filling" and phases[k - 1] == "filling"]
    ed = ivc[0] - 1 if ivc else int(np.argmax(V))
    edv = float(V[ed])
    esv = float(V[ed:].min())
    work = (float(-np.sum(0.5 * (p[ed + 1:] + p[ed:-1]) * np.diff(V[ed:])))
            if len(V) > ed + 1 else 0.0)
    # from end-diastole on: the filling ramp's own rise is not the contraction's
    dpdt = np.diff(p[ed:]) / np.diff(t[ed:]) if len(t) > ed + 1 else np.zeros(1)
    starts, durations, refilling = {phases[0]: float(t[0])}, {}, None
    for k in range(1, len(phases)):
        durations[phases[k]] = durations.get(phases[k], 0.0) + (t[k] - t[k - 1])
        if phases[k] != phases[k - 1]:
            starts.setdefault(phases[k], float(t[k - 1]))
            if phases[k] == "filling" and phases[k - 1] == "isovolumic relaxation" \
                    and refilling is None:
                refilling = float(t[k - 1])
    return {"EDV_mL": edv, "ESV_mL": esv, "EF": (edv - esv) / edv if edv > 0 else None,
            "stroke_volume_mL": edv - esv,
            "peak_pressure_kPa": float(p.max()), "peak_pressure_mmHg": float(p.max() / MMHG),
            "stroke_work_mJ": work,
            "dPdt_max_kPa_per_s": float(1000.0 * dpdt.max()),
            "dPdt_max_mmHg_per_s": float(1000.0 * dpdt.max() / MMHG),
            "end_diastole_ms": float(t[ed]),
            "phase_starts_ms": starts, "phase_ms": {k: float(v) for k, v in durations.items()},
            "refilling_ms": refilling,
            "ejected": "ejection" in phases}
