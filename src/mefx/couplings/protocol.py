"""What the one coupled run (:class:`mefx.coupling.Simulation`) asks of a coupling: the one
protocol every coupling answers, the paper's feedback on a slab
(:class:`mefx.feedback.MechanicalFeedback`) and the beat's on a ventricle
(:class:`mefx.beat.coupling.VentricleCoupling` and the biventricle's).

After each EP step the run calls ``update(t, monodomain)`` (Steps 2–3 at the coupling's own
interval); a checkpoint holds ``checkpoint_state()`` (plain data and partition-free fields),
given back by ``restore_state(state)`` and then ``after_restore(monodomain, t)`` (the
diffusion operator of the restored state); the run's summary takes ``summary()``; ``close()``
frees the solvers. A coupling built outside the run (:class:`BuiltOutside`) also joins it by
``attach(sim)`` once the EP exists and brings its own EP-side fields and MEF current.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable


@runtime_checkable
class Coupling(Protocol):
    """Steps 2–3 of the run (module docstring). ``D``: the diffusion the EP starts with (a
    number, tensor or UFL expression, or one built on the mesh); ``output``: its output fields
    by name; ``mech``: its solid (or None)."""

    D: object
    output: dict
    mech: object

    def update(self, t: float, monodomain) -> None: ...

    def displacement(self, prepared: bool = False): ...

    def prepare_output(self) -> None: ...

    def refresh_output(self) -> None: ...

    def checkpoint_state(self) -> dict: ...

    def restore_state(self, state: dict) -> None: ...

    def after_restore(self, monodomain, t: float) -> None: ...

    def summary(self) -> dict: ...

    def close(self) -> None: ...


@runtime_checkable
class BuiltOutside(Coupling, Protocol):
    """A coupling passed to the run (``Simulation(..., coupling=...)``): ``lam_ep`` and
    ``Ta_ep`` (λ and T_a as P1 fields of the EP's mesh, what Step 1 reads), ``step_current``
    (the MEF part of Step 1, or None), and ``attach(sim)``, called once the EP exists and
    before the first ``update``."""

    lam_ep: object
    Ta_ep: object
    step_current: object

    def attach(self, sim) -> None: ...
