"""The three-element Windkessel: the arterial load a left ventricle ejects into.

Units throughout: pressure kPa, volume mL, time ms, so resistance kPa·ms/mL and
compliance mL/kPa. kPa because the solid's stresses are in kPa (the cavity pressure is a
traction on the endocardium: no conversion at the interface), mL because the ventricle's
mesh is in cm (cm³ = mL), ms because the EP's clock is. ``MMHG`` converts the clinical
unit: 1 mmHg = 0.133322 kPa.

The circuit: the ventricle's outflow Q (mL/ms, positive out of the ventricle) passes the
characteristic resistance R_c into the compliance C, which drains through the peripheral
resistance R_p to the venous pressure p_v:

    C dp_a/dt = Q − (p_a − p_v)/R_p,          p_ao = p_a + R_c Q,

p_a the pressure on the compliance (the state), p_ao the pressure at the aortic valve.
With the valve closed (Q = 0) the pressure decays exponentially, τ = R_p C:

    p_a(t) = p_v + (p_a(0) − p_v) e^{−t/τ}.

One step of length Δt with Q constant over it is integrated exactly (the equation is
linear with constant coefficients):

    p_a(t + Δt) = p_v + R_p Q + (p_a(t) − p_v − R_p Q) e^{−Δt/τ},

so the aortic pressure at the end of the step is affine in the step's flow,
p_ao = a + b Q with a = p_v + (p_a − p_v) e^{−Δt/τ}, b = R_c + R_p (1 − e^{−Δt/τ}): the
coupled ventricle–Windkessel step is a scalar equation in the cavity pressure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mefx.errors import CirculationError

MMHG = 0.133322387415
"""One mmHg in kPa."""


def _positive(owner: str, **fields: float) -> None:
    for name, value in fields.items():
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise CirculationError(f"{owner}.{name} must be a positive finite number, "
                                   f"got {value!r}")


def _finite(owner: str, **fields: float) -> None:
    for name, value in fields.items():
        if not (isinstance(value, (int, float)) and math.isfinite(value)):
            raise CirculationError(f"{owner}.{name} must be a finite number, got {value!r}")


@dataclass(frozen=True)
class Windkessel:
    """Three-element Windkessel (see the module): ``R_c`` characteristic resistance and
    ``R_p`` peripheral resistance (kPa·ms/mL), ``C`` compliance (mL/kPa), ``p_venous``
    the pressure it drains to (kPa).

    Defaults: a human systemic circulation, R_c = 0.05 mmHg·s/mL, R_p = 1.0 mmHg·s/mL,
    C = 1.5 mL/mmHg (τ = R_p C = 1.5 s), p_v = 0 (Westerhof et al., Med Biol Eng
    Comput 2009, the three-element model's typical values). For a ventricle k times
    smaller in volume, multiply the resistances by k and divide C by k (same pressures)."""

    R_c: float = 0.05 * MMHG * 1000.0
    R_p: float = 1.0 * MMHG * 1000.0
    C: float = 1.5 / MMHG
    p_venous: float = 0.0

    def __post_init__(self):
        _positive("windkessel", R_c=self.R_c, R_p=self.R_p, C=self.C)
        _finite("windkessel", p_venous=self.p_venous)

    def scaled(self, volume_ratio: float) -> "Windkessel":
        """The same load for a ventricle whose volumes are ``volume_ratio`` times this
        one's: resistances ÷ ratio, compliance × ratio — the same pressures for flows and
        volumes scaled by the ratio, the same τ (e.g. the Land 2015 ventricle, about
        2.5 mL, against the human defaults, about 120 mL: ratio 1/48)."""
        _positive("windkessel.scaled", volume_ratio=volume_ratio)
        return Windkessel(self.R_c / volume_ratio, self.R_p / volume_ratio,
                          self.C * volume_ratio, self.p_venous)

    @property
    def tau(self) -> float:
        """The diastolic decay time R_p C (ms)."""
        return self.R_p * self.C

    def decay(self, p_a0: float, t: float) -> float:
        """The closed form with the valve closed: p_a(t) from p_a(0) = ``p_a0`` (kPa)."""
        return self.p_venous + (p_a0 - self.p_venous) * math.exp(-t / self.tau)

    def advance(self, p_a: float, flow: float, dt: float) -> float:
        """p_a after ``dt`` ms of constant outflow ``flow`` (mL/ms) into the Windkessel,
        exactly (see the module)."""
        e = math.exp(-dt / self.tau)
        return self.p_venous + self.R_p * flow + (p_a - self.p_venous - self.R_p * flow) * e

    def aortic_affine(self, p_a: float, dt: float) -> tuple[float, float]:
        """(a, b): the aortic pressure at the end of a step of ``dt`` ms with constant
        flow Q is a + b Q (kPa, kPa·ms/mL)."""
        e = math.exp(-dt / self.tau)
        return self.p_venous + (p_a - self.p_venous) * e, self.R_c + self.R_p * (1.0 - e)
