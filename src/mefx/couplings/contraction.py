"""The Land 2017 contraction at the solid's P1 nodes, with its stretch rate implicit in the
solid's step (docs: model, §Time stepping).

Per EP step Δt: the model at every node with the new Ca_i (µM) and λ of the last mechanics
step held (:meth:`LandContraction.step`). With the rate (``implicit_rate``, the beat's
``contraction = "land-implicit"``) Land's distortions ζ_s, ζ_w (dζ/dt = A dλ/dt − c ζ) are
advanced with the solid, not by the EP-rate steps: over a mechanics step, λ going from λⁿ
to the solid's unknown λ = |F f0| at the constant rate (λ − λⁿ)/Δt_mech, their exact
solution is

    ζ(λ) = ζⁿ e^(−cΔt_mech) + A (λ − λⁿ) (1 − e^(−cΔt_mech))/(cΔt_mech)

(:class:`mefx.contraction.Distortion`), and the solid's active tension is the model's own

    T_a(λ) = h(λ) T_ref/r_s ((1 + ζ_s(λ)) XS + ζ_w(λ) XW),

XS, XW of the EP-rate steps held over the step, λⁿ of the displacement at the step's start
at the same quadrature points: a UFL expression of F (:meth:`LandContraction.tension`, the
``tension`` of :class:`mefx.solid.Solid`), so Newton sees ∂T_a/∂F. After the step
(:meth:`LandContraction.after_solid`), ζ of the new nodal λ is stored at the nodes with the
other Land states, dλ/dt = (λ^(n+1) − λⁿ)/Δt_mech, and T_a at the nodes is the model's
expression. Without the rate λ only: ζ stays 0, and the solid's T_a is the nodal field of
the EP-rate steps (:meth:`LandContraction.start_step` copies it).
"""

from __future__ import annotations

import numpy as np
import ufl

import dolfinx

from mefx.contraction import Land2017
from mefx.projection import LumpedProjection


class LandContraction:
    """Land 2017 at the nodes of ``V`` (the solid's P1 space) with ``parameters`` (the
    model's, by name), the stretch rate implicit where ``implicit_rate``, mechanics steps of
    ``dt_mech`` ms.

    Public state: ``land`` (the model), ``states`` (its state arrays, owned and ghost
    nodes), ``index`` (state name → row), ``Ta`` (T_a at the nodes, kPa), ``lam`` (λ, a
    Function of V), ``dlam`` (dλ/dt, 1/ms)."""

    def __init__(self, V: dolfinx.fem.FunctionSpace, parameters: dict, implicit_rate: bool,
                 dt_mech: float):
        self.V, self.implicit_rate, self.dt_mech = V, implicit_rate, dt_mech
        self.land = Land2017.load(dict(parameters))
        n = V.dofmap.index_map.size_local + V.dofmap.index_map.num_ghosts
        self.states = self.land.initial_states(n)
        self.index = {k: i for i, k in enumerate(self.land.state_names)}
        self.Ta = np.zeros(n)
        self.lam = dolfinx.fem.Function(V, name="lambda")
        self.lam.x.array[:] = 1.0
        self.dlam = np.zeros(n)
        self._project = LumpedProjection(V)
        self._step_inputs = self._u_step = None

    # -- per EP step ------------------------------------------------------------------
    def step(self, ca_uM: np.ndarray, t0: float, dt: float) -> None:
        """One EP step from t0: the Land states and ``Ta`` with Ca_i (µM) at the nodes, λ
        and dλ/dt held (ζ held too with the implicit rate)."""
        self.land.step(self.states, ca_uM, self.lam.x.array, self.dlam, t0, dt, self.Ta,
                       hold_distortions=self.implicit_rate)

    # -- the stretch rate implicitly ------------------------------------------------------
    def tension(self, degree: int, f0):
        """T_a(F) of the step (module docstring), None without the implicit rate: Land's
        own expression of λ = |F f0|, the held XS, XW, and ζ(λ) from ζⁿ and λⁿ = |Fⁿ f0|
        of the displacement at the step's start (a Function of the solid's vector space of
        ``degree``). The fields it reads are set by :meth:`start_step`."""
        from mefx.solid.problem import fibre_stretch

        if not self.implicit_rate:
            return None
        mesh = self.V.mesh
        gdim = mesh.geometry.dim
        self._u_step = dolfinx.fem.Function(dolfinx.fem.functionspace(
            mesh, ("Lagrange", degree, (gdim,))), name="u_step_start")
        names = self.land.tension_states
        self._step_inputs = {k: dolfinx.fem.Function(self.V, name=f"{k}_step") for k in names}
        lam_n = fibre_stretch(ufl.Identity(gdim) + ufl.grad(self._u_step), f0)
        dt, land, held = self.dt_mech, self.land, self._step_inputs

        def tension(F):
            lam = fibre_stretch(F, f0)
            zeta = {d.state: d.after(held[d.state], lam, lam_n, dt) for d in land.distortions}
            return land.tension(lam, {**held, **zeta}, backend="ufl")
        return tension

    def start_step(self, solid) -> None:
        """The step's inputs of the solid's T_a: the Land states and the displacement of
        now (the implicit rate), or the nodal T_a."""
        if not self.implicit_rate:
            solid.Ta.x.array[:] = self.Ta
            return
        for k, f in self._step_inputs.items():
            f.x.array[:] = self.states[self.index[k]]
        self._u_step.interpolate(solid.displacement_part())

    def after_solid(self, solid) -> None:
        """After an accepted step: λ of the solid (lumped projection of |F f0|), and with the
        implicit rate ζ of the new nodal λ, dλ/dt and T_a at the nodes."""
        old = self.lam.x.array.copy()
        self._project("lambda", solid.fibre_stretch, self.lam)
        if self.implicit_rate:
            self._advance_distortions(old)

    def _advance_distortions(self, lam_old: np.ndarray) -> None:
        lam, dt, index = self.lam.x.array, self.dt_mech, self.index
        for d in self.land.distortions:
            zeta = self.states[index[d.state]]
            zeta[:] = d.after(zeta, lam, lam_old, dt)
        self.dlam[:] = (lam - lam_old) / dt
        self.Ta[:] = self.land.tension(lam, {k: self.states[i] for k, i in index.items()})

    # -- checkpoints --------------------------------------------------------------------
    def checkpoint_state(self) -> dict:
        """With the implicit rate the inputs of the last step's T_a(F) (``step_inputs``,
        ``u_step``: the solid's stress, so D, is the accepted one's), then the Land states
        (ζ_s, ζ_w among them), T_a, λ and dλ/dt (fields partition-free)."""
        from mefx.io.checkpoint import Nodal

        step = {}
        if self.implicit_rate:
            step = {"step_inputs": {k: Nodal(f) for k, f in self._step_inputs.items()},
                    "u_step": Nodal(self._u_step)}
        return {**step, "land": [Nodal(self.V, x) for x in self.states],
                "T_a": Nodal(self.V, self.Ta), "lambda": Nodal(self.lam),
                "dlambda_dt": Nodal(self.V, self.dlam)}

    def restore_state(self, state: dict) -> None:
        """Go on from ``state`` (:meth:`checkpoint_state`)."""
        for x, saved in zip(self.states, state["land"]):
            x[:] = saved
        self.Ta[:], self.dlam[:] = state["T_a"], state["dlambda_dt"]
        self.lam.x.array[:] = state["lambda"]

    def restore_step(self, state: dict, solid) -> None:
        """The solid's T_a inputs of the restored step (after the solid's own restore)."""
        if self.implicit_rate:
            for k, f in self._step_inputs.items():
                f.x.array[:] = state["step_inputs"][k]
            self._u_step.x.array[:] = state["u_step"]
        else:
            solid.Ta.x.array[:] = self.Ta
