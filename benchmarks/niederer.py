#!/usr/bin/env python
"""The Niederer et al. 2011 N-version EP benchmark (BENCHMARKS.md §1) at one (Δx, Δt).

20 × 7 × 3 mm block of tetrahedra, fibres along x, the ten Tusscher–Panfilov 2006
epicardial model (mefx's own transcription, compiled), σ the harmonic means of the
intra/extracellular pairs, χ = 1400 /cm, C_m = 1 µF/cm², 50 000 µA/cm³ for 2 ms in
[0, 1.5]³ mm, activation = V crossing 0 mV upward (interpolated in time). Prints the
activation times at P1–P9, the wall time and its split, the vertices and the memory peak.

    .venv/bin/python benchmarks/niederer.py [--dx 0.5] [--dt 0.05] [--json]
    .venv/bin/mpiexec -n 2 .venv/bin/python benchmarks/niederer.py --dx 0.2 --dt 0.01

The published range at Δx 0.1 mm, Δt 0.005 ms: P8 between 37.8 and 48.7 ms over 11 codes.
This is a measurement placed beside it, not tuned to it.
"""

from __future__ import annotations

import argparse
import json
import resource
import time

import numpy as np

import mefx  # noqa: F401
from mpi4py import MPI

from mefx.analysis.activation import ActivationTimes
from mefx.cells import OdeModel
from mefx.coupling import ElectroSetup, Simulation
from mefx.geometry import Block
from mefx.monodomain import LinearSolver
from mefx.stimulus import Box, Stimulus
from mefx.telemetry import machine
from mefx.tissue import Tissue, harmonic

MM = 0.1   # cm
POINTS = {"P1": (0, 0, 0), "P2": (0, 7, 0), "P3": (20, 0, 0), "P4": (20, 7, 0),
          "P5": (0, 0, 3), "P6": (0, 7, 3), "P7": (20, 0, 3), "P8": (20, 7, 3),
          "P9": (10, 3.5, 1.5)}


def tissue() -> Tissue:
    return Tissue(1400.0, 1.0, harmonic(0.17, 0.62) / 100, harmonic(0.019, 0.24) / 100,
                  (1.0, 0.0, 0.0))


def activation_at(sim: Simulation, times: np.ndarray, points: dict) -> dict:
    """Activation (ms) at each point: the P1 interpolant of the nodal times in the cell
    holding it (the node's own time where the point is a node). Collective."""
    import dolfinx

    f = dolfinx.fem.Function(sim.V)
    f.x.array[:] = np.nan_to_num(times, nan=np.inf)
    mesh = sim.mesh
    tree = dolfinx.geometry.bb_tree(mesh, mesh.topology.dim)
    n_owned_cells = mesh.topology.index_map(mesh.topology.dim).size_local
    out = {}
    for name, p in points.items():
        x = np.array([p], dtype=float) * MM
        cells = dolfinx.geometry.compute_colliding_cells(
            mesh, dolfinx.geometry.compute_collisions_points(tree, x), x).links(0)
        cells = cells[cells < n_owned_cells]
        local = float(f.eval(x, cells[:1])[0]) if len(cells) else np.nan
        found = [v for v in sim.comm.allgather(local) if not np.isnan(v)]
        if not found:
            raise ValueError(f"{name} {p} mm is outside the block")
        out[name] = found[0] if np.isfinite(found[0]) else None
    return out


def run(dx_mm: float, dt: float, t_end: float = 150.0, mass: str = "consistent",
        comm=MPI.COMM_WORLD) -> dict:
    t0 = time.perf_counter()
    block = Block.with_spacing(20 * MM, 7 * MM, 3 * MM, dx_mm * MM)
    t = tissue()
    stim = Stimulus(Box(0, 1.5 * MM, 0, 1.5 * MM, 0, 1.5 * MM), 0.0, 2.0, t.stimulus_rate(50000.0))
    setup = ElectroSetup(slab=block, ionic=OdeModel.load("tentusscher-panfilov-2006-epi"),
                         diffusion=t.tensor().tolist(), dt=dt, stimuli=(stim,), mass=mass,
                         solver=LinearSolver("cg", 1e-10))
    with Simulation(setup, comm) as sim:
        act = ActivationTimes(threshold=0.0)
        setup_s = time.perf_counter() - t0
        summary = sim.run(t_end, [act])
        points = activation_at(sim, act.times, POINTS)
        vertices = sim.V.dofmap.index_map.size_global
    peak = comm.allreduce(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, op=MPI.MAX)
    return {"dx_mm": dx_mm, "dt_ms": dt, "mass": mass, "activation_ms": points,
            "vertices": vertices, "ranks": comm.size, "setup_s": setup_s,
            "wall_s": summary["wall_s"], "ms_per_step": summary["ms_per_step"],
            "split_ms_per_step": summary["split_ms_per_step"],
            "linear_iterations_per_step": summary["linear_iterations_per_step"],
            "memory_peak_mib": peak, "stopped": summary.get("stopped")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=0.2, help="mm")
    ap.add_argument("--dt", type=float, default=0.01, help="ms")
    ap.add_argument("--t-end", type=float, default=150.0)
    ap.add_argument("--mass", default="consistent", choices=["consistent", "lumped"])
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    r = run(a.dx, a.dt, a.t_end, a.mass)
    if MPI.COMM_WORLD.rank:
        return
    r["machine"] = machine()
    if a.json:
        print(json.dumps(r))
        return
    print(f"Niederer 2011, dx {a.dx} mm, dt {a.dt} ms, {a.mass} mass, {r['vertices']} vertices, "
          f"{r['ranks']} rank(s)")
    print("activation (ms): " + ", ".join(f"{k} {v:.2f}" for k, v in r["activation_ms"].items()))
    print(f"wall {r['wall_s']:.1f} s + set-up {r['setup_s']:.1f} s, {r['ms_per_step']:.2f} ms/step "
          f"(split {', '.join(f'{k} {v:.2f}' for k, v in r['split_ms_per_step'].items())}), "
          f"CG {r['linear_iterations_per_step']:.1f} its/step, peak {r['memory_peak_mib']:.0f} MiB")
    print(f"machine: {r['machine']}")


if __name__ == "__main__":
    main()
