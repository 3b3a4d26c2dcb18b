"""Moving fields between the electrophysiology's mesh and the solid's.

The solid needs far fewer degrees of freedom than the wave front, so it may run on a
coarser mesh of the same domain. Fields then cross between the two meshes by dolfinx's
non-matching interpolation (each destination dof evaluates the source at its point; the
point-ownership data is computed once per pair of spaces and reused every step). On one
mesh a transfer is plain interpolation.
"""

from __future__ import annotations

import numpy as np

import dolfinx


class MeshTransfer:
    """``transfer(dst, src)``: dst ← src, on one mesh or across two."""

    def __init__(self, padding: float = 1e-10):
        self.padding = padding
        self._data: dict = {}

    def __call__(self, dst: dolfinx.fem.Function, src: dolfinx.fem.Function) -> dolfinx.fem.Function:
        V_to, V_from = dst.function_space, src.function_space
        if V_to.mesh is V_from.mesh:
            dst.interpolate(src)
            return dst
        key = (id(V_to), id(V_from))
        if key not in self._data:
            mesh = V_to.mesh
            imap = mesh.topology.index_map(mesh.topology.dim)
            cells = np.arange(imap.size_local + imap.num_ghosts, dtype=np.int32)
            self._data[key] = (V_to, V_from, cells, dolfinx.fem.create_interpolation_data(
                V_to, V_from, cells, padding=self.padding))
        _, _, cells, data = self._data[key]
        dst.interpolate_nonmatching(src, cells, data)
        dst.x.scatter_forward()
        return dst
