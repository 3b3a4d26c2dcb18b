"""Spiral tips (docs: model, §Measurements; Fenton & Karma 1998): the points where u = u_iso
(0.5) and ∂u/∂t = 0, tracked over time into trajectories.

On a P1 triangle f = u − u_iso and g = ∂u/∂t (nodal (u^{n+1} − u^n)/Δt) are linear, so in
barycentric coordinates λ the conditions Σ λ_i f_i = 0, Σ λ_i g_i = 0, Σ λ_i = 1 have the
unique solution λ = (F × G) / Σ(F × G) (F, G the vertex values), unless f and g are
parallel there. The triangle holds a tip when every λ_i ≥ −tol; points found by two
triangles (on a shared edge or vertex) are merged. Positions are in the reference frame
X; with a nodal displacement φ the same weights give the deformed x = X + φ(X).
"""

from __future__ import annotations

import copy
import csv
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from mefx.analysis.base import Outputs, RunFolder
from mefx.analysis.sampling import FrontSampler
from mefx.io import names
from mefx.io.names import TIPS_COLUMNS


def _groups(points: np.ndarray, radius: float) -> np.ndarray:
    """Single-linkage labels: points closer than ``radius`` share a label."""
    n = len(points)
    pairs = cKDTree(points).query_pairs(radius, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[1]


def _straddles(v: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Per triangle: the nodal field v changes sign on it or touches zero."""
    pos, neg = v > 0, v < 0
    c0, c1, c2 = cells.T
    return ~((pos[c0] & pos[c1] & pos[c2]) | (neg[c0] & neg[c1] & neg[c2]))


def _gradients(p: np.ndarray, values: np.ndarray) -> np.ndarray:
    """∇ of the linear interpolant on each triangle: p (K, 3, 2), values (K, 3) → (K, 2)."""
    a, b = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    d1, d2 = values[:, 1] - values[:, 0], values[:, 2] - values[:, 0]
    det = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    grad = np.stack([b[:, 1] * d1 - a[:, 1] * d2, a[:, 0] * d2 - b[:, 0] * d1], axis=1)
    return grad / det[:, None]


@dataclass(frozen=True)
class TipLocations:
    """Tips of one frame: the triangle holding each, its barycentric weights, X (K, 2);
    ``charge`` = sign det[∇f, ∇g] (+1: the wave turns counter-clockwise about the tip, as
    f = r cos(θ − ωt), g = ωr sin(θ − ωt) have det[∇f, ∇g] = ω), and ``angle``, the
    direction of ∇u at the tip (rad), which turns once per rotation of the wave."""

    triangles: np.ndarray
    weights: np.ndarray
    reference: np.ndarray
    charge: np.ndarray
    angle: np.ndarray

    def __len__(self) -> int:
        return len(self.triangles)

    def _take(self, idx, charge=None) -> "TipLocations":
        return TipLocations(self.triangles[idx], self.weights[idx], self.reference[idx],
                            self.charge[idx] if charge is None else charge, self.angle[idx])

    def interpolate(self, cells: np.ndarray, nodal: np.ndarray) -> np.ndarray:
        """A nodal field (N,) or (N, k) at the tips, with the tips' own P1 weights."""
        vals = np.asarray(nodal)[np.asarray(cells)[self.triangles]]
        w = self.weights if vals.ndim == 2 else self.weights[..., None]
        return np.sum(w * vals, axis=1)

    def deformed(self, cells: np.ndarray, displacement: np.ndarray | None) -> np.ndarray:
        """x = X + φ(X) at the tips; X itself without a displacement."""
        if displacement is None:
            return self.reference.copy()
        return self.reference + self.interpolate(cells, np.asarray(displacement)[:, :2])

    def clustered(self, radius: float) -> "TipLocations":
        """One tip per group of tips closer than ``radius`` (single linkage) whose charges do
        not cancel: on a coarse mesh the two zero lines may cross 3 (or 5) times near one
        tip, and a group of net charge 0 is a pair of crossings, not a tip. The member kept
        is the one of the net sign nearest the group's centroid; it carries the net charge."""
        if len(self) < 2:
            return self
        label = _groups(self.reference, radius)
        keep, charge = [], []
        for c in np.unique(label):
            members = np.flatnonzero(label == c)
            q = int(self.charge[members].sum())
            if q == 0:
                continue
            same = members[np.sign(self.charge[members]) == np.sign(q)]
            centre = self.reference[members].mean(axis=0)
            keep.append(same[np.argmin(np.sum((self.reference[same] - centre) ** 2, axis=1))])
            charge.append(q)
        return self._take(np.asarray(keep, dtype=int), np.asarray(charge, dtype=int))


def locate_tips(coords: np.ndarray, cells: np.ndarray, f: np.ndarray, g: np.ndarray,
                tol: float = 1e-9, merge: float = 1e-6) -> TipLocations:
    """All points of the P1 mesh where the nodal fields f and g both vanish.

    Only triangles on which both f and g change sign or touch zero are solved. ``tol``:
    barycentric tolerance for a point on a triangle's boundary; ``merge``: points closer
    than ``merge`` × (shortest edge of the candidate triangles) are one tip.
    """
    coords, cells = np.asarray(coords)[:, :2], np.asarray(cells)
    f, g = np.asarray(f), np.asarray(g)
    cand = np.flatnonzero(_straddles(f, cells))
    cand = cand[_straddles(g, cells[cand])]
    F, G = f[cells[cand]], g[cells[cand]]
    lam = np.cross(F, G)
    s = lam.sum(axis=1)
    ok = np.abs(s) > 1e-12 * np.linalg.norm(F, axis=1) * np.linalg.norm(G, axis=1)
    lam = lam[ok] / s[ok, None]
    inside = np.all(lam >= -tol, axis=1)
    sel = np.flatnonzero(ok)[inside]
    tri, lam = cand[sel], np.clip(lam[inside], 0.0, None)
    lam /= lam.sum(axis=1, keepdims=True)
    p = coords[cells[tri]]
    gf, gg = _gradients(p, F[sel]), _gradients(p, G[sel])
    charge = np.sign(gf[:, 0] * gg[:, 1] - gf[:, 1] * gg[:, 0]).astype(int)
    angle = np.arctan2(gf[:, 1], gf[:, 0])
    X = np.einsum("ki,kij->kj", lam, p)
    out = TipLocations(tri, lam, X, charge, angle)
    if len(tri) > 1:
        edges = np.linalg.norm(p - np.roll(p, 1, axis=1), axis=2)
        label = _groups(X, merge * float(edges.min()))
        out = out._take(np.unique(label, return_index=True)[1])
    return out


def find_tips(coords: np.ndarray, cells: np.ndarray, f: np.ndarray, g: np.ndarray,
              tol: float = 1e-9) -> np.ndarray:
    """Reference positions (K, 2) of the points where f = g = 0 (see :func:`locate_tips`)."""
    return locate_tips(coords, cells, f, g, tol).reference


@dataclass(frozen=True)
class RotationEstimate:
    """Mean angular velocity ω of an angle θ(t): the least-squares slope of unwrapped θ,
    period 2π/abs(ω); ``direction`` +1 counter-clockwise, −1 clockwise; ``turns`` =
    abs(θ(t_end) − θ(t_0)) / 2π (below ~1 the period is a guess)."""

    period_ms: float | None
    direction: int
    turns: float
    method: str

    def as_dict(self) -> dict:
        return {"period_ms": self.period_ms, "direction": self.direction,
                "turns": self.turns, "method": self.method}


def rotation_period(t: np.ndarray, angle: np.ndarray,
                    method: str = "orientation") -> RotationEstimate:
    """Period of a rotation from samples of its angle (rad; unwrapped here; t in ms).

    Needs less than half a turn between samples."""
    t, theta = np.asarray(t, float), np.unwrap(np.asarray(angle, float))
    if len(t) < 3 or t[-1] <= t[0]:
        return RotationEstimate(None, 0, 0.0, method)
    omega = np.polyfit(t, theta, 1)[0]
    period = float(2 * np.pi / abs(omega)) if omega != 0 else None
    turns = float(abs(theta[-1] - theta[0]) / (2 * np.pi))
    return RotationEstimate(period, int(np.sign(omega)), turns, method)


def orbit_angle(xy: np.ndarray) -> np.ndarray:
    """Polar angle of each position about the centroid of all of them."""
    xy = np.asarray(xy, float)
    c = xy.mean(axis=0)
    return np.arctan2(xy[:, 1] - c[1], xy[:, 0] - c[0])


@dataclass(frozen=True)
class Trajectory:
    """One tip over time: ``t`` (n,), reference ``X`` and deformed ``x`` (n, 2), the
    direction of ∇u at the tip, ``angle`` (n,; NaN when unknown) and its ``charge``."""

    tip_id: int
    t: np.ndarray
    X: np.ndarray
    x: np.ndarray
    angle: np.ndarray
    charge: int = 0

    @property
    def duration_ms(self) -> float:
        return float(self.t[-1] - self.t[0]) if len(self.t) else 0.0

    def rotation(self, method: str = "orientation", frame: str = "reference") -> RotationEstimate:
        """``orientation``: the turning of ∇u at the tip, the rotation period of the wave
        itself (a meandering tip's path has other periods); ``orbit``: the polar angle of
        the tip about the trajectory's centroid, the period of a circular core's orbit."""
        if method == "orientation":
            return rotation_period(self.t, self.angle, method)
        if method == "orbit":
            return rotation_period(self.t, orbit_angle(self.X if frame == "reference" else self.x),
                                   method)
        raise ValueError(f"method must be 'orientation' or 'orbit', got {method!r}")

    def summary(self) -> dict:
        lo, hi = self.X.min(axis=0), self.X.max(axis=0)
        return {"tip_id": self.tip_id, "charge": self.charge, "t_first_ms": float(self.t[0]),
                "t_last_ms": float(self.t[-1]), "points": len(self.t),
                "bbox_reference_cm": [float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])],
                "rotation": self.rotation().as_dict()}


class TipTracker:
    """Links tips of successive frames into trajectories.

    Each frame's tips are assigned to the live tracks by minimum total distance (in the
    reference frame); a pair counts only when closer than ``max_jump`` cm and of the same
    charge (when charges are given). An unmatched tip starts a new id; a track unmatched
    for more than ``max_gap`` frames ends.
    """

    def __init__(self, max_jump: float = 0.5, max_gap: int = 2):
        self.max_jump, self.max_gap = max_jump, max_gap
        self._tracks: list[dict] = []
        self._live: list[int] = []

    def add(self, t: float, X: np.ndarray, x: np.ndarray | None = None,
            angle: np.ndarray | None = None, charge: np.ndarray | None = None) -> np.ndarray:
        """Add one frame; returns the id of each tip."""
        X = np.asarray(X, float).reshape(-1, 2)
        x = X if x is None else np.asarray(x, float).reshape(-1, 2)
        angle = np.full(len(X), np.nan) if angle is None else np.asarray(angle, float)
        charge = np.zeros(len(X), int) if charge is None else np.asarray(charge, int)
        ids = np.full(len(X), -1, dtype=int)
        live = self._live
        if live and len(X):
            last = np.array([self._tracks[k]["X"][-1] for k in live])
            q = np.array([self._tracks[k]["charge"] for k in live])
            d = np.linalg.norm(last[:, None, :] - X[None, :, :], axis=2)
            allowed = (d < self.max_jump) & (q[:, None] == charge[None, :])
            rows, cols = linear_sum_assignment(np.where(allowed, d, 1e6 * (1.0 + self.max_jump)))
            for r, c in zip(rows, cols):
                if allowed[r, c]:
                    ids[c] = live[r]
        for j in np.flatnonzero(ids < 0):
            self._tracks.append({"t": [], "X": [], "x": [], "angle": [], "charge": int(charge[j]),
                                 "missed": 0})
            ids[j] = len(self._tracks) - 1
        for j, k in enumerate(ids):
            tr = self._tracks[k]
            tr["t"].append(float(t))
            tr["X"].append(X[j])
            tr["x"].append(x[j])
            tr["angle"].append(float(angle[j]))
            tr["missed"] = 0
        matched = set(ids.tolist())
        still = []
        for k in live:
            if k not in matched:
                self._tracks[k]["missed"] += 1
                if self._tracks[k]["missed"] <= self.max_gap:
                    still.append(k)
        self._live = still + ids.tolist()
        return ids

    def state(self) -> dict:
        return {"tracks": copy.deepcopy(self._tracks), "live": list(self._live)}

    def restore(self, state: dict) -> None:
        self._tracks = copy.deepcopy(state["tracks"])
        self._live = list(state["live"])

    @property
    def trajectories(self) -> list[Trajectory]:
        return [Trajectory(k, np.array(tr["t"]), np.array(tr["X"]).reshape(-1, 2),
                           np.array(tr["x"]).reshape(-1, 2), np.array(tr["angle"]), tr["charge"])
                for k, tr in enumerate(self._tracks)]


class SpiralTips(FrontSampler, Outputs):
    """Observer: the tips of u every ``every`` steps from ``t_from`` on
    (docs: model, §Measurements).

    ∂u/∂t is (u^{n} − u^{n−1})/Δt of the last step. Every sample counts the raw crossings
    (``tips_raw``) and the tips left after :meth:`TipLocations.clustered` with radius
    ``cluster`` cm (default: twice the longest mesh edge), which are the ones tracked and
    counted as ``tips``. On rank 0 it keeps ``frames`` (t, X, x, charge per sample) and a
    :class:`TipTracker`; ``displacement(sim)``, when given, returns the local nodal
    displacement (n_local, 2) for the deformed positions x. ``finish`` returns the same
    dict on every rank (and fills ``series`` everywhere, ``trajectories`` on rank 0).
    """

    def __init__(self, u_iso: float = 0.5, every: int = 10, t_from: float = 0.0,
                 displacement: Callable | None = None, cluster: float | None = None,
                 max_jump: float = 0.5, max_gap: int = 2, label: str = "spiral_tips"):
        super().__init__(every, t_from)
        self.u_iso = u_iso
        self.displacement, self.cluster, self.label = displacement, cluster, label
        self.tracker = TipTracker(max_jump, max_gap)
        self.frames: list[tuple[float, np.ndarray, np.ndarray, np.ndarray]] = []
        self.series: dict[str, list] = {"t_ms": [], "tips": [], "tips_raw": [], "V_max": []}
        self.trajectories: list[Trajectory] = []

    def start(self, sim):
        super().start(sim)
        gth = sim.gatherer
        self._root = gth.is_root
        if gth.is_root and self.cluster is None:
            p = gth.coords[gth.cells]
            self.cluster = 2.0 * float(np.linalg.norm(p - np.roll(p, 1, axis=1), axis=2).max())
        self.cluster = sim.comm.bcast(self.cluster, root=0)

    def write_outputs(self, run: RunFolder) -> None:
        """tips.csv and tips.png in the run folder (rank 0)."""
        from mefx.io import figures

        write_tips_csv(run.folder / "tips.csv", self.trajectories)
        figures.tip_trajectories(self.trajectories, run.folder / "tips.png",
                                 tuple((run.hi - run.lo)[:2]))

    def checkpoint_state(self) -> dict:
        """The last u (a field) and rank 0's frames, series and tracks."""
        from mefx.io.checkpoint import Nodal

        return {"u_old": Nodal(self._V, self._u_old), "frames": list(self.frames),
                "series": {k: list(v) for k, v in self.series.items()},
                "tracker": self.tracker.state()}

    def restore_state(self, state: dict) -> None:
        self._u_old[:] = state["u_old"]
        if self._root:                      # the samples live on rank 0
            self.frames = [tuple(f) for f in state["frames"]]
            series = names.upgraded(state["series"], names.TIPS_SERIES)   # older ones too
            self.series = {k: list(v) for k, v in series.items()}
            self.tracker.restore(state["tracker"])

    def _sample(self, sim, u, dudt):
        gth = sim.gatherer
        ug = gth.gather(u)
        dudt = gth.gather(dudt)
        phi = gth.gather(np.asarray(self.displacement(sim))) if self.displacement else None
        if not gth.is_root:
            return
        raw = locate_tips(gth.coords, gth.cells, ug - self.u_iso, dudt)
        loc = raw.clustered(self.cluster)
        x = loc.deformed(gth.cells, phi)
        self.frames.append((sim.t, loc.reference, x, loc.charge))
        self.tracker.add(sim.t, loc.reference, x, loc.angle, loc.charge)
        self.series["t_ms"].append(float(sim.t))
        self.series["tips"].append(len(loc))
        self.series["tips_raw"].append(len(raw))
        self.series["V_max"].append(float(ug.max()))

    def finish(self, sim):
        out = None
        if sim.gatherer.is_root:
            self.trajectories = self.tracker.trajectories
            n = np.asarray(self.series["tips"], dtype=int)
            out = {self.label: {
                "u_iso": self.u_iso, "every_steps": self.every, "t_from_ms": self.t_from,
                "cluster_cm": self.cluster, "samples": len(n),
                "tips_last": int(n[-1]) if len(n) else 0,
                "tips_max": int(n.max()) if len(n) else 0,
                "tips_mean": float(n.mean()) if len(n) else 0.0,
                "fraction_with_tips": float(np.mean(n > 0)) if len(n) else 0.0,
                "trajectories": len(self.trajectories),
                "tracks": [tr.summary() for tr in self.trajectories],
                "series": {k: list(v) for k, v in self.series.items()},
            }}
        out = sim.comm.bcast(out, root=0)
        self.series = {k: list(v) for k, v in out[self.label]["series"].items()}
        return out

    def write_csv(self, path: Path) -> None:
        """Columns t, x, y (deformed), X, Y (reference), tip_id; rank 0 writes."""
        if not getattr(self, "_root", True):
            return
        write_tips_csv(path, self.tracker.trajectories)


def write_tips_csv(path: Path, trajectories: list[Trajectory]) -> None:
    """One row per tip and sample, sorted by time then id: t_ms, x, y (deformed, cm),
    X, Y (reference, cm), tip_id."""
    rows = sorted(((float(t), *map(float, x), *map(float, X), tr.tip_id)
                   for tr in trajectories for t, X, x in zip(tr.t, tr.X, tr.x)),
                  key=lambda r: (r[0], r[5]))
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(TIPS_COLUMNS)
        for r in rows:
            w.writerow([f"{r[0]:.10g}", *(f"{v:.10g}" for v in r[1:5]), r[5]])


def read_tips_csv(path: Path) -> list[Trajectory]:
    """Trajectories back from :func:`write_tips_csv` (angle and charge are not stored)."""
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    ids = np.unique(data[:, 5]).astype(int) if data.size else []
    return [Trajectory(int(k), d[:, 0], d[:, 3:5], d[:, 1:3], np.full(len(d), np.nan))
            for k in ids for d in [data[data[:, 5] == k]]]
