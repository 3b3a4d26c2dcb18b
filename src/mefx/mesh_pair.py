"""How the electrophysiology's mesh and the solid's relate: one object per run, used by the
coupling that moves fields between them (:class:`MeshPair`).

- :class:`SameMesh`: the EP on the solid's mesh; every move is the identity (on one mesh
  a :class:`~mefx.transfer.MeshTransfer` is plain interpolation).
- :class:`CoarsenedSlab`: the solid on the EP's slab (2D or 3D) with k times fewer
  squares per side (``solid_coarsening`` of the slab's mechanics); fields cross by
  evaluating the source at the destination's dof points, a matrix built once
  (:mod:`mefx.transfer`).
- :class:`NestedMeshes`: the EP on the solid's mesh refined ``levels`` times
  (:func:`mefx.geometry.nested.refine`, the ventricle's ``ep.refinement``); fields cross
  exactly through the parent map and each fine vertex's reference coordinates ξ in its
  parent cell, no point search:

  - EP P1 → the solid's P1 nodes (Ca_i, where Land runs): every coarse vertex is a fine
    vertex (ξ a corner of the parent), so the move is injection, c(X_j) = f(X_j);
  - the solid's P1 → EP P1 (λ, the displacement): f(x_i) = Σ_j φ_j(ξ_i) c_j, the coarse
    field evaluated at the fine vertices, exact (a P1 field of the coarse mesh is one of
    the fine mesh);
  - the solid's state in D: F and the second Piola–Kirchhoff stress S as their coarse
    cell averages (:class:`mefx.projection.CellAverage`), each fine cell taking its
    parent's, as DG0 tensors the monodomain's D is written with; the fibres in D are the
    EP mesh's own (:func:`mefx.feedback.solid_fibres` on the fine mesh). D's coarse cell
    averages themselves are not what the EP gets: a coarse cell spans most of the wall,
    through which the helix turns by 120°, and the average of f0 ⊗ f0 over it loses most
    of the anisotropy; F and S vary on the solid's scale, the fibres on the EP's.

  :class:`~mefx.transfer.MeshTransfer` (point location) is not used there: its matrix
  needs a straight source mesh, and the ventricle's cells are curved (its fallback,
  dolfinx's non-matching interpolation, pulls every point back on every call); on a
  straight ventricle it gives the same numbers (tests/test_beat_meshes.py).

Every pair answers ``relation`` (:data:`RELATIONS`), ``ep_domain``, ``solid_domain``,
``V_solid`` (the solid's P1 space), ``to_solid(ep_values)`` and ``to_ep(solid_values,
out)`` on P1 nodal arrays (owned and ghost nodes), ``move(dst, src)`` on P1 Functions of
either mesh (any block size: the displacement too) and ``close()``.
"""

from __future__ import annotations

from dataclasses import replace
from functools import cached_property
from typing import Protocol

import numpy as np
import scipy.sparse
from mpi4py import MPI

import dolfinx

from mefx.geometry.domain import Domain

RELATIONS = ("same", "coarsened", "nested")
"""What :attr:`MeshPair.relation` says: the solid on the EP's mesh, on a coarser mesh of
the same slab, or on the mesh the EP's is a refinement of."""


class MeshPair(Protocol):
    """How the EP's mesh and the solid's relate (module docstring)."""

    relation: str
    ep_domain: Domain
    solid_domain: Domain

    def to_solid(self, ep_values: np.ndarray) -> np.ndarray: ...

    def to_ep(self, solid_values: np.ndarray, out: np.ndarray) -> None: ...

    def move(self, dst: dolfinx.fem.Function, src: dolfinx.fem.Function) -> dolfinx.fem.Function: ...

    def close(self) -> None: ...


class SameMesh:
    """The EP on the solid's mesh (``V`` its P1 space, built here when not given): every
    move is the identity."""

    relation = "same"
    levels = 0
    coarsening = 1

    def __init__(self, domain: Domain, V: dolfinx.fem.FunctionSpace | None = None):
        from mefx.transfer import MeshTransfer

        self.ep_domain = self.solid_domain = domain
        self.V_solid = V if V is not None else \
            dolfinx.fem.functionspace(domain.mesh, ("Lagrange", 1))
        self._transfer = MeshTransfer()

    @cached_property
    def ep_average(self):
        """Cell averages on the EP's mesh (:class:`mefx.projection.CellAverage`)."""
        from mefx.projection import CellAverage

        return CellAverage(self.ep_domain.mesh)

    @cached_property
    def ep_cells(self):
        """The EP's cells' midpoints, sizes and owned count (:func:`mefx.kinematics.cell_geometry`)."""
        from mefx.kinematics import cell_geometry

        return cell_geometry(self.ep_domain.mesh)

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

    def move(self, dst, src):
        """dst ← src (interpolation on the one mesh; nothing where they are one Function)."""
        return dst if dst is src else self._transfer(dst, src)

    def close(self) -> None:
        self._transfer.close()


class CoarsenedSlab:
    """The solid on ``geometry`` (a :class:`~mefx.geometry.Slab` or
    :class:`~mefx.geometry.Block`, the EP's ``ep_domain``) with ``k`` times fewer squares
    per side (through a box's thickness as far as it has cubes); fields cross by point
    evaluation, each pair of spaces' matrix built once (:class:`mefx.transfer.MeshTransfer`).
    Collective."""

    relation = "coarsened"
    levels = 0

    def __init__(self, geometry, ep_domain: Domain, k: int):
        from mefx.geometry import Block, Slab
        from mefx.transfer import MeshTransfer

        if not isinstance(geometry, (Slab, Block)):
            raise ValueError("solid_coarsening needs a slab or a box (the solid's mesh is "
                             f"the same one with fewer cells), not a {type(geometry).__name__}")
        if geometry.nx % k or geometry.ny % k:
            raise ValueError(f"solid_coarsening {k} must divide the slab's {geometry.nx} × "
                             f"{geometry.ny} squares")
        coarse = replace(geometry, nx=geometry.nx // k, ny=geometry.ny // k)
        if ep_domain.mesh.geometry.dim == 3:
            coarse = replace(coarse, nz=max(1, geometry.nz // k))
        self.coarsening, self.ep_domain = k, ep_domain
        self.solid_domain = coarse.domain(ep_domain.mesh.comm)
        self.V_solid = dolfinx.fem.functionspace(self.solid_domain.mesh, ("Lagrange", 1))
        self._transfer = MeshTransfer()
        self._scratch = None

    def move(self, dst, src):
        """dst ← src, across the two meshes or on one."""
        return self._transfer(dst, src)

    def _functions(self):
        if self._scratch is None:
            V_ep = dolfinx.fem.functionspace(self.ep_domain.mesh, ("Lagrange", 1))
            self._scratch = (dolfinx.fem.Function(V_ep), dolfinx.fem.Function(self.V_solid))
        return self._scratch

    def to_solid(self, ep_values: np.ndarray) -> np.ndarray:
        """A P1 field of the EP at the solid's nodes (the array is reused by the next call)."""
        ep, solid = self._functions()
        ep.x.array[:] = ep_values
        return self.move(solid, ep).x.array

    def to_ep(self, solid_values: np.ndarray, out: np.ndarray) -> None:
        ep, solid = self._functions()
        solid.x.array[:] = solid_values
        out[:] = self.move(ep, solid).x.array

    def close(self) -> None:
        self._transfer.close()


class NestedMeshes:
    """The EP on ``domain`` refined ``levels`` times; ``V`` the solid's P1 space,
    ``fibres`` the fibre field (:mod:`mefx.geometry.fibres`). Collective."""

    relation = "nested"
    coarsening = 1

    def __init__(self, domain: Domain, levels: int, fibres, V: dolfinx.fem.FunctionSpace):
        from mefx.geometry.nested import refine
        from mefx.io.checkpoint import local_dofs
        from mefx.kinematics import cell_geometry
        from mefx.projection import CellAverage

        self.levels, self.fibres, self.V = levels, fibres, V
        self.solid_domain, self.V_solid = domain, V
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

    def move(self, dst, src):
        """dst ← src between the solid's P1 fields and the EP's (any block size: each
        component by :meth:`to_ep` or :meth:`to_solid`)."""
        to_ep = src.function_space.mesh is self.V_solid.mesh
        if to_ep == (dst.function_space.mesh is self.V_solid.mesh):
            raise ValueError("NestedMeshes.move: one field on each mesh, got both on the "
                             + ("solid's" if to_ep else "EP's"))
        bs = src.function_space.dofmap.index_map_bs
        a, out = src.x.array.reshape(-1, bs), dst.x.array.reshape(-1, bs)
        column = np.empty(len(out))
        for k in range(bs):
            if to_ep:
                self.to_ep(np.ascontiguousarray(a[:, k]), column)
                out[:, k] = column
            else:
                out[:, k] = self.to_solid(np.ascontiguousarray(a[:, k]))
        return dst

    def close(self) -> None:
        pass


def slab_pair(geometry, domain: Domain, k: int, V: dolfinx.fem.FunctionSpace | None = None):
    """The slab's mechanics: :class:`SameMesh` for ``k`` (``solid_coarsening``) 1, else
    :class:`CoarsenedSlab`."""
    return SameMesh(domain, V) if k == 1 else CoarsenedSlab(geometry, domain, k)


def nested_pair(domain: Domain, levels: int, fibres, V) -> SameMesh | NestedMeshes:
    """The ventricle's: :class:`SameMesh` for ``levels`` (``ep.refinement``) 0, else
    :class:`NestedMeshes`."""
    return SameMesh(domain, V) if levels == 0 else NestedMeshes(domain, levels, fibres, V)
