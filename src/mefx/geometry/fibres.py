"""Fibre fields (f0, s0, n0) on a mesh: a constant direction, a rule through the
thickness, or vectors read from a file. Each ``build(V)`` gives the unit fields as P1
vector Functions on the scalar P1 space V's mesh (nodal, as the cell model's states)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mefx.checks import finite, positive
from mefx.geometry.domain import GeometryError


def _numbers(owner: str, field: str, values, count: int | None = None) -> None:
    """A tuple of finite numbers (of ``count`` entries where given, else 1 to 3)."""
    n = len(values) if isinstance(values, (tuple, list, np.ndarray)) else -1
    if not (n == count if count is not None else 1 <= n <= 3):
        raise GeometryError(f"{owner}.{field} must be {count or '1 to 3'} numbers (got {values!r})")
    for k, v in enumerate(values):
        finite(owner, f"{field}[{k}]", v, GeometryError)


AXES = "xyz"


def _unit(a: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(a, axis=-1, keepdims=True)
    return a / np.where(n > 0, n, 1.0)


def _vector_functions(V: dolfinx.fem.FunctionSpace, arrays: list[np.ndarray], names):
    """``arrays`` at the dof coordinates of V (scalar Lagrange of any degree)."""
    import dolfinx

    gdim = V.mesh.geometry.dim
    W = dolfinx.fem.functionspace(V.mesh, ("Lagrange", V.ufl_element().embedded_superdegree,
                                           (gdim,)))
    out = []
    for a, name in zip(arrays, names):
        f = dolfinx.fem.Function(W, name=name)
        f.x.array[:] = np.ascontiguousarray(a[:, :gdim]).ravel()
        out.append(f)
    return tuple(out)


class _FibreField:
    """``build(V)``: the unit vectors ``arrays(x)`` gives at V's dof coordinates, as f0 (s0,
    n0) vector Functions of V's degree; ``at_quadrature(mesh, degree)``: the same at the
    points of the quadrature rule of that degree, where a form evaluates them."""

    def build(self, V):
        x = V.tabulate_dof_coordinates()[:, : V.mesh.geometry.dim]
        return _vector_functions(V, self.arrays(x), ("f0", "s0", "n0"))

    def at_quadrature(self, mesh, degree: int):
        """The unit vectors at the quadrature points of ``degree`` (the rule a form with
        ``metadata={"quadrature_degree": degree}`` uses) as Functions of a quadrature space:
        unit exactly where the stress is evaluated. An interpolated nodal field is not:
        across a wall one or two cells thick, where the angle turns 180°, its length
        falls well below 1 inside cells."""
        import basix
        import basix.ufl
        import dolfinx
        import ufl

        gdim = mesh.geometry.dim
        element = basix.ufl.quadrature_element(mesh.basix_cell(), value_shape=(gdim,),
                                               degree=degree)
        Q = dolfinx.fem.functionspace(mesh, element)
        points, _ = basix.make_quadrature(mesh.basix_cell(), degree)
        cells = np.arange(mesh.topology.index_map(mesh.topology.dim).size_local
                          + mesh.topology.index_map(mesh.topology.dim).num_ghosts, dtype=np.int32)
        x = dolfinx.fem.Expression(ufl.SpatialCoordinate(mesh), points).eval(mesh, cells)
        x = x.reshape(len(cells) * len(points), gdim)
        dofs = Q.dofmap.list[cells].reshape(-1)
        out = []
        for values, name in zip(self.arrays(x), ("f0", "s0", "n0")):
            f = dolfinx.fem.Function(Q, name=name)
            f.x.array.reshape(-1, gdim)[dofs] = values[:, :gdim]
            out.append(f)
        return tuple(out)


@dataclass(frozen=True)
class ConstantFibres(_FibreField):
    """f0 everywhere (s0, n0 optional: both or neither, orthogonal to f0)."""

    f0: tuple[float, ...] = (1.0, 0.0, 0.0)
    s0: tuple[float, ...] | None = None
    n0: tuple[float, ...] | None = None

    def __post_init__(self):
        for field in ("f0", "s0", "n0"):
            if getattr(self, field) is not None:
                _numbers("ConstantFibres", field, getattr(self, field))
        if not np.linalg.norm(self.f0) > 0:
            raise GeometryError("fibres.f0 must not be zero")
        if (self.s0 is None) != (self.n0 is None):
            raise GeometryError("fibres: give both s0 and n0, or neither")

    def arrays(self, x: np.ndarray) -> list[np.ndarray]:
        vecs = [self.f0] + ([self.s0, self.n0] if self.s0 is not None else [])
        gdim = x.shape[1]
        out = []
        for v in vecs:
            v = np.asarray(v, float)
            if len(v) < gdim:
                v = np.concatenate([v, np.zeros(gdim - len(v))])
            out.append(np.tile(_unit(v[:gdim]), (len(x), 1)))
        return out



@dataclass(frozen=True)
class RotatingFibres(_FibreField):
    """The fibre angle α turns linearly through the thickness along ``axis`` from
    ``angle_deg[0]`` at ``bounds[0]`` to ``angle_deg[1]`` at ``bounds[1]`` (cm), in the plane
    of the other two axes (in order, e.g. x, y for axis z):

        f0 = cos α e1 + sin α e2,   s0 = −sin α e1 + cos α e2,   n0 = e_axis.

    The classic slab rule (e.g. +60° endocardium to −60° epicardium)."""

    axis: str = "z"
    bounds: tuple[float, float] = (0.0, 1.0)
    angle_deg: tuple[float, float] = (60.0, -60.0)

    def __post_init__(self):
        if self.axis not in AXES:
            raise GeometryError(f"fibres.axis must be one of x, y, z, got {self.axis!r}")
        _numbers("RotatingFibres", "bounds", self.bounds, 2)
        _numbers("RotatingFibres", "angle_deg", self.angle_deg, 2)
        if not self.bounds[1] > self.bounds[0]:
            raise GeometryError("fibres.bounds must be [low, high]")

    def arrays(self, x: np.ndarray) -> list[np.ndarray]:
        if x.shape[1] < 3:
            raise GeometryError("a fibre rule through the thickness needs a 3D mesh")
        k = AXES.index(self.axis)
        e1, e2 = [i for i in range(3) if i != k]
        s = np.clip((x[:, k] - self.bounds[0]) / (self.bounds[1] - self.bounds[0]), 0.0, 1.0)
        alpha = np.deg2rad(self.angle_deg[0] + (self.angle_deg[1] - self.angle_deg[0]) * s)
        f, sh, n = (np.zeros((len(x), 3)) for _ in range(3))
        f[:, e1], f[:, e2] = np.cos(alpha), np.sin(alpha)
        sh[:, e1], sh[:, e2] = -np.sin(alpha), np.cos(alpha)
        n[:, k] = 1.0
        return [f, sh, n]



@dataclass(frozen=True)
class FibreFile(_FibreField):
    """Vectors at points, from an ``.npz`` holding ``points`` (N, gdim; cm × ``scale``) and
    ``f0`` (N, gdim), optionally ``s0`` and ``n0``: each node takes the vectors of the
    nearest point, which must lie within ``tolerance`` cm (the file describes this mesh,
    written by any partition: the match is by position, not by index)."""

    path: str
    scale: float = 1.0
    tolerance: float = 1e-6

    def __post_init__(self):
        if not (isinstance(self.path, (str, Path)) and str(self.path)):
            raise GeometryError(f"FibreFile.path must be a file name (got {self.path!r})")
        positive("FibreFile", "scale", self.scale, GeometryError)
        positive("FibreFile", "tolerance", self.tolerance, GeometryError)

    def arrays(self, x: np.ndarray) -> list[np.ndarray]:
        from scipy.spatial import cKDTree

        p = Path(self.path)
        try:
            data = np.load(p)
        except (OSError, ValueError) as e:
            raise GeometryError(f"fibres.path: cannot read {p} ({e})") from None
        missing = [k for k in ("points", "f0") if k not in data]
        if missing:
            raise GeometryError(f"fibres.path: {p} has no {', '.join(missing)}")
        names = ["f0"] + (["s0", "n0"] if "s0" in data and "n0" in data else [])
        points = np.asarray(data["points"], float) * self.scale
        gdim = x.shape[1]
        if points.ndim != 2 or points.shape[1] < gdim:
            raise GeometryError(f"fibres.path: {p}: points must be (N, {gdim})")
        dist, idx = cKDTree(points[:, :gdim]).query(x[:, :gdim])
        if len(dist) and dist.max() > self.tolerance:
            i = int(np.argmax(dist))
            raise GeometryError(f"fibres.path: {p} has no point within {self.tolerance:g} cm of "
                                f"the node at {np.round(x[i, :gdim], 6).tolist()} cm")
        out = []
        for k in names:
            v = np.asarray(data[k], float)
            if v.shape != (len(points), v.shape[1]) or v.shape[1] < gdim:
                raise GeometryError(f"fibres.path: {p}: {k} must be (N, {gdim}) like points")
            if not np.all(np.linalg.norm(v, axis=1) > 0):
                raise GeometryError(f"fibres.path: {p}: {k} has a zero vector")
            out.append(_unit(v[idx, :gdim]))
        return out



@dataclass(frozen=True)
class EllipsoidFibres(_FibreField):
    """The fibre rule of Land et al. 2015, problem 3, on the truncated ellipsoid: each point
    lies on the ellipsoid r_s = rs0 + Δ t, r_l = rl0 + Δ t of the family through the wall
    (t ∈ [0, 1] endocardium → epicardium, found by bisection), at parameters (u, v) of
    x = (r_s sin u cos v, r_s sin u sin v, r_l cos u), u ∈ [−π, 0];

        f0 = n(∂x/∂u) sin α + n(∂x/∂v) cos α,   α = α_endo + (α_epi − α_endo) t,

    n() normalising; α from 90° to −90°. The field is singular at the apex (∂x/∂v = 0
    there: f0 takes n(∂x/∂u) of v = 0; points within round-off of the axis take v = π, so
    the field does not depend on which cell computed a node's coordinates)."""

    endo: tuple[float, float] = (7.0, 17.0)
    thickness: float = 3.0
    angle_deg: tuple[float, float] = (90.0, -90.0)

    def __post_init__(self):
        if not (isinstance(self.endo, (tuple, list)) and len(self.endo) == 2):
            raise GeometryError(f"EllipsoidFibres.endo must be two positive semi-axes (short, "
                                f"long) (got {self.endo!r})")
        for k, a in enumerate(self.endo):
            positive("EllipsoidFibres", f"endo[{k}]", a, GeometryError)
        positive("EllipsoidFibres", "thickness", self.thickness, GeometryError)
        _numbers("EllipsoidFibres", "angle_deg", self.angle_deg, 2)

    def wall_coordinate(self, x: np.ndarray) -> np.ndarray:
        rho2, z2 = x[:, 0] ** 2 + x[:, 1] ** 2, x[:, 2] ** 2
        lo, hi = np.full(len(x), -0.5), np.full(len(x), 1.5)
        for _ in range(60):
            t = 0.5 * (lo + hi)
            outside = rho2 / (self.endo[0] + self.thickness * t) ** 2 + \
                z2 / (self.endo[1] + self.thickness * t) ** 2 > 1
            lo, hi = np.where(outside, t, lo), np.where(outside, hi, t)
        return np.clip(0.5 * (lo + hi), 0.0, 1.0)

    def arrays(self, x: np.ndarray) -> list[np.ndarray]:
        t = self.wall_coordinate(x)
        rs, rl = self.endo[0] + self.thickness * t, self.endo[1] + self.thickness * t
        u = -np.arccos(np.clip(x[:, 2] / rl, -1.0, 1.0))
        # on the axis v is undefined and the direction arbitrary: a node there whose x, y
        # are round-off (which differs with the partition) takes v of x = y = 0
        on_axis = np.hypot(x[:, 0], x[:, 1]) < 1e-12 * self.endo[0]
        v = np.where(on_axis, np.pi, np.arctan2(-x[:, 1], -x[:, 0]))
        du = np.column_stack([rs * np.cos(u) * np.cos(v), rs * np.cos(u) * np.sin(v), -rl * np.sin(u)])
        dv = np.column_stack([-rs * np.sin(u) * np.sin(v), rs * np.sin(u) * np.cos(v), 0 * u])
        alpha = np.deg2rad(self.angle_deg[0] + (self.angle_deg[1] - self.angle_deg[0]) * t)
        du, dv = _unit(du), _unit(dv)
        f = _unit(du * np.sin(alpha)[:, None] + dv * np.cos(alpha)[:, None])
        degenerate = np.linalg.norm(f, axis=1) < 0.5
        f[degenerate] = du[degenerate]
        return [f]

