#!/usr/bin/env python
"""CG on the Niederer benchmark's diffusion solve, replayed: which preconditioner and
which initial guess take the fewest iterations and the least time for the code's tolerance.

Runs the benchmark (TP06 through tables, CG + Jacobi as in the code) to --t0 ms, records the
right-hand side and solution of the next --steps solves, then solves each again on the same
operator with CG (rtol 1e-10 on the unpreconditioned residual, as mefx.monodomain does)
preconditioned by Jacobi, none, ICC(0), SOR and GAMG, from several starts: the nodal
rhs u^n + Δt f^n, the previous solution, and the rhs plus the last corrections
u^{k} − rhs^{k} extrapolated linearly or quadratically (the code's). Prints iterations,
the median solve time and the largest distance from the recorded solution. One rank.

    .venv/bin/python benchmarks/niederer_cg.py --dx 0.5 --dt 0.05 --t0 10 --steps 60
    .venv/bin/python benchmarks/niederer_cg.py --dx 0.2 --dt 0.01 --t0 10 --steps 40
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import mefx  # noqa: F401
from petsc4py import PETSc

from mefx.coupling import Simulation
from mefx.experiments.niederer import V_TABLE, setup
from mefx.telemetry import machine

STARTS = ("rhs", "previous u", "linear", "quadratic (the code's)")


def record(dx: float, dt: float, t0: float, steps: int):
    sim = Simulation(setup(dx, dt, v_table=V_TABLE))
    sim.run(t0, [])
    md = sim.monodomain
    rec = []
    solve = md.solve

    def recording(rhs, u, load=None, guess_from=None):
        its = solve(rhs, u, load, guess_from)
        rec.append((rhs.x.array.copy(), md._b.x.array.copy(), u.x.array.copy(), its))
        return its

    md.solve = recording
    sim.run(t0 + steps * dt, [])
    return sim, rec


def start(kind: str, rec, k: int) -> np.ndarray:
    rhs = rec[k][0]
    c = [rec[k - j][2] - rec[k - j][0] for j in (1, 2, 3)]
    return {"rhs": lambda: rhs, "previous u": lambda: rec[k - 1][2],
            "linear": lambda: rhs + 2 * c[0] - c[1],
            "quadratic (the code's)": lambda: rhs + 3 * (c[0] - c[1]) + c[2]}[kind]()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=0.2)
    ap.add_argument("--dt", type=float, default=0.01)
    ap.add_argument("--t0", type=float, default=10.0)
    ap.add_argument("--steps", type=int, default=40)
    a = ap.parse_args()
    sim, rec = record(a.dx, a.dt, a.t0, a.steps)
    print(f"Niederer dx {a.dx} mm, dt {a.dt} ms: {sim.V.dofmap.index_map.size_global} vertices, "
          f"steps from {a.t0} to {sim.t:.2f} ms, CG + Jacobi in the run: "
          f"{np.mean([r[3] for r in rec]):.2f} its/step; machine: {machine()}")
    A = sim.monodomain.operator
    b, x = A.createVecLeft(), A.createVecRight()
    own = A.getLocalSize()[0]
    for pc in ("jacobi", "none", "icc", "sor", "gamg"):
        ksp = PETSc.KSP().create()
        ksp.setType("cg")
        ksp.setOperators(A)
        ksp.setNormType(PETSc.KSP.NormType.UNPRECONDITIONED)
        ksp.setTolerances(rtol=1e-10, atol=0.0, max_it=500)
        ksp.setInitialGuessNonzero(True)
        ksp.getPC().setType(pc)
        t = time.perf_counter()
        ksp.setUp()
        setup_s = time.perf_counter() - t
        for kind in STARTS:
            its, times, dist = [], [], []
            for _ in range(2):
                for k in range(3, len(rec)):
                    b.array[:] = rec[k][1][:own]
                    x.array[:] = start(kind, rec, k)[:own]
                    t = time.perf_counter()
                    ksp.solve(b, x)
                    times.append(time.perf_counter() - t)
                    its.append(ksp.getIterationNumber())
                    dist.append(np.abs(x.array - rec[k][2][:own]).max())
            print(f"{pc:7s} {kind:24s} its {np.mean(its):5.2f}  solve "
                  f"{1e3 * statistics.median(times):7.3f} ms  max|u - u_run| {max(dist):.1e} mV"
                  f"  set-up {setup_s:.3f} s", flush=True)
        ksp.destroy()
    sim.close()


if __name__ == "__main__":
    main()
