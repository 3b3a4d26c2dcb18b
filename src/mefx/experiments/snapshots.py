"""Nodal fields at chosen times, kept as arrays (``V_at_<t>ms.npz``: reference coordinates
``coords``, the potential ``V`` and ``t_ms``, the names of :mod:`mefx.io.names`, gathered on
rank 0) so that runs can be compared node by node afterwards. Folders written before
issue 31 hold ``u_at_<t>ms.npz`` with the potential as ``u``: :func:`stored` finds either
and ``names.read(npz, "V", names.SNAPSHOT)`` reads either."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mefx.io.names import POTENTIAL


def path(case_dir: Path, t: float) -> Path:
    """Where the snapshot at t (ms) is written."""
    return Path(case_dir) / f"{POTENTIAL}_at_{t:.6g}ms.npz"


def stored(case_dir: Path, t: float) -> Path | None:
    """The snapshot at t in ``case_dir`` under its name or its name before issue 31 (None:
    neither)."""
    for p in (path(case_dir, t), Path(case_dir) / f"u_at_{t:.6g}ms.npz"):
        if p.exists():
            return p
    return None


class FieldSnapshots:
    """Observer: the potential at each of ``times`` (the nearest step)."""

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
            np.savez_compressed(path(self.case_dir, t), coords=g.coords, **{POTENTIAL: u},
                                t_ms=sim.t)

    def finish(self, sim):
        return {}
