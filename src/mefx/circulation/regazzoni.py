"""The closed-loop circulation of Regazzoni et al. 2020 (the PyPI package ``circulation``,
an optional dependency) around mefx's left ventricle.

The package integrates its own ODEs — four chambers, systemic and pulmonary arteries and
veins, valves as smooth diodes — in mmHg, mL and s, and asks for the left ventricle's
pressure at its volume, ``p_LV(V, t)``. :class:`RegazzoniLoop` answers with the same
``volume(p)`` callable :meth:`mefx.circulation.Circulation.step` takes: each step it finds
the cavity pressure p (kPa) that gives the loop's current V_LV (the solid with its volume
held, as in the isovolumic phases), then advances the loop by forward Euler over Δt (ms),
as the package's own ``solve(method="forward_euler")`` does. The explicit step needs
Δt of about 1 ms or less (the package's default is 1 ms).

What the package does on construction and mefx keeps in check: it writes
``parameters.json`` and ``initial_conditions.json`` into ``outdir``, and it calls
``logging.basicConfig`` — done here behind a placeholder handler, so the root logger is
left as it was.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Callable

from mefx.circulation.phases import (EJECTION, FILLING, ISOVOLUMIC_CONTRACTION,
                                     ISOVOLUMIC_RELAXATION, StepTarget, solve_pressure)
from mefx.circulation.windkessel import MMHG, CirculationError, _positive


class RegazzoniLoop:
    """Regazzoni et al. 2020's closed loop with the left ventricle supplied by the caller.

    ``parameters`` and ``initial_state``: the package's (nested dict, mmHg, mL, s; its
    defaults where None); ``outdir``: where the package writes its two JSON files.
    ``t`` (ms), ``volume`` (mL, the loop's V_LV), ``pressure`` (kPa, the last step's)."""

    def __init__(self, outdir: str | Path, parameters: dict | None = None,
                 initial_state: dict | None = None, volume_rtol: float = 1e-10):
        try:
            from circulation.regazzoni2020 import Regazzoni2020
        except ImportError:
            raise CirculationError("circulation.kind = \"regazzoni2020\" needs the package "
                                   "circulation (pip install circulation)") from None
        _positive("circulation", volume_rtol=volume_rtol)
        self._p_mmHg = 0.0
        root, placeholder = logging.getLogger(), logging.NullHandler()
        root.addHandler(placeholder)                 # basicConfig leaves a configured root
        try:
            self.model = Regazzoni2020(parameters=parameters, initial_state=initial_state,
                                       p_LV=lambda V, t: self._p_mmHg, outdir=Path(outdir))
        finally:
            root.removeHandler(placeholder)
        self.t, self.volume_rtol = 0.0, volume_rtol
        self.pressure = float("nan")
        self.phase = FILLING

    @property
    def volume(self) -> float:
        return float(self.model.state[1])

    def step(self, dt: float, volume: Callable[[float], float]) -> tuple[float, str]:
        """The cavity pressure (kPa) at the loop's V_LV — the root of volume(p) = V_LV —
        then the loop advanced by ``dt`` ms; returns (pressure, phase), the phase named
        from the valves' flows (mitral open: filling; aortic open: ejection; both closed:
        isovolumic contraction or relaxation, as the pressure rises or falls)."""
        _positive("step", dt=dt)
        V = self.volume
        target = StepTarget(ISOVOLUMIC_CONTRACTION, "volume", dt, volume=V)
        guess = self.pressure if self.pressure == self.pressure else 0.0
        p, _, _ = solve_pressure(target, volume, guess, V, f"the closed loop at t = {self.t:g} ms",
                                 self.volume_rtol)
        rising = not (p < self.pressure)
        self._p_mmHg = p / MMHG
        t_s = self.t / 1000.0
        dy = self.model.rhs(t_s, self.model.state)
        q_mv, q_av = float(self.model.var[4]), float(self.model.var[5])
        self.model.state += dt / 1000.0 * dy
        self.t += dt
        self.pressure = p
        # the diodes never close fully: a valve is open while it passes more than 1 mL/s
        if q_av > 1.0:
            self.phase = EJECTION
        elif q_mv > 1.0:
            self.phase = FILLING
        else:
            self.phase = ISOVOLUMIC_CONTRACTION if rising else ISOVOLUMIC_RELAXATION
        return p, self.phase
