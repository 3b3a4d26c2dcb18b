#!/usr/bin/env python
"""The mechanics solve the coupled loop pays for, at paper resolution (100 × 100 squares,
91 003 Taylor–Hood dofs): cv-static from rest, then warm re-solves after a small load
increment, split into assembly / factorisation / the rest of Newton (linear solves and
SNES overhead), for chord Newton on the previous factorisation (default) and full Newton.
Also: how far T_a moves the solid under each active-stress term.

Medians over ``--repeats`` (each repeat a fresh solver), all measured in this one run.

    .venv/bin/python benchmarks/mechanics.py [--n 100] [--repeats 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import mefx  # noqa: F401
import numpy as np
import ufl
from mpi4py import MPI

from mefx.geometry import Slab
from mefx.loading import preset
from mefx.solid import ActiveStress, CardiacModel, Solid, SolverPolicy
from mefx.solid.slab import slab_solid
from mefx.telemetry import machine


def timed_solve(mech: Solid, s: float) -> dict:
    mech.timings.reset()
    t0 = time.perf_counter()
    report = mech.solve(s)
    wall = time.perf_counter() - t0
    split = dict(mech.timings.total)
    newton = split.pop("newton", 0.0)
    assembly, factor = split.get("assembly", 0.0), split.get("factorisation", 0.0)
    return {"wall_s": wall, "assembly_s": assembly, "factorisation_s": factor,
            "solve_and_overhead_s": newton - assembly - factor,
            "iterations": report.iterations, "jacobians": report.jacobians}


def solver_run(slab: Slab, jacobian: str, increments: int, ds: float) -> dict:
    t0 = time.perf_counter()
    mech = slab_solid(slab, preset("cv-static"), policy=SolverPolicy(jacobian=jacobian))
    setup = time.perf_counter() - t0
    cold = timed_solve(mech, 1.0)
    warm = [timed_solve(mech, 1.0 + ds * (k + 1)) for k in range(increments)]
    unchanged = timed_solve(mech, mech.converged_load)
    mech.close()
    return {"setup_s": setup, "cold": cold, "warm": warm, "unchanged": unchanged,
            "dofs": mech.W.dofmap.index_map.size_global}


def median_of(runs, path):
    vals = []
    for r in runs:
        v = r
        for key in path:
            v = v[key]
        vals.append(v)
    return statistics.median(vals)


def active_tension_effect(slab: Slab, ta_max: float = 9.58) -> dict:
    """Max |Δφ| (cm) when a T_a field (T_a max on the left half, smooth step) is switched on
    in the cv-static state, for each active term."""
    out = {}
    for active in ("J-Cinv", "Cinv", "fibre"):
        mech = slab_solid(slab, preset("cv-static"), CardiacModel(active=ActiveStress(active)))
        mech.solve(1.0)
        before = mech.displacement().x.array.copy()
        x = mech.V1.tabulate_dof_coordinates()[:, 0]
        mech.Ta.x.array[:] = ta_max * 0.5 * (1 - np.tanh((x - 0.5 * slab.lx) / 0.3))
        try:
            report = mech.solve()
            dphi = np.abs(mech.displacement().x.array - before).max()
            out[active] = {"max_dphi_cm": float(MPI.COMM_WORLD.allreduce(dphi, op=MPI.MAX)),
                           "iterations": report.iterations, "cuts": report.cuts}
        except Exception as e:      # report, do not hide: the paper's literal term may fail
            out[active] = {"error": str(e)[:300]}
        mech.close()
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--increments", type=int, default=5)
    ap.add_argument("--ds", type=float, default=0.005, help="load increment (fraction of 0.2 L)")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--skip-active", action="store_true")
    args = ap.parse_args()
    slab = Slab.square(6.2, args.n)
    result = {"machine": machine(), "n": args.n, "ranks": MPI.COMM_WORLD.size}
    for jac in ("modified", "full"):
        runs = [solver_run(slab, jac, args.increments, args.ds) for _ in range(args.repeats)]
        warm = [w for r in runs for w in r["warm"]]
        result[jac] = {
            "dofs": runs[0]["dofs"],
            "cold": {k: median_of(runs, ("cold", k)) for k in runs[0]["cold"]},
            "warm": {k: statistics.median(w[k] for w in warm) for k in warm[0]},
            "unchanged_load_s": median_of(runs, ("unchanged", "wall_s")),
        }
    result["warm_speedup_modified_vs_full"] = (result["full"]["warm"]["wall_s"]
                                               / result["modified"]["warm"]["wall_s"])
    if not args.skip_active:
        result["active_tension_effect"] = active_tension_effect(slab)
    if MPI.COMM_WORLD.rank:
        return
    if args.json:
        print(json.dumps(result))
        return
    m = result["machine"]
    print(f"machine: {m['cpu']}, {m['cores']} cores; ranks {result['ranks']}; "
          f"{result['modified']['dofs']} dofs; medians of {args.repeats} repeats")
    for jac in ("modified", "full"):
        r = result[jac]
        for label in ("cold", "warm"):
            c = r[label]
            print(f"  {jac:8s} {label:4s}: {c['wall_s']:.3f} s  ({c['iterations']:.0f} its, "
                  f"{c['jacobians']:.0f} Jacobians; assembly {c['assembly_s']:.3f}, "
                  f"factorisation {c['factorisation_s']:.3f}, solves+overhead "
                  f"{c['solve_and_overhead_s']:.3f})")
        print(f"  {jac:8s} same load re-solve: {r['unchanged_load_s']:.4f} s")
    print(f"  warm re-solve, chord vs full Newton: {result['warm_speedup_modified_vs_full']:.1f}x faster")
    for k, v in result.get("active_tension_effect", {}).items():
        print(f"  T_a (max 9.58, left half) with {k:7s}: " +
              (f"max |dphi| = {v['max_dphi_cm']:.3g} cm ({v['iterations']} its)" if "error" not in v
               else f"FAILED: {v['error'][:120]}"))


if __name__ == "__main__":
    main()
