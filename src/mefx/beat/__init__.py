"""One heartbeat of the left ventricle with mechano-electric feedback (issue 23).

- :mod:`mefx.beat.setup`: one beat's configuration (``BeatSetup``).
- :mod:`mefx.beat.coupling`: the ventricle as a coupling of the one coupled run
  (:class:`mefx.coupling.Simulation`): the electrophysiology (TP06, excited from the
  endocardium) every EP step, the Land 2017 contraction driven by the cell's Ca_i and the
  solid's fibre stretch and its rate, and every N EP steps the solid (Holzapfel–Ogden,
  fibre active stress) under the cavity pressure of the circulation's phase, the cavity
  pressure an unknown of the solid's own Newton (:mod:`mefx.circulation.monolithic`); the
  paper's feedback switchable (``FEEDBACKS``).
- :mod:`mefx.beat.loop`: ``Beat``, that run driven from Python with the beat's observers;
  a beat saved after any EP step (``Beat.save``/``load``) resumes on any number of ranks.
- :mod:`mefx.beat.metrics`: what a beat's pressure–volume record says (EDV, ESV, EF, peak
  pressure, stroke work, dP/dt max).

The names below are imported on first use (PEP 562), so that ``import mefx.beat.config``
(the beat file's schema) loads no dolfinx or PETSc.
"""

_API = {"VentricleCoupling": "mefx.beat.coupling", "Beat": "mefx.beat.loop",
        "BeatObserver": "mefx.beat.loop", "FEEDBACKS": "mefx.beat.setup",
        "BeatSetup": "mefx.beat.setup", "pv_metrics": "mefx.beat.metrics"}

__all__ = ["Beat", "BeatObserver", "BeatSetup", "FEEDBACKS", "VentricleCoupling", "pv_metrics"]


def __getattr__(name: str):
    if name not in _API:
        raise AttributeError(f"module 'mefx.beat' has no attribute {name!r}")
    from importlib import import_module

    value = getattr(import_module(_API[name]), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted([*globals(), *__all__])
