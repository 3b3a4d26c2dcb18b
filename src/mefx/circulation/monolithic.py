"""The solid and the circulation's step in one Newton system: the cavity pressure p is an
unknown beside the solid's state w (the bordered system), so a mechanics step is one
Newton solve, not one solid solve per trial pressure (:meth:`Circulation.step`).

Unknowns (w, p), equations

    R(w, p) = R₀(w) + p G(w) = 0,       G = ∂R/∂p = ∫_endo J F⁻ᵀN · v dA,
    r(p, V(w)) = 0,                     the phase's equation (:class:`StepTarget`),

V(w) the cavity volume (:class:`mefx.geometry.ventricle.CavityVolume`), whose derivative
s = ∂V/∂w is the derivative of its form (exact while the base stays in its plane: the
centroid it closes on is held). Each Newton iteration eliminates p by the Schur
complement with two back-substitutions of the one factorised solid Jacobian K:

    a = K⁻¹R,   g = K⁻¹G,   δp = (r_V s·a − r) / (r_p − r_V s·g),   δw = −a − g δp,

r_p = ∂r/∂p, r_V = ∂r/∂V. Converged when ‖R‖ ≤ rtol ‖R_ref‖ (the solid's policy and
reference residual) and |r| ≤ ``volume_rtol`` |Vⁿ| (mL; a prescribed pressure is set, r = 0).
K is reused from the previous iteration or step (chord Newton, as the solid's policy) and
refactorised when the residual falls by less than ``chord_rate`` per iteration or after
``modified_max_it`` chord iterations. A step whose Newton fails raises
:class:`NotConverged` with the state restored (the caller falls back to the solid's
continuation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import dolfinx
import dolfinx.fem.petsc
import numpy as np
import ufl
from petsc4py import PETSc

from mefx.circulation.phases import PHASES, Circulation, CirculationState, StepTarget
from mefx.circulation.windkessel import CirculationError


class NotConverged(RuntimeError):
    """The bordered Newton did not converge (state and load restored)."""


@dataclass
class StepReport:
    """One monolithic step: Newton iterations, Jacobians factorised, phases tried."""

    iterations: int = 0
    jacobians: int = 0
    solves: int = 0


class MonolithicStep:
    """The bordered Newton of one mechanics step for ``solid`` (:class:`mefx.solid.Solid`
    whose first loaded condition is the cavity ``Pressure`` of base value 1, so its load
    factor is p in kPa), ``cavity`` (a CavityVolume of the solid's u) and ``circulation``."""

    def __init__(self, solid, cavity, circulation: Circulation, region: str = "endocardium",
                 chord_rate: float = 0.25):
        self.solid, self.cavity, self.circulation = solid, cavity, circulation
        self.chord_rate = chord_rate
        domain, mesh = solid.domain, solid.mesh
        fdim = mesh.topology.dim - 1
        md = {"quadrature_degree": solid.policy.quadrature_degree}
        ds = ufl.Measure("ds", domain=mesh, subdomain_data=domain.tags.get(fdim), metadata=md)
        ids = tuple(domain.regions[region][1])
        v = ufl.TestFunction(solid.W)
        vu = ufl.split(v)[0] if solid.model.incompressible else v
        N = ufl.FacetNormal(mesh)
        self._G = dolfinx.fem.form(ufl.inner(solid.J * ufl.inv(solid.F).T * N, vu) * ds(ids))
        self._s = dolfinx.fem.form(ufl.derivative(cavity.form, solid.state, v))
        x = solid.problem.x
        self.G, self.s, self.a, self.g, self.backup, self.attempt = (
            x.duplicate() for _ in range(6))

    def _vector(self, form, vec):
        with vec.localForm() as loc:
            loc.set(0.0)
        dolfinx.fem.petsc.assemble_vector(vec, form)
        vec.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        self.solid.zero_dirichlet_rows(vec)

    def step(self, state: CirculationState, dt: float) -> tuple[CirculationState, StepReport]:
        """The state at tⁿ + ``dt`` (T_a of the step already in the solid); the solid left
        at its solution. The valves as :meth:`Circulation.step`: a phase change re-solves
        the step in the new phase from where the last solve ended. A prescribed pressure
        that Newton cannot reach in one go is approached in halves (up to the policy's
        ``max_cuts``). NotConverged leaves the solid as the step found it."""
        report = StepReport()
        phase, tried = state.phase, []
        self.solid.state.x.petsc_vec.copy(self.backup)
        try:
            for _ in range(len(PHASES) + 1):
                tried.append(phase)
                target = self.circulation.target(state, dt, phase)
                if target.kind == "pressure":
                    p, V = self._ramp(target, state, report)
                else:
                    p, V = self._newton(target, state, report)
                out = self.circulation.accept(state, target, p, V, report.iterations)
                if isinstance(out, CirculationState):
                    self.solid.accept_converged()
                    return out, report
                phase = out
        except NotConverged:
            self._restore(self.backup, state.pressure)
            raise
        raise CirculationError(f"the valves do not settle at t = {state.t + dt:g} ms "
                               f"(phases tried: {' → '.join(tried)})")

    def _ramp(self, target: StepTarget, state: CirculationState,
              report: StepReport) -> tuple[float, float]:
        """The solid at a prescribed pressure, from the current one in halves where the
        whole increment fails."""
        p_end = target.pressure
        p_now = float(self.solid.factors[0]) if len(self.solid.factors) else 0.0
        step, cuts = p_end - p_now, 0
        while True:
            p_try = p_end if abs(p_end - (p_now + step)) <= 1e-14 * abs(p_end) else p_now + step
            try:
                _, V = self._newton(replace(target, pressure=p_try), state, report)
            except NotConverged:
                cuts += 1
                if cuts > self.solid.policy.max_cuts:
                    raise
                step /= 2
                continue
            if p_try == p_end:
                return p_end, V
            p_now = p_try
            step = p_end - p_now

    def solve_at(self, p: float, t: float = 0.0) -> float:
        """The solid at the prescribed cavity pressure p (kPa) by the same Newton; returns
        the cavity volume (mL)."""
        state = CirculationState(t, "filling", p, 1.0, 0.0)
        _, V = self._ramp(StepTarget("filling", "pressure", 0.0, pressure=p), state,
                          StepReport())
        self.solid.accept_converged()
        return V

    def _move(self, alpha: float, dp: float) -> None:
        """w += alpha δw, δw = −a − g δp (the Newton step of the last iteration)."""
        self.solid.update(self.a, -alpha)
        if dp != 0.0:
            self.solid.update(self.g, -alpha * dp)

    def _restore(self, saved, p0: float) -> None:
        solid = self.solid
        saved.copy(solid.state.x.petsc_vec)
        solid.state.x.scatter_forward()
        solid.set_load(p0)
        solid.drop_factorisation()

    def _newton(self, target: StepTarget, state: CirculationState,
                report: StepReport) -> tuple[float, float]:
        solid, pol = self.solid, self.solid.policy
        scale = solid.reference_residual()
        tol_R = max(pol.rtol * scale if pol.reference_scale else 0.0, pol.atol)
        prescribed = target.kind == "pressure"
        tol_r = self.circulation.volume_rtol * abs(state.volume)
        p = target.pressure if prescribed else state.pressure
        r_p, r_V = target.dr_dp, target.dr_dV
        chord = pol.jacobian == "modified"
        report.solves += 1
        p0 = float(solid.factors[0])
        solid.state.x.petsc_vec.copy(self.attempt)
        since_factor, last, alpha, dp, halvings = 0, math.inf, 0.0, 0.0, 0
        nR = r = math.nan
        its = 0
        for it in range(2 * (pol.max_it + pol.modified_max_it)):
            solid.set_load(p)
            R = solid.residual_vector()
            nR = R.norm()
            V = self.cavity()
            r = 0.0 if prescribed else target.residual(p, V)
            bad = not (math.isfinite(nR) and math.isfinite(V)) or nR > 10 * max(last, scale)
            if bad and alpha > 0:
                # back along the step: all of it where the Jacobian was an old one (then a
                # fresh one), half of it where it was fresh
                back = alpha if since_factor > 1 else 0.5 * alpha
                halvings += since_factor <= 1
                if halvings > pol.max_cuts:
                    break
                self._move(-back, dp)
                p -= back * dp
                alpha -= back
                if since_factor > 1:
                    since_factor = pol.modified_max_it
                continue
            if bad:
                break
            if nR <= tol_R and abs(r) <= tol_r:
                return p, V
            if its >= pol.max_it + pol.modified_max_it:
                break
            if (not solid.factorised or not chord or since_factor >= pol.modified_max_it
                    or nR > self.chord_rate * last):
                solid.factorise()               # R stays: only x and K are touched
                report.jacobians += 1
                since_factor = 0
            last = nR
            solid.apply_inverse(R, self.a)
            if prescribed:
                dp = 0.0
            else:
                self._vector(self._G, self.G)
                self._vector(self._s, self.s)
                solid.apply_inverse(self.G, self.g)
                sa, sg = self.s.dot(self.a), self.s.dot(self.g)
                dp = (r_V * sa - r) / (r_p - r_V * sg)
            alpha = 1.0
            self._move(1.0, dp)
            p += dp
            since_factor += 1
            its += 1
            report.iterations += 1
        self._restore(self.attempt, p0)
        raise NotConverged(f"{target.phase} at t = {state.t + target.dt:g} ms: the bordered "
                           f"Newton did not converge (‖R‖ {nR:.3e}, tolerance {tol_R:.3e}, "
                           f"volume residual {r:.3e} mL)")
