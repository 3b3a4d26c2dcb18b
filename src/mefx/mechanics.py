"""Quasi-static incompressible Mooney–Rivlin solid on Taylor–Hood elements (SPEC §4).

Reference configuration, displacement φ ∈ P2², pressure p ∈ P1:

    ∫ F S : ∇ψ dX = ∫_{Γ_N} t0 · ψ dS   ∀ψ,      ∫ q (J − 1) dX = 0   ∀q

Newton (PETSc SNES, line search ``basic``) with MUMPS by default. A state that did not
converge is never returned: ``solve`` raises :class:`MechanicsDiverged`.
"""

from __future__ import annotations

from dataclasses import dataclass

import basix.ufl
import numpy as np
import ufl
from petsc4py import PETSc

import dolfinx
import dolfinx.fem.petsc

TRACES = ("plane-strain", "2d")
ACTIVE_TERMS = ("J-Cinv", "Cinv", "fibre")


@dataclass(frozen=True)
class MooneyRivlin:
    r"""Incompressible Mooney–Rivlin, second Piola–Kirchhoff stress (stress units of c1, c2):

    .. math:: S = 2 (c_1 + c_2 I_1) I - 2 c_2 C - p J C^{-1} + S_a

    I1 = tr C + 1 for ``plane-strain`` (the 3×3 C with C33 = 1; default, the only reading
    that agrees with the paper's σ = 2c1 B − 2c2 B⁻¹ − pI), I1 = tr C for ``2d`` (then the
    c2 term is hydrostatic). The active part S_a is T_a J C⁻¹ (``J-Cinv``, default: a Cauchy
    T_a I exactly), T_a C⁻¹ (``Cinv``, the paper's literal Step 2) or T_a a0 ⊗ a0
    (``fibre``, a0 = (1, 0)).
    """

    c1: float = 6.0
    c2: float = 2.0
    trace: str = "plane-strain"
    active: str = "J-Cinv"

    def __post_init__(self):
        if self.trace not in TRACES:
            raise ValueError(f"trace must be one of {TRACES}, got {self.trace!r}")
        if self.active not in ACTIVE_TERMS:
            raise ValueError(f"active term must be one of {ACTIVE_TERMS}, got {self.active!r}")

    def first_invariant(self, C):
        return ufl.tr(C) + (1.0 if self.trace == "plane-strain" else 0.0)

    def pk2(self, F, p, Ta):
        d = F.ufl_shape[0]
        I = ufl.Identity(d)
        C = F.T * F
        J = ufl.det(F)
        Cinv = ufl.inv(C)
        S = 2 * (self.c1 + self.c2 * self.first_invariant(C)) * I - 2 * self.c2 * C - p * J * Cinv
        if self.active == "J-Cinv":
            S += Ta * J * Cinv
        elif self.active == "Cinv":
            S += Ta * Cinv
        else:
            a0 = ufl.as_vector([1.0] + [0.0] * (d - 1))
            S += Ta * ufl.outer(a0, a0)
        return S


class MechanicsDiverged(RuntimeError):
    """Newton did not converge; the message says at which load and with which residuals."""


EDGES = {
    "left": lambda x, L: np.isclose(x[0], 0.0),
    "right": lambda x, L: np.isclose(x[0], L[0]),
    "bottom": lambda x, L: np.isclose(x[1], 0.0),
    "top": lambda x, L: np.isclose(x[1], L[1]),
}


class Mechanics:
    """Owns the Taylor–Hood state (φ, p), the active tension T_a (P1) and the Newton solver.

    Dirichlet data are per edge and component, with values held in ``Constant``s so a
    time law changes them without rebuilding anything: ``set_displacement(edge, comp, v)``.
    """

    def __init__(self, mesh: dolfinx.mesh.Mesh, size: tuple[float, float],
                 material: MooneyRivlin = MooneyRivlin(),
                 dirichlet: tuple[tuple[str, int], ...] = (("left", 0), ("left", 1)),
                 rtol: float = 1e-6, linear: str = "mumps", quadrature_degree: int = 4,
                 max_it: int = 25):
        self.mesh, self.material, self.size = mesh, material, tuple(size)
        gdim = mesh.geometry.dim
        P2 = basix.ufl.element("Lagrange", mesh.basix_cell(), 2, shape=(gdim,))
        P1 = basix.ufl.element("Lagrange", mesh.basix_cell(), 1)
        self.W = dolfinx.fem.functionspace(mesh, basix.ufl.mixed_element([P2, P1]))
        self.state = dolfinx.fem.Function(self.W, name="mechanics")
        self.Ta = dolfinx.fem.Function(dolfinx.fem.functionspace(mesh, ("Lagrange", 1)), name="T_a")
        phi, p = ufl.split(self.state)
        psi, q = ufl.TestFunctions(self.W)
        F = ufl.Identity(gdim) + ufl.grad(phi)
        self.F_expr = F
        S = material.pk2(F, p, self.Ta)
        dx = ufl.dx(metadata={"quadrature_degree": quadrature_degree})
        residual = ufl.inner(F * S, ufl.grad(psi)) * dx + q * (ufl.det(F) - 1.0) * dx

        fdim = mesh.topology.dim - 1
        mesh.topology.create_connectivity(fdim, mesh.topology.dim)
        self._values: dict[tuple[str, int], dolfinx.fem.Constant] = {}
        bcs = []
        for edge, comp in dirichlet:
            facets = dolfinx.mesh.locate_entities_boundary(
                mesh, fdim, lambda x, e=edge: EDGES[e](x, self.size))
            sub = self.W.sub(0).sub(comp)
            dofs = dolfinx.fem.locate_dofs_topological(sub, fdim, facets)
            value = dolfinx.fem.Constant(mesh, PETSc.ScalarType(0.0))
            self._values[(edge, comp)] = value
            bcs.append(dolfinx.fem.dirichletbc(value, dofs, sub))
        self.bcs = bcs

        options = {"snes_type": "newtonls", "snes_linesearch_type": "basic",
                   "snes_rtol": rtol, "snes_atol": 1e-12, "snes_stol": 0.0, "snes_max_it": max_it}
        if linear == "mumps":
            options |= {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"}
        elif linear == "bicgstab-ilu":
            options |= {"ksp_type": "bcgs", "pc_type": "ilu", "ksp_atol": 1e-5}
        else:
            raise ValueError(f"linear solver must be 'mumps' or 'bicgstab-ilu', got {linear!r}")
        self.problem = dolfinx.fem.petsc.NonlinearProblem(
            residual, self.state, bcs=bcs, petsc_options_prefix=f"mefx_mech_{id(self)}_",
            petsc_options=options)
        self._history: list[float] = []
        self.problem.solver.setMonitor(lambda snes, it, norm: self._history.append(float(norm)))

    def set_displacement(self, edge: str, component: int, value: float) -> None:
        try:
            self._values[(edge, component)].value = value
        except KeyError:
            raise KeyError(f"no Dirichlet condition on {edge} component {component}") from None

    def solve(self, t: float | None = None) -> int:
        """Newton from the current state (warm start). Returns the iterations taken."""
        self._history.clear()
        backup = self.state.x.array.copy()
        self.problem.solve()
        snes = self.problem.solver
        reason, its = snes.getConvergedReason(), snes.getIterationNumber()
        if reason <= 0:
            self.state.x.array[:] = backup
            self.state.x.scatter_forward()
            loads = {f"{e}.{'xy'[c]}": float(v.value) for (e, c), v in self._values.items()}
            raise MechanicsDiverged(
                f"Newton did not converge (SNES reason {reason}) after {its} iterations"
                + (f" at t = {t} ms" if t is not None else "")
                + f"; boundary displacements {loads}; residual history "
                + ", ".join(f"{r:.3e}" for r in self._history))
        return its

    # -- derived fields -------------------------------------------------------------
    def displacement(self):
        return self.state.sub(0).collapse()

    def pressure(self):
        return self.state.sub(1).collapse()

    def cauchy_at(self, point) -> np.ndarray | None:
        """σ = J⁻¹ F S Fᵀ at a reference point (2 × 2), on every rank."""
        F = self.F_expr
        S = self.material.pk2(F, ufl.split(self.state)[1], self.Ta)
        sigma = F * S * F.T / ufl.det(F)
        return self.evaluate(ufl.as_vector([sigma[i, j] for i in range(2) for j in range(2)]),
                             point).reshape(2, 2)

    def evaluate(self, expr, point) -> np.ndarray:
        """A UFL expression of the state at a reference point (collective)."""
        mesh = self.mesh
        x = np.array([[point[0], point[1], 0.0]])
        tree = dolfinx.geometry.bb_tree(mesh, mesh.topology.dim)
        cand = dolfinx.geometry.compute_collisions_points(tree, x)
        cells = dolfinx.geometry.compute_colliding_cells(mesh, cand, x)
        local = None
        if len(cells.links(0)):
            cell = np.array([cells.links(0)[0]], dtype=np.int32)
            g = mesh.geometry
            nodes = g.x[g.dofmaps[0][cell[0]], : g.dim]
            ref = g.cmaps[0].pull_back(x[:, : g.dim], nodes)
            e = dolfinx.fem.Expression(expr, ref)
            local = e.eval(mesh, cell).reshape(-1)
        found = mesh.comm.allgather(local)
        return next(v for v in found if v is not None)
