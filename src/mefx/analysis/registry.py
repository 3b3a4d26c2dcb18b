"""The optional observers of a scenario's ``[analysis]``, each declared by one module.

A declaration (:class:`ObserverSpec`) says everything the configuration and the runner need:
its keys of ``[analysis]`` (``section``, a :class:`Section`: they become fields of
:class:`mefx.scenario.AnalysisConfig`, documented in the scenario reference like any
other), how the observers a scenario asks for are built (``build``), which files they
write into a run folder (``outputs``: ``clear_outputs`` removes them) and any rule across
sections (``check``). The runner iterates :func:`specs` and names none of them.

The built-in declarations are the modules of :mod:`mefx.analysis.declarations`, found
and imported on the first :func:`specs`; a module elsewhere (a plugin, a test) calls
:func:`register`. This module, the declarations and their sections import no dolfinx,
PETSc or UFL (a scenario is read and checked without the solver): a ``build`` imports its
observer class when it runs.
"""

from __future__ import annotations

import importlib
import pkgutil
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Callable, Sequence

from pydantic import BaseModel, ConfigDict, Field

PositiveFloat = Annotated[float, Field(gt=0)]
NonNegFloat = Annotated[float, Field(ge=0)]


class Section(BaseModel):
    """A table (or some keys of one) of a scenario file: unknown keys refused, immutable,
    each field's description the docstring written under it."""

    model_config = ConfigDict(extra="forbid", frozen=True, use_attribute_docstrings=True)


@dataclass(frozen=True)
class RunContext:
    """What a ``build`` may use of the run: the :class:`mefx.coupling.Simulation` ``sim``
    (built, not started), the run folder ``out`` (None: measurements only) and
    ``displacement(sim)``, this rank's nodal displacement (n_local, gdim), zero without a
    solid."""

    sim: Any
    out: Path | None
    displacement: Callable[[Any], Any]


@dataclass(frozen=True)
class ObserverSpec:
    """One optional observer (or a family sharing keys).

    ``section``: its keys of ``[analysis]``, each with a default (a scenario that does not
    name them runs without it). ``build(sc, ctx)``: the observers the scenario ``sc`` asks
    for (none when its keys are off), ``ctx`` a :class:`RunContext`. ``outputs``: glob
    patterns, relative to the run folder, of every file or folder they may write.
    ``needs_folder``: built only for a run with an output folder, after the caller's own
    observers (a map that is only ever written, never summarised). ``check(sc)``: a rule
    the whole scenario must satisfy, raising ``ValueError("analysis.<key>: ...")``.
    ``preflight(sc, sim)``: what the built mesh cannot give it, one line naming the key each
    (:mod:`mefx.preflight` reports them before the first step; collective).
    ``order``: where it stands among the others: the order they are built in (the order of
    their states in a checkpoint, which a resume checks, and of their numbers in
    summary.json); equal orders keep the order of registration. ``keys_order``: where its
    keys stand in ``[analysis]`` (and in the scenario reference), ``order`` when not
    given."""

    name: str
    section: type[Section]
    build: Callable[[Any, RunContext], Sequence[Any]]
    outputs: tuple[str, ...] = ()
    needs_folder: bool = False
    check: Callable[[Any], None] | None = None
    preflight: Callable[[Any, Any], list[str]] | None = None
    order: float = 100.0
    keys_order: float | None = None

    def declared_in(self, analysis) -> bool:
        """Whether the ``[analysis]`` section ``analysis`` holds this observer's keys (one
        validated before it was registered does not)."""
        return self.section.model_fields.keys() <= type(analysis).model_fields.keys()


_SPECS: dict[str, ObserverSpec] = {}
_found = False
_listeners: list[Callable[[], None]] = []


def register(spec: ObserverSpec) -> ObserverSpec:
    """Add (or replace, by name) an observer; the scenario schema is rebuilt with its keys.
    One whose keys the schema cannot take (a key another observer declares) is refused
    (``ValueError``) and the registry left as it was."""
    _discover()
    before = _SPECS.get(spec.name)
    _SPECS[spec.name] = spec
    try:
        _changed()
    except Exception:
        if before is None:
            del _SPECS[spec.name]
        else:
            _SPECS[spec.name] = before
        _changed()
        raise
    return spec


def unregister(name: str) -> None:
    """Remove an observer registered by name (its keys leave the schema)."""
    _discover()
    _SPECS.pop(name, None)
    _changed()


def specs() -> tuple[ObserverSpec, ...]:
    """Every registered observer, by ``order``."""
    _discover()
    return tuple(sorted(_SPECS.values(), key=lambda s: s.order))


def keyed() -> tuple[ObserverSpec, ...]:
    """Every registered observer, by ``keys_order``: the order of their keys in
    ``[analysis]``."""
    return tuple(sorted(specs(), key=lambda s: s.order if s.keys_order is None else s.keys_order))


def outputs() -> tuple[str, ...]:
    """The glob patterns of every file the registered observers write."""
    return tuple(p for s in specs() for p in s.outputs)


def on_change(callback: Callable[[], None]) -> None:
    """Call ``callback()`` after every :func:`register` / :func:`unregister` (the scenario
    schema rebuilds itself so)."""
    _listeners.append(callback)


def _changed() -> None:
    for callback in _listeners:
        callback()


def _discover() -> None:
    """Import every module of :mod:`mefx.analysis.declarations` once: each registers its
    own observer (with :func:`builtin`, which does not rebuild the schema: it is built
    after)."""
    global _found
    if _found:
        return
    _found = True
    from mefx.analysis import declarations

    for info in sorted(pkgutil.iter_modules(declarations.__path__), key=lambda m: m.name):
        importlib.import_module(f"{declarations.__name__}.{info.name}")


def builtin(spec: ObserverSpec) -> ObserverSpec:
    """Register a built-in declaration while :func:`specs` discovers them."""
    _SPECS[spec.name] = spec
    return spec
