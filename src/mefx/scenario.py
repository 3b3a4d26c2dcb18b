"""Scenario files: TOML validated into typed, immutable objects.

Every field has the paper's value as its default, so a scenario states only what differs.
Unknown keys, wrong types and out-of-range values are rejected with a message that names
the field (``ScenarioError``), before anything is computed or written.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path
from typing import Annotated, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from mefx import ionic
from mefx.geometry import DIAGONALS, Slab
from mefx.monodomain import MASS_KINDS, SOLVERS, LinearSolver
from mefx import stimulus as stim

PositiveFloat = Annotated[float, Field(gt=0)]
NonNegFloat = Annotated[float, Field(ge=0)]


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class MeshConfig(_Section):
    """The slab: ``length`` × ``height`` cm in ``n`` × ``ny`` squares (paper: 6.2 cm, 100²)."""

    length: PositiveFloat = 6.2
    height: PositiveFloat | None = None
    n: int = Field(100, ge=2)
    ny: int | None = Field(None, ge=1)
    diagonal: Literal[DIAGONALS] = "right"

    def slab(self) -> Slab:
        return Slab(self.length, self.height or self.length, self.n,
                    self.ny or self.n, self.diagonal)


class TimeConfig(_Section):
    dt: PositiveFloat = 0.1
    duration: PositiveFloat = 500.0


class IonicConfig(_Section):
    """A named Fenton–Karma parameter set, with any of its fields overridden."""

    preset: Literal[tuple(ionic.PRESETS)] = "paper"
    overrides: dict[str, float] = Field(default_factory=dict)

    @field_validator("overrides")
    @classmethod
    def _known(cls, v):
        known = set(ionic.FentonKarma.__dataclass_fields__)
        bad = sorted(set(v) - known)
        if bad:
            raise ValueError(f"unknown Fenton-Karma parameter(s) {bad}; allowed: {sorted(known)}")
        return v

    def model(self) -> ionic.FentonKarma:
        return ionic.preset(self.preset).with_(**self.overrides)


class DiffusionConfig(_Section):
    """Isotropic ``d0`` (cm²/ms), or a constant symmetric positive-definite ``tensor``."""

    d0: PositiveFloat = 1e-3
    tensor: tuple[tuple[float, float], tuple[float, float]] | None = None

    @field_validator("tensor")
    @classmethod
    def _spd(cls, t):
        if t is None:
            return t
        (a, b), (c, d) = t
        if abs(b - c) > 1e-14 * max(abs(b), abs(c), 1e-300):
            raise ValueError("must be symmetric")
        if not (a > 0 and a * d - b * c > 0):
            raise ValueError("must be positive definite")
        return t

    def value(self):
        return [list(r) for r in self.tensor] if self.tensor is not None else self.d0


class MonodomainConfig(_Section):
    mass: Literal[MASS_KINDS] = "consistent"
    solver: Literal[SOLVERS] = "cg"
    rtol: float = Field(1e-10, gt=0, lt=1)

    def linear_solver(self) -> LinearSolver:
        return LinearSolver(self.solver, self.rtol)


class _StimulusBase(_Section):
    start: NonNegFloat = 0.0
    duration: PositiveFloat = 2.0
    amplitude: NonNegFloat = 2.0
    period: PositiveFloat | None = None
    count: int = Field(1, ge=1)

    @model_validator(mode="after")
    def _train(self):
        if self.count > 1 and (self.period is None or self.period < self.duration):
            raise ValueError("a pacing train (count > 1) needs period >= duration")
        return self

    def build(self, slab: Slab) -> stim.Stimulus:
        return stim.Stimulus(self.region_for(slab), self.start, self.duration, self.amplitude,
                             self.period, self.count)


class StripStimulus(_StimulusBase):
    """A band along one edge; width in cm, or ``cells`` × h (S1: left edge, 3 cells)."""

    region: Literal["strip"]
    edge: Literal["left", "right", "bottom", "top"] = "left"
    width: PositiveFloat | None = None
    cells: int | None = Field(None, ge=0)

    def region_for(self, slab):
        width = self.width if self.width is not None else (3 if self.cells is None else self.cells) * slab.h
        return stim.strip(self.edge, width, slab.lx, slab.ly)


class QuadrantStimulus(_StimulusBase):
    """S2: a quarter of the slab (lower-left by default, SPEC §7)."""

    region: Literal["quadrant"]
    quadrant: Literal["lower-left", "upper-left", "lower-right", "upper-right"] = "lower-left"

    def region_for(self, slab):
        return stim.quadrant(self.quadrant, slab.lx, slab.ly)


class BoxStimulus(_StimulusBase):
    region: Literal["box"]
    x: tuple[float, float]
    y: tuple[float, float]

    @field_validator("x", "y")
    @classmethod
    def _ordered(cls, v):
        if v[0] > v[1]:
            raise ValueError("must be [low, high]")
        return v

    def region_for(self, slab):
        return stim.Box(self.x[0], self.x[1], self.y[0], self.y[1])


class DiscStimulus(_StimulusBase):
    """A disc; ``centre`` defaults to the slab centre (point stimulation, radius ~0.1 cm)."""

    region: Literal["disc"]
    centre: tuple[float, float] | None = None
    radius: PositiveFloat = 0.1

    def region_for(self, slab):
        cx, cy = self.centre if self.centre is not None else slab.centre
        return stim.Disc(cx, cy, self.radius)


StimulusConfig = Annotated[
    Union[StripStimulus, QuadrantStimulus, BoxStimulus, DiscStimulus],
    Field(discriminator="region"),
]


class OutputConfig(_Section):
    fields: bool = True
    field_interval: PositiveFloat = 2.0
    snapshots: tuple[NonNegFloat, ...] = ()
    isochrone_step: PositiveFloat = 10.0


class AnalysisConfig(_Section):
    activation_threshold: float = Field(0.5, gt=0, lt=1)
    probe: tuple[float, float] | None = None
    apd_threshold: float = Field(0.1, gt=0, lt=1)
    planar_cv: bool = True


class Scenario(_Section):
    name: str = "scenario"
    description: str = ""
    mesh: MeshConfig = MeshConfig()
    time: TimeConfig = TimeConfig()
    ionic: IonicConfig = IonicConfig()
    diffusion: DiffusionConfig = DiffusionConfig()
    monodomain: MonodomainConfig = MonodomainConfig()
    stimulus: tuple[StimulusConfig, ...] = ()
    output: OutputConfig = OutputConfig()
    analysis: AnalysisConfig = AnalysisConfig()

    def stimuli(self) -> tuple[stim.Stimulus, ...]:
        slab = self.mesh.slab()
        return tuple(s.build(slab) for s in self.stimulus)


class ScenarioError(ValueError):
    """A scenario that cannot be run; ``str()`` is one line per problem, naming the field."""


def _location(loc) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part in ("strip", "quadrant", "box", "disc") and out.startswith("stimulus"):
            continue  # the union tag pydantic inserts; the user never wrote it
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)"


_STIMULI = {"strip": StripStimulus, "quadrant": QuadrantStimulus, "box": BoxStimulus,
            "disc": DiscStimulus}


def _section_at(loc) -> type[BaseModel] | None:
    """The model class that holds the last element of a pydantic error location."""
    cls: type[BaseModel] | None = Scenario
    for part in loc[:-1]:
        if isinstance(part, int):
            continue
        if part in _STIMULI:
            cls = _STIMULI[part]
            continue
        info = cls.model_fields.get(part) if cls else None
        ann = info.annotation if info else None
        cls = ann if isinstance(ann, type) and issubclass(ann, BaseModel) else None
    return cls


def _message(err) -> str:
    kind, where = err["type"], _location(err["loc"])
    if kind == "extra_forbidden":
        cls = _section_at(err["loc"])
        allowed = f"; allowed: {', '.join(cls.model_fields)}" if cls else ""
        return f"{where}: unknown field{allowed}"
    msg = err["msg"].removeprefix("Value error, ")
    if kind == "union_tag_invalid":
        msg = "region must be one of 'strip', 'quadrant', 'box', 'disc'"
    if "input" in err and kind not in ("missing",) and not isinstance(err["input"], dict):
        msg += f" (got {err['input']!r})"
    return f"{where}: {msg}"


def from_dict(data: dict, source: str = "scenario") -> Scenario:
    try:
        return Scenario.model_validate(data)
    except ValidationError as e:
        raise ScenarioError("\n".join(f"{source}: {_message(err)}" for err in e.errors())) from None


def load(path: str | Path) -> Scenario:
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise ScenarioError(f"{path}: cannot read ({e.strerror})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{path}: invalid TOML: {e}") from None
    return from_dict(data, str(path))


def builtin(name: str = "demo") -> Scenario:
    """A scenario shipped with mefx (``mefx demo`` runs ``demo``)."""
    text = resources.files("mefx").joinpath("scenarios", f"{name}.toml").read_text()
    return from_dict(tomllib.loads(text), f"<built-in {name}>")


def builtin_text(name: str = "demo") -> str:
    return resources.files("mefx").joinpath("scenarios", f"{name}.toml").read_text()
