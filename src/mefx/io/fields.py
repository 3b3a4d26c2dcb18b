"""Time series for ParaView: ADIOS2 VTX (``.bp`` folders, opened by ParaView ≥ 5.9)."""

from __future__ import annotations

from pathlib import Path

import dolfinx


class FieldWriter:
    """Observer writing the named P1 fields every ``interval`` ms (and at the start)."""

    category = "output"

    def __init__(self, path: Path, names: tuple[str, ...] = ("u", "v", "w"), interval: float = 1.0):
        self.path, self.names, self.interval = Path(path), names, interval
        self._writer = None

    def start(self, sim):
        funcs = [getattr(sim, n) for n in self.names]
        self._writer = dolfinx.io.VTXWriter(sim.comm, self.path, funcs, engine="BP4")
        self._every = max(1, int(round(self.interval / sim.dt)))
        self._writer.write(sim.t)
        self.frames = 1

    def after_step(self, sim):
        if sim.n % self._every == 0:
            self._writer.write(sim.t)
            self.frames += 1

    def finish(self, sim):
        self._writer.close()
        return {"fields": {"path": self.path.name, "format": "VTX (ADIOS2 BP4)",
                           "frames": self.frames, "interval_ms": self.interval,
                           "names": list(self.names)}}
