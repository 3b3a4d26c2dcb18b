"""The solid: a cardiac model (:mod:`mefx.solid.model`) on a Domain, boundary conditions on
its named regions (:mod:`mefx.solid.bcs`) and a solver policy (:mod:`mefx.solid.policy`).

Reference configuration, F = I + ∇u, J = det F, S the model's total second Piola–Kirchhoff
stress; find u (and p where incompressible) with, for all (v, q),

    ∫ F S : ∇v dX − Σ ∫ t̄ · v dA + Σ ∫ π J F⁻ᵀN · v dA + Σ ∫ k u · v dA = 0,
    ∫ q (J − 1) dX = 0,

with the Dirichlet data of the fixed and displaced regions. T_a is the solid's T_a field, or
(``tension``) a UFL expression of F that the caller writes, e.g. a contraction model's
T_a(λ(F)) over a time step: the residual then holds T_a's dependence on the deformation and
its Jacobian, UFL's derivative of the residual, holds ∂T_a/∂F. Newton (PETSc SNES, line search
``basic``) with MUMPS by default, warm-started from the previous state, chord (modified)
Newton on the previous factorisation first, and (load, T_a) continuation. A state that did
not converge is never returned: ``solve`` raises :class:`SolidDiverged`.
"""

from __future__ import annotations

import time
from functools import cached_property

import basix.ufl
import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc

import dolfinx
import dolfinx.fem.petsc

from mefx.geometry.domain import Domain
from mefx.solid.bcs import DIRICHLET, Fixed, Pressure, Spring, Traction, common_law
from mefx.solid.model import CardiacModel
from mefx.solid.policy import SolidDiverged, SolveReport, SolverPolicy
from mefx.telemetry import Timings


def unit_fibre(fibre, dim: int) -> tuple[float, ...]:
    """A constant fibre axis as a unit vector of the mesh's dimension (e1 when None)."""
    if fibre is None:
        return (1.0,) + (0.0,) * (dim - 1)
    f = np.asarray(fibre, dtype=float)
    if f.shape != (dim,) or not np.linalg.norm(f) > 0:
        raise ValueError(f"the fibre axis must be a nonzero vector of {dim} components, got {fibre}")
    return tuple(float(v) for v in f / np.linalg.norm(f))


def fibre_stretch(F, f0):
    """λ = √(f0 · C f0), C = FᵀF: the length of F f0 (UFL)."""
    return ufl.sqrt(ufl.inner(f0, F.T * F * f0))


def _fibre_vectors(fibres, dim: int):
    """(f0, s0, n0) as UFL vectors from a constant axis (a tuple of numbers, or None: e1)
    or from UFL vectors / Functions as given."""
    if fibres is None or (len(fibres) and all(isinstance(v, (int, float)) for v in fibres)):
        return (ufl.as_vector(list(unit_fibre(fibres, dim))),), False
    return tuple(fibres), True


class Solid:
    """Owns the state (u, p) or u, the active tension T_a (a P1 field, or on ``V1``), the
    boundary data (Constants, so a load factor or time law changes them without rebuilding
    anything) and the Newton solver with its Jacobian and factorisation.

    ``fibres``: a constant fibre axis (numbers; e1 when None) or the (f0[, s0[, n0]])
    vectors (UFL: Functions on any space, quadrature functions, expressions), unit where
    the stress is evaluated.

    ``tension``: None (T_a the field ``Ta``, set by the caller before each solve) or a
    function of F returning T_a as a UFL expression (module docstring). Then ``Ta`` holds
    the last converged T_a at the nodes (lumped projection) and the continuation's
    homotopy walks T_a = (1 − θ) T_a^start + θ T_a(F), θ from 0 to 1 (T_a^start the
    converged one, 0 before the first), so the stress at θ = 1 is T_a(F) exactly."""

    def __init__(self, domain: Domain, model: CardiacModel = CardiacModel(), bcs=(),
                 policy: SolverPolicy = SolverPolicy(), fibres=None,
                 V1: dolfinx.fem.FunctionSpace | None = None, tension=None):
        mesh = domain.mesh
        self.domain, self.mesh, self.model, self.policy = domain, mesh, model, policy
        self.bcs = tuple(bcs)
        self.timings = Timings()
        gdim, tdim = mesh.geometry.dim, mesh.topology.dim
        fdim = tdim - 1
        vol = model.volumetric
        cell = mesh.basix_cell()
        Pu = basix.ufl.element("Lagrange", cell, vol.degree, shape=(gdim,))
        if model.incompressible:
            Pp = basix.ufl.element("Lagrange", cell, vol.degree - 1)
            self.W = dolfinx.fem.functionspace(mesh, basix.ufl.mixed_element([Pu, Pp]))
        else:
            self.W = dolfinx.fem.functionspace(mesh, Pu)
        self.state = dolfinx.fem.Function(self.W, name="mechanics")
        self.V1 = V1 or dolfinx.fem.functionspace(mesh, ("Lagrange", 1))
        self.Ta = dolfinx.fem.Function(self.V1, name="T_a")
        if model.incompressible:
            u, p = ufl.split(self.state)
            v, q = ufl.TestFunctions(self.W)
        else:
            u, p, v, q = self.state, None, ufl.TestFunction(self.W), None
        self.u = u
        vectors, self.fibre_field = _fibre_vectors(fibres, gdim)
        self.fibres = vectors
        self.fibre = None if self.fibre_field else unit_fibre(fibres, gdim)
        self.f0 = vectors[0]
        needed = getattr(model.material, "fibres_needed", 0)
        if len(vectors) < needed:
            raise ValueError(f"{type(model.material).__name__} needs {needed} fibre "
                             f"direction(s) (f0, s0), the solid has {len(vectors)}")
        self.F = ufl.Identity(gdim) + ufl.grad(u)
        self._theta = self._projection = None
        self.tension = self.Ta        # the T_a the stress holds (UFL)
        if tension is not None:
            self._theta = dolfinx.fem.Constant(mesh, PETSc.ScalarType(1.0))
            self.tension = (1.0 - self._theta) * self.Ta + self._theta * tension(self.F)
        self.S = model.pk2(self.F, p, self.tension, vectors)
        self.J = ufl.det(self.F)
        self.sigma = self.F * self.S * self.F.T / self.J

        qd = policy.quadrature_degree
        dx = ufl.dx(domain=mesh, metadata={"quadrature_degree": qd})
        ds = ufl.Measure("ds", domain=mesh, subdomain_data=domain.tags.get(fdim),
                         metadata={"quadrature_degree": qd})
        N = ufl.FacetNormal(mesh)
        residual = ufl.inner(self.F * self.S, ufl.grad(v)) * dx
        if q is not None:
            residual += q * (self.J - 1.0) * dx
        usub = (lambda c: self.W.sub(0).sub(c)) if model.incompressible else (lambda c: self.W.sub(c))
        self._loads: list[tuple[object, list]] = []     # (bc, [(Constant, base value)])
        dirichlet = []
        for bc in self.bcs:
            dim, entities = domain.region(bc.region)    # an unknown name stops here
            consts = []
            if isinstance(bc, DIRICHLET):
                if dim != fdim and dim != tdim:
                    raise ValueError(f"boundary condition region {bc.region!r} is not a set "
                                     "of facets or cells")
                if isinstance(bc, Fixed):
                    comps = [(c, 0.0) for c in (bc.components or range(gdim))]
                else:
                    if len(bc.value) != gdim:
                        raise ValueError(f"displacement on {bc.region!r} needs {gdim} "
                                         f"components, got {bc.value}")
                    comps = [(c, float(x)) for c, x in enumerate(bc.value) if x is not None]
                for c, base in comps:
                    if c >= gdim:
                        raise ValueError(f"component {c} on {bc.region!r} of a {gdim}D solid")
                    sub = usub(c)
                    dofs = dolfinx.fem.locate_dofs_topological(sub, dim, entities)
                    value = dolfinx.fem.Constant(mesh, PETSc.ScalarType(0.0))
                    dirichlet.append(dolfinx.fem.dirichletbc(value, dofs, sub))
                    consts.append((value, base, f"{bc.region}.{'xyz'[c]}"))
            else:
                if dim != fdim:
                    raise ValueError(f"load region {bc.region!r} is not a set of facets")
                _, values = domain.regions[bc.region]
                dS = sum((ds(k) for k in values[1:]), ds(values[0]))
                if isinstance(bc, Traction) and bc.vector is not None:
                    if len(bc.vector) != gdim:
                        raise ValueError(f"traction on {bc.region!r} needs {gdim} components")
                    c = dolfinx.fem.Constant(mesh, np.zeros(gdim, dtype=PETSc.ScalarType))
                    residual -= ufl.inner(c, v) * dS
                    consts.append((c, np.asarray(bc.vector, dtype=float), f"{bc.region}.traction"))
                elif isinstance(bc, Traction):
                    c = dolfinx.fem.Constant(mesh, PETSc.ScalarType(0.0))
                    residual -= c * ufl.dot(N, v) * dS
                    consts.append((c, float(bc.normal), f"{bc.region}.traction"))
                elif isinstance(bc, Pressure):
                    c = dolfinx.fem.Constant(mesh, PETSc.ScalarType(0.0))
                    residual += c * ufl.inner(self.J * ufl.inv(self.F).T * N, v) * dS
                    consts.append((c, float(bc.value), f"{bc.region}.pressure"))
                elif isinstance(bc, Spring):
                    k = bc.stiffness
                    residual += (k * ufl.dot(u, N) * ufl.dot(v, N) if bc.normal_only
                                 else k * ufl.inner(u, v)) * dS
                else:
                    raise TypeError(f"not a boundary condition: {bc!r}")
            if bc.loaded:
                self._loads.append((bc, consts))
        self.dirichlet = dirichlet
        try:
            self.law = common_law(self.bcs)       # the one time law of the load path
        except ValueError:
            self.law = None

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
        n = len(self._loads)
        self.factors = np.zeros(n)
        self.converged_factors = np.zeros(n)
        self.converged_Ta: np.ndarray | None = None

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

    @property
    def dofs(self) -> int:
        im = self.W.dofmap.index_map
        return im.size_global * self.W.dofmap.index_map_bs

    # -- SNES callbacks ----------------------------------------------------------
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

    # -- checkpoints ---------------------------------------------------------------
    def checkpoint_state(self) -> dict:
        """The solid's state for a checkpoint (:mod:`mefx.io.checkpoint`): the state, the
        load factors, the last converged ones and T_a (continuation starts from them). T_a
        itself is an input the caller sets before each solve. Drops the factorisation: the
        next solve refactors, in the run that goes on as in one resumed from here, so both
        take the same arithmetic path."""
        from mefx.io.checkpoint import Nodal

        self.drop_factorisation()
        if not hasattr(self, "_checkpoint_Ta"):
            self._checkpoint_Ta = np.zeros_like(self.Ta.x.array)
        known = self.converged_Ta is not None
        self._checkpoint_Ta[:] = self.converged_Ta if known else 0.0
        return {"state": Nodal(self.state), "load": self.factors.tolist(),
                "converged_load": self.converged_factors.tolist(), "has_converged_T_a": known,
                "converged_T_a": Nodal(self.V1, self._checkpoint_Ta)}

    def restore_state(self, state: dict) -> None:
        self.state.x.array[:] = state["state"]
        self.state.x.scatter_forward()
        load = np.asarray(state["load"], dtype=float)
        converged = np.asarray(state["converged_load"], dtype=float)
        n = len(self._loads)
        if load.size != n:
            # a state shared by runs that differ in loading (an unloaded prefix): only an
            # unloaded one means the same for both
            if load.any() or converged.any():
                from mefx.io.checkpoint import CannotResume

                raise CannotResume(f"the checkpoint's solid has {load.size} loaded conditions "
                                   f"and this one {n}, and its loads are not all zero")
            load, converged = np.zeros(n), np.zeros(n)
        self.set_factors(load)
        self.converged_factors = converged
        self.converged_Ta = (np.array(state["converged_T_a"]) if state["has_converged_T_a"]
                             else None)
        if self._theta is not None:          # a tension of F: Ta is the converged one
            self.Ta.x.array[:] = 0.0 if self.converged_Ta is None else self.converged_Ta
        self.drop_factorisation()

    # -- loads -------------------------------------------------------------------
    def set_factors(self, factors) -> None:
        """Each loaded condition's factor (in the order of ``bcs``); no solve."""
        self.factors = np.array(factors, dtype=float).reshape(len(self._loads))
        for f, (bc, consts) in zip(self.factors, self._loads):
            for c, base, _ in consts:
                c.value = f * base

    def set_load(self, s: float) -> None:
        """Every loaded condition at load factor s (no solve)."""
        self.set_factors(np.full(len(self._loads), float(s)))

    def factors_at(self, t: float) -> np.ndarray:
        """The factors of the conditions' time laws at t (law None: 1)."""
        return np.array([bc.law.factor(t) if bc.law is not None else 1.0 for bc, _ in self._loads])

    def set_time(self, t: float) -> None:
        """Every loaded condition at its time law's factor at t (no solve)."""
        self.set_factors(self.factors_at(t))

    @staticmethod
    def _scalar(factors: np.ndarray) -> float:
        if len(factors) == 0:
            return 0.0
        return float(factors[0]) if np.all(factors == factors[0]) else float("nan")

    @property
    def load(self) -> float:
        """The common load factor (nan when the conditions' factors differ)."""
        return self._scalar(self.factors)

    @property
    def converged_load(self) -> float:
        return self._scalar(self.converged_factors)

    @converged_load.setter
    def converged_load(self, s: float) -> None:
        self.converged_factors = np.full(len(self._loads), float(s))

    def boundary_data(self) -> dict:
        """The loaded conditions' current values by ``region.component`` (``.traction``,
        ``.pressure``)."""
        return {label: np.asarray(c.value).tolist() for _, consts in self._loads
                for c, _, label in consts}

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

    # -- solving -----------------------------------------------------------------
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

    # -- a Newton outside SNES (a bordered system: the solid plus scalar unknowns) ------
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

    # -- derived fields ------------------------------------------------------------
    def displacement_part(self):
        """The displacement as a (sub)function to interpolate from (a view of the state,
        made once)."""
        return self._parts[0]

    def pressure_part(self):
        """The pressure as a subfunction (None for a penalty solid)."""
        return self._parts[1]

    @cached_property
    def _parts(self):
        if self.model.incompressible:
            return self.state.sub(0), self.state.sub(1)
        return self.state, None

    def displacement(self) -> dolfinx.fem.Function:
        return self.state.sub(0).collapse() if self.model.incompressible else self.state

    def pressure(self) -> dolfinx.fem.Function | None:
        return self.state.sub(1).collapse() if self.model.incompressible else None

    @property
    def C(self):
        return self.F.T * self.F

    @property
    def fibre_stretch(self):
        """λ = √(f0 · C f0), the length of F f0 (√C11 for the default f0 = e1)."""
        return fibre_stretch(self.F, self.f0)

    def cauchy_at(self, point) -> np.ndarray:
        """σ = J⁻¹ F S Fᵀ at a reference point (gdim × gdim), on every rank."""
        d = self.mesh.geometry.dim
        s = self.sigma
        return self.evaluate(ufl.as_vector([s[i, j] for i in range(d) for j in range(d)]),
                             point).reshape(d, d)

    def evaluate(self, expr, point) -> np.ndarray:
        """A UFL expression of the state at a reference point (collective). Where the point
        lies on several cells (a vertex or an edge) the mean over those cells, so the value
        does not depend on the partition even for a field discontinuous across cells."""
        mesh = self.mesh
        g = mesh.geometry
        x = np.zeros((1, 3))
        x[0, : len(point)] = point
        tree = dolfinx.geometry.bb_tree(mesh, mesh.topology.dim)
        cand = dolfinx.geometry.compute_collisions_points(tree, x)
        cells = dolfinx.geometry.compute_colliding_cells(mesh, cand, x).links(0)
        cells = cells[cells < mesh.topology.index_map(mesh.topology.dim).size_local]
        size = int(np.prod(ufl.shape(expr))) if ufl.shape(expr) else 1
        total, count = np.zeros(size), len(cells)
        for cell in cells:
            nodes = g.x[g.dofmaps[0][cell], : g.dim]
            ref = g.cmaps[0].pull_back(x[:, : g.dim], nodes)
            e = dolfinx.fem.Expression(expr, ref, comm=MPI.COMM_SELF)  # only this rank compiles
            total += e.eval(mesh, np.array([cell], dtype=np.int32)).reshape(-1)
        total = mesh.comm.allreduce(total)
        count = mesh.comm.allreduce(count)
        if count == 0:
            raise ValueError(f"point {tuple(point)} is outside {self.domain.source}")
        return total / count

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
        local = dolfinx.fem.assemble_scalar(dolfinx.fem.form(self.J * ufl.dx(domain=self.mesh)))
        return self.mesh.comm.allreduce(local, op=MPI.SUM)
