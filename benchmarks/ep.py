#!/usr/bin/env python
"""Time per EP step at paper resolution (100 × 100 squares, Δt = 0.1 ms), split into the
reaction (stimulus + fused Fenton–Karma kernel) and the linear solve (mass product + CG).

Each repeat builds a fresh simulation, starts a planar S1 wave, discards the first
`--warmup` ms (so a front is on the slab and caches are warm), then times `--steps`
steps. The repeats of the configurations asked for take turns (A B C A B C ...), so a
change in the machine's load falls on all of them alike; the medians over repeats are
printed, all measured in this one run so their ratios are comparable.

    .venv/bin/python benchmarks/ep.py [--n 100] [--repeats 5] [--json]
    .venv/bin/mpiexec -n 2 .venv/bin/python benchmarks/ep.py
"""

from __future__ import annotations

import argparse
import json
import statistics

import mefx  # noqa: F401
from mpi4py import MPI

from mefx import runner, scenario
from mefx.coupling import Simulation
from mefx.telemetry import machine

CONFIGS = {
    "consistent-cg-1e-10 (default)": {"mass": "consistent", "solver": "cg", "rtol": 1e-10},
    "consistent-cg-1e-8": {"mass": "consistent", "solver": "cg", "rtol": 1e-8},
    "consistent-cg-icc-1e-10": {"mass": "consistent", "solver": "cg", "rtol": 1e-10,
                                "preconditioner": "icc"},
    "consistent-lu": {"mass": "consistent", "solver": "lu"},
    "lumped-cg-1e-10": {"mass": "lumped", "solver": "cg", "rtol": 1e-10},
    "lumped-cg-1e-8": {"mass": "lumped", "solver": "cg", "rtol": 1e-8},
}


def measure(n: int, dt: float, monodomain: dict, warmup: float, steps: int) -> dict:
    sc = scenario.from_dict({"mesh": {"n": n}, "time": {"dt": dt},
                             "monodomain": monodomain,
                             "stimulus": [{"region": "strip", "cells": 3}]})
    sim = Simulation(runner.electro_setup(sc))
    sim.run(warmup)
    sim.timings.reset()
    its0, n0 = sim.monodomain.iterations, sim.n
    summary = sim.run(sim.t + steps * dt)
    k = sim.n - n0
    split = {name: 1e3 * total / k for name, total in sim.timings.total.items()}
    return {"total": 1e3 * summary["wall_s"] / k, **split,
            "iterations": (sim.monodomain.iterations - its0) / k}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--dt", type=float, default=0.1)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--warmup", type=float, default=30.0)
    ap.add_argument("--configs", nargs="*", default=list(CONFIGS), choices=list(CONFIGS))
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    comm = MPI.COMM_WORLD
    runs = {name: [] for name in args.configs}
    for _ in range(args.repeats):
        for name in args.configs:
            runs[name].append(measure(args.n, args.dt, CONFIGS[name], args.warmup, args.steps))
    results = {name: {key: statistics.median(r[key] for r in rs) for key in rs[0]}
               for name, rs in runs.items()}
    if comm.rank:
        return
    out = {"benchmark": "ep", "n": args.n, "dt_ms": args.dt, "ranks": comm.size,
           "repeats": args.repeats, "steps_per_repeat": args.steps,
           "median_ms_per_step": results, "machine": machine()}
    if args.json:
        print(json.dumps(out))
        return
    m = out["machine"]
    print(f"EP step, {args.n}x{args.n} squares, dt {args.dt} ms, {comm.size} rank(s); "
          f"median of {args.repeats} x {args.steps} steps")
    print(f"machine: {m['cpu']}, {m['cores']} cores, Python {m['python']}")
    print(f"{'configuration':32s} {'total':>8s} {'reaction':>9s} {'solve':>8s} {'CG its':>7s}   ms/step")
    base = results.get("consistent-cg-1e-10 (default)", {}).get("total")
    for name, r in results.items():
        ratio = f"  ({r['total'] / base:.2f}x default)" if base else ""
        print(f"{name:32s} {r['total']:8.3f} {r.get('reaction', 0):9.3f} {r.get('ep_solve', 0):8.3f} "
              f"{r['iterations']:7.1f}{ratio}")


if __name__ == "__main__":
    main()
