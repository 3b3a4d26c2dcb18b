"""Nodal fields at chosen times, kept as arrays (``u_at_<t>ms.npz``: reference coordinates
and u, gathered on rank 0) so that runs can be compared node by node afterwards."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def path(case_dir: Path, t: float) -> Path:
    return Path(case_dir) / f"u_at_{t:.6g}ms.npz"


class FieldSnapshots:
    """Observer: u at each of ``times`` (the nearest step)."""

    category = "output"

    def __init__(self, case_dir: Path, times):
        self.case_dir, self.times = Path(case_dir), sorted(float(t) for t in times)

    def start(self, sim):
        self._at = {int(round(t / sim.dt)): t for t in self.times}
        self.after_step(sim)

    def after_step(self, sim):
        t = self._at.get(sim.n)
        if t is None:
            return
        g = sim.gatherer
        u = g.gather(sim.u.x.array)
        if g.is_root:
            np.savez_compressed(path(self.case_dir, t), coords=g.coords, u=u, t_ms=sim.t)

    def finish(self, sim):
        return {}
