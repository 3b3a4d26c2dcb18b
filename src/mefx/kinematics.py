"""Fields of a mechanical state that the electrophysiology and the output use.

- D (the pulled-back SAD tensor) as cell averages: what P1 diffusion sees of it exactly;
- the fibre stretch λ = abs(F f0) at the nodes (lumped L2 projection) for I_sac;
- J, σ, λ, the displacement and the smallest eigenvalue of d as P1 fields for output;
- ranges over the domain and over its interior (the middle 80 % of its bounding box in x
  and y), away from the clamped corners of the slab where the solution is singular (docs:
  reproduction, §Facts of the set-up).
"""

from __future__ import annotations

import numpy as np
import ufl
from mpi4py import MPI

import dolfinx

from mefx.diffusion import Definiteness, StressAssistedDiffusion, check_positive_definite, symmetric_eigenvalues
from mefx.solid import Solid
from mefx.projection import CellAverage, LumpedProjection

MPI_OPS = {np.min: MPI.MIN, np.max: MPI.MAX}
OUTPUT_NAMES = ("lambda", "J", "sigma_xx", "sigma_xy", "sigma_yy", "d_min_eigenvalue")


def cell_geometry(mesh: dolfinx.mesh.Mesh) -> tuple[np.ndarray, np.ndarray, int]:
    """Midpoints (local cells incl. ghosts, gdim) and areas (triangles) or volumes
    (tetrahedra) of a simplex mesh, and the number of owned cells; of a curved cell, those
    of the straight simplex through its vertices (its first d + 1 nodes)."""
    g = mesh.geometry
    d = mesh.topology.dim
    nodes = g.x[g.dofmaps[0][:, : d + 1]][:, :, :d]
    edges = nodes[:, 1:] - nodes[:, :1]
    sizes = np.abs(np.linalg.det(edges)) / (2.0 if d == 2 else 6.0)
    return nodes.mean(axis=1), sizes, mesh.topology.index_map(d).size_local


class MechanicalFields:
    def __init__(self, mech: Solid, V1: dolfinx.fem.FunctionSpace | None = None):
        self.mech = mech
        mesh = mech.mesh
        self.V1 = V1 or mech.V1
        self.cell_average = CellAverage(mesh)
        self.project = LumpedProjection(self.V1)
        self.midpoints, self.areas, self.n_owned_cells = cell_geometry(mesh)
        lo, hi = mech.domain.bounds()
        m = self.midpoints
        a, b = lo + 0.1 * (hi - lo), lo + 0.9 * (hi - lo)
        self.interior = ((m[:, 0] > a[0]) & (m[:, 0] < b[0]) & (m[:, 1] > a[1]) & (m[:, 1] < b[1]))
        self.functions = {name: dolfinx.fem.Function(self.V1, name=name) for name in OUTPUT_NAMES}
        Vvec = dolfinx.fem.functionspace(mesh, ("Lagrange", 1, (mesh.geometry.dim,)))
        self.displacement = dolfinx.fem.Function(Vvec, name="u")     # mefx.io.names
        self._cells = np.arange(len(self.midpoints), dtype=np.int32)

    # -- for the electrophysiology -------------------------------------------------
    def diffusion_cells(self, sad: StressAssistedDiffusion) -> np.ndarray:
        """Cell averages of the reference D, (local cells incl. ghosts, 2, 2)."""
        return self.cell_average(f"D-{sad}", sad.reference(self.mech.F, self.mech.S, self.mech.f0))

    def stretch(self, out: dolfinx.fem.Function) -> dolfinx.fem.Function:
        return self.project("lambda", self.mech.fibre_stretch, out)

    def definiteness(self, D_cells: np.ndarray) -> Definiteness:
        n = self.n_owned_cells
        return check_positive_definite(D_cells[:n], self.midpoints[:n], self.areas[:n],
                                       self.mech.mesh.comm)

    # -- for output and reports -------------------------------------------------
    def update_output(self, sad: StressAssistedDiffusion | None = None) -> dict:
        mech, f = self.mech, self.functions
        self.stretch(f["lambda"])
        self.project("J", mech.J, f["J"])
        s = mech.sigma
        for name, (i, j) in (("sigma_xx", (0, 0)), ("sigma_xy", (0, 1)), ("sigma_yy", (1, 1))):
            self.project(name, s[i, j], f[name])
        if sad is not None:
            sigma = np.empty((len(f["J"].x.array), 2, 2))
            sigma[:, 0, 0], sigma[:, 1, 1] = f["sigma_xx"].x.array, f["sigma_yy"].x.array
            sigma[:, 0, 1] = sigma[:, 1, 0] = f["sigma_xy"].x.array
            f["d_min_eigenvalue"].x.array[:] = symmetric_eigenvalues(sad.spatial_array(sigma))[:, 0]
        self.displacement.interpolate(mech.displacement_part())
        return f

    def ranges(self) -> dict:
        """J and λ (cell averages) over all cells and over the interior; max |φ| at the nodes (collective)."""
        comm = self.mech.mesh.comm
        n = self.n_owned_cells
        expr = ufl.as_vector([self.mech.J, self.mech.fibre_stretch])
        values = self.cell_average("J-lambda", expr)[:n]
        inner = self.interior[:n]

        def reduce(a, op):
            local = op(a) if len(a) else (np.inf if op is np.min else -np.inf)
            return comm.allreduce(float(local), op=MPI_OPS[op])

        disp = self.mech.displacement().x.array.reshape(-1, self.mech.mesh.geometry.dim)
        return {"J_min": reduce(values[:, 0], np.min), "J_max": reduce(values[:, 0], np.max),
                "lambda_max": reduce(values[:, 1], np.max),
                "lambda_min": reduce(values[:, 1], np.min),
                "interior": {"J_min": reduce(values[inner, 0], np.min),
                             "J_max": reduce(values[inner, 0], np.max),
                             "lambda_min": reduce(values[inner, 1], np.min),
                             "lambda_max": reduce(values[inner, 1], np.max)},
                "max_displacement_cm": reduce(np.linalg.norm(disp, axis=1), np.max)}

