"""One heartbeat of the left ventricle with mechano-electric feedback (issue 23).

- :mod:`mefx.beat.loop`: the staggered loop on the LV mesh — the electrophysiology
  (TP06, excited from the endocardium) every EP step, the Land 2017 contraction driven by
  the cell's Ca_i and the solid's fibre stretch and its rate, and every N EP steps the
  solid (Holzapfel–Ogden, fibre active stress) under the cavity pressure of the
  circulation's phase, the cavity pressure an unknown of the solid's own Newton
  (:mod:`mefx.circulation.monolithic`); the paper's feedback switchable (``FEEDBACKS``);
  a beat saved between mechanics steps (``Beat.save``/``load``) resumes on any number of
  ranks.
- :mod:`mefx.beat.metrics`: what a beat's pressure–volume record says (EDV, ESV, EF, peak
  pressure, stroke work, dP/dt max).
"""

from mefx.beat.loop import FEEDBACKS, Beat, BeatObserver, BeatSetup, BeatStopped
from mefx.beat.metrics import pv_metrics

__all__ = ["Beat", "BeatObserver", "BeatSetup", "BeatStopped", "FEEDBACKS", "pv_metrics"]
