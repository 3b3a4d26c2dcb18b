"""Tracked material points: the solid's displacement at named reference positions (the
elastodynamics benchmark's p0, p1, p2), and the cavity volumes where the run has cavities,
at requested times, written to ``points.csv``.

Columns: ``time_s``, then ``<name>_ux_m, <name>_uy_m, <name>_uz_m`` per point in the
order given (``_ux_m, _uy_m`` on a 2D mesh), then one per volume (``volume_ml``, or
``lv_volume_ml, rv_volume_ml``: the names the run's volumes come under). Values in SI
(m; the mesh's coordinates are ``length_m`` metres each) and mL; ``time_s`` holds the
requested times as given. Numbers are written as Python writes a float (shortest
round-trip), so the file holds the double values themselves.

Each point is evaluated in one cell, on the lowest rank that owns a cell containing it
(dolfinx's point location: a point on a face shared by cells takes one of them, the
field being continuous there). A sample time that falls on a step (within 1e-9 of the
step, relative to the times) takes that step's values; one between two steps the linear
interpolation of the steps bracketing it (both evaluated: the observer evaluates the step
before any sample it expects within twice the last step).
"""

from __future__ import annotations

import math
from typing import Callable, Mapping, Sequence

import numpy as np
from mpi4py import MPI

from mefx.analysis.base import Outputs, RunFolder
from mefx.errors import GeometryError

FILE = "points.csv"
COMPONENTS = ("ux", "uy", "uz")


def sample_times(times_s: Sequence[float] | None = None, interval_s: float | None = None,
                 until_s: float | None = None) -> list[float]:
    """Explicit ``times_s`` (non-negative, strictly increasing), or every ``interval_s``
    from 0 to ``until_s`` inclusive (k·interval_s, so the times carry no accumulated
    round-off); exactly one of the two."""
    if (times_s is None) == (interval_s is None):
        raise ValueError("give the sample times or their interval (exactly one)")
    if times_s is not None:
        t = [float(v) for v in times_s]
        if not t:
            raise ValueError("times_s: name at least one sample time")
        if any(not math.isfinite(v) or v < 0 for v in t):
            raise ValueError(f"times_s must be finite and >= 0 (got {t!r})")
        if any(b <= a for a, b in zip(t, t[1:])):
            raise ValueError("times_s must increase strictly")
        return t
    if not (math.isfinite(interval_s) and interval_s > 0):
        raise ValueError(f"interval_s must be > 0 (got {interval_s!r})")
    if until_s is None or not math.isfinite(until_s) or until_s < 0:
        raise ValueError(f"interval_s needs the time of the last sample, until_s >= 0 "
                         f"(got {until_s!r})")
    n = int(math.floor(until_s / interval_s * (1 + 1e-12) + 1e-9))
    return [k * interval_s for k in range(n + 1)]


def columns(names: Sequence[str], gdim: int, volumes: Sequence[str] = ()) -> list[str]:
    """The CSV header of :mod:`this module <mefx.analysis.points>`."""
    return (["time_s"] + [f"{p}_{c}_m" for p in names for c in COMPONENTS[:gdim]]
            + list(volumes))


class PointProbe:
    """Values of a field on ``mesh`` at fixed reference ``points`` (n, 3 or gdim, mesh
    units), the same array on every rank. Collective: built and called on every rank.
    Points outside the mesh: GeometryError naming them (``names``)."""

    def __init__(self, mesh, points, names: Sequence[str] | None = None):
        import dolfinx.geometry as dg

        pts = np.zeros((len(points), 3))
        for i, p in enumerate(points):
            pts[i, : len(p)] = p
        self.points, self.comm = pts, mesh.comm
        tdim = mesh.topology.dim
        owned = np.arange(mesh.topology.index_map(tdim).size_local, dtype=np.int32)
        tree = dg.bb_tree(mesh, tdim, entities=owned)
        hits = dg.compute_colliding_cells(mesh, dg.compute_collisions_points(tree, pts), pts)
        local = [hits.links(i) for i in range(len(pts))]
        big = self.comm.size
        rank = np.array([self.comm.rank if len(c) else big for c in local], dtype=np.int64)
        self.comm.Allreduce(MPI.IN_PLACE, rank, op=MPI.MIN)
        missing = [i for i in range(len(pts)) if rank[i] == big]
        if missing:
            names = list(names) if names is not None else [str(i) for i in range(len(pts))]
            raise GeometryError("; ".join(f"{names[i]} {tuple(float(v) for v in pts[i])} lies "
                                          "outside the mesh" for i in missing))
        self._mine = np.flatnonzero(rank == self.comm.rank)
        self._cells = np.array([local[i][0] for i in self._mine], dtype=np.int32)

    def __call__(self, u) -> np.ndarray:
        """u (a Function, or a sub-Function of a mixed state) at the points, (n, value
        size). Brings u's ghosts up to date first (collective)."""
        u.x.scatter_forward()
        size = int(np.prod(u.ufl_shape)) if u.ufl_shape else 1
        out = np.zeros((len(self.points), size))
        if len(self._mine):
            out[self._mine] = np.asarray(u.eval(self.points[self._mine],
                                                self._cells)).reshape(len(self._mine), size)
        self.comm.Allreduce(MPI.IN_PLACE, out, op=MPI.SUM)
        return out


class TrackedPoints(Outputs):
    """Observer of the module's docstring: ``points`` (name → reference position, mesh
    units), the sample ``times_s`` (s, increasing), ``displacement(sim)`` (the solid's
    displacement Function, or sub-Function, on its own mesh), ``volumes(sim)`` (None, or a
    mapping column name → volume in mL, the same names at every call), ``clock(sim)``
    (the run's time in s; default: ``sim.t_s`` where the run has it, else mefx's
    ``sim.t`` in ms / 1000) and ``length_m`` (metres per mesh unit; mefx's meshes are in
    cm, 0.01, the elastodynamics benchmark's in m, 1). ``finish`` returns
    ``{"points": {...}}`` (file, samples, missed samples, the sample times' span); the CSV
    is written by rank 0 in ``write_outputs``."""

    def __init__(self, points: Mapping[str, Sequence[float]], times_s: Sequence[float],
                 displacement: Callable, volumes: Callable | None = None,
                 clock: Callable | None = None, length_m: float = 0.01, file: str = FILE):
        if not points:
            raise ValueError("TrackedPoints: name at least one point")
        self.names = list(points)
        self.positions = [tuple(float(v) for v in p) for p in points.values()]
        self.times = sample_times(times_s)
        if not (math.isfinite(length_m) and length_m > 0):
            raise ValueError(f"TrackedPoints.length_m must be > 0 (got {length_m!r})")
        self.displacement, self.volumes, self.length_m = displacement, volumes, length_m
        self.clock = clock or _clock
        self.file = file
        self.rows: list[list[float]] = []
        self.volume_names: list[str] = []
        self._tol = 1e-9 * max(1.0, self.times[-1])

    # -- the time loop ---------------------------------------------------------------
    def start(self, sim) -> None:
        u = self.displacement(sim)
        mesh = u.function_space.mesh
        self.gdim = mesh.geometry.dim
        self.probe = PointProbe(mesh, self.positions, self.names)
        self._last = None                      # (t, values) of the last evaluated step
        self._t_prev = None
        self._next = len(self.rows)            # the next sample time's index
        self.after_step(sim)

    def _values(self, sim) -> tuple[np.ndarray, list[str]]:
        u = self.probe(self.displacement(sim))[:, : self.gdim] * self.length_m
        vols = dict(self.volumes(sim)) if self.volumes is not None else {}
        if not self.volume_names and vols:
            self.volume_names = list(vols)
        return np.concatenate([u.ravel(), [float(vols[k]) for k in self.volume_names]])

    def after_step(self, sim) -> None:
        t = float(self.clock(sim))
        dt = None if self._t_prev is None else t - self._t_prev
        self._t_prev = t
        now = None
        while self._next < len(self.times) and self.times[self._next] <= t + self._tol:
            ts = self.times[self._next]
            if now is None:
                now = self._values(sim)
            if abs(ts - t) <= self._tol or self._last is None:
                row = now
            else:
                t0, v0 = self._last
                row = v0 + (ts - t0) / (t - t0) * (now - v0)
                self.gap_s = max(getattr(self, "gap_s", 0.0), t - t0)
            self.rows.append([ts, *row])
            self._next += 1
        if self._next < len(self.times):
            ahead = self.times[self._next] - t
            if dt is None or ahead <= 2 * dt + self._tol:
                self._last = (t, now if now is not None else self._values(sim))

    def finish(self, sim) -> dict:
        out = {"file": self.file, "samples": len(self.rows),
               "missed_samples": len(self.times) - len(self.rows),
               "points": dict(zip(self.names, self.positions)), "length_m": self.length_m}
        if self.rows:
            out["times_s"] = [self.rows[0][0], self.rows[-1][0]]
        if getattr(self, "gap_s", None) is not None:
            out["longest_interpolation_s"] = self.gap_s     # a sample between two steps
        return {"points": out}

    # -- a checkpoint ----------------------------------------------------------------
    def checkpoint_state(self) -> dict:
        """The rows so far and the last evaluated step (the same on every rank)."""
        last = None if self._last is None else [self._last[0], list(self._last[1])]
        return {"rows": [list(r) for r in self.rows], "volumes": list(self.volume_names),
                "last": last, "t_prev": self._t_prev}

    def restore_state(self, state: dict) -> None:
        self.rows = [list(map(float, r)) for r in state["rows"]]
        self.volume_names = list(state["volumes"])
        last = state["last"]
        self._last = None if last is None else (float(last[0]), np.asarray(last[1], float))
        self._t_prev = state["t_prev"]
        self._next = len(self.rows)

    # -- the file --------------------------------------------------------------------
    def header(self) -> list[str]:
        return columns(self.names, self.gdim, self.volume_names)

    def write_outputs(self, run: RunFolder) -> None:
        write_csv(run.folder / self.file, self.header(), self.rows)


def write_csv(path, header: Sequence[str], rows) -> None:
    lines = [",".join(header)] + [",".join(repr(float(v)) for v in r) for r in rows]
    path.write_text("\n".join(lines) + "\n")


def _clock(sim) -> float:
    t_s = getattr(sim, "t_s", None)
    return float(t_s) if t_s is not None else 1e-3 * float(sim.t)
