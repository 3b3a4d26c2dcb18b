"""Loadings of the slab as data (docs: model, §Loadings): which edges are held, which are
displaced or pulled, and the time law that scales the load.

A loading's boundary values at time t are ``amplitude × law.factor(t)`` times each
condition's direction, so the whole load path is one parameter s = law.factor(t) ∈ [0, 1]
(the coupled loop and the load-path table rely on that). Displacements are in units of the
edge length they act across (a fraction of L); tractions are nominal (dead) loads per unit
reference length, in stress units, along the outward reference normal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

EDGE_NAMES = ("left", "right", "bottom", "top")
LAWS = ("constant", "step", "sin2", "rise", "pulse")


@dataclass(frozen=True)
class TimeLaw:
    r"""Load factor s(t) ∈ [0, 1], with τ = t − t2 (``absolute=False``, default) or τ = t:

    - ``constant``: s = 1 for all t (the CV study's pre-stretched slab);
    - ``step``:     s = H(t − t2);
    - ``sin2``:     s = sin²(π τ / period) for t ≥ t2, 0 before;
    - ``rise``:     s = 1 − exp(−τ / tau) for t ≥ t2, 0 before;
    - ``pulse``:    s = sin²(π (t − t2) / period) for t2 ≤ t ≤ t2 + period, 0 elsewhere
                    (one smooth pulse of length ``period``: an impact, :mod:`mefx.impact`).

    The paper writes sin²(π t/400) with absolute t; the [choice] defaults to τ = t − t2
    so the load starts from zero.
    """

    kind: str = "constant"
    t2: float = 250.0
    period: float = 400.0
    tau: float = 5.0
    absolute: bool = False

    def __post_init__(self):
        if self.kind not in LAWS:
            raise ValueError(f"time law must be one of {LAWS}, got {self.kind!r}")
        if not (self.period > 0 and self.tau > 0):
            raise ValueError("time law period and tau must be > 0")

    @property
    def is_constant(self) -> bool:
        return self.kind == "constant"

    def factor(self, t: float) -> float:
        if self.kind == "constant":
            return 1.0
        if t < self.t2 or (self.kind == "pulse" and t > self.t2 + self.period):
            return 0.0
        tau = t if self.absolute else t - self.t2
        if self.kind == "step":
            return 1.0
        if self.kind == "sin2":
            return math.sin(math.pi * tau / self.period) ** 2
        if self.kind == "pulse":
            return math.sin(math.pi * (t - self.t2) / self.period) ** 2
        return 1.0 - math.exp(-tau / self.tau)


@dataclass(frozen=True)
class Displaced:
    """Edge ``edge`` moved by (x, y) × amplitude × s(t), x and y in units of L (a component
    given as None is left free)."""

    edge: str
    x: float | None = 0.0
    y: float | None = 0.0

    def __post_init__(self):
        _check_edge(self.edge)
        if self.x is None and self.y is None:
            raise ValueError(f"displaced edge {self.edge!r} prescribes no component")


@dataclass(frozen=True)
class Traction:
    """Nominal traction amplitude × s(t) × scale along the outward normal of ``edge``."""

    edge: str
    scale: float = 1.0

    def __post_init__(self):
        _check_edge(self.edge)


def _check_edge(edge: str) -> None:
    if edge not in EDGE_NAMES:
        raise ValueError(f"edge must be one of {EDGE_NAMES}, got {edge!r}")


@dataclass(frozen=True)
class Loading:
    """Clamped edges (φ = 0, both components; or ``edge.x`` / ``edge.y`` for one), displaced
    edges, pulled edges, an amplitude (fraction of L for displacements, stress units for
    tractions) and a time law."""

    name: str = "custom"
    clamped: tuple[str, ...] = ()
    displaced: tuple[Displaced, ...] = ()
    tractions: tuple[Traction, ...] = ()
    amplitude: float = 0.0
    law: TimeLaw = field(default_factory=TimeLaw)
    description: str = ""

    def __post_init__(self):
        for c in self.clamped:
            edge, _, comp = c.partition(".")
            _check_edge(edge)
            if comp not in ("", "x", "y"):
                raise ValueError(f"clamped entry {c!r}: component must be x or y")
        held = {d for e, d in self.dirichlet_components()}
        if len(held) == 0 and self.is_loaded:
            raise ValueError(f"loading {self.name!r} holds no edge: rigid motions are free")

    @property
    def is_loaded(self) -> bool:
        return bool(self.displaced or self.tractions) and self.amplitude != 0.0

    @property
    def kind(self) -> str:
        if self.tractions:
            return "traction"
        return "displacement" if self.displaced else "none"

    def dirichlet_components(self) -> tuple[tuple[str, int], ...]:
        """(edge, component) pairs held by a Dirichlet condition, clamped first."""
        out: list[tuple[str, int]] = []
        for c in self.clamped:
            edge, _, comp = c.partition(".")
            out += [(edge, i) for i in ((0, 1) if comp == "" else ("xy".index(comp),))]
        for d in self.displaced:
            out += [(d.edge, i) for i, v in enumerate((d.x, d.y)) if v is not None]
        if len(set(out)) != len(out):
            raise ValueError(f"loading {self.name!r} prescribes an edge component twice")
        return tuple(out)

    def boundary_values(self, s: float, size: tuple[float, float]) -> dict:
        """Dirichlet displacements {(edge, comp): value (cm)} and tractions {edge: t0} at
        load factor s."""
        disp = {key: 0.0 for key in self.dirichlet_components()}
        for d in self.displaced:
            for i, v in enumerate((d.x, d.y)):
                if v is not None:
                    disp[(d.edge, i)] = s * self.amplitude * v * size[i]
        trac = {t.edge: s * self.amplitude * t.scale for t in self.tractions}
        return {"displacement": disp, "traction": trac}

    def with_(self, **changes) -> "Loading":
        return replace(self, **changes)


T_MAX, T2, L_FRACTION = 9.0, 250.0, 0.1
_ON_FROM_T2 = TimeLaw("step", T2)
_SIN2 = TimeLaw("sin2", T2)
_RISE = TimeLaw("rise", T2)
_RIGHT_X = (Displaced("right", 1.0, 0.0),)
_SIDES = (Traction("left"), Traction("right"))

PRESETS: dict[str, Loading] = {
    load.name: load for load in (
        Loading("none", description="no mechanics: the reference slab"),
        Loading("cv-static", ("left",), _RIGHT_X, (), 0.2, TimeLaw("constant"),
                "CV study and S1-S2 table: left clamped, right edge at (0.2 L, 0) throughout"),
        Loading("static-displacement", ("left",), _RIGHT_X, (), L_FRACTION, _ON_FROM_T2,
                "left clamped, right edge at (0.1 L, 0) from t2 on"),
        Loading("dynamic-displacement", ("left",), _RIGHT_X, (), L_FRACTION, _SIN2,
                "left clamped, right edge at (0.1 L sin²(πτ/400), 0)"),
        Loading("static-traction", ("bottom",), (), _SIDES, T_MAX, _RISE,
                "bottom clamped, left and right pulled outward by t_max (1 − exp(−τ/5))"),
        Loading("dynamic-traction", ("bottom",), (), _SIDES, T_MAX, _SIN2,
                "bottom clamped, left and right pulled outward by t_max sin²(πτ/400)"),
        Loading("point-free", description="point-stimulation study: free edges, no load"),
        Loading("point-horizontal-displacement", ("left",), _RIGHT_X, (), 0.2, TimeLaw("constant"),
                "point study: left clamped, right edge at (0.2 L, 0)"),
        Loading("point-vertical-displacement", ("bottom",), (Displaced("top", 0.0, 1.0),), (),
                0.2, TimeLaw("constant"), "point study: bottom clamped, top edge at (0, 0.2 L)"),
        Loading("point-horizontal-traction", ("bottom",), (), _SIDES, T_MAX, TimeLaw("constant"),
                "point study: bottom clamped, left and right pulled outward by t_max"),
        Loading("point-vertical-traction", ("left",), (), (Traction("bottom"), Traction("top")),
                T_MAX, TimeLaw("constant"),
                "point study: left clamped, top and bottom pulled outward by t_max"),
        Loading("uniaxial", ("left.x", "bottom.y"), (Displaced("right", 1.0, None),), (), 0.2,
                TimeLaw("constant"),
                "homogeneous stretch (closed form): left x-fixed, bottom y-fixed, right "
                "displaced in x, top free"),
    )
}

SPIRAL_LOADINGS = ("static-displacement", "dynamic-displacement", "static-traction",
                   "dynamic-traction")
POINT_LOADINGS = tuple(name for name in PRESETS if name.startswith("point-"))


def preset(name: str) -> Loading:
    try:
        return PRESETS[name]
    except KeyError:
        raise KeyError(f"unknown loading {name!r}; known: {', '.join(PRESETS)}") from None
