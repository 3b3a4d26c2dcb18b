#!/usr/bin/env python
"""Same-process A/B of the EP step: another version of ``mefx/monodomain.py`` (A) against
the installed one (B), on two identical 100 × 100 simulations (planar S1, 30 ms warm-up),
stepped in alternating blocks of 20 steps (ABBA order), so a change in the machine's load
falls on both. Prints the medians and minima of ms per step and per solve, the paired
median ratios B/A, and whether the two runs' fields and CG iterations are equal bit for bit.

    git show <commit>:src/mefx/monodomain.py > /tmp/monodomain_a.py
    .venv/bin/python benchmarks/ep_ab.py /tmp/monodomain_a.py [--blocks 40]
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time

import mefx  # noqa: F401
import mefx.coupling
import numpy as np

from mefx import runner, scenario
from mefx.coupling import Simulation


def load(path: str):
    spec = importlib.util.spec_from_file_location("mefx_monodomain_a", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module.Monodomain


def simulation(monodomain_class, n: int, dt: float) -> Simulation:
    installed = mefx.coupling.Monodomain
    mefx.coupling.Monodomain = monodomain_class
    try:
        sc = scenario.from_dict({"mesh": {"n": n}, "time": {"dt": dt}, "monodomain": {},
                                 "stimulus": [{"region": "strip", "cells": 3}]})
        return Simulation(runner.electro_setup(sc))
    finally:
        mefx.coupling.Monodomain = installed


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("a", help="path of the other monodomain.py (A)")
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--dt", type=float, default=0.1)
    ap.add_argument("--blocks", type=int, default=40)
    ap.add_argument("--block-steps", type=int, default=20)
    args = ap.parse_args()
    sims = {"A": simulation(load(args.a), args.n, args.dt),
            "B": simulation(mefx.coupling.Monodomain, args.n, args.dt)}
    for s in sims.values():
        s.run(30.0)
    step = {k: [] for k in sims}
    solve = {k: [] for k in sims}
    for b in range(args.blocks):
        for k in ("AB" if b % 2 == 0 else "BA"):
            s = sims[k]
            s.timings.reset()
            t0 = time.perf_counter()
            for _ in range(args.block_steps):
                s.step()
            step[k].append(1e3 * (time.perf_counter() - t0) / args.block_steps)
            solve[k].append(1e3 * s.timings.total["ep_solve"] / args.block_steps)
    for k in sims:
        print(f"{k}: step {np.median(step[k]):.3f} ms (min {np.min(step[k]):.3f}), "
              f"solve {np.median(solve[k]):.3f} ms (min {np.min(solve[k]):.3f})")
    print(f"paired median B/A: step {np.median(np.divide(step['B'], step['A'])):.3f}, "
          f"solve {np.median(np.divide(solve['B'], solve['A'])):.3f}")
    a, b = sims["A"], sims["B"]
    same = all(np.array_equal(x.x.array, y.x.array) for x, y in
               zip([a.u, *a.states.values()], [b.u, *b.states.values()]))
    print(f"bit for bit: {same}; CG iterations A {a.monodomain.iterations}, "
          f"B {b.monodomain.iterations}")


if __name__ == "__main__":
    main()
