"""The lumped L2 projection onto P1 (mefx.projection.LumpedProjection): a DG0 field by the
matrix assembled once (``cells``, the output path) against the vector assembled from the
same field as a UFL coefficient (``__call__``), and a constant against itself."""

import numpy as np
from mpi4py import MPI

import dolfinx

from mefx.projection import LumpedProjection


def test_a_cell_field_projects_by_the_matrix_as_by_assembly():
    mesh = dolfinx.mesh.create_unit_square(MPI.COMM_WORLD, 9, 7)
    V = dolfinx.fem.functionspace(mesh, ("Lagrange", 1))
    W = dolfinx.fem.functionspace(mesh, ("DG", 0))
    f = dolfinx.fem.Function(W)
    x = W.tabulate_dof_coordinates()
    f.x.array[:] = np.sin(3 * x[:, 0]) + x[:, 1] ** 2          # owned and ghosts alike
    project = LumpedProjection(V)
    by_form = project("f", f, dolfinx.fem.Function(V)).x.array.copy()
    by_matrix = project.cells(f, dolfinx.fem.Function(V)).x.array
    assert np.abs(by_form - by_matrix).max() < 1e-14
    assert np.ptp(by_form) > 0.5                                  # not a trivial field
    f.x.array[:] = 2.5
    assert np.abs(project.cells(f, dolfinx.fem.Function(V)).x.array - 2.5).max() < 1e-14
