"""Tracked material points (:class:`mefx.analysis.points.TrackedPoints`): the solid's
displacement at named reference positions, and the cavity volumes where the run has
cavities, at the requested times, in ``points.csv``. Any scenario whose run has a solid
may declare it."""

from __future__ import annotations

import re

from pydantic import field_validator, model_validator

from mefx.analysis.registry import PositiveFloat, ObserverSpec, Section, builtin

NAME = re.compile(r"^[a-z][a-z0-9_]*$")


class PointsConfig(Section):
    """``points.csv``: ``time_s``, ``<name>_ux_m, <name>_uy_m, <name>_uz_m`` per point,
    then ``volume_ml`` (one cavity) or ``lv_volume_ml, rv_volume_ml`` (a biventricle)
    where the run has cavities (docs: elastodynamics)."""

    at: dict[str, tuple[float, float] | tuple[float, float, float]]
    """Name → reference position, in the mesh's length unit (``mesh_unit_m``); names are
    lower case letters, digits and _ (the columns' prefixes), e.g. p0, p1."""
    times_s: list[float] | None = None
    """The sample times, s (increasing); or give ``interval_s`` and ``until_s``."""
    interval_s: PositiveFloat | None = None
    """Time between samples from t = 0, s (with ``until_s``)."""
    until_s: float | None = None
    """The last sample time with ``interval_s``, s (0.01 and 1.0: the benchmark's 101)."""
    mesh_unit_m: PositiveFloat = 0.01
    """Metres per unit of the mesh's coordinates (mefx's meshes: cm, 0.01; the
    elastodynamics benchmark's monoventricle: m, 1)."""
    volumes: bool = True
    """The cavity volume columns, where the run has cavities."""

    @field_validator("at")
    @classmethod
    def _named(cls, v):
        if not v:
            raise ValueError("name at least one point")
        bad = [k for k in v if not NAME.match(k)]
        if bad:
            raise ValueError(f"point names must be lower case letters, digits and _ "
                             f"(got {bad})")
        return v

    @model_validator(mode="after")
    def _times(self):
        from mefx.analysis.points import sample_times

        if self.times_s is not None and (self.interval_s is not None or self.until_s is not None):
            raise ValueError("give times_s, or interval_s with until_s, not both")
        if self.times_s is None and self.interval_s is not None and self.until_s is None:
            raise ValueError("interval_s needs until_s, the last sample time")
        sample_times(self.times_s, self.interval_s, self.until_s)
        return self

    def times(self) -> list[float]:
        from mefx.analysis.points import sample_times

        return sample_times(self.times_s, self.interval_s, self.until_s)


class PointsKeys(Section):
    points: PointsConfig | None = None
    """Tracked material points and cavity volumes at given times ([analysis.points],
    points.csv)."""


def solid_of(sim):
    """The run's solid (``sim.mechanics``: the feedback's or the beat's), or None."""
    return getattr(sim, "mechanics", None)


def displacement(sim):
    """The solid's displacement of the current step on its own mesh (the load-path
    scheme's state made the step's first)."""
    fb = getattr(sim, "feedback", None)
    if fb is not None and hasattr(fb, "prepare_output"):
        fb.prepare_output()
    return solid_of(sim).displacement_part()


def cavities(sim) -> dict:
    """Column name → the run's cavity volume callables: ``cavities`` (a dict, a
    biventricle's lv, rv) or ``cavity`` of the run or of its coupling."""
    for owner in (sim, getattr(sim, "feedback", None)):
        many = getattr(owner, "cavities", None)
        if isinstance(many, dict) and many:
            return {f"{k}_volume_ml": c for k, c in many.items()}
        one = getattr(owner, "cavity", None)
        if callable(one):
            return {"volume_ml": one}
    return {}


def build(sc, ctx) -> list:
    cfg = sc.analysis.points
    if cfg is None:
        return []
    from mefx.analysis.points import TrackedPoints

    volumes = None
    if cfg.volumes and cavities(ctx.sim):
        ml = (cfg.mesh_unit_m / 0.01) ** 3                   # mL per mesh unit³

        def volumes(sim):
            return {k: c() * ml for k, c in cavities(sim).items()}

    return [TrackedPoints(cfg.at, cfg.times(), displacement, volumes, length_m=cfg.mesh_unit_m)]


def preflight(sc, sim) -> list[str]:
    """A solid to track, and every point inside its mesh (collective)."""
    cfg = sc.analysis.points
    if cfg is None:
        return []
    solid = solid_of(sim)
    if solid is None:
        return ["analysis.points: the points track the solid's displacement; this run has "
                "no solid"]
    from mefx.analysis.points import PointProbe
    from mefx.errors import GeometryError

    mesh = solid.displacement_part().function_space.mesh
    out = [f"analysis.points.at.{k}: {len(p)} components on a {mesh.geometry.dim}D mesh"
           for k, p in cfg.at.items() if len(p) != mesh.geometry.dim]
    if out:
        return out
    try:
        PointProbe(mesh, list(cfg.at.values()), list(cfg.at))
    except GeometryError as e:
        return [f"analysis.points.at: {e}"]
    return []


DECLARED = builtin(ObserverSpec("points", PointsKeys, build, preflight=preflight, order=60,
                                outputs=("points.csv",)))
