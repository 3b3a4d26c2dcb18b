"""Commotio cordis (``mefx reproduce commotio``): a blow to the tissue, timed on the
pseudo-ECG's T wave, with a stretch-activated current on the fibre stretch — which impact
times and peak pressures leave nothing, an ectopic beat, or re-entry.

The run (docs: commotio):

1. a prefix: the paper's slab (Fenton–Karma, the paper's parameters; 6.2 cm, the mode's
   mesh; the paper's Mooney–Rivlin solid, bottom edge held) paced from the left edge at
   ``CYCLE_MS`` for ``BEATS`` beats, its pseudo-ECG at an electrode ``ELECTRODE`` cm in the
   slab's plane beyond its right edge, its state saved every ``SAVE_EVERY_MS`` over the last
   cycle. The T wave's peak of the last beat (:func:`mefx.analysis.outcome.t_wave_peak`:
   the largest abs(φ) after the last node's activation) is measured there;
2. impacts (:mod:`mefx.impact`) on a patch of the top edge (centre ``PATCH_CENTRE``,
   radius ``PATCH_RADIUS_CM``, a 10 ms sin² pulse) at t_T + offset for the scan's offsets
   and peak pressures, each run from the saved state at or before its time, no pacing
   after the last beat; SAC on (the non-selective preset :data:`SAC_NONSELECTIVE`) and,
   at the highest pressure, blocked (g = 0);
3. each run's outcome by :class:`mefx.analysis.outcome.OutcomeRule`; where it changes
   between neighbouring offsets the bracket is bisected (resolution ``resolution_ms``);
4. the window (impact offsets giving re-entry) per pressure, the map, the SAC-blocked
   comparison, results.json and the report beside Link et al. 1998 and 2003 (reported,
   never tuned).

Every run is a case of the sweep engine (:mod:`mefx.experiments.sweep`, through
``ctx.sweep``): the executor the command line picked (a local pool, a Dask scheduler or
cluster) runs them, and a rerun skips the finished ones.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mefx.analysis.outcome import OUTCOMES, OutcomeRule, t_wave_peak
from mefx.experiments.context import Context
from mefx.experiments.prefix import state_folder
from mefx.experiments.sweep import Case

NAME = "commotio"
TITLE = "Commotio cordis: a blow in the vulnerable window, SAC on the fibre stretch"
ITEM = "commotio cordis"


# -- the stretch-activated current as the experiments describe it --------------------------

FK_MV = (-85.0, 15.0)
"""Fenton–Karma's u = 0 and 1 in mV (Fenton & Karma, Chaos 8:20, 1998: V = V_0 + u (V_fi −
V_0), V_0 = −85 mV, V_fi = +15 mV): the reading that puts a reversal potential in mV on
the paper's nondimensional scale."""


@dataclass(frozen=True)
class SacChannel:
    """I = g (λ − 1)₊ (V − E) on the fibre stretch λ: conductance ``g`` (the paper's G_s
    units, 1/ms on u) and reversal ``e_mv`` (mV). mefx's SAC is G_s (λ − 1)₊ (u_sac − u) in
    dV/dt, the same current with u_sac = E on the potential's scale."""

    name: str
    g: float
    e_mv: float
    source: str


SAC_NONSELECTIVE = SacChannel(
    "non-selective cation", 0.125, -10.0,
    "E = −10 mV: the non-selective cation SAC of ventricular myocytes, whose reversal is "
    "reported between about −20 and 0 mV (reviewed by Kohl, Hunter & Noble, Prog Biophys "
    "Mol Biol 71:91, 1999); g = the paper's G_s of case C (Loppini et al. 2018), not fitted")
SAC_POTASSIUM = SacChannel(
    "K+-selective", 0.0, -90.0,
    "E = −90 mV, about the potassium reversal of a ventricular myocyte: a K⁺-selective SAC; "
    "off (g = 0) here")


def equivalent_sac(channels, potential_range=FK_MV) -> dict:
    """Channels of the same activation (λ − 1)₊, linear in V, summed: one channel of
    conductance Σg and reversal Σ g E / Σg — the ``[mef]`` gs and u_sac (on the scale of
    ``potential_range``) that mefx's one SAC takes. g = 0 everywhere: gs 0."""
    g = sum(c.g for c in channels)
    v0, v1 = potential_range
    if g == 0:
        e = channels[0].e_mv
    else:
        e = sum(c.g * c.e_mv for c in channels) / g
    return {"gs": float(g), "u_sac": float((e - v0) / (v1 - v0))}


# -- sizes ------------------------------------------------------------------------------

CYCLE_MS = 400.0
BEATS = 4
ELECTRODE = (8.2, 3.1)
PATCH_CENTRE = (3.1, 6.2)
PATCH_RADIUS_CM = 0.6
PULSE_MS = 10.0
SAVE_EVERY_MS = 10.0
QUIET_MS = 60.0
SAD_ON = {"d1": -0.75e-4, "d2_rule": "table"}
"""SAD as in the paper's cases B and D (D1 = −0.75e−4, D2 = 1e−5)."""
LOAD_PATH = {"initial_nodes": 5, "tol_lambda": 2e-3, "tol_D": 1e-2}
"""The load-path table's refinement (λ to 2e-3, D to 1 %): at the default 1e-4 / 1e-3 a
peak of 45 takes ~150 solves per run (~30 s), here ~20."""


@dataclass(frozen=True)
class Sizes:
    """The scan: ``offsets`` (ms from the T wave's peak), ``peaks`` (pressure, the solid's
    stress units: the paper's Mooney–Rivlin c1 = 6), each change of outcome bisected to
    ``resolution_ms``; the rule's ``n_cycles``; the solid on a ``solid_coarsening`` times
    coarser slab (``[mechanics] solid_coarsening``). At each impact time of the highest
    pressure's re-entry window the pressure that starts re-entry is bisected between the
    next lower peak and it, to ``pressure_resolution``."""

    n: int
    dt: float
    offsets: tuple[float, ...]
    peaks: tuple[float, ...]
    resolution_ms: float
    n_cycles: float
    tips_every: int
    solid_coarsening: int = 1
    ecg_interval: float = 2.0
    pressure_resolution: float = 2.5

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def sizes(mode) -> Sizes:
    if mode.quick:
        return Sizes(mode.n, mode.dt, tuple(float(o) for o in range(-100, 51, 30)),
                     (30.0, 40.0, 50.0), 7.5, 2.0, mode.tips_every, solid_coarsening=2)
    # the solid 2x coarser here too: on the EP's mesh (h 0.062 cm) a peak of 50 inverts a
    # cell at the corner of the held bottom edge and the free right one (D indefinite), and
    # 60 does not converge; on the 2x coarser slab 50 runs (λ max 1.81)
    return Sizes(mode.n, mode.dt, tuple(float(o) for o in range(-100, 61, 10)),
                 (30.0, 35.0, 40.0, 45.0, 50.0), 2.0, 3.0, mode.tips_every, solid_coarsening=2)


# -- the scenarios ------------------------------------------------------------------------

def base_scenario(size: Sizes, name: str, duration: float, sac: dict, impact: dict) -> dict:
    return {"name": name, "mesh": {"n": size.n}, "time": {"dt": size.dt, "duration": duration},
            "mechanics": {"bcs": [{"kind": "fixed", "region": "bottom"}],
                          "load_path": dict(LOAD_PATH),
                          "solid_coarsening": size.solid_coarsening},
            "mef": {"gs": sac["gs"], "u_sac": sac["u_sac"], "d1": sac.get("d1", 0.0),
                    "d2_rule": sac.get("d2_rule", "zero")},
            "impact": impact,
            "stimulus": [{"region": "strip", "cells": 3, "period": CYCLE_MS, "count": BEATS}],
            "analysis": {"ecg": {"electrodes": {"E": list(ELECTRODE)},
                                 "interval": size.ecg_interval}},
            "output": {"fields": False}}


def last_beat() -> float:
    return (BEATS - 1) * CYCLE_MS


def save_times() -> list[float]:
    t0 = last_beat()
    return [round(t0 + k * SAVE_EVERY_MS, 9) for k in range(int(CYCLE_MS / SAVE_EVERY_MS) + 1)]


def prefix_case(size: Sizes) -> Case:
    """The paced slab, no load (peak 0), its state saved over the last cycle."""
    impact = {"at_ms": 1e6, "peak": 0.0, "centre": list(PATCH_CENTRE), "radius": PATCH_RADIUS_CM,
              "duration_ms": PULSE_MS}
    sc = base_scenario(size, "commotio-prefix", last_beat() + CYCLE_MS,
                       equivalent_sac([SAC_NONSELECTIVE]), impact)
    return Case("prefix", {"scenario": sc, "save_states": save_times(),
                           "activations_from": last_beat()})


def impact_case(size: Sizes, t_impact: float, peak: float, sac: dict, label: str,
                rule: OutcomeRule) -> Case:
    t_impact = round(float(t_impact), 6)
    lo = max(t for t in save_times() if t <= t_impact + 1e-9)
    period = size.tips_every * size.dt
    end = math.ceil((rule.t_check(t_impact) + period) / period - 1e-9) * period
    impact = {"at_ms": t_impact, "peak": peak, "centre": list(PATCH_CENTRE),
              "radius": PATCH_RADIUS_CM, "duration_ms": PULSE_MS}
    sc = base_scenario(size, f"commotio-{label}", round(end, 9), sac, impact)
    sc["analysis"].update(spiral_tips=True, tips_every=size.tips_every, tips_from_ms=t_impact)
    return Case(f"{label}_p={peak:g}_t={t_impact:g}",
                {"scenario": sc, "start_from": str(state_folder("prefix", lo)),
                 "activations_from": t_impact, "quiet_after": t_impact + PULSE_MS})


def _case_comm():
    """The sweep engine's communicator for a case (k ranks of an MPI case, else
    COMM_SELF), where the engine offers one."""
    from mpi4py import MPI

    try:
        from mefx.experiments.executors import case_comm
    except ImportError:
        return MPI.COMM_SELF
    return case_comm()


def run_case(params: dict, case_dir: Path) -> dict:
    """The case function: one scenario run (as :func:`mefx.experiments.cases.run`) with the
    impact's activation record (:class:`mefx.analysis.outcome.ImpactActivations`) and,
    after the pulse, a stop once nothing has been excited for ``QUIET_MS``."""
    from mefx import runner
    from mefx import scenario as scn
    from mefx.analysis.outcome import ImpactActivations
    from mefx.experiments.cases import DROP
    from mefx.experiments.display import PROGRESS_FILE, ProgressFile
    from mefx.experiments.prefix import StateSaver
    from mefx.experiments.stops import Quiescence
    from mefx.io import checkpoint

    case_dir = Path(case_dir)
    sc = scn.from_dict({**params["scenario"], "analysis": {"maps": False,
                                                           **params["scenario"]["analysis"]}},
                       f"case {case_dir.name}")
    observers = [ProgressFile(case_dir / PROGRESS_FILE, sc.time.duration),
                 ImpactActivations(params["activations_from"])]
    if params.get("save_states"):
        fp = checkpoint.fingerprint(sc.model_dump(mode="json"))
        observers.append(StateSaver(case_dir, params["save_states"], fp))
    if params.get("quiet_after") is not None:
        observers.append(Quiescence(QUIET_MS, params["quiet_after"]))
    start = params.get("start_from")
    summary = runner.run(sc, case_dir, show_progress=False, comm=_case_comm(),
                         extra_observers=observers,
                         start_from=case_dir.parent / start if start else None)
    return {k: v for k, v in summary.items() if k not in DROP}


# -- the T wave ----------------------------------------------------------------------------

def read_ecg(case_dir: Path, lead: str = "E") -> tuple[np.ndarray, np.ndarray]:
    with open(Path(case_dir) / "ecg.csv") as fh:
        rows = list(csv.DictReader(fh))
    t = np.array([float(r[next(iter(r))]) for r in rows])
    return t, np.array([float(r[lead]) for r in rows])


def t_peak_of(prefix: dict, case_dir: Path) -> dict:
    act = prefix["impact_activations"]
    t, phi = read_ecg(case_dir)
    peak = t_wave_peak(t, phi, act["last_ms"], last_beat() + CYCLE_MS)
    return peak | {"activation_complete_ms": act["last_ms"]}


# -- the scan and its bisection --------------------------------------------------------

def _bisect_scan(ctx, folder, size, t_peak, offsets, peaks, sac, label, rule) -> dict:
    """{peak: {offset: outcome dict}}: the scan at every peak, then each change of outcome
    between neighbours bisected (all brackets of a round in one sweep)."""
    known: dict[float, dict[float, dict]] = {p: {} for p in peaks}

    def evaluate(asks, what):
        cases = {(p, o): impact_case(size, t_peak + o, p, sac, label, rule) for p, o in asks}
        out = ctx.sweep(list(cases.values()), folder, f"{NAME}: {label} {what}", fn=run_case)
        for (p, o), c in cases.items():
            r = out[c.key]
            stop = r.get("stopped") or {}
            if r.get("failed") or "impact_activations" not in r or stop.get("kind") not in (
                    None, "quiescent"):        # a run that could not go on has no outcome
                known[p][o] = {"outcome": "failed", "key": c.key,
                               "reason": r.get("error") or stop.get("message") or "no record"}
                continue
            rec = rule.of_summary(r, t_peak + o).as_dict()
            rec |= {"key": c.key, "lambda_max": r["impact_activations"]["lambda_max"],
                    "stopped": (r.get("stopped") or {}).get("kind"),
                    "first_activation_ms": r["impact_activations"]["first_ms"]}
            known[p][o] = rec

    evaluate([(p, o) for p in peaks for o in offsets], "scan")
    brackets = []
    for p in peaks:
        offs = list(offsets)
        brackets += [[p, a, b] for a, b in zip(offs, offs[1:])
                     if known[p][a]["outcome"] != known[p][b]["outcome"]]
    rnd = 0
    while True:
        open_ = [b for b in brackets if b[2] - b[1] > size.resolution_ms + 1e-9]
        if not open_:
            break
        rnd += 1
        asks = [(p, round(0.5 * (a + b), 6)) for p, a, b in open_]
        evaluate([a for a in dict.fromkeys(asks) if a[1] not in known[a[0]]], f"bisection {rnd}")
        nxt = []
        for (p, a, b), (_, m) in zip(open_, asks):
            left, mid, right = (known[p][x]["outcome"] for x in (a, m, b))
            if left != mid:
                nxt.append([p, a, m])
            if mid != right:
                nxt.append([p, m, b])
        brackets = [b for b in brackets if b not in open_] + nxt
    return known


def _bisect_pressure(ctx, folder, size, t_peak, known, sac, rule) -> dict:
    """{offset: {"runs": {peak: outcome}, "threshold": pressure or None, "bracket"}}: at each
    offset where the highest peak gave re-entry, the pressure between the next lower peak
    and it where the outcome turns to re-entry (the middle of the last bracket)."""
    peaks = sorted(size.peaks)
    if len(peaks) < 2:
        return {}
    top, below = peaks[-1], peaks[-2]
    reentry = ("reentry", "sustained")
    offsets = [o for o, r in sorted(known[top].items()) if r["outcome"] in reentry]
    runs = {o: {p: r[o]["outcome"] for p, r in known.items() if o in r} for o in offsets}
    brackets = {o: [below, top] for o in offsets}

    def evaluate(asks, what):
        cases = {(p, o): impact_case(size, t_peak + o, p, sac, "sac", rule) for p, o in asks}
        out = ctx.sweep(list(cases.values()), folder, f"{NAME}: pressure {what}", fn=run_case)
        for (p, o), c in cases.items():
            r = out[c.key]
            stop = (r.get("stopped") or {}).get("kind")
            ok = not r.get("failed") and "impact_activations" in r and stop in (None, "quiescent")
            runs[o][p] = rule.of_summary(r, t_peak + o).kind if ok else "failed"

    evaluate([(below, o) for o in offsets if below not in runs[o]], "lower peak")
    live = [o for o in offsets if runs[o][below] not in reentry + ("failed",)]
    rnd = 0
    while True:
        open_ = [o for o in live
                 if brackets[o][1] - brackets[o][0] > size.pressure_resolution + 1e-9]
        if not open_:
            break
        rnd += 1
        mids = {o: round(0.5 * sum(brackets[o]), 6) for o in open_}
        evaluate([(m, o) for o, m in mids.items()], f"bisection {rnd}")
        for o, m in mids.items():
            brackets[o][runs[o][m] in reentry] = m       # re-entry: the upper end moves down
    return {o: {"runs": {f"{p:g}": k for p, k in sorted(runs[o].items())},
                "threshold": 0.5 * sum(brackets[o]) if o in live else None,
                "bracket": brackets[o] if o in live else None} for o in offsets}


def windows(known: dict, kinds=("reentry", "sustained")) -> dict:
    """Per peak: the offsets giving an outcome in ``kinds`` and the window's edges, each the
    middle of the bracket between the last offset without and the first with (the bracket
    kept beside it); None where none did."""
    out = {}
    for p, runs in known.items():
        offs = sorted(runs)
        hit = [o for o in offs if runs[o]["outcome"] in kinds]
        if not hit:
            out[p] = None
            continue
        lo_i, hi_i = offs.index(hit[0]), offs.index(hit[-1])
        lower = (offs[lo_i - 1], hit[0]) if lo_i > 0 else (None, hit[0])
        upper = (hit[-1], offs[hi_i + 1]) if hi_i + 1 < len(offs) else (hit[-1], None)
        gaps = [o for o in offs[lo_i:hi_i + 1] if runs[o]["outcome"] not in kinds]
        lo_e = hit[0] if lower[0] is None else 0.5 * (lower[0] + lower[1])
        hi_e = hit[-1] if upper[1] is None else 0.5 * (upper[0] + upper[1])
        out[p] = {"lower_ms": lo_e, "upper_ms": hi_e, "width_ms": hi_e - lo_e,
                  "lower_bracket": list(lower), "upper_bracket": list(upper),
                  "open_lower": lower[0] is None, "open_upper": upper[1] is None,
                  "gaps": gaps, "offsets_in": hit}
    return out


# -- the report -------------------------------------------------------------------------

LINK_1998 = ("Link et al., N Engl J Med 338:1805 (1998): VF only for impacts 10–40 ms "
             "before the T wave's peak (its upslope); at other times at most ectopic beats "
             "or block")
LINK_2003 = ("Link et al., J Am Coll Cardiol 41:99 (2003): VF in 0 % of impacts at 20 mph, "
             "7 % at 25, 68 % at 40, fewer at ≥ 50 mph (the peak LV pressure follows the "
             "same bell)")
LINK_WINDOW_MS = (-40.0, -10.0)


def outcome_map(path: Path, known: dict, others: dict, title: str) -> None:
    """The outcome of every run: ``known`` by peak, then ``others`` ({label: {peak: runs}})."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"none": "#cccccc", "premature": "#4c72b0", "reentry": "#dd8452",
               "sustained": "#c44e52", "failed": "#000000"}
    fig, ax = plt.subplots(figsize=(8, 3.6))
    rows = [(f"p = {p:g}", runs) for p, runs in sorted(known.items())]
    rows += [(f"p = {p:g}, {label}", runs) for label, fam in others.items()
             for p, runs in sorted(fam.items())]
    for y, (_, runs) in enumerate(rows):
        for o, r in sorted(runs.items()):
            ax.scatter(o, y, s=70, c=colours.get(r["outcome"], "#000"), marker="s",
                       edgecolors="k", linewidths=0.4)
    ax.axvspan(*LINK_WINDOW_MS, color="#c44e52", alpha=0.12, lw=0)
    ax.axvline(0.0, color="k", lw=0.8, ls=":")
    ax.set_yticks(range(len(rows)), [r[0] for r in rows])
    ax.set_xlabel("impact time − T-wave peak (ms)")
    ax.set_ylim(-0.7, len(rows) - 0.3)
    for k in OUTCOMES:
        ax.scatter([], [], c=colours[k], marker="s", edgecolors="k", linewidths=0.4, label=k)
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8, frameon=False)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def examples(folder: Path, cases: Path, prefix_dir: Path, known: dict, t_peak: float) -> list:
    """One run per outcome class (the highest pressure that gave it, the impact nearest the T
    peak): its pseudo-ECG beside the unloaded prefix's last beat (examples_ecg.png), and its
    activation map copied as example_<outcome>.png. Returns the figures' entries."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mefx.experiments import results

    chosen = {}
    for p in sorted(known, reverse=True):
        for o, r in sorted(known[p].items(), key=lambda kv: abs(kv[0])):
            if r["outcome"] in OUTCOMES and r["outcome"] not in chosen:
                chosen[r["outcome"]] = (p, o, r["key"])
    figures = []
    if not chosen:
        return figures
    fig, axes = plt.subplots(len(chosen), 1, figsize=(7, 1.9 * len(chosen) + 0.6), sharex=True,
                             squeeze=False)
    t0, phi0 = read_ecg(prefix_dir)
    for ax, kind in zip(axes[:, 0], [k for k in OUTCOMES if k in chosen]):
        p, o, key = chosen[kind]
        ax.plot(t0 - t_peak, phi0, color="0.6", lw=0.8, label="paced beat, no blow")
        try:
            t, phi = read_ecg(cases / key)
            ax.plot(t - t_peak, phi, lw=1.0, label=f"blow at T peak {o:+g} ms, p = {p:g}")
        except OSError:
            pass
        ax.axvline(o, color="k", lw=0.6, ls=":")
        ax.set_title(kind, loc="left", fontsize=9)
        ax.legend(fontsize=7, loc="upper right", frameon=False)
        ax.set_ylabel("φ (E)", fontsize=8)
        name = results.copy_figure(cases / key / "activation.png", folder, f"example_{kind}.png")
        if name:
            figures.append({"file": name, "caption": f"Activation after a blow giving {kind}: "
                            f"T peak {o:+g} ms, p = {p:g} (first crossing of u = 0.5 from the "
                            "run's start)"})
    axes[-1, 0].set_xlabel("t − T-wave peak of the last paced beat (ms)")
    axes[-1, 0].set_xlim(left=-300)
    fig.tight_layout()
    fig.savefig(folder / "examples_ecg.png", dpi=110)
    plt.close(fig)
    return [{"file": "examples_ecg.png", "caption": "Pseudo-ECG (lead E) of one run per outcome "
             "class beside the paced beat without a blow"}] + figures


def run(ctx: Context) -> dict:
    from mefx import paper
    from mefx.experiments import results

    folder = ctx.folder(NAME)
    size = sizes(ctx.mode)
    rule = OutcomeRule(CYCLE_MS, size.n_cycles)
    cases = folder / "cases"
    pre = ctx.sweep([prefix_case(size)], cases, f"{NAME}: paced prefix", fn=run_case)["prefix"]
    if pre.get("failed"):
        raise RuntimeError(f"the paced prefix failed: {pre.get('error')}")
    tw = t_peak_of(pre, cases / "prefix")
    t_peak = tw["t_ms"]
    # an impact before the paced wave has activated all the tissue would count that wave's
    # activations as its own: the scan starts once activation is complete
    offsets = tuple(o for o in size.offsets if t_peak + o >= tw["activation_complete_ms"])
    left_out = [o for o in size.offsets if o not in offsets]
    sac_on = equivalent_sac([SAC_NONSELECTIVE, SAC_POTASSIUM])
    sac_off = {"gs": 0.0, "u_sac": sac_on["u_sac"]}
    known = _bisect_scan(ctx, cases, size, t_peak, offsets, size.peaks, sac_on, "sac", rule)
    top = max(size.peaks)
    blocked = _bisect_scan(ctx, cases, size, t_peak, offsets, (top,), sac_off, "blocked", rule)
    sad = _bisect_scan(ctx, cases, size, t_peak, offsets, (top,), sac_on | SAD_ON, "sad", rule)
    win, win_sus, win_blocked = windows(known), windows(known, ("sustained",)), windows(blocked)
    win_sad = windows(sad)
    thresholds = _bisect_pressure(ctx, cases, size, t_peak, known, sac_on, rule)
    scan = {p: [known[p][o]["outcome"] for o in offsets] for p in size.peaks}
    reentry_share = {p: float(np.mean([k in ("reentry", "sustained") for k in scan[p]]))
                     for p in size.peaks}
    in_link = {p: {f"{o:g}": known[p][o]["outcome"] for o in sorted(known[p])
                   if LINK_WINDOW_MS[0] <= o <= LINK_WINDOW_MS[1]} for p in size.peaks}
    figures = examples(folder, cases, cases / "prefix", known, t_peak)
    outcome_map(folder / "outcome_map.png", known, {"blocked": blocked, "SAD on": sad},
                f"Impact outcome, Fenton–Karma slab paced at {CYCLE_MS:g} ms "
                f"(T peak {t_peak - last_beat():.0f} ms after the last beat); "
                "shaded: Link 1998's VF window")
    rows = []
    lo_ref = paper.Reported(LINK_WINDOW_MS[0], "ms", LINK_1998, abs_tol=size.resolution_ms)
    hi_ref = paper.Reported(LINK_WINDOW_MS[1], "ms", LINK_1998, abs_tol=size.resolution_ms)
    for p in size.peaks:
        w = win[p]
        case = f"p = {p:g}"
        note = ("no re-entry at any impact time" if w is None else
                f"brackets {w['lower_bracket']} and {w['upper_bracket']}"
                + (f"; not re-entry inside at {w['gaps']}" if w["gaps"] else ""))
        rows.append(results.row("re-entry window, lower edge (from the T peak)",
                                None if w is None else w["lower_ms"], lo_ref, case, note=note))
        rows.append(results.row("re-entry window, upper edge (from the T peak)",
                                None if w is None else w["upper_ms"], hi_ref, case))
        rows.append(results.row("re-entry window, width", None if w is None else w["width_ms"],
                                None, case, "ms"))
        rows.append(results.row("share of the scan's impacts giving re-entry",
                                reentry_share[p], None, case, "",
                                "Link 2003: 0 % at 20 mph, 7 % at 25, 68 % at 40, fewer at ≥ 50 "
                                "(impacts timed in the window; compared in shape only)"))
        rows.append(results.row("largest fibre stretch of the blow", known[p][offsets[0]].get(
            "lambda_max") if offsets else None, None, case, ""))
    wb = win_blocked[top]
    rows.append(results.row("re-entry window with the SAC blocked (g = 0), width",
                            0.0 if wb is None else wb["width_ms"], None, f"p = {top:g}", "ms",
                            "no re-entry at any impact time" if wb is None else ""))
    for o, th in sorted(thresholds.items()):
        rows.append(results.row("pressure that starts re-entry", th["threshold"], None,
                                f"T peak {o:+g} ms", "",
                                f"between {th['bracket'][0]:g} (no re-entry) and "
                                f"{th['bracket'][1]:g}" if th["bracket"] else
                                f"re-entry already at {min(size.peaks[-2:]):g}: below the scan"))
    ws = win_sad[top]
    rows.append(results.row("re-entry window with SAD on (case D's D1, D2), width",
                            0.0 if ws is None else ws["width_ms"], None, f"p = {top:g}", "ms",
                            "no re-entry at any impact time" if ws is None else
                            f"[{ws['lower_ms']:g}, {ws['upper_ms']:g}] ms from the T peak"))
    blocked_kinds = sorted({r["outcome"] for r in blocked[top].values()})
    claims = [{"key": "sac-blocked", "claim": "blocking the stretch-activated channels removes "
               "the vulnerable window", "source": "Link et al. 1998 (streptomycin); Quinn et al. "
               "2017", "test": f"no re-entry at p = {top:g} with g = 0 at any impact time",
               "holds": wb is None, "verdict": "holds" if wb is None else "does not hold",
               "detail": f"outcomes with the SAC blocked: {', '.join(blocked_kinds)}"},
              {"key": "window-on-t-upslope", "claim": "VF only for impacts on the T wave's "
               "upslope, ~10–40 ms before its peak", "source": LINK_1998,
               "test": "every re-entry window (any pressure) within [−40 − r, −10 + r] ms, r "
               "the "
               "bisection's resolution", **_claim_window(win, size.resolution_ms)}]
    notes = [
        f"Tissue: the paper's Fenton–Karma slab (6.2 cm, {size.n}² squares, dt {size.dt:g} ms), "
        "not TP06: re-entry needs a tissue larger than its wavelength, CV × APD of order "
        "0.6 m/s × 0.3 s ≈ 15–20 cm for TP06 (a sheet that size at TP06's ~0.025 cm step "
        "does not fit in minutes on 2 cores); the paper's Mooney–Rivlin solid (c1 = 6, c2 = 2, incompressible, plane "
        f"strain) on a {size.solid_coarsening}× coarser slab, bottom edge held, the "
        f"load-path table refined to λ ± {LOAD_PATH['tol_lambda']:g}, D ± "
        f"{100 * LOAD_PATH['tol_D']:g} %. SAD off (D1 = D2 = 0) but in the SAD-on row "
        "(the paper's D1 = −0.75e−4, D2 = 1e−5 of cases B and D).",
        f"Paced from the left edge every {CYCLE_MS:g} ms ({BEATS} beats; Fenton–Karma has "
        "no slow memory, so the last beat is at its steady state); no pacing after the last "
        "beat, so any activation after the blow is the blow's.",
        f"T wave: lead E at {ELECTRODE} cm (in the slab's plane beyond its right edge); peak "
        f"{t_peak - last_beat():.1f} ms after the last beat, after the activation completed "
        f"at {tw['activation_complete_ms'] - last_beat():.1f} ms; sign {tw['sign']:+d}, "
        "discordant with the QRS (a homogeneous slab repolarises in the order it activated, "
        "where a heart's T wave is concordant).",
        f"Impact: follower pressure on the top edge within {PATCH_RADIUS_CM:g} cm of "
        f"{PATCH_CENTRE} cm (read as the epicardium of a section through the wall), sin² "
        f"pulse of {PULSE_MS:g} ms, peaks {', '.join(f'{p:g}' for p in size.peaks)} (the "
        "solid's stress units). Impact times: the T peak + "
        f"{', '.join(f'{o:g}' for o in offsets)} ms, each change of outcome bisected to "
        f"{size.resolution_ms:g} ms" + (f"; offsets {left_out} left out (before activation "
                                       "completed)" if left_out else "") + ".",
        f"SAC: {SAC_NONSELECTIVE.name}, g = {SAC_NONSELECTIVE.g:g}, E = "
        f"{SAC_NONSELECTIVE.e_mv:g} mV (u_sac = {sac_on['u_sac']:.3f} on Fenton–Karma's "
        f"−85…+15 mV): {SAC_NONSELECTIVE.source}. K⁺-selective channel: g = "
        f"{SAC_POTASSIUM.g:g} ({SAC_POTASSIUM.source}).",
        f"Outcome rule (mefx.analysis.outcome): activations = upward crossings of u = 0.5 "
        f"after the blow; under {100 * rule.beat_fraction:g} % of the nodes activated: none; "
        f"else under {100 * rule.reentry_fraction:g} % activated twice: premature beat; else "
        f"re-entry, sustained when a spiral tip remains at the blow + {rule.n_cycles:g} × "
        f"{CYCLE_MS:g} ms.",
        "What the model misses: the chest wall and the ball (the load is a pressure on the "
        "tissue), a ventricle's geometry and its concordant T wave, TP06's ionic detail; the "
        "pressure is in the solid's stress units, not a ball's speed, so Link 2003's energy "
        "axis is compared in shape only.",
    ]
    measurements = {
        "t_wave": tw, "sizes": size.as_dict(), "rule": dict(rule.__dict__),
        "sac": {"on": sac_on, "blocked": sac_off,
                "channels": [c.__dict__ for c in (SAC_NONSELECTIVE, SAC_POTASSIUM)]},
        "scan_offsets_ms": list(offsets), "offsets_left_out": left_out,
        "outcomes": _by_text(known), "outcomes_sac_blocked": _by_text(blocked),
        "windows_reentry": {f"{p:g}": w for p, w in win.items()},
        "windows_sustained": {f"{p:g}": w for p, w in win_sus.items()},
        "windows_sac_blocked": {f"{p:g}": w for p, w in win_blocked.items()},
        "outcomes_sad_on": _by_text(sad), "sad_on": SAD_ON,
        "windows_sad_on": {f"{p:g}": w for p, w in win_sad.items()},
        "reentry_pressure": {f"{o:g}": th for o, th in sorted(thresholds.items())},
        "reentry_share_of_scan": {f"{p:g}": f for p, f in reentry_share.items()},
        "outcomes_in_link_window": {f"{p:g}": v for p, v in in_link.items()},
        "link_1998": LINK_1998, "link_2003": LINK_2003,
    }
    return {"experiment": NAME, "title": TITLE, "spec_item": ITEM, "rows": rows,
            "claims": claims, "notes": notes, "measurements": measurements,
            "options": {"sizes": size.as_dict(), "cycle_ms": CYCLE_MS, "beats": BEATS},
            "figures": [{"file": "outcome_map.png", "caption": "Outcome of each impact: time "
                         "from the T-wave peak × peak pressure; SAD on and the SAC blocked "
                         "at the highest pressure last"}, *figures]}


def _by_text(known: dict) -> dict:
    return {f"{p:g}": {f"{o:g}": r for o, r in sorted(runs.items())} for p, runs in known.items()}


def _claim_window(win: dict, resolution: float) -> dict:
    found = {p: w for p, w in win.items() if w is not None}
    if not found:
        return {"holds": None, "verdict": "not testable", "detail": "no re-entry at any pressure"}
    lo, hi = LINK_WINDOW_MS
    inside = all(w["lower_ms"] >= lo - resolution and w["upper_ms"] <= hi + resolution
                 for w in found.values())
    detail = "; ".join(f"p = {p:g}: [{w['lower_ms']:g}, {w['upper_ms']:g}] ms"
                       for p, w in sorted(found.items()))
    return {"holds": inside, "verdict": "holds" if inside else "does not hold", "detail": detail}
