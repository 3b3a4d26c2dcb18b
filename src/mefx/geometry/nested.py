"""A mesh refined uniformly ``levels`` times, nested in its parent: each fine cell lies
in one coarse cell (``parent``), and each fine vertex sits at known reference
coordinates ξ of that cell (dyadic: multiples of 2^-levels), so fields cross between the
two meshes exactly (:mod:`mefx.beat.meshes`).

dolfinx 0.11's ``refine`` (Plaza, edges split at their midpoints) works on straight cells
only (a second-order mesh comes back with a broken geometry), so a curved mesh is refined
through :func:`straight_mesh`, the first-order mesh on the same topology (the same cells,
numbered alike, vertices where the curved ones are). The fine vertices are then moved
onto the curved coarse geometry, x = Σ_k φ_k(ξ) X_k with the parent's P2 nodes X_k: the
fine mesh is the piecewise-linear interpolant of the curved one, its boundary vertices
on the curved surfaces; its faces are chords of them, O(h_fine²) off (a quarter of the
straight coarse mesh's O(h²) per level), and a fine P1 field has its values at
exactly the points where the coarse one is evaluated.

``refine`` numbers the new vertices by rank; the fine geometry's input indices (the
partition-free names of :mod:`mefx.io.checkpoint`) are made here instead: a vertex kept
from the level above keeps its name, an edge's midpoint is named after the pair of its
ends' names, ranked among all such pairs of the level (one gather).

Regions: the coarse facet and cell tags carried by ``dolfinx.mesh.transfer_meshtag``
(a fine facet on a tagged coarse facet gets its tag), under the same names.
"""

from __future__ import annotations

from dataclasses import dataclass

import basix
import numpy as np
import ufl
from mpi4py import MPI

import dolfinx

from mefx.geometry.domain import Domain, GeometryError


def _mesh(comm, topology, x, dofmap, names, index_map):
    """A straight-celled dolfinx Mesh on ``topology`` with the given geometry nodes."""
    cell = topology.cell_type
    element = dolfinx.fem.coordinate_element(cell, 1)
    geometry = dolfinx.mesh.create_geometry(index_map, np.ascontiguousarray(dofmap, np.int32),
                                            element, np.ascontiguousarray(x, np.float64),
                                            np.ascontiguousarray(names, np.int64))
    cpp = dolfinx.cpp.mesh.Mesh_float64(comm, topology._cpp_object, geometry._cpp_object)
    gdim = x.shape[1]
    name = dolfinx.mesh.to_string(cell)
    return dolfinx.mesh.Mesh(cpp, ufl.Mesh(basix.ufl.element("Lagrange", name, 1,
                                                             shape=(gdim,))))


def _vertex_nodes(mesh: dolfinx.mesh.Mesh) -> np.ndarray:
    """The geometry node of each local vertex (owned, then ghosts)."""
    top = mesh.topology
    top.create_connectivity(0, top.dim)
    imap = top.index_map(0)
    vertices = np.arange(imap.size_local + imap.num_ghosts, dtype=np.int32)
    return dolfinx.mesh.entities_to_geometry(mesh, 0, vertices).reshape(-1)


def straight_mesh(mesh: dolfinx.mesh.Mesh) -> dolfinx.mesh.Mesh:
    """The first-order mesh through the vertices of ``mesh`` (itself where it is straight):
    the same Topology object, so cells, facets and their tags are numbered alike; the
    geometry nodes are the vertices, named by the curved mesh's input indices."""
    if mesh.geometry.cmaps[0].degree == 1:
        return mesh
    nodes = _vertex_nodes(mesh)
    node_to_vertex = np.full(mesh.geometry.x.shape[0], -1, dtype=np.int32)
    node_to_vertex[nodes] = np.arange(len(nodes), dtype=np.int32)
    nv = dolfinx.cpp.mesh.cell_num_entities(mesh.topology.cell_type, 0)
    dofmap = node_to_vertex[mesh.geometry.dofmaps[0][:, :nv]]     # first nodes: the vertices
    assert (dofmap >= 0).all()
    names = np.asarray(mesh.geometry.input_global_indices, dtype=np.int64)[nodes]
    gdim = mesh.geometry.dim
    return _mesh(mesh.comm, mesh.topology, mesh.geometry.x[nodes][:, :gdim], dofmap, names,
                 mesh.topology.index_map(0))


def _reference(x: np.ndarray, vertices: np.ndarray, levels: int) -> np.ndarray:
    """Reference coordinates ξ of points x (cells, k, gdim) in straight simplices with
    ``vertices`` (cells, d + 1, gdim), rounded to the dyadic grid 2^-levels they lie on."""
    J = np.transpose(vertices[:, 1:] - vertices[:, :1], (0, 2, 1))          # (cells, gdim, d)
    offset = np.transpose(x - vertices[:, :1], (0, 2, 1))                     # (cells, gdim, k)
    xi = np.transpose(np.linalg.solve(J, offset), (0, 2, 1)) if len(x) else \
        np.zeros(x.shape[:2] + (vertices.shape[1] - 1,))
    grid = 2.0 ** levels
    snapped = np.round(xi * grid) / grid
    off = float(np.abs(snapped - xi).max(initial=0.0))
    if off > 1e-8:
        raise GeometryError(f"nested refinement: a fine vertex lies {off:.3g} off the dyadic "
                            "grid of its parent cell (the meshes are not nested)")
    return snapped


def _barycentric(xi: np.ndarray) -> np.ndarray:
    return np.concatenate([1.0 - xi.sum(axis=-1, keepdims=True), xi], axis=-1)


def _names_after_split(comm, names: np.ndarray, parent_nodes: np.ndarray,
                       xi: np.ndarray) -> np.ndarray:
    """Names of the fine cells' geometry nodes (cells, d + 1) after one uniform split:
    a kept vertex keeps its parent node's name; an edge midpoint gets base + the rank of
    its ends' (sorted) name pair among all the level's pairs (collective)."""
    lam = _barycentric(xi)                                   # (cells, d + 1, d + 1)
    ends = np.argsort(-lam, axis=-1, kind="stable")[..., :2]  # the two largest weights
    top = np.take_along_axis(lam, ends, axis=-1)
    kept = np.isclose(top[..., 0], 1.0)
    midpoint = np.isclose(top[..., 0], 0.5) & np.isclose(top[..., 1], 0.5)
    if not np.all(kept | midpoint):
        raise GeometryError("nested refinement: a new vertex is not an edge's midpoint")
    pn = names[parent_nodes]                                 # (cells, d + 1) parents' names
    a = np.take_along_axis(pn, ends[..., 0], axis=-1)
    b = np.take_along_axis(pn, ends[..., 1], axis=-1)
    pairs = np.stack([np.minimum(a, b), np.maximum(a, b)], axis=-1)[midpoint]
    local = np.unique(pairs, axis=0) if len(pairs) else np.zeros((0, 2), np.int64)
    every = np.unique(np.concatenate(comm.allgather(local)), axis=0)
    base = comm.allreduce(int(names.max(initial=-1)), op=MPI.MAX) + 1
    out = np.where(kept, a, -1)
    if len(pairs):                # every: sorted rows, so their keys are sorted too
        width = int(every[:, 1].max()) + 1
        out[midpoint] = base + np.searchsorted(every[:, 0] * width + every[:, 1],
                                               pairs[:, 0] * width + pairs[:, 1])
    return out


@dataclass(frozen=True)
class NestedMesh:
    """``fine`` (a Domain with the coarse one's region names) refined ``levels`` times from
    ``coarse``; ``parent[c]`` the local coarse cell holding local fine cell c (owned and
    ghost cells), ``xi[c, k]`` the reference coordinates in that parent of the fine
    cell's k-th vertex (its k-th geometry node, where its k-th P1 dof sits)."""

    coarse: Domain
    fine: Domain
    levels: int
    parent: np.ndarray
    xi: np.ndarray


def refine(domain: Domain, levels: int) -> NestedMesh:
    """``domain`` refined uniformly ``levels`` (≥ 1) times (see the module). Collective."""
    if not (isinstance(levels, int) and not isinstance(levels, bool) and levels >= 1):
        raise GeometryError(f"refinement levels must be an integer >= 1, got {levels!r}")
    mesh = domain.mesh
    if mesh.topology.cell_type not in (dolfinx.mesh.CellType.triangle,
                                       dolfinx.mesh.CellType.tetrahedron):
        raise GeometryError(f"nested refinement needs simplices, not the "
                            f"{mesh.topology.cell_type.name} of {domain.source}")
    comm, tdim = mesh.comm, mesh.topology.dim
    straight = straight_mesh(mesh)
    gdim = mesh.geometry.dim
    names = np.asarray(straight.geometry.input_global_indices, dtype=np.int64)
    tags = dict(domain.tags)
    current, parent = straight, None
    for _ in range(levels):
        current.topology.create_entities(1)
        # partitioner None: each fine cell on its parent's rank, no ghost cells (as the
        # coarse mesh has none), so the parent map covers every local cell
        fine, pc, pf = dolfinx.mesh.refine(
            current, partitioner=None,
            option=dolfinx.mesh.RefinementOption.parent_cell_and_facet)
        fine.topology.create_entities(tdim - 1)
        fine.topology.create_connectivity(tdim, tdim - 1)
        if len(pc) != _n_cells(fine):
            raise GeometryError("nested refinement: the parent map does not cover the fine "
                                "mesh's local cells (a ghosted mesh?)")
        # refine's parent map is in the order the cells were made, before the new mesh
        # reordered them: local cell i was made (original_cell_index[i] - offset)-th
        made = (np.asarray(fine.topology.original_cell_index, dtype=np.int64)
                - fine.topology.index_map(tdim).local_range[0])
        pc_made = pc
        pc = np.asarray(pc, dtype=np.int32)[made]
        moved = {}
        for dim, t in tags.items():
            if dim == tdim:
                moved[dim] = dolfinx.mesh.transfer_meshtag(t, fine, pc_made)
            elif dim == tdim - 1:               # (it reorders them itself)
                moved[dim] = dolfinx.mesh.transfer_meshtag(t, fine, pc_made, pf)
        tags = moved
        g, gc = fine.geometry, current.geometry
        fine_nodes, parent_nodes = g.dofmaps[0], gc.dofmaps[0][pc]
        xi = _reference(g.x[fine_nodes][..., :gdim], gc.x[parent_nodes][..., :gdim], 1)
        node_names = _names_after_split(comm, names, parent_nodes, xi)
        names = np.full(g.x.shape[0], -1, dtype=np.int64)
        names[fine_nodes.reshape(-1)] = node_names.reshape(-1)
        parent = pc if parent is None else parent[pc]
        current = fine
    g = current.geometry
    fine_nodes = g.dofmaps[0]
    top_vertices = straight.geometry.x[straight.geometry.dofmaps[0][parent]][..., :gdim]
    xi = _reference(g.x[fine_nodes][..., :gdim], top_vertices, levels)
    x = g.x[:, :gdim].copy()
    cmap = mesh.geometry.cmaps[0]
    if cmap.degree > 1:               # onto the curved coarse geometry, x = Σ φ_k(ξ) X_k
        element = basix.create_element(basix.ElementFamily.P, mesh.basix_cell(), cmap.degree,
                                       basix.LagrangeVariant(cmap.variant))
        phi = element.tabulate(0, xi.reshape(-1, tdim))[0, :, :, 0]       # (points, nodes)
        X = mesh.geometry.x[mesh.geometry.dofmaps[0][parent]][..., :gdim]  # (cells, nodes, gdim)
        curved = np.einsum("cpk,ckd->cpd", phi.reshape(len(parent), tdim + 1, -1), X)
        x[fine_nodes.reshape(-1)] = curved.reshape(-1, gdim)
    if (names < 0).any():
        raise GeometryError("nested refinement: a fine vertex was left without a name")
    final = _mesh(comm, current.topology, x, fine_nodes, names, g.index_map())
    final.topology.create_connectivity(tdim - 1, tdim)     # (a region's dofs need it)
    source = f"{domain.source}, refined {levels}×"
    return NestedMesh(domain, Domain(final, source, tags, dict(domain.regions)), levels,
                      parent, xi)


def _n_cells(mesh) -> int:
    imap = mesh.topology.index_map(mesh.topology.dim)
    return imap.size_local + imap.num_ghosts
