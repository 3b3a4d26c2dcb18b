"""A hyperelastic solid on any geometry (2D or 3D) with cardiac materials, fibre active
stress and follower pressure.

Find (u, p) with, for all (v, q),

    ∫ P(F) : ∇v dX + Σ_loads ∫ π J F⁻ᵀN · v dA − Σ ∫ t̄ · v dA = 0,     ∫ q (J − 1) dX = 0,
    P = F (S_passive + S_active) − p J F⁻ᵀ,   S_passive = 2 ∂Ψ/∂C (mefx.materials),
    S_active = T_a (f0⊗f0 + η (I − f0⊗f0)),

F = I + ∇u, J = det F: incompressible on Taylor–Hood (P2/P1 on simplices, Q2/Q1 on
hexahedra). A follower pressure π acts on the deformed surface (Nanson: n da = J F⁻ᵀ N dA)
against its outward normal; a dead traction t̄ per reference area. With ``kappa`` the
solid is nearly incompressible instead, displacement only: Ψ(C̄) + κ/2 (J − 1)² with the
isochoric C̄ = J^(−2/3) C, so the reference state stays stress-free for every material
(the incompressible limit is κ → ∞; the answer differs from it by O(μ/κ)). Newton (PETSc
SNES, MUMPS), the loads ramped by a load factor that halves its increment where Newton
fails.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc

import basix.ufl
import dolfinx
import dolfinx.fem.petsc

from mefx.geometry.domain import Domain
from mefx.materials import pk2


@dataclass(frozen=True)
class Fixed:
    """u = 0 on ``region`` (every component, or only those in ``components``)."""

    region: str
    components: tuple[int, ...] | None = None


@dataclass(frozen=True)
class Pressure:
    """A follower pressure ``value`` × load factor on ``region``, against the deformed
    outward normal of the solid (a cavity pressure on the endocardium pushes it outward
    from the cavity)."""

    region: str
    value: float


@dataclass(frozen=True)
class Traction:
    """A dead traction ``vector`` × load factor per reference area on ``region``."""

    region: str
    vector: tuple[float, ...]


ACTIVE_KINDS = ("fibre", "J-Cinv", "Cinv")


@dataclass(frozen=True)
class ActiveStress:
    """S_active = T_a × load factor × one of
    ``fibre``: f0⊗f0 + η (I − f0⊗f0) (η = ``transverse``);
    ``J-Cinv``: J C⁻¹, a hydrostatic Cauchy T_a I (the paper's reading, mefx.mechanics);
    ``Cinv``: C⁻¹ (the paper's literal Step 2)."""

    T_a: float
    transverse: float = 0.0
    kind: str = "fibre"

    def __post_init__(self):
        if self.kind not in ACTIVE_KINDS:
            raise ValueError(f"active stress kind must be one of {ACTIVE_KINDS}, got {self.kind!r}")

    def pk2(self, F, fibres):
        C = F.T * F
        if self.kind == "J-Cinv":
            return self.T_a * ufl.det(F) * ufl.inv(C)
        if self.kind == "Cinv":
            return self.T_a * ufl.inv(C)
        if fibres is None:
            raise ValueError("fibre active stress needs fibres")
        ff = ufl.outer(fibres[0], fibres[0])
        return self.T_a * (ff + self.transverse * (ufl.Identity(ufl.shape(F)[0]) - ff))


class SolidDiverged(RuntimeError):
    pass


@dataclass
class SolveRecord:
    load_factors: list = field(default_factory=list)
    newton_iterations: list = field(default_factory=list)
    failures: int = 0
    wall_s: float = 0.0

    @property
    def total_iterations(self) -> int:
        return int(sum(self.newton_iterations))


class Solid:
    def __init__(self, domain: Domain, material, fixed=(), loads=(), fibres=None,
                 active: ActiveStress | None = None, kappa: float | None = None,
                 degree: int = 2, quadrature_degree: int = 4, rtol: float = 1e-9,
                 atol: float = 1e-10, max_it: int = 25):
        mesh = domain.mesh
        self.domain, self.material, self.active, self.kappa = domain, material, active, kappa
        gdim = mesh.geometry.dim
        cell = mesh.basix_cell()
        Pu = basix.ufl.element("Lagrange", cell, degree, shape=(gdim,))
        if kappa is None:
            Pp = basix.ufl.element("Lagrange", cell, degree - 1)
            self.W = dolfinx.fem.functionspace(mesh, basix.ufl.mixed_element([Pu, Pp]))
        else:
            self.W = dolfinx.fem.functionspace(mesh, Pu)
        self.state = dolfinx.fem.Function(self.W)
        self.load_factor = dolfinx.fem.Constant(mesh, PETSc.ScalarType(0.0))
        if kappa is None:
            u, p = ufl.split(self.state)
            v, q = ufl.TestFunctions(self.W)
        else:
            u, v = self.state, ufl.TestFunction(self.W)
        Id = ufl.Identity(gdim)
        F = ufl.variable(Id + ufl.grad(u))
        J = ufl.det(F)
        self.fibres = fibres
        if kappa is None:
            S = pk2(material, F, fibres)
        else:
            C = ufl.variable(F.T * F)
            Cbar = ufl.det(C) ** (-1.0 / 3.0) * C
            S = ufl.sym(2 * ufl.diff(material.strain_energy(Cbar, fibres), C))
        if active is not None:
            S = S + self.load_factor * active.pk2(F, fibres)
        P = F * S
        # Ψ's exponentials would make UFL estimate a very high degree: fix it (pulse: 4)
        dx = ufl.dx(metadata={"quadrature_degree": quadrature_degree})
        if kappa is None:
            P = P - p * J * ufl.inv(F).T
            residual = ufl.inner(P, ufl.grad(v)) * dx + q * (J - 1) * dx
        else:
            P = P + kappa * (J - 1) * J * ufl.inv(F).T        # ∂/∂F of κ/2 (J − 1)²
            residual = ufl.inner(P, ufl.grad(v)) * dx
        fdim = mesh.topology.dim - 1
        facet_tags = domain.tags.get(fdim)
        ds = ufl.Measure("ds", domain=mesh, subdomain_data=facet_tags,
                         metadata={"quadrature_degree": quadrature_degree})
        N = ufl.FacetNormal(mesh)
        for load in loads:
            domain.region(load.region)                 # an unknown name stops here
            dim, values = domain.regions[load.region]
            if dim != fdim:
                raise ValueError(f"load region {load.region!r} is not a set of facets")
            for value in values:
                if isinstance(load, Pressure):
                    residual += (self.load_factor * load.value
                                 * ufl.inner(J * ufl.inv(F).T * N, v) * ds(value))
                else:
                    residual -= self.load_factor * ufl.inner(ufl.as_vector(load.vector), v) * ds(value)
        bcs = []
        Vu, _ = self.W.sub(0).collapse() if kappa is None else (self.W, None)
        zero = dolfinx.fem.Function(Vu)
        for bc in fixed:
            dim, entities = domain.region(bc.region)
            if bc.components is None:
                space = self.W.sub(0) if kappa is None else self.W
                dofs = dolfinx.fem.locate_dofs_topological((space, Vu), dim, entities)
                bcs.append(dolfinx.fem.dirichletbc(zero, dofs, space))
            else:
                for c in bc.components:
                    sub = (self.W.sub(0) if kappa is None else self.W).sub(c)
                    Vc, _ = sub.collapse()
                    dofs = dolfinx.fem.locate_dofs_topological((sub, Vc), dim, entities)
                    bcs.append(dolfinx.fem.dirichletbc(dolfinx.fem.Function(Vc), dofs, sub))
        self.bcs = bcs
        options = {"snes_type": "newtonls", "snes_linesearch_type": "basic",
                   "snes_rtol": rtol, "snes_atol": atol, "snes_stol": 0.0, "snes_max_it": max_it,
                   "ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"}
        self.problem = dolfinx.fem.petsc.NonlinearProblem(
            residual, self.state, bcs=bcs, petsc_options=options,
            petsc_options_prefix=f"mefx_solid_{id(self)}_")
        self.record = SolveRecord()

    @property
    def dofs(self) -> int:
        im = self.W.dofmap.index_map
        return im.size_global * self.W.dofmap.index_map_bs

    def _newton(self, factor: float) -> int | None:
        """One Newton solve at this load factor; None (and the state restored) if it fails."""
        saved = self.state.x.array.copy()
        self.load_factor.value = factor
        self.problem.solve()
        snes = self.problem.solver
        reason = snes.getConvergedReason()
        if reason <= 0 or not np.all(np.isfinite(self.state.x.array)):
            self.state.x.array[:] = saved
            self.state.x.scatter_forward()
            return None
        return snes.getIterationNumber()

    def solve(self, steps: int = 10, min_step: float = 1e-4, to: float = 1.0) -> SolveRecord:
        """Ramp the load factor from its current value to ``to`` in ``steps`` equal
        increments, halving an increment where Newton fails (SolidDiverged below
        ``min_step``). A time law is a sequence of calls: ``solid.solve(1, to=law(t))``."""
        t0 = time.perf_counter()
        current = float(self.load_factor.value)
        step = (to - current) / steps if steps else to - current
        while abs(to - current) > 1e-12:
            target = min(to, current + step) if step > 0 else max(to, current + step)
            its = self._newton(target)
            if its is None:
                self.record.failures += 1
                self.load_factor.value = current
                step *= 0.5
                if abs(step) < min_step:
                    raise SolidDiverged(f"Newton fails from load factor {current:.4g} even with "
                                        f"an increment of {2 * step:.2g}")
                continue
            current = target
            self.record.load_factors.append(current)
            self.record.newton_iterations.append(its)
        self.record.wall_s += time.perf_counter() - t0
        return self.record

    def displacement(self) -> dolfinx.fem.Function:
        return self.state.sub(0).collapse() if self.kappa is None else self.state

    def deformed(self, points: np.ndarray) -> np.ndarray:
        """Deformed positions x = X + u(X) of reference points (rows, mesh units); the same
        on every rank (collective)."""
        from mefx.geometry.nodes import evaluate_at

        points = np.atleast_2d(np.asarray(points, float))
        disp = evaluate_at(self.displacement(), points)
        if np.isnan(disp).any():
            raise ValueError("a point is outside the mesh")
        return points[:, : self.domain.gdim] + disp

    def volume(self) -> float:
        """The deformed volume ∫ J dX."""
        u = ufl.split(self.state)[0] if self.kappa is None else self.state
        J = ufl.det(ufl.Identity(self.domain.gdim) + ufl.grad(u))
        local = dolfinx.fem.assemble_scalar(dolfinx.fem.form(J * ufl.dx))
        return self.domain.mesh.comm.allreduce(local, op=MPI.SUM)

    def close(self) -> None:
        self.problem.solver.destroy()
