"""Elastodynamics of the solid: inertia ρ ü, a viscous stress on the rate of deformation
and the dampers of the Robin conditions (:class:`~mefx.solid.bcs.Spring`), integrated by
the implicit generalised-α method (Chung & Hulbert 1993, J. Appl. Mech. 60:371).

The balance, in the reference configuration (P = F S, N the outward reference normal):

    ρ ü − ∇·(F S) = 0,    S = S_el(C; p, T_a) + η Ė,    Ė = ½ (Ḟᵀ F + Fᵀ Ḟ),  Ḟ = ∇u̇,
    F S N = −(α u + β u̇)             on a full spring (all components),
    F S N = −(α u·N + β u̇·N) N       on a ``normal_only`` one (zero tangential traction),

with the other boundary conditions of :mod:`mefx.solid.bcs` (S_el the cardiac model's
stress, :mod:`mefx.solid.model`; η Ė the stress of the viscous potential Ψ_v = η/2 tr(Ė²)).

Generalised α: from (u_n, v_n, a_n) and Δt, find u = u_{n+1} with the Newmark relations

    a_{n+1} = (u − u_n − Δt v_n) / (β Δt²) − (1/(2β) − 1) a_n,
    v_{n+1} = v_n + Δt ((1 − γ) a_n + γ a_{n+1}),

and the weak form at the generalised midpoints x_{n+1−α} = (1 − α) x_{n+1} + α x_n:

    ∫ ρ a_{n+1−α_m} · w dX + ∫ F S : ∇w dX − (loads) + Σ ∫ (α u + β u̇) · w dA = 0,

everything but the inertia (F, S, Ė, the springs, dampers, pressures, tractions and T_a)
at n+1−α_f. The loads and T_a of the step are their values at t_{n+1} and t_n
interpolated the same way; a prescribed displacement is met at t_{n+1}. With
β = (1 − α_m + α_f)²/4 and γ = ½ − α_m + α_f the scheme is second order and, for
α_m ≤ α_f ≤ ½, unconditionally stable; the benchmark's α_m = 0.2, α_f = 0.4 damp the
highest frequencies by ρ∞ = α_f/(1 − α_f) = 2/3 a step.

Units: those of the solid. Lengths are the mesh's (mefx builds its meshes in cm), stresses
the material's, time that of Δt; then ρ is in stress·time²/length², η in stress·time, α
in stress/length and β in stress·time/length. In SI (Pa, m, s) ρ is in kg/m³;
:func:`density_in` converts it (the benchmark's 1000 kg/m³ is 0.1 Pa·s²/cm² in Pa, cm, s).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mefx.checks import finite, nonnegative, positive


def density_in(rho_si: float, length_m: float = 0.01, stress_pa: float = 1.0,
               time_s: float = 1.0) -> float:
    """ρ (kg/m³) in the solid's units: ρ L²/(σ T²) for a length unit of ``length_m`` m,
    a stress unit of ``stress_pa`` Pa and a time unit of ``time_s`` s (ρ ü and ∇·P then
    share the unit σ/L). The defaults are cm, Pa, s."""
    for field, value in (("length_m", length_m), ("stress_pa", stress_pa), ("time_s", time_s)):
        positive("density_in", field, value)
    nonnegative("density_in", "rho_si", rho_si)
    return rho_si * length_m ** 2 / (stress_pa * time_s ** 2)


@dataclass(frozen=True)
class Dynamics:
    """Inertia and viscosity of the solid, generalised α (module docstring): ``density`` ρ
    (stress·time²/length²; 0: no inertia), ``viscosity`` η (stress·time, S += η Ė),
    ``alpha_m``, ``alpha_f`` (α_m ≤ α_f ≤ ½; the benchmark's 0.2, 0.4)."""

    density: float
    viscosity: float = 0.0
    alpha_m: float = 0.2
    alpha_f: float = 0.4

    def __post_init__(self):
        nonnegative("Dynamics", "density", self.density)
        nonnegative("Dynamics", "viscosity", self.viscosity)
        finite("Dynamics", "alpha_m", self.alpha_m)
        finite("Dynamics", "alpha_f", self.alpha_f)
        if not self.alpha_m <= self.alpha_f <= 0.5:
            raise ValueError(f"Dynamics.alpha_f must be in [alpha_m, 1/2] for a stable scheme "
                             f"(got alpha_m {self.alpha_m}, alpha_f {self.alpha_f})")

    @property
    def beta(self) -> float:
        return (1.0 - self.alpha_m + self.alpha_f) ** 2 / 4.0

    @property
    def gamma(self) -> float:
        return 0.5 - self.alpha_m + self.alpha_f


def viscous_pk2(eta, F, Fdot):
    """S_v = η Ė, Ė = ½ (Ḟᵀ F + Fᵀ Ḟ) (UFL)."""
    return eta * 0.5 * (Fdot.T * F + F.T * Fdot)


class Elastodynamics:
    """Mixin of :class:`~mefx.solid.problem.Solid`: with ``dynamics``, the previous
    displacement ``u_prev``, the velocity ``velocity`` and the acceleration
    ``acceleration`` (Functions on the displacement space ``Vu``, all zero at first: a
    solid at rest, consistent where it is unloaded), the UFL midpoint fields the weak form
    reads and :meth:`step`."""

    def _setup_dynamics(self, u) -> None:
        """Builds the fields and the midpoint expressions from the trial displacement u; the
        quasi-static solid reads u, F, J themselves (the same UFL objects as without
        dynamics)."""
        import ufl
        from petsc4py import PETSc

        import dolfinx

        dyn = self.dynamics
        if dyn is None:
            self.u_eval, self.v_eval, self.F_eval = u, None, self.F
            self.velocity = None
            return
        if self.model.incompressible:
            self.Vu, self._umap = self.W.sub(0).collapse()
        else:
            self.Vu, self._umap = self.W, None
        self.u_prev = dolfinx.fem.Function(self.Vu, name="u_previous")
        self.velocity = dolfinx.fem.Function(self.Vu, name="velocity")
        self.acceleration = dolfinx.fem.Function(self.Vu, name="acceleration")
        # Constants, so solids that differ only in ρ, η or Δt share their compiled forms
        self._dt = dolfinx.fem.Constant(self.mesh, PETSc.ScalarType(1.0))
        self._rho = dolfinx.fem.Constant(self.mesh, PETSc.ScalarType(dyn.density))
        self._eta = dolfinx.fem.Constant(self.mesh, PETSc.ScalarType(dyn.viscosity))
        self._end_factors = self._end_Ta = None
        b, g, am, af = dyn.beta, dyn.gamma, dyn.alpha_m, dyn.alpha_f
        dt, un, vn, an = self._dt, self.u_prev, self.velocity, self.acceleration
        a_new = (u - un - dt * vn) / (b * dt ** 2) - (1.0 / (2 * b) - 1.0) * an
        v_new = vn + dt * ((1.0 - g) * an + g * a_new)
        self.a_mid = (1.0 - am) * a_new + am * an
        self.u_eval = (1.0 - af) * u + af * un
        self.v_eval = (1.0 - af) * v_new + af * vn
        self.F_eval = ufl.Identity(self.mesh.geometry.dim) + ufl.grad(self.u_eval)

    def _viscous(self, F, v):
        if self.dynamics is None or self.dynamics.viscosity == 0.0:
            return None
        import ufl

        return viscous_pk2(self._eta, F, ufl.grad(v))

    def _displacement_array(self) -> np.ndarray:
        x = self.state.x.array
        return x.copy() if self._umap is None else x[self._umap]

    def step(self, dt: float, t: float | None = None, s: float | None = None, factors=None):
        """One generalised-α step of Δt = ``dt`` from (u_n, v_n, a_n): the loads at the
        end of the step are the time laws' factors at ``t`` (t_{n+1}), else the common
        factor ``s``, else ``factors`` (one per loaded condition, in the order of ``bcs``:
        e.g. two cavities' pressures), else the last step's; the T_a field (set by the caller) is T_a at
        t_{n+1} (with a tension of F the stress reads T_a(F) at the midpoint). Solves
        with :meth:`solve` (its Newton and continuation) and updates u_prev, velocity,
        acceleration. Returns the :class:`SolveReport`; raises :class:`SolidDiverged`
        with the step's start kept (state, v, a as before the call)."""
        from mefx.solid.policy import SolidDiverged

        if self.dynamics is None:
            raise ValueError("Solid.step needs dynamics: Solid(..., dynamics=Dynamics(density))")
        positive("Solid.step", "dt", dt)
        dt = float(dt)
        if dt != float(self._dt.value):
            self._dt.value = dt
            self.drop_factorisation()           # the Jacobian holds ρ/(β Δt²)
        af = self.dynamics.alpha_f
        prev = self.converged_factors.copy() if self._end_factors is None else self._end_factors
        if t is not None:
            end = self.factors_at(t)
        elif s is not None:
            end = np.full(len(self._loads), float(s))
        elif factors is not None:
            end = np.array(factors, dtype=float).reshape(len(self._loads))
        else:
            end = prev.copy()
        mid = (1.0 - af) * end + af * prev
        if self._dirichlet_loads is None:
            from mefx.solid.bcs import DIRICHLET

            self._dirichlet_loads = np.array([isinstance(bc, DIRICHLET) for bc, _ in self._loads],
                                             dtype=bool)
        mid[self._dirichlet_loads] = end[self._dirichlet_loads]   # met at t_{n+1}
        field = self._theta is None
        ta_end = self.Ta.x.array.copy()
        if field:
            ta_prev = (self._end_Ta if self._end_Ta is not None
                       else self.converged_Ta if self.converged_Ta is not None
                       else np.zeros_like(ta_end))
            self.Ta.x.array[:] = (1.0 - af) * ta_end + af * ta_prev
        self.set_factors(mid)
        try:
            report = self.solve()
        except SolidDiverged:
            if field:
                self.Ta.x.array[:] = ta_end
            raise
        if field:
            self.Ta.x.array[:] = ta_end
        self._advance(dt)
        self._end_factors, self._end_Ta = end, (ta_end if field else None)
        return report

    def _advance(self, dt: float) -> None:
        """(u_prev, v, a) ← (u_{n+1}, v_{n+1}, a_{n+1}) by the Newmark relations (the same
        as the weak form's, dof by dof, ghosts included)."""
        b, g = self.dynamics.beta, self.dynamics.gamma
        u1 = self._displacement_array()
        un, vn, an = (f.x.array for f in (self.u_prev, self.velocity, self.acceleration))
        a1 = (u1 - un - dt * vn) / (b * dt ** 2) - (1.0 / (2 * b) - 1.0) * an
        v1 = vn + dt * ((1.0 - g) * an + g * a1)
        self.acceleration.x.array[:] = a1
        self.velocity.x.array[:] = v1
        self.u_prev.x.array[:] = u1

    @property
    def end_factors(self) -> np.ndarray:
        """The loads' factors at the end of the last step (the converged ones are at its
        midpoint); the converged ones before any step."""
        if self.dynamics is None or self._end_factors is None:
            return self.converged_factors.copy()
        return self._end_factors.copy()

    def set_motion(self, velocity=None, acceleration=None) -> None:
        """Start from the current displacement with the given velocity and acceleration
        (callables of x as for ``Function.interpolate``, or arrays on ``Vu``; None: zero).
        The acceleration should be the consistent one, M a = −R(u, v), for second order
        from the first step (0 for a solid at rest and unloaded)."""
        self.u_prev.x.array[:] = self._displacement_array()
        for f, value in ((self.velocity, velocity), (self.acceleration, acceleration)):
            if value is None:
                f.x.array[:] = 0.0
            elif callable(value):
                f.interpolate(value)
            else:
                f.x.array[:] = value
            f.x.scatter_forward()

    # -- checkpoints -------------------------------------------------------------------

    def _dynamic_checkpoint(self) -> dict:
        from mefx.io.checkpoint import Nodal

        known = self._end_Ta is not None
        if not hasattr(self, "_checkpoint_end_Ta"):
            self._checkpoint_end_Ta = np.zeros_like(self.Ta.x.array)
        self._checkpoint_end_Ta[:] = self._end_Ta if known else 0.0
        return {"u_previous": Nodal(self.u_prev), "velocity": Nodal(self.velocity),
                "acceleration": Nodal(self.acceleration), "dt": float(self._dt.value),
                "has_end_load": self._end_factors is not None,
                "end_load": ([] if self._end_factors is None else self._end_factors.tolist()),
                "has_end_T_a": known, "end_T_a": Nodal(self.V1, self._checkpoint_end_Ta)}

    def _dynamic_restore(self, state: dict) -> None:
        if "velocity" not in state:
            from mefx.io.checkpoint import CannotResume

            raise CannotResume("the checkpoint's solid is quasi-static and this one dynamic")
        for key, f in (("u_previous", self.u_prev), ("velocity", self.velocity),
                       ("acceleration", self.acceleration)):
            f.x.array[:] = state[key]
            f.x.scatter_forward()
        self._dt.value = float(state["dt"])
        self._end_factors = (np.asarray(state["end_load"], dtype=float) if state["has_end_load"]
                             else None)
        self._end_Ta = np.array(state["end_T_a"]) if state["has_end_T_a"] else None
