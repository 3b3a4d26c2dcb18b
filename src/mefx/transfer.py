"""Moving fields between the electrophysiology's mesh and the solid's.

The solid needs far fewer degrees of freedom than the wave front, so it may run on a
coarser mesh of the same domain. Fields then cross between the two meshes by evaluating
the source at the destination's dof points. dolfinx finds, once per pair of spaces, which
rank and cell hold each point (``determine_point_ownership``); from that the evaluation is
a sparse matrix, M_ij = φ_j(x_i), assembled once, so every later transfer is one parallel
matrix–vector product. ``interpolate_nonmatching`` does the same evaluation but repeats the
pull-back of every point on every call (45 ms for a 201² P1 field here, against < 1 ms).
It stays the path for what the matrix does not cover: a non-affine or non-simplex
geometry, or elements that are not Lagrange (point evaluation) or need dof
transformations. On one mesh a transfer is plain interpolation.
"""

from __future__ import annotations

import basix
import numpy as np
from petsc4py import PETSc

import dolfinx
import dolfinx.geometry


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
            if evaluation_matrix_applies(V_to, V_from):
                self._data[key] = (V_to, V_from, evaluation_matrix(V_to, V_from, self.padding))
            else:
                mesh = V_to.mesh
                imap = mesh.topology.index_map(mesh.topology.dim)
                cells = np.arange(imap.size_local + imap.num_ghosts, dtype=np.int32)
                self._data[key] = (V_to, V_from, (cells, dolfinx.fem.create_interpolation_data(
                    V_to, V_from, cells, padding=self.padding)))
        operator = self._data[key][2]
        if isinstance(operator, PETSc.Mat):
            operator.mult(src.x.petsc_vec, dst.x.petsc_vec)
        else:
            dst.interpolate_nonmatching(src, *operator)
        dst.x.scatter_forward()
        return dst

    def close(self) -> None:
        for _, _, operator in self._data.values():
            if isinstance(operator, PETSc.Mat):
                operator.destroy()
        self._data.clear()


def _lagrange(V: dolfinx.fem.FunctionSpace):
    return V.ufl_element().basix_element


def evaluation_matrix_applies(V_to: dolfinx.fem.FunctionSpace, V_from: dolfinx.fem.FunctionSpace) -> bool:
    geometry = V_from.mesh.geometry
    simplex = V_from.mesh.basix_cell() in (basix.CellType.interval, basix.CellType.triangle,
                                            basix.CellType.tetrahedron)
    return (simplex and geometry.cmaps[0].degree == 1 and geometry.dofmaps[0].shape[1] ==
            V_from.mesh.topology.dim + 1
            and all(_lagrange(V).family == basix.ElementFamily.P for V in (V_to, V_from))
            and not V_from.element.needs_dof_transformations
            and V_to.dofmap.index_map_bs == V_from.dofmap.index_map_bs)


def evaluation_matrix(V_to: dolfinx.fem.FunctionSpace, V_from: dolfinx.fem.FunctionSpace,
                      padding: float) -> PETSc.Mat:
    """M with (M u)_i = u(x_i) at V_to's owned dof points x_i, for u in V_from (parallel
    AIJ laid out like the two spaces' PETSc vectors; block size bs acts per component)."""
    comm = V_to.mesh.comm
    bs = V_to.dofmap.index_map_bs
    imap_to, imap_from = V_to.dofmap.index_map, V_from.dofmap.index_map
    n_to = imap_to.size_local
    points = np.ascontiguousarray(V_to.tabulate_dof_coordinates()[:n_to])
    rows = np.arange(*imap_to.local_range, dtype=np.int64)
    src = V_from.mesh
    ownership = dolfinx.geometry.determine_point_ownership(src, points, padding)
    owner = np.asarray(ownership.src_owner)
    lost = int(comm.allreduce(int((owner < 0).sum())))
    if lost:
        raise ValueError(f"{lost} dof point(s) of the destination mesh lie outside the source "
                         "mesh: the two meshes do not cover the same domain")
    # the points a rank evaluates arrive grouped by sending rank, each sender's in its order
    sent = comm.alltoall([(rows[owner == r], points[owner == r]) for r in range(comm.size)])
    my_rows = np.concatenate([r for r, _ in sent])
    expected = np.concatenate([p for _, p in sent]).reshape(-1, 3)
    x = np.asarray(ownership._cpp_object.dest_points).reshape(-1, 3)
    cells = np.asarray(ownership._cpp_object.dest_cells, dtype=np.int32)
    if not np.allclose(x, expected, rtol=0.0, atol=1e-12 * max(1.0, np.abs(expected).max(initial=1.0))):
        raise RuntimeError("point ownership returned the points in an unexpected order")

    tdim, gdim = src.topology.dim, src.geometry.dim
    nodes = src.geometry.x[src.geometry.dofmaps[0][cells]][:, :, :gdim]   # (points, tdim+1, gdim)
    jacobian = np.transpose(nodes[:, 1:] - nodes[:, :1], (0, 2, 1))       # (points, gdim, tdim)
    offset = (x[:, :gdim] - nodes[:, 0])[..., None]
    if gdim == tdim:
        X = np.linalg.solve(jacobian, offset)[..., 0] if len(x) else np.empty((0, tdim))
    else:                                               # a manifold: least squares in-plane
        X = np.linalg.pinv(jacobian) @ offset if len(x) else np.empty((0, tdim, 1))
        X = X[..., 0]
    weights = _lagrange(V_from).tabulate(0, X)[0, :, :, 0]                # (points, cell dofs)
    cols = imap_from.local_to_global(
        V_from.dofmap.list[cells].reshape(-1).astype(np.int32)).reshape(weights.shape)

    I = (bs * np.repeat(my_rows, weights.shape[1])[:, None] + np.arange(bs)).reshape(-1)
    J = (bs * cols.reshape(-1)[:, None] + np.arange(bs)).reshape(-1)
    V = np.repeat(weights.reshape(-1), bs)
    M = PETSc.Mat().create(comm)
    M.setSizes(((bs * n_to, bs * imap_to.size_global),
                (bs * imap_from.size_local, bs * imap_from.size_global)))
    M.setType(PETSc.Mat.Type.AIJ)
    M.setPreallocationCOO(I.astype(PETSc.IntType), J.astype(PETSc.IntType))
    M.setValuesCOO(V.astype(PETSc.ScalarType), addv=PETSc.InsertMode.INSERT_VALUES)
    M.assemble()
    return M
