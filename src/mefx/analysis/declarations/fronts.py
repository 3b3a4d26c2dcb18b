"""Spiral-wave tips (:class:`mefx.analysis.tips.SpiralTips`, 2D triangles) and scroll-wave
filaments (:class:`mefx.analysis.filaments.ScrollFilaments`, 3D tetrahedra): the same
front search, sharing ``tips_every`` and ``tips_from_ms``."""

from __future__ import annotations

from pydantic import Field

from mefx.analysis.registry import NonNegFloat, ObserverSpec, Section, builtin


class FrontKeys(Section):
    """``spiral_tips``: track the tips (u = 0.5, ∂u/∂t = 0, docs: model, §Measurements)
    every ``tips_every`` steps from ``tips_from_ms`` on (tips.csv, tips.png)."""

    spiral_tips: bool = False
    """Track spiral-wave tips (tips.csv, tips.png)."""
    scroll_filaments: bool = False
    """Track scroll-wave filaments on a 3D mesh of tetrahedra (filaments.csv)."""
    tips_every: int = Field(10, ge=1)
    """Steps between tip (and filament) searches."""
    tips_from_ms: NonNegFloat = 0.0
    """Time the tip search starts, ms."""


def build(sc, ctx) -> list:
    a, out = sc.analysis, []
    if a.spiral_tips:
        from mefx.analysis.tips import SpiralTips

        out.append(SpiralTips(every=a.tips_every, t_from=a.tips_from_ms,
                              displacement=ctx.displacement))
    if a.scroll_filaments:
        from mefx.analysis.filaments import ScrollFilaments

        out.append(ScrollFilaments(every=a.tips_every, t_from=a.tips_from_ms))
    return out


def check(sc) -> None:
    mesh = sc.mesh
    if sc.analysis.scroll_filaments and (mesh.kind == "slab" or (
            mesh.kind == "box" and mesh.cell != "tetrahedron")):
        raise ValueError("analysis.scroll_filaments: filaments need a 3D mesh of tetrahedra "
                         "(a box of tetrahedra or a mesh file)")


def preflight(sc, sim) -> list[str]:
    a, dim, cell = sc.analysis, sim.mesh.geometry.dim, sim.mesh.topology.cell_name()
    out = []
    if a.spiral_tips and (dim != 2 or cell != "triangle"):
        out.append(f"analysis.spiral_tips: tips are found on a 2D mesh of triangles; this mesh "
                   f"is {dim}D of {cell}s (on 3D tetrahedra use scroll_filaments)")
    if a.scroll_filaments and (dim != 3 or cell != "tetrahedron"):
        out.append(f"analysis.scroll_filaments: filaments need a 3D mesh of tetrahedra; this "
                   f"mesh is {dim}D of {cell}s")
    return out


DECLARED = builtin(ObserverSpec("fronts", FrontKeys, build, check=check, preflight=preflight,
                                order=10,
                                outputs=("tips.csv", "tips.png", "filaments.csv",
                                         "filaments.png")))
