#!/usr/bin/env python
"""The 4 s spiral of the paper's drift study at paper resolution, all included.

S1 (left strip, 0 ms) and S2 (lower-left quadrant, ``--t-s2``) on the unloaded slab make
the spiral; the loading (default dynamic traction) starts at t2 = 250 ms; case C (D1 = 0,
G_s = 0.125) by default. Spiral tips are tracked (every 1 ms) and u, v, w, T_a, λ, J, p and
the eigenvalues of D written for ParaView every ``--field-interval`` ms, as a user's run
would. Prints one JSON line: wall_s, steps, ms_per_step, the split per step (reaction, EP
solve, mechanics, D assembly, stretch, analysis, output), the memory peak, and
speedup_vs_literal: the literal scheme's cost per step (solid + D reassembly every step,
measured in this same process on ``--literal-steps`` steps of a loaded slab), divided by
ours (the literal scheme with mefx's chord Newton; and with a full Newton step, the
paper's). feedback_speedup compares Steps 2–3 alone (solid, D, λ).
The load-path table is built during set-up (setup_s; wall_with_setup_s adds it).

    .venv/bin/python benchmarks/spiral.py [--n 100] [--duration 4000] [--loading dynamic-traction]
    .venv/bin/mpiexec -n 2 .venv/bin/python benchmarks/spiral.py --length 12.4   # where it lives

``--length L``: the slab of side L at the paper's h (``--n`` squares per 6.2 cm), S2 and the
load timed as ``mefx reproduce spiral-drift --length L`` times them (the tip forms at the
centre: t_S2 = APD + L/(2 CV), t2 = t_S2 + 50 ms; mefx.experiments.sized).
"""

from __future__ import annotations

import argparse
import json
import resource
import tempfile
import time
from pathlib import Path

import mefx  # noqa: F401
from mpi4py import MPI

from mefx.analysis.tips import SpiralTips
from mefx.coupling import ElectroSetup, Simulation
from mefx.feedback import MechanicsSetup
from mefx.geometry import Slab
from mefx.io.fields import FieldWriter
from mefx.loading import preset
from mefx.solid import SolverPolicy
from mefx.mef import CASES, StretchActivatedCurrent
from mefx.diffusion import StressAssistedDiffusion
from mefx.experiments import sized
from mefx.experiments.modes import FULL
from mefx.stimulus import Stimulus, quadrant, strip
from mefx.telemetry import machine


FEEDBACK = ("mechanics", "d_assembly", "stretch")   # Steps 2-3 (docs: model, §Time stepping)


def setup(n: int, loading: str, case: str, t_s2: float, scheme: str, t2: float | None = None,
          jacobian: str = "modified", length: float = 6.2, coarsening: int = 1):
    slab = Slab.square(length, n)
    L = slab.lx
    load = preset(loading)
    if t2 is not None:
        load = load.with_(law=load.law.__class__(load.law.kind, t2, load.law.period,
                                                 load.law.tau, load.law.absolute))
    c = CASES[case]
    ms = MechanicsSetup(load, newton=SolverPolicy(jacobian=jacobian),
                        sad=StressAssistedDiffusion(d1=c["d1"]),
                        sac=StretchActivatedCurrent(c["gs"]), scheme=scheme,
                        solid_coarsening=coarsening)
    stimuli = (Stimulus(strip("left", 3 * slab.h, L, L), 0.0, 2.0, 2.0),
               Stimulus(quadrant("lower-left", L, L), t_s2, 2.0, 2.0))
    return ElectroSetup(geometry=slab, stimuli=stimuli, mechanics=ms)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--duration", type=float, default=4000.0)
    ap.add_argument("--loading", default="dynamic-traction")
    ap.add_argument("--case", default="C", choices=list(CASES))
    ap.add_argument("--t-s2", type=float, default=None,
                    help="S2 time, ms (default 230 on the 6.2 cm slab, else the centred rule)")
    ap.add_argument("--length", type=float, default=6.2, help="slab side, cm")
    ap.add_argument("--solid-coarsening", type=int, default=1,
                    help="the solid on n/k squares per side (the literal comparison too)")
    ap.add_argument("--field-interval", type=float, default=10.0)
    ap.add_argument("--literal-steps", type=int, default=100)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    comm = MPI.COMM_WORLD
    n = int(round(args.n * args.length / 6.2))
    t2 = None
    if abs(args.length - 6.2) > 1e-12:
        timed = sized("spiral-drift", FULL.with_(n=args.n), length=args.length)
        t2 = timed.spiral_t2_ms
        if args.t_s2 is None:
            args.t_s2 = timed.spiral_s2_ms
    if args.t_s2 is None:
        args.t_s2 = 230.0

    t0 = time.perf_counter()
    k = args.solid_coarsening
    sim = Simulation(setup(n, args.loading, args.case, args.t_s2, "auto", t2=t2,
                           length=args.length, coarsening=k), comm)
    setup_s = time.perf_counter() - t0
    folder = Path(tempfile.mkdtemp(prefix="mefx-spiral-")) if comm.rank == 0 else None
    folder = Path(comm.bcast(str(folder) if folder else None, root=0))
    observers = [SpiralTips(every=10, t_from=args.t_s2),
                 FieldWriter(folder / "fields.bp", ("V", "v", "w", "T_a", "lambda", "J", "p",
                                                    "D_min_eigenvalue", "D_max_eigenvalue"),
                             args.field_interval)]
    summary = sim.run(args.duration, observers)
    ours = summary["ms_per_step"]
    sim.close()

    literal = Simulation(setup(n, args.loading, args.case, args.t_s2, "literal", t2=0.0,
                               length=args.length, coarsening=k), comm)
    literal.run(args.literal_steps * literal.dt)
    literal_ms = 1e3 * sum(literal.timings.total.values()) / args.literal_steps
    literal.close()
    # the literal scheme with a full Newton step (Jacobian and factorisation every step)
    full = Simulation(setup(n, args.loading, args.case, args.t_s2, "literal", t2=0.0,
                            jacobian="full", length=args.length, coarsening=k), comm)
    full_steps = max(args.literal_steps // 5, 5)
    full.run(full_steps * full.dt)
    full_ms = 1e3 * sum(full.timings.total.values()) / full_steps
    full.close()

    tips = summary["spiral_tips"]
    result = {"benchmark": "spiral", "n": n, "length_cm": args.length, "solid_coarsening": k, "t2_ms": t2 or 250.0,
              "duration_ms": args.duration,
              "loading": args.loading, "case": args.case, "t_s2_ms": args.t_s2,
              "scheme": summary["mechanics"]["scheme"], "setup_s": setup_s,
              "wall_s": summary["wall_s"], "steps": summary["steps"], "ms_per_step": ours,
              "split_ms_per_step": summary["split_ms_per_step"],
              "table_nodes": summary["mechanics"].get("table_nodes"),
              "fallback": summary["mechanics"].get("fallback"),
              "literal_ms_per_step": literal_ms,
              "literal_split_ms_per_step": literal.timings.per_step_ms(args.literal_steps),
              "speedup_vs_literal": literal_ms / ours,
              "literal_full_newton_ms_per_step": full_ms,
              "speedup_vs_literal_full_newton": full_ms / ours,
              "wall_with_setup_s": summary["wall_s"] + setup_s,
              "feedback_speedup": (sum(literal.timings.per_step_ms(args.literal_steps).get(k, 0.0)
                                       for k in FEEDBACK) /
                                   max(sum(summary["split_ms_per_step"].get(k, 0.0)
                                           for k in FEEDBACK), 1e-12)),
              "memory_peak_mib": comm.allreduce(
                  resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, op=MPI.MAX),
              "tips_last": tips["tips_last"], "fraction_with_tips": tips["fraction_with_tips"],
              "ranks": comm.size, "machine": machine()}
    if comm.rank:
        return
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k}: {v}")


if __name__ == "__main__":
    main()
