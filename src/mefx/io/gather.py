"""Gather P1 fields to rank 0 in dolfinx's global numbering (owned dofs, rank order)."""

from __future__ import annotations

import numpy as np

import dolfinx


class P1Gatherer:
    """Coordinates and triangles of a P1 space on rank 0, and a ``gather`` for values.

    On rank 0 ``coords`` is (N, gdim) and ``cells`` (ncells, gdim + 1) in global dof numbering; on
    other ranks both are None. Global dof = local-range offset + local index, so rank-order
    concatenation of owned values is already in global order.
    """

    def __init__(self, V: dolfinx.fem.FunctionSpace):
        self.comm = V.mesh.comm
        imap = V.dofmap.index_map
        self.n_owned = imap.size_local
        x = V.tabulate_dof_coordinates()[: self.n_owned, : V.mesh.geometry.dim]
        self.coords = self._stack(x)
        n_cells = V.mesh.topology.index_map(V.mesh.topology.dim).size_local
        local = V.dofmap.list[:n_cells]
        glob = imap.local_to_global(local.reshape(-1).astype(np.int32)).reshape(local.shape)
        self.cells = self._stack(glob)

    @property
    def is_root(self) -> bool:
        return self.comm.rank == 0

    def _stack(self, a: np.ndarray):
        parts = self.comm.gather(np.ascontiguousarray(a), root=0)
        return np.concatenate(parts) if self.comm.rank == 0 else None

    def gather(self, values: np.ndarray):
        """Owned part of a local nodal array → full global array on rank 0 (None elsewhere)."""
        return self._stack(values[: self.n_owned])
