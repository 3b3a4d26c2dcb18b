"""A left ventricle: a truncated prolate ellipsoid with named surfaces, a fibre field whose
helix angle turns through the wall, and the cavity volume its endocardium encloses.

The mesh is the project's gmsh shell (:class:`mefx.geometry.shapes.TruncatedEllipsoid`)
in cm: the wall between the endocardial ellipsoid (r_s, r_l) = ``endo`` and the
epicardial one ``epi``, both x = (r_s sin u cos v, r_s sin u sin v, r_l cos u), cut by
the base plane z = ``base_z``; the apex points to −z. Regions: ``endocardium``,
``epicardium``, ``base`` (facets; also ``endo``, ``epi``) and ``wall`` (cells). Second
order (curved) cells by default, so the surfaces — and the cavity volume — are those of
the ellipsoid to O(h³).

cardiac-geometriesx (``lv_ellipsoid``) is not used: it declares ``fenics-dolfinx``, which
our dolfinx wheel does not provide by that name, and its h5py brings an HDF5 of its own;
with h5py imported first (the only order in which it loads) dolfinx's own XDMF output
breaks (a mesh written cannot be read back). mefx avoids h5py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from mpi4py import MPI

from mefx.geometry.domain import Domain, GeometryError
from mefx.geometry.shape_rules import _check_angle, _check_angles, _real  # noqa: F401
from mefx.geometry.fibres import _FibreField, _unit

REGIONS = ("endocardium", "epicardium", "base")
ALIASES = {"endo": "endocardium", "epi": "epicardium"}


def _check_shell(prefix: str, endo, epi) -> None:
    """Two positive semi-axes (short, long; cm) each, the epicardium enclosing the
    endocardium: a wall thicker than nothing at the equator and at the apex."""
    for name, v in (("endo", endo), ("epi", epi)):
        if not (isinstance(v, (tuple, list)) and len(v) == 2 and all(_real(a) and a > 0
                                                                      for a in v)):
            raise GeometryError(f"{prefix}.{name} must be two positive semi-axes (short, "
                                f"long; cm), got {v!r}")
    side, apex = epi[0] - endo[0], epi[1] - endo[1]
    if not (side > 0 and apex > 0):
        raise GeometryError(f"{prefix}.epi {tuple(epi)} must enclose {prefix}.endo "
                            f"{tuple(endo)}: the wall is {side:g} cm thick at the equator and "
                            f"{apex:g} cm at the apex, both must be > 0")


@dataclass(frozen=True)
class HelixFibres(_FibreField):
    """The rule-based fibres of a prolate ventricle. Each point lies on one ellipsoid of
    the family through the wall, (r_s, r_l) = endo + t (epi − endo), t ∈ [0, 1] from the
    endocardium to the epicardium (found by bisection). On it, with the outward normal n
    of that ellipsoid, the circumferential direction e_c = (−y, x, 0)/ρ (anticlockwise
    seen from the base) and the longitudinal e_l = n × e_c (towards the base):

        f0 = cos α e_c + sin α e_l,   s0 = n (transmural),   n0 = f0 × s0,
        α = α_endo + (α_epi − α_endo) t     (the helix angle, ``helix_deg``, degrees),

    so +60° at the endocardium is a right-handed helix, −60° at the epicardium a
    left-handed one. At the apex (ρ = 0) e_c is taken as +y."""

    endo: tuple[float, float] = (0.7, 1.7)
    epi: tuple[float, float] = (1.0, 2.0)
    helix_deg: tuple[float, float] = (60.0, -60.0)

    def __post_init__(self):
        _check_shell("fibres", self.endo, self.epi)
        _check_angles("fibres", self.helix_deg)

    def wall_coordinate(self, x: np.ndarray) -> np.ndarray:
        rho2, z2 = x[:, 0] ** 2 + x[:, 1] ** 2, x[:, 2] ** 2
        (s0, l0), (s1, l1) = self.endo, self.epi
        lo, hi = np.full(len(x), -0.5), np.full(len(x), 1.5)
        for _ in range(60):
            t = 0.5 * (lo + hi)
            outside = rho2 / (s0 + (s1 - s0) * t) ** 2 + z2 / (l0 + (l1 - l0) * t) ** 2 > 1
            lo, hi = np.where(outside, t, lo), np.where(outside, hi, t)
        return np.clip(0.5 * (lo + hi), 0.0, 1.0)

    def arrays(self, x: np.ndarray) -> list[np.ndarray]:
        if x.shape[1] != 3:
            raise GeometryError("ventricle fibres need a 3D mesh")
        t = self.wall_coordinate(x)
        (s0, l0), (s1, l1) = self.endo, self.epi
        rs, rl = s0 + (s1 - s0) * t, l0 + (l1 - l0) * t
        n = _unit(np.column_stack([x[:, 0] / rs ** 2, x[:, 1] / rs ** 2, x[:, 2] / rl ** 2]))
        rho = np.hypot(x[:, 0], x[:, 1])
        apex = rho < 1e-12 * max(self.epi)
        e_c = np.column_stack([-x[:, 1], x[:, 0], 0 * rho]) / np.where(apex, 1.0, rho)[:, None]
        e_c[apex] = (0.0, 1.0, 0.0)
        e_l = _unit(np.cross(n, e_c))
        e_c = np.cross(e_l, n)                       # exactly orthonormal with n, e_l
        alpha = np.deg2rad(self.helix_deg[0] + (self.helix_deg[1] - self.helix_deg[0]) * t)
        f = e_c * np.cos(alpha)[:, None] + e_l * np.sin(alpha)[:, None]
        return [f, n, np.cross(f, n)]


@dataclass(frozen=True)
class LeftVentricle:
    """The truncated prolate ellipsoid (cm): ``endo`` and ``epi`` (short, long semi-axes),
    the base plane z = ``base_z``, cells of size ``h``, geometry ``order`` 1 or 2, and the
    fibres' helix angles ``helix_deg`` (endocardium, epicardium).

    Defaults: the ventricle of Land et al. 2015 (the mechanics benchmark; 7/17 mm and
    10/20 mm, base 5 mm above the equator) in cm, with the ±60° rule.

    Refused, naming the field (GeometryError, one line): semi-axes that are not two
    positive numbers, a wall of thickness ≤ 0 (``epi`` not enclosing ``endo``), a base plane
    at or above the cavity's top or at or below its apex, h ≤ 0 or not smaller than the
    ventricle (``epi``'s short semi-axis), an order other than 1 or 2, helix angles that
    are not two numbers within ±180°."""

    endo: tuple[float, float] = (0.7, 1.7)
    epi: tuple[float, float] = (1.0, 2.0)
    base_z: float = 0.5
    h: float = 0.25
    order: int = 2
    helix_deg: tuple[float, float] = (60.0, -60.0)

    def __post_init__(self):
        _check_shell("ventricle", self.endo, self.epi)
        rl = self.endo[1]
        if not _real(self.base_z):
            raise GeometryError(f"ventricle.base_z must be a height (cm), got {self.base_z!r}")
        if self.base_z >= rl:
            raise GeometryError(f"ventricle.base_z ({self.base_z:g} cm) must cut the cavity: "
                                f"it is at or above the cavity's top, z = {rl:g} cm")
        if self.base_z <= -rl:
            raise GeometryError(f"ventricle.base_z ({self.base_z:g} cm) must cut the cavity: "
                                f"it is at or below the cavity's apex, z = {-rl:g} cm")
        if not (_real(self.h) and self.h > 0):
            raise GeometryError(f"ventricle.h must be a positive cell size (cm), got {self.h!r}")
        if self.h >= self.epi[0]:
            raise GeometryError(f"ventricle.h ({self.h:g} cm) must be smaller than the "
                                f"ventricle: its short epicardial semi-axis is {self.epi[0]:g} cm")
        if isinstance(self.order, bool) or self.order not in (1, 2):
            raise GeometryError(f"ventricle.order must be 1 or 2, got {self.order!r}")
        _check_angles("ventricle", self.helix_deg)

    @property
    def name(self) -> str:
        return f"left ventricle, h = {self.h:g} cm, order {self.order}"

    def domain(self, comm: MPI.Comm = MPI.COMM_WORLD) -> Domain:
        from mefx.geometry.shapes import TruncatedEllipsoid

        d = TruncatedEllipsoid(self.endo, self.epi, self.base_z, self.h, self.order).domain(comm)
        regions = {"endocardium": d.regions["endo"], "epicardium": d.regions["epi"],
                   "base": d.regions["base"], "wall": d.regions["wall"],
                   "endo": d.regions["endo"], "epi": d.regions["epi"]}
        return Domain(d.mesh, self.name, d.tags, regions)

    def fibres(self, domain: Domain | None = None) -> HelixFibres:
        """The helix rule (``domain`` is not needed: the rule is in closed form; it is
        taken so that every ventricle's fibres are asked for alike)."""
        return HelixFibres(self.endo, self.epi, self.helix_deg)

    def cavity_domain(self, comm: MPI.Comm = MPI.COMM_WORLD) -> Domain:
        """A mesh of the cavity itself (the endocardial ellipsoid below the base; cells of
        size ``h``, the same order), regions ``endocardium`` and ``base``: a second,
        independent way to the cavity's volume, ∫ J dx over it."""
        import gmsh

        from mefx.geometry.shapes import mesh_solid

        if comm.rank == 0:
            gmsh.initialize(interruptible=False)
            gmsh.option.setNumber("General.Terminal", 0)
            gmsh.model.add("cavity")
            occ = gmsh.model.occ
            rs, rl = self.endo
            s = occ.addSphere(0, 0, 0, 1.0)
            occ.dilate([(3, s)], 0, 0, 0, rs, rs, rl)
            big = 2 * max(self.epi)
            box = occ.addBox(-big, -big, self.base_z, 2 * big, 2 * big, big)
            cavity, _ = occ.cut([(3, s)], [(3, box)])
            occ.synchronize()
            base, endo = [], []
            for _, tag in gmsh.model.getBoundary(cavity, oriented=False):
                z0, z1 = gmsh.model.getBoundingBox(2, tag)[2::3]
                (base if abs(z1 - z0) < 1e-3 * rl else endo).append(tag)
            gmsh.model.addPhysicalGroup(3, [t for _, t in cavity], 1, name="cavity")
            gmsh.model.addPhysicalGroup(2, endo, 1, name="endocardium")
            gmsh.model.addPhysicalGroup(2, base, 2, name="base")
        return mesh_solid(comm, self.h, self.order, f"left-ventricular cavity, h = {self.h:g} cm")

    def cavity_volume(self) -> float:
        """The closed-form volume (mL = cm³) of the smooth cavity: the endocardial
        ellipsoid below the base, π r_s² [(z_b + r_l) − (z_b³ + r_l³)/(3 r_l²)]."""
        rs, rl = self.endo
        zb = self.base_z
        return math.pi * rs ** 2 * ((zb + rl) - (zb ** 3 + rl ** 3) / (3 * rl ** 2))


def check_regions(domain: Domain, names=REGIONS) -> None:
    """GeometryError, one line, naming the regions a ventricle needs that ``domain`` lacks:
    absent, or named but holding no entity on any rank (collective)."""
    missing = [n for n in names if n not in domain.regions]
    for n in names:
        if n not in missing:
            dim, values = domain.regions[n]
            tags = domain.tags.get(dim)
            local = 0 if tags is None else int(np.isin(tags.values, values).sum())
            count = domain.mesh.comm.allreduce(local, op=MPI.SUM)
            if count == 0:
                missing.append(f"{n} (named, but no entity carries its tags "
                               f"{list(domain.regions[n][1])})")
    if missing:
        have = ", ".join(sorted(domain.regions)) or "none"
        source = " ".join(str(domain.source).split())
        raise GeometryError(f"{source}: a ventricle needs the regions {', '.join(names)}; "
                            f"missing {', '.join(missing)} (it has {have})")


class CavityVolume:
    """The volume (mL, the mesh in cm) enclosed by the deformed endocardium closed by the
    plane of the deformed base:

        V = −(1/3) ∫_Γendo (x − c) · n da,   x = X + u,   n da = J F^{−T} N dA,

    N the reference outward normal of the wall (into the cavity on the endocardium), c
    the centroid of the deformed base, ∫_Γb (X + u) dA / area(Γ_b). Where the base stays
    planar (a fixed base, or one moved rigidly) the endocardium's base ring lies in the
    plane through c, so the closing disc contributes nothing and V is the volume exactly
    (the divergence theorem), up to quadrature. Forms are compiled once; ``u`` (a vector
    Function on the mesh, any UFL vector expression on it, or None for the reference) is
    read at each call. ``region`` names the endocardial facets that bound the cavity (a
    biventricle's ``lv_endocardium`` or ``rv_endocardium``); left out, ``endocardium``."""

    def __init__(self, domain: Domain, u=None,
                 endocardium: str = "endocardium", base: str = "base",
                 quadrature_degree: int | None = None, region: str | None = None):
        import dolfinx
        import ufl

        if region is not None:
            if endocardium not in ("endocardium", region):
                raise GeometryError(f"CavityVolume: region {region!r} and endocardium "
                                    f"{endocardium!r} name two cavities; give one")
            endocardium = region
        check_regions(domain, (endocardium, base))
        mesh = domain.mesh
        self.domain, self.u = domain, u
        tags = domain.tags[mesh.topology.dim - 1]
        md = {} if quadrature_degree is None else {"quadrature_degree": quadrature_degree}
        ds = ufl.Measure("ds", domain=mesh, subdomain_data=tags, metadata=md)
        endo_ids, base_ids = domain.regions[endocardium][1], domain.regions[base][1]
        X = ufl.SpatialCoordinate(mesh)
        N = ufl.FacetNormal(mesh)
        gdim = mesh.geometry.dim
        if u is None:
            x, nda = X, N
        else:
            F = ufl.Identity(gdim) + ufl.grad(u)
            x, nda = X + u, ufl.det(F) * ufl.inv(F).T * N
        self.c = dolfinx.fem.Constant(mesh, np.zeros(gdim))
        self._area = dolfinx.fem.form(1.0 * ds(tuple(base_ids)))
        self._centroid = [dolfinx.fem.form(x[i] * ds(tuple(base_ids))) for i in range(gdim)]
        self.form = -ufl.dot(x - self.c, nda) / 3.0 * ds(tuple(endo_ids))
        self._volume = dolfinx.fem.form(self.form)
        self._comm = mesh.comm

    def _sum(self, form) -> float:
        import dolfinx

        return self._comm.allreduce(dolfinx.fem.assemble_scalar(form), op=MPI.SUM)

    def centroid(self) -> np.ndarray:
        area = self._sum(self._area)
        return np.array([self._sum(f) for f in self._centroid]) / area

    def __call__(self) -> float:
        if hasattr(self.u, "x"):
            self.u.x.scatter_forward()
        self.c.value[:] = self.centroid()
        return float(self._sum(self._volume))


def cavity_volume(domain: Domain, u=None, **kwargs) -> float:
    """The cavity volume (mL) of ``domain`` deformed by ``u`` (see :class:`CavityVolume`;
    compile that once where the volume is needed every step)."""
    return CavityVolume(domain, u, **kwargs)()
