#!/usr/bin/env python
"""The Niederer et al. 2011 N-version EP benchmark (docs: benchmarks, §Niederer et al. 2011)
at one (Δx, Δt).

The block, tissue, cell model and stimulus of :mod:`mefx.experiments.niederer` (which
``mefx reproduce niederer`` runs over the whole grid). Prints the activation times at
P1–P9, the wall time and its split (ionic = the cell model's step, diffusion = the linear
solve, analysis = the activation recorder), the vertices and the memory peak (max over
ranks of each rank's resident peak).

    .venv/bin/python benchmarks/niederer.py [--dx 0.2] [--dt 0.01] [--tables] [--pc icc] [--json]
    .venv/bin/mpiexec -n 2 .venv/bin/python benchmarks/niederer.py --dx 0.2 --dt 0.01

The published range at Δx 0.1 mm, Δt 0.005 ms: P8 between 37.8 and 48.7 ms over 11 codes.
This is a measurement placed beside it, not tuned to it.
"""

from __future__ import annotations

import argparse
import json

import mefx  # noqa: F401
from mpi4py import MPI

from mefx.experiments.niederer import T_END_MS, V_TABLE, run_one
from mefx.ionic_current import CURRENTS
from mefx.monodomain import PRECONDITIONERS
from mefx.telemetry import machine


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=0.2, help="mm")
    ap.add_argument("--dt", type=float, default=0.01, help="ms")
    ap.add_argument("--t-end", type=float, default=T_END_MS)
    ap.add_argument("--mass", default="consistent", choices=["consistent", "lumped"])
    ap.add_argument("--current", default="nodal", choices=CURRENTS, help="where I_ion is evaluated")
    ap.add_argument("--tables", action="store_true",
                    help=f"the cell model through lookup tables over V {V_TABLE} mV "
                         "(default: exact evaluation)")
    ap.add_argument("--pc", default="jacobi", choices=PRECONDITIONERS,
                    help="CG's preconditioner (icc: block Jacobi/ICC(0) per rank in parallel)")
    ap.add_argument("--until-activated", action="store_true",
                    help="stop once every node has activated (the outputs are unchanged)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    r = run_one(a.dx, a.dt, a.mass, a.current, a.t_end, until_activated=a.until_activated,
                v_table=V_TABLE if a.tables else None, preconditioner=a.pc)
    if MPI.COMM_WORLD.rank:
        return
    r["machine"] = machine()
    del r["diagonal_ms"]
    if a.json:
        print(json.dumps(r))
        return
    cell = f"tables {V_TABLE} mV" if a.tables else "exact"
    print(f"Niederer 2011, dx {a.dx} mm, dt {a.dt} ms, {a.mass} mass, {a.current} current, "
          f"TP06 {cell}, CG + {a.pc}, {r['vertices']} vertices, {r['ranks']} rank(s), "
          f"to {r['t_end_ms']:g} ms")
    print("activation (ms): " + ", ".join(f"{k} {v:.2f}" if v is not None else f"{k} -"
                                          for k, v in r["activation_ms"].items()))
    print(f"wall {r['wall_s']:.1f} s + set-up {r['setup_s']:.1f} s, {r['ms_per_step']:.2f} ms/step "
          f"(split {', '.join(f'{k} {v:.2f}' for k, v in r['split_ms_per_step'].items())}), "
          f"CG {r['linear_iterations_per_step']:.1f} its/step, peak {r['memory_peak_mib']:.0f} MiB")
    print(f"machine: {r['machine']}")


if __name__ == "__main__":
    main()
