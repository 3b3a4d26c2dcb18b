from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    from mefx.coupling import Simulation


class Observer(Protocol):
    def start(self, sim: "Simulation") -> None: ...

    def after_step(self, sim: "Simulation") -> None: ...

    def finish(self, sim: "Simulation") -> dict: ...
