"""Both ventricles in Regazzoni et al. 2020's closed loop (the PyPI package ``circulation``,
an optional dependency): :class:`BiventricularLoop` takes the left and the right
ventricle from the caller, two cavities of one solid.

Each step Δt (ms) finds the two cavity pressures p = (p_LV, p_RV) (kPa) at the step's end
that make the solid's two volumes those of the loop,

    R(p) = V_solid(p) − V_loop(p) = 0,

V_loop(p) the loop's (V_LV, V_RV) after Δt with both ventricular pressures held at p
(the rest of the loop — atria, arteries, veins, valves — advanced by forward Euler
sub-steps of at most ``substep_ms``). Holding p at its end-of-step value is backward
Euler in the ventricles: a stiff, small cavity (the solid's elastance over the valves'
R_min) stays stable at Δt_mech of 5–10 ms, where the explicit step of
:class:`~mefx.circulation.regazzoni.RegazzoniLoop` (p at the step's start) needs Δt of
about 1 ms or less.

The 2×2 solve is an interface quasi-Newton: the solid is modelled as linear,
V_solid(p) ≈ V_k + C (p − p_k), with C its 2×2 compliance (mL/kPa); the cheap loop is
then solved exactly against that model (Newton with backtracking, its Jacobian by
finite differences of the loop alone), the solid solved at the answer, and C updated by
Broyden's ("good") update from the solid's own volume change; repeat until |R_i| ≤
``volume_rtol`` V_i. C starts from finite differences of two solid solves (the first
step, and again after a step that needed more than ``max_iterations``/2 iterations) and
is carried from step to step. The step's first trial pressure is predicted: the solid's
drift at fixed pressure (its T_a changing) taken as the last step's, V ≈ V_n + drift +
C (p − p_n), the loop solved against that. A step costs about 2–5 solid solves. All the valves'
nonlinearity (the smooth diodes switch over ~0.01 mmHg) is in the loop's inner solve,
never in the solid's.

Units: kPa, mL, ms at this interface; the package's own mmHg, mL, s inside.
``scale`` k sizes the package's human loop (V_LV ≈ 120 mL) to a smaller heart at the same
pressures and time constants: volumes and compliances × k, resistances and inductances
÷ k, elastances ÷ k (so flows × k).
"""

from __future__ import annotations

import copy
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from mefx.circulation.phases import (EJECTION, FILLING, ISOVOLUMIC_CONTRACTION,
                                     ISOVOLUMIC_RELAXATION)
from mefx.circulation.windkessel import MMHG, CirculationError, _positive

VENTRICLES = ("lv", "rv")
# index of V_LV, V_RV in the package's state; of (inflow, outflow) valves in its var
_V = (1, 3)
_VALVES = {"lv": (4, 5), "rv": (6, 7)}          # (Q_MV, Q_AV), (Q_TV, Q_PV)


def scaled_parameters(k: float, parameters: dict | None = None) -> dict:
    """The package's parameters (defaults where None, units removed) for a heart k times
    the size (module docstring)."""
    from circulation.base import remove_units
    from circulation.regazzoni2020 import Regazzoni2020

    _positive("circulation", scale=k)
    p = copy.deepcopy(parameters) if parameters is not None else \
        remove_units(Regazzoni2020.default_parameters())
    for chamber in p["chambers"].values():
        chamber["EA"] /= k
        chamber["EB"] /= k
        chamber["V0"] *= k
    for valve in p["valves"].values():
        valve["Rmin"] /= k
        valve["Rmax"] /= k
    for side in ("SYS", "PUL"):
        c = p["circulation"][side]
        for key in ("R_AR", "R_VEN", "L_AR", "L_VEN"):
            c[key] /= k
        for key in ("C_AR", "C_VEN"):
            c[key] *= k
    return p


def scaled_initial_state(k: float, initial_state: dict | None = None) -> dict:
    """The package's initial state (defaults where None) for a heart k times the size:
    volumes and flows × k, pressures as they are."""
    from circulation.base import remove_units
    from circulation.regazzoni2020 import Regazzoni2020

    s = dict(initial_state) if initial_state is not None else \
        remove_units(Regazzoni2020.default_initial_conditions())
    return {n: (v * k if n.startswith(("V_", "Q_")) else v) for n, v in s.items()}


@dataclass(frozen=True)
class LoopStep:
    """One step's answer: ``t`` (ms, the step's end), ``pressure`` (p_LV, p_RV kPa),
    ``volume`` (V_LV, V_RV mL), ``phase`` (each ventricle's, named from its valves),
    ``flows`` (mL/s, the package's Q_MV, Q_AV, Q_TV, Q_PV at the step's end),
    ``p_arterial`` (p_AR_SYS, p_AR_PUL kPa), ``solves`` (solid solves this step),
    ``iterations`` (quasi-Newton iterations)."""

    t: float
    pressure: tuple[float, float]
    volume: tuple[float, float]
    phase: tuple[str, str]
    flows: dict
    p_arterial: tuple[float, float]
    solves: int
    iterations: int


class BiventricularLoop:
    """Regazzoni et al. 2020's closed loop with both ventricles supplied by the caller
    (module docstring). ``parameters``, ``initial_state``: the package's (mmHg, mL, s;
    its defaults where None) before ``scale``; ``outdir``: where the package writes its
    two JSON files. ``t`` (ms), ``volumes`` (mL), ``pressures`` (kPa, the last step's)."""

    def __init__(self, outdir: str | Path, parameters: dict | None = None,
                 initial_state: dict | None = None, scale: float = 1.0,
                 substep_ms: float = 0.5, volume_rtol: float = 1e-6,
                 max_iterations: int = 20, fd_kpa: float = 0.01):
        try:
            from circulation.regazzoni2020 import Regazzoni2020
        except ImportError:
            raise CirculationError("the biventricular loop needs the package circulation "
                                   "(pip install circulation)") from None
        _positive("circulation", substep_ms=substep_ms, volume_rtol=volume_rtol,
                  fd_kpa=fd_kpa)
        if not (isinstance(max_iterations, int) and max_iterations >= 2):
            raise CirculationError(f"circulation.max_iterations must be an integer >= 2, "
                                   f"got {max_iterations!r}")
        self._held = np.zeros(2)                    # the ventricles' pressures, mmHg
        root, placeholder = logging.getLogger(), logging.NullHandler()
        root.addHandler(placeholder)                 # basicConfig leaves a configured root
        try:
            self.model = Regazzoni2020(
                parameters=scaled_parameters(scale, parameters),
                initial_state=scaled_initial_state(scale, initial_state),
                p_LV=lambda V, t: self._held[0], p_RV=lambda V, t: self._held[1],
                outdir=Path(outdir))
        finally:
            root.removeHandler(placeholder)
        self.scale, self.substep_ms, self.volume_rtol = scale, substep_ms, volume_rtol
        self.max_iterations, self.fd_kpa = max_iterations, fd_kpa
        self.open_flow = 1.0 * scale      # mL/s: the diodes never close; open above this
        self.t = 0.0
        self.pressures = np.full(2, np.nan)
        self.compliance: np.ndarray | None = None    # C, mL/kPa (carried step to step)
        self.phases = (FILLING, FILLING)
        self.last: LoopStep | None = None
        self._last_volumes: np.ndarray | None = None     # the solid's at the last step's end
        self._drift: np.ndarray | None = None

    # -- the loop alone ------------------------------------------------------------
    @property
    def state(self) -> np.ndarray:
        return self.model.state

    @property
    def volumes(self) -> np.ndarray:
        return np.array([self.model.state[i] for i in _V])

    def set_volumes(self, volumes) -> None:
        """The loop's V_LV, V_RV (mL): to start it from the solid's filled cavities."""
        for i, v in zip(_V, volumes):
            self.model.state[i] = float(v)

    def advance(self, dt: float, p: np.ndarray, state: np.ndarray | None = None) -> np.ndarray:
        """The loop's state after ``dt`` ms from ``state`` (the current one where None),
        both ventricular pressures held at p (kPa); the loop itself is left as it was."""
        y = np.array(self.model.state if state is None else state, dtype=float)
        n = max(1, int(np.ceil(dt / self.substep_ms - 1e-12)))
        h = dt / n / 1000.0
        self._held[:] = np.asarray(p, dtype=float) / MMHG
        t = self.t / 1000.0
        for _ in range(n):
            y = y + h * self.model.rhs(t, y)
            t += h
        return y

    def _loop_volumes(self, dt, p):
        y = self.advance(dt, p)
        return np.array([y[i] for i in _V]), y

    def _solve_model(self, dt, p0, V0, C) -> np.ndarray:
        """p with V0 + C (p − p0) = V_loop(p): Newton, Jacobian by differences of the loop,
        halving the step until |r| falls."""
        def r(p):
            return V0 + C @ (p - p0) - self._loop_volumes(dt, p)[0]

        p = p0.copy()
        rp = r(p)
        scale = np.maximum(np.abs(V0), 1e-12)
        for _ in range(100):
            if np.all(np.abs(rp) <= 0.01 * self.volume_rtol * scale):
                return p
            J = np.empty((2, 2))
            for j in range(2):
                d = 1e-6 * max(1.0, abs(p[j]))
                e = np.zeros(2)
                e[j] = d
                J[:, j] = (r(p + e) - rp) / d
            try:
                dp = -np.linalg.solve(J, rp)
            except np.linalg.LinAlgError:
                dp = -rp / np.diag(J)
            step, norm = 1.0, np.linalg.norm(rp / scale)
            while step > 1e-6:
                trial = p + step * dp
                rt = r(trial)
                if np.linalg.norm(rt / scale) < norm:
                    break
                step *= 0.5
            else:
                return p                       # no descent: the best the model gives
            p, rp = trial, rt
        return p

    # -- one step -------------------------------------------------------------------
    def step(self, dt: float, volumes: Callable[[np.ndarray], np.ndarray]) -> LoopStep:
        """Advance by ``dt`` ms: find p (kPa, the module's R(p) = 0) with ``volumes(p)``
        the solid's two cavity volumes (mL) under p at the step's end, then the loop over
        dt with p held. Raises CirculationError where it does not converge."""
        _positive("step", dt=dt)
        p = self.pressures.copy()
        if not np.all(np.isfinite(p)):
            p = np.zeros(2)
        solves = 0

        def solid(p):
            nonlocal solves
            solves += 1
            return np.asarray(volumes(np.asarray(p, dtype=float)), dtype=float)

        if self.compliance is not None and self._drift is not None:
            # predictor: the solid's drift at fixed pressure (its T_a changing) as the last
            # step's, V ≈ V_n + drift + C (p − p_n), the loop solved against that model
            p = self._solve_model(dt, p, self._last_volumes + self._drift, self.compliance)
        Vs = solid(p)
        if self.compliance is None:
            self.compliance = self._difference_compliance(solid, p, Vs)
        C = self.compliance
        scale = np.maximum(np.abs(Vs), 1e-12)
        for it in range(1, self.max_iterations + 1):
            Vl, y = self._loop_volumes(dt, p)
            R = Vs - Vl
            if np.all(np.abs(R) <= self.volume_rtol * scale):
                break
            p_new = self._solve_model(dt, p, Vs, C)
            V_new = solid(p_new)
            dp, dV = p_new - p, V_new - Vs
            if np.dot(dp, dp) > 0:
                C = C + np.outer(dV - C @ dp, dp) / np.dot(dp, dp)
            p, Vs = p_new, V_new
        else:
            raise CirculationError(
                f"the biventricular loop at t = {self.t + dt:g} ms: the cavity pressures "
                f"did not converge in {self.max_iterations} iterations (residual "
                f"{R[0]:.3g}, {R[1]:.3g} mL at p = {p[0]:.4g}, {p[1]:.4g} kPa)")
        # a Broyden C gone wrong (indefinite or far off): refresh it next step
        if it > self.max_iterations // 2 or not np.all(np.linalg.eigvals(C).real > 0):
            C = None
        self.compliance = C
        if self._last_volumes is not None and C is not None:
            self._drift = Vs - self._last_volumes - C @ (p - self.pressures)
        else:
            self._drift = None
        self._last_volumes = Vs.copy()
        rising = p >= self.pressures
        self.model.state[:] = y
        self.t += dt
        self._held[:] = p / MMHG
        var = self.model.update_static_variables(self.t / 1000.0, self.model.state)
        phases = []
        for k, v in enumerate(VENTRICLES):
            q_in, q_out = (float(var[i]) for i in _VALVES[v])
            if q_out > self.open_flow:
                phases.append(EJECTION)
            elif q_in > self.open_flow:
                phases.append(FILLING)
            else:
                phases.append(ISOVOLUMIC_CONTRACTION if rising[k] else ISOVOLUMIC_RELAXATION)
        self.pressures = p
        self.phases = tuple(phases)
        flows = {n: float(var[i]) for n, i in (("Q_MV", 4), ("Q_AV", 5), ("Q_TV", 6),
                                                ("Q_PV", 7))}
        self.last = LoopStep(self.t, (float(p[0]), float(p[1])),
                             tuple(float(v) for v in self.volumes), self.phases, flows,
                             (float(y[4] * MMHG), float(y[6] * MMHG)), solves, it)
        return self.last

    def _difference_compliance(self, solid, p, Vs) -> np.ndarray:
        C = np.empty((2, 2))
        for j in range(2):
            e = np.zeros(2)
            e[j] = self.fd_kpa
            C[:, j] = (solid(p + e) - Vs) / self.fd_kpa
        return C

    # -- checkpoints ---------------------------------------------------------------
    def checkpoint_state(self) -> dict:
        return {"t": self.t, "state": self.model.state.tolist(),
                "pressures": self.pressures.tolist(), "phases": list(self.phases),
                "compliance": None if self.compliance is None else self.compliance.tolist(),
                "last_volumes": None if self._last_volumes is None else
                self._last_volumes.tolist(),
                "drift": None if self._drift is None else self._drift.tolist()}

    def restore_state(self, state: dict) -> None:
        self.t = float(state["t"])
        self.model.state[:] = state["state"]
        self.pressures = np.array(state["pressures"], dtype=float)
        self.phases = tuple(state["phases"])
        c = state["compliance"]
        self.compliance = None if c is None else np.array(c, dtype=float)
        self._last_volumes, self._drift = (None if state[k] is None else
                                           np.array(state[k], dtype=float)
                                           for k in ("last_volumes", "drift"))
