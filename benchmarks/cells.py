#!/usr/bin/env python
"""Cost of one reaction step over the nodal arrays: the hand-written Fenton–Karma kernel
against the kernel generated from ``cells/models/fenton_karma.ode`` (forward Euler, and
Rush–Larsen for the gates), on states of a travelling wave.

Each kernel is timed in `--repeats` blocks of `--calls` calls, interleaved so that every
block of each kernel sees the same machine state; the medians and the ratios to the hand
kernel are printed.

    .venv/bin/python benchmarks/cells.py [--nodes 10201] [--repeats 9] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

import mefx  # noqa: F401
from mefx.cells import OdeModel
from mefx.ionic import FentonKarma
from mefx.telemetry import machine


def states(n: int, seed: int = 0):
    """A front: a third of the nodes excited, a third recovering, a third at rest."""
    rng = np.random.default_rng(seed)
    u = np.concatenate([rng.uniform(0.6, 1.0, n // 3), rng.uniform(0.0, 0.3, n // 3),
                        np.zeros(n - 2 * (n // 3))])
    return u, rng.uniform(0, 1, n), rng.uniform(0, 1, n)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, default=101 * 101)
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--calls", type=int, default=200)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    kernels = {"hand (mefx.ionic)": FentonKarma().reaction_step(),
               "generated, forward Euler": OdeModel.load("fenton-karma", "u", rush_larsen=()).reaction_step(),
               "generated, Rush-Larsen v, w": OdeModel.load("fenton-karma", "u").reaction_step()}
    u0, v0, w0 = states(a.nodes)
    i_extra, rhs = np.zeros(a.nodes), np.empty(a.nodes)
    times = {name: [] for name in kernels}
    for _ in range(a.repeats):
        for name, step in kernels.items():
            u, s = u0.copy(), [v0.copy(), w0.copy()]
            step(u, s, i_extra, 0.0, 0.1, rhs)            # warm
            t = time.perf_counter()
            for _ in range(a.calls):
                step(u, s, i_extra, 0.0, 0.1, rhs)
            times[name].append((time.perf_counter() - t) / a.calls * 1e6)
    med = {name: statistics.median(ts) for name, ts in times.items()}
    hand = med["hand (mefx.ionic)"]
    result = {"nodes": a.nodes, "us_per_step": med,
              "ratio_to_hand": {n: m / hand for n, m in med.items()}, "machine": machine()}
    if a.json:
        print(json.dumps(result))
        return
    print(f"reaction step over {a.nodes} nodes, median of {a.repeats} × {a.calls} calls")
    for name, m in med.items():
        print(f"  {name:30s} {m:8.1f} µs   {m / hand:5.2f} × hand")
    print(f"machine: {machine()}")


if __name__ == "__main__":
    main()
