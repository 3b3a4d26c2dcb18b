"""One beat of the left ventricle for each of the paper's feedbacks (issue 23),
``mefx reproduce lv-beat --out DIR [--quick]``: the beat loop of :mod:`mefx.beat` (TP06,
Land 2017, Holzapfel–Ogden with a fibre active stress, the base fixed, a three-element
Windkessel with the four phases), one case per feedback (``mefx.beat.FEEDBACKS``), run as a
sweep (parallel, resumable). results.json: per run EDV, ESV, EF, peak pressure, stroke
work, dP/dt max, activation time and APD90 (mean, max, and the per-node differences from
the run without feedback), the fibre-stretch range, Newton iterations, wall time; figures:
the PV loops on one plot and p, V against time with the phases shaded.

Sizes (``SIZES``, read from the beat file ``scenarios/lv-beat.toml``: the file as written
and its ``[sizes.quick]``, ``[sizes.tiny]``): ``full`` a beat of 800 ms on h = 0.35 cm, the
solid every 5 ms; ``quick`` 400 ms on h = 0.4 cm, every 10 ms; any other mode (tests) 60 ms
on h = 0.4 cm (h = 0.5 cm is too coarse: Newton stalls under 3 kPa on its curved cells).

What it costs: the cavity pressure is an unknown of the solid's Newton (the beat's
``coupling="monolithic"``, one Newton solve per mechanics step), which took the ``quick``
beat from 578 s (the circulation's secant re-solving the whole solid per trial pressure)
to about 20 s on one core. ``--quick`` for all five feedbacks (2026-12-23, ``/usr/bin/time
mefx reproduce lv-beat --quick``, 2 workers on 2 cores shared with other jobs, load ~2.5):
1 min 54 s of wall; a beat 18–43 s (EP 15.5 s of the 43, the solid 26.4 s: 40 mechanics
steps, 43 solves, 249 Newton iterations).

The ``quick`` numbers (400 ms; the solid on h 0.4 cm, 4 187 dofs, every 10 ms; the EP on
that mesh refined once, 1 320 nodes, excited from the endocardium at 20 ms; Land's
stretch rate solved inside the solid's Newton; phases without feedback: isovolumic
contraction from 30 ms, ejection 110–260 ms, relaxation to the end):

=========  ======  ======  =====  =========  =====  ========  ==========  =============
feedback   EDV mL  ESV mL  EF %   peak mmHg  SW mJ  dP/dt     activation  APD90 − none
                                                    mmHg/s    − none ms   mean (max) ms
=========  ======  ======  =====  =========  =====  ========  ==========  =============
none       3.1417  2.4220  22.91  102.3      9.349  1623      —           —
geometric  3.1417  2.4216  22.92  102.4      9.367  1638      −0.913      −0.086 (5.22)
sad        3.1417  2.4216  22.92  102.4      9.367  1638      −0.923      −0.077 (5.22)
sac        3.1417  2.4149  23.14  102.7      9.472  1658      −1.742      −0.067 (5.53)
sad+sac    3.1417  2.4149  23.14  102.7      9.472  1658      −1.750      −0.056 (5.51)
=========  ======  ======  =====  =========  =====  ========  ==========  =============

(SW: −∫p dV from end-diastole to 400 ms; the loop has not closed. Activation mean 32.97
ms, APD90 mean 293.07 ms without feedback; the differences are per node, their mean, and
the largest absolute difference at any node.) With the wave crossing the wall the deformation
alone (``geometric``: D pulled back, the filled wall stretched and thinned) brings the
activation 0.91 ms earlier on average and up to 8.6 ms at a node; SAD's stress terms add
0.01 ms to that; the SAC another 0.83 ms (it depolarises the stretched wall towards
threshold) and ejects 6.7 µL more. Before Land's stretch rate entered (λ alone) the
same sizes ejected more (EF 29.8 %, peak 118 mmHg): the cross-bridges' distortion resists
the fibres' shortening.

The ``full`` beat (2026-12-23, ``/usr/bin/time mefx reproduce lv-beat``, 2 workers sharing
the 2 cores with the test suite: 17 min 52 s of wall, 14 min of CPU; a beat 277–420 s,
EP 240 s of the 357 without feedback): 800 ms, the solid on h 0.35 cm (5 240 dofs) every
5 ms, the EP refined twice (10 925 nodes), excited from the endocardium at 100 ms; phases
without feedback: isovolumic contraction from 105 ms, ejection 180–330 ms, relaxation to
560 ms, then filling again (the loop closes):

=========  ======  ======  =====  =========  =====  ========  ==============  ============
feedback   EDV mL  ESV mL  EF %   peak mmHg  SW mJ  dP/dt     activation −    APD90 − none
                                                    mmHg/s    none, mean      mean (max)
                                                              (max) ms        ms
=========  ======  ======  =====  =========  =====  ========  ==============  ============
none       3.1308  2.3725  24.22  99.9       8.938  1656      —               —
geometric  3.1308  2.3729  24.21  99.9       8.946  1663      −0.933 (4.28)   −0.04 (4.12)
sad        3.1308  2.3729  24.21  99.9       8.946  1663      −0.953 (4.29)   −0.04 (4.05)
sac        3.1308  2.3661  24.42  100.1      9.052  1670      −1.177 (4.49)   +0.41 (4.57)
sad+sac    3.1308  2.3661  24.42  100.1      9.052  1670      −1.196 (4.53)   +0.42 (4.50)
=========  ======  ======  =====  =========  =====  ========  ==============  ============

(Activation mean 109.94 ms, APD90 mean 300.35 ms without feedback; on the epicardium SAD −
none is −1.43 ms on average, 3.90 at most.) The finer EP mesh keeps the picture of the
``quick`` one: the filled, thinned wall conducts about 0.9 ms sooner through the
deformation alone, SAD's stress terms add 0.02 ms, the SAC 0.24 ms more and lengthens APD90
by 0.4 ms, ejecting 6.8 µL more.

On the solid's own mesh (wall 3 mm, cells 4–5 mm) a wave started on the endocardium does
not cross the wall at the tissue's conductivities; ``ep_refinement`` 0 with ``excite =
"wall-apex-to-base"`` (the wall excited apex to base at 0.5 m/s: activation prescribed)
is that older configuration, where SAD and the pulled-back D act only through the
electrotonic load (activation moved by 0.01 ms). The transmural time still falls with the
EP's refinement (docs: ventricle), so neither size has converged the EP.
"""

from __future__ import annotations

import json
from pathlib import Path

from mefx.experiments import beats
from mefx.experiments.beats import CHECKPOINT_MS  # noqa: F401 (a case's default)

NAME = "lv-beat"
TITLE = "A beating left ventricle with mechano-electric feedback"
ITEM = "issue 23"

SCENARIO = "lv-beat.toml"
"""The beat file (shipped in the package, ``mefx/scenarios/``; ``scenarios/lv-beat.toml`` in
the repository): the full size as written, ``quick`` and ``tiny`` its ``[sizes]`` tables."""

PARAMS = {"h": "mesh.h", "mech_every": "time.mech_every", "duration": "time.duration",
          "stimulus_ms": "stimulus.at_ms", "ep_refinement": "ep.refinement",
          "excite": "stimulus.excite"}
"""A case's params and the beat file's keys they set."""


def scenario_path():
    return beats.scenario_path(SCENARIO)


SIZES = beats.read_sizes(SCENARIO, PARAMS)
"""Per size, read from the beat file: the solid's mesh h (cm), the solid every mech_every EP
steps of 0.05 ms, the beat's duration and when the endocardium is excited (ms), and the EP on
the solid's mesh refined ep_refinement times, so that the wave crosses the wall (on the
solid's own mesh it does not: docs: ventricle). ``full`` is the file as written."""


def sizes(mode) -> dict:
    return SIZES.get(mode.name, SIZES["tiny"])


def setup_for(params: dict):
    """The case's BeatSetup: the beat file at ``params["size"]`` (its ``[sizes]`` table;
    none: the file as written), the other keys of ``PARAMS`` set over it as ``--set``
    would, and ``params["feedback"]``. Without ``size`` (a case written by hand) the
    ``ep_refinement`` not given is 0 and the ``excite`` not given ``wall-apex-to-base``
    (the sizes of such cases were measured on one mesh)."""
    given = dict(params)
    if params.get("size") is None:
        given = {"ep_refinement": 0, "excite": "wall-apex-to-base", **given}
    return beats.load_case(scenario_path(), given, PARAMS).setup(params["feedback"])


def case(params: dict, case_dir: Path) -> dict:
    from mefx.beat import pv_metrics

    label = params["feedback"]
    out, _, _ = beats.run_beat(setup_for(params), case_dir, label,
                               params.get("checkpoint_ms", CHECKPOINT_MS),
                               lambda beat, folder: _checkpoint(beat, folder), NAME)
    rec = out["record"]
    return {"feedback": label, **pv_metrics(rec), **beats.fibre_stretch(rec), "record": rec,
            **beats.run_numbers(out)}


_checkpoint = beats.checkpoint
_resume = beats.resume
_map_differences = beats.map_differences


def _series(run: dict, name: str) -> list:
    """``name`` over a case's record (the names of mefx.io.names; a case stored before them
    read too)."""
    return beats.series(run["record"], name)


def _figures(folder: Path, runs: list[dict]) -> list[dict]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mefx.circulation import MMHG

    figs = []
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for r in runs:
        V = _series(r, "cavity_volume_mL")
        p = [x / MMHG for x in _series(r, "cavity_pressure_kPa")]
        ax.plot(V, p, label=f"{r['feedback']} (EF {100 * (r['EF'] or 0):.1f} %)")
    ax.set_xlabel("cavity volume (mL)")
    ax.set_ylabel("cavity pressure (mmHg)")
    ax.legend()
    ax.set_title("Pressure-volume loops, one per feedback")
    fig.tight_layout()
    fig.savefig(folder / "pv_loops.png", dpi=120)
    plt.close(fig)
    figs.append({"file": "pv_loops.png", "caption": "PV loops of every feedback on one plot"})

    colours = {"filling": "#dde8f5", "isovolumic contraction": "#f8e0c8",
               "ejection": "#f5cccc", "isovolumic relaxation": "#e0f0d8"}
    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(7, 5.5))
    ref = next((r for r in runs if r["feedback"] == "none"), runs[0])
    rec, t_ref = ref["record"], _series(ref, "t_ms")
    for k in range(1, len(rec)):
        for a in (a1, a2):
            a.axvspan(t_ref[k - 1], t_ref[k], color=colours.get(rec[k]["phase"], "w"), lw=0)
    for r in runs:
        t = _series(r, "t_ms")
        a1.plot(t, [x / MMHG for x in _series(r, "cavity_pressure_kPa")], label=r["feedback"])
        a2.plot(t, _series(r, "cavity_volume_mL"), label=r["feedback"])
    a1.set_ylabel("cavity pressure (mmHg)")
    a2.set_ylabel("cavity volume (mL)")
    a2.set_xlabel("t (ms)")
    handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in colours.values()]
    a1.legend(loc="upper right", fontsize=7)
    a2.legend(handles, list(colours), loc="lower right", fontsize=7)
    a1.set_title(f"Pressure and volume against time (phases of the {ref['feedback']} run shaded)")
    fig.tight_layout()
    fig.savefig(folder / "pressure_volume_time.png", dpi=120)
    plt.close(fig)
    figs.append({"file": "pressure_volume_time.png",
                 "caption": "Cavity pressure and volume against time, the phases shaded"})
    return figs


def _activation_figures(folder: Path, out: dict) -> list[dict]:
    """The activation map of the run without feedback on its deformed epicardium, and the
    activation time of SAD minus none on SAD's (each run's files from mefx.beat.outputs)."""
    import shutil

    from mefx.beat.outputs import ACTIVATION_FIGURE, SURFACE_FILE, activation_difference

    runs, figs = folder / "runs", []
    if (runs / "none" / ACTIVATION_FIGURE).exists():
        shutil.copyfile(runs / "none" / ACTIVATION_FIGURE, folder / "activation_none.png")
        figs.append({"file": "activation_none.png",
                     "caption": "Activation time on the deformed epicardium, no feedback"})
    if (runs / "sad" / SURFACE_FILE).exists() and (runs / "none" / "maps.npz").exists():
        out["activation_sad_minus_none"] = activation_difference(
            folder / "activation_sad_minus_none.png", runs / "sad", runs / "none")
        figs.append({"file": "activation_sad_minus_none.png",
                     "caption": "Activation time, SAD minus none, on SAD's deformed epicardium"})
    return figs


def run(ctx) -> dict:
    folder = ctx.folder(NAME)
    size = sizes(ctx.mode)
    cases, runs, failed = beats.sweep_feedbacks(ctx, folder, size, "LV beats", case)
    diffs = _map_differences(folder / "runs", [c.key for c in cases])
    rows, table = [], []
    for r in runs:
        fb = r["feedback"]
        rows += beats.pv_rows(r, fb) + beats.run_rows(r, fb) + beats.difference_rows(diffs, fb)
        table.append([fb, f"{r['EDV_mL']:.4f}", f"{r['ESV_mL']:.4f}", f"{100 * (r['EF'] or 0):.2f}",
                      f"{r['peak_pressure_mmHg']:.1f}", f"{r['stroke_work_mJ']:.4f}",
                      f"{r['dPdt_max_mmHg_per_s']:.0f}", r["newton_iterations"],
                      f"{r['wall_s']:.0f}", (r["stopped"] or {}).get("message", "")])
    excite = ("the endocardium at stimulus_ms, the wave crossing the wall on the EP's mesh "
              f"(the solid's refined {size.get('ep_refinement', 0)} times)"
              if size.get("excite") == "endocardium" else
              "the whole wall, apex to base at 0.5 m/s (activation prescribed)")
    notes = [f"Sizes: {json.dumps(size)} (h cm, EP dt 0.05 ms, the solid every mech_every "
             f"EP steps, ms). Excitation: {excite}.",
             "Material: Holzapfel-Ogden, Holzapfel & Ogden 2009 Table 1 (kPa); active stress "
             "T_a along the fibres (Land 2017, Ca_i of TP06 in µM); base fixed; Windkessel "
             "scaled to the cavity (V0/120 mL), p_ed 8 mmHg, aortic pressure 80 mmHg at start."]
    notes += beats.stop_notes(runs, failed)
    out = {"experiment": NAME, "title": TITLE, "spec_item": ITEM, "rows": rows, "claims": [],
           "options": {"sizes": size}, "runs": [{k: v for k, v in r.items() if k != "record"}
                                                for r in runs],
           "map_differences": diffs, "failed": failed, "notes": notes,
           "tables": [{"title": "Every beat", "header": [
               "feedback", "EDV mL", "ESV mL", "EF %", "peak mmHg", "stroke work mJ",
               "dP/dt max mmHg/s", "Newton", "wall s", "stopped"], "rows": table}]}
    out["figures"] = _figures(folder, runs) if runs else []
    out["figures"] += _activation_figures(folder, out)
    return out
