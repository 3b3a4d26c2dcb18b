"""External stimuli: a region of the reference domain × a time window × an amplitude.

I_ext(X, t) = Σ_k A_k 1_{R_k}(X) 1[t ∈ window_k], applied at the nodes
(docs: model, §Stimulation). Regions are tested on reference coordinates with a tolerance of
1e-9 cm, so a strip of width 3h takes exactly the four node columns x = 0, h, 2h, 3h; a
:class:`Tagged` region is the nodes of a named region of the geometry (cells or facets of a
tag).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from mefx.checks import finite, integer, name, nonnegative, not_nan, positive

_TOL = 1e-9


class Region(Protocol):
    def contains(self, x: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class Box:
    """[x0, x1] × [y0, y1] (× [z0, z1] in 3D; unbounded in z by default), cm."""

    x0: float
    x1: float
    y0: float
    y1: float
    z0: float = -np.inf
    z1: float = np.inf

    def __post_init__(self):
        # a side may be unbounded (±inf) or a plane (low = high: the nodes on it, to 1e-9)
        for lo, hi in (("x0", "x1"), ("y0", "y1"), ("z0", "z1")):
            a, b = getattr(self, lo), getattr(self, hi)
            not_nan("Box", lo, a)
            not_nan("Box", hi, b)
            if not a <= b:
                raise ValueError(f"Box.{lo} must be <= Box.{hi} (got {a!r} > {b!r})")

    def contains(self, x):
        inside = ((x[:, 0] >= self.x0 - _TOL) & (x[:, 0] <= self.x1 + _TOL)
                  & (x[:, 1] >= self.y0 - _TOL) & (x[:, 1] <= self.y1 + _TOL))
        if x.shape[1] > 2:
            inside &= (x[:, 2] >= self.z0 - _TOL) & (x[:, 2] <= self.z1 + _TOL)
        return inside


@dataclass(frozen=True)
class Tagged:
    """The nodes of the geometry's region ``name`` (a gmsh physical group, an XDMF tag
    value, a box's boundary plane)."""

    name: str

    def __post_init__(self):
        name("Tagged", "name", self.name)


@dataclass(frozen=True)
class Ball:
    """‖X − centre‖ ≤ radius in 2D or 3D, cm."""

    centre: tuple[float, ...]
    radius: float

    def __post_init__(self):
        if not (isinstance(self.centre, (tuple, list, np.ndarray)) and 1 <= len(self.centre) <= 3):
            raise ValueError(f"Ball.centre must be 1 to 3 coordinates (got {self.centre!r})")
        for k, c in enumerate(self.centre):
            finite("Ball", f"centre[{k}]", c)
        positive("Ball", "radius", self.radius)

    def contains(self, x):
        c = np.asarray(self.centre, float)
        k = min(len(c), x.shape[1])
        return np.sum((x[:, :k] - c[:k]) ** 2, axis=1) <= (self.radius + _TOL) ** 2


@dataclass(frozen=True)
class Disc:
    """‖X − centre‖ ≤ radius, cm."""

    cx: float
    cy: float
    radius: float

    def __post_init__(self):
        finite("Disc", "cx", self.cx)
        finite("Disc", "cy", self.cy)
        positive("Disc", "radius", self.radius)

    def contains(self, x):
        return (x[:, 0] - self.cx) ** 2 + (x[:, 1] - self.cy) ** 2 <= (self.radius + _TOL) ** 2


def strip(edge: str, width: float, lx: float, ly: float) -> Box:
    """The band of the given width along one edge of the slab (S1: left, width 3h)."""
    big = 1e30
    boxes = {
        "left": Box(-big, width, -big, big),
        "right": Box(lx - width, big, -big, big),
        "bottom": Box(-big, big, -big, width),
        "top": Box(-big, big, ly - width, big),
    }
    try:
        return boxes[edge]
    except KeyError:
        raise ValueError(f"edge must be one of {sorted(boxes)}, got {edge!r}") from None


def quadrant(name: str, lx: float, ly: float) -> Box:
    """S2 region: ``lower-left`` [0, L/2]² (the default, docs: model, §Stimulation) or a
    mirror of it."""
    hx, hy = 0.5 * lx, 0.5 * ly
    boxes = {
        "lower-left": Box(0.0, hx, 0.0, hy),
        "upper-left": Box(0.0, hx, hy, ly),
        "lower-right": Box(hx, lx, 0.0, hy),
        "upper-right": Box(hx, lx, hy, ly),
    }
    try:
        return boxes[name]
    except KeyError:
        raise ValueError(f"quadrant must be one of {sorted(boxes)}, got {name!r}") from None


@dataclass(frozen=True)
class Stimulus:
    """Amplitude A on ``region`` during [start + k·period, start + k·period + duration),
    k = 0 … count − 1 (a pacing train when count > 1). Time in ms."""

    region: Region
    start: float = 0.0
    duration: float = 2.0
    amplitude: float = 2.0
    period: float | None = None
    count: int = 1

    def __post_init__(self):
        if not (isinstance(self.region, Tagged) or callable(getattr(self.region, "contains", None))):
            raise ValueError(f"Stimulus.region must be a region (Box, Ball, Disc, Tagged, …) "
                             f"(got {type(self.region).__name__})")
        finite("Stimulus", "start", self.start)
        positive("Stimulus", "duration", self.duration)
        nonnegative("Stimulus", "amplitude", self.amplitude)
        integer("Stimulus", "count", self.count, 1)
        if self.period is not None:
            positive("Stimulus", "period", self.period)
        if self.count > 1 and (self.period is None or self.period < self.duration):
            raise ValueError(f"Stimulus.period: a pacing train (count > 1) needs period >= "
                             f"duration (got {self.period!r})")

    def active(self, t: float, eps: float = 1e-9) -> bool:
        s = t - self.start + eps
        if s < 0:
            return False
        k = 0 if self.count == 1 else min(int(s // self.period), self.count - 1)
        return s - k * (self.period or 0.0) < self.duration

    @property
    def end(self) -> float:
        return self.start + (self.count - 1) * (self.period or 0.0) + self.duration


class StimulusField:
    """The protocol bound to a set of node coordinates: fills I_ext at the nodes."""

    def __init__(self, stimuli: tuple[Stimulus, ...], coords: np.ndarray, tagged=None):
        """``tagged(name)``: the local nodes of a named region (needed by Tagged ones)."""
        self.stimuli = tuple(stimuli)
        self._masks = [self._tagged(k, s.region.name, tagged) if isinstance(s.region, Tagged)
                       else np.flatnonzero(s.region.contains(coords))
                       for k, s in enumerate(self.stimuli)]

    @staticmethod
    def _tagged(k: int, name: str, tagged) -> np.ndarray:
        if tagged is None:
            raise ValueError(f"stimulus[{k}]: a tagged region needs a geometry with regions")
        try:
            return np.asarray(tagged(name))
        except ValueError as e:
            raise type(e)(f"stimulus[{k}].name: {e}") from None

    def node_counts(self) -> list[int]:
        return [len(m) for m in self._masks]

    def apply(self, t: float, out: np.ndarray) -> bool:
        """Set ``out`` to I_ext(t); returns whether any stimulus is on."""
        out.fill(0.0)
        on = False
        for s, nodes in zip(self.stimuli, self._masks):
            if s.active(t):
                out[nodes] += s.amplitude
                on = True
        return on
