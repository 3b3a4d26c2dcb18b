"""Figures of the reproductions (PNG): the CV heat map of Fig. 3.1, the vulnerable
windows against the paper's, frame montages, tip trajectories by loading and case, and
isochrone panels."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.tri as mtri  # noqa: E402
import numpy as np  # noqa: E402

CASE_COLOURS = {"A": "tab:blue", "B": "black", "C": "tab:red", "D": "tab:green"}


def cv_heatmap(path: Path, d1s, gss, cv, marks: dict, title: str) -> None:
    """``cv`` (len(d1s), len(gss)), NaN = no propagation (drawn as ×, as in the paper).
    Cells are the grid's categories (the grid need not be even); ``marks``: label →
    (d1, gs) of the paper's cases."""
    cv = np.asarray(cv, float)
    fig, ax = plt.subplots(figsize=(6.4, 4.8), dpi=120)
    finite = cv[np.isfinite(cv)]
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    im = ax.imshow(np.ma.masked_invalid(cv.T), origin="lower", cmap="viridis", aspect="auto",
                   vmin=vmin, vmax=max(vmax, vmin + 1e-6))
    for i in range(len(d1s)):
        for j in range(len(gss)):
            if np.isfinite(cv[i, j]):
                ax.text(i, j, f"{cv[i, j]:.2f}", ha="center", va="center", fontsize=6.5,
                        color="white" if cv[i, j] < 0.5 * (vmin + vmax) else "black")
            else:
                ax.plot(i, j, "x", color="crimson", ms=10, mew=2)
    for label, (d1, gs) in marks.items():
        i = int(np.argmin(np.abs(np.asarray(d1s) - d1)))
        j = int(np.argmin(np.abs(np.asarray(gss) - gs)))
        if abs(d1s[i] - d1) < 1e-12 and abs(gss[j] - gs) < 1e-12:
            ax.add_patch(plt.Rectangle((i - 0.5, j - 0.5), 1, 1, fill=False, ec="orange", lw=2))
            ax.text(i - 0.45, j + 0.3, label, color="orange", fontsize=9, weight="bold")
    ax.set_xticks(range(len(d1s)), [f"{d * 1e4:g}" for d in d1s])
    ax.set_yticks(range(len(gss)), [f"{g:g}" for g in gss])
    ax.set_xlabel("D1 (×1e−4 cm²/ms per stress unit)")
    ax.set_ylabel("G_s (1/ms)")
    ax.set_title(title, fontsize=9)
    fig.colorbar(im, ax=ax, label="CV (m/s)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def windows(path: Path, per_case: dict, title: str) -> None:
    """``per_case``: case → {"evaluations": [(t_S2, spiral)], "ours": (lo, hi) | None,
    "paper": (lo, hi)}: every t_S2 tried (filled: spiral), our window and the paper's."""
    fig, ax = plt.subplots(figsize=(7, 0.8 + 0.7 * len(per_case)), dpi=120)
    ours_labelled = False
    for k, (case, d) in enumerate(per_case.items()):
        y = len(per_case) - 1 - k
        lo, hi = d["paper"]
        ax.plot([lo, hi], [y + 0.18] * 2, color="grey", lw=6, solid_capstyle="butt",
                label="paper" if k == 0 else None)
        if d["ours"] is not None:
            ax.plot(d["ours"], [y - 0.05] * 2, color=CASE_COLOURS.get(case, "k"), lw=6,
                    marker="s", ms=6, solid_capstyle="butt", label=None if ours_labelled else "ours")
            ours_labelled = True
        for t, ok in d["evaluations"]:
            ax.plot(t, y - 0.25, "o", ms=4, color=CASE_COLOURS.get(case, "k"),
                    mfc=CASE_COLOURS.get(case, "k") if ok else "white")
    ax.set_yticks(range(len(per_case)), list(per_case)[::-1])
    ax.set_xlabel("t_S2 (ms)   (dots: runs; filled: spiral by the stated criterion)")
    ax.set_ylabel("case")
    ax.set_title(title, fontsize=9)
    ax.legend(loc="upper left", fontsize=7)
    ax.set_ylim(-0.6, len(per_case) - 0.4)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def montage(path: Path, rows: list[tuple[str, list[tuple[Path | None, str]]]], title: str) -> None:
    """A grid of existing PNG frames: ``rows`` of (row label, [(png or None, column label)])."""
    ncol = max((len(r[1]) for r in rows), default=1)
    fig, axes = plt.subplots(len(rows), ncol, figsize=(2.6 * ncol, 2.4 * len(rows)), dpi=110,
                             squeeze=False)
    for i, (label, cells) in enumerate(rows):
        for j in range(ncol):
            ax = axes[i, j]
            ax.axis("off")
            if j >= len(cells):
                continue
            png, col = cells[j]
            if png is not None and Path(png).exists():
                ax.imshow(plt.imread(png))
            else:
                ax.text(0.5, 0.5, "no frame", ha="center", transform=ax.transAxes)
            ax.set_title(f"{label}: {col}", fontsize=7)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def tip_panels(path: Path, panels: list[tuple[str, list[tuple[str, list, str]]]], size,
               title: str, frame: str = "reference") -> None:
    """One panel per entry (title, [(label, trajectories, colour)]): each trajectory (with
    ``t``, ``X``, ``x``) drawn as a line, a dot where it starts, a square where it ends."""
    lx, ly = size
    ncol = min(len(panels), 2) or 1
    nrow = int(np.ceil(len(panels) / ncol)) or 1
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 4.0 * nrow), dpi=110, squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for ax, (ptitle, series) in zip(axes.flat, panels):
        ax.axis("on")
        ax.set_aspect("equal")
        ax.plot([0, lx, lx, 0, 0], [0, 0, ly, ly, 0], color="grey", lw=0.8)
        for label, tracks, colour in series:
            first = True
            for tr in tracks:
                p = np.asarray(tr.X if frame == "reference" else tr.x)
                if len(p) < 2:
                    continue
                ax.plot(p[:, 0], p[:, 1], color=colour, lw=0.9, label=label if first else None)
                ax.plot(*p[0], "o", color=colour, ms=3)
                ax.plot(*p[-1], "s", color=colour, ms=3)
                first = False
        ax.set_title(ptitle, fontsize=8)
        ax.set_xlabel(("X" if frame == "reference" else "x") + " (cm)", fontsize=8)
        ax.set_ylabel(("Y" if frame == "reference" else "y") + " (cm)", fontsize=8)
        pad = 0.03 * max(lx, ly)
        ax.set_xlim(-pad, lx + pad)
        ax.set_ylim(-pad, ly + pad)
        if any(len(s[1]) for s in series):
            ax.legend(fontsize=6, loc="upper right")
    fig.suptitle(title + f" ({frame} frame; ● start, ■ end)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def isochrone_panels(path: Path, panels: list[tuple[str, np.ndarray, np.ndarray, np.ndarray]],
                     step_ms: float, title: str, t_end: float | None = None) -> None:
    """Activation isochrones on the deformed slab, one panel per (title, x, cells, t);
    nodes not activated (NaN) grey, a legend saying they were not by ``t_end`` (ms)."""
    from mefx.io.figures import colour_levels, fill_not_activated, legend_not_activated

    fig, axes = plt.subplots(1, len(panels), figsize=(3.3 * len(panels), 3.8), dpi=110,
                             squeeze=False, layout="constrained")
    finite = np.concatenate([t[np.isfinite(t)] for _, _, _, t in panels] or [np.zeros(0)])
    levels, _ = colour_levels(finite, step_ms)         # the times shown, not from 0
    hi = float(levels[-1])
    for ax, (ptitle, x, cells, t) in zip(axes[0], panels):
        tri = mtri.Triangulation(x[:, 0], x[:, 1], cells)
        ok = np.isfinite(t)
        gaps = ~np.all(ok[cells], axis=1)
        fill_not_activated(ax, tri.x, tri.y, tri.triangles[gaps])
        tri.set_mask(gaps)
        if ok.any() and len(levels) > 1:
            cs = ax.tricontourf(tri, np.where(ok, t, hi), levels=levels, cmap="viridis")
            ax.tricontour(tri, np.where(ok, t, hi), levels=levels, colors="k", linewidths=0.4)
        ax.set_aspect("equal")
        ax.set_title(ptitle, fontsize=7)
        ax.set_xlabel("x (cm)", fontsize=7)
        ax.set_ylabel("y (cm)", fontsize=7)
        ax.tick_params(labelsize=6)
    if len(levels) > 1 and finite.size:
        fig.colorbar(cs, ax=list(axes[0]), label="activation time (ms)", shrink=0.8)
    if any(np.isnan(t).any() for _, _, _, t in panels):
        legend_not_activated(fig, t_end, "the run ended")
    fig.suptitle(title, fontsize=9)
    fig.savefig(path)
    plt.close(fig)
    return fig


def _series_label(r: dict) -> str:
    extra = [w for w, on in (("lumped", r["mass"] == "lumped"),
                             ("I_ion at quadrature", r["ionic_current"] == "quadrature")) if on]
    return f"Δt {r['dt_ms']:g} ms" + (f", {', '.join(extra)}" if extra else "")


def niederer_p8(path: Path, runs: list[dict], published: tuple[float, float]) -> None:
    """P8 activation against Δx, one line per (Δt, mass, current), the published band."""
    fig, ax = plt.subplots(figsize=(6.4, 4.4), dpi=120)
    ax.axhspan(*published, color="0.85", label="published, 11 codes (Δx 0.1, Δt 0.005)")
    groups: dict[str, list] = {}
    for r in runs:
        if r["activation_ms"]["P8"] is not None:
            groups.setdefault(_series_label(r), []).append((r["dx_mm"], r["activation_ms"]["P8"]))
    for label, pts in sorted(groups.items()):
        pts.sort()
        dashed = "lumped" in label or "quadrature" in label
        ax.plot(*zip(*pts), "s--" if dashed else "o-", label=label, ms=5)
    ax.set_xlabel("Δx (mm)")
    ax.set_ylabel("P8 activation (ms)")
    ax.set_xlim(0, None)
    ax.legend(fontsize=7)
    ax.set_title("Niederer 2011: time of last activation", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def niederer_diagonal(path: Path, runs: list[dict], distance_mm: np.ndarray) -> None:
    """Activation along P1–P8 for each run given."""
    fig, ax = plt.subplots(figsize=(6.4, 4.4), dpi=120)
    for r in sorted(runs, key=lambda r: (-r["dx_mm"], -r["dt_ms"])):
        t = np.array([np.nan if v is None else v for v in r["diagonal_ms"]])
        ax.plot(distance_mm, t, lw=1.2, label=f"Δx {r['dx_mm']:g} mm, " + _series_label(r))
    ax.set_xlabel("distance from P1 along P1–P8 (mm)")
    ax.set_ylabel("activation (ms)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def niederer_faces(path: Path, x_mm: np.ndarray, t_ms: np.ndarray, sides_mm, label: str) -> None:
    """Activation on the faces z = 0 and z = top of the block, isochrones every 5 ms."""
    fig, axes = plt.subplots(2, 1, figsize=(7, 5.2), dpi=120, sharex=True)
    from mefx.io.figures import colour_levels

    levels, _ = colour_levels(t_ms, 5.0)
    for ax, z in zip(axes, (0.0, sides_mm[2])):
        on = np.isclose(x_mm[:, 2], z)
        tri = mtri.Triangulation(x_mm[on, 0], x_mm[on, 1])
        cs = ax.tricontourf(tri, np.nan_to_num(t_ms[on], nan=np.nanmax(t_ms)), levels=levels,
                            cmap="viridis")
        ax.tricontour(tri, np.nan_to_num(t_ms[on], nan=np.nanmax(t_ms)), levels=levels,
                      colors="k", linewidths=0.4)
        ax.set_aspect("equal")
        ax.set_ylabel("y (mm)")
        ax.set_title(f"z = {z:g} mm", fontsize=8)
    axes[-1].set_xlabel("x (mm)")
    fig.colorbar(cs, ax=axes, label="activation (ms)")
    fig.suptitle(f"Niederer 2011, {label}", fontsize=9)
    fig.savefig(path)
    plt.close(fig)


LAND_TITLES = {"problem1": "Problem 1: the beam", "problem2": "Problem 2: passive inflation",
               "problem3": "Problem 3: active contraction"}
LAND_SERIES = {"z_mm": "z of the point (10, 0.5, 1) mm", "apex_endo_z_mm": "endocardial apex",
               "apex_epi_z_mm": "epicardial apex"}


def _count(n: float) -> str:
    """A count as a short tick label: 611, 3.3k, 29k, 1.2M."""
    for scale, suffix in ((1e6, "M"), (1e3, "k")):
        if n >= scale:
            v = n / scale
            return f"{v:.2g}{suffix}" if v < 10 else f"{v:.0f}{suffix}"
    return f"{n:.0f}"


def thin_tick_labels(fig, axis, pad_px: float = 4.0) -> int:
    """Hide tick labels of ``axis`` (an Axis) that would overlap the one kept before them
    (drawn extents, ``pad_px`` apart); returns how many were hidden."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    kept, hidden = None, 0
    horizontal = axis.axis_name == "x"
    labels = [t for t in axis.get_ticklabels() if t.get_visible() and t.get_text()]
    for label in sorted(labels, key=lambda t: t.get_window_extent(renderer).x0 if horizontal
                        else t.get_window_extent(renderer).y0):
        box = label.get_window_extent(renderer)
        if kept is not None and (box.x0 < kept.x1 + pad_px if horizontal
                                 else box.y0 < kept.y1 + pad_px):
            label.set_visible(False)
            hidden += 1
        else:
            kept = box
    return hidden


def land_convergence(path: Path, runs: list[dict], published: dict):
    """Each reported z against the dofs, one panel per problem, the published value dashed.
    The dofs axis is logarithmic with a tick at each run's dofs (3.3k, 29k), labels that
    would overlap left out."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullFormatter

    problems = sorted({r["problem"] for r in runs})
    fig, axes = plt.subplots(1, len(problems), figsize=(4.4 * len(problems), 3.8), dpi=120,
                             squeeze=False, layout="constrained")
    for ax, problem in zip(axes[0], problems):
        series = sorted((r for r in runs if r["problem"] == problem), key=lambda r: r["dofs"])
        dofs = [r["dofs"] for r in series]
        for k in (k for k in series[0] if k.startswith(problem + ".")):
            name = k.split(".", 1)[1]
            line, = ax.semilogx(dofs, [r[k] for r in series], "o-",
                                label=LAND_SERIES.get(name, name.replace("_", " ")))
            if k in published:
                ax.axhline(published[k][0], ls="--", color=line.get_color(), lw=0.8,
                           label=f"published {published[k][0]:g}".replace("-", "−"))
        ax.xaxis.set_major_locator(FixedLocator(sorted(set(dofs))))
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: _count(v)))
        ax.xaxis.set_minor_formatter(NullFormatter())
        if len(set(dofs)) == 1:
            ax.set_xlim(dofs[0] / 1.5, dofs[0] * 1.5)
        else:
            ax.set_xlim(min(dofs) / 1.25, max(dofs) * 1.25)
        ax.tick_params(axis="x", labelsize=8)
        ax.set_xlabel("degrees of freedom (log scale)")
        ax.set_ylabel("z (mm)")
        ax.set_title(LAND_TITLES.get(problem, problem), fontsize=9)
        ax.legend(fontsize=7)
    for ax in axes[0]:
        thin_tick_labels(fig, ax.xaxis)
        thin_tick_labels(fig, ax.yaxis)
    fig.savefig(path)
    plt.close(fig)
    return fig


def _region(polygons, **kwargs):
    """Polygons that tile a region as one patch (one path of many closed pieces, all turned
    counter-clockwise): filled once, so a translucent fill shows no seams where they meet."""
    from matplotlib.patches import PathPatch
    from matplotlib.path import Path as MPath

    verts, codes = [], []
    for p in polygons:
        x, y = p[:, 0], p[:, 1]
        if np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)) < 0:
            p = p[::-1]                       # all counter-clockwise: coverage adds up
        verts += [*p, p[0]]
        codes += [MPath.MOVETO] + [MPath.LINETO] * (len(p) - 1) + [MPath.CLOSEPOLY]
    return PathPatch(MPath(np.asarray(verts).reshape(-1, 2), codes), **kwargs)


def land_cut(path: Path, X: np.ndarray, x: np.ndarray, cells: np.ndarray, title: str,
             axis: int = 1, offset: float = 0.0):
    """The section of a 3D mesh of tetrahedra by the plane X[axis] = ``offset`` (mm), drawn
    before (grey) and after (blue): the cut cells filled (one patch each), the boundary's
    cut (the walls' outline) as lines. ``X``, ``x``: the nodes' reference and deformed positions; the
    deformed section is the same material section moved (x = X + u, exact for P1 u),
    projected on the plane's two axes."""
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D

    from mefx.io.figures import boundary_triangles, plane_section

    dims = [k for k in range(3) if k != axis]
    inside = plane_section(X, cells, axis, offset)
    outline = plane_section(X, boundary_triangles(cells), axis, offset)
    both = np.concatenate([X, x])[:, dims]
    span = np.ptp(both, axis=0)
    fig, ax = plt.subplots(figsize=(6.0, float(np.clip(1.6 + 4.4 * span[1] / span[0], 3.0, 7.5))),
                           dpi=120, layout="constrained")
    for where, colour, alpha in ((X, "0.6", 0.35), (x, "tab:blue", 0.3)):
        ax.add_patch(_region(inside.polygons(where, dims), facecolor=colour, edgecolor="none",
                             alpha=alpha))
        ax.add_collection(LineCollection(outline.polygons(where, dims), colors=colour, lw=1.2))
    ax.autoscale_view()
    ax.set_aspect("equal")
    names = "xyz"
    ax.set_xlabel(f"{names[dims[0]]} (mm)")
    ax.set_ylabel(f"{names[dims[1]]} (mm)")
    ax.set_title(f"{title}\n(section {names[axis]} = {offset:g} mm)", fontsize=9)
    ax.legend(handles=[Line2D([], [], color="0.6", lw=4, alpha=0.6, label="reference"),
                       Line2D([], [], color="tab:blue", lw=4, alpha=0.6, label="deformed")],
              fontsize=8, loc="best")
    fig.savefig(path)
    plt.close(fig)
    return fig


def calibration(path: Path, evaluations: dict, target: float, scale: float | None) -> None:
    """CV of case A against the stress scale s: every bisection evaluation, the target."""
    pts = sorted((s, cv) for s, cv in evaluations.items() if cv is not None)
    fig, ax = plt.subplots(figsize=(5, 3.4), dpi=120)
    ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", ms=4, label="case A, cv-static")
    ax.axhline(target, ls="--", color="k", lw=0.8, label=f"paper {target:g} m/s")
    if scale is not None:
        ax.axvline(scale, ls=":", color="C3", label=f"s = {scale:.4g}")
    ax.set_xlabel("stress scale s (nondimensional; D1 → s D1, D2 → s² D2)")
    ax.set_ylabel("planar CV (m/s)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
