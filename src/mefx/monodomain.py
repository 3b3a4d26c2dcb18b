"""Monodomain diffusion on P1, semi-implicit in time (Step 1 of docs: model, §Time stepping).

    (M + Δt K(D)) u^{n+1} = M (u^n + Δt f^n),     K_ij = ∫ D ∇φ_j · ∇φ_i dX

with zero flux on ∂Ω0 (natural). f^n = −I_ion + I_sac + I_ext is evaluated at the nodes and
interpolated (ionic current interpolation), so the right-hand side is one product with the
mass matrix M instead of an assembly. M is consistent (∫ φ_i φ_j) or lumped (vertex
quadrature). The operator and its preconditioner or factorisation are built once and
reused until D or Δt change.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import ufl
from petsc4py import PETSc

import dolfinx
import dolfinx.fem.petsc

from mefx.solver_options import MASS_KINDS, PRECONDITIONERS, SOLVERS


@numba.njit(cache=True, fastmath=False)
def _cg_start(base, c0, c1, c2, known, out):
    """out = base + the predicted correction, in one pass with numpy's operations in
    numpy's order (Monodomain._predicted_correction): the same numbers bit for bit."""
    if known == 0:
        for i in range(len(out)):
            out[i] = base[i] + 0.0
    elif known == 1:
        for i in range(len(out)):
            out[i] = base[i] + c0[i]
    elif known == 2:
        for i in range(len(out)):
            out[i] = base[i] + ((c0[i] - c1[i]) + c0[i])
    else:
        for i in range(len(out)):
            out[i] = base[i] + ((c0[i] - c1[i]) * 3.0 + c2[i])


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
        # The solver's operator shares its values with a numpy array, so an operator
        # interpolated between tabulated ones is written in place (15 µs at 100² in
        # serial) instead of through MatSetValuesCSR and an assembly (~0.4 ms serial, and
        # an allocation and a communication in parallel). In parallel the array holds the
        # on-process ("diagonal") block's values, then the off-process block's, in one buffer
        # (MatCreateMPIAIJWithSplitArrays copies neither).
        ai, aj, av = self.A.getValuesCSR()
        if comm.size == 1:
            self._order = None
            self._values = av.copy()
            csr = (ai, aj, self._values)
        else:
            csr = self._split_csr(ai, aj, av)
        self.operator = PETSc.Mat().createAIJWithArrays(self.A.getSizes(), csr, comm=comm)
        self.operator.assemble()
        self._b = dolfinx.fem.Function(V)
        # the CG start (see LinearSolver): the last three corrections u^{n+1} − rhs^n and how
        # many of them are known (a checkpoint stores them: checkpoint_state)
        self._corrections = [np.zeros(len(self._b.x.array)) for _ in range(3)]
        self._known = np.zeros(1, dtype=np.int64)
        self._guess = np.empty(len(self._b.x.array))
        self._b_vec = self._b.x.petsc_vec
        self._view_cache: dict = {}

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

    def _split_csr(self, ai, aj, av):
        """The local rows' CSR (global columns) as diagonal and off-diagonal blocks over one
        value buffer, and the order that takes ``getValuesCSR``'s values into it."""
        c0, c1 = self.A.getOwnershipRangeColumn()
        rows = np.repeat(np.arange(len(ai) - 1), np.diff(ai))
        on = (aj >= c0) & (aj < c1)
        self._order = np.concatenate([np.flatnonzero(on), np.flatnonzero(~on)])
        self._values = av[self._order].copy()
        nd = int(on.sum())

        def offsets(mask):
            counts = np.bincount(rows[mask], minlength=len(ai) - 1)
            return np.concatenate([[0], np.cumsum(counts)]).astype(PETSc.IntType)

        dj = (aj[on] - c0).astype(PETSc.IntType)
        oj = aj[~on].astype(PETSc.IntType)          # PETSc compacts these in place
        return ((offsets(on), dj, self._values[:nd]), (offsets(~on), oj, self._values[nd:]))

    def _assembled_values(self) -> np.ndarray:
        av = self.A.getValuesCSR()[2]
        return av if self._order is None else av[self._order]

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
        self._values[:] = self._assembled_values()
        self.operator_changed()

    def operator_values(self) -> np.ndarray:
        """A copy of the operator's local values of M + Δt K (for a caller that tabulates
        them; in the order of :meth:`operator_view`)."""
        return self._values.copy()

    def operator_view(self) -> np.ndarray:
        """The operator's values themselves: write them, then call :meth:`operator_changed`."""
        return self._values

    def operator_changed(self) -> None:
        self.operator.stateIncrease()
        if self._order is not None:         # block Jacobi's sub-solvers read the diagonal block
            self.operator.getDiagonalBlock().stateIncrease()
        self.ksp.setOperators(self.operator)

    def set_operator_values(self, values: np.ndarray) -> None:
        """Replace the operator's values (same sparsity and order as ``operator_values``):
        an operator interpolated between tabulated ones, without assembly."""
        self._values[:] = values
        self.operator_changed()

    def solve(self, rhs: dolfinx.fem.Function, u: dolfinx.fem.Function,
              load: dolfinx.fem.Function | None = None,
              guess_from: dolfinx.fem.Function | None = None) -> int:
        """u ← (M + Δt K)⁻¹ (M rhs + load), where ``rhs`` holds u^n + Δt f^n at the nodes
        and ``load`` (owned rows) is a right-hand side assembled elsewhere; CG starts from
        ``guess_from`` (default ``rhs``) plus the predicted correction."""
        rhs_arr, rhs_vec = self._views(rhs)
        u_arr, u_vec = self._views(u)
        base = self._views(guess_from)[0] if guess_from is not None else rhs_arr
        b = self._b_vec
        self.M.mult(rhs_vec, b)
        if load is not None:
            b.axpy(1.0, self._views(load)[1])
        self.start(base, u_arr)
        self.ksp.solve(b, u_vec)
        reason = self.ksp.getConvergedReason()
        if reason < 0:
            raise RuntimeError(f"monodomain linear solve failed (PETSc reason {reason})")
        u.x.scatter_forward()
        np.subtract(u_arr, base, out=self._corrections[2])   # the oldest becomes the newest
        self._rotate()
        its = self.ksp.getIterationNumber()
        self.iterations += its
        return its

    def start(self, base: np.ndarray, out: np.ndarray) -> None:
        """CG's initial guess: out = base + :meth:`_predicted_correction`, fused."""
        c = self._corrections
        _cg_start(base, c[0], c[1], c[2], int(self._known[0]), out)

    def _views(self, f: dolfinx.fem.Function):
        """``f``'s local array and PETSc vector, made once per Function: each ``x.array``
        access builds a new numpy wrapper (~10 µs under load; five a step). A caller that
        passes a new Function each time only refills the few entries kept."""
        views = self._view_cache.get(id(f))
        if views is None or views[0] is not f:
            if len(self._view_cache) >= 8:
                self._view_cache.clear()
            views = self._view_cache[id(f)] = (f, f.x.array, f.x.petsc_vec)
        return views[1], views[2]

    def checkpoint_state(self) -> dict:
        """What a resumed run needs to take the same CG path (:mod:`mefx.io.checkpoint`):
        the predictor's last corrections (P1 fields), how many are known, the iterations
        so far. The operator is not state: it is rebuilt from D."""
        from mefx.io.checkpoint import Nodal

        return {"corrections": [Nodal(self.V, c) for c in self._corrections],
                "known": int(self._known[0]), "iterations": int(self.iterations)}

    def restore_state(self, state: dict) -> None:
        for c, saved in zip(self._corrections, state["corrections"]):
            c[:] = saved
        self._known[0] = state["known"]
        self.iterations = state["iterations"]

    def _remember(self, correction: np.ndarray) -> None:
        self._corrections[2][:] = correction
        self._rotate()

    def _rotate(self) -> None:
        """The newest correction, written into the oldest's array, moves to the front: the
        arrays change places instead of their values being copied."""
        c = self._corrections
        c[0], c[1], c[2] = c[2], c[0], c[1]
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
