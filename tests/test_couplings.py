"""The one protocol of a coupling (mefx.couplings.protocol): what Simulation asks of a
coupling and no more, and every coupling of the project answering it."""

import numpy as np
import pytest
from mpi4py import MPI

import dolfinx

from mefx.coupling import ElectroSetup, Simulation
from mefx.couplings import BuiltOutside, Coupling
from mefx.geometry import Slab
from mefx.stimulus import Box, Stimulus

NAMES = {n for n in dir(BuiltOutside) if not n.startswith("_")} | set(
    BuiltOutside.__annotations__) | set(Coupling.__annotations__)


KEPT = {"_own", "u", "updates", "restored_at", "closed"}
"""What the stub keeps for itself (the test reads them)."""


class _Exactly:
    """A coupling with the protocol's members and nothing else (the attribute the run reads
    beyond them raises): it counts its updates and keeps them through a checkpoint."""

    def __init__(self):
        object.__setattr__(self, "_own", {"D": 1e-3, "output": {}, "mech": None,
                                          "step_current": None, "updates": []})

    def __getattribute__(self, name):
        if name.startswith("__"):
            return object.__getattribute__(self, name)
        if name not in NAMES and name not in KEPT:
            raise AssertionError(f"the run read {name!r}, which the protocol has not")
        own = object.__getattribute__(self, "_own")
        if name in own:
            return own[name]
        return object.__getattribute__(self, name)        # its methods

    def __setattr__(self, name, value):
        object.__getattribute__(self, "_own")[name] = value

    def attach(self, sim):
        self.lam_ep = sim._function("lambda", 1.0)
        self.Ta_ep = sim._function("T_a", 0.0)
        V = dolfinx.fem.functionspace(sim.mesh, ("Lagrange", 1, (sim.mesh.geometry.dim,)))
        self.u = dolfinx.fem.Function(V)

    def update(self, t, monodomain):
        self.updates.append(round(t, 9))

    def displacement(self, prepared=False):
        return self.u

    def prepare_output(self):
        pass

    def refresh_output(self):
        pass

    def checkpoint_state(self):
        return {"updates": list(self.updates)}

    def restore_state(self, state):
        self.updates = [float(x) for x in state["updates"]]

    def after_restore(self, monodomain, t):
        self.restored_at = t

    def summary(self):
        return {"updates": len(self.updates)}

    def close(self):
        self.closed = True


SETUP = ElectroSetup(geometry=Slab(lx=1.0, ly=1.0, nx=6, ny=6), dt=0.1,
                     stimuli=(Stimulus(Box(0, 0.2, 0, 1.0), 0.0, 1.0, 1.0),))


def test_the_run_asks_a_coupling_for_the_protocol_and_no_more(tmp_path):
    """A coupling with exactly the protocol's members runs, writes its state into the run's
    checkpoint and gets it back (after_restore at the restored time), reports its summary
    and is closed; the run reads nothing else of it (_Exactly raises)."""
    from mefx.io import checkpoint

    c = _Exactly()
    with Simulation(SETUP, MPI.COMM_WORLD, coupling=c) as sim:
        assert all(hasattr(c, n) for n in NAMES)
        out = sim.run(1.0, [checkpoint.Checkpointer(tmp_path, 0.5, "stub")])
        sim.deformed_coords()
        assert sim.mechanics is None
        assert out["mechanics"] == {"updates": 11}             # t = 0 (construction) to 1 ms
    assert c.closed and c.updates == pytest.approx(np.arange(11) * 0.1)
    again = _Exactly()
    with Simulation(SETUP, MPI.COMM_WORLD, coupling=again) as sim:
        checkpoint.restore(sim, tmp_path, "stub")      # the latest: the run's end
        assert again.restored_at == pytest.approx(sim.t) and sim.t == pytest.approx(1.0)
        assert again.updates == c.updates


def test_every_coupling_of_the_project_has_the_protocols_methods():
    from mefx.beat.biventricle import BiventricleCoupling
    from mefx.beat.coupling import VentricleCoupling
    from mefx.feedback import LoadPathFeedback, MechanicalFeedback

    methods = [n for n in dir(Coupling) if not n.startswith("_")]
    assert {"update", "checkpoint_state", "restore_state", "after_restore", "summary",
            "close"} <= set(methods)
    for cls in (MechanicalFeedback, LoadPathFeedback, VentricleCoupling, BiventricleCoupling):
        for name in methods:
            assert callable(getattr(cls, name, None)), (cls.__name__, name)
    for cls in (VentricleCoupling, BiventricleCoupling):
        assert callable(getattr(cls, "attach", None)), cls.__name__
