"""The beat's two meshes: the EP on the solid's mesh refined ``ep_refinement`` times
(:func:`mefx.geometry.nested.refine`), or on the solid's own mesh (0, :class:`OneMesh`:
nothing moves, the beat as it was).

On nested meshes (:class:`NestedMeshes`) the fields cross exactly, through the parent
map and each fine vertex's reference coordinates ξ in its parent cell (no point search):

- Ca_i, EP P1 → the solid's P1 nodes, where Land runs: every coarse vertex is a fine
  vertex (ξ a corner of the parent), so the transfer is injection, Ca_c(X_j) = Ca_f(X_j);
- λ, solid P1 → EP P1: λ_f(x_i) = Σ_j φ_j(ξ_i) λ_c,j, the coarse field evaluated at the
  fine vertices, exact (a P1 field of the coarse mesh is one of the fine mesh);
- the solid's state in D: F and the second Piola–Kirchhoff stress S as their coarse cell
  averages (:class:`mefx.projection.CellAverage`), each fine cell taking its parent's,
  as DG0 tensors the monodomain's D is written with; the fibres in D are the EP mesh's
  own (:func:`mefx.feedback.solid_fibres` on the fine mesh). D's coarse cell averages
  themselves are not what the EP gets: a coarse cell spans most of the wall, through
  which the helix turns by 120°, and the average of f0 ⊗ f0 over it loses most of the
  anisotropy; F and S vary on the solid's scale, the fibres on the EP's.

``mefx.transfer.MeshTransfer`` (point location) is not used: its matrix needs a straight
source mesh, and the solid's cells are curved (its fallback, dolfinx's non-matching
interpolation, pulls every point back on every call); on a straight ventricle it gives
the same numbers (tests/test_beat_meshes.py).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse
from mpi4py import MPI

import dolfinx

from mefx.geometry.domain import Domain
from mefx.io.checkpoint import local_dofs
from mefx.kinematics import cell_geometry
from mefx.projection import CellAverage


class OneMesh:
    """The EP on the solid's mesh: every transfer is the identity."""

    levels = 0

    def __init__(self, domain: Domain):
        self.ep_domain = domain
        self.ep_average = CellAverage(domain.mesh)
        self.ep_cells = cell_geometry(domain.mesh)

    def fibre(self, f0):
        return f0

    def state(self, F, S, stress: bool):
        return F, S

    def update(self) -> None:
        pass

    def to_solid(self, ep_values: np.ndarray) -> np.ndarray:
        return ep_values

    def to_ep(self, solid_values: np.ndarray, out: np.ndarray) -> None:
        out[:] = solid_values


class NestedMeshes:
    """The EP on ``domain`` refined ``levels`` times; ``V`` the solid's P1 space,
    ``fibres`` the fibre field (:mod:`mefx.geometry.fibres`). Collective."""

    def __init__(self, domain: Domain, levels: int, fibres, V: dolfinx.fem.FunctionSpace):
        from mefx.geometry.nested import refine

        self.levels, self.fibres, self.V = levels, fibres, V
        self.nested = nested = refine(domain, levels)
        self.ep_domain = nested.fine
        fine = nested.fine.mesh
        self.V_ep = dolfinx.fem.functionspace(fine, ("Lagrange", 1))
        self.ep_average = CellAverage(fine)
        self.ep_cells = cell_geometry(fine)
        self._solid_average = CellAverage(domain.mesh)
        n_f, n_c = local_dofs(self.V_ep), local_dofs(V)
        # one row per fine dof, from the first fine cell holding it
        fine_dofs = self.V_ep.dofmap.list.reshape(-1)
        rows, first = np.unique(fine_dofs, return_index=True)
        if len(rows) != n_f:
            raise RuntimeError("nested meshes: a fine dof lies on no local fine cell")
        xi = nested.xi.reshape(-1, nested.xi.shape[-1])[first]
        weights = np.column_stack([1.0 - xi.sum(axis=1), xi])              # P1 at ξ
        cols = np.repeat(V.dofmap.list[nested.parent], nested.xi.shape[1], axis=0)[first]
        keep = weights != 0.0
        self.interpolation = scipy.sparse.csr_matrix(
            (weights[keep], (np.repeat(rows, keep.sum(axis=1)), cols[keep])), shape=(n_f, n_c))
        corner = (weights == 1.0).any(axis=1)
        self._inject = np.full(n_c, -1, dtype=np.int64)
        self._inject[cols[corner][weights[corner] == 1.0]] = rows[corner]
        found = self._inject >= 0
        if not found[: V.dofmap.index_map.size_local].all():
            raise RuntimeError("nested meshes: a vertex of the solid is no local EP vertex")
        self._found = np.flatnonzero(found)
        # coarse ghosts that no local fine vertex holds come from their owners
        self._ca = dolfinx.fem.Function(V, name="Ca_i")
        self._scatter = V.mesh.comm.allreduce(not found.all(), op=MPI.LOR)
        self._sources = self._inject[self._found]
        self._F = self._S = None

    def fibre(self, f0):
        """The EP mesh's own fibre direction (P2, unit where evaluated)."""
        from mefx.feedback import solid_fibres

        return solid_fibres(self.fibres, self.ep_domain.mesh)[0]

    def state(self, F, S, stress: bool):
        """DG0 tensors on the EP mesh standing for the solid's F and S (the reference
        state, I and 0, until :meth:`update`); S stays 0 where ``stress`` is off."""
        gdim = self.ep_domain.mesh.geometry.dim
        T = dolfinx.fem.functionspace(self.ep_domain.mesh, ("DG", 0, (gdim, gdim)))
        self.F_ep = dolfinx.fem.Function(T, name="F")
        self.S_ep = dolfinx.fem.Function(T, name="S")
        self._cell_dofs = T.dofmap.list[:, 0]
        self.F_ep.x.array.reshape(-1, gdim * gdim)[:] = np.eye(gdim).reshape(-1)
        self._F, self._S = F, (S if stress else None)
        return self.F_ep, self.S_ep

    def update(self) -> None:
        """F and S of the solid's current state onto the EP mesh (cell averages through
        the parent map)."""
        if self._F is None:
            return
        parent = self.nested.parent
        for name, expr, out in (("F", self._F, self.F_ep), ("S", self._S, self.S_ep)):
            if expr is None:
                continue
            coarse = self._solid_average(name, expr)
            values = out.x.array.reshape(-1, coarse[0].size)
            values[self._cell_dofs] = coarse[parent].reshape(len(parent), -1)

    def to_solid(self, ep_values: np.ndarray) -> np.ndarray:
        """Values at the solid's P1 nodes (owned and ghosts) of a P1 field of the EP
        (injection); the array is reused by the next call."""
        out = self._ca.x.array
        out[self._found] = ep_values[self._sources]
        if self._scatter:
            self._ca.x.scatter_forward()
        return out

    def to_ep(self, solid_values: np.ndarray, out: np.ndarray) -> None:
        """A P1 field of the solid at the EP's nodes (owned and ghosts)."""
        out[:] = self.interpolation @ solid_values


def beat_meshes(domain: Domain, levels: int, fibres, V) -> OneMesh | NestedMeshes:
    """:class:`OneMesh` for ``levels`` 0, else :class:`NestedMeshes`."""
    return OneMesh(domain) if levels == 0 else NestedMeshes(domain, levels, fibres, V)
