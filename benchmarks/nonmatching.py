#!/usr/bin/env python
"""The solid on its own coarser mesh (``solid_coarsening`` k): what it costs and what it
changes, at paper resolution (EP 100 × 100 squares), all measured in this one run.

1. Case B under cv-static (the load-path table: one solid solve): the planar CV
   (deformed frame) for k = 1, 2, 4, its difference from k = 1, and the set-up time (the
   solid solve and the table).
2. The literal scheme (a solid solve and a D assembly every step) under dynamic traction,
   case D: the cost per step of Steps 2–3 for k = 1, 2, 4, over ``--steps`` steps of a
   loaded slab.

Medians over ``--repeats``; prints one JSON line with the machine.

    .venv/bin/python benchmarks/nonmatching.py [--n 100] [--repeats 3] [--steps 20]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import mefx  # noqa: F401
from mpi4py import MPI

from mefx.analysis.activation import ActivationTimes
from mefx.analysis.cv import centre_line_nodes, planar_cv
from mefx.coupling import ElectroSetup, Simulation
from mefx.diffusion import StressAssistedDiffusion
from mefx.feedback import MechanicsSetup
from mefx.geometry import Slab
from mefx.loading import preset
from mefx.mef import CASES, StretchActivatedCurrent
from mefx.stimulus import Stimulus, strip
from mefx.telemetry import machine

FEEDBACK = ("mechanics", "d_assembly", "stretch")


def setup(n: int, k: int, loading: str, case: str, scheme: str) -> ElectroSetup:
    slab = Slab.square(6.2, n)
    load = preset(loading)
    if load.law.kind != "constant":            # loaded from the first step
        load = load.with_(law=load.law.__class__(load.law.kind, 0.0, load.law.period,
                                                 load.law.tau, load.law.absolute))
    c = CASES[case]
    ms = MechanicsSetup(load, sad=StressAssistedDiffusion(d1=c["d1"]),
                        sac=StretchActivatedCurrent(c["gs"]), scheme=scheme, solid_coarsening=k)
    return ElectroSetup(geometry=slab, mechanics=ms,
                        stimuli=(Stimulus(strip("left", 3 * slab.h, 6.2, 6.2)),))


def cv_case(n: int, k: int) -> dict:
    t0 = time.perf_counter()
    with Simulation(setup(n, k, "cv-static", "B", "auto")) as sim:
        setup_s = time.perf_counter() - t0
        act = ActivationTimes()
        fit = centre_line_nodes(sim.coords, 6.2, 6.2)
        sim.run(300.0, [act], stop=lambda s: act.all_activated(fit), stop_every=50)
        deformed = sim.deformed_coords()
        g = sim.gatherer
        cv = planar_cv(g.coords, act.map, 6.2, 6.2, positions=deformed).cv_m_per_s if g.is_root else None
        solid_dofs = sim.feedback.mech.W.dofmap.index_map.size_global * sim.feedback.mech.W.dofmap.index_map_bs
    return {"cv": cv, "setup_s": setup_s, "solid_dofs": solid_dofs}


def literal_case(n: int, k: int, steps: int) -> dict:
    with Simulation(setup(n, k, "dynamic-traction", "D", "literal")) as sim:
        sim.run(5 * sim.dt)                      # past the first factorisations
        sim.timings.reset()
        sim.run(sim.t + steps * sim.dt)
        split = sim.timings.per_step_ms(steps)
    return {"feedback_ms_per_step": sum(split.get(c, 0.0) for c in FEEDBACK),
            "split_ms_per_step": split}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--ks", type=int, nargs="+", default=[1, 2, 4])
    a = ap.parse_args()
    out = {"benchmark": "nonmatching", "n": a.n, "repeats": a.repeats, "steps": a.steps,
           "ranks": MPI.COMM_WORLD.size, "cv_static_B": {}, "literal_dynamic_traction_D": {}}
    for k in a.ks:
        runs = [cv_case(a.n, k) for _ in range(a.repeats)]
        out["cv_static_B"][k] = {"cv_m_per_s": runs[0]["cv"], "solid_dofs": runs[0]["solid_dofs"],
                                 "setup_s_median": statistics.median(r["setup_s"] for r in runs)}
        lits = [literal_case(a.n, k, a.steps) for _ in range(a.repeats)]
        out["literal_dynamic_traction_D"][k] = {
            "feedback_ms_per_step_median": statistics.median(r["feedback_ms_per_step"] for r in lits),
            "split_ms_per_step": lits[0]["split_ms_per_step"]}
    ref = out["cv_static_B"][a.ks[0]]
    for k, r in out["cv_static_B"].items():
        if r["cv_m_per_s"] is not None and ref["cv_m_per_s"] is not None:
            r["cv_difference_from_k1"] = r["cv_m_per_s"] - ref["cv_m_per_s"]
        r["setup_speedup_vs_k1"] = ref["setup_s_median"] / r["setup_s_median"]
    lit0 = out["literal_dynamic_traction_D"][a.ks[0]]["feedback_ms_per_step_median"]
    for r in out["literal_dynamic_traction_D"].values():
        r["feedback_speedup_vs_k1"] = lit0 / r["feedback_ms_per_step_median"]
    out["machine"] = machine()
    if MPI.COMM_WORLD.rank == 0:
        print(json.dumps(out, default=float))


if __name__ == "__main__":
    main()
