#!/usr/bin/env python
"""Where a Niederer step's time goes: each piece of ``Simulation.step`` (nodal current) timed
with perf_counter in a copy of the step that makes the same calls in the same order, so the
run is the benchmark's (``mefx.experiments.niederer.setup``), only split finer than the
``reaction`` / ``ep_solve`` of its timings.

    .venv/bin/python benchmarks/niederer_split.py --dx 0.2 --dt 0.01 --warm 10 --steps 300
    PETSC_OPTIONS="-log_view :/tmp/log.txt" .venv/bin/mpiexec -n 2 .venv/bin/python \\
        benchmarks/niederer_split.py --dx 0.1 --dt 0.005 --warm 0.5 --steps 100

Runs to ``--warm`` ms through ``Simulation.run`` (the front leaving the stimulus), then
``--steps`` split steps; prints ms per step of each piece (rank 0's clock; in parallel a
piece that ends in communication holds the wait for the other rank).
"""

from __future__ import annotations

import argparse
import time

import mefx  # noqa: F401
import numpy as np
from mpi4py import MPI

from mefx.analysis.activation import ActivationTimes
from mefx.coupling import Simulation
from mefx.experiments.niederer import V_TABLE, setup
from mefx.monodomain import PRECONDITIONERS


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=0.2, help="mm")
    ap.add_argument("--dt", type=float, default=0.01, help="ms")
    ap.add_argument("--warm", type=float, default=10.0, help="ms run before the split steps")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--exact", action="store_true", help="exact TP06 (default: tables over V)")
    ap.add_argument("--pc", default="icc", choices=PRECONDITIONERS)
    a = ap.parse_args()
    comm = MPI.COMM_WORLD
    sim = Simulation(setup(a.dx, a.dt, v_table=None if a.exact else V_TABLE,
                           preconditioner=a.pc), comm)
    act = ActivationTimes(threshold=0.0)
    sim.run(a.warm, [act])
    md, dt = sim.monodomain, a.dt
    rhs_arr, rhs_vec = md._views(sim._rhs)
    u_arr, u_vec = md._views(sim.u)
    states = sim._state_arrays
    total: dict[str, float] = {}

    def tick(name, t0):
        t1 = time.perf_counter()
        total[name] = total.get(name, 0.0) + t1 - t0
        return t1

    its0 = md.iterations
    for _ in range(a.steps):
        t0 = time.perf_counter()
        sim.stimulus.apply(sim.t, sim.i_ext)
        t0 = tick("stimulus", t0)
        sim.reaction(u_arr, states, sim.i_ext, sim.t, dt, rhs_arr)
        t0 = tick("cell model kernel", t0)
        md.M.mult(rhs_vec, md._b_vec)
        t0 = tick("M.mult (rhs)", t0)
        md.start(rhs_arr, u_arr)
        t0 = tick("CG start", t0)
        md.ksp.solve(md._b_vec, u_vec)
        md.iterations += md.ksp.getIterationNumber()
        t0 = tick("KSPSolve", t0)
        sim.u.x.scatter_forward()
        t0 = tick("ghost update of u", t0)
        np.subtract(u_arr, rhs_arr, out=md._corrections[2])
        md._rotate()
        t0 = tick("predictor's correction", t0)
        sim.n += 1
        sim.t = sim.n * dt
        sim._agree()
        t0 = tick("finite check (_agree)", t0)
        act.after_step(sim)
        tick("activation recorder", t0)
    if comm.rank:
        return
    n = a.steps
    print(f"Niederer dx {a.dx} mm, dt {a.dt} ms, {'exact' if a.exact else 'tables'}, CG + {a.pc}, "
          f"{comm.size} rank(s), {sim.V.dofmap.index_map.size_global} vertices, {n} steps from "
          f"{a.warm:g} ms: {1e3 * sum(total.values()) / n:.2f} ms/step, "
          f"CG {(md.iterations - its0) / n:.2f} its/step")
    for k, v in total.items():
        print(f"  {k:24s} {1e3 * v / n:9.3f} ms/step")


if __name__ == "__main__":
    main()
