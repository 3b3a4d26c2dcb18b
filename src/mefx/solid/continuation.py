"""The solid's solve: the reference residual (the tolerance's scale), the Newton attempts
(a chord Newton on the last factorisation, then a full one) and the continuation over the
homotopy α from the last converged (load factors, T_a) to the target, halving a step that
does not converge; a state that did not converge is never kept (:class:`SolidDiverged`)."""

from __future__ import annotations

import time

import numpy as np

import dolfinx

from mefx.solid.policy import SolidDiverged, SolveReport


class Continuation:
    """Mixin of :class:`~mefx.solid.problem.Solid`: :meth:`solve` and the T_a it walks
    (the field ``Ta``, or with a tension of F the homotopy's θ)."""

    def _residual_norm(self) -> float:
        b, x = self.problem.b, self.problem.x
        self.state.x.petsc_vec.copy(x)
        self._assemble_residual(self.problem.solver, x, b)
        return b.norm()

    def reference_residual(self) -> float:
        """‖R‖ of the full load (every factor 1) on the reference state, the scale of the
        tolerance."""
        if self._reference_residual is None:
            saved, factors = self.state.x.array.copy(), self.factors.copy()
            self.state.x.array[:] = 0.0
            self.state.x.scatter_forward()
            self.set_load(1.0)
            r = self._residual_norm()
            self.state.x.array[:] = saved
            self.state.x.scatter_forward()
            self.set_factors(factors)
            self._reference_residual = r if r > 0 else 1.0
        return self._reference_residual

    def _newton(self, report: SolveReport) -> bool:
        snes = self.problem.solver
        attempts = [("modified", self.policy.modified_max_it)] if (
            self.policy.jacobian == "modified" and self._factorised) else []
        attempts.append(("full", self.policy.max_it))
        backup = self.state.x.array.copy()
        for kind, max_it in attempts:
            self._freeze_jacobian = kind == "modified"
            snes.setTolerances(max_it=max_it)
            self._history.clear()
            jac0 = self._jacobians
            with self.timings("newton"):
                self.problem.solve()
            its = snes.getIterationNumber()
            report.iterations += its
            report.jacobians += self._jacobians - jac0
            report.residuals.append(list(self._history))
            if snes.getConvergedReason() > 0 and np.all(np.isfinite(self.state.x.array)):
                report.skipped = report.skipped or its == 0
                return True
            self.state.x.array[:] = backup
            self.state.x.scatter_forward()
            self._factorised = False
        self._freeze_jacobian = False
        return False

    def solve(self, s: float | None = None, t: float | None = None) -> SolveReport:
        """Equilibrium at load factor s (every condition), else at the time laws' factors
        at t, else at the current factors; with the current T_a, from the current state.

        Continuation walks a homotopy α ∈ (0, 1] from the last converged (factors, T_a) (at
        first the reference state: factors 0, T_a = 0) to the target in ``policy.steps``
        increments, halving one on divergence up to
        ``max_cuts`` times. Raises :class:`SolidDiverged` (state, load and T_a restored to
        the last converged ones) when that does not help.
        """
        t0 = time.perf_counter()
        self.reference_residual()
        if s is not None:
            target = np.full(len(self._loads), float(s))
        elif t is not None:
            target = self.factors_at(t)
        else:
            target = self.factors.copy()
        start = self.converged_factors.copy()
        hook = self._theta is not None
        ta_target = None if hook else self.Ta.x.array.copy()
        # before the first converged state: the reference, at rest under T_a = 0
        ta_start = (self.converged_Ta if self.converged_Ta is not None
                    else np.zeros_like(self.Ta.x.array))
        report = SolveReport(load=self._scalar(target))
        done, step, cuts = 0.0, 1.0 / self.policy.steps, 0
        while True:
            alpha = min(done + step, 1.0)
            if 1.0 - alpha < 1e-12:
                alpha = 1.0
            self.set_factors(start + alpha * (target - start))
            self._set_tension(ta_start, ta_target, alpha)
            its0 = report.iterations
            if self._newton(report):
                done = alpha
                self.converged_factors = self.factors.copy()
                report.fractions.append(done)
                report.increment_iterations.append(report.iterations - its0)
                if done == 1.0:
                    self.converged_Ta = self._nodal_tension() if hook else ta_target
                    if hook:
                        self.Ta.x.array[:] = self.converged_Ta
                    report.cuts = cuts
                    report.wall_s = time.perf_counter() - t0
                    return report
                continue
            cuts += 1
            if not self.policy.continuation or cuts > self.policy.max_cuts:
                failed_at = self.boundary_data()
                reached = start + done * (target - start)
                self.set_factors(reached)
                self._set_tension(ta_start, ta_target, done)
                # with a tension of F: the reached state's T_a at the nodes, θ back to 1
                self.converged_Ta = self._nodal_tension() if hook else self.Ta.x.array.copy()
                self.converged_factors = reached.copy()
                self._freeze_jacobian = False
                ta_max = np.abs(self.converged_Ta if hook else ta_target).max(initial=0.0)
                if hook:
                    self._set_tension(self.converged_Ta, None, 1.0)
                raise SolidDiverged(
                    "Newton did not converge"
                    + (f" at t = {t} ms" if t is not None else "")
                    + f": load factor {self._scalar(start):.6g} -> {self._scalar(target):.6g} "
                    f"with max T_a {ta_max:.4g}: the step failed "
                    f"at fraction {alpha:.4g} after {cuts} cut(s), reached fraction {done:.4g} "
                    f"(load factor {self._scalar(reached):.6g}); boundary data there "
                    f"{failed_at}; residual history "
                    + " | ".join(", ".join(f"{r:.3e}" for r in h) for h in report.residuals[-2:]))
            step = (alpha - done) / 2

    def _set_tension(self, start: np.ndarray, target: np.ndarray | None, alpha: float) -> None:
        """T_a at the homotopy's fraction alpha: the field between start and target, or
        (a tension of F) the field at start and θ = alpha."""
        if self._theta is None:
            self.Ta.x.array[:] = start + alpha * (target - start)
        else:
            self.Ta.x.array[:] = start
            self._theta.value = alpha

    def _nodal_tension(self) -> np.ndarray:
        """The stress's T_a at the nodes of ``V1`` (lumped projection, partition-free)."""
        from mefx.projection import LumpedProjection

        if self._projection is None:
            self._projection = (LumpedProjection(self.V1),
                                dolfinx.fem.Function(self.V1, name="T_a_nodal"))
        project, out = self._projection
        return project("tension", self.tension, out).x.array.copy()
