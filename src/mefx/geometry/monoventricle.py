"""The cardiac elastodynamics benchmark's monoventricle (Aróstica et al. 2025), in SI units
(metres), in the benchmark's own frame: the long axis x, the apex at −x, the base at +x.

The wall lies between the ellipsoids x = (r_l cos μ, r_s sin μ cos θ, r_s sin μ sin θ) of
(r_s, r_l) = ``endo`` (25, 90 mm) and ``epi`` (35, 97 mm), μ from the apex (μ = π) to
the base rims at cos μ = 5/17 on the endocardium and 5/20 on the epicardium (the
definition, as its toolkit's gmsh script and the FEniCS implementation write it: the
base is the cone joining the two rims, x from 26.47 mm inside to 24.25 mm outside, not
a plane). mefx's own gmsh shell builds it
(:class:`mefx.geometry.shapes.TruncatedEllipsoid`, long axis z, with the conical base),
and its coordinates are turned into the benchmark's frame, (x, y, z) ← (z, x, y).

Regions: ``endo``, ``epi``, ``base`` (facets; also ``endocardium``, ``epicardium``) and
``wall`` (cells). The tracked points ``POINTS`` (p0 near the base, p1 at the equator,
both mid-wall) and the fibres of :class:`BenchmarkFibres` are the definition's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mpi4py import MPI

from mefx.checks import integer, positive
from mefx.geometry.domain import Domain, GeometryError
from mefx.geometry.shape_rules import _check_angles, _real
from mefx.geometry.ventricle import _check_shell

POINTS = {"p0": (0.025, 0.03, 0.0), "p1": (0.0, 0.03, 0.0)}
"""The benchmark's tracked material points (m, reference positions)."""

#: (x, y, z) of the benchmark from (X, Y, Z) of the z-axis shell, and back
TO_BENCHMARK, FROM_BENCHMARK = [2, 0, 1], [1, 2, 0]


@dataclass(frozen=True)
class Monoventricle:
    """The benchmark's truncated ellipsoid (module docstring; m): ``endo`` and ``epi``
    (short, long semi-axes), the base rims at cos μ = ``base_cos`` (endocardium,
    epicardium), tetrahedra of size ``h`` to h/2 (the definition's reference size 5 mm),
    geometry ``order`` (1: straight cells, the mesh the benchmark's codes used; 2:
    curved) and the fibres' helix angles ``alpha_deg`` (endocardium, epicardium) in the
    benchmark's convention (:class:`BenchmarkFibres`).

    Refused, naming the field (GeometryError, one line): semi-axes that are not two
    positive numbers, a wall of thickness ≤ 0, rim cosines outside (−1, 1) or rims that do
    not make a base (the epicardial rim inside the endocardial one), h ≤ 0 or not smaller
    than the wall's short semi-axis, an order other than 1 or 2, angles not within ±180°."""

    endo: tuple[float, float] = (0.025, 0.09)
    epi: tuple[float, float] = (0.035, 0.097)
    base_cos: tuple[float, float] = (5 / 17, 5 / 20)
    h: float = 0.005
    order: int = 1
    alpha_deg: tuple[float, float] = (-60.0, 60.0)

    def __post_init__(self):
        _check_shell("monoventricle", self.endo, self.epi)
        c = self.base_cos
        if not (isinstance(c, (tuple, list)) and len(c) == 2
                and all(_real(v) and -1 < v < 1 for v in c)):
            raise GeometryError(f"monoventricle.base_cos must be two cosines in (-1, 1) "
                                f"(endocardial, epicardial rim), got {c!r}")
        positive("monoventricle", "h", self.h, GeometryError)
        if self.h >= self.epi[0]:
            raise GeometryError(f"monoventricle.h ({self.h:g} m) must be smaller than the "
                                f"ventricle: its short epicardial semi-axis is {self.epi[0]:g} m")
        if isinstance(self.order, bool) or self.order not in (1, 2):
            raise GeometryError(f"monoventricle.order must be 1 or 2, got {self.order!r}")
        _check_angles("monoventricle", self.alpha_deg)
        re, rp = (r * math.sqrt(1 - v * v) for r, v in ((self.endo[0], c[0]), (self.epi[0], c[1])))
        if not rp > re:
            raise GeometryError(f"monoventricle.base_cos {tuple(c)}: the epicardial rim "
                                f"(radius {rp:g} m) must lie outside the endocardial one "
                                f"({re:g} m)")

    @property
    def name(self) -> str:
        return f"monoventricle (elastodynamics benchmark), h = {self.h:g} m, order {self.order}"

    @property
    def rims_x(self) -> tuple[float, float]:
        """x of the base's endocardial and epicardial rims (m)."""
        return self.endo[1] * self.base_cos[0], self.epi[1] * self.base_cos[1]

    def shell(self):
        """The z-axis shell it is built from."""
        from mefx.geometry.shapes import TruncatedEllipsoid

        xe, xp = self.rims_x
        return TruncatedEllipsoid(tuple(self.endo), tuple(self.epi), xe, self.h, self.order,
                                  base_z_epi=xp)

    def domain(self, comm: MPI.Comm = MPI.COMM_WORLD) -> Domain:
        d = self.shell().domain(comm)
        x = d.mesh.geometry.x
        x[:] = x[:, TO_BENCHMARK]
        r = d.regions
        regions = {"endo": r["endo"], "epi": r["epi"], "base": r["base"], "wall": r["wall"],
                   "endocardium": r["endo"], "epicardium": r["epi"]}
        return Domain(d.mesh, self.name, d.tags, regions)

    def fibres(self, domain: Domain) -> "BenchmarkFibres":
        return BenchmarkFibres(self, domain)

    def cavity_volume(self) -> float:
        """The closed-form volume (m³) of the smooth cavity: the endocardial ellipsoid up to
        the plane of its rim x_b, π r_s² [(x_b + r_l) − (x_b³ + r_l³)/(3 r_l²)]."""
        rs, rl = self.endo
        xb = self.rims_x[0]
        return math.pi * rs ** 2 * ((xb + rl) - (xb ** 3 + rl ** 3) / (3 * rl ** 2))


class BenchmarkFibres:
    """The definition's fibres (the toolkit's ``ellipsoid_fiber_generation``, the FEniCS
    implementation's ``microstructure.compute_system``): a wall coordinate t, the P1
    solution of Laplace's equation, 0 on the endocardium and 1 on the epicardium
    (insulated at the base), sets the ellipsoid r_s = r_s,endo + t Δr_s,
    r_l = r_l,endo + t Δr_l and the point's μ = atan2(ρ/r_s, x/r_l) (ρ = √(y² + z²)),
    θ = atan2(z, y) on it; with its tangents

        e_μ ∝ (−r_l sin μ, r_s cos μ cos θ, r_s cos μ sin θ)    (towards the apex),
        e_θ ∝ (0, −sin θ, cos θ)                                (about +x),

        f0 = sin α e_μ + cos α e_θ,   n0 = e_μ × e_θ (out of the cavity),   s0 = f0 × n0,
        α = α_endo + (α_epi − α_endo) t,   (α_endo, α_epi) = ``alpha_deg`` (−60°, +60°),

    all normalised: f0 and s0 in the wall's tangent plane, n0 across it. (In mefx's
    :class:`~mefx.geometry.ventricle.HelixFibres` convention, with e_l towards the base,
    this is α = +60° at the endocardium, −60° at the epicardium; but the sheet s0 here
    lies in the wall, where HelixFibres' s0 is its normal.) On the axis (the apex) e_θ is
    taken as +z, as the definition's numbers give it there. ``build(V)`` and
    ``at_quadrature(mesh, degree)`` as the other fibre fields, on this mesh only;
    ``wall_coordinate`` is t."""

    owner = "the monoventricle's"

    def __init__(self, ventricle: Monoventricle, domain: Domain):
        import dolfinx
        import ufl

        from mefx.geometry.biventricle import _laplace
        from mefx.geometry.ventricle import check_regions

        check_regions(domain, ("endo", "epi", "base"))
        mesh = domain.mesh
        self.mesh = mesh
        V = dolfinx.fem.functionspace(mesh, ("Lagrange", 1))
        t = _laplace(domain, V, ("endo",), ("epi",), "mono")
        self.wall_coordinate = t
        (s0, l0), (s1, l1) = ventricle.endo, ventricle.epi
        rs, rl = s0 + (s1 - s0) * t, l0 + (l1 - l0) * t
        X = ufl.SpatialCoordinate(mesh)
        rho = ufl.sqrt(X[1] ** 2 + X[2] ** 2)
        on_axis = ufl.lt(rho, 1e-12 * s1)
        cos_t = ufl.conditional(on_axis, 1.0, X[1] / (rho + 1e-300))
        sin_t = ufl.conditional(on_axis, 0.0, X[2] / (rho + 1e-300))
        mu = ufl.atan2(rho / rs, X[0] / rl)

        def unit(v):
            return v / ufl.sqrt(ufl.dot(v, v))

        e_mu = unit(ufl.as_vector((-rl * ufl.sin(mu), rs * ufl.cos(mu) * cos_t,
                                   rs * ufl.cos(mu) * sin_t)))
        e_theta = ufl.as_vector((0.0, -sin_t, cos_t))
        a0, a1 = (math.radians(a) for a in ventricle.alpha_deg)
        alpha = a0 + (a1 - a0) * t
        f = unit(ufl.sin(alpha) * e_mu + ufl.cos(alpha) * e_theta)
        n = unit(ufl.cross(e_mu, e_theta))
        self.expressions = (f, unit(ufl.cross(f, n)), n)

    def build(self, V):
        from mefx.geometry.biventricle import WallHelixFibres

        return WallHelixFibres.build(self, V)

    def at_quadrature(self, mesh, degree: int):
        from mefx.geometry.biventricle import WallHelixFibres

        return WallHelixFibres.at_quadrature(self, mesh, degree)

    def _same_mesh(self, mesh) -> None:
        if mesh is not self.mesh:
            raise GeometryError("BenchmarkFibres: the fibres live on the monoventricle's own "
                                "mesh; another mesh was given")


class AxialCavityVolume:
    """The cavity's volume (mesh units³) as the benchmark's FEniCS implementation computes
    it: V = ∫_Γendo g · n da with g = x_j e_j (∇·g = 1, j ≠ ``axis``), x = X + u,
    n da = −J F^{−T} N dA (N the wall's outward normal, into the cavity on the
    endocardium). g · n vanishes on any plane normal to e_axis, so the opening of the
    cavity adds nothing wherever its rim lies in such a plane — the monoventricle's
    endocardial rim, x = 26.47 mm, whose base is a cone: a closing disc through the
    centroid of the base's facets (:class:`~mefx.geometry.ventricle.CavityVolume`) would
    miss ≈ 0.7 mL there. ``u``: a vector Function (or UFL vector) on the mesh, None for
    the reference; read at each call. Collective."""

    def __init__(self, domain: Domain, u=None, endocardium: str = "endo", axis: int = 0,
                 quadrature_degree: int | None = None):
        import dolfinx
        import ufl

        from mefx.geometry.ventricle import check_regions

        check_regions(domain, (endocardium,))
        integer("AxialCavityVolume", "axis", axis, 0)
        mesh = domain.mesh
        gdim = mesh.geometry.dim
        if axis >= gdim:
            raise GeometryError(f"AxialCavityVolume.axis must be < {gdim}, got {axis}")
        j = (axis + 1) % gdim
        md = {} if quadrature_degree is None else {"quadrature_degree": quadrature_degree}
        ds = ufl.Measure("ds", domain=mesh, subdomain_data=domain.tags[mesh.topology.dim - 1],
                         metadata=md)
        X, N = ufl.SpatialCoordinate(mesh), ufl.FacetNormal(mesh)
        if u is None:
            x, nda = X, N
        else:
            F = ufl.Identity(gdim) + ufl.grad(u)
            x, nda = X + u, ufl.det(F) * ufl.inv(F).T * N
        self.u = u
        self._form = dolfinx.fem.form(-x[j] * nda[j] * ds(tuple(domain.regions[endocardium][1])))
        self._comm = mesh.comm

    def __call__(self) -> float:
        import dolfinx

        if hasattr(self.u, "x"):
            self.u.x.scatter_forward()
        return float(self._comm.allreduce(dolfinx.fem.assemble_scalar(self._form), op=MPI.SUM))

