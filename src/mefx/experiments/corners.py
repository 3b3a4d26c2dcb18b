"""The paper's experiment 5 (docs: reproduction, §The experiments; paper Fig. 3.4, top row):
(D1, G_s) = (−1.5e−4, 0.25) under the cv-static stretch, where the paper records no CV and
sees extra activations start at the stretched corners; with (−1.5e−4, 0) as the control (the
paper: not with D1 alone). Extra activations are the sources of the activation map
(:mod:`mefx.experiments.sources`)."""

from __future__ import annotations

import numpy as np

from mefx import paper
from mefx.io.names import snapshot_name
from mefx.experiments import build, plots, results
from mefx.experiments.sources import sources
from mefx.experiments.context import Context
from mefx.experiments.sweep import Case

NAME = "corners"
TITLE = "Extra activations at the stretched corners"
ITEM = 5
CORNER_FRACTION = 0.15
CONTROL = {"d1": -1.5e-4, "gs": 0.0}


def run(ctx: Context) -> dict:
    folder = ctx.folder(NAME)
    m = ctx.mode
    snaps = [round(f * m.corners_ms, 1) for f in (0.1, 0.25, 0.5, 0.9)]
    runs = {"corners": paper.CORNERS_CASE, "control": CONTROL}
    cases = {k: Case(k, {"scenario": build.scenario(m, k, m.corners_ms, [build.S1], "cv-static", v,
                                                     output={"snapshots": snaps})})
             for k, v in runs.items()}
    res = ctx.sweep(list(cases.values()), folder / "cases", NAME)
    L = 6.2
    found, rows = {}, []
    for k, v in runs.items():
        r = res[k]
        if r.get("failed") or not (folder / "cases" / k / "activation.npz").exists():
            found[k] = None
            continue
        a = np.load(folder / "cases" / k / "activation.npz")
        src = sources(a["coords"], a["cells"], a["activation_ms"], 3 * m.h_cm + 1e-9, 2.5 * m.h_cm)
        found[k] = {"sources": src, "cv_m_per_s": r.get("cv_m_per_s"), "reason": r.get("reason"),
                    "stopped": r.get("stopped")}
        near = [s for s in src if s["corner_distance_cm"] <= CORNER_FRACTION * L]
        rows.append(results.row("activation sources within 0.15 L of a corner", len(near), None,
                                f"{k} (D1 = {v['d1']:g}, G_s = {v['gs']:g})", "",
                                "; ".join(f"t = {s['t_ms']:.1f} ms at ({s['at_cm'][0]:.2f}, "
                                          f"{s['at_cm'][1]:.2f})" for s in near)))
        rows.append(results.row("planar CV", r.get("cv_m_per_s"), None, k, "m/s",
                                r.get("reason") or ""))
    c = found.get("corners")
    ctl = found.get("control")
    n_c = None if c is None else sum(s["corner_distance_cm"] <= CORNER_FRACTION * L for s in c["sources"])
    n_0 = None if ctl is None else sum(s["corner_distance_cm"] <= CORNER_FRACTION * L for s in ctl["sources"])
    holds = None if n_c is None or n_0 is None else bool(n_c > 0 and n_0 == 0)
    claims = [results.claim(paper.CORNERS_CLAIMS[0], holds,
                            "an activation source within 0.15 L of a corner with (−1.5e−4, 0.25), "
                            "none with the control (−1.5e−4, 0).",
                            f"{n_c} corner source(s) vs {n_0} in the control.")]
    montage = [(k, [(folder / "cases" / k / "frames" / snapshot_name(t), f"{t:g} ms") for t in snaps])
               for k in runs]
    plots.montage(folder / "frames.png", montage, "cv-static, S1 from the left: u (deformed slab)")
    figures = [{"file": "frames.png", "caption": "Frames: corners case (top) and control (bottom)"}]
    for k in runs:
        name = results.copy_figure(folder / "cases" / k / "activation.png", folder, f"activation_{k}.png")
        if name:
            figures.append({"file": name, "caption": f"Activation isochrones, {k}"})
    return {"experiment": NAME, "title": TITLE, "spec_item": ITEM, "rows": rows,
            "claims": claims, "found": found, "figures": figures,
            "notes": ["The paper's text says cv-static (0.2 L from t = 0); the paper's caption says "
                      "“uniaxial static displacement”. We run cv-static.",
                      "A source is a local minimum of activation time outside the S1 strip; "
                      "sources closer than 2.5 h are one."],
            "options": build.readings_used(cases["corners"].params["scenario"])}
