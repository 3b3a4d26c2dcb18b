"""What a run writes (``[output]``) and measures (``[analysis]``): the run's own keys, and
those of every optional observer of :mod:`mefx.analysis.registry`, gathered into
:class:`AnalysisConfig`."""

from __future__ import annotations

import inspect
from typing import Literal, Sequence

from pydantic import field_validator

from mefx.analysis import registry
from mefx.analysis.registry import ObserverSpec
from mefx.scenario._base import NonNegFloat, PositiveFloat, _Section


class OutputConfig(_Section):
    """What a run writes besides summary.json, final.npz and the activation maps."""

    fields: bool | Literal["all"] | tuple[str, ...] | dict[str, PositiveFloat] = True
    """Fields for ParaView (VTX, ``fields.bp``): ``true`` writes the potential V (with
    [mechanics] the displacement u is written beside the fields whatever is named) every
    ``field_interval``; ``"all"`` adds every state of the cell model and with [mechanics]
    T_a, lambda, J, p and the eigenvalues of D (not by default: a 4 s, 40 x 40 coupled
    slab's fields.bp stays under 100 MB; ``mefx.io.fields.DEFAULT_MECHANICS`` says why);
    a list names the fields, by the names of ``docs/outputs.rst`` (:mod:`mefx.io.names`);
    a table gives each named field its own interval in ms (``{ V = 1.0, Ca_i = 5.0 }``:
    fields sharing an interval share a file, ``fields.bp`` for ``field_interval``'s,
    ``fields-<interval>ms.bp`` for the others); ``false`` writes none. The mesh is written once (see ``mesh``)."""
    mesh: Literal["reference", "deformed"] = "reference"
    """With [mechanics]: ``reference`` writes the reference mesh once and the displacement
    u beside the fields (the deformed state x = X + u: ParaView's Warp By Vector on u,
    scale factor 1); ``deformed`` writes every frame on the moving mesh x = X + u (its
    geometry again in each frame: a larger file). Without mechanics the mesh is written
    once either way."""
    field_interval: PositiveFloat = 2.0
    """Time between field outputs, ms."""
    field_precision: Literal["single", "double"] = "single"
    """The fields' values in the VTX files: ``single`` (float32: a relative 6e-8, below
    the solvers' tolerances) or ``double`` (float64, twice the bytes). final.npz and the
    checkpoints are double either way."""
    snapshots: tuple[NonNegFloat, ...] = ()
    """Times, ms, of PNG frames of the potential V (``frames/V_<t>ms.png``)."""
    isochrone_step: PositiveFloat = 10.0
    """Spacing of the isochrone lines of the activation map, ms."""
    checkpoint_interval: PositiveFloat | None = 100.0
    """Time between checkpoints for ``--resume``, ms (none: no checkpoints)."""

    @field_validator("fields")
    @classmethod
    def _named_once(cls, v):
        if isinstance(v, (tuple, dict)) and not v:
            raise ValueError("name at least one field, or give false for none")
        if isinstance(v, tuple) and len(set(v)) < len(v):
            raise ValueError("a field is named twice")
        from mefx.io.names import RENAMED

        for old in RENAMED.keys() & set(v if isinstance(v, (tuple, dict)) else ()):
            raise ValueError(f"{old!r} is now {RENAMED[old]!r} (the potential; u names the "
                             f"displacement, written with [mechanics] by itself)")
        return v

    def field_groups(self, default: tuple[str, ...], every: tuple[str, ...]) -> dict[float, tuple[str, ...]]:
        """Interval (ms) → the fields written at it; ``default`` is what ``true`` writes,
        ``every`` what ``"all"`` does."""
        f = self.fields
        if f is False:
            return {}
        if isinstance(f, dict):
            groups: dict[float, tuple[str, ...]] = {}
            for name, interval in f.items():
                groups[interval] = (*groups.get(interval, ()), name)
            return groups
        names = default if f is True else every if f == "all" else f
        return {self.field_interval: tuple(names)}


class RunKeys(_Section):
    """What a run measures. Thresholds are in the cell model's potential: 0.5 and 0.1 of
    the nondimensional Fenton–Karma u by default; for a model in mV say so (e.g. 0.0 for
    activation, as the Niederer benchmark does)."""

    activation_threshold: float = 0.5
    """Potential at which a node counts as activated."""
    probe: tuple[float, float] | tuple[float, float, float] | None = None
    """Where the action potential is recorded, cm (default: the mesh centre)."""
    apd_threshold: float = 0.1
    """Potential that ends the action potential at the probe (APD)."""
    planar_cv: bool = True
    """Measure the planar conduction velocity (slab only)."""


def analysis_config(specs: Sequence[ObserverSpec]) -> type[_Section]:
    """The ``[analysis]`` section: the run's own keys (:class:`RunKeys`: activation, the
    probe, the planar CV), then each observer's section in the order of ``specs``
    (:func:`mefx.analysis.registry.keyed`); its docstring theirs, each on its own line. A
    key two of them declare is refused."""
    sections = [s.section for s in specs]
    seen: dict[str, str] = dict.fromkeys(RunKeys.model_fields, "the run")
    for spec in specs:
        for key in spec.section.model_fields:
            if key in seen:
                raise ValueError(f"analysis.{key}: declared by {seen[key]} and by {spec.name}")
            seen[key] = spec.name
    docs = [inspect.cleandoc(c.__dict__["__doc__"]) for c in (RunKeys, *sections)
            if c.__dict__.get("__doc__")]
    # pydantic orders fields from the last base to the first: the run's own keys lead
    return type("AnalysisConfig", (*reversed(sections), RunKeys),
                {"__doc__": "\n".join(docs), "__module__": __name__,
                 "__qualname__": "AnalysisConfig"})


AnalysisConfig = analysis_config(registry.keyed())
"""``[analysis]`` with the observers registered when :mod:`mefx.scenario` was imported;
:func:`mefx.scenario.root.rebuild` makes another one after :func:`mefx.analysis.registry.
register`."""
