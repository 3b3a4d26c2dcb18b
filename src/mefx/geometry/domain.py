"""What a geometry builds: the mesh in cm, its tags and the names of its regions.

dolfinx is imported where a mesh is used, so that a geometry's description (and a scenario
that names one) is read and checked without it."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mefx.errors import GeometryError


@dataclass(frozen=True)
class Domain:
    """``tags``: dimension → MeshTags (cells: tdim, facets: tdim − 1); ``regions``: name →
    (dimension, tag values) — a region is the union of the entities carrying those values
    (a gmsh physical group, a named boundary of a box, a value of an XDMF tag)."""

    mesh: dolfinx.mesh.Mesh
    source: str
    tags: dict[int, dolfinx.mesh.MeshTags] = field(default_factory=dict)
    regions: dict[str, tuple[int, tuple[int, ...]]] = field(default_factory=dict)

    @property
    def gdim(self) -> int:
        return self.mesh.geometry.dim

    def region(self, name: str) -> tuple[int, np.ndarray]:
        """(dimension, local entity indices) of a named region."""
        if name not in self.regions:
            have = ", ".join(sorted(self.regions)) or "none"
            raise GeometryError(f"no region {name!r} in {self.source}; its regions: {have}")
        dim, values = self.regions[name]
        tags = self.tags[dim]
        return dim, tags.indices[np.isin(tags.values, values)]

    def region_dofs(self, V: dolfinx.fem.FunctionSpace, name: str) -> np.ndarray:
        """Local (owned and ghost) P1 dofs on the closure of a region."""
        import dolfinx

        dim, entities = self.region(name)
        return dolfinx.fem.locate_dofs_topological(V, dim, entities)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The bounding box of the mesh (cm), over all ranks."""
        from mpi4py import MPI

        x = self.mesh.geometry.x[:, : self.gdim]
        lo = x.min(axis=0) if len(x) else np.full(self.gdim, np.inf)
        hi = x.max(axis=0) if len(x) else np.full(self.gdim, -np.inf)
        comm = self.mesh.comm
        comm.Allreduce(MPI.IN_PLACE, lo, op=MPI.MIN)
        comm.Allreduce(MPI.IN_PLACE, hi, op=MPI.MAX)
        return lo, hi

    def h_min(self) -> float:
        """The shortest cell edge (cm), over all ranks."""
        from mpi4py import MPI

        tdim = self.mesh.topology.dim
        n = self.mesh.topology.index_map(tdim).size_local
        h = self.mesh.h(tdim, np.arange(n, dtype=np.int32)) if n else np.array([np.inf])
        return self.mesh.comm.allreduce(float(h.min()), op=MPI.MIN)


def boundary_tags(mesh: dolfinx.mesh.Mesh, planes: dict[str, tuple[int, float]]
                  ) -> tuple[dolfinx.mesh.MeshTags, dict[str, tuple[int, tuple[int, ...]]]]:
    """Facet tags of the boundary planes x_axis = value, named; tag values 1, 2, … in order."""
    import dolfinx

    fdim = mesh.topology.dim - 1
    mesh.topology.create_connectivity(fdim, mesh.topology.dim)
    indices, values, regions = [], [], {}
    for k, (name, (axis, at)) in enumerate(planes.items(), start=1):
        facets = dolfinx.mesh.locate_entities_boundary(
            mesh, fdim, lambda x, a=axis, v=at: np.isclose(x[a], v, rtol=0, atol=1e-9 * max(1, abs(v))))
        indices.append(facets)
        values.append(np.full(len(facets), k, dtype=np.int32))
        regions[name] = (fdim, (k,))
    # a facet on two planes (none for a box: they meet only in edges) would keep the first
    idx = np.concatenate(indices)
    order = np.argsort(idx, kind="stable")
    idx, vals = idx[order], np.concatenate(values)[order]
    idx, first = np.unique(idx, return_index=True)
    return dolfinx.mesh.meshtags(mesh, fdim, idx.astype(np.int32), vals[first]), regions
