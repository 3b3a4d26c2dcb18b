"""Observers that measure a run (activation, CV, APD) and the measurements themselves.

An observer has three hooks, called by :class:`mefx.coupling.Simulation`:
``start(sim)`` once, ``after_step(sim)`` after every step, and ``finish(sim) -> dict``
returning the numbers it contributes to ``summary.json``. None of them may change the
state of the run.
"""

from mefx.analysis.base import Observer

__all__ = ["Observer"]
