"""Activation, repolarisation and action potential duration per node, for any run.

Per node, for its first action potential from ``t_from`` on (times linearly interpolated
between the two time levels that bracket each crossing, as :mod:`mefx.analysis.activation`
and :mod:`mefx.analysis.apd` do):

- activation: the upward crossing of the activation threshold;
- repolarisation (90 %): the downward crossing of V_rest + 0.1 (V_peak − V_rest), V_peak the
  largest potential since activation and V_rest the cell model's resting potential;
- APD90 = repolarisation − activation;
- APD at a fixed threshold: from the upward to the downward crossing of ``apd_threshold``
  (the probe's APD of :class:`mefx.analysis.apd.ProbeTrace`, at every node).

A node that never activates, or has not repolarised by the end, has NaN.
"""

from __future__ import annotations

from pathlib import Path

import numba
import numpy as np

from mefx.analysis.base import Outputs, RunFolder

MAPS = ("activation_ms", "repolarisation_ms", "apd90_ms", "apd_ms")


@numba.njit(cache=True, nogil=True)
def _advance(u_old, u_new, t_old, dt, act, rest, thr, stage, peak, t_act, t_rep, t_up, t_down):
    for i in range(u_new.shape[0]):
        a, b = u_old[i], u_new[i]
        if np.isnan(t_up[i]) and a < thr <= b:
            t_up[i] = t_old + dt * (thr - a) / (b - a)
        elif not np.isnan(t_up[i]) and np.isnan(t_down[i]) and a >= thr > b:
            t_down[i] = t_old + dt * (thr - a) / (b - a)
        if stage[i] == 0:
            if a < act <= b:
                t_act[i] = t_old + dt * (act - a) / (b - a)
                stage[i] = 1
                peak[i] = b
        elif stage[i] == 1:
            if b > peak[i]:
                peak[i] = b
            level = rest + 0.1 * (peak[i] - rest)
            if a >= level > b:
                t_rep[i] = t_old + dt * (level - a) / (b - a)
                stage[i] = 2


class RepolarisationMaps(Outputs):
    """Observer: the maps of the module docstring (local nodal arrays during the run;
    ``maps``, global on rank 0, after it)."""

    category = "analysis"

    def __init__(self, activation_threshold: float, apd_threshold: float, rest: float,
                 t_from: float = 0.0):
        self.act, self.thr, self.rest, self.t_from = activation_threshold, apd_threshold, rest, t_from
        self.maps: dict[str, np.ndarray] | None = None

    def start(self, sim):
        n = len(sim.u.x.array)
        self._V = sim.V
        self._stage = np.zeros(n, dtype=np.int8)
        self._peak = np.full(n, -np.inf)
        self._t = {k: np.full(n, np.nan) for k in ("act", "rep", "up", "down")}
        self._u_old = sim.u.x.array.copy()

    def after_step(self, sim):
        u = sim.u.x.array
        if sim.t - sim.dt >= self.t_from - 1e-12:
            t = self._t
            _advance(self._u_old, u, sim.t - sim.dt, sim.dt, self.act, self.rest, self.thr,
                     self._stage, self._peak, t["act"], t["rep"], t["up"], t["down"])
        self._u_old[:] = u

    def checkpoint_state(self) -> dict:
        """Each node's stage, peak, crossing times and last u, as fields
        (:mod:`mefx.io.checkpoint`)."""
        from mefx.io.checkpoint import Nodal

        V = self._V
        return {"stage": Nodal(V, self._stage), "peak": Nodal(V, self._peak),
                "t": {k: Nodal(V, v) for k, v in self._t.items()}, "u_old": Nodal(V, self._u_old)}

    def restore_state(self, state: dict) -> None:
        self._stage[:], self._peak[:], self._u_old[:] = state["stage"], state["peak"], state["u_old"]
        for k, v in state["t"].items():
            self._t[k][:] = v

    def local(self) -> dict[str, np.ndarray]:
        t = self._t
        return {"activation_ms": t["act"], "repolarisation_ms": t["rep"],
                "apd90_ms": t["rep"] - t["act"], "apd_ms": t["down"] - t["up"]}

    def finish(self, sim):
        g = sim.gatherer
        self._functions = []
        for name, values in self.local().items():
            f = sim._function(name, 0.0)
            f.x.array[:] = values
            f.x.scatter_forward()
            self._functions.append(f)
        maps = {name: g.gather(values) for name, values in self.local().items()}
        self.maps = maps if g.is_root else None
        self._cells, self._coords = g.cells, g.coords
        self._mesh_dim = sim.mesh.geometry.dim
        self._t_end = sim.t
        if not g.is_root:
            return {}
        out = {}
        for name, m in maps.items():
            ok = ~np.isnan(m)
            out[name.removesuffix("_ms")] = {
                "fraction": float(ok.mean()),
                "min_ms": float(m[ok].min()) if ok.any() else None,
                "max_ms": float(m[ok].max()) if ok.any() else None,
                "mean_ms": float(m[ok].mean()) if ok.any() else None}
        return {"maps": out | {"activation_threshold": self.act, "apd_threshold": self.thr,
                               "rest": self.rest}}

    def write_fields(self, folder: Path) -> None:
        """maps.bp (VTX, one frame, for ParaView). Collective."""
        from mefx.io.fields import write_static

        write_static(folder / "maps.bp", self._functions)

    def write_outputs(self, run: RunFolder) -> None:
        """maps.npz and a figure of each map (rank 0)."""
        from mefx.io import figures

        folder = run.folder
        np.savez_compressed(folder / "maps.npz", coords=self._coords, cells=self._cells,
                            **self.maps)
        titles = {"repolarisation_ms": ("Repolarisation (90 %) time", "repolarisation time"),
                  "apd90_ms": ("APD90", "APD90")}
        for name, (title, label) in titles.items():
            path = folder / f"{name.removesuffix('_ms')}.png"
            values = self.maps[name]
            if self._mesh_dim == 2:
                figures.isochrones(path, self._coords, self._cells, values, _step(values), title,
                                   t_end=self._t_end, reason="not repolarised when the run ended",
                                   label=label)
            elif not np.all(np.isnan(values)):
                figures.surfaces(path, self._coords, values, title, label=f"{label} (ms)",
                                 step_ms=_step(values), cells=self._cells, t_end=self._t_end,
                                 reason="not repolarised when the run ended")


def _step(values) -> float:
    """A round spacing that gives about ten bands over the values' range."""
    ok = values[~np.isnan(values)]
    span = float(ok.max() - ok.min()) if ok.size else 0.0
    if not span > 0:
        return 1.0
    raw = span / 10.0
    base = 10.0 ** np.floor(np.log10(raw))
    return float(min((m * base for m in (1, 2, 5, 10) if m * base >= raw), default=raw))
