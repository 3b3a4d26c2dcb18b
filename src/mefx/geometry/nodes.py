"""Node look-ups on a P1 space, collective over the ranks."""

from __future__ import annotations

import numpy as np
from mpi4py import MPI

import dolfinx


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
