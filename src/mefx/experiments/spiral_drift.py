"""The paper's experiment 6 (docs: reproduction, §The experiments; paper §3.3, Fig. 3.5):
spiral tip trajectories for cases A–D under the four spiral loadings. The spiral is made by
S1-S2 on the unloaded slab; the load starts at t2 = 250 ms. The part before t2 is the same
for all 16 runs (:mod:`mefx.experiments.prefix`), so it is computed once."""

from __future__ import annotations

from dataclasses import asdict

from mefx.loading import PRESETS as LOADINGS
from mefx import paper
from mefx.analysis.meander import trajectory_metrics
from mefx.experiments import build, plots, results, tipstats
from mefx.experiments.context import Context
from mefx.experiments.prefix import check_shared, state_folder
from mefx.experiments.sweep import Case
from mefx.loading import SPIRAL_LOADINGS

NAME = "spiral-drift"
TITLE = "Spiral tip trajectories: cases A–D × four loadings"
ITEM = 6
QUIESCENT_MS = 50.0
PREFIX_LOADING = "dynamic-displacement"
MEANDER_WINDOW_MS = 3000.0
"""The meander is measured on the last 3 s of the longest tip track (paper: 4 s runs)."""
MIN_LIFETIME_MS = 1000.0
"""A tip that lives less than this after t2 makes a claim about its meander untestable."""


def meander(tracks, t_from: float) -> dict:
    """Meander metrics (:mod:`mefx.analysis.meander`) of the longest track after t_from,
    over its last ``MEANDER_WINDOW_MS``, in the reference frame."""
    live = [tr for tr in tracks if len(tr.t) and tr.t[-1] >= t_from]
    longest = max(live, key=lambda tr: tr.duration_ms, default=None)
    if longest is None:
        return trajectory_metrics([], [], [], MEANDER_WINDOW_MS)
    keep = longest.t >= t_from - 1e-9
    return trajectory_metrics(longest.t[keep], longest.X[keep, 0], longest.X[keep, 1],
                              MEANDER_WINDOW_MS)


def spiral_scenario(ctx: Context, loading: str, case, duration: float, stimuli=None,
                    name: str = "spiral", tips_from: float | None = None) -> dict:
    m = ctx.mode
    t_s2 = m.spiral_s2_ms
    t2 = m.spiral_t2_ms
    snaps = [t for t in (t2 + 50.0, 0.5 * (t2 + duration), duration) if t <= duration]
    law = None
    if t2 != paper.SPIRAL_T2_MS:          # the preset's time law, started later
        law = {"law": asdict(LOADINGS[loading].law) | {"t2": t2}}
    return build.scenario(m, name, duration, stimuli or [build.S1, build.s2(t_s2)], loading, case,
                          mechanics=law,
                          analysis={"spiral_tips": True, "tips_every": m.tips_every,
                                    "tips_from_ms": t_s2 if tips_from is None else tips_from},
                          output={"snapshots": snaps})


def run(ctx: Context) -> dict:
    folder = ctx.folder(NAME)
    m = ctx.mode
    t_state = round(m.spiral_t2_ms - m.dt, 9)
    prefix = spiral_scenario(ctx, PREFIX_LOADING, "A", t_state, name="unloaded-prefix")
    prefix["output"]["snapshots"] = []
    pre = ctx.sweep([Case("prefix", {"scenario": prefix, "save_states": [t_state]})],
                    folder / "cases", f"{NAME}: unloaded prefix")["prefix"]
    if pre.get("failed") or pre.get("stopped"):
        raise RuntimeError(f"the unloaded S1-S2 prefix did not finish: "
                           f"{pre.get('error') or pre['stopped']['message']}")
    start = str(state_folder("prefix", t_state))          # relative to the sweep's folder
    cases, shared = {}, None
    for ld in SPIRAL_LOADINGS:
        for c in paper.CASES:
            sc = spiral_scenario(ctx, ld, c, m.spiral_ms, name=f"{ld}-{c}", tips_from=t_state)
            shared = check_shared(prefix, sc, t_state)
            cases[(ld, c)] = Case(f"{ld}-{c}", {"scenario": sc, "start_from": start,
                                                "quiescent_ms": QUIESCENT_MS})
    res = ctx.sweep(list(cases.values()), folder / "cases", NAME)
    pre_tracks = tipstats.load_tracks(folder / "cases" / "prefix")
    stats, panels, table = {}, [], []
    for ld in SPIRAL_LOADINGS:
        series = [("before t2 (unloaded)", pre_tracks, "lightgrey")]
        for c in paper.CASES:
            key = cases[(ld, c)].key
            r = res[key]
            tracks = tipstats.load_tracks(folder / "cases" / key)
            s = {"failed": r["error"]} if r.get("failed") else tipstats.stats(r, tracks, t_state)
            if not r.get("failed"):
                s |= meander(tracks, t_state)
            s["stopped"] = (r.get("stopped") or {}).get("message")
            s["length_cm"] = m.length_cm
            stats[key] = s
            v = build.case_values(build.scaled(m, c))
            series.append((f"{c} (D1={_e4(v['d1'])}, Gs={v['gs']:g})", tracks,
                           plots.CASE_COLOURS[c]))
            drift = s.get("drift_speed_cm_per_s")
            table.append([ld, c, _f(s.get("lifetime_ms"), 0), _f(s.get("extent_cm"), 2),
                          _f(s.get("core_hull_area_cm2"), 2), _f(drift, 2),
                          s.get("meander") or "—", s.get("charge"),
                          "yes" if s.get("gone") else "no", s.get("stopped") or ""])
        panels.append((ld, series))
    side = (m.length_cm, m.length_cm)
    plots.tip_panels(folder / "tips.png", panels, side,
                     f"Tip trajectories, load from t2 = {m.spiral_t2_ms:g} ms")
    plots.tip_panels(folder / "tips_deformed.png", panels, side,
                     "Tip trajectories", frame="deformed")
    claims = _claims(stats)
    rows = [results.row("spiral lifetime after t2", stats[f"{ld}-{c}"].get("lifetime_ms"), None,
                        f"{ld} {c}", "ms", f"run length {m.spiral_ms - t_state:g} ms after t2 "
                        f"(paper {paper.SPIRAL_DURATION_MS:g} ms in all)")
            for ld in SPIRAL_LOADINGS for c in paper.CASES]
    notes = [f"S1 at 0 ms, S2 (lower-left quadrant) at {m.spiral_s2_ms:g} ms, no load before "
             f"t2; runs last {m.spiral_ms:g} ms (paper 4000) and end early once no node has "
             f"been excited for {QUIESCENT_MS:g} ms (the spiral left the slab).",
             f"The first {t_state:g} ms are one shared run: {shared}.",
             "Extent: radius of gyration of the tip positions after t2 (reference frame); "
             "speed: path length of the longest track over its duration. Core hull, drift "
             f"and meander: the longest track's last {MEANDER_WINDOW_MS / 1e3:g} s after t2 "
             "(mefx.analysis.meander: convex hull area; linear fit of the period-averaged "
             "centre; circular / epicycloidal / erratic from the rotation coherence and the "
             "power in one or two spectral lines).",
             f"Slab {m.length_cm:g} cm ({m.slab_n}² squares, h = {m.h_cm:.3f} cm): the S1 "
             "strip stays 3 h wide, the S2 quadrant and the displacements scale with the "
             "side (they are fractions of it), the tractions keep their stress"
             + ("." if m.paper_length else
                f"; S2 at {m.spiral_s2_ms:g} ms and the load from t2 = {m.spiral_t2_ms:g} ms "
                "(S2 timed so the tip forms at the slab's centre: mefx.experiments.sized).")]
    lives = [s["lifetime_ms"] for s in stats.values() if s.get("lifetime_ms") is not None]
    gone = sum(bool(s.get("gone")) for s in stats.values())
    failed = [k for k, s in stats.items() if s.get("failed")]
    if failed:
        notes.append(f"FAILED runs: {', '.join(failed)} (see cases/KEY/error.json); the "
                     "claims below are tested without them")
    if lives:
        notes.append(f"{gone} of {len(stats)} spirals were gone before the end; tips lived "
                     f"{min(lives):.0f}–{max(lives):.0f} ms after t2, so the claims below are "
                     "tested on that much meander, not on 4 s (on the 6.2 cm slab the "
                     "spiral leaves through an edge).")
    return {"experiment": NAME, "title": TITLE + ("" if m.paper_length else f", {m.length_cm:g} cm slab"),
            "spec_item": ITEM, "length_cm": m.length_cm, "rows": rows,
            "claims": claims, "notes": notes, "stats": stats,
            "tables": [{"title": "Tips after t2, per loading and case:",
                        "header": ["loading", "case", "lifetime (ms)", "extent (cm)",
                                   "core hull (cm²)", "drift (cm/s)", "meander", "charge",
                                   "gone at end", "stopped"],
                        "rows": table}],
            "figures": [{"file": "tips.png", "caption": "Tip trajectories per loading (reference frame)"},
                        {"file": "tips_deformed.png", "caption": "The same on the deformed slab"}],
            "options": build.readings_used(cases[("static-traction", "D")].params["scenario"])}


def _e4(d1: float) -> str:
    return "0" if d1 == 0 else f"{d1 * 1e4:g}e-4"


def _f(v, digits):
    return "—" if v is None else f"{v:.{digits}f}"


def _lives(s: dict) -> bool:
    """Whether a run's tip lived long enough for its meander to mean something."""
    return (s.get("lifetime_ms") or 0.0) >= MIN_LIFETIME_MS and s.get("meander") not in (None, "none")


def _claims(stats: dict) -> list[dict]:
    c = {k.key: k for k in paper.SPIRAL_CLAIMS}

    def hull(ld, case):
        return stats[f"{ld}-{case}"].get("core_hull_area_cm2")

    tested, ok, detail, short = 0, 0, [], []
    for ld in SPIRAL_LOADINGS:
        for a, b in (("A", "B"), ("C", "D")):
            sa, sb = stats[f"{ld}-{a}"], stats[f"{ld}-{b}"]
            if not (_lives(sa) and _lives(sb)):
                short.append(f"{ld} {a}/{b}")
                continue
            tested += 1
            ok += hull(ld, b) < hull(ld, a)
            detail.append(f"{ld} {b} {hull(ld, b):.2f} vs {a} {hull(ld, a):.2f} cm²")
    h1 = None if not tested else ok == tested
    d1 = f"{ok} of {tested}: " + "; ".join(detail) + (f"; too short-lived: {', '.join(short)}"
                                                     if short else "")
    kinds, erratic, seen = [], 0, 0
    for ld in SPIRAL_LOADINGS:
        for case in paper.CASES:
            s = stats[f"{ld}-{case}"]
            kinds.append(f"{ld} {case}: {s.get('meander') if _lives(s) else 'too short'}")
            if case in ("C", "D") and _lives(s):
                seen += 1
                erratic += s.get("meander") == "erratic"
    h2 = None if not seen else erratic == seen
    st = [stats[f"static-traction-{k}"] for k in ("C", "D")]
    h3 = None if any("failed" in s for s in st) else all(s.get("gone") for s in st)
    window = f"{MEANDER_WINDOW_MS / 1e3:g} s"
    return [results.claim(c["d1-localises"], h1, "core hull area (last " + window + " of the "
                          "longest track) of B below A's and of D below C's, under every loading "
                          f"where both tips live ≥ {MIN_LIFETIME_MS:g} ms after t2.", d1),
            results.claim(c["gs-erratic"], h2, "meander of C and D classified erratic "
                          "(mefx.analysis.meander) under every loading where the tip lives "
                          f"≥ {MIN_LIFETIME_MS:g} ms after t2.",
                          f"{erratic} of {seen} erratic; " + "; ".join(kinds)),
            results.claim(c["st-leaves"], h3, "static traction, cases C and D: no tip at the "
                          "end of the run.", "; ".join(f"{k}: gone = {s.get('gone')}, lifetime "
                                                      f"{s.get('lifetime_ms')} ms" for k, s in zip("CD", st)))]
