"""Shapes generated with gmsh (its OpenCASCADE kernel), read by dolfinx's gmsh reader."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from mpi4py import MPI

from mefx.checks import finite, integer, is_real, positive
from mefx.geometry.domain import Domain, GeometryError


def semi_axes(owner: str, field: str, value) -> None:
    """Two positive finite semi-axes (short, long) of an ellipsoid."""
    if not (isinstance(value, (tuple, list)) and len(value) == 2
            and all(is_real(a) and np.isfinite(a) and a > 0 for a in value)):
        raise GeometryError(f"{owner}.{field} must be two positive semi-axes (short, long) "
                            f"(got {value!r})")


def mesh_solid(comm: MPI.Comm, h: float, order: int, name: str) -> Domain:
    """Mesh the gmsh model rank 0 has built (its physical groups become the regions) with
    tetrahedra of size h to h/2 and geometry of ``order``, and finalise gmsh."""
    import gmsh
    from dolfinx.io.gmsh import model_to_mesh

    if comm.rank == 0:
        gmsh.option.setNumber("Mesh.MeshSizeMax", h)
        gmsh.option.setNumber("Mesh.MeshSizeMin", 0.5 * h)
        gmsh.option.setNumber("Mesh.Optimize", 1)
        gmsh.model.mesh.generate(3)
        if order > 1:
            gmsh.model.mesh.setOrder(order)
    try:
        data = model_to_mesh(gmsh.model, comm, 0, gdim=3)
    finally:
        if comm.rank == 0:
            gmsh.finalize()
    regions = {n: (g.dim, (int(g.tag),)) for n, g in data.physical_groups.items()}
    return Domain(data.mesh, name, {3: data.cell_tags, 2: data.facet_tags}, regions)


@dataclass(frozen=True)
class TruncatedEllipsoid:
    """The ventricle of Land et al. 2015: the shell between the ellipsoids
    x = (r_s sin u cos v, r_s sin u sin v, r_l cos u) with (r_s, r_l) = ``endo`` and ``epi``,
    cut by the base plane z = ``base_z``; tetrahedra of size ``h`` (mesh units, mm for the
    benchmark). Regions: base, endo, epi (facets) and wall (cells).

    ``base_z_epi`` (None: ``base_z``) puts the base's epicardial rim at another height:
    the base is then the cone through the endocardial rim (at z = ``base_z``) and the
    epicardial one (the elastodynamics benchmark's, whose rims sit at cos u = 5/17 and
    5/20 of each ellipsoid's long semi-axis)."""

    endo: tuple[float, float] = (7.0, 17.0)
    epi: tuple[float, float] = (10.0, 20.0)
    base_z: float = 5.0
    h: float = 2.0
    order: int = 1
    base_z_epi: float | None = None

    def __post_init__(self):
        semi_axes("TruncatedEllipsoid", "endo", self.endo)
        semi_axes("TruncatedEllipsoid", "epi", self.epi)
        # a wall thicker than nothing at the equator and at the apex
        if not (self.epi[0] > self.endo[0] and self.epi[1] > self.endo[1]):
            raise GeometryError(f"TruncatedEllipsoid.epi {tuple(self.epi)} must enclose endo "
                                f"{tuple(self.endo)}: both semi-axes larger")
        finite("TruncatedEllipsoid", "base_z", self.base_z, GeometryError)
        if not -self.endo[1] < self.base_z < self.epi[1]:
            raise GeometryError(f"TruncatedEllipsoid.base_z must cut the ellipsoids, between "
                                f"{-self.endo[1]:g} and {self.epi[1]:g} (got {self.base_z!r})")
        if self.base_z_epi is not None:
            finite("TruncatedEllipsoid", "base_z_epi", self.base_z_epi, GeometryError)
            if not -self.epi[1] < self.base_z_epi < self.epi[1]:
                raise GeometryError(f"TruncatedEllipsoid.base_z_epi must cut the epicardium, "
                                    f"between {-self.epi[1]:g} and {self.epi[1]:g} "
                                    f"(got {self.base_z_epi!r})")
            if not self._rims()[1] > self._rims()[0]:
                raise GeometryError("TruncatedEllipsoid.base_z_epi: the base's epicardial rim "
                                    "must lie outside its endocardial one")
        positive("TruncatedEllipsoid", "h", self.h, GeometryError)
        integer("TruncatedEllipsoid", "order", self.order, 1, GeometryError)

    @property
    def name(self) -> str:
        return f"truncated ellipsoid, h = {self.h:g}"

    def domain(self, comm: MPI.Comm = MPI.COMM_WORLD) -> Domain:
        import gmsh

        if comm.rank == 0:
            gmsh.initialize(interruptible=False)
            gmsh.option.setNumber("General.Terminal", 0)
            gmsh.model.add("ellipsoid")
            occ = gmsh.model.occ
            shells = []
            for rs, rl in (self.epi, self.endo):
                s = occ.addSphere(0, 0, 0, 1.0)
                occ.dilate([(3, s)], 0, 0, 0, rs, rs, rl)
                shells.append(s)
            wall, _ = occ.cut([(3, shells[0])], [(3, shells[1])])
            big = 2 * max(self.epi)
            wall = self._cut_base(occ, wall, big)
            occ.synchronize()
            surfaces = {"base": [], "endo": [], "epi": []}
            curved = []
            rise = abs(self._rim_heights()[1] - self.base_z)      # the base's own extent in z
            for _, tag in gmsh.model.getBoundary(wall, oriented=False):
                z0, z1 = gmsh.model.getBoundingBox(2, tag)[2::3]
                if abs(z1 - z0) < rise + 1e-3 * self.epi[1]:  # OCC pads its boxes a little
                    surfaces["base"].append(tag)
                else:
                    curved.append((occ.getMass(2, tag), tag))
            curved.sort()                                    # the endocardium is the smaller
            surfaces["endo"].append(curved[0][1])
            surfaces["epi"] += [t for _, t in curved[1:]]
            gmsh.model.addPhysicalGroup(3, [t for _, t in wall], 1, name="wall")
            for k, (name, tags) in enumerate(surfaces.items(), start=1):
                gmsh.model.addPhysicalGroup(2, tags, k, name=name)
        return mesh_solid(comm, self.h, self.order, self.name)

    def _rim_heights(self) -> tuple[float, float]:
        return self.base_z, self.base_z if self.base_z_epi is None else self.base_z_epi

    def _rims(self) -> tuple[float, float]:
        """The radii of the base's endocardial and epicardial rims."""
        return tuple(rs * np.sqrt(max(0.0, 1 - (z / rl) ** 2))
                     for (rs, rl), z in zip((self.endo, self.epi), self._rim_heights()))

    def _cut_base(self, occ, wall, big: float):
        """The wall below the base: a plane, or the cone through both rims (the solid
        cone kept where it narrows upwards, removed where it widens)."""
        (ze, zp), (re, rp) = self._rim_heights(), self._rims()
        if ze == zp:
            box = occ.addBox(-big, -big, ze, 2 * big, 2 * big, big)
            return occ.cut(wall, [(3, box)])[0]
        slope = (zp - ze) / (rp - re)                   # dz/dρ along the base
        z_axis = ze - slope * re                        # where the cone meets the axis
        if slope < 0:                                   # keep {z < z_axis + slope ρ}
            low = -2 * big
            cone = occ.addCone(0, 0, low, 0, 0, z_axis - low, (z_axis - low) / -slope, 0)
            return occ.intersect(wall, [(3, cone)])[0]
        high = 2 * big                                  # remove {z > z_axis + slope ρ}
        cone = occ.addCone(0, 0, z_axis, 0, 0, high - z_axis, 0, (high - z_axis) / slope)
        return occ.cut(wall, [(3, cone)])[0]

    @staticmethod
    def cells_spanning_wall(domain: Domain) -> float:
        """The fraction of the (owned) cells that touch both the endocardium and the
        epicardium: a vertex on each, so one cell spans the whole wall there. Near 1 the
        mesh is one cell through the thickness, near 0 at least two. For the benchmark's
        3 mm wall gmsh gives 0.99 at h = 3 mm, 0.93 at 2, 0.51 at 1.75, 0.09 at 1.6 and
        0.006 at 1.5 (the wall two cells thick from h = wall / 2 on). Collective."""

        mesh = domain.mesh
        tdim = mesh.topology.dim
        mesh.topology.create_connectivity(tdim - 1, 0)
        mesh.topology.create_connectivity(tdim, 0)
        f2v, c2v = mesh.topology.connectivity(tdim - 1, 0), mesh.topology.connectivity(tdim, 0)
        n_vertices = mesh.topology.index_map(0).size_local + mesh.topology.index_map(0).num_ghosts
        on = {}
        for name in ("endo", "epi"):
            mark = np.zeros(n_vertices, bool)
            facets = domain.region(name)[1]
            if len(facets):
                mark[np.concatenate([f2v.links(f) for f in facets])] = True
            on[name] = mark
        n_cells = mesh.topology.index_map(tdim).size_local
        cells = np.array([c2v.links(c) for c in range(n_cells)]).reshape(n_cells, -1)
        spanning = int((on["endo"][cells].any(1) & on["epi"][cells].any(1)).sum())
        total = mesh.comm.allreduce(n_cells)
        return mesh.comm.allreduce(spanning) / max(total, 1)

    def apex(self, which: str) -> np.ndarray:
        return np.array([0.0, 0.0, -(self.endo if which == "endo" else self.epi)[1]])
