"""Node look-ups on a P1 space, collective over the ranks."""

from __future__ import annotations

import numpy as np
from mpi4py import MPI


def nearest_node(V: dolfinx.fem.FunctionSpace, point) -> tuple[int, int, np.ndarray]:
    """(owning rank, local dof index on that rank or -1 elsewhere, node coordinates).

    Among owned nodes only, so exactly one rank holds the probe.
    """
    comm = V.mesh.comm
    n_owned = V.dofmap.index_map.size_local
    p = np.asarray(point, dtype=float)
    k = min(len(p), V.mesh.geometry.dim)
    x, p = V.tabulate_dof_coordinates()[:n_owned, :k], p[:k]
    if n_owned:
        d2 = np.sum((x - p) ** 2, axis=1)
        i = int(np.argmin(d2))
        best = (float(d2[i]), comm.rank)
    else:
        i, best = -1, (np.inf, comm.rank)
    d_min, owner = comm.allreduce(best, op=MPI.MINLOC)
    coords = comm.bcast(x[i] if comm.rank == owner else None, root=owner)
    return owner, (i if comm.rank == owner else -1), np.asarray(coords)


def evaluate_at(f: dolfinx.fem.Function, points: np.ndarray) -> np.ndarray:
    """Values of ``f`` at arbitrary points (rows, mesh units), (n, value size): each from
    the lowest rank whose owned cells hold the point, NaN outside the mesh; the same on
    every rank (collective)."""
    import dolfinx

    mesh = f.function_space.mesh
    points = np.atleast_2d(np.asarray(points, dtype=float))
    x = np.zeros((len(points), 3))
    x[:, : points.shape[1]] = points
    tree = dolfinx.geometry.bb_tree(mesh, mesh.topology.dim)
    colliding = dolfinx.geometry.compute_colliding_cells(
        mesh, dolfinx.geometry.compute_collisions_points(tree, x), x)
    n_owned = mesh.topology.index_map(mesh.topology.dim).size_local
    size = int(np.prod(f.ufl_shape)) if f.ufl_shape else 1
    local = np.full((len(x), size), np.nan)
    for i in range(len(x)):
        cells = colliding.links(i)
        cells = cells[cells < n_owned]
        if len(cells):
            local[i] = np.asarray(f.eval(x[i : i + 1], cells[:1])).reshape(-1)[:size]
    found = np.array(mesh.comm.allgather(local))
    first = np.full((len(x), size), np.nan)
    for rank_values in found:
        take = np.isnan(first[:, 0]) & ~np.isnan(rank_values[:, 0])
        first[take] = rank_values[take]
    return first
