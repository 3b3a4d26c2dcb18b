"""The ``[[stimulus]]`` tables, told apart by ``region``."""

from __future__ import annotations

from typing import Annotated, Literal, Union

from pydantic import Field, field_validator, model_validator

from mefx import stimulus as stim
from mefx import tissue
from mefx.geometry import Slab
from mefx.scenario._base import NonNegFloat, PositiveFloat, _Section


class _StimulusBase(_Section):
    """``amplitude``: added to du/dt (the model's potential per ms), or with [tissue] a
    current per volume with its unit ("50000 uA/cm^3", divided by χ C_m)."""

    start: NonNegFloat = 0.0
    """Onset, ms."""
    duration: PositiveFloat = 2.0
    """Length of each pulse, ms."""
    amplitude: float | str = 2.0
    """Added to du/dt (potential per ms), or a current per volume with its unit (needs [tissue])."""
    period: PositiveFloat | None = None
    """Time between pulses of a train, ms."""
    count: int = Field(1, ge=1)
    """Number of pulses."""

    @model_validator(mode="after")
    def _train(self):
        if self.count > 1 and (self.period is None or self.period < self.duration):
            raise ValueError("a pacing train (count > 1) needs period >= duration")
        return self

    @field_validator("amplitude")
    @classmethod
    def _amplitude_unit(cls, v):
        if not isinstance(v, str) and v < 0:
            raise ValueError("Input should be greater than or equal to 0")
        if isinstance(v, str):
            try:
                tissue.quantity(v, "stimulus")
            except tissue.UnitError as e:
                raise ValueError(str(e)) from None
        return v

    def rate(self, t: tissue.Tissue | None) -> float:
        if not isinstance(self.amplitude, str):
            return float(self.amplitude)
        return t.stimulus_rate(tissue.quantity(self.amplitude, "stimulus"))

    def build(self, slab: Slab, t: tissue.Tissue | None = None) -> stim.Stimulus:
        return stim.Stimulus(self.region_for(slab), self.start, self.duration, self.rate(t),
                             self.period, self.count)


class StripStimulus(_StimulusBase):
    """A band along one edge; width in cm, or ``cells`` × h (S1: left edge, 3 cells)."""

    region: Literal["strip"]
    """``strip``: a band along one edge of the slab."""
    edge: Literal["left", "right", "bottom", "top"] = "left"
    """The edge the band lies along."""
    width: PositiveFloat | None = None
    """Width of the band, cm."""
    cells: int | None = Field(None, ge=0)
    """Width of the band in mesh cells (3 when neither width nor cells is given)."""

    def region_for(self, slab):
        width = self.width if self.width is not None else (3 if self.cells is None else self.cells) * slab.h
        return stim.strip(self.edge, width, slab.lx, slab.ly)


class QuadrantStimulus(_StimulusBase):
    """S2: a quarter of the slab (lower-left by default, docs: model, §Stimulation)."""

    region: Literal["quadrant"]
    """``quadrant``: a quarter of the slab."""
    quadrant: Literal["lower-left", "upper-left", "lower-right", "upper-right"] = "lower-left"
    """Which quarter."""

    def region_for(self, slab):
        return stim.quadrant(self.quadrant, slab.lx, slab.ly)


class BoxStimulus(_StimulusBase):
    """[x] × [y] (× [z] in 3D; all of z when not given), cm."""

    region: Literal["box"]
    """``box``: an axis-aligned box."""
    x: tuple[float, float]
    """[low, high] along x, cm."""
    y: tuple[float, float]
    """[low, high] along y, cm."""
    z: tuple[float, float] | None = None
    """[low, high] along z, cm (all of z when not given)."""

    @field_validator("x", "y", "z")
    @classmethod
    def _ordered(cls, v):
        if v is not None and v[0] > v[1]:
            raise ValueError("must be [low, high]")
        return v

    def region_for(self, slab):
        z = self.z if self.z is not None else (-float("inf"), float("inf"))
        return stim.Box(self.x[0], self.x[1], self.y[0], self.y[1], *z)


class BallStimulus(_StimulusBase):
    """‖X − centre‖ ≤ radius, cm (2D or 3D)."""

    region: Literal["ball"]
    """``ball``: a disc in 2D, a ball in 3D."""
    centre: tuple[float, float] | tuple[float, float, float]
    """Centre, cm (2 or 3 components)."""
    radius: PositiveFloat
    """Radius, cm."""

    def region_for(self, slab):
        return stim.Ball(tuple(self.centre), self.radius)


class TaggedStimulus(_StimulusBase):
    """The nodes of the geometry's region ``name`` (a physical group of a .msh file, a
    named XDMF tag value, a boundary plane of a box or the slab)."""

    region: Literal["tagged"]
    """``tagged``: a named region of the geometry."""
    name: str
    """The region's name."""

    def region_for(self, slab):
        return stim.Tagged(self.name)


class DiscStimulus(_StimulusBase):
    """A disc; ``centre`` defaults to the slab centre (point stimulation, radius ~0.1 cm)."""

    region: Literal["disc"]
    """``disc``: a disc on the slab."""
    centre: tuple[float, float] | None = None
    """Centre, cm; the slab centre when not given."""
    radius: PositiveFloat = 0.1
    """Radius, cm."""

    def region_for(self, slab):
        cx, cy = self.centre if self.centre is not None else slab.centre
        return stim.Disc(cx, cy, self.radius)


StimulusConfig = Annotated[
    Union[StripStimulus, QuadrantStimulus, BoxStimulus, DiscStimulus, BallStimulus,
          TaggedStimulus],
    Field(discriminator="region"),
]


_STIMULI = {"strip": StripStimulus, "quadrant": QuadrantStimulus, "box": BoxStimulus,
            "disc": DiscStimulus, "ball": BallStimulus, "tagged": TaggedStimulus}
