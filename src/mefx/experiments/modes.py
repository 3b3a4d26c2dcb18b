"""How big the reproductions are: the paper's sizes (``FULL``) or a quick pass (``QUICK``)
that runs every step of every experiment on a coarser mesh with shorter runs."""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

D1_GRID = (-1.5e-4, -1.25e-4, -1.0e-4, -0.75e-4, -0.5e-4, -0.25e-4, 0.0)
GS_GRID = (0.0, 0.05, 0.1, 0.125, 0.15, 0.2, 0.25)
"""The (D1, G_s) grid of the CV sweep: SPEC §3's ranges, with the paper's case values
(−0.75e−4, 0.125) and the boundaries of its claims (−1e−4, 0.15) on it."""


@dataclass(frozen=True)
class Mode:
    """Sizes of every experiment.

    ``n``: squares per side of the 6.2 cm slab (paper 100, h = 0.062 cm); ``dt`` ms.
    ``window``: the vulnerable-window search scans t_S2 = start, start + step, … ≤ stop
    and bisects each change to ``resolution`` ms (from 20 ms: with SAC the AP is short
    enough for a window well before the paper's 133 ms). ``spiral_ms``: how long the spiral
    runs last (paper 4 s); ``chirality_ms`` the same for the chirality study;
    ``point_ms`` / ``corners_ms``: the point-stimulation and corner runs.
    ``spiral_s2_ms``: t_S2 of the spiral runs (on the unloaded slab; inside its window,
    the tip forms before t2 = 250 ms).
    ``tips_every``: steps between tip samples. ``frames_after_s2``: frames of each
    window run, ms after S2. ``readings``: keys (:attr:`~mefx.experiments.build.Reading.key`)
    of the readings the ambiguities study runs; None: all twelve. ``stress_scales``: the
    factors s of its stress-scale sensitivity (σ → sσ in D under the default reading)."""

    name: str
    n: int
    dt: float = 0.1
    d1_grid: tuple[float, ...] = D1_GRID
    gs_grid: tuple[float, ...] = GS_GRID
    window: tuple[float, float, float] = (20.0, 300.0, 10.0)
    resolution: float = 1.0
    window_delay_ms: float = 100.0
    spiral_ms: float = 4000.0
    chirality_ms: float = 4000.0
    point_ms: float = 200.0
    corners_ms: float = 200.0
    spiral_s2_ms: float = 200.0
    tips_every: int = 10
    frames_after_s2: tuple[float, ...] = (20.0, 50.0, 100.0)
    readings: tuple[str, ...] | None = None
    stress_scales: tuple[float, ...] = (1.0, 0.5, 1 / 3, 0.25)

    @property
    def quick(self) -> bool:
        return self.name != "full"

    @property
    def h_cm(self) -> float:
        return 6.2 / self.n

    def with_(self, **changes) -> "Mode":
        return replace(self, **changes)

    def as_dict(self) -> dict:
        return asdict(self) | {"quick": self.quick, "h_cm": self.h_cm}


FULL = Mode("full", n=100)
QUICK = Mode("quick", n=50, gs_grid=(0.0, 0.05, 0.1, 0.125, 0.15, 0.25),
             window=(20.0, 272.0, 36.0), resolution=18.0, spiral_ms=450.0, chirality_ms=450.0,
             point_ms=100.0, corners_ms=120.0, tips_every=20, frames_after_s2=(50.0, 100.0))
"""Half the paper's resolution (h = 0.124 cm: the unloaded CV is 0.40 m/s against 0.45 at
100², SPEC §10), short runs (spirals for 200 ms after the load starts), a 7 × 6 CV grid,
windows found to ±18 ms: every step of the pipeline; ``all`` takes about 2.5 minutes on
2 cores (measured: 159 s; 24² took 123 s, since start-up, JIT and table builds dominate)."""
