"""The paper's experiment 4 (docs: reproduction, §The experiments; paper Fig. 3.2): a point
stimulus at the centre, (D1, G_s) = (−0.75e−4, 0), under the five static loadings of the
point study; how anisotropic the activation is, measured as the ratio of the front speeds
along x and along y."""

from __future__ import annotations

import numpy as np

from mefx import paper
from mefx.io.names import snapshot_name
from mefx.experiments import build, plots, results
from mefx.experiments.context import Context
from mefx.experiments.sweep import Case
from mefx.loading import POINT_LOADINGS

NAME = "point"
TITLE = "Point stimulation under five static loadings"
ITEM = 4
FIT_RANGE_CM = (0.5, 2.5)
ISOTROPY_TOL = 0.05


def axis_speeds(coords, deformed, times, centre, fit=FIT_RANGE_CM) -> dict:
    """Front speed (m/s) along the mesh row and column through ``centre``: the slope of
    activation time against deformed distance from the deformed centre, over the nodes
    whose reference distance is in ``fit`` (both sides pooled)."""
    coords, deformed, times = map(np.asarray, (coords, deformed, times))
    c = np.asarray(centre)
    i0 = int(np.argmin(np.sum((coords - c) ** 2, axis=1)))
    out = {}
    for axis, other in ((0, 1), (1, 0)):
        off = np.abs(coords[:, other] - coords[i0, other])
        line = np.flatnonzero(off <= off.min() + 1e-9)
        r = np.abs(coords[line, axis] - coords[i0, axis])
        sel = line[(r >= fit[0]) & (r <= fit[1]) & np.isfinite(times[line])]
        if len(sel) < 3:
            out["xy"[axis]] = None
            continue
        dist = np.linalg.norm(deformed[sel] - deformed[i0], axis=1)
        slope = np.polyfit(dist, times[sel], 1)[0]
        out["xy"[axis]] = float(10.0 / slope) if slope > 0 else None
    out["ratio_x_over_y"] = (out["x"] / out["y"]) if out.get("x") and out.get("y") else None
    return out


def run(ctx: Context) -> dict:
    folder = ctx.folder(NAME)
    m = ctx.mode
    cases = {ld: Case(ld, {"scenario": build.scenario(
        m, ld, m.point_ms, [build.point_stimulus()], ld, paper.POINT_CASE,
        analysis={"planar_cv": False}, output={"snapshots": [0.5 * m.point_ms]})})
        for ld in POINT_LOADINGS}
    res = ctx.sweep(list(cases.values()), folder / "cases", NAME)
    speeds, panels, rows = {}, [], []
    for ld in POINT_LOADINGS:
        if res[ld].get("failed"):
            speeds[ld] = {"x": None, "y": None, "ratio_x_over_y": None, "error": res[ld]["error"]}
            continue
        a = np.load(folder / "cases" / ld / "activation.npz")
        centre = (0.5 * a["coords"][:, 0].max(), 0.5 * a["coords"][:, 1].max())
        speeds[ld] = axis_speeds(a["coords"], a["deformed_coords"], a["activation_ms"], centre)
        panels.append((ld.removeprefix("point-"), a["deformed_coords"], a["cells"], a["activation_ms"]))
        s = speeds[ld]
        rows.append(results.row("front speed along x / along y", s["ratio_x_over_y"], None, ld, "",
                                f"x: {s['x']} m/s, y: {s['y']} m/s (deformed distances)"))
    plots.isochrone_panels(folder / "isochrones.png", panels, 5.0,
                           "Point stimulation, (D1, G_s) = (−0.75e−4, 0): activation on the deformed slab")
    loaded = [ld for ld in POINT_LOADINGS if ld != "point-free"]
    ratios = {ld: speeds[ld]["ratio_x_over_y"] for ld in POINT_LOADINGS}
    testable = all(ratios[ld] is not None for ld in POINT_LOADINGS)
    holds = (all(abs(ratios[ld] - 1) > ISOTROPY_TOL for ld in loaded)
             and abs(ratios["point-free"] - 1) <= ISOTROPY_TOL) if testable else None
    claim = results.claim(paper.POINT_CLAIMS[0], holds,
                          f"|speed_x / speed_y − 1| > {ISOTROPY_TOL:g} under each loading and "
                          f"≤ {ISOTROPY_TOL:g} with free edges (speeds from activation times at "
                          f"{FIT_RANGE_CM[0]:g}–{FIT_RANGE_CM[1]:g} cm from the centre).",
                          "; ".join(f"{ld.removeprefix('point-')}: "
                                    + ("—" if r is None else f"{r:.3f}") for ld, r in ratios.items()))
    frames = [(folder / "cases" / ld / "frames" / snapshot_name(0.5 * m.point_ms),
               ld.removeprefix("point-")) for ld in POINT_LOADINGS]
    plots.montage(folder / "frames.png", [("V", frames)], f"V at {0.5 * m.point_ms:g} ms")
    return {"experiment": NAME, "title": TITLE, "spec_item": ITEM, "rows": rows,
            "claims": [claim], "speeds": speeds,
            "notes": ["The paper shows this study as frames only (no numbers); the x/y speed "
                      "ratio is our measure of its anisotropy.",
                      "With free edges and no load the solid stays at rest (nothing to solve)."],
            "figures": [{"file": "isochrones.png", "caption": "Activation isochrones (5 ms) per loading"},
                        {"file": "frames.png", "caption": f"V at {0.5 * m.point_ms:g} ms per loading"}],
            "options": build.readings_used(cases["point-horizontal-traction"].params["scenario"])}
