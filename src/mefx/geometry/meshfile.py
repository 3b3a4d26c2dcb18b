"""A mesh read from a file: gmsh ``.msh`` or XDMF with tags."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mpi4py import MPI

from mefx.geometry.domain import Domain, GeometryError

SUFFIXES = (".msh", ".xdmf")


def length_in_cm(unit: str) -> float:
    """How many cm one ``unit`` is ("mm" → 0.1); GeometryError if it is not a length."""
    import pint

    from mefx.tissue import _registry

    try:
        return float(_registry().Quantity(1.0, unit).to("cm").magnitude)
    except (pint.errors.UndefinedUnitError, pint.errors.DimensionalityError, ValueError,
            AttributeError, TypeError):
        raise GeometryError(f"unit {unit!r} is not a length (e.g. \"mm\", \"cm\", \"um\")") from None


@dataclass(frozen=True)
class MeshFile:
    """The mesh of ``path``, coordinates in ``unit`` (scaled to cm on reading).

    gmsh ``.msh``: the cells of the highest dimension form the mesh; every named physical
    group of cells or facets is a region of that name. XDMF: the grid ``mesh_name``, cell
    tags from the grid ``cell_tags`` and facet tags from ``facet_tags`` (each optional), and
    the regions ``cell_regions`` / ``facet_regions``: (name, tag value) pairs (XDMF carries
    no names)."""

    path: str
    unit: str = "cm"
    mesh_name: str = "mesh"
    cell_tags: str | None = None
    facet_tags: str | None = None
    cell_regions: tuple[tuple[str, int], ...] = ()
    facet_regions: tuple[tuple[str, int], ...] = ()

    def __post_init__(self):
        if Path(self.path).suffix not in SUFFIXES:
            raise GeometryError(f"{self.path}: a mesh file must be one of {', '.join(SUFFIXES)}")
        length_in_cm(self.unit)
        if Path(self.path).suffix == ".msh" and (self.cell_tags or self.facet_tags
                                                 or self.cell_regions or self.facet_regions):
            raise GeometryError(f"{self.path}: a .msh file names its regions itself "
                                "(physical groups): give no tags or regions")

    @property
    def name(self) -> str:
        return Path(self.path).name

    def domain(self, comm: MPI.Comm = MPI.COMM_WORLD) -> Domain:
        if not Path(self.path).is_file():
            raise GeometryError(f"{self.path}: no such mesh file")
        domain = self._read_msh(comm) if self.path.endswith(".msh") else self._read_xdmf(comm)
        domain.mesh.geometry.x[:] *= length_in_cm(self.unit)
        return domain

    def _read_msh(self, comm) -> Domain:
        import gmsh
        from dolfinx.io.gmsh import model_to_mesh

        dim, error = 0, None
        if comm.rank == 0:
            gmsh.initialize(interruptible=False)
            gmsh.option.setNumber("General.Terminal", 0)
            try:
                gmsh.merge(str(self.path))
                dim = gmsh.model.getDimension()
                if dim < 2:
                    error = f"{self.path}: no cells of dimension 2 or 3"
                elif not gmsh.model.getPhysicalGroups(dim):
                    error = (f"{self.path}: no physical group of dimension {dim}: dolfinx reads "
                             "only the cells of physical groups")
            except Exception as e:  # gmsh raises plain Exceptions
                error = f"{self.path}: cannot read as gmsh ({e})"
        dim, error = comm.bcast((dim, error), root=0)
        if error:
            if comm.rank == 0:
                gmsh.finalize()
            raise GeometryError(error)
        try:
            data = model_to_mesh(gmsh.model, comm, 0, gdim=dim)
        finally:
            if comm.rank == 0:
                gmsh.finalize()
        tdim = data.mesh.topology.dim
        tags, regions = {}, {}
        for d, t in ((tdim, data.cell_tags), (tdim - 1, data.facet_tags)):
            if t is not None:
                tags[d] = t
        for name, group in data.physical_groups.items():
            if group.dim in tags:
                regions[name] = (group.dim, (int(group.tag),))
        return Domain(data.mesh, self.name, tags, regions)

    def _read_xdmf(self, comm) -> Domain:
        from dolfinx.io import XDMFFile

        with XDMFFile(comm, str(self.path), "r") as f:
            try:
                mesh = f.read_mesh(name=self.mesh_name)
            except RuntimeError:
                raise GeometryError(f"{self.path}: no mesh grid {self.mesh_name!r} "
                                    "(mesh.mesh_name)") from None
            tdim = mesh.topology.dim
            mesh.topology.create_connectivity(tdim - 1, tdim)
            tags, regions = {}, {}
            for field, grid, d, named in (("cell_tags", self.cell_tags, tdim, self.cell_regions),
                                          ("facet_tags", self.facet_tags, tdim - 1,
                                           self.facet_regions)):
                if grid is None:
                    if named:
                        raise GeometryError(f"{self.path}: {field} names no grid for the regions "
                                            f"{', '.join(n for n, _ in named)}")
                    continue
                try:
                    tags[d] = f.read_meshtags(mesh, name=grid)
                except RuntimeError:
                    raise GeometryError(f"{self.path}: no tags grid {grid!r} (mesh.{field})") from None
                present = set(np.unique(np.concatenate(comm.allgather(tags[d].values))).tolist())
                for name, value in named:
                    if value not in present:
                        raise GeometryError(f"{self.path}: region {name!r}: no entity of {grid!r} "
                                            f"carries the value {value}")
                    regions[name] = (d, (int(value),))
        return Domain(mesh, self.name, tags, regions)
