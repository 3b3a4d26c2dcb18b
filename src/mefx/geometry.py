"""The slab Ω0 = (0, Lx) × (0, Ly) as a structured triangle mesh, and node look-ups."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from mpi4py import MPI

import dolfinx

DIAGONALS = ("right", "left", "crossed", "left_right", "right_left")


@dataclass(frozen=True)
class Slab:
    """A rectangle of nx × ny squares, each split into triangles along ``diagonal``.

    Paper resolution: L = 6.2 cm, 100 × 100 squares, h = 0.062 cm (SPEC §1). ``crossed``
    splits each square into four and has every symmetry of the square; ``right`` (dolfinx's
    default) is symmetric only under the point reflection (x, y) → (Lx − x, Ly − y).
    """

    lx: float = 6.2
    ly: float = 6.2
    nx: int = 100
    ny: int = 100
    diagonal: str = "right"

    def __post_init__(self):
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
        return dolfinx.mesh.create_rectangle(
            comm, [[0.0, 0.0], [self.lx, self.ly]], [self.nx, self.ny],
            dolfinx.mesh.CellType.triangle,
            diagonal=getattr(dolfinx.mesh.DiagonalType, self.diagonal),
        )


@dataclass(frozen=True)
class Block:
    """The cuboid (0, lx) × (0, ly) × (0, lz) cm in nx × ny × nz cubes, each split into
    six tetrahedra (EP only for now: the solid is the 2D slab's)."""

    lx: float
    ly: float
    lz: float
    nx: int
    ny: int
    nz: int

    def __post_init__(self):
        if min(self.nx, self.ny, self.nz) < 1 or not min(self.lx, self.ly, self.lz) > 0:
            raise ValueError("a block needs positive sides and at least one cell each way")

    @classmethod
    def with_spacing(cls, lx: float, ly: float, lz: float, h: float) -> "Block":
        n = [int(round(side / h)) for side in (lx, ly, lz)]
        for side, k in zip((lx, ly, lz), n):
            if abs(k * h - side) > 1e-9 * side:
                raise ValueError(f"spacing {h} does not divide the side {side}")
        return cls(lx, ly, lz, *n)

    @property
    def h(self) -> float:
        return self.lx / self.nx

    @property
    def centre(self) -> tuple[float, float, float]:
        return (0.5 * self.lx, 0.5 * self.ly, 0.5 * self.lz)

    def create_mesh(self, comm: MPI.Comm = MPI.COMM_WORLD) -> dolfinx.mesh.Mesh:
        return dolfinx.mesh.create_box(
            comm, [[0.0, 0.0, 0.0], [self.lx, self.ly, self.lz]], [self.nx, self.ny, self.nz],
            dolfinx.mesh.CellType.tetrahedron)


def nearest_node(V: dolfinx.fem.FunctionSpace, point) -> tuple[int, int, np.ndarray]:
    """(owning rank, local dof index on that rank or -1 elsewhere, node coordinates).

    Among owned nodes only, so exactly one rank holds the probe.
    """
    comm = V.mesh.comm
    n_owned = V.dofmap.index_map.size_local
    x = V.tabulate_dof_coordinates()[:n_owned, :2]
    p = np.asarray(point, dtype=float)[:2]
    if n_owned:
        d2 = np.sum((x - p) ** 2, axis=1)
        i = int(np.argmin(d2))
        best = (float(d2[i]), comm.rank)
    else:
        i, best = -1, (np.inf, comm.rank)
    d_min, owner = comm.allreduce(best, op=MPI.MINLOC)
    coords = comm.bcast(x[i] if comm.rank == owner else None, root=owner)
    return owner, (i if comm.rank == owner else -1), np.asarray(coords)
