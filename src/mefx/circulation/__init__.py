"""The circulation a ventricle beats against: a three-element Windkessel
(:mod:`~mefx.circulation.windkessel`) and the four phases of a beat as a state machine
(:mod:`~mefx.circulation.phases`). Units: kPa, mL, ms.

A coupled solver calls, each mechanics step, ``state = circulation.step(state, dt,
volume)`` with ``volume(p)`` the cavity volume of the solid at the end of the step under
cavity pressure p; ``state.pressure`` and ``state.phase`` are the step's answer.
:class:`mefx.circulation.regazzoni.RegazzoniLoop` puts the closed loop of the optional
``circulation`` package (Regazzoni et al. 2020) behind the same ``volume(p)``.
"""

from mefx.circulation.phases import (EJECTION, FILLING, ISOVOLUMIC_CONTRACTION,
                                     ISOVOLUMIC_RELAXATION, PHASES, Circulation,
                                     CirculationState, StepTarget)
from mefx.circulation.windkessel import MMHG, CirculationError, Windkessel

__all__ = ["Circulation", "CirculationError", "CirculationState", "EJECTION", "FILLING",
           "ISOVOLUMIC_CONTRACTION", "ISOVOLUMIC_RELAXATION", "MMHG", "PHASES", "StepTarget",
           "Windkessel"]
