"""Ending a case once nothing more can happen in it.

:class:`Quiescence` ends a run when no node has been excited (u crossing the activation
threshold upward) for ``idle_ms`` after the last stimulus: a planar wave that died
(no propagation), a spiral that left the slab. It raises
:class:`~mefx.coupling.RunStopped` (kind ``"quiescent"``), which the time loop turns into
a clean stop: observers finish, the summary says when and why.
"""

from __future__ import annotations

import numpy as np
from mpi4py import MPI

from mefx.coupling import RunStopped

KIND = "quiescent"


class Quiescence:
    def __init__(self, idle_ms: float, after_ms: float, threshold: float = 0.5):
        self.idle_ms, self.after_ms, self.threshold = float(idle_ms), float(after_ms), threshold

    def start(self, sim):
        self._u_old = sim.u.x.array.copy()
        self._last = sim.t

    def after_step(self, sim):
        u = sim.u.x.array
        fired = bool(np.any((self._u_old < self.threshold) & (u >= self.threshold)))
        self._u_old[:] = u
        if sim.comm.size > 1:
            fired = sim.comm.allreduce(fired, op=MPI.LOR)
        if fired:
            self._last = sim.t
        elif sim.t >= self.after_ms and sim.t - self._last >= self.idle_ms:
            raise RunStopped(KIND, f"no excitation since t = {self._last:g} ms "
                             f"(quiet for {self.idle_ms:g} ms)", sim.t)

    def finish(self, sim):
        return {"last_excitation_ms": self._last}
