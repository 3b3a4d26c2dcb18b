"""A Newton outside SNES on the solid's own residual and factorised Jacobian: a bordered
system, the solid plus scalar unknowns (a cavity's pressure against its volume,
:mod:`mefx.circulation.monolithic`), which assembles R, applies K⁻¹, steps the state and
then takes the result as the continuation's last converged state."""

from __future__ import annotations

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

import dolfinx
import dolfinx.fem.petsc


class BorderedNewton:
    """Mixin of :class:`~mefx.solid.problem.Solid`: R, K and the state's step, for a
    caller's Newton."""

    def residual_vector(self) -> PETSc.Vec:
        """R at the current state and load (the Dirichlet rows hold x − g), in the
        solver's own vector: valid until the next assembly. Where every Dirichlet value is
        zero and the state already satisfies it (a fixed base), the lifting adds exact
        zeros, so it is skipped (it assembles the Jacobian on the constrained cells)."""
        b, x = self.problem.b, self.problem.x
        self.state.x.petsc_vec.copy(x)
        if not self._homogeneous():
            self._assemble_residual(self.problem.solver, x, b)
            return b
        with self.timings("assembly"):
            with b.localForm() as loc:
                loc.set(0.0)
            dolfinx.fem.petsc.assemble_vector(b, self.problem.F)
            b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
            dolfinx.fem.petsc.set_bc(b, self.dirichlet, x0=x, alpha=-1.0)
            b.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        return b

    def _homogeneous(self) -> bool:
        values = self.state.x.array
        local = all(float(np.max(np.abs(bc.g.value), initial=0.0)) == 0.0
                    and not np.any(values[bc.dof_indices()[0]]) for bc in self.dirichlet)
        return self.mesh.comm.allreduce(local, op=MPI.LAND)

    def factorise(self) -> None:
        """Assemble the Jacobian at the current state and factorise it in the solver's
        KSP (the chord Newton of the next :meth:`solve` may reuse it)."""
        x = self.problem.x
        self.state.x.petsc_vec.copy(x)
        self._freeze_jacobian = False
        self._assemble_jacobian(self.problem.solver, x, self.problem.A, self.problem.P_mat)

    @property
    def factorised(self) -> bool:
        return self._factorised

    def apply_inverse(self, rhs: PETSc.Vec, out: PETSc.Vec) -> None:
        """out = K⁻¹ rhs with the factorised Jacobian K (:meth:`factorise`)."""
        with self.timings("linear solve"):
            self.problem.solver.getKSP().solve(rhs, out)

    def zero_dirichlet_rows(self, vec: PETSc.Vec) -> None:
        """Zero the entries of the Dirichlet dofs (a load's derivative there is none)."""
        arr = vec.getArray()
        for bc in self.dirichlet:
            dofs, n = bc.dof_indices()
            arr[dofs[:n]] = 0.0

    def update(self, dx: PETSc.Vec, scale: float = 1.0) -> None:
        """state += scale dx (owned entries; ghosts updated)."""
        self.state.x.petsc_vec.axpy(scale, dx)
        self.state.x.scatter_forward()

    def accept_converged(self) -> None:
        """Take the current (factors, T_a) as the last converged ones, where the next
        :meth:`solve`'s continuation starts (after a Newton outside it)."""
        self.converged_factors = self.factors.copy()
        if self._theta is None:
            self.converged_Ta = self.Ta.x.array.copy()
        else:
            self.converged_Ta = self._nodal_tension()
            self.Ta.x.array[:] = self.converged_Ta
