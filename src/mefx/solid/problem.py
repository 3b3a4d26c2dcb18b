"""The solid: a cardiac model (:mod:`mefx.solid.model`) on a Domain, boundary conditions on
its named regions (:mod:`mefx.solid.bcs`) and a solver policy (:mod:`mefx.solid.policy`).

Reference configuration, F = I + ∇u, J = det F, S the model's total second Piola–Kirchhoff
stress; find u (and p where incompressible) with, for all (v, q),

    ∫ F S : ∇v dX − Σ ∫ t̄ · v dA + Σ ∫ π J F⁻ᵀN · v dA + Σ ∫ k u · v dA = 0,
    ∫ q (J − 1) dX = 0,

with the Dirichlet data of the fixed and displaced regions. A dynamic solid
(``dynamics``, :mod:`mefx.solid.dynamics`) adds ∫ ρ ü · v dX, the viscous stress η Ė to
S and the springs' dampers β u̇, stepped in time by generalised α.

T_a is the solid's T_a field, or (``tension``) a UFL expression of F that the caller
writes, e.g. a contraction model's T_a(λ(F)) over a time step: the residual then holds
T_a's dependence on the deformation and its Jacobian, UFL's derivative of the residual,
holds ∂T_a/∂F. Newton (PETSc SNES, line search ``basic``) with MUMPS by default,
warm-started from the previous state, chord (modified) Newton on the previous
factorisation first, and (load, T_a) continuation. A state that did
not converge is never returned: ``solve`` raises :class:`SolidDiverged`.

:class:`Solid` holds the spaces, the state and the stress; its pieces, each a mixin in a
module named for what it holds: the weak form (:mod:`mefx.solid.forms`), the SNES Newton
and its callbacks (:mod:`mefx.solid.snes`), the load factors (:mod:`mefx.solid.loads`),
the continuation (:mod:`mefx.solid.continuation`), a Newton outside SNES for bordered
systems (:mod:`mefx.solid.bordered`), checkpoints (:mod:`mefx.solid.checkpointing`),
the derived fields (:mod:`mefx.solid.derived`) and the time stepping of a dynamic solid
(:mod:`mefx.solid.dynamics`); the fibres in :mod:`mefx.solid.fibres`.
"""

from __future__ import annotations

import basix.ufl
import numpy as np
import ufl
from petsc4py import PETSc

import dolfinx

from mefx.geometry.domain import Domain
from mefx.solid.bcs import common_law
from mefx.solid.bordered import BorderedNewton
from mefx.solid.checkpointing import SolidCheckpoint
from mefx.solid.continuation import Continuation
from mefx.solid.derived import DerivedFields
from mefx.solid.dynamics import Dynamics, Elastodynamics
from mefx.solid.fibres import fibre_stretch, fibre_vectors, unit_fibre
from mefx.solid.forms import weak_form
from mefx.solid.loads import LoadFactors
from mefx.solid.model import CardiacModel
from mefx.solid.policy import SolidDiverged, SolveReport, SolverPolicy
from mefx.solid.snes import SnesNewton
from mefx.telemetry import Timings

__all__ = ["Solid", "SolidDiverged", "SolveReport", "fibre_stretch", "unit_fibre"]


class Solid(SnesNewton, LoadFactors, Continuation, BorderedNewton, SolidCheckpoint,
            DerivedFields, Elastodynamics):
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
    converged one, 0 before the first), so the stress at θ = 1 is T_a(F) exactly.

    ``dynamics``: None (quasi-static, the default: :meth:`solve`) or a
    :class:`~mefx.solid.dynamics.Dynamics` (inertia, viscosity; generalised α): then
    :meth:`step` advances the state over a time step and keeps ``velocity`` and
    ``acceleration``; the residual reads the stress ``S_eval`` at the step's midpoint
    (``F_eval``), ``S`` is the stress of the current (u, velocity)."""

    def __init__(self, domain: Domain, model: CardiacModel = CardiacModel(), bcs=(),
                 policy: SolverPolicy = SolverPolicy(), fibres=None,
                 V1: dolfinx.fem.FunctionSpace | None = None, tension=None,
                 dynamics: Dynamics | None = None):
        if not (dynamics is None or isinstance(dynamics, Dynamics)):
            raise ValueError(f"Solid.dynamics must be a Dynamics or None "
                             f"(got {type(dynamics).__name__})")
        mesh = domain.mesh
        self.dynamics = dynamics
        self.domain, self.mesh, self.model, self.policy = domain, mesh, model, policy
        self.bcs = tuple(bcs)
        self.timings = Timings()
        gdim = mesh.geometry.dim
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
        vectors, self.fibre_field = fibre_vectors(fibres, gdim)
        self.fibres = vectors
        self.fibre = None if self.fibre_field else unit_fibre(fibres, gdim)
        self.f0 = vectors[0]
        needed = getattr(model.material, "fibres_needed", 0)
        if len(vectors) < needed:
            raise ValueError(f"{type(model.material).__name__} needs {needed} fibre "
                             f"direction(s) (f0, s0), the solid has {len(vectors)}")
        self.F = ufl.Identity(gdim) + ufl.grad(u)
        self._setup_dynamics(u)       # u_eval, v_eval, F_eval: u, None, F when quasi-static
        self._theta = self._projection = None
        self.tension = self.Ta        # the T_a the stress holds (UFL)
        if tension is not None:
            self._theta = dolfinx.fem.Constant(mesh, PETSc.ScalarType(1.0))
            self.tension = (1.0 - self._theta) * self.Ta + self._theta * tension(self.F_eval)
        self.S = model.pk2(self.F, p, self.tension, vectors)
        self.J = ufl.det(self.F)
        self.S_eval, self.J_eval = self.S, self.J
        if dynamics is not None:
            self.S_eval = model.pk2(self.F_eval, p, self.tension, vectors)
            self.J_eval = ufl.det(self.F_eval)
            if dynamics.viscosity:
                self.S = self.S + self._viscous(self.F, self.velocity)
                self.S_eval = self.S_eval + self._viscous(self.F_eval, self.v_eval)
        self.sigma = self.F * self.S * self.F.T / self.J

        residual, self.dirichlet, self._loads = weak_form(self, u, v, q)
        try:
            self.law = common_law(self.bcs)       # the one time law of the load path
        except ValueError:
            self.law = None
        self._build_solver(residual, self.dirichlet)
        n = len(self._loads)
        self.factors = np.zeros(n)
        self.converged_factors = np.zeros(n)
        self.converged_Ta: np.ndarray | None = None
        self._dirichlet_loads = None

    @property
    def dofs(self) -> int:
        im = self.W.dofmap.index_map
        return im.size_global * self.W.dofmap.index_map_bs
