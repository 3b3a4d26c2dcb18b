"""Moving a UFL expression of the mechanical state onto what the electrophysiology uses.

- ``CellAverage``: (1/vol T) ∫_T e dX per local cell with a degree-2 rule. For P1 diffusion
  a cell's stiffness depends on D only through this average, so a DG0 D of cell averages
  assembles exactly the operator of D written as a UFL expression at quadrature degree 2.
- ``LumpedProjection``: nodal values e_i = ∫ e φ_i dX / ∫ φ_i dX (the L2 projection onto P1
  with a lumped mass): an area-weighted average of e around node i, independent of the
  partition (the fibre stretch λ at the nodes for I_sac, and output fields).
"""

from __future__ import annotations

import basix
import numpy as np
import ufl
from petsc4py import PETSc

import dolfinx
import dolfinx.fem.petsc


class CellAverage:
    def __init__(self, mesh: dolfinx.mesh.Mesh, degree: int = 2):
        self.mesh = mesh
        points, weights = basix.make_quadrature(mesh.basix_cell(), degree)
        self.points, self.weights = points, weights / weights.sum()
        tdim = mesh.topology.dim
        imap = mesh.topology.index_map(tdim)
        self.cells = np.arange(imap.size_local + imap.num_ghosts, dtype=np.int32)
        self._compiled: dict[str, dolfinx.fem.Expression] = {}

    def __call__(self, name: str, expr) -> np.ndarray:
        """Averages of ``expr`` on every local cell (owned, then ghosts): (cells, *shape)."""
        e = self._compiled.get(name)
        if e is None:
            e = self._compiled[name] = dolfinx.fem.Expression(expr, self.points)
        shape = ufl.shape(expr)
        values = e.eval(self.mesh, self.cells).reshape(len(self.cells), len(self.weights), -1)
        return np.einsum("q,cqk->ck", self.weights, values).reshape(len(self.cells), *shape)


class LumpedProjection:
    """Onto a P1 space, scalar or with components (each component projected alike)."""

    def __init__(self, V: dolfinx.fem.FunctionSpace, quadrature_degree: int = 2):
        self.V = V
        self._dx = ufl.dx(metadata={"quadrature_degree": quadrature_degree})
        phi = ufl.TestFunction(V)
        shape = V.value_shape
        ones = ufl.as_tensor(np.ones(shape).tolist()) if shape else 1.0
        # the same quadrature as the projection's: on curved cells det J is not constant, and
        # two rules would make the projection of 1 differ from 1
        lumped = dolfinx.fem.petsc.assemble_vector(dolfinx.fem.form(ufl.inner(ones, phi)
                                                                    * self._dx))
        lumped.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        self._inv_mass = 1.0 / lumped.array_r.copy()
        lumped.destroy()
        self._forms: dict[str, tuple] = {}

    def cells(self, f: dolfinx.fem.Function, out: dolfinx.fem.Function) -> dolfinx.fem.Function:
        """Project a scalar DG0 ``f`` into ``out``: the same numbers as ``self(name, f, out)``
        to round-off, by one product with ∫ ψ_c φ_i dX assembled once per DG0 space (an
        output field every frame, without assembling a vector each time)."""
        key = ("cells", id(f.function_space))
        entry = self._forms.get(key)
        if entry is None:
            form = dolfinx.fem.form(ufl.TrialFunction(f.function_space)
                                    * ufl.TestFunction(self.V) * self._dx)
            A = dolfinx.fem.petsc.assemble_matrix(form)
            A.assemble()
            entry = self._forms[key] = (A, dolfinx.fem.petsc.create_vector(self.V))
        A, b = entry
        A.mult(f.x.petsc_vec, b)
        n = len(self._inv_mass)
        out.x.array[:n] = b.array_r * self._inv_mass
        out.x.scatter_forward()
        return out

    def __call__(self, name: str, expr, out: dolfinx.fem.Function) -> dolfinx.fem.Function:
        """Project ``expr`` (of V's value shape) into ``out`` (a function on V), ghosts updated."""
        entry = self._forms.get(name)
        if entry is None:
            form = dolfinx.fem.form(ufl.inner(expr, ufl.TestFunction(self.V)) * self._dx)
            entry = self._forms[name] = (form, dolfinx.fem.petsc.create_vector(self.V))
        form, b = entry
        with b.localForm() as local:
            local.set(0.0)
        dolfinx.fem.petsc.assemble_vector(b, form)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        n = len(self._inv_mass)
        out.x.array[:n] = b.array_r * self._inv_mass
        out.x.scatter_forward()
        return out
