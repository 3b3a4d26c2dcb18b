"""Steps 2–3 of the time loop (docs: model, §Time stepping): from the solid at t^{n+1} to
the D^{n+1} and λ^{n+1} the electrophysiology uses next.

Two schemes, the same answers:

- :class:`MechanicalFeedback` (``literal``, the paper's): solve the solid every step with
  T_a^{n+1} and the load at t^{n+1}, evaluate D (cell averages) and λ, reassemble the
  diffusion operator.
- :class:`LoadPathFeedback` (``load-path``): with a hydrostatic active term (T_a J C⁻¹, a
  Cauchy T_a I) T_a only shifts the solver's pressure — the displacement, the total S,
  D and λ are functions of the load factor s alone. So they are tabulated along the load
  path once (solved from rest, deterministically), the table refined until linear
  interpolation in s meets a tolerance, and each step interpolates the diffusion operator's
  values and λ: no solve, no assembly. Where the assumption does not hold (another active
  term) ``auto`` picks ``literal``; where the tolerance cannot be met the run falls back to
  ``literal`` and says so.

The solid (:class:`mefx.solid.Solid`) runs on the electrophysiology's mesh (any domain of
simplices: slab, box, mesh file, the truncated ellipsoid), or (``solid_coarsening`` k > 1)
on the same slab (2D or 3D) with k times fewer squares per side: λ, the displacement and D
(a continuous P1 field, averaged per EP cell) then move to the EP mesh and T_a to the solid
by a transfer matrix built once (:mod:`mefx.transfer`), through the run's mesh pair
(:mod:`mefx.mesh_pair`: :class:`~mefx.mesh_pair.SameMesh` or
:class:`~mefx.mesh_pair.CoarsenedSlab`).

What they run is a :class:`MechanicsSetup` (:mod:`mefx.feedback_setup`, which imports no
dolfinx: a scenario builds and checks it while it is validated).
"""

from __future__ import annotations

import bisect
import logging
from dataclasses import dataclass

import numpy as np
from mpi4py import MPI

import dolfinx

from mefx.diffusion import IndefiniteDiffusion, check_positive_definite, symmetric_eigenvalues
from mefx.io.names import DISPLACEMENT
from mefx.kinematics import MechanicalFields, cell_geometry
from mefx.projection import LumpedProjection
from mefx.mesh_pair import slab_pair
from mefx.solid import Solid
from mefx.telemetry import Timings
from mefx.feedback_setup import (INDEFINITE_POLICIES, SCHEMES, LoadPathSettings,  # noqa: F401
                                 MechanicsSetup)

log = logging.getLogger(__name__)


def solid_fibres(field, mesh):
    """A fibre field (:mod:`mefx.geometry.fibres`) on the solid's mesh: its vectors at the
    P2 nodes, made orthonormal where a form evaluates them (Gram–Schmidt in the order f, s,
    n), so a unit f at every quadrature point of any form (the stress, λ, D) and, where the
    field has them, s and n unit and perpendicular to f and each other there. Interpolated
    vectors are neither unit nor perpendicular inside a cell; a sheet with a part along f
    would put an I_8fs = f·Cs ≠ 0 into an unloaded Holzapfel–Ogden wall."""
    import ufl

    V2 = dolfinx.fem.functionspace(mesh, ("Lagrange", 2))
    basis = []
    for v in field.build(V2):
        for e in basis:
            v = v - ufl.inner(v, e) * e
        basis.append(v / ufl.sqrt(ufl.inner(v, v)))
    return tuple(basis)


class MechanicalFeedback:
    """Steps 2–3: the solid at t^{n+1} with T_a^{n+1}, then D (cell averages, a DG0 tensor
    the monodomain assembles) and λ (nodal) from it."""

    def __init__(self, setup: MechanicsSetup, geometry, domain, V: dolfinx.fem.FunctionSpace,
                 timings: Timings):
        self.setup, self.timings = setup, timings
        ep_mesh = V.mesh
        self.gdim = d = ep_mesh.geometry.dim
        self.meshes = slab_pair(geometry, domain, setup.solid_coarsening, V)
        self.matching = self.meshes.relation == "same"
        solid_domain, V1 = self.meshes.solid_domain, self.meshes.V_solid
        mesh = solid_domain.mesh
        fibres = setup.fibre
        if setup.fibres is not None:
            fibres = solid_fibres(setup.fibres, mesh)
        self.mech = Solid(solid_domain, setup.model, setup.boundary_conditions(geometry),
                          setup.newton, fibres=fibres, V1=V1)
        self.fields = MechanicalFields(self.mech, V1)
        self.transfer = self.meshes.move
        T = dolfinx.fem.functionspace(ep_mesh, ("DG", 0, (d, d)))
        self.D = dolfinx.fem.Function(T, name="D")
        self._dg_dofs = T.dofmap.list[:, 0]
        self.D.x.array.reshape(-1, d * d)[:] = setup.sad.d0 * np.eye(d).reshape(-1)
        self._ep_cells = cell_geometry(ep_mesh)
        self.lam = dolfinx.fem.Function(V, name="lambda")
        self.lam.x.array[:] = 1.0
        if self.matching:
            self.Ta = self.mech.Ta
            self.ep_displacement = self.fields.displacement
            self._ep_project = self.fields.project
        else:
            self.Ta = dolfinx.fem.Function(V, name="T_a")
            # D crosses as a continuous P1 field (lumped projection on the solid, evaluated
            # at the EP's vertices, averaged per EP cell): a DG0 field evaluated at the EP's
            # cell midpoints would be ambiguous where a midpoint lies on a face of the solid's
            # mesh (3D slabs), and the cell chosen there depends on the partition.
            self._D_solid = dolfinx.fem.Function(
                dolfinx.fem.functionspace(mesh, ("Lagrange", 1, (d, d))))
            self._D_project = LumpedProjection(self._D_solid.function_space)
            self._D_ep = dolfinx.fem.Function(dolfinx.fem.functionspace(ep_mesh, ("Lagrange", 1, (d, d))))
            self._ep_vertices = self._D_ep.function_space.dofmap.list
            self._solid_p1 = dolfinx.fem.Function(V1)
            self.ep_displacement = dolfinx.fem.Function(
                dolfinx.fem.functionspace(ep_mesh, ("Lagrange", 1, (ep_mesh.geometry.dim,))),
                name=DISPLACEMENT)
            self._ep_project = LumpedProjection(V)
        self.Ta.x.array[:] = setup.active.initial
        self.definiteness = None
        self.solves = 0
        self.newton_iterations = 0
        self._eig = dolfinx.fem.Function(dolfinx.fem.functionspace(ep_mesh, ("DG", 0)))
        assert np.array_equal(self._eig.function_space.dofmap.list[:, 0], self._dg_dofs)
        self.output = {name: dolfinx.fem.Function(V, name=name) for name in
                       ("J", "p", "D_min_eigenvalue", "D_max_eigenvalue")}

    # -- between the solid's mesh and the EP's -----------------------------------------
    def _diffusion_cells(self) -> np.ndarray:
        """D of the solid's state on the EP's cells (local incl. ghosts, d, d)."""
        sad = self.setup.sad
        if self.matching:
            return self.fields.diffusion_cells(sad)
        d = self.gdim
        self._D_project(f"D-{sad}", sad.reference(self.mech.F, self.mech.S, self.mech.f0), self._D_solid)
        nodal = self.transfer(self._D_ep, self._D_solid).x.array.reshape(-1, d * d)
        return nodal[self._ep_vertices].mean(axis=1).reshape(-1, d, d)

    def _stretch(self, out: dolfinx.fem.Function) -> dolfinx.fem.Function:
        """λ of the solid's state at the EP's nodes."""
        if self.matching:
            return self.fields.stretch(out)
        return self.transfer(out, self.fields.stretch(self._solid_p1))

    def _active_tension_to_solid(self) -> None:
        if not self.matching:
            self.transfer(self.mech.Ta, self.Ta)

    def _solid_to_ep(self, name: str, expr, out: dolfinx.fem.Function) -> dolfinx.fem.Function:
        """A UFL expression of the solid's state, projected to P1 and moved to the EP's nodes."""
        if self.matching:
            return self.fields.project(name, expr, out)
        return self.transfer(out, self.fields.project(name, expr, self._solid_p1))

    def displacement(self, prepared: bool = False) -> dolfinx.fem.Function:
        """φ of the current step at the EP's nodes (a P1 vector field on the EP mesh);
        ``prepared``: :meth:`prepare_output` has run for this step already."""
        if not prepared:
            self.prepare_output()
        self.fields.displacement.interpolate(self.mech.displacement_part())
        if not self.matching:
            self.transfer(self.ep_displacement, self.fields.displacement)
        return self.ep_displacement

    def refresh_output(self) -> None:
        """Bring the output-only fields (J, p, eigenvalues of D, P1 displacement) up to date."""
        self.prepare_output()
        f = self.output
        self._solid_to_ep("J", self.mech.J, f["J"])
        pressure = self.mech.pressure_part()
        if pressure is None:
            f["p"].x.array[:] = 0.0
        elif self.matching:
            f["p"].interpolate(pressure)
        else:
            self._solid_p1.interpolate(pressure)
            self.transfer(f["p"], self._solid_p1)
        eig = symmetric_eigenvalues(self.D.x.array.reshape(-1, self.gdim, self.gdim))
        for k, name in zip((0, -1), ("D_min_eigenvalue", "D_max_eigenvalue")):
            self._eig.x.array[:] = eig[:, k]
            self._ep_project.cells(self._eig, f[name])
        self.displacement(prepared=True)

    scheme = "literal"

    def update(self, t: float, monodomain) -> None:
        """Equilibrium at the load of time t with the current T_a, then D, λ and the
        diffusion operator."""
        tm = self.timings
        with tm("mechanics"):
            self._active_tension_to_solid()
            law = self.setup.law
            report = (self.mech.solve(law.factor(t), t=t) if law is not None
                      else self.mech.solve(t=t))
        self.solves += 1
        self.newton_iterations += report.iterations
        with tm("d_assembly"):
            self._set_diffusion(self._diffusion_cells(), t)
            monodomain.rebuild()
        with tm("stretch"):
            self._stretch(self.lam)

    def _check(self, cells: np.ndarray):
        """Positive definiteness of D on the EP's owned cells."""
        mid, areas, n = self._ep_cells
        return check_positive_definite(cells[:n], mid[:n], areas[:n], self.mech.mesh.comm)

    def _set_diffusion(self, cells: np.ndarray, t: float) -> None:
        self.definiteness = self._check(cells)
        if not self.definiteness.ok:
            raise IndefiniteDiffusion(self.definiteness, t)
        self.D.x.array.reshape(-1, self.gdim ** 2)[self._dg_dofs] = cells.reshape(-1, self.gdim ** 2)

    def prepare_output(self) -> None:
        """Make ``mech.state`` the state of the current step (it already is)."""

    def checkpoint_state(self) -> dict:
        """Steps 2–3's state for a checkpoint (:mod:`mefx.io.checkpoint`): D, T_a and λ
        on the EP mesh, the solve counters and the solid's own state."""
        from mefx.io.checkpoint import Nodal

        return {"D": Nodal(self.D), "T_a": Nodal(self.Ta), "lambda": Nodal(self.lam),
                "solves": self.solves, "newton_iterations": self.newton_iterations,
                "mechanics": self.mech.checkpoint_state()}

    def restore_state(self, state: dict) -> None:
        """The state of :meth:`checkpoint_state`; :meth:`after_restore` then brings the
        diffusion operator to it."""
        for f, name in ((self.D, "D"), (self.Ta, "T_a"), (self.lam, "lambda")):
            f.x.array[:] = state[name]
            f.x.scatter_forward()
        self.solves, self.newton_iterations = state["solves"], state["newton_iterations"]
        self.mech.restore_state(state["mechanics"])

    def after_restore(self, monodomain, t: float) -> None:
        monodomain.rebuild()

    def close(self) -> None:
        self.mech.close()
        self.meshes.close()

    def summary(self) -> dict:
        return {"scheme": self.scheme, "requested_scheme": self.setup.scheme,
                "scheme_reason": self.setup.scheme_reason, "solves": self.solves,
                "newton_iterations": self.newton_iterations,
                "load_factor": self.mech.converged_load,
                "D_min_eigenvalue": self.definiteness.min_eigenvalue if self.definiteness else None}



@dataclass
class _Node:
    """The solid at load factor s (solved with T_a = 0) and what the EP takes from it."""

    s: float
    state: np.ndarray
    lam: np.ndarray
    D: np.ndarray
    A: np.ndarray
    positive_definite: bool


class LoadPathFeedback(MechanicalFeedback):
    scheme = "load-path"

    def __init__(self, setup: MechanicsSetup, geometry, domain, V, timings: Timings):
        super().__init__(setup, geometry, domain, V, timings)
        self.settings = setup.load_path
        self._nodes: list[_Node] = []
        self._s_of_node: list[float] = []
        self._s: float | None = None
        self._bracket_now: tuple[_Node, _Node, float] | None = None
        self.fallback_reason: str | None = None
        self.table_s = 0.0
        self._difference = None
        W = self.mech.W
        self._Vp, self._p_dofs = W.sub(1).collapse()    # load-path: incompressible only
        self._p_extra = dolfinx.fem.Function(self._Vp)

    # -- the table ---------------------------------------------------------------
    def _solve_node(self, s: float, start: np.ndarray, s_start: float, monodomain,
                    t: float | None = None) -> _Node:
        mech = self.mech
        mech.state.x.array[:] = start
        mech.state.x.scatter_forward()
        mech.converged_load = s_start
        mech.Ta.x.array[:] = 0.0
        mech.converged_Ta = np.zeros_like(mech.Ta.x.array)
        report = mech.solve(s, t=t)
        self.solves += 1
        self.newton_iterations += report.iterations
        cells = self._diffusion_cells()
        pd = self._check(cells)
        self.D.x.array.reshape(-1, self.gdim ** 2)[self._dg_dofs] = cells.reshape(-1, self.gdim ** 2)
        monodomain.rebuild()
        lam = self._stretch(self.lam).x.array.copy()
        return _Node(s, mech.state.x.array.copy(), lam, cells, monodomain.operator_values(), pd.ok)

    def _insert(self, node: _Node) -> None:
        k = bisect.bisect_left(self._s_of_node, node.s)
        self._s_of_node.insert(k, node.s)
        self._nodes.insert(k, node)

    def _interpolation_error(self, a: _Node, b: _Node, mid: _Node) -> tuple[float, float]:
        theta = (mid.s - a.s) / (b.s - a.s)
        D = a.D + theta * (b.D - a.D)
        scale = np.maximum(np.abs(mid.D).max(axis=(1, 2)), self.setup.sad.d0)
        err_D = float((np.abs(D - mid.D).max(axis=(1, 2)) / scale).max(initial=0.0))
        lam = a.lam + theta * (b.lam - a.lam)
        err_lam = float(np.abs(lam - mid.lam).max(initial=0.0))
        comm = self.mech.mesh.comm
        return comm.allreduce(err_D, op=MPI.MAX), comm.allreduce(err_lam, op=MPI.MAX)

    def _build(self, monodomain, continuous: bool, s: float, t: float | None = None) -> None:
        """Solve from rest, the same way whatever the run did before (restarts agree)."""
        mech = self.mech
        saved = (mech.state.x.array.copy(), mech.Ta.x.array.copy(),
                 mech.converged_factors.copy(), mech.converged_Ta, mech.factors.copy())
        zero = np.zeros_like(mech.state.x.array)
        mech.drop_factorisation()       # not the Jacobian of whatever was solved last
        try:
            if not continuous:
                self._insert(self._solve_node(s, zero, 0.0, monodomain, t))
                return
            cfg = self.settings
            grid = np.linspace(0.0, 1.0, cfg.initial_nodes)
            for sk in grid:                 # each from the secant prediction of the last two
                known = self._nodes[-2:]
                if len(known) == 2:
                    (p, q), w = known, (sk - known[1].s) / (known[1].s - known[0].s)
                    guess = q.state + w * (q.state - p.state)
                else:
                    guess = known[-1].state if known else zero
                node = self._solve_node(float(sk), guess, known[-1].s if known else 0.0,
                                        monodomain)
                self._insert(node)
            pending = [(a, b, 1) for a, b in zip(self._nodes[:-1], self._nodes[1:])]
            while pending:
                a, b, depth = pending.pop()       # from the interpolated state: near the answer
                mid = self._solve_node(0.5 * (a.s + b.s), 0.5 * (a.state + b.state), a.s,
                                       monodomain)
                self._insert(mid)
                err_D, err_lam = self._interpolation_error(a, b, mid)
                if err_D <= cfg.tol_D and err_lam <= cfg.tol_lambda:
                    continue
                if depth >= cfg.max_depth:
                    raise _ToleranceNotMet(
                        f"load-path table: interpolation error {err_D:.2e} (D), {err_lam:.2e} "
                        f"(λ) on s ∈ [{a.s:.6g}, {b.s:.6g}] after {depth} refinements")
                pending += [(a, mid, depth + 1), (mid, b, depth + 1)]
        finally:
            state, ta, conv, conv_ta, load = saved
            mech.state.x.array[:] = state
            mech.state.x.scatter_forward()
            mech.Ta.x.array[:] = ta
            mech.converged_factors, mech.converged_Ta = conv, conv_ta
            mech.set_factors(load)
            mech.drop_factorisation()

    def _bracket(self, s: float, monodomain, t: float) -> tuple[_Node, _Node, float]:
        continuous = self.setup.law.kind in ("sin2", "rise", "pulse")
        if continuous and not self._nodes:
            self._build(monodomain, True, s, t)
        if not continuous and s not in self._s_of_node:
            self._build(monodomain, False, s, t)
        k = bisect.bisect_left(self._s_of_node, s)
        if k < len(self._nodes) and self._s_of_node[k] == s:
            return self._nodes[k], self._nodes[k], 0.0
        a, b = self._nodes[k - 1], self._nodes[k]
        return a, b, (s - a.s) / (b.s - a.s)

    # -- per step ------------------------------------------------------------------
    def update(self, t: float, monodomain) -> None:
        if self.fallback_reason is not None:
            return super().update(t, monodomain)
        s = self.setup.law.factor(t)
        if s == self._s:
            return
        tm = self.timings
        try:
            with tm("mechanics"):
                a, b, theta = self._bracket(s, monodomain, t)
        except _ToleranceNotMet as e:
            self.fallback_reason = str(e)
            self.scheme = "literal"
            log.warning("%s: falling back to the literal scheme", e)
            self.mech.solve(self.mech.converged_load)
            return super().update(t, monodomain)
        with tm("d_assembly"):
            if not (a.positive_definite and b.positive_definite):
                self._set_diffusion(a.D + theta * (b.D - a.D), t)
            self._interpolate_operator(a, b, theta, monodomain)
        with tm("stretch"):
            lam = self.lam.x.array
            if theta == 0.0:
                lam[:] = a.lam
            else:
                np.add(a.lam, theta * (b.lam - a.lam), out=lam)
        self._s, self._bracket_now = s, (a, b, theta)
        self.table_s = s

    def _interpolate_operator(self, a: _Node, b: _Node, theta: float, monodomain) -> None:
        view = monodomain.operator_view()
        if theta == 0.0:
            view[:] = a.A
        else:
            if self._difference is None or self._difference[0] is not a:
                self._difference = (a, b.A - a.A)
            np.multiply(self._difference[1], theta, out=view)
            view += a.A
        monodomain.operator_changed()

    def checkpoint_state(self) -> dict:
        """The literal scheme's state and whether the run fell back to it. The table is
        not state: it is solved from rest, the same way whatever the run did before, at
        set-up (continuous laws) or when a load factor is first met (a step), so a resumed
        run builds the same one."""
        return super().checkpoint_state() | {"fallback": self.fallback_reason}

    def restore_state(self, state: dict) -> None:
        super().restore_state(state)
        self.fallback_reason = state["fallback"]
        if self.fallback_reason is not None:
            self.scheme = "literal"

    def after_restore(self, monodomain, t: float) -> None:
        if self.fallback_reason is not None:         # literal since the fallback
            return super().after_restore(monodomain, t)
        self._s = None
        self.update(t, monodomain)

    def prepare_output(self) -> None:
        """Put the interpolated state (and its D) into the solid, p shifted by T_a."""
        if self.fallback_reason is not None or self._bracket_now is None:
            return
        a, b, theta = self._bracket_now
        mech = self.mech
        mech.state.x.array[:] = a.state + theta * (b.state - a.state)
        self.transfer(self._p_extra, self.Ta)
        mech.state.x.array[self._p_dofs] += self._p_extra.x.array
        mech.state.x.scatter_forward()
        D = a.D + theta * (b.D - a.D)
        self.D.x.array.reshape(-1, self.gdim ** 2)[self._dg_dofs] = D.reshape(-1, self.gdim ** 2)

    def summary(self) -> dict:
        out = super().summary()
        out |= {"load_factor": self._s, "table_nodes": len(self._nodes),
                "table_load_factors": [float(s) for s in self._s_of_node],
                "fallback": self.fallback_reason,
                "tolerances": {"D": self.settings.tol_D, "lambda": self.settings.tol_lambda}}
        return out


class _ToleranceNotMet(RuntimeError):
    pass



def make_feedback(setup: MechanicsSetup, geometry, domain, V, timings: Timings) -> MechanicalFeedback:
    """The feedback of ``setup``'s scheme, its solid on ``domain`` (the EP's, of
    ``geometry``) or on the coarsened slab."""
    if setup.effective_scheme == "load-path":
        return LoadPathFeedback(setup, geometry, domain, V, timings)
    return MechanicalFeedback(setup, geometry, domain, V, timings)
