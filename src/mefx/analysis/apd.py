"""Action potential duration at a probe: from the upward to the next downward crossing of
a threshold (default u = 0.1, i.e. −75 mV), linearly interpolated in time."""

from __future__ import annotations

import numpy as np
from mpi4py import MPI

from mefx.analysis.base import Outputs, RunFolder
from mefx.geometry import nearest_node


def crossings(t: np.ndarray, u: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """Interpolated times of upward and of downward crossings."""
    above = u >= threshold
    k = np.flatnonzero(above[1:] != above[:-1])
    tc = t[k] + (threshold - u[k]) * (t[k + 1] - t[k]) / (u[k + 1] - u[k])
    up = above[k + 1]
    return tc[up], tc[~up]


def action_potential_durations(t, u, threshold: float = 0.1) -> list[float]:
    ups, downs = crossings(np.asarray(t), np.asarray(u), threshold)
    out = []
    for t_up in ups:
        later = downs[downs > t_up]
        if len(later):
            out.append(float(later[0] - t_up))
    return out


def in_mesh(mesh, point) -> bool:
    """Whether ``point`` (cm; padded with zeros to 3 components) lies in a cell of
    ``mesh`` (on its boundary counts). Collective."""
    import dolfinx.geometry as dg

    x = np.zeros((1, 3))
    x[0, : len(point)] = point
    tree = dg.bb_tree(mesh, mesh.topology.dim)
    cells = dg.compute_colliding_cells(mesh, dg.compute_collisions_points(tree, x), x).links(0)
    return bool(mesh.comm.allreduce(len(cells), op=MPI.SUM))


def _text(p) -> str:
    return "(" + ", ".join(f"{round(float(c), 4):g}" for c in p) + ")"


class ProbeTrace(Outputs):
    """Observer: u at the node nearest ``point``; reports the APDs seen there. Given the
    cell model's ``potential`` (:class:`mefx.io.figures.Potential`: its name, unit and
    range), it draws its trace in the run folder (``probe.png``).

    A point in no cell of the mesh (a ventricle's bounding-box centre lies in its cavity)
    is traced at the nearest node: :meth:`place` says so, naming that node and how far it
    is (``chosen``: how the point was chosen, for that sentence), and the summary's
    ``probe`` holds ``inside`` and ``distance_cm``."""

    def __init__(self, point, threshold: float = 0.1, potential=None,
                 chosen: str = "the probe"):
        self.point = tuple(point)
        self.threshold = threshold
        self.potential = potential
        self.chosen = chosen
        self.t: list[float] = []
        self.u: list[float] = []
        self._placed_on = None

    def place(self, V) -> str | None:
        """Find the node traced on the space ``V``; a warning where ``point`` is not in the
        mesh, else None. Collective; :meth:`start` calls it where it was not called."""
        self.owner, self.local, self.node = nearest_node(V, self.point)
        k = len(self.node)
        self.distance = float(np.linalg.norm(np.asarray(self.point[:k]) - self.node))
        self.inside = in_mesh(V.mesh, self.point)
        self._placed_on = V
        if self.inside:
            return None
        return (f"{self.chosen} {_text(self.point)} cm lies outside the mesh; its trace (the APD "
                f"at the probe) is taken at the nearest node {_text(self.node)} cm, "
                f"{self.distance:.3g} cm away (analysis.probe sets the point)")

    def start(self, sim):
        self._comm = sim.V.mesh.comm
        if self._placed_on is not sim.V:
            self.place(sim.V)
        self._record(sim)

    def _record(self, sim):
        if self.local >= 0:
            self.t.append(sim.t)
            self.u.append(float(sim.u.x.array[self.local]))

    def after_step(self, sim):
        self._record(sim)

    def checkpoint_state(self) -> dict:
        """The trace so far, from the rank that owns the node (collective)."""
        comm = self._comm
        t, u = comm.bcast((self.t, self.u) if comm.rank == self.owner else None, root=self.owner)
        return {"t": list(t), "u": list(u)}

    def restore_state(self, state: dict) -> None:
        """The trace goes to whichever rank owns the node in this run."""
        if self.local >= 0:
            self.t, self.u = list(state["t"]), list(state["u"])

    def finish(self, sim):
        comm = sim.V.mesh.comm
        trace = comm.bcast((self.t, self.u) if comm.rank == self.owner else None, root=self.owner)
        self.t, self.u = trace
        apds = action_potential_durations(self.t, self.u, self.threshold)
        return {"probe": {"point_cm": [float(c) for c in self.point], "node_cm": [float(c) for c in self.node],
                          "inside": self.inside, "distance_cm": self.distance,
                          "apd_threshold": self.threshold,
                          "apd_ms": apds[0] if apds else None, "apds_ms": apds}}

    def write_outputs(self, run: RunFolder) -> None:
        if self.potential is None:
            return
        from mefx.io import figures

        pot = self.potential
        run.guarded("probe.png", figures.trace, run.folder / "probe.png", self.t, self.u,
                    self.threshold, f"{pot.name} at the node nearest ("
                    + ", ".join(f"{c:.3f}" for c in self.node) + ") cm", model=pot)
