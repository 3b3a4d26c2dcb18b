"""Figures a person would rather look at than read: u snapshots, isochrones, AP traces."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.tri as mtri  # noqa: E402
import numpy as np  # noqa: E402


def _triangulation(coords, cells):
    return mtri.Triangulation(coords[:, 0], coords[:, 1], cells)


def _axes(title):
    fig, ax = plt.subplots(figsize=(5.2, 4.4), dpi=120)
    ax.set_aspect("equal")
    ax.set_xlabel("X (cm)")
    ax.set_ylabel("Y (cm)")
    ax.set_title(title)
    return fig, ax


def potential(path: Path, coords, cells, u, t: float, deformed: bool = False) -> None:
    fig, ax = _axes(f"u at t = {t:.1f} ms" + (" (deformed slab)" if deformed else ""))
    if deformed:
        ax.set_xlabel("x (cm)")
        ax.set_ylabel("y (cm)")
    im = ax.tripcolor(_triangulation(coords, cells), u, shading="gouraud", cmap="inferno",
                      vmin=0.0, vmax=1.0)
    fig.colorbar(im, ax=ax, label="u (nondimensional)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def isochrones(path: Path, coords, cells, times, step_ms: float = 10.0, title="Activation time") -> None:
    tri = _triangulation(coords, cells)
    fig, ax = _axes(f"{title} (isochrones every {step_ms:g} ms)")
    ok = ~np.isnan(times)
    mask = ~np.all(ok[tri.triangles], axis=1)
    if mask.all():
        message = "no activation" if not ok.any() else "no triangle fully activated"
        ax.text(0.5, 0.5, message, transform=ax.transAxes, ha="center")
    else:
        t = np.where(ok, times, np.nanmax(times) + step_ms)
        tri.set_mask(mask)
        levels = np.arange(np.floor(np.nanmin(times)), np.nanmax(times) + step_ms, step_ms)
        cs = ax.tricontourf(tri, t, levels=max(len(levels), 2) * 2, cmap="viridis")
        if len(levels) > 1:
            ax.tricontour(tri, t, levels=levels, colors="k", linewidths=0.5)
        fig.colorbar(cs, ax=ax, label="activation time (ms)")
        if mask.any():
            ax.text(0.01, 0.01, "white: not activated", transform=ax.transAxes, fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def trace(path: Path, t, u, threshold: float | None = None, title="u at the probe") -> None:
    fig, ax = plt.subplots(figsize=(6, 3), dpi=120)
    ax.plot(t, u, lw=1.2)
    if threshold is not None:
        ax.axhline(threshold, color="grey", ls="--", lw=0.8, label=f"APD threshold u = {threshold:g}")
        ax.legend(loc="upper right", fontsize=8)
    ax.set_xlabel("t (ms)")
    ax.set_ylabel("u")
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


class Snapshots:
    """Observer: PNG of u at the given times (nearest step), written on rank 0."""

    category = "output"

    def __init__(self, folder: Path, times):
        self.folder, self.times = Path(folder), sorted(float(t) for t in times)
        self.written: list[str] = []

    def start(self, sim):
        self._steps = {int(round(t / sim.dt)): t for t in self.times}
        self._maybe(sim)

    def _maybe(self, sim):
        if sim.n in self._steps:
            u = sim.gatherer.gather(sim.u.x.array)
            coords = sim.deformed_coords()          # the reference slab without mechanics
            if sim.gatherer.is_root:
                self.folder.mkdir(parents=True, exist_ok=True)
                name = f"u_{sim.t:08.1f}ms.png"
                potential(self.folder / name, coords, sim.gatherer.cells, u, sim.t,
                          deformed=sim.feedback is not None)
                self.written.append(name)

    def after_step(self, sim):
        self._maybe(sim)

    def state(self) -> dict:
        return {"written": list(self.written)}

    def restore(self, state: dict) -> None:
        self.written = list(state["written"])

    def finish(self, sim):
        return {"snapshots": [f"{self.folder.name}/{n}" for n in self.written]}


def mechanical_state(path: Path, coords, cells, displacement, panels: dict, title: str) -> None:
    """Panels of P1 fields drawn on the deformed slab x = X + φ (``panels``: label → values)."""
    x = coords + displacement
    tri = mtri.Triangulation(x[:, 0], x[:, 1], cells)
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.9), dpi=110,
                             squeeze=False)
    for ax, (label, values) in zip(axes[0], panels.items()):
        lo, hi = np.percentile(values, [1, 99])
        im = ax.tripcolor(tri, values, shading="gouraud", cmap="viridis", vmin=lo, vmax=hi)
        ax.plot(*_outline(coords).T, color="grey", lw=0.8, ls="--")
        ax.set_aspect("equal")
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("x (cm)")
        fig.colorbar(im, ax=ax, shrink=0.8, extend="both")
    axes[0, 0].set_ylabel("y (cm)")
    fig.suptitle(f"{title} (deformed slab; dashed: reference; colour range 1st–99th percentile)",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _outline(coords):
    (x0, y0), (x1, y1) = coords.min(axis=0), coords.max(axis=0)
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]])


def tip_trajectories(tracks, path: Path, size, frame: str = "reference",
                     min_points: int = 2, title: str = "Spiral tip trajectories") -> None:
    """Each trajectory (objects with ``t``, ``X`` reference, ``x`` deformed, ``tip_id``)
    as a line coloured by time, over the outline of the reference slab of ``size`` (Lx, Ly);
    a dot marks where each starts."""
    from matplotlib.collections import LineCollection

    lx, ly = size
    tracks = [tr for tr in tracks if len(tr.t) >= min_points]
    fig, ax = _axes(title + (" (deformed)" if frame == "deformed" else ""))
    ax.plot([0, lx, lx, 0, 0], [0, 0, ly, ly, 0], color="k", lw=1.0)
    if not tracks:
        ax.text(0.5, 0.5, "no tips", transform=ax.transAxes, ha="center")
    else:
        t_all = np.concatenate([tr.t for tr in tracks])
        norm = plt.Normalize(float(t_all.min()), float(max(t_all.max(), t_all.min() + 1e-9)))
        for tr in tracks:
            p = np.asarray(tr.X if frame == "reference" else tr.x)
            seg = np.stack([p[:-1], p[1:]], axis=1)
            lc = LineCollection(seg, cmap="viridis", norm=norm, linewidths=1.2)
            lc.set_array(0.5 * (tr.t[:-1] + tr.t[1:]))
            ax.add_collection(lc)
            ax.plot(p[0, 0], p[0, 1], "o", ms=3, color=plt.cm.viridis(norm(tr.t[0])))
        fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap="viridis"), ax=ax, label="t (ms)")
    pad = 0.03 * max(lx, ly)
    ax.set_xlim(-pad, lx + pad)
    ax.set_ylim(-pad, ly + pad)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _face_panels(coords: np.ndarray) -> list[tuple[str, np.ndarray, tuple[int, int]]]:
    """The outer faces of a 3D mesh's bounding box that hold nodes: the top (z max), the
    front (y min) and the side (x max), as (label, node mask, the two axes drawn)."""
    lo, hi = coords.min(axis=0), coords.max(axis=0)
    tol = 1e-6 * max(float((hi - lo).max()), 1e-300)
    shown = np.round(lo, 9) + 0.0, np.round(hi, 9) + 0.0
    panels = [(f"top, z = {shown[1][2]:.3g} cm", np.abs(coords[:, 2] - hi[2]) < tol, (0, 1)),
              (f"front, y = {shown[0][1]:.3g} cm", np.abs(coords[:, 1] - lo[1]) < tol, (0, 2)),
              (f"side, x = {shown[1][0]:.3g} cm", np.abs(coords[:, 0] - hi[0]) < tol, (1, 2))]
    return [p for p in panels if p[1].sum() >= 3]


def surfaces(path: Path, coords: np.ndarray, values: np.ndarray, title: str,
             label: str = "activation time (ms)", positions: np.ndarray | None = None,
             step_ms: float | None = 10.0, cmap: str = "viridis") -> None:
    """A field of a 3D run on the outer faces of its box, each face flattened (the nodes'
    reference positions pick the faces; ``positions``, e.g. the deformed ones, place them).
    Faces of a thin slab are drawn to scale, so the thin ones are strips under the top."""
    panels = _face_panels(coords)
    where = coords if positions is None else positions
    ok = ~np.isnan(values)
    finite = values[ok]
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    levels = (np.arange(np.floor(lo / step_ms) * step_ms, hi + step_ms, step_ms)
              if step_ms and hi > lo else np.linspace(lo, hi + 1e-12, 11))
    spans = [np.ptp(where[mask][:, list(ax)], axis=0) for _, mask, ax in panels]
    heights = [max(float(s[1]), 1e-3 * float(s[0])) for s in spans]
    fig = plt.figure(figsize=(6.0, 2.0 + 5.0 * sum(heights) / max(float(spans[0][0]), 1e-300)),
                     dpi=120)
    grid = fig.add_gridspec(len(panels), 2, width_ratios=[40, 1], height_ratios=heights,
                            hspace=0.9)
    artist = None
    for k, (name, mask, (i, j)) in enumerate(panels):
        ax = fig.add_subplot(grid[k, 0])
        xy = where[mask][:, [i, j]]
        v = values[mask]
        keep = ~np.isnan(v)
        ax.set_aspect("equal")
        ax.set_title(name, fontsize=8, loc="left")
        ax.set_xlabel(f"{'XYZ'[i] if positions is None else 'xyz'[i]} (cm)", fontsize=8)
        ax.set_ylabel(f"{'XYZ'[j] if positions is None else 'xyz'[j]} (cm)", fontsize=8)
        ax.tick_params(labelsize=7)
        if keep.sum() >= 3:
            tri = mtri.Triangulation(xy[keep, 0], xy[keep, 1])
            artist = ax.tricontourf(tri, v[keep], levels=levels, cmap=cmap)
    if artist is not None:
        fig.colorbar(artist, cax=fig.add_subplot(grid[:, 1]), label=label)
    fig.suptitle(title, fontsize=10)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)


def filaments(path: Path, series: dict, frames: list[dict], lo, hi) -> None:
    """Scroll filaments over a run: their number and total length against time, and the
    centroid of each one sampled, projected on the x–y plane and coloured by time."""
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10.0, 4.0), dpi=120)
    t = np.asarray(series["t"])
    a1.step(t, series["length_cm"], where="post", color="C0", label="total length (cm)")
    a1.set_xlabel("t (ms)")
    a1.set_ylabel("total filament length (cm)")
    twin = a1.twinx()
    twin.step(t, series["filaments"], where="post", color="C1", label="filaments")
    twin.set_ylabel("filaments")
    a1.set_title("Filaments over time")
    pts = [(fr["t"], *c[:2]) for fr in frames for c in fr["centroid_cm"]]
    a2.set_aspect("equal")
    a2.set_xlim(lo[0], hi[0])
    a2.set_ylim(lo[1], hi[1])
    a2.set_xlabel("X (cm)")
    a2.set_ylabel("Y (cm)")
    a2.set_title("Filament centroids (x–y)")
    if pts:
        p = np.asarray(pts)
        sc = a2.scatter(p[:, 1], p[:, 2], c=p[:, 0], s=6, cmap="viridis")
        fig.colorbar(sc, ax=a2, label="t (ms)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
