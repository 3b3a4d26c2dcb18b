"""The solid's state in a checkpoint (:mod:`mefx.io.checkpoint`) and back: the state, the
load factors, the last converged ones and T_a, where the next continuation starts."""

from __future__ import annotations

import numpy as np


class SolidCheckpoint:
    """Mixin of :class:`~mefx.solid.problem.Solid`."""

    def checkpoint_state(self) -> dict:
        """The solid's state for a checkpoint (:mod:`mefx.io.checkpoint`): the state, the
        load factors, the last converged ones and T_a (continuation starts from them). T_a
        itself is an input the caller sets before each solve. Drops the factorisation: the
        next solve refactors, in the run that goes on as in one resumed from here, so both
        take the same arithmetic path."""
        from mefx.io.checkpoint import Nodal

        self.drop_factorisation()
        if not hasattr(self, "_checkpoint_Ta"):
            self._checkpoint_Ta = np.zeros_like(self.Ta.x.array)
        known = self.converged_Ta is not None
        self._checkpoint_Ta[:] = self.converged_Ta if known else 0.0
        out = {"state": Nodal(self.state), "load": self.factors.tolist(),
               "converged_load": self.converged_factors.tolist(), "has_converged_T_a": known,
               "converged_T_a": Nodal(self.V1, self._checkpoint_Ta)}
        if self.dynamics is not None:       # u_prev, v, a and the last step's end (dynamics)
            out["dynamics"] = self._dynamic_checkpoint()
        return out

    def restore_state(self, state: dict) -> None:
        self.state.x.array[:] = state["state"]
        self.state.x.scatter_forward()
        load = np.asarray(state["load"], dtype=float)
        converged = np.asarray(state["converged_load"], dtype=float)
        n = len(self._loads)
        if load.size != n:
            # a state shared by runs that differ in loading (an unloaded prefix): only an
            # unloaded one means the same for both
            if load.any() or converged.any():
                from mefx.io.checkpoint import CannotResume

                raise CannotResume(f"the checkpoint's solid has {load.size} loaded conditions "
                                   f"and this one {n}, and its loads are not all zero")
            load, converged = np.zeros(n), np.zeros(n)
        self.set_factors(load)
        self.converged_factors = converged
        self.converged_Ta = (np.array(state["converged_T_a"]) if state["has_converged_T_a"]
                             else None)
        if self._theta is not None:          # a tension of F: Ta is the converged one
            self.Ta.x.array[:] = 0.0 if self.converged_Ta is None else self.converged_Ta
        if self.dynamics is not None:
            self._dynamic_restore(state.get("dynamics", {}))
        self.drop_factorisation()
