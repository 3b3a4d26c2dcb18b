"""What a scenario implies, checked on the built simulation before the first step.

The schema (:mod:`mefx.scenario`) refuses what can be judged from the file alone. What needs
the mesh or the cell model is judged here, once the :class:`~mefx.coupling.Simulation`
exists and before anything is written: vectors of a mesh file's dimension, stimuli that
reach no node, a probe in no cell, outputs and observers the mesh cannot take (errors,
naming the field), and stimuli too weak to excite a cell from rest (a warning with the
number: a run may mean it).
"""

from __future__ import annotations

import numpy as np
from mpi4py import MPI

from mefx.analysis import registry
from mefx.io.names import POTENTIAL
from mefx.scenario import BallStimulus, BoxStimulus, Scenario, ScenarioError


def check(sc: Scenario, sim, source: str = "scenario") -> list[str]:
    """Raise :class:`ScenarioError` (one line per problem, each naming its field) or return
    the warnings. Collective: every rank gets the same answer."""
    errors: list[str] = []
    dim = sim.mesh.geometry.dim
    if sc.mesh.kind == "file":
        try:
            sc.check_dimensions(dim, "the mesh file")
        except ValueError as e:
            errors.append(str(e))
    errors += _unreached_stimuli(sc, sim)
    errors += _outputs_the_mesh_cannot_take(sc, sim)
    errors += _probe_outside(sc, sim)
    warnings = _weak_stimuli(sc, sim)
    if errors:
        raise ScenarioError("\n".join(f"{source}: {e}" for e in errors))
    return warnings


def _unreached_stimuli(sc: Scenario, sim) -> list[str]:
    counts = sim.comm.allreduce(np.asarray(sim.stimulus.node_counts(), dtype=np.int64), op=MPI.SUM) \
        if sc.stimulus else []
    out = []
    for k, (s, n) in enumerate(zip(sc.stimulus, counts)):
        if n == 0:
            where = _region_text(s)
            out.append(f"stimulus[{k}]: its {s.region} region{where} holds no node of the mesh "
                       f"(bounds {_bounds_text(sim)}); the stimulus would do nothing")
    return out


def _region_text(s) -> str:
    if isinstance(s, BallStimulus):
        return f" (centre {tuple(s.centre)}, radius {s.radius:g} cm)"
    if isinstance(s, BoxStimulus):
        return f" (x {tuple(s.x)}, y {tuple(s.y)}" + (f", z {tuple(s.z)}" if s.z else "") + ")"
    return ""


def _bounds_text(sim) -> str:
    lo, hi = sim.domain.bounds()
    return " × ".join(f"[{a:.4g}, {b:.4g}]" for a, b in zip(lo, hi)) + " cm"


def _outputs_the_mesh_cannot_take(sc: Scenario, sim) -> list[str]:
    from mefx.io import figures

    dim = sim.mesh.geometry.dim
    cell = sim.mesh.topology.cell_name()
    out = []
    if sc.output.snapshots:
        why = figures.cannot_draw(dim, cell)
        if why:
            out.append(f"output.snapshots: {why}")
    for spec in registry.specs():
        if spec.preflight is not None and spec.declared_in(sc.analysis):
            out += spec.preflight(sc, sim)
    names = field_names(sc, sim)
    try:
        sim.output_functions(names)
    except KeyError as e:
        out.append(f"output.fields: {e.args[0]}")
    return out


def field_groups(sc: Scenario, sim) -> dict[float, tuple[str, ...]]:
    """Interval (ms) → the field names written at it, for this run."""
    from mefx.io.fields import DEFAULT_MECHANICS

    potential = (POTENTIAL,)
    mechanics = ("T_a", "lambda", *sim.feedback.output) if sim.feedback is not None else ()
    default = (*potential, *(DEFAULT_MECHANICS if mechanics else ()))
    return sc.output.field_groups(default, (*potential, *sim.states, *mechanics))


def field_names(sc: Scenario, sim) -> list[str]:
    return [n for names in field_groups(sc, sim).values() for n in names]


def _weak_stimuli(sc: Scenario, sim) -> list[str]:
    """A stimulus that cannot excite one cell from rest cannot excite tissue (which only
    adds an electrotonic sink): the single cell's peak potential, beside the threshold."""
    from mefx.cells import integrate

    model = sim.setup.ionic
    threshold = sc.analysis.activation_threshold
    out, peaks = [], {}
    for k, s in enumerate(sim.setup.stimuli):
        key = (s.amplitude, s.duration)
        if key not in peaks:
            pulse = lambda t, s=s: s.amplitude if t < s.duration - 1e-9 else 0.0  # noqa: E731
            _, traces = integrate(model, sim.dt, s.duration + 20.0, pulse)
            peaks[key] = float(np.max(traces[model.potential]))
        if peaks[key] < threshold:
            out.append(f"stimulus[{k}]: {s.amplitude:g} per ms for {s.duration:g} ms raises a "
                       f"single cell from rest to at most {peaks[key]:.4g} (the activation "
                       f"threshold is {threshold:g}): it will likely excite nothing")
    return out


def _probe_outside(sc: Scenario, sim) -> list[str]:
    from mefx.analysis.apd import in_mesh

    p = sc.analysis.probe
    if p is None or in_mesh(sim.mesh, p):
        return []
    return [f"analysis.probe: {tuple(p)} lies in no cell of the mesh (bounds "
            f"{_bounds_text(sim)}); place the probe in the tissue"]
