"""Scroll-wave filaments: the 3D analogue of the spiral tips of :mod:`mefx.analysis.tips`,
the curves where u = u_iso and ∂u/∂t = 0, found on P1 tetrahedra.

On a P1 tetrahedron f = u − u_iso and g = ∂u/∂t are affine, so {f = 0} ∩ {g = 0} is the
line where two planes meet, clipped to the cell: a segment or nothing (where ∇f ∥ ∇g,
|∇f × ∇g| ≤ ``parallel`` |∇f| |∇g|, the cell counts as holding none). The segment's ends
are where the line pierces the cell's faces. On a face with vertex values F, G the
conditions Σ λ_i F_i = 0, Σ λ_i G_i = 0, Σ λ_i = 1 in barycentric λ have the solution
λ = (F × G) / Σ(F × G), the closed form of the tips on a triangle; the face holds the
point when every λ_i ≥ −tol. So the segments are exact for the P1 fields (to round-off):
a filament of affine fields is found exactly, that of smooth fields to O(h²).

A point is keyed by the face's three global vertex ids, ascending, or, when it lies on an
edge or a vertex (λ_i ≤ tol), by that edge's or vertex's ids padded in front with −1, so
every cell that reaches the point names it alike; each face is solved with its vertices in
ascending order, so two cells sharing a face get the same point bit for bit. Points of one
cell closer than ``merge`` × (the shortest edge of the cells solved) are one: a cell the
line crosses has two, a cell it only touches (at an edge or vertex) one, and no segment.
The segments, joined at shared points, make polylines: open ones end on the boundary (or
at a cell left out as degenerate), closed ones are rings.

A filament runs along ∇f × ∇g, the 3D version of a tip's charge: f = r cos(θ − ωt),
g = ωr sin(θ − ωt) about the z axis have ∇f × ∇g = ω e_z, so the wave turns
counter-clockwise about the filament's direction. Positions are in the reference frame X.
"""

from __future__ import annotations

import copy
import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from mefx.analysis.base import Outputs, RunFolder
from mefx.analysis.sampling import FrontSampler
from mefx.io import names
from mefx.io.names import FILAMENTS_COLUMNS

# the face opposite each vertex of a tetrahedron
_FACES = np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]])
_PAIRS = [(i, j) for i in range(4) for j in range(i + 1, 4)]


def _straddles(v: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Per cell: the nodal field v changes sign on it or touches zero."""
    vals = v[cells]
    return ~(np.all(vals > 0, axis=1) | np.all(vals < 0, axis=1))


def _gradients(p: np.ndarray, values: np.ndarray) -> np.ndarray:
    """∇ of the affine interpolant on each tetrahedron: p (K, 4, 3), values (K, 4) → (K, 3)."""
    edges = p[:, 1:] - p[:, :1]
    return np.linalg.solve(edges, (values[:, 1:] - values[:, :1])[..., None])[..., 0]


def _groups(points: np.ndarray, radius: float) -> np.ndarray:
    """Single-linkage labels: points closer than ``radius`` share a label."""
    n = len(points)
    pairs = cKDTree(points).query_pairs(radius, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[1]


def _segments(coords, cells, f, g, tol: float, merge: float, parallel: float):
    """:func:`cell_segments` and the merge distance it used."""
    coords = np.asarray(coords, dtype=float)
    cells = np.asarray(cells)
    f, g = np.asarray(f, dtype=float), np.asarray(g, dtype=float)
    if coords.ndim != 2 or coords.shape[1] != 3 or cells.ndim != 2 or cells.shape[1] != 4:
        raise ValueError("filaments need coords (N, 3) and tetrahedra (M, 4), got "
                         f"{coords.shape} and {cells.shape}")
    empty = np.empty((0, 2, 3)), np.empty((0, 2, 3), dtype=np.int64), 0.0
    cand = np.flatnonzero(_straddles(f, cells))
    cand = cand[_straddles(g, cells[cand])]
    if not len(cand):
        return empty
    c = cells[cand]
    p = coords[c]
    scale = merge * float(np.linalg.norm(p[:, [1, 2, 3, 2, 3, 3]] - p[:, [0, 0, 0, 1, 1, 2]],
                                         axis=2).min())
    gf, gg = _gradients(p, f[c]), _gradients(p, g[c])
    axis = np.cross(gf, gg)
    norm = lambda v: np.linalg.norm(v, axis=-1)   # noqa: E731
    ok = norm(axis) > parallel * norm(gf) * norm(gg)
    c, axis = c[ok], axis[ok]

    ids = np.sort(c[:, _FACES], axis=2).astype(np.int64)            # (K, 4, 3)
    F, G = f[ids], g[ids]
    lam = np.cross(F, G)
    s = lam.sum(axis=2)
    solvable = np.abs(s) > 1e-12 * norm(F) * norm(G)
    lam = lam / np.where(solvable, s, 1.0)[..., None]
    hit = solvable & np.all(lam >= -tol, axis=2)
    lam = np.where(hit[..., None], np.where(lam > tol, lam, 0.0), 1.0)
    lam /= lam.sum(axis=2, keepdims=True)
    keys = np.sort(np.where(lam > 0, ids, -1), axis=2)
    pts = np.einsum("kfi,kfij->kfj", lam, coords[ids])

    # a line meets a convex cell's boundary at two points (one on an edge is found by the
    # two faces there, a vertex by three): the two found farthest apart are the segment's
    # ends, and a cell the line only touches has them within the merge distance
    dist = np.stack([np.where(hit[:, i] & hit[:, j],
                              np.linalg.norm(pts[:, i] - pts[:, j], axis=1), -1.0)
                     for i, j in _PAIRS], axis=1)
    best = np.argmax(dist, axis=1)
    crossed = np.flatnonzero(dist[np.arange(len(dist)), best] > scale)
    if not len(crossed):
        return empty
    ij = np.array(_PAIRS)[best[crossed]]
    a, b = ij[:, 0], ij[:, 1]
    seg = np.stack([pts[crossed, a], pts[crossed, b]], axis=1)
    key = np.stack([keys[crossed, a], keys[crossed, b]], axis=1)
    flip = np.einsum("kj,kj->k", seg[:, 1] - seg[:, 0], axis[crossed]) < 0
    seg[flip], key[flip] = seg[flip][:, ::-1], key[flip][:, ::-1]
    return seg, key, scale


def cell_segments(coords: np.ndarray, cells: np.ndarray, f: np.ndarray, g: np.ndarray,
                  tol: float = 1e-9, merge: float = 1e-6,
                  parallel: float = 1e-10) -> tuple[np.ndarray, np.ndarray]:
    """Each tetrahedron's piece of {f = 0} ∩ {g = 0} for nodal P1 fields f, g (N,).

    Returns ``segments`` (k, 2, 3), each from its first to its second end along ∇f × ∇g,
    and ``face_keys`` (k, 2, 3), the key of each end: the ascending global vertex ids of
    the face, edge or vertex it lies on, edge and vertex keys padded in front with −1.
    Only cells on which both f and g change sign or touch zero are solved; ``tol`` is the
    barycentric tolerance for a point on a face's boundary, ``merge`` (× shortest edge) the
    distance below which two points of a cell are one, ``parallel`` the relative
    |∇f × ∇g| below which a cell holds no filament (module docstring). A segment lying in a
    face shared by two cells is returned by both.
    """
    seg, key, _ = _segments(coords, cells, f, g, tol, merge, parallel)
    return seg, key


@dataclass(frozen=True, eq=False)
class Filament:
    """One filament: ``points`` (m, 3) in order along ∇f × ∇g; ``closed`` when it is a ring
    (the last point then joins the first, which is not repeated); ``length`` in cm."""

    points: np.ndarray
    closed: bool
    length: float = field(init=False)

    def __post_init__(self):
        pts = np.array(self.points, dtype=float).reshape(-1, 3)
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "length", float(np.linalg.norm(
            self.segments[:, 1] - self.segments[:, 0], axis=1).sum()))

    def __len__(self) -> int:
        return len(self.points)

    @property
    def segments(self) -> np.ndarray:
        """(m − 1, 2, 3) consecutive pairs of points, (m, 2, 3) for a ring."""
        nxt = np.roll(self.points, -1, axis=0) if self.closed else self.points[1:]
        return np.stack([self.points[: len(nxt)], nxt], axis=1)

    @property
    def centroid(self) -> np.ndarray:
        """The centre of mass of the curve (segment midpoints weighted by length)."""
        seg = self.segments
        w = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1)
        if not w.sum() > 0:
            return self.points.mean(axis=0)
        return (w[:, None] * seg.mean(axis=1)).sum(axis=0) / w.sum()

    @property
    def ends(self) -> np.ndarray | None:
        """First and last point (2, 3) of an open filament; None for a ring."""
        return None if self.closed else self.points[[0, -1]]

    def as_dict(self) -> dict:
        return {"closed": self.closed, "length_cm": self.length,
                "centroid_cm": [float(v) for v in self.centroid], "points": len(self)}


def _walk(edges: np.ndarray, n: int) -> list[tuple[list[int], bool, int]]:
    """Polylines through an undirected graph of ``n`` nodes: (nodes, closed, orientation),
    orientation = (steps along the edges' own direction) − (steps against it). Open lines
    run between nodes of degree ≠ 2; what is left is rings."""
    adj: list[list[int]] = [[] for _ in range(n)]
    for e, (a, b) in enumerate(edges.tolist()):
        adj[a].append(e)
        adj[b].append(e)
    deg = np.array([len(x) for x in adj])
    used = np.zeros(len(edges), dtype=bool)

    def follow(node: int, e: int):
        path, turn = [node], 0
        while True:
            used[e] = True
            a, b = edges[e]
            turn += 1 if node == a else -1
            node = int(b if node == a else a)
            path.append(node)
            nxt = [x for x in adj[node] if not used[x]] if deg[node] == 2 else []
            if not nxt:
                return path, path[0] == path[-1], turn
            e = nxt[0]

    out = []
    for v in np.flatnonzero(deg != 2):
        for e in adj[v]:
            if not used[e]:
                out.append(follow(int(v), e))
    for e in range(len(edges)):
        if not used[e]:
            out.append(follow(int(edges[e][0]), e))
    return out


def find_filaments(coords: np.ndarray, cells: np.ndarray, f: np.ndarray, g: np.ndarray,
                   min_length: float = 0.0, tol: float = 1e-9, merge: float = 1e-6,
                   parallel: float = 1e-10) -> list[Filament]:
    """The filaments {f = 0} ∩ {g = 0} of nodal P1 fields on tetrahedra, longest first;
    those shorter than ``min_length`` cm are dropped (other arguments: :func:`cell_segments`).

    The segments of :func:`cell_segments` are joined where they share an end's key; ends
    whose keys differ but which lie closer than the merge distance (a point within ``tol``
    of an edge, seen as on it from one face and not from the other) are joined too. Where
    more than two segments meet (only in degenerate cases) the filaments end there.
    """
    seg, key, scale = _segments(coords, cells, f, g, tol, merge, parallel)
    if not len(seg):
        return []
    _, first, inv = np.unique(key.reshape(-1, 3), axis=0, return_index=True,
                              return_inverse=True)
    pts = seg.reshape(-1, 3)[first]
    label = _groups(pts, scale)
    node = label[inv.reshape(-1)].reshape(-1, 2)
    _, nodes_first = np.unique(label, return_index=True)
    pts = pts[nodes_first]
    node = node[node[:, 0] != node[:, 1]]
    # a segment in a face shared by two cells comes twice
    node = node[np.sort(np.unique(np.sort(node, axis=1), axis=0, return_index=True)[1])]
    out = []
    for path, closed, turn in _walk(node, len(pts)):
        if turn < 0:
            path = path[::-1]
        fil = Filament(pts[path[:-1] if closed else path], bool(closed))
        if fil.length >= min_length:
            out.append(fil)
    return sorted(out, key=lambda fl: -fl.length)


class ScrollFilaments(FrontSampler, Outputs):
    """Observer: the filaments of u every ``every`` steps from ``t_from`` on, the 3D
    counterpart of :class:`mefx.analysis.tips.SpiralTips`.

    ∂u/∂t is (u^{n} − u^{n−1})/Δt of the last step. Rank 0 finds the filaments (longer
    than ``min_length`` cm) on the gathered mesh; each sample keeps t, their number, their
    total length and each one's centroid, length and closed flag (``frames``; filament
    ids are the order within a sample, longest first, not identities over time), and
    ``last`` holds the :class:`Filament` list of the latest sample on rank 0. ``finish``
    returns the same JSON-able dict on every rank and fills ``series`` and ``frames``
    everywhere.
    """

    def __init__(self, u_iso: float = 0.5, every: int = 10, t_from: float = 0.0,
                 min_length: float = 0.0, label: str = "scroll_filaments"):
        super().__init__(every, t_from)
        self.u_iso = u_iso
        self.min_length, self.label = min_length, label
        self.frames: list[dict] = []
        self.series: dict[str, list] = {"t_ms": [], "filaments": [], "length_cm": [], "V_max": []}
        self.last: list[Filament] = []

    def start(self, sim):
        super().start(sim)
        self._root = sim.gatherer.is_root

    def checkpoint_state(self) -> dict:
        """The last u (a field) and rank 0's frames and series."""
        from mefx.io.checkpoint import Nodal

        return {"u_old": Nodal(self._V, self._u_old), "frames": copy.deepcopy(self.frames),
                "series": {k: list(v) for k, v in self.series.items()}}

    def restore_state(self, state: dict) -> None:
        self._u_old[:] = state["u_old"]
        if self._root:                      # the samples live on rank 0
            self.frames = copy.deepcopy(state["frames"])
            series = names.upgraded(state["series"], names.FILAMENTS_SERIES)   # older too
            self.series = {k: list(v) for k, v in series.items()}

    def _sample(self, sim, u, dudt):
        gth = sim.gatherer
        ug = gth.gather(u)
        dudt = gth.gather(dudt)
        if not gth.is_root:
            return
        fils = find_filaments(gth.coords, gth.cells, ug - self.u_iso, dudt, self.min_length)
        self.last = fils
        self.frames.append({"t": float(sim.t),
                            "length_cm": [fl.length for fl in fils],
                            "centroid_cm": [[float(v) for v in fl.centroid] for fl in fils],
                            "closed": [fl.closed for fl in fils]})
        self.series["t_ms"].append(float(sim.t))
        self.series["filaments"].append(len(fils))
        self.series["length_cm"].append(float(sum(fl.length for fl in fils)))
        self.series["V_max"].append(float(ug.max()))

    def finish(self, sim):
        out = None
        if sim.gatherer.is_root:
            n = np.asarray(self.series["filaments"], dtype=int)
            total = np.asarray(self.series["length_cm"], dtype=float)
            out = {self.label: {
                "u_iso": self.u_iso, "every_steps": self.every, "t_from_ms": self.t_from,
                "min_length_cm": self.min_length, "samples": len(n),
                "filaments_last": int(n[-1]) if len(n) else 0,
                "filaments_max": int(n.max()) if len(n) else 0,
                "filaments_mean": float(n.mean()) if len(n) else 0.0,
                "fraction_with_filaments": float(np.mean(n > 0)) if len(n) else 0.0,
                "length_last_cm": float(total[-1]) if len(n) else 0.0,
                "length_mean_cm": float(total.mean()) if len(n) else 0.0,
                "length_max_cm": float(total.max()) if len(n) else 0.0,
                "series": {k: list(v) for k, v in self.series.items()},
                "frames": copy.deepcopy(self.frames),
            }}
        out = sim.comm.bcast(out, root=0)
        self.series = {k: list(v) for k, v in out[self.label]["series"].items()}
        self.frames = copy.deepcopy(out[self.label]["frames"])
        return out

    def write_outputs(self, run: RunFolder) -> None:
        """filaments.csv and filaments.png in the run folder (rank 0)."""
        from mefx.io import figures

        self.write_csv(run.folder / "filaments.csv")
        figures.filaments(run.folder / "filaments.png", self.series, self.frames, run.lo, run.hi)

    def write_csv(self, path: Path) -> None:
        """One row per filament and sample: t_ms, filament_id (its rank by length within
        the sample), length_cm, cx, cy, cz (centroid, cm); rank 0 writes."""
        if not getattr(self, "_root", True):
            return
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(FILAMENTS_COLUMNS)
            for fr in self.frames:
                for k, (length, c) in enumerate(zip(fr["length_cm"], fr["centroid_cm"])):
                    w.writerow([f"{fr['t']:.10g}", k, f"{length:.10g}", *(f"{v:.10g}" for v in c)])
