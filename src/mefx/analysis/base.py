"""What an observer is to the time loop (:class:`Observer`), and what one that leaves files
in a run folder adds (:class:`Outputs`): the runner asks each observer to write its own,
without knowing which it is."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Protocol

import numpy as np

if TYPE_CHECKING:
    from mefx.coupling import Simulation


class Observer(Protocol):
    def start(self, sim: "Simulation") -> None: ...

    def after_step(self, sim: "Simulation") -> None: ...

    def finish(self, sim: "Simulation") -> dict: ...


@dataclass(frozen=True)
class RunFolder:
    """Where and on what a finished run's observers write (rank 0): the ``folder``, the
    gathered P1 ``coords`` and ``cells``, the nodes' ``deformed`` positions (None when no
    solid moved them), the time the run ended ``t_end``, the mesh's bounds ``lo``, ``hi``,
    the isochrones' spacing and ``guarded(name, draw, *args, **kwargs)``, which draws and
    turns a failure into a warning of the run naming ``name``."""

    folder: Path
    coords: np.ndarray
    cells: np.ndarray
    deformed: np.ndarray | None
    t_end: float
    lo: np.ndarray
    hi: np.ndarray
    isochrone_step: float
    guarded: Callable[..., None]


class Outputs:
    """An observer that writes files into the run folder after the run: ``write_fields``
    on every rank (collective writers such as VTX), then ``write_outputs`` on rank 0. Both
    write nothing here; an observer overrides those it has."""

    def write_fields(self, folder: Path) -> None:
        """Collective outputs (every rank calls it)."""

    def write_outputs(self, run: RunFolder) -> None:
        """Rank 0's files: arrays, tables, figures."""
