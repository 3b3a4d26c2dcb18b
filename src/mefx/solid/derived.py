"""What the solid's state gives: the displacement and pressure parts, C, λ, σ at a point
(any UFL expression of the state, partition-free), deformed positions and the deformed
volume."""

from __future__ import annotations

from functools import cached_property

import numpy as np
import ufl
from mpi4py import MPI

import dolfinx

from mefx.solid.fibres import fibre_stretch


class DerivedFields:
    """Mixin of :class:`~mefx.solid.problem.Solid`: fields and numbers of its state."""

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
