"""The four phases of a beat as a state machine around a ventricle whose cavity volume at
a pressure the caller computes (the solid, or any model of it).

Units: kPa, mL, ms (:mod:`mefx.circulation.windkessel` says why). Each mechanics step the
coupled solver calls :meth:`Circulation.step` with the state at t^n, the step Δt and
``volume(p)``: the cavity volume (mL) of the ventricle at the end of the step loaded by
the cavity pressure p (kPa), everything else of the step (activation, time) fixed. The
circulation finds the pressure p^{n+1} of the phase and returns the new state. Per phase
the equation it solves for p (``StepTarget.residual``), V = volume(p):

- ``filling`` (mitral valve open): the pressure is prescribed, a ramp from the pressure
  the phase began with to the end-diastolic pressure p_ed over ``filling_ms``, then held:
  p = p_start + (p_ed − p_start) min(1, (t − t_start)/filling_ms).
- ``isovolumic contraction`` and ``isovolumic relaxation`` (both valves closed): the
  pressure is the unknown that holds the volume, V(p) = V_held (the volume the phase
  began with).
- ``ejection`` (aortic valve open): the outflow Q = (V^n − V)/Δt enters the Windkessel,
  whose aortic pressure is affine in it, p = a + b Q (``Windkessel.aortic_affine``):
  V(p) − V^n + Δt (p − a)/b = 0.

The valves, checked on the step's solution (a change re-solves the same step in the new
phase; at most a few per step):

- filling → isovolumic contraction when the volume falls at the filling pressure,
  V < V^n (1 − ``volume_rtol``): the ventricle contracts, the inflow reverses, the mitral
  valve closes (at the start of a beat, when the ramp has reached p_ed and the activation
  begins);
- isovolumic contraction → ejection when p > p_a, the Windkessel's pressure (the aortic
  valve opens), or back to filling when p < p_atrial (a contraction too weak to open it);
- ejection → isovolumic relaxation when the flow reverses, Q < 0 (the aortic valve
  closes);
- isovolumic relaxation → filling when p < p_atrial (the mitral valve opens).

The scalar equations are solved by the secant method, safeguarded by bisection once a
sign change is bracketed, to abs(V(p) − V_target) ≤ ``volume_rtol`` abs(V^n): each evaluation
of ``volume`` is one solve of the solid. A coupled solver that treats p as an unknown of
its own Newton system uses :meth:`Circulation.target` (the residual and its derivatives)
and :meth:`Circulation.accept` instead (:mod:`mefx.circulation.monolithic` for the solid).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

from mefx.circulation.windkessel import MMHG, CirculationError, Windkessel, _finite, _positive

FILLING = "filling"
ISOVOLUMIC_CONTRACTION = "isovolumic contraction"
EJECTION = "ejection"
ISOVOLUMIC_RELAXATION = "isovolumic relaxation"
PHASES = (FILLING, ISOVOLUMIC_CONTRACTION, EJECTION, ISOVOLUMIC_RELAXATION)
TARGET_KINDS = ("pressure", "volume", "windkessel")


@dataclass(frozen=True)
class CirculationState:
    """The circulation at one time: ``t`` (ms), ``phase``, the cavity ``pressure`` (kPa) and
    ``volume`` (mL), the Windkessel's ``p_arterial`` (kPa), the outflow ``flow`` over the
    step that ended here (mL/ms, positive out of the ventricle), and what the phase began
    with: ``phase_start_t``, ``phase_start_p`` (the filling ramp's start) and
    ``held_volume`` (the isovolumic phases' volume)."""

    t: float
    phase: str
    pressure: float
    volume: float
    p_arterial: float
    flow: float = 0.0
    phase_start_t: float = 0.0
    phase_start_p: float = 0.0
    held_volume: float = math.nan
    iterations: int = 0

    def __post_init__(self):
        if self.phase not in PHASES:
            raise CirculationError(f"state.phase must be one of {', '.join(PHASES)}, "
                                   f"got {self.phase!r}")


@dataclass(frozen=True)
class StepTarget:
    """The equation of one step in one phase, r(p, V) = 0 with V the cavity volume at p:

    ``kind`` "pressure": r = p − ``pressure``; "volume": r = V − ``volume``;
    "windkessel": r = V − ``volume`` + Δt (p − a)/b (mL for the last two, kPa for the
    first). ``dr_dp``, ``dr_dV``: its partial derivatives."""

    phase: str
    kind: str
    dt: float
    pressure: float = math.nan
    volume: float = math.nan
    a: float = math.nan
    b: float = math.nan

    def __post_init__(self):
        if self.phase not in PHASES:
            raise CirculationError(f"target.phase must be one of {', '.join(PHASES)}, "
                                   f"got {self.phase!r}")
        if self.kind not in TARGET_KINDS:
            raise CirculationError(f"target.kind must be one of {', '.join(TARGET_KINDS)}, "
                                   f"got {self.kind!r}")
        _finite("target", dt=self.dt)

    def residual(self, p: float, V: float) -> float:
        if self.kind == "pressure":
            return p - self.pressure
        if self.kind == "volume":
            return V - self.volume
        return V - self.volume + self.dt * (p - self.a) / self.b

    @property
    def dr_dp(self) -> float:
        return {"pressure": 1.0, "volume": 0.0}.get(self.kind, self.dt / self.b)

    @property
    def dr_dV(self) -> float:
        return 0.0 if self.kind == "pressure" else 1.0


@dataclass(frozen=True)
class Circulation:
    """A left ventricle's valves and load: the ``windkessel`` it ejects into, the
    end-diastolic pressure ``p_ed`` the filling ramps to over ``filling_ms``, the atrial
    pressure ``p_atrial`` below which the mitral valve opens (kPa, ms), and the solves'
    relative volume tolerance ``volume_rtol`` and iteration limit ``max_iterations``.

    Defaults: p_ed = 8 mmHg, p_atrial = 6 mmHg, a filling ramp of 200 ms."""

    windkessel: Windkessel = field(default_factory=Windkessel)
    p_ed: float = 8.0 * MMHG
    p_atrial: float = 6.0 * MMHG
    filling_ms: float = 200.0
    volume_rtol: float = 1e-10
    max_iterations: int = 50

    def __post_init__(self):
        if not isinstance(self.windkessel, Windkessel):
            raise CirculationError("circulation.windkessel must be a Windkessel")
        _finite("circulation", p_atrial=self.p_atrial)
        _positive("circulation", p_ed=self.p_ed, filling_ms=self.filling_ms,
                  volume_rtol=self.volume_rtol)
        if self.p_ed < self.p_atrial:
            raise CirculationError(f"circulation.p_ed ({self.p_ed:g} kPa) must not be below "
                                   f"circulation.p_atrial ({self.p_atrial:g} kPa): the filling "
                                   "would close the mitral valve it opened")
        if not (isinstance(self.max_iterations, int) and self.max_iterations >= 2):
            raise CirculationError(f"circulation.max_iterations must be an integer ≥ 2, got "
                                   f"{self.max_iterations!r}")

    # -- the state machine ------------------------------------------------------------
    def initial_state(self, volume: Callable[[float], float], p_arterial: float,
                      t: float = 0.0, pressure: float = 0.0) -> CirculationState:
        """Filling from ``pressure`` (kPa, the unloaded ventricle by default) at time
        ``t``, the Windkessel at ``p_arterial`` (kPa); ``volume(pressure)`` is evaluated
        once."""
        _finite("initial state", p_arterial=p_arterial, t=t, pressure=pressure)
        V = float(volume(pressure))
        if not (math.isfinite(V) and V > 0):
            raise CirculationError(f"the cavity volume at {pressure:g} kPa is {V!r} mL: not a "
                                   "positive volume")
        return CirculationState(t, FILLING, pressure, V, p_arterial, 0.0, t, pressure)

    def target(self, state: CirculationState, dt: float, phase: str | None = None) -> StepTarget:
        """The equation of the step from ``state`` over ``dt`` in ``phase`` (the state's
        own by default)."""
        phase = phase or state.phase
        t = state.t + dt
        if phase == FILLING:
            start_t, start_p = ((state.phase_start_t, state.phase_start_p)
                                if state.phase == FILLING else (state.t, state.pressure))
            s = min(1.0, (t - start_t) / self.filling_ms)
            return StepTarget(phase, "pressure", dt, pressure=start_p + (self.p_ed - start_p) * s)
        if phase in (ISOVOLUMIC_CONTRACTION, ISOVOLUMIC_RELAXATION):
            held = state.held_volume if state.phase == phase else state.volume
            return StepTarget(phase, "volume", dt, volume=held)
        a, b = self.windkessel.aortic_affine(state.p_arterial, dt)
        return StepTarget(phase, "windkessel", dt, volume=state.volume, a=a, b=b)

    def accept(self, state: CirculationState, target: StepTarget, p: float, V: float,
               iterations: int = 0) -> CirculationState | str:
        """The state at t^n + Δt if the solution (p, V) of ``target`` keeps its phase's
        valves as they are; otherwise the name of the phase to re-solve the step in."""
        phase, dt = target.phase, target.dt
        flow = (state.volume - V) / dt
        p_a_closed = self.windkessel.advance(state.p_arterial, 0.0, dt)
        # a filling entered in this very step (from relaxation) fills: no closing back
        if phase == FILLING and state.phase == FILLING \
                and V < state.volume * (1.0 - self.volume_rtol):
            return ISOVOLUMIC_CONTRACTION
        if phase == ISOVOLUMIC_CONTRACTION and p > p_a_closed:
            return EJECTION
        if phase == ISOVOLUMIC_CONTRACTION and p < self.p_atrial:
            return FILLING                           # too weak to open the aortic valve
        if phase == EJECTION and flow < 0.0:
            return ISOVOLUMIC_RELAXATION
        if phase == ISOVOLUMIC_RELAXATION and p < self.p_atrial:
            return FILLING
        t = state.t + dt
        p_a = self.windkessel.advance(state.p_arterial, flow, dt) if phase == EJECTION \
            else p_a_closed
        if phase == state.phase:
            start_t, start_p, held = state.phase_start_t, state.phase_start_p, state.held_volume
        else:
            start_t, start_p, held = state.t, state.pressure, state.volume
        if phase in (FILLING, EJECTION):
            held = math.nan
        return CirculationState(t, phase, p, V, p_a, flow,
                                start_t, start_p, held, iterations)

    def step(self, state: CirculationState, dt: float, volume: Callable[[float], float]
             ) -> CirculationState:
        """The state at t^n + ``dt`` from ``state``; ``volume(p)`` is the cavity volume at
        the end of the step under pressure p. Raises CirculationError naming the phase and
        time where no pressure can be found."""
        _positive("step", dt=dt)
        phase, tried = state.phase, []
        for _ in range(len(PHASES) + 1):
            tried.append(phase)
            target = self.target(state, dt, phase)
            p, V, n = self._solve(target, state, volume)
            out = self.accept(state, target, p, V, n)
            if isinstance(out, CirculationState):
                return out
            phase = out
        raise CirculationError(f"the valves do not settle at t = {state.t + dt:g} ms "
                               f"(phases tried: {' → '.join(tried)})")

    # -- the scalar solve -------------------------------------------------------------
    def _solve(self, target: StepTarget, state: CirculationState,
               volume: Callable[[float], float]) -> tuple[float, float, int]:
        return solve_pressure(target, volume, state.pressure, state.volume,
                              f"{target.phase} at t = {state.t + target.dt:g} ms",
                              self.volume_rtol, self.max_iterations)


def solve_pressure(target: StepTarget, volume: Callable[[float], float], p_guess: float,
                   V_scale: float, where: str, volume_rtol: float = 1e-10,
                   max_iterations: int = 50) -> tuple[float, float, int]:
    """(p, V(p), solves): the root of ``target.residual(p, volume(p))`` from ``p_guess``
    (kPa) to abs(r) ≤ ``volume_rtol`` abs(``V_scale``); the secant method, safeguarded by
    bisection once a sign change is bracketed (the residual increases with p).
    CirculationError naming ``where`` if none is found."""
    def V_of(p):
        V = float(volume(p))
        if not math.isfinite(V):
            raise CirculationError(f"{where}: the cavity volume at {p:g} kPa is {V!r}")
        return V

    if target.kind == "pressure":
        return target.pressure, V_of(target.pressure), 1
    tol = volume_rtol * max(abs(V_scale), 1e-300)

    def r(p):
        V = V_of(p)
        return target.residual(p, V), V

    p0 = p_guess
    r0, V0 = r(p0)
    if abs(r0) <= tol:
        return p0, V0, 1
    dp = max(1e-3, 1e-2 * abs(p0))
    p1 = p0 - math.copysign(dp, r0)
    r1, V1 = r(p1)
    n, lo, hi = 2, None, None                        # a bracket: r(lo) < 0 < r(hi)
    for _ in range(max_iterations):
        for p_, r_ in ((p0, r0), (p1, r1)):
            if r_ < 0 and (lo is None or p_ > lo[0]):
                lo = (p_, r_)
            if r_ > 0 and (hi is None or p_ < hi[0]):
                hi = (p_, r_)
        if abs(r1) <= tol:
            return p1, V1, n
        p2 = p1 - r1 * (p1 - p0) / (r1 - r0) if r1 != r0 else math.nan
        if lo is not None and hi is not None:
            if not (min(lo[0], hi[0]) < p2 < max(lo[0], hi[0])):
                p2 = 0.5 * (lo[0] + hi[0])           # bisection where the secant leaves it
        elif not math.isfinite(p2) or abs(p2 - p1) > 100 * max(abs(p1 - p0), dp):
            p2 = p1 + 10 * (p1 - p0) if math.isfinite(p2) else p1 - math.copysign(dp, r1)
        p0, r0 = p1, r1
        p1 = p2
        r1, V1 = r(p1)
        n += 1
    raise CirculationError(f"{where}: no pressure found within {max_iterations} "
                           f"solves (last {p1:g} kPa, volume residual {r1:g} mL)")
