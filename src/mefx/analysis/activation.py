"""Activation time: the first time u crosses a threshold (0.5) upward, per node
(docs: model, §Measurements), linearly interpolated between the two time levels that bracket
the crossing."""

from __future__ import annotations

import numba
import numpy as np
from mpi4py import MPI

from mefx.analysis.base import Outputs, RunFolder


@numba.njit(cache=True, nogil=True)
def _record_crossings(u_old, u_new, t_old, dt, threshold, times):
    for i in range(u_new.shape[0]):
        if np.isnan(times[i]) and u_new[i] >= threshold and u_old[i] < threshold:
            times[i] = t_old + dt * (threshold - u_old[i]) / (u_new[i] - u_old[i])


class ActivationTimes(Outputs):
    """Observer; ``times`` (local nodal array, NaN = not activated) and, after the run,
    ``map`` (global, on rank 0). Only crossings in the time window [t_from, t_to) count,
    so one observer per stimulus maps each wave it starts.

    ``draw``: its figure in the run folder, ``LABEL.png`` (isochrones on a 2D mesh); the
    ``primary`` map (the first wave's) is drawn on a 3D mesh's surface too, and on the
    deformed mesh (``LABEL_deformed.png``) where a solid moved it. A map made only to
    measure draws nothing."""

    def __init__(self, threshold: float = 0.5, t_from: float = 0.0, t_to: float = np.inf,
                 label: str = "activation", draw: bool = False, primary: bool = False):
        self.threshold, self.label = threshold, label
        self.t_from, self.t_to = t_from, t_to
        self.draw, self.primary = draw, primary
        self.times: np.ndarray | None = None
        self.map: np.ndarray | None = None

    def start(self, sim):
        self._comm, self._V = sim.comm, sim.V
        u = sim.u.x.array
        self.times = np.full(u.shape, np.nan)
        if self.t_from <= sim.t < self.t_to:
            self.times[u >= self.threshold] = sim.t
        self._u_old = u.copy()
        one = np.zeros(1)
        _record_crossings(one, one, 0.0, 1.0, self.threshold, one.copy())  # compile/load now

    def after_step(self, sim):
        u = sim.u.x.array
        if self.t_from <= sim.t - sim.dt < self.t_to:
            _record_crossings(self._u_old, u, sim.t - sim.dt, sim.dt, self.threshold, self.times)
        self._u_old[:] = u

    def checkpoint_state(self) -> dict:
        """The nodal times and last u, as fields (:mod:`mefx.io.checkpoint`)."""
        from mefx.io.checkpoint import Nodal

        return {"times": Nodal(self._V, self.times), "u_old": Nodal(self._V, self._u_old)}

    def restore_state(self, state: dict) -> None:
        self.times[:] = state["times"]
        self._u_old[:] = state["u_old"]

    def all_activated(self, nodes: np.ndarray) -> bool:
        """Whether every one of these local nodes has activated, on all ranks (collective)."""
        done = bool(np.all(~np.isnan(self.times[nodes])))
        return self._comm.allreduce(done, op=MPI.LAND)

    def finish(self, sim):
        self.map = sim.gatherer.gather(self.times)
        if self.map is None:
            return {}
        ok = ~np.isnan(self.map)
        return {
            self.label: {
                "threshold": self.threshold,
                "window_ms": [self.t_from, None if np.isinf(self.t_to) else self.t_to],
                "activated_fraction": float(ok.mean()),
                "first_ms": float(np.min(self.map[ok])) if ok.any() else None,
                "last_ms": float(np.max(self.map[ok])) if ok.any() else None,
            }
        }


    def write_outputs(self, run: RunFolder) -> None:
        if not self.draw:
            return
        from mefx.io import figures

        t_end = min(self.t_to, run.t_end)
        reason = "the run ended" if self.t_to >= run.t_end else "the next wave's map began"
        name, deformed = f"{self.label}.png", f"{self.label}_deformed.png"
        if run.coords.shape[1] == 2:                # isochrones: triangles or quadrilaterals
            run.guarded(name, figures.isochrones, run.folder / name, run.coords, run.cells,
                        self.map, run.isochrone_step, f"Activation from t = {self.t_from:g} ms",
                        t_end=t_end, reason=reason)
            if self.primary and run.deformed is not None:
                run.guarded(deformed, figures.isochrones, run.folder / deformed, run.deformed,
                            run.cells, self.map, run.isochrone_step,
                            "Activation on the deformed slab", frame="deformed", t_end=t_end,
                            reason=reason)
        elif run.coords.shape[1] == 3 and self.primary and not np.all(np.isnan(self.map)):
            run.guarded(name, figures.surfaces, run.folder / name, run.coords, self.map,
                        "Activation on the surface", step_ms=run.isochrone_step,
                        cells=run.cells, t_end=t_end, reason=reason)
            if run.deformed is not None:
                run.guarded(deformed, figures.surfaces, run.folder / deformed, run.coords,
                            self.map, "Activation on the deformed surface",
                            positions=run.deformed, step_ms=run.isochrone_step,
                            cells=run.cells, t_end=t_end, reason=reason)


def at_points(V, times: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Activation at arbitrary points (rows of ``points``, mesh units): the P1 interpolant
    of the nodal times in an owned cell holding each point (the node's own time where the
    point is a node); inf where the interpolant meets a node that never activated, NaN
    outside the mesh. The same on every rank (collective)."""
    import dolfinx

    from mefx.geometry.nodes import evaluate_at

    f = dolfinx.fem.Function(V)
    f.x.array[:] = np.nan_to_num(times, nan=np.inf)
    return evaluate_at(f, points)[:, 0]
