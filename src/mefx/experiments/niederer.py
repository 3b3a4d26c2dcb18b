"""The Niederer et al. 2011 N-version EP benchmark
(docs: benchmarks, §Niederer et al. 2011), ``mefx reproduce niederer``: the 20 × 7 × 3 mm
block of tetrahedra, fibres along x, the ten Tusscher–Panfilov 2006 epicardial model (mefx's
transcription, compiled), σ the harmonic means of the intra/extracellular pairs,
χ = 1400 /cm, C_m = 1 µF/cm², 50 000 µA/cm³ for 2 ms in [0, 1.5]³ mm; activation = V
crossing 0 mV upward, interpolated in time.

Every (Δx, Δt) of the benchmark that finishes within an hour here, plus the two known causes
of the spread between codes at coarse Δx (lumped mass, ionic current at the quadrature
points) where they are cheap. The published range is placed beside the numbers, never
used to choose them.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

NAME = "niederer"
TITLE = "Niederer et al. 2011 EP benchmark"
MM = 0.1                                    # cm
SIDES_MM = (20.0, 7.0, 3.0)
POINTS_MM = {"P1": (0, 0, 0), "P2": (0, 7, 0), "P3": (20, 0, 0), "P4": (20, 7, 0),
             "P5": (0, 0, 3), "P6": (0, 7, 3), "P7": (20, 0, 3), "P8": (20, 7, 3),
             "P9": (10, 3.5, 1.5)}
DIAGONAL_POINTS = 101
T_END_MS = 150.0
V_TABLE = (-100.0, 80.0, 0.05)
"""TP06's lookup tables over V (mV: low, high, step) when tables are asked for
(``OdeModel.v_table``; P1–P9 within 5e-5 ms of the exact evaluation at Δx 0.5 mm,
tests/test_cells_tables.py)."""
PUBLISHED_P8_MS = (37.8, 48.7)
"""P8 over the 11 codes at Δx 0.1 mm, Δt 0.005 ms (Niederer et al. 2011, text)."""

# (Δx mm, Δt ms). FULL: every pair of the benchmark under an hour on one core of this machine
# (0.1 mm at 0.01 ms takes ~72 min: 287 ms/step), QUICK: ~3 min on 2 cores shared with other
# work. Each run ends once the block has activated (41–58 ms of the 150, lumped 128): 3.3×
# less work than runs to 150 ms, which took 5.7 min. Lumped mass and the current at the
# quadrature points (~20× the nodal reaction on tetrahedra: the cell model at 4 points per
# cell, 18.7 points per vertex at 0.5 mm) where they stay under ~30 min.
FULL = ((0.5, 0.05), (0.5, 0.01), (0.5, 0.005), (0.2, 0.05), (0.2, 0.01), (0.2, 0.005),
        (0.1, 0.05))
QUICK = ((0.5, 0.05), (0.5, 0.01), (0.2, 0.05))
# The finest Δx at the two finest Δt in the fast evaluation: TP06 through lookup tables over
# V (V_TABLE) and CG with ICC, 2.4× less per step than the exact evaluation with Jacobi at
# 0.1 mm (benchmarks/README.md; ~40 min exact to full activation at 0.005 ms on one quiet
# core, so ~16 min). The tables move P1–P9 by < 5e-5 ms at 0.5 and 0.2 mm
# (tests/test_cells_tables.py), ICC by < 1e-7 ms.
FAST_FULL = ((0.1, 0.01), (0.1, 0.005))
FAST_QUICK: tuple = ()
LUMPED_FULL = ((0.5, 0.05), (0.5, 0.01), (0.5, 0.005), (0.2, 0.05))
QUADRATURE_FULL = ((0.5, 0.05), (0.5, 0.01), (0.2, 0.05))
VARIANTS_QUICK = ((0.5, 0.05),)


def tissue():
    from mefx.tissue import Tissue, harmonic

    return Tissue(1400.0, 1.0, harmonic(0.17, 0.62) / 100, harmonic(0.019, 0.24) / 100,
                  (1.0, 0.0, 0.0))


def setup(dx_mm: float, dt: float, mass: str = "consistent", current: str = "nodal",
          v_table: tuple[float, float, float] | None = None, preconditioner: str = "jacobi"):
    from mefx.cells import OdeModel
    from mefx.coupling import ElectroSetup
    from mefx.geometry import Block
    from mefx.monodomain import LinearSolver
    from mefx.stimulus import Box, Stimulus

    block = Block.with_spacing(*(s * MM for s in SIDES_MM), dx_mm * MM)
    t = tissue()
    edge = 1.5 * MM
    stim = Stimulus(Box(0, edge, 0, edge, 0, edge), 0.0, 2.0, t.stimulus_rate(50000.0))
    cell = OdeModel.load("tentusscher-panfilov-2006-epi", v_table=v_table)
    return ElectroSetup(geometry=block, ionic=cell,
                        diffusion=t.tensor().tolist(), dt=dt, stimuli=(stim,), mass=mass,
                        solver=LinearSolver("cg", 1e-10, preconditioner=preconditioner),
                        ionic_current=current)


def diagonal_mm(n: int = DIAGONAL_POINTS) -> np.ndarray:
    return np.linspace(0.0, 1.0, n)[:, None] * np.asarray(POINTS_MM["P8"], float)


def run_one(dx_mm: float, dt: float, mass: str = "consistent", current: str = "nodal",
            t_end: float = T_END_MS, comm=None, faces_to: Path | None = None,
            observers=(), until_activated: bool = False,
            v_table: tuple[float, float, float] | None = None,
            preconditioner: str = "jacobi") -> dict:
    """One run of the benchmark: activation at P1–P9 and along P1–P8, the wall time, its
    split and the memory peak. ``faces_to``: also write the activation times of the nodes of
    the faces z = 0 and z = 3 mm there (npz, rank 0). ``observers``: more observers of the
    run (progress). ``until_activated``: stop (checked every 20 steps) once every node has
    activated, before ``t_end`` if it comes first: an activation time is the first upward
    crossing, so nothing after changes one, and every output is that of the run to
    ``t_end`` (``t_end_ms`` says where it stopped; the wall time is to there). ``v_table``:
    the cell model's lookup tables over V (``OdeModel.v_table``; None: exact);
    ``preconditioner``: CG's (``LinearSolver``; ICC is block Jacobi/ICC in parallel, so a
    run on 2 ranks then differs from 1 rank's by the solver tolerance). Collective."""
    import resource

    from mpi4py import MPI

    from mefx.analysis.activation import ActivationTimes, at_points
    from mefx.coupling import Simulation

    comm = comm or MPI.COMM_WORLD
    t0 = time.perf_counter()
    with Simulation(setup(dx_mm, dt, mass, current, v_table, preconditioner), comm) as sim:
        act = ActivationTimes(threshold=0.0)
        setup_s = time.perf_counter() - t0
        owned = np.arange(sim.V.dofmap.index_map.size_local)
        stop = (lambda s: act.all_activated(owned)) if until_activated else None
        summary = sim.run(t_end, [act, *observers], stop=stop)
        names = list(POINTS_MM)
        at = at_points(sim.V, act.times, np.array([POINTS_MM[k] for k in names], float) * MM)
        line = at_points(sim.V, act.times, diagonal_mm() * MM)
        vertices = sim.V.dofmap.index_map.size_global
        if faces_to is not None and act.map is not None:
            x = sim.gatherer.coords
            on = np.isclose(x[:, 2], 0.0) | np.isclose(x[:, 2], SIDES_MM[2] * MM)
            np.savez_compressed(faces_to, x_mm=x[on] / MM, activation_ms=act.map[on])
    peak = comm.allreduce(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, op=MPI.MAX)

    def ms(v):
        return float(v) if np.isfinite(v) else None

    return {"dx_mm": dx_mm, "dt_ms": dt, "mass": mass, "ionic_current": current,
            "v_table": None if v_table is None else list(v_table), "preconditioner": preconditioner,
            "activation_ms": {k: ms(v) for k, v in zip(names, at)},
            "diagonal_ms": [ms(v) for v in line], "vertices": vertices, "ranks": comm.size,
            "setup_s": setup_s, "wall_s": summary["wall_s"], "ms_per_step": summary["ms_per_step"],
            "split_ms_per_step": summary["split_ms_per_step"],
            "linear_iterations_per_step": summary["linear_iterations_per_step"],
            "memory_peak_mib": peak, "stopped": summary.get("stopped"),
            "t_end_ms": summary["t_end_ms"]}


def key(dx_mm: float, dt: float, mass: str, current: str, fast: bool = False) -> str:
    return f"dx={dx_mm:g}_dt={dt:g}_{mass}_{current}" + ("_tables_icc" if fast else "")


def fast_options(fast: bool) -> dict:
    """run_one's arguments of the fast evaluation (tables over V, CG + ICC) or the exact one."""
    return {"v_table": V_TABLE if fast else None, "preconditioner": "icc" if fast else "jacobi"}


def evaluation(r: dict) -> str:
    """How a run evaluated the cell model and preconditioned CG, in words."""
    cell = "exact" if r.get("v_table") is None else "tables over V"
    return f"{cell}, CG + {'ICC' if r.get('preconditioner') == 'icc' else 'Jacobi'}"


def case(params: dict, case_dir: Path) -> dict:
    """The sweep's case function (one run on one process), ended once the whole block has
    activated (the benchmark's outputs are activation times; on the quick grid that is a
    quarter to a third of the 150 ms, the quadrature-point current's run included)."""
    from mpi4py import MPI

    from mefx.experiments.display import PROGRESS_FILE, ProgressFile
    from mefx.telemetry import machine

    case_dir = Path(case_dir)
    case_dir.mkdir(parents=True, exist_ok=True)
    faces = case_dir / "faces.npz" if params.get("faces") else None
    t_end = params.get("t_end_ms", T_END_MS)
    r = run_one(params["dx_mm"], params["dt_ms"], params["mass"], params["ionic_current"],
                t_end, MPI.COMM_SELF, faces, [ProgressFile(case_dir / PROGRESS_FILE, t_end)],
                until_activated=True, **fast_options(bool(params.get("fast"))))
    # a pool process runs several cases: its peak is that of every run it did so far
    r["process_memory_peak_mib"] = r.pop("memory_peak_mib")
    return r | {"machine": machine()}


def grid(quick: bool) -> list[dict]:
    """The runs, the costliest first (so that a pool's last worker is not left with it)."""
    runs = [(dx, dt, "consistent", "nodal", False) for dx, dt in (QUICK if quick else FULL)]
    runs += [(dx, dt, "consistent", "nodal", True)
             for dx, dt in (FAST_QUICK if quick else FAST_FULL)]
    runs += [(dx, dt, "lumped", "nodal", False)
             for dx, dt in (VARIANTS_QUICK if quick else LUMPED_FULL)]
    runs += [(dx, dt, "consistent", "quadrature", False)
             for dx, dt in (VARIANTS_QUICK if quick else QUADRATURE_FULL)]
    runs.sort(key=lambda r: -(19 if r[3] == "quadrature" else 0.4 if r[4] else 1)
              / (r[0] ** 3 * r[1]))
    finest = min(dx for dx, *_ in runs)
    return [{"dx_mm": dx, "dt_ms": dt, "mass": m, "ionic_current": c, "fast": fast,
             "faces": dx == finest and m == "consistent" and c == "nodal"
             and dt == max(d for x, d, *_ in runs if x == finest)}
            for dx, dt, m, c, fast in runs]


def findings(runs: list[dict]) -> list[str]:
    """What the runs say about Δx, Δt, mass and the ionic current, in words with numbers."""
    # the exact evaluation where a (Δx, Δt) has both
    p8 = {(r["dx_mm"], r["dt_ms"], r["mass"], r["ionic_current"]): r["activation_ms"]["P8"]
          for r in sorted(runs, key=lambda r: r.get("v_table") is None)}
    out = []
    base = {k: v for k, v in p8.items() if k[2:] == ("consistent", "nodal")}
    for dt in sorted({k[1] for k in base}, reverse=True):
        series = sorted(((k[0], v) for k, v in base.items() if k[1] == dt), reverse=True)
        if len(series) < 2 or any(v is None for _, v in series):
            continue
        falls = all(b < a for (_, a), (_, b) in zip(series, series[1:]))
        text = " → ".join(f"{v:.2f} ms ({dx:g} mm)" for dx, v in series)
        out.append(f"Δt {dt:g} ms: P8 {text}: " + ("falls monotonically as Δx shrinks."
                                                   if falls else "**not monotone** in Δx."))
    for dx in sorted({k[0] for k in base}, reverse=True):
        series = sorted(((k[1], v) for k, v in base.items() if k[0] == dx and v is not None),
                        reverse=True)
        if len(series) >= 2:
            spread = max(v for _, v in series) - min(v for _, v in series)
            out.append(f"Δx {dx:g} mm: P8 moves by {spread:.2f} ms over Δt "
                       + ", ".join(f"{dt:g}" for dt, _ in series) + " ms ("
                       + ", ".join(f"{v:.2f}" for _, v in series) + ").")
    known = sorted(((k[0], k[1]), v) for k, v in base.items() if v is not None)
    if len(known) >= 2:
        (fine, v_fine), (coarse, v_coarse) = known[0], max(known, key=lambda kv: kv[0])
        out.append(f"P8 from the coarsest run to the finest: {v_coarse:.2f} ms (Δx {coarse[0]:g} "
                   f"mm, Δt {coarse[1]:g} ms) → {v_fine:.2f} ms (Δx {fine[0]:g} mm, Δt "
                   f"{fine[1]:g} ms), {v_fine - v_coarse:+.2f} ms.")
    fast = sorted((r["dx_mm"], r["dt_ms"]) for r in runs if r.get("v_table") is not None)
    if fast:
        out.append("Run with TP06 through lookup tables over V and CG + ICC (the exact "
                   "evaluation with CG + Jacobi elsewhere; within 5e-5 ms of it at Δx 0.5 and "
                   "0.2 mm): " + ", ".join(f"Δx {dx:g} mm, Δt {dt:g} ms" for dx, dt in fast)
                   + ".")
    for label, variant in (("lumped mass", ("lumped", "nodal")),
                           ("ionic current at the quadrature points", ("consistent", "quadrature"))):
        for k, v in sorted(p8.items(), reverse=True):
            ref = p8.get((k[0], k[1], "consistent", "nodal"))
            if k[2:] == variant and v is not None and ref is not None:
                out.append(f"{label} at Δx {k[0]:g} mm, Δt {k[1]:g} ms: P8 {v:.2f} ms, "
                           f"{v - ref:+.2f} ms from consistent mass with the nodal current.")
    return out


def run(ctx) -> dict:
    from mefx.experiments import plots
    from mefx.experiments.sweep import Case

    folder = ctx.folder(NAME)
    params = grid(ctx.mode.quick)
    cases = [Case(key(p["dx_mm"], p["dt_ms"], p["mass"], p["ionic_current"], p["fast"]), p)
             for p in params]
    res = ctx.sweep(cases, folder / "runs", "Niederer runs", fn=case)
    runs = [res[c.key] for c in cases if "activation_ms" in res[c.key]]
    failed = [c.key for c in cases if "activation_ms" not in res[c.key]]
    lo, hi = PUBLISHED_P8_MS
    base = [r for r in runs if r["mass"] == "consistent" and r["ionic_current"] == "nodal"]
    finest = min(base, key=lambda r: (r["dx_mm"], r["dt_ms"])) if base else None
    notes = [f"Published: P8 between {lo} and {hi} ms over the 11 codes at Δx 0.1 mm, Δt 0.005 ms."]
    rows = []
    if finest is not None:
        p8 = finest["activation_ms"]["P8"]
        inside = p8 is not None and lo <= p8 <= hi
        at = (f"P8 = {p8:.2f} ms" if p8 is not None
              else f"P8 never activated by {T_END_MS:g} ms (conduction failed)")
        notes.append(f"mefx at its finest run here (Δx {finest['dx_mm']:g} mm, Δt "
                     f"{finest['dt_ms']:g} ms; {evaluation(finest)}): {at}, "
                     + ("inside" if inside else "**outside**") + f" the published {lo}–{hi} ms.")
        rows.append({"dx_mm": finest["dx_mm"], "dt_ms": finest["dt_ms"], "P8_ms": p8,
                     "published_ms": [lo, hi], "inside": inside, "evaluation": evaluation(finest)})
    notes += findings(runs)
    if failed:
        notes.append(f"FAILED runs: {', '.join(failed)} (see runs/KEY/error.txt)")
    notes.append("Wall times: each run on one core of a pool that shares the machine's cores "
                 "(and whatever else ran beside it), to the time every node had activated (the "
                 f"run stops there: nothing after changes an activation time; {T_END_MS:g} ms "
                 "where some node never does); benchmarks/niederer.py times one run alone, "
                 f"to {T_END_MS:g} ms.")
    table = {"title": "Activation (ms) at P1–P9; wall time on one core",
             "header": ["Δx mm", "Δt ms", "mass", "I_ion", "TP06, CG", "vertices", *POINTS_MM,
                        "run to ms", "wall s"],
             "rows": [[r["dx_mm"], r["dt_ms"], r["mass"], r["ionic_current"], evaluation(r),
                       r["vertices"],
                       *(("—" if v is None else f"{v:.2f}") for v in r["activation_ms"].values()),
                       f"{r.get('t_end_ms', T_END_MS):.0f}", f"{r['wall_s']:.0f}"]
                      for r in sorted(runs, key=lambda r: (-r["dx_mm"], -r["dt_ms"], r["mass"],
                                                           r["ionic_current"]))]}
    figures = []
    if runs:
        plots.niederer_p8(folder / "p8_vs_dx.png", runs, PUBLISHED_P8_MS)
        plots.niederer_diagonal(folder / "diagonal.png", base or runs,
                                np.linalg.norm(diagonal_mm(), axis=1))
        figures += [{"file": "p8_vs_dx.png", "caption": "P8 activation against Δx for each Δt "
                     "(and lumped mass, quadrature-point current), the published range shaded"},
                    {"file": "diagonal.png", "caption": "Activation along the diagonal P1–P8"}]
    faces = [c for c in cases if c.params["faces"]]
    if faces and (folder / "runs" / faces[0].key / "faces.npz").exists():
        d = np.load(folder / "runs" / faces[0].key / "faces.npz")
        plots.niederer_faces(folder / "activation_map.png", d["x_mm"], d["activation_ms"],
                             SIDES_MM, faces[0].key)
        figures.append({"file": "activation_map.png",
                        "caption": f"Activation map of the faces z = 0 and z = 3 mm ({faces[0].key})"})
    return {"experiment": NAME, "title": TITLE, "benchmark": True, "runs": runs,
            "published_p8_ms": [lo, hi], "finest": rows, "notes": notes, "tables": [table],
            "figures": figures, "failed": failed, "rows": [], "claims": [], "options": {},
            "spec_item": "docs: benchmarks, §Niederer et al. 2011"}
