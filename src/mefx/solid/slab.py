"""The paper's loadings (:mod:`mefx.loading`) as boundary conditions on the slab's named
edges: left, right, bottom, top of the 2D slab (:class:`mefx.geometry.Slab`), the same four
as x0, x1, y0, y1 of a 3D slab (:class:`mefx.geometry.Block`) whose z faces z0, z1 are held
in z (``z_faces = "plane"``: the plane-strain slab extruded) or free.

A clamped edge is :class:`Fixed`; a displaced edge is a :class:`Displacement` of
amplitude × (x L_x, y L_y) (the loading's fractions of the side); a pulled edge a dead
:class:`Traction` of amplitude × scale along its outward normal. Every loaded condition
follows the loading's time law, so the whole load path is one factor s = law.factor(t).
"""

from __future__ import annotations

from mefx.loading import Loading
from mefx.solid.bcs import Displacement, Fixed, Traction

Z_FACES = ("plane", "free")
BLOCK_NAMES = {"left": "x0", "right": "x1", "bottom": "y0", "top": "y1"}


def edge_region(edge: str, dim: int) -> str:
    """The region name of a slab edge on the 2D slab or a 3D slab's Domain."""
    return edge if dim == 2 else BLOCK_NAMES[edge]


def loading_bcs(loading: Loading, size: tuple[float, ...], z_faces: str = "plane") -> tuple:
    """The loading's boundary conditions on a slab of sides ``size`` ((lx, ly) or (lx, ly,
    lz)), clamped components first, then displaced, pulled and (3D, plane) z faces."""
    dim = len(size)
    if z_faces not in Z_FACES:
        raise ValueError(f"z_faces must be one of {Z_FACES}, got {z_faces!r}")
    law = loading.law
    bcs = []
    for c in loading.clamped:           # both in-plane components, or the one named
        edge, _, comp = c.partition(".")
        bcs.append(Fixed(edge_region(edge, dim), (0, 1) if comp == "" else ("xy".index(comp),)))
    loading.dirichlet_components()      # one component prescribed twice stops here
    for d in loading.displaced:
        value = tuple(None if v is None else loading.amplitude * v * size[i]
                      for i, v in enumerate((d.x, d.y)))
        bcs.append(Displacement(edge_region(d.edge, dim), value + (None,) * (dim - 2), law))
    for t in loading.tractions:
        bcs.append(Traction(edge_region(t.edge, dim), normal=loading.amplitude * t.scale, law=law))
    if dim == 3 and z_faces == "plane":
        bcs += [Fixed("z0", (2,)), Fixed("z1", (2,))]
    return tuple(bcs)


def slab_solid(slab, loading: Loading, model=None, policy=None, z_faces: str = "plane",
               fibre=None, comm=None, **kw):
    """The solid of the paper's slab (a :class:`~mefx.geometry.Slab` or
    :class:`~mefx.geometry.Block`) under ``loading``: its Domain, the loading's bcs on the
    named edges, the paper's model and policy by default."""
    from mpi4py import MPI

    from mefx.geometry import Slab
    from mefx.solid.model import CardiacModel
    from mefx.solid.policy import SolverPolicy
    from mefx.solid.problem import Solid

    size = (slab.lx, slab.ly) if isinstance(slab, Slab) else (slab.lx, slab.ly, slab.lz)
    return Solid(slab.domain(comm or MPI.COMM_WORLD), model or CardiacModel(),
                 loading_bcs(loading, size, z_faces), policy or SolverPolicy(), fibres=fibre, **kw)
