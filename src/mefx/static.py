"""One mechanical state of the slab under a loading: solve it, measure it, write it out.

What ``mefx mechanics`` runs, and what the benchmarks and tests call.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mpi4py import MPI

from mefx.checks import finite
from mefx.diffusion import StressAssistedDiffusion
from mefx.geometry import Slab
from mefx.io.gather import P1Gatherer
from mefx.kinematics import MechanicalFields
from mefx.loading import Loading
from mefx.solid import CardiacModel, Solid, SolidDiverged, SolverPolicy
from mefx.solid.slab import loading_bcs


@dataclass(frozen=True)
class StaticProblem:
    loading: Loading
    slab: Slab = Slab()
    model: CardiacModel = CardiacModel()
    newton: SolverPolicy = SolverPolicy()
    sad: StressAssistedDiffusion = StressAssistedDiffusion()
    t: float | None = None            # None: the full load (factor 1)

    def __post_init__(self):
        for field, kind in (("loading", Loading), ("slab", Slab), ("model", CardiacModel),
                            ("newton", SolverPolicy), ("sad", StressAssistedDiffusion)):
            if not isinstance(getattr(self, field), kind):
                raise ValueError(f"StaticProblem.{field} must be a {kind.__name__} "
                                 f"(got {type(getattr(self, field)).__name__})")
        if self.t is not None:
            finite("StaticProblem", "t", self.t)

    @property
    def load_factor(self) -> float:
        return 1.0 if self.t is None else self.loading.law.factor(self.t)


@dataclass
class StaticResult:
    numbers: dict
    mechanics: Solid | None = None
    fields: MechanicalFields | None = None
    files: list = field(default_factory=list)


def solve(problem: StaticProblem, comm: MPI.Comm = MPI.COMM_WORLD, out: Path | None = None,
          active_tension: float = 0.0) -> StaticResult:
    """Solve from rest (with a uniform T_a); on divergence the numbers say so
    (``converged`` false, ``error``)."""
    slab = problem.slab
    wall0 = time.perf_counter()
    mech = Solid(slab.domain(comm), problem.model,
                 loading_bcs(problem.loading, (slab.lx, slab.ly)), problem.newton)
    numbers = {"loading": problem.loading.name, "amplitude": problem.loading.amplitude,
               "load_factor": problem.load_factor, "t_ms": problem.t, "n": slab.nx,
               "h_cm": slab.h, "dofs": _dofs(mech),
               "ranks": comm.size, "trace": getattr(problem.model.material, "trace", None),
               "active": problem.model.active_kind}
    mech.Ta.x.array[:] = active_tension
    numbers["T_a"] = active_tension
    try:
        report = mech.solve(problem.load_factor, t=problem.t)
    except SolidDiverged as e:
        numbers |= {"converged": False, "error": str(e), "wall_s": time.perf_counter() - wall0}
        return StaticResult(numbers, mech)
    wall = time.perf_counter() - wall0
    mf = MechanicalFields(mech)
    D = mf.diffusion_cells(problem.sad)
    pd = mf.definiteness(D)
    numbers |= {"converged": True, "newton_iterations": report.iterations,
                "load_cuts": report.cuts, "wall_s": wall,
                "sigma_centre": mech.cauchy_at(slab.centre).tolist(),
                **mf.ranges(),
                "sad": {"d0": problem.sad.d0, "d1": problem.sad.d1, "d2": problem.sad.d2,
                        "pullback": problem.sad.pullback,
                        "D_min_eigenvalue": pd.min_eigenvalue, "D_min_at": list(pd.location),
                        "indefinite_fraction": pd.indefinite_fraction},
                "split_s": dict(mech.timings.total)}
    result = StaticResult(numbers, mech, mf)
    if out is not None:
        result.files = write(result, problem, Path(out))
    return result


def _dofs(mech: Solid) -> int:
    return mech.dofs


def write(result: StaticResult, problem: StaticProblem, out: Path) -> list[str]:
    from mefx.io import figures
    from mefx.io.fields import write_state

    mech, mf = result.mechanics, result.fields
    comm = mech.mesh.comm
    if comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
    comm.barrier()
    f = mf.update_output(problem.sad)
    write_state(out / "state.bp", mf.displacement, list(f.values()), t=problem.t or 0.0)
    g = P1Gatherer(mf.V1)
    disp = mf.displacement.x.array.reshape(-1, 2)
    phi = [g.gather(np.ascontiguousarray(disp[:, k])) for k in range(2)]
    panels = {label: g.gather(f[name].x.array) for label, name in (
        ("fibre stretch λ (nondimensional)", "lambda"), ("σ_xx (stress units of c1, c2)", "sigma_xx"),
        ("J (nondimensional)", "J"),
        ("smallest eigenvalue of d (cm²/ms)", "d_min_eigenvalue"))}
    gathered = {name: g.gather(f[name].x.array) for name in f}
    files = ["state.bp", "state.png", "state.npz", "mechanics.json"]
    if g.is_root:
        np.savez(out / "state.npz", coords=g.coords, cells=g.cells,
                 u=np.column_stack(phi), **gathered)
        figures.mechanical_state(out / "state.png", g.coords, g.cells, np.column_stack(phi),
                                 panels, f"{problem.loading.name}, load factor "
                                 f"{problem.load_factor:.3g}")
        (out / "mechanics.json").write_text(json.dumps(result.numbers, indent=2) + "\n")
    return files
