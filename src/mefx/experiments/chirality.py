"""The paper's experiment 7 (docs: reproduction, §The experiments; paper Fig. 3.6): dynamic
displacement, (D1, G_s) = (0, 0.125): spirals of both chiralities, initiated from the bottom
and from the top.

Four protocols, the images of one another under the symmetries of the square: S1 from the
left or the right edge, S2 in the quadrant beside it at the bottom or the top. A mirror
flips the chirality, the half turn keeps it. The loading (one edge clamped, the other
displaced along x, both components prescribed) is symmetric under all of them up to a rigid
translation, so the model predicts mirror-image trajectories; the mesh ("right" diagonal,
docs: reproduction, §Facts of the set-up) has the half turn only, so the half-turn pairs
must agree to round-off and the mirror pairs differ by discretisation error, amplified by
the chaotic meander."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from mefx import paper
from mefx.experiments import build, plots, results, snapshots, tipstats
from mefx.experiments.context import Context
from mefx.experiments.spiral_drift import QUIESCENT_MS, meander, spiral_scenario
from mefx.experiments.sweep import Case

NAME = "chirality"
TITLE = "Chirality and initiation site under dynamic displacement"
ITEM = 7
LOADING = "dynamic-displacement"
PROTOCOLS = {
    "left-bottom": ("left", "lower-left"),
    "left-top": ("left", "upper-left"),
    "right-bottom": ("right", "lower-right"),
    "right-top": ("right", "upper-right"),
}
def maps(L: float) -> dict:
    """The symmetries of the square (0, L)² that take one protocol onto another."""
    return {"mirror-y": lambda X: np.column_stack([X[:, 0], L - X[:, 1]]),
            "mirror-x": lambda X: np.column_stack([L - X[:, 0], X[:, 1]]),
            "half-turn": lambda X: L - X}

PAIRS = (  # (a, b, map taking a onto b, what the pair compares)
    ("left-bottom", "right-bottom", "mirror-x", "opposite chirality, both from the bottom (Fig. 3.6a)"),
    ("left-bottom", "right-top", "half-turn", "same chirality, bottom vs top (Fig. 3.6b)"),
    ("left-top", "right-bottom", "half-turn", "same chirality, top vs bottom (Fig. 3.6b)"),
    ("left-bottom", "left-top", "mirror-y", "opposite chirality, bottom vs top"),
)
APART_CM = 0.5


def _cm(value) -> str:
    return "— (no common samples)" if value is None else f"{value:.3g} cm"


def field_times(ctx: Context) -> tuple[float, float]:
    """When the fields of the protocols are compared: as S2 starts, and as the load does."""
    return (ctx.mode.spiral_s2_ms, ctx.mode.spiral_t2_ms)


def field_asymmetry(dir_a, dir_b, mapping, t: float) -> float | None:
    """max abs(V_a(X) − V_b(g(X))) over the nodes, g the symmetry taking protocol a onto b."""
    from mefx.io import names

    pa, pb = snapshots.stored(dir_a, t), snapshots.stored(dir_b, t)
    if pa is None or pb is None:
        return None
    a, b = np.load(pa), np.load(pb)
    dist, idx = cKDTree(b["coords"]).query(mapping(a["coords"]))
    if dist.max() > 1e-9:
        raise ValueError("the mesh is not mapped onto itself by this symmetry")
    Va, Vb = (names.read(x, names.POTENTIAL, names.SNAPSHOT) for x in (a, b))
    return float(np.max(np.abs(Va - Vb[idx])))


def mef_case(mode) -> dict:
    """(D1, G_s) of the chirality study, every stress in D scaled by the mode's s."""
    if mode.stress_scale == 1.0:
        return dict(paper.CHIRALITY_CASE)
    return build.stress_scaled(paper.CHIRALITY_CASE, mode.stress_scale)


def run(ctx: Context) -> dict:
    folder = ctx.folder(NAME)
    m = ctx.mode
    case = mef_case(m)
    cases = {}
    for key, (edge, quadrant) in PROTOCOLS.items():
        stim = [{**build.S1, "edge": edge}, build.s2(m.spiral_s2_ms, quadrant)]
        sc = spiral_scenario(ctx, LOADING, case, m.chirality_ms, stim, name=key)
        cases[key] = Case(key, {"scenario": sc, "quiescent_ms": QUIESCENT_MS,
                                "save_u": list(field_times(ctx))})
    res = ctx.sweep(list(cases.values()), folder / "cases", NAME)
    tracks = {k: tipstats.load_tracks(folder / "cases" / k) for k in PROTOCOLS}
    stats = {k: ({"failed": res[k]["error"]} if res[k].get("failed")
                 else tipstats.stats(res[k], tracks[k], m.spiral_s2_ms)
                 | meander(tracks[k], m.spiral_s2_ms)) for k in PROTOCOLS}
    seps, symmetry = {}, maps(m.length_cm)
    for a, b, g, what in PAIRS:
        fields = {f"{t:g}": field_asymmetry(folder / "cases" / a, folder / "cases" / b, symmetry[g], t)
                  for t in field_times(ctx)}
        seps[f"{a} vs {b}"] = {**tipstats.separation(tracks[a], tracks[b], symmetry[g], m.spiral_s2_ms),
                               "map": g, "compares": what, "u_asymmetry": fields}
    rows = []
    for k, s in stats.items():
        q = s.get("chirality")
        rows.append(results.row("chirality (sign of the tips' summed charge)", q, None, k, "",
                                {1: "counter-clockwise", -1: "clockwise"}.get(q, "no tip")))
    t_s2, t2 = field_times(ctx)
    for name, s in seps.items():
        rows.append(results.row(f"max |Δu| after the {s['map']} map, as S2 starts", 
                                s["u_asymmetry"][f"{t_s2:g}"], None, name, "",
                                f"t = {t_s2:g} ms: the S1 waves alone; {s['compares']}"))
        rows.append(results.row(f"max tip separation after the {s['map']} map", s["max_cm"], None,
                                name, "cm", f"first > 0.1 cm at {s['first_apart_ms']} ms; "
                                f"{s['common_samples']} common samples"))
    sa, sb = seps["left-bottom vs right-bottom"], seps["left-bottom vs right-top"]
    c = {k.key: k for k in paper.CHIRALITY_CLAIMS}
    claims = [
        results.claim(c["chirality-differs"], None if sa["max_cm"] is None else sa["max_cm"] > APART_CM,
                      f"mirrored trajectories more than {APART_CM:g} cm apart at some time.",
                      f"max {_cm(sa['max_cm'])}. The loading is mirror-symmetric, so any difference "
                      "is the mesh's (its diagonal breaks the mirror symmetry)."),
        results.claim(c["origin-differs"], None if sb["max_cm"] is None else sb["max_cm"] > APART_CM,
                      f"half-turned trajectories more than {APART_CM:g} cm apart at some time.",
                      f"max {_cm(sb['max_cm'])}. Bottom and top initiation of one chirality are "
                      "half-turn images, a symmetry of the loading and of the mesh: the model "
                      "predicts the same trajectory."),
    ]
    colours = {"left-bottom": "tab:blue", "right-bottom": "tab:red", "right-top": "tab:orange",
               "left-top": "tab:green"}
    panels = [(f"{a} vs {b} ({what})", [(a, tracks[a], colours[a]), (b, tracks[b], colours[b])])
              for a, b, _, what in PAIRS[:2]]
    plots.tip_panels(folder / "tips.png", panels, (m.length_cm, m.length_cm), f"{LOADING}, (D1, G_s) = (0, 0.125)")
    return {"experiment": NAME, "spec_item": ITEM, "length_cm": m.length_cm, "rows": rows,
            "title": TITLE + ("" if m.paper_length else f", {m.length_cm:g} cm slab"),
            "claims": claims, "stats": stats, "separations": seps,
            "notes": [f"Protocols (S1 edge, S2 quadrant): {PROTOCOLS}; S2 at {m.spiral_s2_ms:g} ms, "
                      f"load from t2 = {m.spiral_t2_ms:g} ms, runs of {m.chirality_ms:g} ms "
                      f"(paper 4000) ending early once no node has been excited for {QUIESCENT_MS:g} ms.",
                      "Charge +1: the wave turns counter-clockwise about the tip.",
                      "max |Δu| compares the protocols' fields node by node after the symmetry "
                      "that maps one onto the other: 0 up to round-off where the discrete "
                      "problem has that symmetry (the half turn), the mesh's own asymmetry "
                      "otherwise. Before S2 only the planar S1 waves exist, so a large value "
                      "there is round-off amplified by the Heaviside switches of the FK model "
                      "on a coarse mesh, not physics."],
            "figures": [{"file": "tips.png", "caption": "Tip trajectories: (a) both chiralities "
                         "from the bottom, (b) one chirality from the bottom and the top"}],
            "options": build.readings_used(cases["left-bottom"].params["scenario"])}
