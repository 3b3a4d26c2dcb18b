"""SPEC §9 item 6 (paper §3.3, Fig. 3.5): spiral tip trajectories for cases A–D under the
four spiral loadings. The spiral is made by S1-S2 on the unloaded slab; the load starts at
t2 = 250 ms. The part before t2 is the same for all 16 runs (:mod:`mefx.experiments.prefix`),
so it is computed once."""

from __future__ import annotations

from mefx import paper
from mefx.experiments import build, plots, results, tipstats
from mefx.experiments.context import Context
from mefx.experiments.prefix import check_shared, state_folder
from mefx.experiments.sweep import Case
from mefx.loading import SPIRAL_LOADINGS

NAME = "spiral-drift"
TITLE = "Spiral tip trajectories: cases A–D × four loadings"
SPEC_ITEM = 6
QUIESCENT_MS = 50.0
PREFIX_LOADING = "dynamic-displacement"


def spiral_scenario(ctx: Context, loading: str, case, duration: float, stimuli=None,
                    name: str = "spiral", tips_from: float | None = None) -> dict:
    m = ctx.mode
    t_s2 = m.spiral_s2_ms
    snaps = [t for t in (paper.SPIRAL_T2_MS + 50.0, 0.5 * (paper.SPIRAL_T2_MS + duration), duration)
             if t <= duration]
    return build.scenario(m, name, duration, stimuli or [build.S1, build.s2(t_s2)], loading, case,
                          analysis={"spiral_tips": True, "tips_every": m.tips_every,
                                    "tips_from_ms": t_s2 if tips_from is None else tips_from},
                          output={"snapshots": snaps})


def run(ctx: Context) -> dict:
    folder = ctx.folder(NAME)
    m = ctx.mode
    t_state = round(paper.SPIRAL_T2_MS - m.dt, 9)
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
            s["stopped"] = (r.get("stopped") or {}).get("message")
            stats[key] = s
            v = build.case_values(c)
            series.append((f"{c} (D1={_e4(v['d1'])}, Gs={v['gs']:g})", tracks,
                           plots.CASE_COLOURS[c]))
            table.append([ld, c, _f(s.get("lifetime_ms"), 0), _f(s.get("extent_cm"), 2),
                          _f(s.get("path_speed_cm_per_ms"), 4), s.get("charge"),
                          "yes" if s.get("gone") else "no", s.get("stopped") or ""])
        panels.append((ld, series))
    plots.tip_panels(folder / "tips.png", panels, (6.2, 6.2),
                     f"Tip trajectories, load from t2 = {paper.SPIRAL_T2_MS:g} ms")
    plots.tip_panels(folder / "tips_deformed.png", panels, (6.2, 6.2),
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
             "speed: path length of the longest track over its duration."]
    lives = [s["lifetime_ms"] for s in stats.values() if s.get("lifetime_ms") is not None]
    gone = sum(bool(s.get("gone")) for s in stats.values())
    if lives:
        notes.append(f"{gone} of {len(stats)} spirals were gone before the end; tips lived "
                     f"{min(lives):.0f}–{max(lives):.0f} ms after t2, so the claims below are "
                     "tested on that much meander, not on 4 s (SPEC §10: on the 6.2 cm slab the "
                     "spiral leaves through an edge).")
    return {"experiment": NAME, "title": TITLE, "spec_item": SPEC_ITEM, "rows": rows,
            "claims": claims, "notes": notes, "stats": stats,
            "tables": [{"title": "Tips after t2, per loading and case:",
                        "header": ["loading", "case", "lifetime (ms)", "extent (cm)",
                                   "speed (cm/ms)", "charge", "gone at end", "stopped"],
                        "rows": table}],
            "figures": [{"file": "tips.png", "caption": "Tip trajectories per loading (reference frame)"},
                        {"file": "tips_deformed.png", "caption": "The same on the deformed slab"}],
            "options": build.readings_used(cases[("static-traction", "D")].params["scenario"])}


def _e4(d1: float) -> str:
    return "0" if d1 == 0 else f"{d1 * 1e4:g}e-4"


def _f(v, digits):
    return "—" if v is None else f"{v:.{digits}f}"


def _claims(stats: dict) -> list[dict]:
    c = {k.key: k for k in paper.SPIRAL_CLAIMS}

    def ext(ld, case):
        return stats[f"{ld}-{case}"].get("extent_cm")

    def compare(pairs, smaller: bool):
        tested = ok = 0
        detail = []
        for ld in SPIRAL_LOADINGS:
            for a, b in pairs:
                ea, eb = ext(ld, a), ext(ld, b)
                if ea is None or eb is None:
                    continue
                tested += 1
                good = eb < ea if smaller else eb > ea
                ok += good
                detail.append(f"{ld} {b} {eb:.2f} vs {a} {ea:.2f}")
        return (None if not tested else ok == tested), f"{ok} of {tested}: " + "; ".join(detail)

    h1, d1 = compare((("A", "B"), ("C", "D")), smaller=True)
    h2, d2 = compare((("A", "C"), ("B", "D")), smaller=False)
    st = [stats[f"static-traction-{k}"] for k in ("C", "D")]
    h3 = None if any("failed" in s for s in st) else all(s.get("gone") for s in st)
    return [results.claim(c["d1-localises"], h1, "tip extent (radius of gyration) of B below "
                          "A's and of D below C's, under every loading.", d1),
            results.claim(c["gs-erratic"], h2, "tip extent of C above A's and of D above B's, "
                          "under every loading.", d2),
            results.claim(c["st-leaves"], h3, "static traction, cases C and D: no tip at the "
                          "end of the run.", "; ".join(f"{k}: gone = {s.get('gone')}, lifetime "
                                                      f"{s.get('lifetime_ms')} ms" for k, s in zip("CD", st)))]
