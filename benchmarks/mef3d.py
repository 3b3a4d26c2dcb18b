#!/usr/bin/env python
"""A scroll wave under dynamic traction on a 3D slab: what the mechanics costs on top of
the electrophysiology alone, all included.

The slab (0, L)² × (0, lz) in cubes of side h (six tetrahedra each); S1 (left strip, 3h)
and S2 (the lower-left quadrant through all of z at ``--t-s2``) make a scroll wave with a
filament through the thickness. At the default h = 0.155 cm S2 at 320 ms makes one that
lives through the run (S2 at 295 ms, the paper-h timing of ``mefx reproduce spiral-drift
--length 12.4``, makes one that leaves by 550 ms: at this h the front is faster). The load
(dynamic traction) starts at t2 = t_S2 + 50 ms; case B by default (SAD, no SAC: with
G_s > 0 the scroll is driven out within ~200 ms, as the 2D spiral is). Both runs go to t2 untimed, then ``--duration`` ms are timed: the EP
alone (u, v, w written every ``--field-interval`` ms) and the coupled run (SAD + SAC +
active tension, the load-path scheme, the solid on ``--solid-coarsening`` k times fewer
cubes per side in x and y, fields on the reference slab with u). Scroll filaments are tracked
every 10 steps in both. Prints one JSON line: wall and split per step of each, the
ratio coupled / EP (target ≤ 1.5), set-up times, the filament count and length at the
end, memory peak (max over ranks) and the machine.

    .venv/bin/python benchmarks/mef3d.py [--length 12.4 --h 0.155 --lz 0.62]
    .venv/bin/mpiexec -n 2 .venv/bin/python benchmarks/mef3d.py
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

from mefx.analysis.filaments import ScrollFilaments
from mefx.coupling import ElectroSetup, Simulation
from mefx.diffusion import StressAssistedDiffusion
from mefx.feedback import MechanicsSetup
from mefx.geometry import Block
from mefx.io.fields import FieldWriter
from mefx.loading import preset
from mefx.mef import CASES, StretchActivatedCurrent
from mefx.stimulus import Stimulus, quadrant, strip
from mefx.telemetry import machine


def electro(block: Block, t_s2: float, mechanics: MechanicsSetup | None) -> ElectroSetup:
    L = block.lx
    stimuli = (Stimulus(strip("left", 3 * block.h, L, L), 0.0, 2.0, 2.0),
               Stimulus(quadrant("lower-left", L, L), t_s2, 2.0, 2.0))
    return ElectroSetup(geometry=block, stimuli=stimuli, mechanics=mechanics)


def mechanics(case: str, t2: float, k: int) -> MechanicsSetup:
    load = preset("dynamic-traction")
    law = load.law.__class__(load.law.kind, t2, load.law.period, load.law.tau, load.law.absolute)
    c = CASES[case]
    return MechanicsSetup(load.with_(law=law), sad=StressAssistedDiffusion(d1=c["d1"]),
                          sac=StretchActivatedCurrent(c["gs"]), solid_coarsening=k)


def timed(setup: ElectroSetup, t2: float, duration: float, folder: Path, names, interval: float,
          comm) -> tuple[dict, float]:
    t0 = time.perf_counter()
    sim = Simulation(setup, comm)
    setup_s = time.perf_counter() - t0
    sim.run(t2)                                          # to the load's onset, untimed
    sim.timings.reset()
    observers = [ScrollFilaments(every=10, t_from=t2),
                 FieldWriter(folder, names, interval)]
    summary = sim.run(t2 + duration, observers)
    sim.close()
    return summary, setup_s


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--length", type=float, default=12.4, help="slab side, cm")
    ap.add_argument("--h", type=float, default=0.155, help="cube side, cm")
    ap.add_argument("--lz", type=float, default=0.62, help="thickness, cm")
    ap.add_argument("--duration", type=float, default=1000.0, help="timed ms after t2")
    ap.add_argument("--case", default="B", choices=list(CASES))
    ap.add_argument("--t-s2", type=float, default=320.0, help="S2 time, ms")
    ap.add_argument("--solid-coarsening", type=int, default=4)
    ap.add_argument("--field-interval", type=float, default=10.0)
    args = ap.parse_args()
    comm = MPI.COMM_WORLD
    block = Block.with_spacing(args.length, args.length, args.lz, args.h)
    t_s2 = args.t_s2
    t2 = t_s2 + 50.0
    root = Path(tempfile.mkdtemp(prefix="mefx-mef3d-")) if comm.rank == 0 else None
    root = Path(comm.bcast(str(root) if root else None, root=0))

    ep, ep_setup = timed(electro(block, t_s2, None), t2, args.duration, root / "ep.bp",
                         ("V", "v", "w"), args.field_interval, comm)
    coupled, coupled_setup = timed(
        electro(block, t_s2, mechanics(args.case, t2, args.solid_coarsening)), t2, args.duration,
        root / "coupled.bp", ("V", "v", "w", "T_a", "lambda", "J", "p", "D_min_eigenvalue",
                              "D_max_eigenvalue"), args.field_interval, comm)

    steps = int(round(args.duration / 0.1))

    def brief(s, setup_s):
        f = s["scroll_filaments"]
        return {"wall_s": s["wall_s"], "steps": steps, "ms_per_step": s["ms_per_step"],
                "split_ms_per_step": s["split_ms_per_step"], "setup_s": setup_s,
                "filaments_last": f["filaments_last"], "length_last_cm": f["length_last_cm"],
                "fraction_with_filaments": f["fraction_with_filaments"]}

    result = {"benchmark": "mef3d", "length_cm": args.length, "h_cm": args.h, "lz_cm": args.lz,
              "cells": [block.nx, block.ny, block.nz], "ep_nodes": ep["dofs"],
              "t_s2_ms": t_s2, "t2_ms": t2, "timed_ms": args.duration, "case": args.case,
              "solid_coarsening": args.solid_coarsening,
              "scheme": coupled["mechanics"]["scheme"],
              "table_nodes": coupled["mechanics"].get("table_nodes"),
              "ep": brief(ep, ep_setup), "coupled": brief(coupled, coupled_setup),
              "coupled_over_ep": coupled["wall_s"] / ep["wall_s"],
              "coupled_over_ep_with_setup": (coupled["wall_s"] + coupled_setup)
              / (ep["wall_s"] + ep_setup),
              "memory_peak_mib": comm.allreduce(
                  resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, op=MPI.MAX),
              "ranks": comm.size, "machine": machine()}
    if comm.rank == 0:
        print(json.dumps(result))


if __name__ == "__main__":
    main()
