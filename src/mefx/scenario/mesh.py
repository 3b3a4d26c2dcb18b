"""The ``[mesh]`` section: the slab, a box, a mesh file, the truncated ellipsoid or the left
ventricle, told apart by ``kind``."""

from __future__ import annotations

from typing import Annotated, Literal, Union

from pydantic import Discriminator, Field, Tag, model_validator

from mefx import geometry as geo
from mefx.geometry import DIAGONALS, Slab
from mefx.scenario._base import PositiveFloat, _Section


class SlabMesh(_Section):
    """The slab: ``length`` × ``height`` cm in ``n`` × ``ny`` squares (paper: 6.2 cm, 100²),
    triangles along ``diagonal`` or quadrilaterals (``cell``). The default ``kind``."""

    kind: Literal["slab"] = "slab"
    """``slab`` (the default mesh kind)."""
    length: PositiveFloat = 6.2
    """Side along x, cm (paper: 6.2)."""
    height: PositiveFloat | None = None
    """Side along y, cm; ``length`` when not given."""
    n: int = Field(100, ge=2)
    """Squares along x (paper: 100)."""
    ny: int | None = Field(None, ge=1)
    """Squares along y; ``n`` when not given."""
    diagonal: Literal[DIAGONALS] = "right"
    """How each square is cut into two triangles."""
    cell: Literal[geo.CELLS[2]] = "triangle"
    """``triangle`` or ``quadrilateral`` cells."""

    def slab(self) -> Slab:
        return Slab(self.length, self.height or self.length, self.n,
                    self.ny or self.n, self.diagonal, self.cell)

    def geometry(self) -> Slab:
        return self.slab()


class BoxMesh(_Section):
    """A 3D block (0, size) cm in cubes of side ``h`` (which must divide each side), as
    tetrahedra or hexahedra; its boundary planes are the regions x0, x1, y0, y1, z0, z1."""

    kind: Literal["box"]
    """``box``: a 3D block."""
    size: tuple[PositiveFloat, PositiveFloat, PositiveFloat]
    """Sides (x, y, z) of the block, cm."""
    h: PositiveFloat
    """Side of the cubes, cm; must divide each side."""
    cell: Literal[geo.CELLS[3]] = "tetrahedron"
    """``tetrahedron`` (six per cube) or ``hexahedron`` cells."""

    @model_validator(mode="after")
    def _divides(self):
        try:
            self.geometry()
        except ValueError as e:
            raise ValueError(str(e)) from None
        return self

    def geometry(self) -> geo.Block:
        return geo.Block.with_spacing(*self.size, self.h, self.cell)


class FileMesh(_Section):
    """A mesh file (``path``: gmsh .msh or XDMF, relative to the scenario file), its
    coordinates in ``unit``; XDMF tags from the grids ``cell_tags`` / ``facet_tags`` and
    regions named by ``cell_regions`` / ``facet_regions`` (name = tag value). A .msh file
    names its regions by its physical groups."""

    kind: Literal["file"]
    """``file``: a mesh read from disk."""
    path: str
    """The mesh file (.msh or .xdmf), relative to the scenario file."""
    unit: str = "cm"
    """Length unit of the file's coordinates (any pint length: mm, um, cm, m)."""
    mesh_name: str = "mesh"
    """Name of the mesh grid inside an XDMF file."""
    cell_tags: str | None = None
    """Name of the XDMF grid of cell tags, if any."""
    facet_tags: str | None = None
    """Name of the XDMF grid of facet tags, if any."""
    cell_regions: dict[str, int] = Field(default_factory=dict)
    """Region names for cell tag values (name = value)."""
    facet_regions: dict[str, int] = Field(default_factory=dict)
    """Region names for facet tag values (name = value)."""

    @model_validator(mode="after")
    def _readable(self):
        try:
            self.geometry()
        except geo.GeometryError as e:
            raise ValueError(str(e)) from None
        return self

    def geometry(self) -> geo.MeshFile:
        return geo.MeshFile(self.path, self.unit, self.mesh_name, self.cell_tags, self.facet_tags,
                            tuple(self.cell_regions.items()), tuple(self.facet_regions.items()))


class EllipsoidMesh(_Section):
    """The truncated ellipsoid of Land et al. 2015 (:class:`mefx.geometry.shapes.
    TruncatedEllipsoid`), in cm: the shell between the ellipsoids of semi-axes ``endo`` and
    ``epi`` (r_s, r_l), cut by the base plane z = ``base_z``, tetrahedra of size ``h``
    (gmsh). Regions: base, endo, epi (facets), wall (cells)."""

    kind: Literal["ellipsoid"]
    """``ellipsoid``: the truncated ellipsoid."""
    endo: tuple[PositiveFloat, PositiveFloat] = (0.7, 1.7)
    """Endocardial semi-axes (r_s, r_l), cm (Land: 7, 17 mm)."""
    epi: tuple[PositiveFloat, PositiveFloat] = (1.0, 2.0)
    """Epicardial semi-axes (r_s, r_l), cm (Land: 10, 20 mm)."""
    base_z: float = 0.5
    """The base plane z, cm (Land: 5 mm)."""
    h: PositiveFloat = 0.3
    """Cell size, cm."""

    @model_validator(mode="after")
    def _nested(self):
        if not (self.epi[0] > self.endo[0] and self.epi[1] > self.endo[1]):
            raise ValueError("epi must enclose endo: both semi-axes larger")
        if not -self.endo[1] < self.base_z < self.epi[1]:
            raise ValueError("base_z must cut the ellipsoids (between -endo[1] and epi[1])")
        return self

    def geometry(self):
        from mefx.geometry.shapes import TruncatedEllipsoid

        return TruncatedEllipsoid(tuple(self.endo), tuple(self.epi), self.base_z, self.h)


class LvEllipsoidMesh(_Section):
    """The left ventricle (:class:`mefx.geometry.ventricle.LeftVentricle`), in cm: the wall
    between the ellipsoids of semi-axes ``endo`` and ``epi`` (r_s, r_l), cut by the base plane
    z = ``base_z``, tetrahedra of size ``h`` (gmsh), straight (``order`` 1) or curved (2)
    cells. Regions: endocardium, epicardium, base (facets; also endo, epi), wall (cells).
    Its fibres: ``[mechanics.fibres]`` or ``[tissue.fibres]`` with ``kind = "helix"``."""

    kind: Literal["lv-ellipsoid"]
    """``lv-ellipsoid``: the left ventricle."""
    endo: tuple[float, float] = (0.7, 1.7)
    """Endocardial semi-axes (r_s, r_l), cm (Land et al. 2015: 7, 17 mm)."""
    epi: tuple[float, float] = (1.0, 2.0)
    """Epicardial semi-axes (r_s, r_l), cm, both larger than ``endo``'s (Land: 10, 20 mm)."""
    base_z: float = 0.5
    """The base plane z, cm, within ±endo[1] (Land: 5 mm)."""
    h: float = 0.25
    """Cell size, cm (> 0)."""
    order: int = 2
    """Geometry order of the cells: 1 (straight) or 2 (curved, the surfaces to O(h³))."""

    @model_validator(mode="after")
    def _sizes(self):
        try:
            self.geometry()
        except geo.GeometryError as e:                  # the ventricle's own rules, named as here
            raise ValueError(str(e).replace("ventricle.", "")) from None
        return self

    def geometry(self):
        from mefx.geometry.ventricle import LeftVentricle

        return LeftVentricle(tuple(self.endo), tuple(self.epi), self.base_z, self.h, self.order)


BOUNDARY_REGIONS = {"ellipsoid": ("base", "endo", "epi"),
                    "lv-ellipsoid": ("endocardium", "epicardium", "base", "endo", "epi")}
"""The facet regions of the meshes gmsh builds, where a boundary condition may act."""


def _mesh_kind(v) -> str:
    return v.get("kind", "slab") if isinstance(v, dict) else getattr(v, "kind", "slab")


MeshConfig = Annotated[Union[Annotated[SlabMesh, Tag("slab")], Annotated[BoxMesh, Tag("box")],
                             Annotated[FileMesh, Tag("file")],
                             Annotated[EllipsoidMesh, Tag("ellipsoid")],
                             Annotated[LvEllipsoidMesh, Tag("lv-ellipsoid")]],
                       Discriminator(_mesh_kind)]


_MESHES = {"slab": SlabMesh, "box": BoxMesh, "file": FileMesh, "ellipsoid": EllipsoidMesh,
           "lv-ellipsoid": LvEllipsoidMesh}
