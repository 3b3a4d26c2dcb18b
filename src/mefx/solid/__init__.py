"""One solid for every problem: strain energies (materials), active stress, a cardiac model
composing them with a volumetric treatment, boundary conditions on named regions with time
laws, the solver policy (chord Newton, (load, T_a) continuation) and the problem
:class:`Solid`; :mod:`mefx.solid.slab` holds the paper's loadings as boundary conditions."""

from mefx.solid.active import ACTIVE_KINDS, ActiveStress
from mefx.solid.bcs import BC_KINDS, Displacement, Fixed, Pressure, Spring, Traction
from mefx.solid.materials import (MATERIALS, TRACES, Guccione, HolzapfelOgden, Isochoric,
                                  MooneyRivlin, NeoHookean, pk2)
from mefx.solid.model import CardiacModel, Incompressible, Penalty
from mefx.solid.policy import SolidDiverged, SolveReport, SolverPolicy
from mefx.solid.problem import Solid, unit_fibre

__all__ = ["ACTIVE_KINDS", "ActiveStress", "BC_KINDS", "CardiacModel", "Displacement", "Fixed",
           "Guccione", "HolzapfelOgden", "Incompressible", "Isochoric", "MATERIALS", "MooneyRivlin",
           "NeoHookean", "Penalty", "Pressure", "Solid", "SolidDiverged", "SolveReport",
           "SolverPolicy", "Spring", "TRACES", "Traction", "pk2", "unit_fibre"]
