"""The paper's experiment 3 (docs: reproduction, §The experiments; paper Table 3.1, Fig.
3.3): S1-S2 under the cv-static stretch for cases A–D: planar CV, vulnerable window, AP
wavelength 100 ms after S1, and frames."""

from __future__ import annotations

from mefx import paper
from mefx.analysis.window import SpiralCriterion
from mefx.io.names import snapshot_name
from mefx.experiments import build, planar, plots, results
from mefx.experiments.context import Context
from mefx.experiments.windows import Family, search

NAME = "s1s2"
TITLE = "S1-S2 protocol under the cv-static stretch (cases A–D)"
ITEM = 3
WAVELENGTH_AT_MS = 100.0


def families(ctx: Context, reading=build.DEFAULT_READING) -> list[Family]:
    m = ctx.mode
    prefix_ms = max(m.window[1], WAVELENGTH_AT_MS)
    out = []
    for c in paper.CASES:
        prefix = build.scenario(m, f"s1-{c}", prefix_ms, [build.S1], "cv-static", c, reading,
                                analysis={"wavelength_at_ms": WAVELENGTH_AT_MS},
                                output={"snapshots": [WAVELENGTH_AT_MS]})

        def target(t, c=c):
            return build.scenario(m, f"s1s2-{c}-{t:g}", t, [build.S1, build.s2(t)], "cv-static",
                                  c, reading)
        out.append(Family(c, prefix, target))
    return out


def criterion(ctx: Context) -> SpiralCriterion:
    return SpiralCriterion(delay_ms=ctx.mode.window_delay_ms)


def _frame_case(outcome, paper_window) -> float | None:
    """The t_S2 whose frames are shown: the spiral run nearest the middle of our window,
    else the run nearest the middle of the paper's."""
    runs = sorted(outcome.verdicts)
    if not runs:
        return None
    w = outcome.window
    if w is not None and w.found:
        mid = 0.5 * (w.lower + w.upper)
        spirals = [t for t in runs if outcome.verdicts[t]["spiral"]]
        return min(spirals, key=lambda t: abs(t - mid))
    mid = 0.5 * (paper_window[0] + paper_window[1])
    return min(runs, key=lambda t: abs(t - mid))


def run(ctx: Context) -> dict:
    folder = ctx.folder(NAME)
    m = ctx.mode
    crit = criterion(ctx)
    outcomes = search(ctx, families(ctx), folder / "cases", crit, NAME, m.frames_after_s2)
    rows, measurements, chart, montage = [], {}, {}, []
    for c, o in outcomes.items():
        p = o.prefix
        lo, hi = paper.S1S2_WINDOW_MS[c]
        w = o.window
        found = w is not None and w.found
        fit = planar.CVResult.from_summary(
            f"prefix-{c}", p, planar.extra_sources(folder / "cases" / f"prefix-{c}", m.h_cm))
        cv = fit.cv
        rows.append(results.row("planar CV (deformed frame)", cv, paper.S1S2_CV[c], c,
                                note=o.reason or (fit.reason if cv is None else "") or ""))
        note = ""
        if w is not None and found:
            note = (f"brackets {w.brackets}; " if w.brackets else "") + \
                   ("open at the scan's start; " if w.open_lower else "") + \
                   ("open at the scan's end; " if w.open_upper else "")
            if len(w.intervals) > 1:
                note += f"{len(w.intervals)} separate runs of spirals: {list(w.intervals)}"
        elif w is not None:
            note = f"no spiral at any t_S2 tried ({w.calls} runs)"
        rows.append(results.row("vulnerable window, lower t_S2", w.lower if found else None, lo, c,
                                note=note))
        rows.append(results.row("vulnerable window, upper t_S2", w.upper if found else None, hi, c))
        wl_ref, wl_def = p.get("wavelength_reference") or {}, p.get("wavelength") or {}
        edge = " (reaches the slab's edge: a lower bound)" if wl_ref.get("at_edge") else ""
        rows.append(results.row("AP wavelength 100 ms after S1, reference frame",
                                wl_ref.get("wavelength_cm"), paper.S1S2_WAVELENGTH_CM[c], c,
                                note="u > 0.1 on the centre line" + edge))
        rows.append(results.row("AP wavelength 100 ms after S1, deformed frame",
                                wl_def.get("wavelength_cm"), None, c, "cm",
                                "the deformed slab is 1.2 L long under cv-static"))
        measurements[c] = {**o.as_dict(), "cv_m_per_s": cv,
                           "cv_reference_m_per_s": fit.cv_reference,
                           "wavelength_reference": wl_ref, "wavelength": wl_def,
                           "prefix_reason": p.get("reason")}
        chart[c] = {"evaluations": sorted((t, v["spiral"]) for t, v in o.verdicts.items()),
                    "ours": (w.lower, w.upper) if found else None, "paper": (lo.value, hi.value)}
        shown = _frame_case(o, (lo.value, hi.value))
        cells = [(folder / "cases" / f"prefix-{c}" / "frames" / snapshot_name(WAVELENGTH_AT_MS),
                  f"{WAVELENGTH_AT_MS:g} ms (S1 only)")]
        if shown is not None:
            key = o.case_keys[shown]
            cells += [(folder / "cases" / key / "frames" / snapshot_name(shown + d),
                       f"t_S2 = {shown:g}, +{d:g} ms") for d in m.frames_after_s2]
        montage.append((c, cells))
    plots.windows(folder / "windows.png", chart,
                  f"Vulnerable windows, cv-static (criterion: tip present {crit.delay_ms:g} ms after S2)")
    plots.montage(folder / "frames.png", montage, "S1-S2 under cv-static: u (deformed slab)")
    notes = [f"Spiral criterion: a tip (u = 0.5, ∂u/∂t = 0, clustered) and max u > "
             f"{crit.u_active:g} at t_S2 + {crit.delay_ms:g} ms — a *formation* reading "
             "(on the 6.2 cm slab every spiral is gone within ~500 ms of S2, so a survival "
             "reading gives no window there).",
             f"Scan t_S2 = {m.window[0]:g}–{m.window[1]:g} ms every {m.window[2]:g} ms, each change "
             f"bisected to {m.resolution:g} ms. Each run starts from the S1-only run's state "
             "saved at the last scan point before its S2 (identical up to S2).",
             "CV and wavelength come from the S1-only prefix run (planar S1 wave, "
             "cv-static from t = 0).",
             "Frames: u at 100 ms after S1, then after S2 for the t_S2 nearest the middle of "
             "our window (else of the paper's)."]
    return {"experiment": NAME, "title": TITLE, "spec_item": ITEM, "rows": rows, "claims": [],
            "notes": notes, "measurements": measurements,
            "criterion": {"delay_ms": crit.delay_ms, "min_tips": crit.min_tips,
                          "u_active": crit.u_active, "hold_ms": crit.hold_ms, "reading": "formation"},
            "figures": [{"file": "windows.png", "caption": "Vulnerable windows: ours (colour) "
                         "vs the paper's (grey); dots: every t_S2 run"},
                        {"file": "frames.png", "caption": "Frames of S1-S2 per case"}],
            "options": build.readings_used(families(ctx)[0].target(200.0))}
