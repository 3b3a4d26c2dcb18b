"""Monodomain diffusion on P1, semi-implicit in time (SPEC §5, Step 1).

    (M + Δt K(D)) u^{n+1} = M (u^n + Δt f^n),     K_ij = ∫ D ∇φ_j · ∇φ_i dX

with zero flux on ∂Ω0 (natural). f^n = −I_ion + I_sac + I_ext is evaluated at the nodes and
interpolated (ionic current interpolation), so the right-hand side is one product with the
mass matrix M instead of an assembly. M is consistent (∫ φ_i φ_j) or lumped (vertex
quadrature). The operator and its preconditioner or factorisation are built once and
reused until D or Δt change.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import ufl
from petsc4py import PETSc

import dolfinx
import dolfinx.fem.petsc

MASS_KINDS = ("consistent", "lumped")
SOLVERS = ("cg", "lu")
PRECONDITIONERS = ("jacobi", "icc")


@dataclass(frozen=True)
class LinearSolver:
    """``cg``: conjugate gradients, relative tolerance ``rtol`` on the unpreconditioned
    residual, preconditioned by ``jacobi`` (default) or ``icc`` (incomplete Cholesky; block
    Jacobi with ICC(0) per rank in parallel); ``lu``: a direct factorisation (MUMPS),
    computed once per operator.

    CG starts from rhs + the diffusion correction u − rhs of the last three steps,
    extrapolated quadratically: the front moves h/14 per step at paper resolution, so this
    saves 2 of 10 iterations at rtol 1e-10. The tolerance is tight on purpose: the Heaviside
    switches of the ionic model turn solver error into activation-time error (rtol 1e-8
    moves the planar CV by ~0.06 %, 1e-10 by < 0.01 %). ICC takes 3 iterations instead of 8
    and is ~10 % faster on one rank, slower on two (``benchmarks/ep.py``).
    """

    kind: str = "cg"
    rtol: float = 1e-10
    max_it: int = 200
    preconditioner: str = "jacobi"

    def __post_init__(self):
        if self.kind not in SOLVERS:
            raise ValueError(f"solver must be one of {SOLVERS}, got {self.kind!r}")
        if self.preconditioner not in PRECONDITIONERS:
            raise ValueError(f"preconditioner must be one of {PRECONDITIONERS}, "
                             f"got {self.preconditioner!r}")


def as_tensor(D, gdim: int = 2):
    """A scalar D0 means D0·I; anything else is taken as a (gdim × gdim) UFL tensor."""
    if isinstance(D, (int, float)):
        return float(D) * ufl.Identity(gdim)
    if isinstance(D, (list, tuple, np.ndarray)):
        return ufl.as_matrix(np.asarray(D, dtype=float).tolist())
    if len(ufl.shape(D)) == 0:
        return D * ufl.Identity(gdim)
    return D


class Monodomain:
    def __init__(self, V: dolfinx.fem.FunctionSpace, D, dt: float,
                 mass: str = "consistent", solver: LinearSolver = LinearSolver(),
                 quadrature_degree: int | None = 2):
        if mass not in MASS_KINDS:
            raise ValueError(f"mass must be one of {MASS_KINDS}, got {mass!r}")
        if not dt > 0:
            raise ValueError(f"dt must be > 0, got {dt}")
        self.V, self.mass, self.solver = V, mass, solver
        comm = V.mesh.comm
        self._dt = dolfinx.fem.Constant(V.mesh, PETSc.ScalarType(dt))
        u, psi = ufl.TrialFunction(V), ufl.TestFunction(V)
        dx_m = (ufl.dx(metadata={"quadrature_rule": "vertex", "quadrature_degree": 1})
                if mass == "lumped" else ufl.dx)
        dx_k = ufl.dx(metadata={"quadrature_degree": quadrature_degree}) if quadrature_degree else ufl.dx
        self.D = as_tensor(D, V.mesh.geometry.dim)
        self._m_form = dolfinx.fem.form(u * psi * dx_m)
        self._a_form = dolfinx.fem.form(
            u * psi * dx_m + self._dt * ufl.inner(self.D * ufl.grad(u), ufl.grad(psi)) * dx_k)
        self.M = dolfinx.fem.petsc.assemble_matrix(self._m_form)
        self.M.assemble()
        self.A = dolfinx.fem.petsc.assemble_matrix(self._a_form)
        self.A.assemble()
        # The solver's operator. In serial it shares its values with a numpy array, so an
        # operator interpolated between tabulated ones is written in place (15 µs) instead
        # of through MatSetValuesCSR (~0.4 ms at 100²).
        ai, aj, av = self.A.getValuesCSR()
        self._csr = (ai, aj)
        if comm.size == 1:
            self._values = av.copy()
            self.operator = PETSc.Mat().createAIJWithArrays(self.A.getSizes(), (ai, aj, self._values),
                                                           comm=comm)
            self.operator.assemble()
        else:
            self._values = None
            self.operator = self.A
        self._b = dolfinx.fem.Function(V)
        # the CG start (see LinearSolver): the last three corrections u^{n+1} − rhs^n and how
        # many of them are known, an array so that a checkpoint stores it with the fields
        self._corrections = np.zeros((3, len(self._b.x.array)))
        self._known = np.zeros(1, dtype=np.int64)
        self._guess = np.empty(len(self._b.x.array))

        self.ksp = PETSc.KSP().create(comm)
        self.ksp.setOptionsPrefix(f"mefx_ep_{id(self)}_")
        if solver.kind == "cg":
            self.ksp.setType(PETSc.KSP.Type.CG)
            pc = self.ksp.getPC()
            if solver.preconditioner == "jacobi":
                pc.setType(PETSc.PC.Type.JACOBI)
            elif comm.size == 1:
                pc.setType(PETSc.PC.Type.ICC)
            else:
                pc.setType(PETSc.PC.Type.BJACOBI)
                self.ksp.setOperators(self.operator)
                self.ksp.setUp()
                for sub in pc.getBJacobiSubKSP():
                    sub.getPC().setType(PETSc.PC.Type.ICC)
            self.ksp.setNormType(PETSc.KSP.NormType.UNPRECONDITIONED)
            self.ksp.setTolerances(rtol=solver.rtol, atol=0.0, max_it=solver.max_it)
            self.ksp.setInitialGuessNonzero(True)
        else:
            self.ksp.setType(PETSc.KSP.Type.PREONLY)
            pc = self.ksp.getPC()
            pc.setType(PETSc.PC.Type.LU)
            pc.setFactorSolverType("mumps")
        self.ksp.setOperators(self.operator)
        self.ksp.setFromOptions()
        self.iterations = 0

    def close(self) -> None:
        for obj in {id(o): o for o in (self.ksp, self.operator, self.A, self.M)}.values():
            obj.destroy()

    @property
    def dt(self) -> float:
        return float(self._dt.value)

    def rebuild(self, dt: float | None = None) -> None:
        """Reassemble the operator after D (a Function or Constant it depends on) or Δt
        changed; the preconditioner / factorisation is refreshed with it."""
        if dt is not None:
            self._dt.value = dt
            self._known[0] = 0  # the predictor's correction scales with Δt
        self.A.zeroEntries()
        dolfinx.fem.petsc.assemble_matrix(self.A, self._a_form)
        self.A.assemble()
        if self._values is not None:
            self._values[:] = self.A.getValuesCSR()[2]
        self.operator_changed()

    def operator_values(self) -> np.ndarray:
        """A copy of the local CSR values of M + Δt K (for a caller that tabulates them)."""
        return self._values.copy() if self._values is not None else self.A.getValuesCSR()[2].copy()

    def operator_view(self) -> np.ndarray | None:
        """The operator's values themselves (serial only; None in parallel): write them,
        then call :meth:`operator_changed`."""
        return self._values

    def operator_changed(self) -> None:
        if self._values is not None:
            self.operator.stateIncrease()
        self.ksp.setOperators(self.operator)

    def set_operator_values(self, values: np.ndarray) -> None:
        """Replace the operator's values (same sparsity as ``operator_values``): an operator
        interpolated between tabulated ones, without assembly."""
        if self._values is not None:
            self._values[:] = values
        else:
            ai, aj = self._csr
            self.A.setValuesCSR(ai, aj, values)
            self.A.assemble()
        self.operator_changed()

    def solve(self, rhs: dolfinx.fem.Function, u: dolfinx.fem.Function,
              load: dolfinx.fem.Function | None = None,
              guess_from: dolfinx.fem.Function | None = None) -> int:
        """u ← (M + Δt K)⁻¹ (M rhs + load), where ``rhs`` holds u^n + Δt f^n at the nodes
        and ``load`` (owned rows) is a right-hand side assembled elsewhere; CG starts from
        ``guess_from`` (default ``rhs``) plus the predicted correction."""
        base = (guess_from if guess_from is not None else rhs).x.array
        self.M.mult(rhs.x.petsc_vec, self._b.x.petsc_vec)
        if load is not None:
            self._b.x.petsc_vec.axpy(1.0, load.x.petsc_vec)
        np.add(base, self._predicted_correction(), out=u.x.array)
        self.ksp.solve(self._b.x.petsc_vec, u.x.petsc_vec)
        reason = self.ksp.getConvergedReason()
        if reason < 0:
            raise RuntimeError(f"monodomain linear solve failed (PETSc reason {reason})")
        u.x.scatter_forward()
        np.subtract(u.x.array, base, out=self._guess)
        self._remember(self._guess)
        its = self.ksp.getIterationNumber()
        self.iterations += its
        return its

    def _remember(self, correction: np.ndarray) -> None:
        c = self._corrections
        c[2] = c[1]
        c[1] = c[0]
        c[0] = correction
        self._known[0] = min(self._known[0] + 1, 3)

    def _predicted_correction(self) -> np.ndarray:
        c, g, known = self._corrections, self._guess, self._known[0]
        if known == 0:
            g[:] = 0.0
        elif known == 1:
            g[:] = c[0]
        elif known == 2:
            np.subtract(c[0], c[1], out=g)
            g += c[0]
        else:
            np.subtract(c[0], c[1], out=g)
            g *= 3.0
            g += c[2]
        return g
