"""Structured boxes: the paper's slab Ω0 = (0, Lx) × (0, Ly) and the 3D block, each with
its boundary planes as named facet regions (slab: left, right, bottom, top; block: x0, x1,
y0, y1, z0, z1)."""

from __future__ import annotations

from dataclasses import dataclass

from mpi4py import MPI

from mefx.geometry.domain import Domain, boundary_tags

DIAGONALS = ("right", "left", "crossed", "left_right", "right_left")
CELLS = {2: ("triangle", "quadrilateral"), 3: ("tetrahedron", "hexahedron")}


@dataclass(frozen=True)
class Slab:
    """A rectangle of nx × ny squares, each split into triangles along ``diagonal`` or
    kept as quadrilaterals (``cell = "quadrilateral"``). Triangles take the solid
    (``[mechanics]``); quadrilaterals are EP only.

    Paper resolution: L = 6.2 cm, 100 × 100 squares, h = 0.062 cm (docs: model §Domain and
    units). ``crossed``
    splits each square into four and has every symmetry of the square; ``right`` (dolfinx's
    default) is symmetric only under the point reflection (x, y) → (Lx − x, Ly − y).
    """

    lx: float = 6.2
    ly: float = 6.2
    nx: int = 100
    ny: int = 100
    diagonal: str = "right"
    cell: str = "triangle"

    def __post_init__(self):
        if self.cell not in CELLS[2]:
            raise ValueError(f"a slab's cell must be one of {CELLS[2]}, got {self.cell!r}")
        if self.diagonal not in DIAGONALS:
            raise ValueError(f"diagonal must be one of {DIAGONALS}, got {self.diagonal!r}")
        if self.nx < 2 or self.ny < 1:
            raise ValueError("a slab needs nx >= 2 and ny >= 1")

    @classmethod
    def square(cls, length: float = 6.2, n: int = 100, diagonal: str = "right") -> "Slab":
        return cls(length, length, n, n, diagonal)

    @property
    def h(self) -> float:
        return self.lx / self.nx

    @property
    def centre(self) -> tuple[float, float]:
        return (0.5 * self.lx, 0.5 * self.ly)

    def create_mesh(self, comm: MPI.Comm = MPI.COMM_WORLD) -> dolfinx.mesh.Mesh:
        import dolfinx

        return dolfinx.mesh.create_rectangle(
            comm, [[0.0, 0.0], [self.lx, self.ly]], [self.nx, self.ny],
            getattr(dolfinx.mesh.CellType, self.cell),
            diagonal=getattr(dolfinx.mesh.DiagonalType, self.diagonal),
        )

    def domain(self, comm: MPI.Comm = MPI.COMM_WORLD) -> Domain:
        mesh = self.create_mesh(comm)
        facets, regions = boundary_tags(mesh, {"left": (0, 0.0), "right": (0, self.lx),
                                               "bottom": (1, 0.0), "top": (1, self.ly)})
        return Domain(mesh, f"the {self.lx:g} × {self.ly:g} cm slab", {1: facets}, regions)


@dataclass(frozen=True)
class Block:
    """The cuboid (0, lx) × (0, ly) × (0, lz) cm in nx × ny × nz cubes, each split into
    six tetrahedra or kept as hexahedra. Tetrahedra take the solid (``[mechanics]``: the
    paper's model on a 3D slab); hexahedra are EP only."""

    lx: float
    ly: float
    lz: float
    nx: int
    ny: int
    nz: int
    cell: str = "tetrahedron"

    def __post_init__(self):
        if self.cell not in CELLS[3]:
            raise ValueError(f"a block's cell must be one of {CELLS[3]}, got {self.cell!r}")
        if min(self.nx, self.ny, self.nz) < 1 or not min(self.lx, self.ly, self.lz) > 0:
            raise ValueError("a block needs positive sides and at least one cell each way")

    @classmethod
    def with_spacing(cls, lx: float, ly: float, lz: float, h: float,
                     cell: str = "tetrahedron") -> "Block":
        n = [int(round(side / h)) for side in (lx, ly, lz)]
        for side, k in zip((lx, ly, lz), n):
            if abs(k * h - side) > 1e-9 * side:
                raise ValueError(f"spacing {h} does not divide the side {side}")
        return cls(lx, ly, lz, *n, cell=cell)

    @property
    def h(self) -> float:
        return self.lx / self.nx

    @property
    def centre(self) -> tuple[float, float, float]:
        return (0.5 * self.lx, 0.5 * self.ly, 0.5 * self.lz)

    def create_mesh(self, comm: MPI.Comm = MPI.COMM_WORLD) -> dolfinx.mesh.Mesh:
        import dolfinx

        return dolfinx.mesh.create_box(
            comm, [[0.0, 0.0, 0.0], [self.lx, self.ly, self.lz]], [self.nx, self.ny, self.nz],
            getattr(dolfinx.mesh.CellType, self.cell))

    def domain(self, comm: MPI.Comm = MPI.COMM_WORLD) -> Domain:
        mesh = self.create_mesh(comm)
        planes = {f"{axis}{end}": (k, side if end else 0.0)
                  for k, (axis, side) in enumerate(zip("xyz", (self.lx, self.ly, self.lz)))
                  for end in (0, 1)}
        facets, regions = boundary_tags(mesh, planes)
        return Domain(mesh, f"the {self.lx:g} × {self.ly:g} × {self.lz:g} cm block", {2: facets},
                      regions)
