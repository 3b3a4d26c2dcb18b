"""Where the ionic current is evaluated: at the nodes, or at the quadrature points.

``nodal`` (ionic current interpolation, ICI; the paper's and the default): the cell model
steps at each node and its increment enters the diffusion solve as a P1 field, so the
right-hand side is M (u^n + Δt f^n).

``quadrature`` (state-variable interpolation, SVI; Pathmanathan et al., IJNMBE 2012):
u and every state are interpolated to the quadrature points of each cell and the current
is evaluated there,

    b_i = ∫ (u^n + Δt i_extra) φ_i dX + Σ_K Σ_q w_q det J_K Δt f(Πu^n, Πs^n)(x_q) φ_i(x_q),

f = dV/dt of the cell model (at the nodes the states still advance as before). With a
nonlinear current the two differ by O(h²) where the front is; on a coarse mesh that is
the difference between the benchmark's codes (Niederer et al. 2011). Simplices only: the
cell Jacobian is taken constant.
"""

from __future__ import annotations

import numpy as np

import basix
import dolfinx

from mefx.solver_options import CURRENTS  # noqa: F401

_BASIX_CELL = {"interval": basix.CellType.interval, "triangle": basix.CellType.triangle,
               "tetrahedron": basix.CellType.tetrahedron}


class QuadratureCurrent:
    """The SVI load vector of one P1 space; the cell model's step is reused at the points
    (its potential increment is Δt f with zero applied current), so any model works."""

    def __init__(self, V: dolfinx.fem.FunctionSpace, reaction, n_states: int, degree: int = 2):
        mesh = V.mesh
        name = mesh.topology.cell_name()
        if name not in _BASIX_CELL:
            raise ValueError(f"the quadrature ionic current needs a simplex mesh, not {name}")
        tdim = mesh.topology.dim
        n_cells = mesh.topology.index_map(tdim).size_local
        cell = _BASIX_CELL[name]
        points, weights = basix.make_quadrature(cell, degree)
        element = basix.create_element(basix.ElementFamily.P, cell, 1)
        self._phi = np.ascontiguousarray(element.tabulate(0, points)[0, :, :, 0])  # (points, dofs)
        self._dofs = V.dofmap.list[:n_cells]
        x = mesh.geometry.x[mesh.geometry.dofmaps[0][:n_cells]][:, :, : mesh.geometry.dim]
        edges = x[:, 1:, :] - x[:, :1, :]
        if edges.shape[1] != edges.shape[2]:
            raise ValueError("the quadrature ionic current needs tdim == gdim")
        self._w = np.abs(np.linalg.det(edges))[:, None] * weights[None, :]
        self.reaction = reaction
        n_points = n_cells * len(weights)
        fused = hasattr(reaction, "quadrature_load")      # generated models: mefx.cells.fast
        self._at_points = [np.empty(n_points) for _ in range(0 if fused else n_states + 1)]
        self._rhs = np.empty(n_points)
        self._no_current = np.zeros(n_points)
        self._n_local = len(V.dofmap.index_map.ghosts) + V.dofmap.index_map.size_local
        self.load = dolfinx.fem.Function(V, name="ionic_load")

    @property
    def points(self) -> int:
        return len(self._rhs)

    def interpolate(self, nodal: np.ndarray, out: np.ndarray) -> np.ndarray:
        np.matmul(nodal[self._dofs], self._phi.T, out=out.reshape(self._w.shape))
        return out

    def integrate(self, at_points: np.ndarray) -> np.ndarray:
        """The local vector Σ_K Σ_q w_q det J_K g(x_q) φ_i(x_q) (owned and ghost rows)."""
        per_cell = (self._w * at_points.reshape(self._w.shape)) @ self._phi
        return np.bincount(self._dofs.ravel(), per_cell.ravel(), minlength=self._n_local)

    def __call__(self, u: np.ndarray, states, t: float, dt: float) -> dolfinx.fem.Function:
        """Δt ∫ f(Πu, Πs) φ_i over this rank's cells, summed onto the owners."""
        fused = getattr(self.reaction, "quadrature_load", None)
        if fused is not None:
            out = self.load.x.array
            out[:] = 0.0
            fused(self._dofs, self._phi, self._w, u, states, t, dt, out)
            self.load.x.scatter_reverse(dolfinx.la.InsertMode.add)
            return self.load
        u_q, *states_q = (self.interpolate(a, out) for a, out in zip((u, *states), self._at_points))
        self.reaction(u_q, states_q, self._no_current, t, dt, self._rhs)
        self._rhs -= u_q
        self.load.x.array[:] = self.integrate(self._rhs)
        self.load.x.scatter_reverse(dolfinx.la.InsertMode.add)
        return self.load
