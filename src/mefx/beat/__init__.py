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
"""

from mefx.beat.coupling import VentricleCoupling
from mefx.beat.loop import Beat, BeatObserver
from mefx.beat.setup import FEEDBACKS, BeatSetup
from mefx.beat.metrics import pv_metrics

__all__ = ["Beat", "BeatObserver", "BeatSetup", "FEEDBACKS", "VentricleCoupling", "pv_metrics"]
