"""The case function of every reproduction: one scenario run in its case folder, on
``MPI.COMM_SELF`` (it runs in a pool process or on a worker rank, see
:mod:`mefx.experiments.sweep`), or on the k ranks of a ``--ranks-per-case k`` case
(:func:`mefx.experiments.executors.case_comm`).

``params``:

- ``scenario``: a scenario dictionary (:mod:`mefx.experiments.build`);
- ``stop_when_cv_measured``: end the run once the planar CV is measured;
- ``start_from``: a state folder of a prefix run to start from (:mod:`mefx.experiments.prefix`),
  relative to the sweep's folder (so that a moved reproduction folder stays resumable);
- ``save_states``: times (ms) at which to save the state for later runs;
- ``quiescent_ms``: end the run once no node has been excited for this long after the
  last stimulus (:mod:`mefx.experiments.stops`);
- ``save_u``: times (ms) at which to keep u as arrays (:mod:`mefx.experiments.snapshots`).

Returns the run's summary without the scenario (it is in the params) and the machine.
"""

from __future__ import annotations

from pathlib import Path

from mefx.experiments.executors import on_case_comm

DROP = ("scenario", "machine", "setup_split_s")


@on_case_comm
def run(params: dict, case_dir: Path) -> dict:
    from mefx import runner
    from mefx import scenario as scn
    from mefx.experiments.display import PROGRESS_FILE, ProgressFile
    from mefx.experiments.executors import case_comm
    from mefx.experiments.prefix import StateSaver
    from mefx.experiments.snapshots import FieldSnapshots
    from mefx.experiments.stops import Quiescence
    from mefx.io import checkpoint

    case_dir = Path(case_dir)
    case_dir.mkdir(parents=True, exist_ok=True)
    scenario = params["scenario"]       # no per-node maps: no experiment reads them
    scenario = {**scenario, "analysis": {"maps": False, **scenario.get("analysis", {})}}
    sc = scn.from_dict(scenario, f"case {case_dir.name}")
    observers = [ProgressFile(Path(case_dir) / PROGRESS_FILE, sc.time.duration)]
    if params.get("save_states"):
        fp = checkpoint.fingerprint(sc.model_dump(mode="json"))
        observers.append(StateSaver(case_dir, params["save_states"], fp))
    if params.get("quiescent_ms"):
        last = max((s.end for s in sc.stimuli()), default=0.0)
        observers.append(Quiescence(params["quiescent_ms"], last))
    if params.get("save_u"):
        observers.append(FieldSnapshots(case_dir, params["save_u"]))
    start = params.get("start_from")
    summary = runner.run(sc, Path(case_dir), show_progress=False,
                         stop_when_cv_measured=bool(params.get("stop_when_cv_measured")),
                         comm=case_comm(), extra_observers=observers,
                         start_from=case_dir.parent / start if start else None)
    return {k: v for k, v in summary.items() if k not in DROP}
