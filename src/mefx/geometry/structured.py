"""The Land et al. 2015 truncated ellipsoid as a structured mesh in the benchmark's own
coordinates: a set number of cells through the wall, independent of the size along it."""

from __future__ import annotations

from dataclasses import dataclass
from itertools import permutations

import numpy as np
from mpi4py import MPI

from mefx.geometry.domain import Domain, GeometryError

REGIONS = {"wall": (3, (1,)), "base": (2, (1,)), "endo": (2, (2,)), "epi": (2, (3,))}
"""The regions and tag values, as the gmsh ellipsoid (``shapes.TruncatedEllipsoid``) names them."""

SPLITS = ("kuhn", "reflected")
"""How a grid cell becomes tetrahedra: ``kuhn``, every cell cut along its diagonal from the
low corner (i, j, k) to the high one; ``reflected``, the same in each cell mirrored in every
axis whose index is odd, so neighbours' diagonals meet mirror-wise (each shared face still
cut one way from both sides)."""

_EDGES = ((2, 3), (1, 3), (1, 2), (0, 3), (0, 2), (0, 1))
"""The edges of a basix tetrahedron in the order its second-order nodes 4…9 follow."""


def cap_volume(a: float, c: float, z0: float) -> float:
    """The volume of the ellipsoid (x² + y²)/a² + z²/c² ≤ 1 below the plane z = z0 (|z0| ≤ c):
    ∫_{−c}^{z0} π a² (1 − z²/c²) dz = π a² [(z0 + c) − (z0³ + c³)/(3 c²)]."""
    return np.pi * a * a * ((z0 + c) - (z0 ** 3 + c ** 3) / (3 * c * c))


@dataclass(frozen=True)
class StructuredEllipsoid:
    """The benchmark's ventricle meshed in its parametric coordinates (mm):

        x = r_s(t) sin u cos v,  y = r_s(t) sin u sin v,  z = r_l(t) cos u,
        r_s = endo_s + (epi_s − endo_s) t,  r_l = endo_l + (epi_l − endo_l) t,
        u = −π + g(s) (π − arccos(base_z / r_l(t))),   g(s) = s − (γ / 2π) sin 2πs,

    t ∈ [0, 1] endocardium → epicardium (the ellipsoids of the fibre rule's family), s ∈ [0,
    1] apex → base (the plane z = base_z, reached at every t), v ∈ [0, 2π) around. A grid of
    ``n_t × n_u × n_v`` cells in (t, s, v), each split into six tetrahedra (Kuhn: one per order
    of the three steps from the cell's low corner to its high one, so neighbours share their
    faces' diagonals; ``split = "reflected"`` mirrors it in alternate cells, :data:`SPLITS`);
    the ring at the apex (s = 0 collapses onto the axis) keeps the three that do not
    degenerate, a prism split into three. The grid is uniform in s; γ =
    ``grading`` ∈ [0, 1) makes its cells (1 − γ) times as long at the apex and at the base
    (where the fibre field is singular and the fixed base meets the loaded endocardium) and
    (1 + γ) times mid-way (g' = 1 − γ cos 2πs). Second-order geometry: every edge's
    midpoint node placed by the exact map at the edge's parametric midpoint, so the surfaces
    are curved. Regions: base, endo, epi (facets) and wall (cells), the gmsh ellipsoid's."""

    n_t: int = 2
    n_u: int = 8
    n_v: int = 16
    endo: tuple[float, float] = (7.0, 17.0)
    epi: tuple[float, float] = (10.0, 20.0)
    base_z: float = 5.0
    grading: float = 0.0
    split: str = "kuhn"

    def __post_init__(self):
        if self.split not in SPLITS:
            raise GeometryError(f"structured ellipsoid: split must be one of {SPLITS}, got "
                                f"{self.split!r}")
        if not 0.0 <= self.grading < 1.0:
            raise GeometryError(f"structured ellipsoid: grading must be in [0, 1), got {self.grading}")
        if self.n_t < 1 or self.n_u < 1 or self.n_v < 3:
            raise GeometryError(f"structured ellipsoid: need n_t, n_u >= 1 and n_v >= 3, got "
                                f"{self.n_t}, {self.n_u}, {self.n_v}")
        if not abs(self.base_z) < self.endo[1]:
            raise GeometryError(f"structured ellipsoid: the base z = {self.base_z} must cut the "
                                f"endocardium (|z| < {self.endo[1]})")

    @property
    def name(self) -> str:
        return f"structured ellipsoid, {self.n_t} x {self.n_u} x {self.n_v} cells (t, u, v)"

    def map(self, t, s, v) -> np.ndarray:
        """The points of parameters (t, s, v) (arrays), shape (n, 3), mm."""
        t, s, v = (np.asarray(a, float) for a in (t, s, v))
        rs = self.endo[0] + (self.epi[0] - self.endo[0]) * t
        rl = self.endo[1] + (self.epi[1] - self.endo[1]) * t
        g = s - self.grading / (2 * np.pi) * np.sin(2 * np.pi * s)
        u = -np.pi + g * (np.pi - np.arccos(self.base_z / rl))
        return np.column_stack([rs * np.sin(u) * np.cos(v), rs * np.sin(u) * np.sin(v),
                                rl * np.cos(u)])

    def _vertex(self, i: int, j: int, k: int) -> int:
        """The global number of grid vertex (i along t, j along s, k around): the axis ones
        (j = 0) first, one per i, then the rest."""
        if j == 0:
            return i
        return self.n_t + 1 + (i * self.n_u + (j - 1)) * self.n_v + k % self.n_v

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(nodes (N, 3) mm, cells (M, 10) in basix's order for a second-order tetrahedron)."""
        nt, nu, nv = self.n_t, self.n_u, self.n_v
        kuhn = []
        for p in permutations(range(3)):
            path = [np.zeros(3, int)]
            for axis in p:
                path.append(path[-1] + np.eye(3, dtype=int)[axis])
            kuhn.append((p, np.array(path)))
        n_vertices = nt + 1 + (nt + 1) * nu * nv
        params = np.zeros((n_vertices, 3))
        tets, tet_params = [], []
        for i in range(nt):
            for j in range(nu):
                for k in range(nv):
                    mirror = (np.array([i, j, k]) % 2 == 1) & (self.split == "reflected")
                    for p, path in kuhn:
                        if j == 0 and p.index(2) < p.index(1):
                            continue                 # steps around on the axis: degenerate
                        ijk = np.where(mirror, 1 - path, path) + np.array([i, j, k])
                        tets.append([self._vertex(*q) for q in ijk])
                        # parameters per corner, v unwrapped within the cell; on the axis v
                        # is that of the cell's low corner (any: the map ignores it there)
                        tet_params.append(ijk / np.array([nt, nu, nv]) * np.array([1, 1, 2 * np.pi]))
        tets, tet_params = np.array(tets, np.int64), np.array(tet_params)
        for q in range(4):
            params[tets[:, q]] = tet_params[:, q]
        params[: nt + 1, 2] = 0.0
        x = self.map(*params.T)
        # positive orientation of the straight tetrahedron
        e = x[tets[:, 1:]] - x[tets[:, :1]]
        flip = np.linalg.det(e) < 0
        tets[flip, 0], tets[flip, 1] = tets[flip, 1].copy(), tets[flip, 0].copy()
        tet_params[flip, 0], tet_params[flip, 1] = tet_params[flip, 1].copy(), tet_params[flip, 0].copy()
        # second-order nodes: one per edge (keyed by its vertices), at the parametric midpoint;
        # an edge from the axis takes v of its other end
        a = np.stack([tets[:, i] for i, _ in _EDGES], 1)
        b = np.stack([tets[:, j] for _, j in _EDGES], 1)
        pa = np.stack([tet_params[:, i] for i, _ in _EDGES], 1)
        pb = np.stack([tet_params[:, j] for _, j in _EDGES], 1)
        mid = 0.5 * (pa + pb)
        on_a, on_b = a < nt + 1, b < nt + 1
        mid[..., 2] = np.where(on_a, pb[..., 2], np.where(on_b, pa[..., 2], mid[..., 2]))
        key = np.minimum(a, b) * n_vertices + np.maximum(a, b)
        unique, first, inverse = np.unique(key.ravel(), return_index=True, return_inverse=True)
        edge_x = self.map(*mid.reshape(-1, 3)[first].T)
        cells = np.concatenate([tets, n_vertices + inverse.reshape(-1, 6)], axis=1)
        return np.concatenate([x, edge_x]), cells

    def domain(self, comm: MPI.Comm = MPI.COMM_WORLD) -> Domain:
        """The mesh (built on rank 0, partitioned by dolfinx), its facet regions marked by
        the parameters of their nodes' surfaces (exact: the nodes lie on them by
        construction). Collective."""
        import basix.ufl
        import dolfinx
        import ufl

        if comm.rank == 0:
            x, cells = self.arrays()
        else:
            x, cells = np.zeros((0, 3)), np.zeros((0, 10), np.int64)
        element = basix.ufl.element("Lagrange", "tetrahedron", 2, shape=(3,))
        mesh = dolfinx.mesh.create_mesh(comm, cells, ufl.Mesh(element), x)
        tdim = mesh.topology.dim
        n_cells = mesh.topology.index_map(tdim).size_local + mesh.topology.index_map(tdim).num_ghosts
        cell_tags = dolfinx.mesh.meshtags(mesh, tdim, np.arange(n_cells, dtype=np.int32),
                                          np.ones(n_cells, np.int32))
        scale = max(self.epi[1], 1.0)

        def on(rs, rl):
            return lambda p: np.abs(np.sqrt((p[0] ** 2 + p[1] ** 2) / rs ** 2 + p[2] ** 2 / rl ** 2)
                                    - 1.0) < 1e-9

        markers = {1: lambda p: np.abs(p[2] - self.base_z) < 1e-9 * scale,
                   2: on(*self.endo), 3: on(*self.epi)}
        mesh.topology.create_connectivity(tdim - 1, tdim)
        indices, values = [], []
        for value, marker in markers.items():
            facets = dolfinx.mesh.locate_entities_boundary(mesh, tdim - 1, marker)
            indices.append(facets)
            values.append(np.full(len(facets), value, np.int32))
        idx, vals = np.concatenate(indices), np.concatenate(values)
        order = np.argsort(idx, kind="stable")
        facet_tags = dolfinx.mesh.meshtags(mesh, tdim - 1, idx[order].astype(np.int32), vals[order])
        return Domain(mesh, self.name, {3: cell_tags, 2: facet_tags}, dict(REGIONS))

    def wall_volume(self) -> float:
        """The wall's volume in closed form: the epicardial cap below the base minus the
        endocardial one (:func:`cap_volume`), mm³."""
        return cap_volume(*self.epi, self.base_z) - cap_volume(*self.endo, self.base_z)

    def cavity_volume(self) -> float:
        """The endocardial cavity closed by the base plane, in closed form, mm³."""
        return cap_volume(*self.endo, self.base_z)

    def apex(self, which: str) -> np.ndarray:
        return np.array([0.0, 0.0, -(self.endo if which == "endo" else self.epi)[1]])


FAMILY_N_V = 16
"""Cells around in every mesh of :func:`family`: doubling it to 32 moved problem 3's apices
by ≤ 0.002 mm (at (n_t, n_u) = (2, 6) and (3, 9)), while n_t and n_u each moved them by
0.05–0.23 mm."""


def family(level: int) -> StructuredEllipsoid:
    """The mesh family refined through the wall and along the meridian together: ``level``
    cells through the 3 mm wall, 3·level from the apex to the base, :data:`FAMILY_N_V`
    around (the apices' answer does not depend on it at this count)."""
    if level < 1:
        raise GeometryError(f"structured ellipsoid level must be >= 1, got {level}")
    return StructuredEllipsoid(n_t=level, n_u=3 * level, n_v=FAMILY_N_V)
