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
