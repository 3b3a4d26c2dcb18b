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


def potential(path: Path, coords, cells, u, t: float) -> None:
    fig, ax = _axes(f"u at t = {t:.1f} ms")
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
    if not ok.any():
        ax.text(0.5, 0.5, "no activation", transform=ax.transAxes, ha="center")
    else:
        t = np.where(ok, times, np.nanmax(times) + step_ms)
        mask = ~np.all(ok[tri.triangles], axis=1)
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
            if sim.gatherer.is_root:
                self.folder.mkdir(parents=True, exist_ok=True)
                name = f"u_{sim.t:08.1f}ms.png"
                potential(self.folder / name, sim.gatherer.coords, sim.gatherer.cells, u, sim.t)
                self.written.append(name)

    def after_step(self, sim):
        self._maybe(sim)

    def finish(self, sim):
        return {"snapshots": [f"{self.folder.name}/{n}" for n in self.written]}
