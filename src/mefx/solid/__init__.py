"""One solid for every problem: strain energies (materials), active stress, a cardiac model
composing them with a volumetric treatment, boundary conditions on named regions with time
laws, the solver policy (chord Newton, (load, T_a) continuation) and the problem
:class:`Solid` (:mod:`mefx.solid.problem`, its pieces in modules named for what they hold:
forms, snes, loads, continuation, bordered, checkpointing, derived, fibres);
:mod:`mefx.solid.slab` holds the paper's loadings as boundary conditions.

The descriptions (materials, active stress, model, bcs, policy) import no dolfinx or UFL:
a scenario checks them on loading. :class:`Solid` (dolfinx, PETSc) is imported on first
use."""

from mefx.solid.active import ACTIVE_KINDS, ActiveStress
from mefx.solid.bcs import BC_KINDS, Displacement, Fixed, Pressure, Spring, Traction
from mefx.solid.dynamics import Dynamics, density_in
from mefx.solid.materials import (MATERIALS, TRACES, Guccione, HolzapfelOgden, Isochoric,
                                  MooneyRivlin, NeoHookean, pk2)
from mefx.solid.model import CardiacModel, Compressible, Incompressible, Penalty
from mefx.solid.policy import SolidDiverged, SolveReport, SolverPolicy

__all__ = ["ACTIVE_KINDS", "ActiveStress", "BC_KINDS", "CardiacModel", "Compressible", "Displacement", "Dynamics",
           "Fixed", "Guccione", "HolzapfelOgden", "Incompressible", "Isochoric", "MATERIALS",
           "MooneyRivlin", "NeoHookean", "Penalty", "Pressure", "Solid", "SolidDiverged",
           "SolveReport", "SolverPolicy", "Spring", "TRACES", "Traction", "density_in", "pk2",
           "unit_fibre"]


def __getattr__(name: str):
    if name in ("Solid", "unit_fibre"):
        from mefx.solid import problem

        return getattr(problem, name)
    raise AttributeError(f"module 'mefx.solid' has no attribute {name!r}")
