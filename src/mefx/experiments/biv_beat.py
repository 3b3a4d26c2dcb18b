"""One beat of the biventricle for each of the paper's feedbacks, ``mefx reproduce biv-beat
--out DIR [--quick]``: both cavities of one solid (:class:`mefx.beat.biventricle.
BiventricleCoupling`: TP06, Land 2017, Holzapfel–Ogden with a fibre active stress, the base
fixed) in Regazzoni et al. 2020's closed loop, one case per feedback
(``mefx.beat.FEEDBACKS``), run as a sweep (parallel, resumable) with
:mod:`mefx.experiments.beats` (what lv-beat's reproduction shares). results.json: per run
and per ventricle EDV, ESV, EF, peak pressure, stroke work, dP/dt max; the activation time
and APD90 (mean, max, per-node differences from the run without feedback), the fibre
stretch, Newton iterations, wall time; figures: the PV loops of both ventricles for every
feedback on one plot, the activation map.

Sizes (``SIZES``, read from the beat file ``scenarios/biv-beat.toml``: the file as written
and its ``[sizes.quick]``, ``[sizes.tiny]``): ``full`` 800 ms on h = 0.5 cm, the EP at
0.05 ms, the solid every 5 ms; ``quick`` 500 ms on h = 0.7 cm, the EP at 0.1 ms, the solid
every 10 ms; ``tiny`` (tests/test_biv_beat.py's beat) the same on h = 0.8 cm. The EP runs
on the solid's own mesh, where a wave started on the endocardium does not cross the wall:
the wall is excited apex to base (activation prescribed), so the feedbacks act on the EP
through the electrotonic load and the SAC only. The measured numbers: docs, ventricle page.
"""

from __future__ import annotations

import json
from pathlib import Path

from mefx.experiments import beats
from mefx.experiments.beats import CHECKPOINT_MS

NAME = "biv-beat"
TITLE = "A beating biventricle in a closed loop with mechano-electric feedback"
ITEM = "biventricle beat"

SCENARIO = "biv-beat.toml"
"""The beat file (``mefx/scenarios/``; ``scenarios/biv-beat.toml`` in the repository)."""

PARAMS = {"h": "mesh.h", "dt": "time.dt", "mech_every": "time.mech_every",
          "duration": "time.duration", "stimulus_ms": "stimulus.at_ms"}
"""A case's params and the beat file's keys they set."""

VENTRICLES = ("lv", "rv")


def scenario_path():
    return beats.scenario_path(SCENARIO)


SIZES = beats.read_sizes(SCENARIO, PARAMS)
"""Per size, read from the beat file: h (cm), the EP step dt and the solid every mech_every
EP steps, the beat's duration and when the wall is excited (ms)."""


def sizes(mode) -> dict:
    return SIZES.get(mode.name, SIZES["tiny"])


def setup_for(params: dict):
    """The case's :class:`~mefx.beat.biventricle.BiventricleSetup`: the beat file at
    ``params["size"]``, the other keys of ``PARAMS`` set over it, ``params["feedback"]``."""
    return beats.load_case(scenario_path(), params, PARAMS).setup(params["feedback"])


def metrics_of(feedback: str, lv: list[dict], rv: list[dict]) -> dict:
    """A case's numbers from its two records (rows of :data:`mefx.io.names.RECORD`): per
    ventricle :func:`mefx.beat.metrics.pv_metrics`, the fibre stretch over the wall."""
    from mefx.beat import pv_metrics

    return {"feedback": feedback, "lv": pv_metrics(lv), "rv": pv_metrics(rv),
            **beats.fibre_stretch(lv), "record": lv, "record_rv": rv}


class _LV:
    """A beat observer that reads one cavity (mefx.beat.outputs') given the LV's part of
    the loop's step (the end-systole it finds is the LV's)."""

    def __init__(self, observer):
        self.observer, self.name = observer, observer.name

    def start(self, beat) -> None:
        self.observer.start(beat)

    def after_mechanics(self, beat, state) -> None:
        from mefx.beat.biventricle import _Cavity

        self.observer.after_mechanics(beat, _Cavity(state, 0))

    def finish(self, beat):
        return self.observer.finish(beat)


def case(params: dict, case_dir: Path) -> dict:
    label = params["feedback"]
    out, _, coupling = beats.run_beat(setup_for(params), case_dir, label,
                                      params.get("checkpoint_ms", CHECKPOINT_MS),
                                      beats.checkpoint, NAME, wrap=_LV)
    return {**metrics_of(label, out["record"], list(coupling.record_rv)),
            **beats.run_numbers(out)}


def pv_table(runs: list[dict]) -> dict:
    """The table of every run's ventricles: EDV, ESV, EF, peak pressure, stroke work."""
    rows = []
    for r in runs:
        for v in VENTRICLES:
            m = r[v]
            rows.append([r["feedback"], v.upper(), f"{m['EDV_mL']:.3f}", f"{m['ESV_mL']:.3f}",
                         f"{100 * (m['EF'] or 0):.2f}", f"{m['peak_pressure_mmHg']:.1f}",
                         f"{m['stroke_work_mJ']:.3f}"])
    return {"title": "Every beat, both ventricles", "header": [
        "feedback", "ventricle", "EDV mL", "ESV mL", "EF %", "peak mmHg", "stroke work mJ"],
        "rows": rows}


def pv_curves(runs: list[dict]) -> list[dict]:
    """The PV loops the figure draws: per run, the LV's and the RV's (volume mL, pressure
    mmHg), labelled with the feedback, the ventricle and its EF."""
    from mefx.circulation import MMHG

    out = []
    for r in runs:
        for v, key in zip(VENTRICLES, ("record", "record_rv")):
            out.append({"feedback": r["feedback"], "ventricle": v,
                        "label": f"{r['feedback']} {v.upper()} (EF {100 * (r[v]['EF'] or 0):.1f} %)",
                        "volume_mL": beats.series(r[key], "cavity_volume_mL"),
                        "pressure_mmHg": [x / MMHG for x in
                                          beats.series(r[key], "cavity_pressure_kPa")]})
    return out


def pv_figure(folder: Path, runs: list[dict]) -> dict:
    """Both ventricles' PV loops of every run on one plot (``pv_loops.png``): one colour per
    feedback, the LV solid, the RV dashed."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5))
    colours = {}
    for c in pv_curves(runs):
        colour = colours.setdefault(c["feedback"], f"C{len(colours)}")
        ax.plot(c["volume_mL"], c["pressure_mmHg"], color=colour, label=c["label"],
                ls="-" if c["ventricle"] == "lv" else "--")
    ax.set_xlabel("cavity volume (mL)")
    ax.set_ylabel("cavity pressure (mmHg)")
    ax.legend(fontsize=7, ncol=2)
    ax.set_title("Pressure-volume loops, LV (solid) and RV (dashed), one colour per feedback")
    fig.tight_layout()
    fig.savefig(Path(folder) / "pv_loops.png", dpi=120)
    plt.close(fig)
    return {"file": "pv_loops.png",
            "caption": "PV loops of both ventricles, every feedback, on one plot"}


def _activation_figure(folder: Path) -> list[dict]:
    import shutil

    from mefx.beat.outputs import ACTIVATION_FIGURE

    src = folder / "runs" / "none" / ACTIVATION_FIGURE
    if not src.exists():
        return []
    shutil.copyfile(src, folder / "activation_none.png")
    return [{"file": "activation_none.png",
             "caption": "Activation time on the deformed epicardium, no feedback"}]


def rows_of(runs: list[dict], diffs: dict) -> list[dict]:
    """The report's rows: each ventricle's pressure–volume numbers (``LV EDV``, ...), then
    the run's maps, fibre stretch and solver, and the maps' differences from none."""
    rows = []
    for r in runs:
        fb = r["feedback"]
        for v in VENTRICLES:
            rows += beats.pv_rows(r[v], fb, prefix=f"{v.upper()} ")
        rows += beats.run_rows(r, fb) + beats.difference_rows(diffs, fb)
    return rows


def run(ctx) -> dict:
    folder = ctx.folder(NAME)
    size = sizes(ctx.mode)
    cases, runs, failed = beats.sweep_feedbacks(ctx, folder, size, "biventricle beats", case,
                                                done="lv")
    diffs = beats.map_differences(folder / "runs", [c.key for c in cases])
    notes = [f"Sizes: {json.dumps(size)} (h cm, the EP step dt ms, the solid every "
             "mech_every EP steps, ms). Excitation: the whole wall, apex to base at 0.5 m/s "
             "(activation prescribed: the EP on the solid's own mesh).",
             "Material: Holzapfel-Ogden, Holzapfel & Ogden 2009 Table 1 (kPa); active stress "
             "T_a along the fibres (Land 2017, Ca_i of TP06 in µM); base fixed; Regazzoni "
             "et al. 2020's closed loop scaled to the LV's cavity (V_LV/120 mL), filled at "
             "t = 0 to 8 mmHg (LV) and 4 mmHg (RV)."]
    notes += beats.stop_notes(runs, failed)
    out = {"experiment": NAME, "title": TITLE, "spec_item": ITEM, "rows": rows_of(runs, diffs),
           "claims": [], "options": {"sizes": size},
           "runs": [{k: v for k, v in r.items() if k not in ("record", "record_rv")}
                    for r in runs],
           "map_differences": diffs, "failed": failed, "notes": notes,
           "tables": [pv_table(runs)]}
    out["figures"] = [pv_figure(folder, runs)] if runs else []
    out["figures"] += _activation_figure(folder)
    return out
