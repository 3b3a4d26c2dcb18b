"""The solid's Newton in PETSc SNES: the options (line search ``basic``; MUMPS or BiCGStab
with ILU), the callbacks that assemble the residual and the Jacobian (skipped while a
chord Newton keeps the factorisation) and the convergence test against the policy's
tolerance, relative to the first residual or to the full load's reference residual."""

from __future__ import annotations

import numpy as np
from petsc4py import PETSc

import dolfinx
import dolfinx.fem.petsc


class SnesNewton:
    """Mixin of :class:`~mefx.solid.problem.Solid`: builds ``problem`` (a dolfinx
    NonlinearProblem on ``state``) and owns its callbacks and counters."""

    def _build_solver(self, residual, dirichlet) -> None:
        policy = self.policy
        options = {"snes_type": "newtonls", "snes_linesearch_type": "basic",
                   "snes_rtol": policy.rtol, "snes_atol": 0.0, "snes_stol": 0.0,
                   "snes_max_it": policy.max_it}
        if policy.linear == "mumps":
            options |= {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"}
        else:
            options |= {"ksp_type": "bcgs", "pc_type": "ilu", "ksp_atol": 1e-5, "ksp_rtol": 1e-10}
        self.problem = dolfinx.fem.petsc.NonlinearProblem(
            residual, self.state, bcs=dirichlet, petsc_options_prefix=f"mefx_solid_{id(self)}_",
            petsc_options=options)
        snes = self.problem.solver
        self._jacobian_ctx = {"u": self.state, "jacobian": self.problem.J,
                              "preconditioner": None, "bcs": dirichlet}
        self._residual_ctx = {"u": self.state, "residual": self.problem.F,
                              "jacobian": self.problem.J, "bcs": dirichlet}
        snes.setJacobian(self._assemble_jacobian, self.problem.A, self.problem.P_mat)
        snes.setFunction(self._assemble_residual, self.problem.b)
        snes.setConvergenceTest(self._converged)
        self._history: list[float] = []
        snes.setMonitor(lambda _snes, it, norm: self._history.append(float(norm)))
        self._freeze_jacobian = False
        self._factorised = False
        self._jacobians = 0
        self._reference_residual: float | None = None

    def close(self) -> None:
        """Free the solver's PETSc objects now. The SNES holds callbacks bound to this
        object, a reference cycle through PETSc that Python's collector cannot break, so
        without this every Solid would stay in memory (~50 MB at 50², 240 MB at 100²)."""
        problem = self.__dict__.pop("problem", None)
        if problem is None:
            return
        for obj in (problem.solver, problem.A, problem.P_mat, problem.b, problem.x):
            if obj is not None:
                obj.destroy()
        self._jacobian_ctx = self._residual_ctx = None

    def _assemble_residual(self, snes, x, b):
        with self.timings("assembly"):
            dolfinx.fem.petsc.assemble_residual(snes, x, b, **self._residual_ctx)

    def _assemble_jacobian(self, snes, x, A, P):
        if self._freeze_jacobian and self._factorised:
            return
        with self.timings("assembly"):
            dolfinx.fem.petsc.assemble_jacobian(snes, x, A, P, **self._jacobian_ctx)
        self._jacobians += 1
        with self.timings("factorisation"):
            ksp = snes.getKSP()
            ksp.setOperators(A, A if P is None else P)
            ksp.getPC().setUp()
        self._factorised = True

    def _converged(self, snes, it, norms):
        xnorm, gnorm, fnorm = norms
        if it == 0:
            self._r0 = fnorm
        if not np.isfinite(fnorm):
            return PETSc.SNES.ConvergedReason.DIVERGED_FNORM_NAN
        scale = max(self._r0 * (it > 0), self._reference_residual if self.policy.reference_scale
                    else 0.0)
        if fnorm <= self.policy.rtol * scale or fnorm <= self.policy.atol:
            return PETSc.SNES.ConvergedReason.CONVERGED_FNORM_ABS if it == 0 \
                else PETSc.SNES.ConvergedReason.CONVERGED_FNORM_RELATIVE
        if it >= snes.getTolerances()[3]:
            return PETSc.SNES.ConvergedReason.DIVERGED_MAX_IT
        return PETSc.SNES.ConvergedReason.ITERATING

    def drop_factorisation(self) -> None:
        """The next solve assembles and factorises a fresh Jacobian."""
        self._factorised = False
