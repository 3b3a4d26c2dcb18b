"""A ventricle read from a mesh file: what the beat needs of a
:class:`~mefx.geometry.ventricle.LeftVentricle` — the mesh with its named surfaces, the
cavity's reference volume and the fibres — from a user's gmsh ``.msh`` or XDMF
(:class:`~mefx.geometry.meshfile.MeshFile`).

- Surfaces: the file's facet regions named ``endocardium``, ``epicardium`` and ``base``
  (each name overridable: a file whose physical groups are ``endo``, ``epi``, ``base``
  says so). The domain carries them under the beat's names (``endocardium``, ``endo``,
  ``epicardium``, ``epi``, ``base``) beside the file's own.
- The cavity: the endocardium closed by the plane of the base,
  V0 = −(1/3) ∫_Γendo (X − c) · N dA (:class:`~mefx.geometry.ventricle.CavityVolume`, c
  the base's centroid). It is a volume only if the endocardium's open rim lies in that
  plane (else the missing piece of surface is not the flat disc the formula assumes):
  checked on the mesh, refused otherwise.
- Fibres: the Laplace–helix rule (:func:`laplace_wall_fibres`: one Laplace solve, 0 on the
  endocardium, 1 on the epicardium, the helix angle ``helix_deg`` turning with it; the
  biventricle's rule on one wall) or vectors read from an ``.npz``
  (:class:`~mefx.geometry.fibres.FibreFile`: ``points`` and ``f0``, optionally ``s0`` and
  ``n0``, at the nodes of the mesh's P2 space, in the mesh file's unit).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from mpi4py import MPI

from mefx.geometry.domain import Domain, GeometryError
from mefx.geometry.fibres import FibreFile
from mefx.geometry.meshfile import MeshFile
from mefx.geometry.ventricle import _check_angles

SURFACES = ("endocardium", "epicardium", "base")
"""The surfaces the beat loads, holds and closes the cavity with (VentricleFile's fields)."""
ALIASES = {"endocardium": ("endocardium", "endo"), "epicardium": ("epicardium", "epi"),
           "base": ("base",)}
"""The names each surface also carries in the domain (LeftVentricle's)."""

PAD = 0.05
"""The point search's padding onto the ventricle's mesh, × its shortest edge."""
RIM_TOLERANCE = 1e-6
"""How far (× the mesh's size) a vertex of the endocardium's rim or of the base may lie
off the base's plane."""


@dataclass(frozen=True)
class VentricleFile:
    """The ventricle of the mesh file ``mesh``: its facet regions ``endocardium``,
    ``epicardium`` and ``base`` (the file's names for the three surfaces), the fibres by the
    Laplace–helix rule of ``helix_deg`` (endocardium, epicardium; degrees) or, where
    ``fibre_file`` is given, read from it.

    Refused, one line (GeometryError): a surface the file does not have (naming it and the
    regions the file has), a region that is not a set of facets, a cavity that the base's
    plane does not close, a fibre file that does not cover the mesh's P2 nodes."""

    mesh: MeshFile
    endocardium: str = "endocardium"
    epicardium: str = "epicardium"
    base: str = "base"
    helix_deg: tuple[float, float] = (60.0, -60.0)
    fibre_file: FibreFile | None = None

    def __post_init__(self):
        if not isinstance(self.mesh, MeshFile):
            raise GeometryError(f"ventricle.mesh must be a MeshFile, got "
                                f"{type(self.mesh).__name__}")
        for name in SURFACES:
            v = getattr(self, name)
            if not (isinstance(v, str) and v):
                raise GeometryError(f"ventricle.{name} must be a region name, got {v!r}")
        _check_angles("ventricle", self.helix_deg)
        if self.fibre_file is not None and not isinstance(self.fibre_file, FibreFile):
            raise GeometryError(f"ventricle.fibre_file must be a FibreFile or None, got "
                                f"{type(self.fibre_file).__name__}")

    @property
    def name(self) -> str:
        return f"ventricle of {self.mesh.name}"

    def domain(self, comm: MPI.Comm = MPI.COMM_WORLD) -> Domain:
        """The file's mesh (cm) with its regions and the three surfaces under the beat's
        names. Collective."""
        from mefx.geometry.ventricle import check_regions

        d = self.mesh.domain(comm)
        fdim = d.mesh.topology.dim - 1
        if d.mesh.topology.dim != 3:
            raise GeometryError(f"{self.mesh.path}: a ventricle is a 3D mesh, this one is "
                                f"{d.mesh.topology.dim}D")
        have = ", ".join(sorted(d.regions)) or "none"
        regions = dict(d.regions)
        for surface in SURFACES:
            name = getattr(self, surface)
            if name not in d.regions:
                raise GeometryError(f"{self.mesh.path}: no region {name!r} for the "
                                    f"{surface} (mesh.{surface}); the file's regions: {have}")
            if d.regions[name][0] != fdim:
                raise GeometryError(f"{self.mesh.path}: region {name!r} (mesh.{surface}) is "
                                    f"not a set of facets; the file's regions: {have}")
            for alias in ALIASES[surface]:
                regions[alias] = d.regions[name]
        out = Domain(d.mesh, self.name, d.tags, regions)
        check_regions(out, SURFACES)
        return out

    def fibres(self, domain: Domain):
        """The fibres on ``domain`` (this ventricle's, from :meth:`domain`): the file's
        vectors or :func:`laplace_wall_fibres`. Collective."""
        if self.fibre_file is None:
            field = laplace_wall_fibres(domain, self.helix_deg)
        else:
            _check_fibre_points(self.fibre_file, domain)
            field = self.fibre_file
        return NestedFibres(field, domain.mesh)

    @functools.cached_property
    def _reference_volume(self) -> float:
        # each rank reads the file alone: the volume is asked for where the beat's setup
        # is made (its circulation is scaled to it), not only where every rank is
        domain = self.domain(MPI.COMM_SELF)
        check_closed(domain)
        from mefx.geometry.ventricle import CavityVolume

        return CavityVolume(domain)()

    def cavity_volume(self) -> float:
        """The reference volume (mL, the mesh in cm) of the cavity: the endocardium closed
        by the base's plane (read once per process; refused if the plane does not close
        it)."""
        return self._reference_volume


def _check_fibre_points(fibres: FibreFile, domain: Domain) -> None:
    """A fibre file has at least as many points as the mesh has P2 nodes (the nodes the
    solid's fibres are taken at); FibreFile then matches each node to its point."""
    import dolfinx

    V2 = dolfinx.fem.functionspace(domain.mesh, ("Lagrange", 2))
    nodes = V2.dofmap.index_map.size_global
    try:
        with np.load(fibres.path) as data:
            points = len(data["points"]) if "points" in data else None
    except (OSError, ValueError) as e:
        raise GeometryError(f"mesh.fibres.path: cannot read {fibres.path} ({e})") from None
    if points is not None and points < nodes:
        raise GeometryError(f"mesh.fibres.path: {fibres.path} holds {points} points, the mesh "
                            f"{nodes} P2 nodes: the vectors must be given at every node of "
                            "the mesh's P2 space")


def check_closed(domain: Domain, endocardium: str = "endocardium", base: str = "base") -> None:
    """GeometryError unless the base's facets lie in one plane and the endocardium's open
    rim (its edges on one endocardial facet only) lies in it: then the base's plane closes
    the cavity and :class:`~mefx.geometry.ventricle.CavityVolume` is its volume. A closed
    endocardium (no rim) passes. On the whole mesh: call it on COMM_SELF (or serial)."""
    import dolfinx

    mesh = domain.mesh
    if mesh.comm.size != 1:
        raise GeometryError("check_closed: the rim is found on a whole mesh (COMM_SELF)")
    tdim = mesh.topology.dim
    x = mesh.geometry.x
    lo, hi = x.min(axis=0), x.max(axis=0)
    size = float(np.linalg.norm(hi - lo))
    mesh.topology.create_connectivity(tdim - 1, tdim)
    _, base_facets = domain.region(base)
    _, endo_facets = domain.region(endocardium)
    base_points = x[np.unique(dolfinx.mesh.entities_to_geometry(mesh, tdim - 1, base_facets))]
    centre = base_points.mean(axis=0)
    normal = np.linalg.svd(base_points - centre)[2][-1]
    off = np.abs((base_points - centre) @ normal).max()
    if off > RIM_TOLERANCE * size:
        raise GeometryError(f"{domain.source}: the base is not planar ({off:.3g} cm off its "
                            "best plane): the cavity is closed by the base's plane")
    mesh.topology.create_connectivity(tdim - 1, tdim - 2)
    mesh.topology.create_connectivity(tdim - 2, tdim)
    f2e = mesh.topology.connectivity(tdim - 1, tdim - 2)
    edges = np.concatenate([f2e.links(f) for f in endo_facets]) if len(endo_facets) else \
        np.zeros(0, np.int32)
    ids, counts = np.unique(edges, return_counts=True)
    rim = ids[counts == 1].astype(np.int32)
    if len(rim) == 0:
        return
    rim_points = x[np.unique(dolfinx.mesh.entities_to_geometry(mesh, tdim - 2, rim))]
    dist = np.abs((rim_points - centre) @ normal)
    if dist.max() > RIM_TOLERANCE * size:
        worst = rim_points[int(np.argmax(dist))]
        raise GeometryError(f"{domain.source}: the cavity is not closed: the endocardium's "
                            f"open rim reaches {dist.max():.3g} cm off the base's plane "
                            f"(at {np.round(worst, 4).tolist()} cm); its edge must lie in "
                            "the base")


class NestedFibres:
    """A fibre field of ``mesh`` (its own vectors there) that also gives them on a mesh
    inside it — the EP's refined mesh (:mod:`mefx.beat.meshes`): the P2 vectors of
    ``mesh`` evaluated at the other mesh's nodes, each in the cell of ``mesh`` that holds
    it (pulled back into every cell whose box, padded by ``PAD`` × the shortest edge, holds
    the node; the one it lies deepest in), so the choice is the geometry's, not the
    partition's (dolfinx's non-matching interpolation judges containment by the hull of
    a curved cell's nodes, and two partitions extrapolated neighbouring cells' fields
    apart by up to 4°). At the nodes of ``mesh`` its own vectors, between them the P2
    interpolant (on a wall one cell thick, where the helix turns by 120° across a cell,
    far from the rule's own vectors there). ``build(V)`` as every fibre field."""

    def __init__(self, field, mesh):
        self.field, self.mesh = field, mesh

    def build(self, V):
        import dolfinx

        if V.mesh is self.mesh:
            return self.field.build(V)
        degree = V.ufl_element().embedded_superdegree
        own = self.field.build(dolfinx.fem.functionspace(self.mesh, ("Lagrange", degree)))
        k = len(own)
        # all the vectors in one field of 3k components: one evaluation
        source = dolfinx.fem.Function(dolfinx.fem.functionspace(
            self.mesh, ("Lagrange", degree, (3 * k,))))
        source.x.array.reshape(-1, k, 3)[:] = np.stack(
            [f.x.array.reshape(-1, 3) for f in own], axis=1)
        W = dolfinx.fem.functionspace(V.mesh, ("Lagrange", degree, (3,)))
        x = W.tabulate_dof_coordinates()
        values = source.eval(x, self._holding(x)).reshape(-1, k, 3)
        out = []
        for i, f in enumerate(own):
            g = dolfinx.fem.Function(W, name=f.name)
            g.x.array[:] = values[:, i].ravel()
            out.append(g)
        return tuple(out)

    def _holding(self, x: np.ndarray) -> np.ndarray:
        """The local cell of ``mesh`` each point lies deepest in (the largest smallest
        barycentric coordinate of its pull-back)."""
        import dolfinx

        mesh = self.mesh
        h = Domain(mesh, "").h_min()
        tree = dolfinx.geometry.bb_tree(mesh, mesh.topology.dim, padding=PAD * h)
        candidates = dolfinx.geometry.compute_collisions_points(tree, x)
        counts = np.diff(candidates.offsets)
        if (counts == 0).any():
            i = int(np.flatnonzero(counts == 0)[0])
            raise GeometryError(f"fibres: the refined mesh's node at "
                                f"{np.round(x[i], 6).tolist()} cm lies outside the "
                                "ventricle's mesh")
        cells = candidates.array
        point = np.repeat(np.arange(len(x)), counts)
        depth = np.full(len(cells), -np.inf)
        cmap, nodes = mesh.geometry.cmaps[0], mesh.geometry.dofmaps[0]
        order = np.argsort(cells, kind="stable")
        starts = np.flatnonzero(np.r_[True, np.diff(cells[order]) != 0])
        for group in np.split(order, starts[1:]):
            geometry = mesh.geometry.x[nodes[cells[group[0]]]]
            try:
                X = cmap.pull_back(x[point[group]], geometry)
            except RuntimeError:          # Newton lost on a point far outside: one by one
                X = np.full((len(group), 3), -np.inf)
                for j, p in enumerate(point[group]):
                    try:
                        X[j] = cmap.pull_back(x[p:p + 1], geometry)[0]
                    except RuntimeError:
                        pass
            depth[group] = np.minimum(X.min(axis=1), 1.0 - X.sum(axis=1))
        best = np.lexsort((-depth, point))                 # by point, deepest first
        first = np.r_[0, np.cumsum(counts)[:-1]]
        return cells[best[first]].astype(np.int32)


def laplace_wall_fibres(domain: Domain, helix_deg, endocardium: str = "endocardium",
                        epicardium: str = "epicardium"):
    """The Laplace–helix rule on one ventricle's wall: the biventricle's
    :class:`~mefx.geometry.biventricle.WallHelixFibres` on t, the harmonic function (P1)
    0 on ``endocardium``, 1 on ``epicardium``, insulated at the base, with g the nodal
    (lumped L2) projection of ∇t: f0 = cos α e_c + sin α e_l, s0 = g/|g|,
    α = α_endo + (α_epi − α_endo) t. On ``domain``'s mesh only. Collective."""
    import dolfinx
    import ufl

    from mefx.geometry.biventricle import WallHelixFibres, _laplace
    from mefx.projection import LumpedProjection

    mesh = domain.mesh
    V = dolfinx.fem.functionspace(mesh, ("Lagrange", 1))
    W = dolfinx.fem.functionspace(mesh, ("Lagrange", 1, (3,)))
    t = _laplace(domain, V, (endocardium,), (epicardium,), "wall")
    g = LumpedProjection(W)("g", ufl.grad(t), dolfinx.fem.Function(W, name="g"))
    return WallHelixFibres(mesh, t, g, helix_deg)
