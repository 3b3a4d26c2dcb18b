"""The staggered time loop of SPEC §5.

Step 1  electrophysiology with D^n, λ^n: the reaction (I_ion, I_sac, I_ext, gates) explicit
        at the nodes, the diffusion implicit;
Step 2  mechanics with T_a^{n+1} and the loading at t^{n+1};
Step 3  D and λ from the new mechanical state.

Without mechanics Steps 2–3 are empty and D stays what it was (plain EP). Observers
(analysis, output) see the state after each step and never change it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
from mpi4py import MPI

import dolfinx

from mefx.geometry import Slab
from mefx.io.gather import P1Gatherer
from mefx.ionic import FentonKarma, ReactionStep
from mefx.monodomain import LinearSolver, Monodomain
from mefx.stimulus import Stimulus, StimulusField
from mefx.telemetry import Timings


@dataclass(frozen=True)
class ElectroSetup:
    """Everything that defines a plain EP run."""

    slab: Slab = Slab()
    ionic: FentonKarma = FentonKarma()
    diffusion: object = 1e-3          # D0 (isotropic, cm²/ms), a 2×2 tensor or a UFL expression
    dt: float = 0.1
    stimuli: tuple[Stimulus, ...] = ()
    mass: str = "consistent"
    solver: LinearSolver = field(default_factory=LinearSolver)


class Simulation:
    def __init__(self, setup: ElectroSetup, comm: MPI.Comm = MPI.COMM_WORLD):
        self.setup = setup
        self.comm = comm
        self.timings = Timings()
        self.mesh = setup.slab.create_mesh(comm)
        self.V = dolfinx.fem.functionspace(self.mesh, ("Lagrange", 1))
        self.coords = self.V.tabulate_dof_coordinates()[:, :2]
        m = setup.ionic
        self.u = self._function("u", m.u_rest)
        self.v = self._function("v", m.v_rest)
        self.w = self._function("w", m.w_rest)
        self._rhs = dolfinx.fem.Function(self.V)
        self.i_extra = np.zeros_like(self.u.x.array)
        self.reaction = ReactionStep(m)
        self.stimulus = StimulusField(setup.stimuli, self.coords)
        self.monodomain = Monodomain(self.V, setup.diffusion, setup.dt, setup.mass, setup.solver)
        self.gatherer = P1Gatherer(self.V)
        self.t = 0.0
        self.n = 0

    def _function(self, name, value):
        f = dolfinx.fem.Function(self.V, name=name)
        f.x.array[:] = value
        return f

    @property
    def dt(self) -> float:
        return self.setup.dt

    def step(self) -> None:
        tm, dt = self.timings, self.dt
        with tm("reaction"):                          # Step 1, explicit part at t^n
            self.stimulus.apply(self.t, self.i_extra)
            self.reaction(self.u.x.array, self.v.x.array, self.w.x.array, self.i_extra,
                          dt, self._rhs.x.array)
        with tm("ep_solve"):                          # Step 1, implicit diffusion
            self.monodomain.solve(self._rhs, self.u)
        # Steps 2-3 (mechanics, D and λ) belong to the electromechanical run.
        self.n += 1
        self.t = self.n * dt

    def run(self, t_end: float, observers: Sequence = (),
            progress: Callable[[float], None] | None = None,
            stop: Callable[["Simulation"], bool] | None = None,
            stop_every: int = 20) -> dict:
        """Advance to t_end (or until ``stop(sim)``, checked every ``stop_every`` steps).
        Returns the observers' numbers merged with the run's own."""
        for obs in observers:
            obs.start(self)
        steps = int(round((t_end - self.t) / self.dt))
        wall0 = time.perf_counter()
        for k in range(steps):
            self.step()
            for obs in observers:
                with self.timings(getattr(obs, "category", "analysis")):
                    obs.after_step(self)
            if progress is not None:
                progress(self.t)
            if stop is not None and (k + 1) % stop_every == 0 and stop(self):
                break
        wall = time.perf_counter() - wall0
        summary = {"t_end_ms": self.t, "steps": self.n, "wall_s": wall,
                   "ms_per_step": 1e3 * wall / max(self.n, 1),
                   "split_ms_per_step": self.timings.per_step_ms(self.n),
                   "linear_iterations_per_step": self.monodomain.iterations / max(self.n, 1),
                   "ranks": self.comm.size, "dofs": self.V.dofmap.index_map.size_global}
        for obs in observers:
            summary.update(obs.finish(self))
        return summary
