"""A blow to the tissue as a mechanical load (commotio cordis, :mod:`mefx.experiments.commotio`):
a follower pressure on a patch of a surface, one smooth pulse in time,

    π(t) = p_peak s(t),  s(t) = sin²(π (t − t_impact) / duration) for t_impact ≤ t ≤
                         t_impact + duration, s = 0 elsewhere (TimeLaw kind ``pulse``),

acting on the facets of the surface region ``surface`` whose midpoints lie within
``radius`` of ``centre`` (a disc on a face of a box, a segment of an edge of the 2D slab).
On the 2D slab, read as a section through the wall with ``top`` the epicardium, the
pressure pushes the top edge in; the incompressible tissue below it is squeezed out
sideways, which stretches fibres along x under the patch (λ > 1: the SAC's input).

The patch is a region of its own (:data:`PATCH`) cut out of the surface's facets by
:func:`with_patch` (the surface keeps its name: it is the union of the rest and the
patch), so the solid's ordinary :class:`mefx.solid.bcs.Pressure` carries it. A scenario
asks for it with an ``[impact]`` section (:class:`ImpactConfig`): the pressure joins the
solid's boundary conditions (a slab loading becomes its bcs) and the slab gets the patch.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Annotated

import numpy as np
from pydantic import Field

from mefx.analysis.registry import NonNegFloat, PositiveFloat
from mefx.analysis.registry import Section as _Section
from mefx.checks import finite, name, nonnegative, positive
from mefx.geometry.boxes import Slab
from mefx.loading import TimeLaw

PATCH = "impact"
"""The name of the patch region."""


@dataclass(frozen=True)
class Impact:
    """A pressure pulse of peak ``peak`` (stress units of the material; the paper's
    Mooney–Rivlin c1 = 6 is the scale) lasting ``duration_ms`` from ``t_ms``, on the part
    of ``surface`` within ``radius`` (cm) of ``centre`` (cm, a point of the mesh's
    dimension)."""

    t_ms: float
    peak: float
    centre: tuple[float, ...]
    radius: float = 0.5
    duration_ms: float = 10.0
    surface: str = "top"

    def __post_init__(self):
        nonnegative("Impact", "t_ms", self.t_ms)
        nonnegative("Impact", "peak", self.peak)
        positive("Impact", "radius", self.radius)
        positive("Impact", "duration_ms", self.duration_ms)
        name("Impact", "surface", self.surface)
        if not (isinstance(self.centre, (tuple, list)) and 2 <= len(self.centre) <= 3):
            raise ValueError(f"Impact.centre must be a point of 2 or 3 coordinates "
                             f"(got {self.centre!r})")
        for k, c in enumerate(self.centre):
            finite("Impact", f"centre[{k}]", c)

    @property
    def law(self) -> TimeLaw:
        return TimeLaw("pulse", t2=float(self.t_ms), period=float(self.duration_ms))

    def pressure(self):
        """The solid's boundary condition: the follower pressure on the patch."""
        from mefx.solid.bcs import Pressure

        return Pressure(PATCH, float(self.peak), self.law)

    def factor(self, t: float) -> float:
        return self.law.factor(t)


def patch_facets(midpoints: np.ndarray, centre, radius: float) -> np.ndarray:
    """Which facets (rows of ``midpoints``, (n, gdim)) lie within ``radius`` of ``centre``."""
    c = np.asarray(centre, dtype=float)[: midpoints.shape[1]]
    return np.linalg.norm(midpoints - c, axis=1) <= radius + 1e-12


def with_patch(domain, surface: str, centre, radius: float, patch: str = PATCH):
    """``domain`` (:class:`mefx.geometry.domain.Domain`) with the facets of ``surface``
    within ``radius`` of ``centre`` tagged as the region ``patch`` (a new tag value);
    ``surface`` names the union of its rest and the patch. GeometryError where the surface
    is unknown or the patch holds no facet on any rank."""
    import dolfinx
    from mpi4py import MPI

    from mefx.errors import GeometryError
    from mefx.geometry.domain import Domain

    dim, entities = domain.region(surface)
    mesh = domain.mesh
    fdim = mesh.topology.dim - 1
    if dim != fdim:
        raise GeometryError(f"impact.surface: {surface!r} is not a set of facets")
    tags = domain.tags[fdim]
    mid = dolfinx.mesh.compute_midpoints(mesh, fdim, entities.astype(np.int32))
    mid = mid[:, : mesh.geometry.dim]
    inside = entities[patch_facets(mid, centre, radius)]
    n_global = mesh.comm.allreduce(len(inside), op=MPI.SUM)
    if n_global == 0:
        raise GeometryError(f"impact: no facet of {surface!r} lies within {radius:g} cm of "
                            f"{tuple(centre)}")
    value = int(max(v for _, vs in domain.regions.values() for v in vs)) + 1
    values = tags.values.copy()
    values[np.isin(tags.indices, inside)] = value
    new = dolfinx.mesh.meshtags(mesh, fdim, tags.indices, values)
    regions = dict(domain.regions)
    regions[surface] = (fdim, (*regions[surface][1], value))
    regions[patch] = (fdim, (value,))
    return Domain(mesh, domain.source, {**domain.tags, fdim: new}, regions)


@dataclass(frozen=True)
class PatchedSlab(Slab):
    """The slab with the impact's patch as a region of its own (:func:`with_patch`)."""

    surface: str = "top"
    patch_centre: tuple[float, ...] = (3.1, 6.2)
    patch_radius: float = 0.5

    @classmethod
    def of(cls, slab: Slab, impact: Impact) -> "PatchedSlab":
        base = {f.name: getattr(slab, f.name) for f in fields(Slab)}
        return cls(**base, surface=impact.surface, patch_centre=tuple(impact.centre),
                   patch_radius=impact.radius)

    def domain(self, comm=None):
        from mpi4py import MPI

        base = Slab.domain(self, comm if comm is not None else MPI.COMM_WORLD)
        return with_patch(base, self.surface, self.patch_centre, self.patch_radius)


# -- the scenario's [impact] section -----------------------------------------------------


class ImpactConfig(_Section):
    """A blow (:mod:`mefx.impact`): a follower pressure ``peak`` × sin²(π (t − at_ms) /
    duration_ms) for at_ms ≤ t ≤ at_ms + duration_ms on the facets of ``surface`` within
    ``radius`` of ``centre``. Needs ``[mechanics]``; the pressure joins its boundary
    conditions (a slab loading becomes the bcs it stands for)."""

    at_ms: NonNegFloat
    """Start of the pulse, ms."""
    peak: NonNegFloat
    """Peak pressure (stress units of the material; the paper's c1 = 6)."""
    duration_ms: PositiveFloat = 10.0
    """Length of the pulse, ms (the swine blows of Link et al. last about 10 ms)."""
    centre: tuple[Annotated[float, Field(allow_inf_nan=False)], ...]
    """Centre of the patch, cm (one coordinate per mesh dimension)."""
    radius: PositiveFloat = 0.5
    """Radius of the patch, cm."""
    surface: str = "top"
    """The boundary region the patch is cut from (slab: left, right, bottom, top)."""

    def build(self) -> Impact:
        return Impact(self.at_ms, self.peak, tuple(self.centre), self.radius,
                      self.duration_ms, self.surface)


def scenario_geometry(sc):
    """The geometry of scenario ``sc``: its mesh's, with the impact's patch when it has
    an ``[impact]`` section."""
    g = sc.mesh.geometry()
    imp = getattr(sc, "impact", None)
    if imp is None:
        return g
    if not isinstance(g, Slab):
        raise ValueError(f"impact: a patch is cut from a slab's edge for now, not from a "
                         f"{type(g).__name__}")
    return PatchedSlab.of(g, imp.build())


def impact_bcs(setup_bcs, loading, geometry, z_faces: str, impact: Impact) -> tuple:
    """The solid's bcs with the impact's pressure: ``setup_bcs`` as given, or those of the
    slab ``loading`` (the two exclusive, as in MechanicsSetup)."""
    if setup_bcs is None:
        from mefx.solid.slab import loading_bcs

        size = (geometry.lx, geometry.ly)
        setup_bcs = loading_bcs(loading, size, z_faces)
    return (*setup_bcs, impact.pressure())
