"""The Land et al. 2015 cardiac mechanics benchmark (docs: benchmarks, §Land et al. 2015),
``mefx reproduce land``: the Guccione beam under a follower pressure (problem 1), the
inflated truncated ellipsoid (problem 2) and the same with fibres and active stress (problem
3), each at several mesh sizes, incompressible on Taylor–Hood P2/P1 tetrahedra (mm, kPa),
the ellipsoid's cells curved (second-order geometry), the loads ramped in equal steps.

The published values are placed beside the numbers, never used to choose them.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

NAME = "land"
TITLE = "Land et al. 2015 mechanics benchmark"
PUBLISHED = {"problem1.z_mm": (4.17, "about 4.17 (11 codes 4.02–4.19; Taylor–Hood FEniCS 4.169)"),
             "problem2.apex_endo_z_mm": (-26.61, "about −26.61 (converged entries)"),
             "problem2.apex_epi_z_mm": (-28.28, "about −28.28 (converged entries)")}
PUBLISHED_RANGE = {
    "problem3.apex_endo_z_mm": ((-13.8, -11.6), "−11.6 to −13.8 (most −11.8 to −12.7)"),
    "problem3.apex_epi_z_mm": ((-16.0, -15.2), "−15.2 to −16.0")}
"""Problem 3 has no consensus value: the range of the benchmark's participating codes."""
TOLERANCE = {"problem1.z_mm": 0.01, "problem2.apex_endo_z_mm": 0.005,
             "problem2.apex_epi_z_mm": 0.005}
"""The issue's acceptance bands (relative): 1 % for the beam, 0.5 % for the apices."""

BEAM_N_FULL = (1, 2, 3, 4, 6)       # cells across the 1 mm section (10 n along)
BEAM_N_QUICK = (1, 2, 3)
MESH_FAMILY = {"problem2": "structured", "problem3": "structured"}
"""Which ellipsoid meshes the report runs, per problem: ``structured``
(:func:`mefx.geometry.structured.family`, a set number of cells through the wall, refined
through it and along the meridian together) or ``gmsh`` (``TruncatedEllipsoid`` at sizes h,
whose wall is one cell thick for h ≥ 2 mm and two from h = 1.5: refining h first refines
along the wall only, so its series says nothing about convergence through it). Both run on
the structured family; problem 2 there with Guccione's Ψ read on the isochoric C̄
(:data:`ENERGY`: with Ψ(C) its Newton stalls at levels 2 and 3, the wall by the base
collapsing). ``grid(quick, family)`` takes one family for both or such a mapping."""
STRUCTURED_FULL = (1, 2, 3, 4, 5, 6)
"""Levels of :func:`mefx.geometry.structured.family` (cells through the wall) for problems 2
and 3; level 1 (one cell) is shown and left out of the trend (:func:`resolves_wall`). Level 6
is 46 366 dofs: problem 3 466 s on 2 shared ranks (level 5: 32 631, 360 s)."""
STRUCTURED_QUICK = (1, 2)
ELLIPSOID_H_FULL = (3.0, 2.5, 2.0, 1.75, 1.5)   # mm (1.25: ~74 000 dofs, estimated > 10 min for problem 3 alone)
WALL_RESOLVED = 0.05
"""A mesh resolves the 3 mm wall when at most this fraction of its cells spans it (a vertex
on both the endocardium and the epicardium: ``TruncatedEllipsoid.cells_spanning_wall``).
gmsh makes the wall one cell thick for h ≥ 2 mm (0.93–0.99 of the cells span it), half so at
1.75 (0.51) and two cells thick from h = 1.5 (0.006): the apex jumps there (problem 3's
endo apex −11.61 → −11.98 mm from h 1.75 to 1.5, after −11.57 to −11.63 over h 4–1.75),
the meshes above being refined along the wall only. A trend is judged on the resolved
meshes alone."""
ELLIPSOID_H_QUICK = (4.0, 3.0, 2.5)
GEOMETRY_ORDER = 2
"""The ellipsoid's cells are curved (second-order gmsh geometry): with straight-sided cells
the cavity is smaller than the ellipsoid's and the apex of problem 2 converges from 1 %
away (measured −26.34 mm at h 2.5 mm, −26.57 curved)."""
STEPS = {"problem1": 4, "problem2": 10, "problem3": 20}
ACTIVE_TENSION = 60.0
"""Problem 3's T_a (kPa), along the fibres."""
QUADRATURE_DEGREE = 4
"""The solid's quadrature (Ψ's exponentials would make UFL pick a very high one); problem
3's fibres are evaluated at its points."""


def problem1(n: int, comm):
    import ufl

    from mefx.geometry import Block
    from mefx.solid import CardiacModel, Fixed, Guccione, Pressure, Solid

    domain = Block(10.0, 1.0, 1.0, 10 * n, n, n).domain(comm)
    solid = Solid(domain, CardiacModel(Guccione(2.0, 8.0, 2.0, 4.0), active=None),
                  [Fixed("x0"), Pressure("z0", 0.004)], policy("problem1"),
                  fibres=(ufl.as_vector([1.0, 0.0, 0.0]),))
    return solid, {"problem1.z_mm": np.array([10.0, 0.5, 1.0])}


NEWTON_RTOL = 1e-7
"""Newton stops at ‖R‖ ≤ NEWTON_RTOL · max(‖R0‖, ‖R_ref‖), R_ref the residual of the full
load on the reference state (the problem's own force scale, mN). Before, ‖R‖ ≤ 1e-10 mN
absolute (or 1e-9 ‖R0‖): below the residual's round-off floor on fine meshes (5e-10 to 3e-9
mN, 1e-8 of ‖R_ref‖, at 35 000 dofs), so a converged step was rejected and cut until Newton
gave up (problem 2, gmsh h = 1.5: now 138 iterations, 2 cuts). Newton converges
quadratically here (‖R‖ 1 → 1e-3 → 1e-9), so the new test stops at most one iterate earlier:
problem 2 at h 4 and 3 takes 40 iterations instead of 44 and 46, its apices the same to
1e-3 mm, problem 1 the same to 1e-3 mm at 1–3 cells across."""


def policy(problem: str):
    """Full Newton to :data:`NEWTON_RTOL` of the problem's force scale, the loads ramped in
    ``STEPS[problem]`` equal increments (halved where Newton fails)."""
    from mefx.solid import SolverPolicy

    return SolverPolicy(rtol=NEWTON_RTOL, atol=0.0, reference_scale=True, jacobian="full",
                        steps=STEPS[problem], max_cuts=12, quadrature_degree=QUADRATURE_DEGREE)


def shape(mesh: str, size: float):
    """The ellipsoid of a mesh family at a size: ``gmsh`` (``TruncatedEllipsoid``, h = size
    mm, curved cells of :data:`GEOMETRY_ORDER`) or ``structured``
    (``structured.family(level = size)``: that many cells through the wall)."""
    from mefx.geometry import structured
    from mefx.geometry.shapes import TruncatedEllipsoid

    if mesh == "gmsh":
        return TruncatedEllipsoid(h=size, order=GEOMETRY_ORDER)
    if mesh == "structured":
        return structured.family(int(size))
    raise ValueError(f"land: mesh family must be 'gmsh' or 'structured', got {mesh!r}")


ENERGY = {"problem2": "isochoric", "problem3": "full"}
"""How each ellipsoid problem reads Guccione's Ψ: ``full`` Ψ(C) or ``isochoric`` Ψ(C̄)
(:class:`mefx.solid.materials.Isochoric`; the same continuum problem). Problem 2 reads Ψ(C̄): with Ψ(C)
Newton finds no state past 3–4 kPa on the structured meshes two cells through the wall (6
or 12 cells along the meridian, the Kuhn split mirrored or not), and with Ψ(C̄) levels
2–7 converge, the endocardial apex monotonically (docs: benchmarks). On the gmsh meshes
Ψ(C̄) moves problem 2's apices by 0.4 / 0.6 % at h = 3 mm (one cell through the wall: the
discretisation error there) and by 0.2 / 0.4 % at h = 1.5. Problem 3 keeps Ψ(C): it
converges on every structured level (its contraction thickens the wall where problem 2's
inflation thins it), and its recorded series is in that form."""


def ellipsoid(problem: str, h: float, comm, mesh: str = "gmsh", energy: str | None = None):
    """Problem 2 or 3 on the ellipsoid of ``mesh`` at size ``h``, Guccione's Ψ read as
    ``energy`` (:data:`ENERGY` of the problem if None): the solid and the reported points."""
    from mefx.geometry.fibres import EllipsoidFibres
    from mefx.solid import (ActiveStress, CardiacModel, Fixed, Guccione, Isochoric, Pressure,
                            Solid)

    energy = energy or ENERGY[problem]
    if energy not in ("full", "isochoric"):
        raise ValueError(f"land: energy must be 'full' or 'isochoric', got {energy!r}")
    read = Isochoric if energy == "isochoric" else (lambda material: material)
    shape_ = shape(mesh, h)
    domain = shape_.domain(comm)
    points = {f"{problem}.apex_endo_z_mm": shape_.apex("endo"),
              f"{problem}.apex_epi_z_mm": shape_.apex("epi")}
    if problem == "problem2":
        return Solid(domain, CardiacModel(read(Guccione(10.0, 1.0, 1.0, 1.0)), active=None),
                     [Fixed("base"), Pressure("endo", 10.0)], policy(problem)), points
    # the rule evaluated where the stress is (unit there), not interpolated from nodes
    fibres = EllipsoidFibres().at_quadrature(domain.mesh, QUADRATURE_DEGREE)
    solid = Solid(domain, CardiacModel(read(Guccione(2.0, 8.0, 2.0, 4.0)), ActiveStress("fibre")),
                  [Fixed("base"), Pressure("endo", 15.0)], policy(problem), fibres=fibres)
    solid.Ta.x.array[:] = ACTIVE_TENSION          # ramped with the pressure by the continuation
    return solid, points


def run_one(problem: str, size: float, comm=None, cut_to: Path | None = None,
            mesh: str = "gmsh", energy: str | None = None) -> dict:
    """One problem at one mesh size (``energy``: :func:`ellipsoid`'s): the reported
    positions, Newton iterations, dofs, wall time. ``cut_to``: write the mesh's vertices,
    reference and deformed, and its tetrahedra for the figures' sections (npz; serial runs
    only). Collective."""
    from mpi4py import MPI

    comm = comm or MPI.COMM_WORLD
    t0 = time.perf_counter()
    if problem == "problem1":
        solid, points = problem1(int(size), comm)
    else:
        energy = energy or ENERGY[problem]
        solid, points = ellipsoid(problem, size, comm, mesh, energy)
    setup_s = time.perf_counter() - t0
    spanning = None
    if problem != "problem1":
        from mefx.geometry.shapes import TruncatedEllipsoid

        spanning = TruncatedEllipsoid.cells_spanning_wall(solid.domain)     # any mesh of it
    record = solid.solve(1.0)
    names = list(points)
    deformed = solid.deformed(np.array([points[k] for k in names]))
    out = {"problem": problem, "size": size,
           "mesh": None if problem == "problem1" else mesh,
           "energy": None if problem == "problem1" else energy,
           "size_label": _label(problem, size, mesh),
           "dofs": solid.dofs, "cells": solid.domain.mesh.topology.index_map(3).size_global,
           "newton_iterations": record.iterations, "load_steps": len(record.fractions),
           "failed_steps": record.cuts, "setup_s": setup_s, "solve_s": record.wall_s,
           "wall_s": time.perf_counter() - t0, "ranks": comm.size,
           "cells_spanning_wall": spanning,
           "positions_mm": {k: deformed[i].tolist() for i, k in enumerate(names)},
           **{k: float(deformed[i][2]) for i, k in enumerate(names)}}
    if cut_to is not None:
        _write_cut(solid, problem, cut_to)
    solid.close()
    return out


def _label(problem: str, size: float, mesh: str) -> str:
    if problem == "problem1":
        return f"{int(size)} cells across"
    if mesh == "structured":
        s = shape(mesh, size)
        return f"{s.n_t}×{s.n_u}×{s.n_v} cells (t, u, v)"
    return f"h {size:g} mm"


def _write_cut(solid, problem: str, path: Path) -> None:
    """The mesh at its vertices: X reference, x = X + u deformed, the tetrahedra (P1 node
    numbers), from which the figures cut their sections (:data:`SECTIONS`)."""
    import dolfinx

    mesh = solid.domain.mesh
    u = solid.displacement()
    V1 = dolfinx.fem.functionspace(mesh, ("Lagrange", 1, (3,)))
    u1 = dolfinx.fem.Function(V1)
    u1.interpolate(u)
    X = V1.tabulate_dof_coordinates()
    cells = V1.dofmap.list[:mesh.topology.index_map(3).size_local]
    if mesh.comm.size == 1:
        np.savez_compressed(path, X=X, x=X + u1.x.array.reshape(-1, 3), cells=cells)


SECTIONS = {"problem1": (1, 0.5), "problem2": (1, 0.0), "problem3": (1, 0.0)}
"""The plane each figure cuts (axis, offset mm): the beam's mid-plane y = 0.5 (through the
reported point), the ellipsoid's axis plane y = 0."""


def resolves_wall(run: dict) -> bool:
    """Whether a run's mesh is at least two cells through the wall (:data:`WALL_RESOLVED`);
    the beam, and runs recorded before the fraction was, count as resolved."""
    spanning = run.get("cells_spanning_wall")
    return spanning is None or spanning <= WALL_RESOLVED


def _trend(values: list[float]) -> str:
    if len(values) < 3:
        return f"{len(values)} mesh{'es' if len(values) != 1 else ''} resolving the wall: no trend"
    steps = np.diff(values)
    monotone = bool(np.all(steps > 0) or np.all(steps < 0))
    shrinking = bool(np.all(np.abs(steps[1:]) < np.abs(steps[:-1])))
    return ("converging monotonically: each refinement moves it less" if monotone and shrinking
            else "changes shrink but change sign: not yet monotone" if shrinking
            else "not yet in the asymptotic range")


def case(params: dict, case_dir: Path) -> dict:
    from mpi4py import MPI

    from mefx.telemetry import machine

    case_dir = Path(case_dir)
    case_dir.mkdir(parents=True, exist_ok=True)
    return run_one(params["problem"], params["size"], MPI.COMM_SELF, case_dir / "cut.npz",
                   params.get("mesh", "gmsh")) | {"machine": machine()}


def grid(quick: bool, family: str | None = None) -> list[dict]:
    """The runs: the beam, and problems 2 and 3 on the ellipsoids of ``family``
    (:data:`MESH_FAMILY` if None), the costliest first."""
    family = family or MESH_FAMILY
    families = {p: family for p in ("problem2", "problem3")} if isinstance(family, str) else family
    beam = BEAM_N_QUICK if quick else BEAM_N_FULL
    runs = [{"problem": "problem1", "size": float(n)} for n in beam]
    for problem in ("problem2", "problem3"):
        mesh = families[problem]
        if mesh == "structured":
            sizes = STRUCTURED_QUICK if quick else STRUCTURED_FULL
        elif mesh == "gmsh":
            sizes = ELLIPSOID_H_QUICK if quick else ELLIPSOID_H_FULL
        else:
            raise ValueError(f"land: mesh family must be 'gmsh' or 'structured', got {mesh!r}")
        runs += [{"problem": problem, "size": float(h), "mesh": mesh} for h in sizes]
    # the costliest first: finest ellipsoids (small h, many cells through the wall)
    cost = lambda r: -r["size"] if r.get("mesh") == "structured" else r["size"]  # noqa: E731
    return sorted(runs, key=lambda r: (r["problem"] == "problem1", cost(r)))


def key(p: dict) -> str:
    """The run's folder name; the gmsh runs keep the names they had before the structured
    family existed."""
    if p.get("mesh") in (None, "gmsh"):
        return f"{p['problem']}_size={p['size']:g}"
    return f"{p['problem']}_{p['mesh']}={p['size']:g}"


def run(ctx) -> dict:
    from mefx.experiments import plots
    from mefx.experiments.sweep import Case

    folder = ctx.folder(NAME)
    params = grid(ctx.mode.quick)
    cases = [Case(key(p), p) for p in params]
    res = ctx.sweep(cases, folder / "runs", "Land runs", fn=case)
    runs = [res[c.key] for c in cases if "dofs" in res[c.key]]
    failed = [c.key for c in cases if "dofs" not in res[c.key]]
    finest = {}
    for problem in ("problem1", "problem2", "problem3"):
        mine = [r for r in runs if r["problem"] == problem]
        if mine:
            best = max(mine, key=lambda r: r["dofs"])
            finest[problem] = best
    out = {"experiment": NAME, "title": TITLE, "benchmark": True, "runs": runs, "failed": failed,
           "rows": [], "claims": [], "options": {}, "spec_item": "docs: benchmarks, §Land et al. 2015"}
    notes, table_rows = [], []
    for problem, best in finest.items():
        for k in (k for k in best if k.startswith(problem + ".")):
            out[k] = best[k]
            if k in PUBLISHED:
                value, text = PUBLISHED[k]
                rel = abs(best[k] - value) / abs(value)
                within = rel <= TOLERANCE[k]
                notes.append(f"{k} = {best[k]:.3f} mm at the finest mesh ({best['size_label']}, "
                             f"{best['dofs']} dofs); published {text}: {100 * rel:.2f} % off, "
                             + ("within" if within else "**outside**")
                             + f" the {100 * TOLERANCE[k]:g} % band.")
            if k in PUBLISHED_RANGE:
                (lo, hi), text = PUBLISHED_RANGE[k]
                notes.append(f"{k} = {best[k]:.3f} mm at the finest mesh ({best['size_label']}, "
                             f"{best['dofs']} dofs); the benchmark's codes {text} mm: "
                             + ("inside" if lo <= best[k] <= hi else "**outside**")
                             + " their range.")
    for problem in ("problem1", "problem2", "problem3"):
        series = sorted((r for r in runs if r["problem"] == problem), key=lambda r: r["dofs"])
        coarse = [r["size_label"] for r in series if not resolves_wall(r)]
        for k in (k for k in (series[0] if series else {}) if k.startswith(problem + ".")):
            values = [r[k] for r in series]
            resolved = [r[k] for r in series if resolves_wall(r)]
            trend = _trend(resolved)
            if len(resolved) >= 2:
                trend += (f"; the two finest {100 * abs(resolved[-1] / resolved[-2] - 1):.2f} %"
                          " apart")
            notes.append(f"{k} against refinement: " + ", ".join(f"{v:.3f}" for v in values)
                         + f" mm ({trend}"
                         + (f"; judged without {', '.join(coarse)}: one cell through the wall"
                            if coarse else "") + ").")
    for r in sorted(runs, key=lambda r: (r["problem"], r["dofs"])):
        z = [f"{r[k]:.4f}" for k in r if k.startswith(r["problem"] + ".")] + [""]
        table_rows.append([r["problem"], r["size_label"], r["dofs"], r["newton_iterations"],
                           r["load_steps"], z[0], z[1], f"{r['wall_s']:.0f}"])
    if failed:
        notes.append(f"FAILED runs: {', '.join(failed)} (see runs/KEY/error.txt)")
    out["notes"] = notes
    out["tables"] = [{"title": "Every run: reported z (mm), Newton iterations in total, wall time (s)",
                      "header": ["problem", "mesh", "dofs", "Newton", "load steps",
                                 "z (mm): beam point / endo apex", "z epi apex (mm)", "wall s"],
                      "rows": table_rows}]
    figures = []
    if runs:
        plots.land_convergence(folder / "convergence.png", runs, PUBLISHED)
        figures.append({"file": "convergence.png",
                        "caption": "Reported z against dofs, the published values dashed"})
    for problem, name, caption in (("problem1", "beam.png", "The deformed beam, its mid-plane"),
                                   ("problem2", "ellipsoid.png",
                                    "Problem 2: the ellipsoid cut through its axis, before and after"),
                                   ("problem3", "ellipsoid_active.png",
                                    "Problem 3: the ellipsoid cut through its axis, before and after")):
        best = finest.get(problem)
        cut = folder / "runs" / key(best) / "cut.npz" if best else None
        if cut is not None and cut.exists():
            d = np.load(cut)
            if "cells" not in d:             # written before sections were drawn
                notes.append(f"{name}: not drawn: {cut} holds no cells (written by an older "
                             "mefx); rerun with --force to draw the section")
                continue
            plots.land_cut(folder / name, d["X"], d["x"], d["cells"], caption,
                           *SECTIONS[problem])
            figures.append({"file": name, "caption": caption + f" ({best['size_label']})"})
    out["figures"] = figures
    return out
