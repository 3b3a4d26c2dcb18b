"""A biventricle: the left ventricle's truncated ellipsoid with a right ventricle wrapped
around its septum, named surfaces, the reference volume of each cavity and a rule-based
fibre field on a wall coordinate from Laplace solves.

The shape (cm; the long axis z, the apex to −z, the base plane z = ``base_z``):

- LV: the shell between the spheroids (r_s, r_l) = ``lv_endo`` and ``lv_epi`` about the
  origin, x²/r_s² + y²/r_s² + z²/r_l² = 1 (as :class:`~mefx.geometry.ventricle.LeftVentricle`);
- RV: the ellipsoids (a_x, a_y, a_z) = ``rv_endo`` and ``rv_epi`` centred at
  (``rv_x``, 0, 0), (x − rv_x)²/a_x² + y²/a_y² + z²/a_z² = 1, on the +x side;
- wall = (LV_epi ∪ RV_epi) − LV_endo − (RV_endo − LV_epi), below the base plane: the RV
  cavity is the RV's inner ellipsoid less the LV's epicardial solid, a crescent around
  the septum, whose wall is the LV's (its RV face lies on the LV's epicardial spheroid).

Built by the project's own gmsh (OpenCASCADE) construction, as the left ventricle is.
cardiac-geometriesx's ``biv_ellipsoid`` (the same construction) is not used: pip cannot
install it beside our dolfinx wheel (it, io4dolfinx and scifem declare ``fenics-dolfinx``,
and io4dolfinx wants a fenicsx-compat ≥ 0.7 that the registry does not have), and its
h5py must be imported before dolfinx to load at all, which mefx avoids.

Regions: ``lv_endocardium``, ``rv_endocardium`` (the RV's free wall and the septum's RV
face), ``epicardium``, ``base`` (facets) and ``wall`` (cells).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from mpi4py import MPI

import dolfinx

from mefx.geometry.domain import Domain, GeometryError
from mefx.geometry.shape_rules import check_biventricle

FACETS = ("lv_endocardium", "rv_endocardium", "epicardium", "base")
CAVITIES = {"lv": "lv_endocardium", "rv": "rv_endocardium"}


@dataclass(frozen=True)
class Biventricle:
    """The biventricle of the module's docstring (cm): the LV's ``lv_endo`` and ``lv_epi``
    (short, long semi-axes about the origin), the RV's ``rv_endo`` and ``rv_epi`` (x, y, z
    semi-axes about (``rv_x``, 0, 0)), the base plane z = ``base_z``, cells of size ``h``,
    geometry ``order`` 1 or 2, and the fibres' helix angles ``helix_deg`` (endocardium,
    epicardium; degrees).

    Refused, naming the field (GeometryError, one line): semi-axes that are not positive
    numbers, an LV or RV wall of thickness ≤ 0 (``*_epi`` not enclosing ``*_endo`` along
    each axis), an RV cavity that does not reach beyond the LV's epicardium on the +x side
    or that reaches around it on the −x side (at z = 0), an RV epicardium that reaches
    beyond the LV's on the −x side, a base plane that does not cut both cavities, h ≤ 0 or
    not smaller than the LV (``lv_epi``'s short semi-axis), an order other than 1 or 2,
    helix angles that are not two numbers within ±180°.

    Defaults: an LV 0.5 cm thick (1.7/4.0 cm inside), an RV free wall 0.4 cm thick, the RV
    centred 1 cm to +x, the base 1 cm above the equator: cavities of 33.10 mL (LV) and
    15.72 mL (RV); 3065 cells at h = 0.5 cm."""

    lv_endo: tuple[float, float] = (1.7, 4.0)
    lv_epi: tuple[float, float] = (2.2, 4.5)
    rv_endo: tuple[float, float, float] = (2.6, 1.9, 3.8)
    rv_epi: tuple[float, float, float] = (3.0, 2.3, 4.2)
    rv_x: float = 1.0
    base_z: float = 1.0
    h: float = 0.4
    order: int = 2
    helix_deg: tuple[float, float] = (60.0, -60.0)

    def __post_init__(self):
        check_biventricle(self)

    @property
    def name(self) -> str:
        return f"biventricle, h = {self.h:g} cm, order {self.order}"

    # --- the four surfaces as level functions, L(x) = 1 on the surface, < 1 inside ---
    def levels(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """x: (N, 3) → the level of each ellipsoid: ``lv_endo``, ``lv_epi``, ``rv_endo``,
        ``rv_epi``."""
        out = {}
        for name in ("lv_endo", "lv_epi"):
            s, l = getattr(self, name)
            out[name] = (x[:, 0] ** 2 + x[:, 1] ** 2) / s ** 2 + x[:, 2] ** 2 / l ** 2
        for name in ("rv_endo", "rv_epi"):
            a = getattr(self, name)
            out[name] = ((x[:, 0] - self.rv_x) / a[0]) ** 2 + (x[:, 1] / a[1]) ** 2 \
                + (x[:, 2] / a[2]) ** 2
        return out

    def normals(self, x: np.ndarray, surface: str) -> np.ndarray:
        """The unit outward normal of the ellipsoid ``surface`` (a key of ``levels``) at x."""
        if surface.startswith("lv"):
            s, l = getattr(self, surface)
            g = np.column_stack([x[:, 0] / s ** 2, x[:, 1] / s ** 2, x[:, 2] / l ** 2])
        else:
            a = getattr(self, surface)
            g = np.column_stack([(x[:, 0] - self.rv_x) / a[0] ** 2, x[:, 1] / a[1] ** 2,
                                 x[:, 2] / a[2] ** 2])
        return g / np.linalg.norm(g, axis=1)[:, None]

    def _wall(self, occ):
        """Rank 0, gmsh initialised: the wall's OCC volume(s), below the base plane."""

        def ellipsoid(axes, cx=0.0):
            tag = occ.addSphere(cx, 0, 0, 1.0)
            occ.dilate([(3, tag)], cx, 0, 0, *axes)
            return [(3, tag)]

        (ls, ll), (Ls, Ll) = self.lv_endo, self.lv_epi
        rv_cavity, _ = occ.cut(ellipsoid(self.rv_endo, self.rv_x), ellipsoid((Ls, Ls, Ll)))
        wall, _ = occ.fuse(ellipsoid((Ls, Ls, Ll)), ellipsoid(self.rv_epi, self.rv_x))
        wall, _ = occ.cut(wall, ellipsoid((ls, ls, ll)) + rv_cavity)
        big = 4 * (max(self.lv_epi) + max(self.rv_epi) + abs(self.rv_x))
        box = occ.addBox(-big, -big, self.base_z, 2 * big, 2 * big, big)
        wall, _ = occ.cut(wall, [(3, box)])
        return wall

    def _classify(self, faces) -> dict[str, list[int]]:
        """The wall's boundary faces, by the surface their (2D-meshed) nodes lie on."""
        import gmsh

        out = {n: [] for n in FACETS}
        for tag in faces:
            x = gmsh.model.mesh.getNodes(2, tag, includeBoundary=False)[1].reshape(-1, 3)
            if len(x) == 0:
                x = gmsh.model.mesh.getNodes(2, tag, includeBoundary=True)[1].reshape(-1, 3)
            if np.abs(x[:, 2] - self.base_z).max() < 1e-6 * max(self.lv_epi):
                out["base"].append(tag)
                continue
            levels = self.levels(x)
            on = min(levels, key=lambda n: np.median(np.abs(levels[n] - 1)))
            if on == "lv_endo":
                out["lv_endocardium"].append(tag)
            elif on == "rv_endo" or (on == "lv_epi" and np.median(levels["rv_endo"]) < 1):
                out["rv_endocardium"].append(tag)              # the septum's RV face
            else:
                out["epicardium"].append(tag)
        return out

    def domain(self, comm: MPI.Comm = MPI.COMM_WORLD) -> Domain:
        """The mesh (cm) and its regions, built by gmsh on rank 0 and distributed."""
        import gmsh

        from mefx.geometry.shapes import mesh_solid

        failure = None
        if comm.rank == 0:
            gmsh.initialize(interruptible=False)
            try:
                gmsh.option.setNumber("General.Terminal", 0)
                gmsh.model.add("biventricle")
                occ = gmsh.model.occ
                wall = self._wall(occ)
                occ.synchronize()
                faces = [t for _, t in gmsh.model.getBoundary(wall, oriented=False)]
                gmsh.option.setNumber("Mesh.MeshSizeMax", self.h)
                gmsh.option.setNumber("Mesh.MeshSizeMin", 0.5 * self.h)
                gmsh.model.mesh.generate(2)       # nodes on each face, to tell them apart
                surfaces = self._classify(faces)
                gmsh.model.mesh.clear()
                empty = [n for n, tags in surfaces.items() if not tags]
                if empty:
                    failure = f"the construction left no face for {', '.join(empty)}"
                else:
                    gmsh.model.addPhysicalGroup(3, sorted(t for _, t in wall), 1, name="wall")
                    for k, (name, tags) in enumerate(surfaces.items(), start=1):
                        gmsh.model.addPhysicalGroup(2, tags, k, name=name)
            except Exception as e:                # gmsh's own errors: one line, every rank
                failure = " ".join(f"gmsh failed: {e}".split())
            if failure:
                gmsh.finalize()
        failure = comm.bcast(failure, root=0)
        if failure:
            raise GeometryError(f"{self.name}: {failure}")
        return mesh_solid(comm, self.h, self.order, self.name)

    def cavity_volume(self, which: str) -> float:
        """The reference volume (mL = cm³) of cavity ``which`` ("lv" or "rv") below the base.

        LV: the spheroid's cap, π r_s² [(z_b + r_l) − (z_b³ + r_l³)/(3 r_l²)] (closed form).
        RV: ∫_{−a_z}^{z_b} [A_RV(z) − A_∩(z)] dz, with A_RV(z) = π a_x a_y (1 − z²/a_z²) the
        RV ellipse's area at height z and A_∩(z) = ∫ 2 min(y_RV(x), y_LV(x)) dx that of its
        overlap with the LV's epicardial circle (both centred on y = 0, so the overlap at
        each x is |y| < the smaller half-width), by adaptive quadrature (scipy's quad,
        breaking at the curves' crossings) to ~1e-10."""
        _which(which)
        if which == "lv":
            rs, rl = self.lv_endo
            zb = self.base_z
            return math.pi * rs ** 2 * ((zb + rl) - (zb ** 3 + rl ** 3) / (3 * rl ** 2))
        return _rv_volume(self.rv_endo, self.rv_x, self.lv_epi, self.base_z)

    def fibres(self, domain: Domain):
        """The rule-based fibres on ``domain`` (this biventricle's mesh):
        :class:`LaplaceHelixFibres`."""
        return LaplaceHelixFibres(self, domain)


def _which(which) -> None:
    if which not in CAVITIES:
        raise GeometryError(f"biventricle: cavity must be 'lv' or 'rv', got {which!r}")


def _rv_volume(rv, cx, lv_epi, zb) -> float:
    from scipy.integrate import quad

    ax, ay, az = rv
    (s, l) = lv_epi

    def overlap(z):
        a1 = ax * math.sqrt(max(0.0, 1 - z ** 2 / az ** 2))
        b1 = ay * math.sqrt(max(0.0, 1 - z ** 2 / az ** 2))
        r2 = s * math.sqrt(max(0.0, 1 - z ** 2 / l ** 2))
        if a1 == 0 or r2 == 0:
            return 0.0
        lo, hi = max(cx - a1, -r2), min(cx + a1, r2)
        if hi <= lo:
            return 0.0

        def yr(x):
            return b1 * math.sqrt(max(0.0, 1 - ((x - cx) / a1) ** 2))

        def yl(x):
            return math.sqrt(max(0.0, r2 ** 2 - x ** 2))

        # b1²(1 − (x − cx)²/a1²) = r2² − x²: a quadratic in x, its roots the crossings
        k = b1 ** 2 / a1 ** 2
        roots = np.roots([1 - k, 2 * k * cx, b1 ** 2 - k * cx ** 2 - r2 ** 2])
        points = sorted(float(r.real) for r in roots
                        if abs(r.imag) < 1e-12 and lo < r.real < hi)
        return 2 * quad(lambda x: min(yr(x), yl(x)), lo, hi, points=points or None,
                        epsabs=1e-13, epsrel=1e-12, limit=200)[0]

    def area(z):
        return math.pi * ax * ay * (1 - z ** 2 / az ** 2) - overlap(z)

    zs = sorted({-az, zb} | ({-l} if -az < -l < zb else set()))
    return sum(quad(area, a, b, epsabs=1e-12, epsrel=1e-12, limit=200)[0]
               for a, b in zip(zs, zs[1:]))


def _laplace(domain: Domain, V, zero, one, prefix: str):
    """The harmonic function on the wall, 0 on the regions ``zero``, 1 on ``one``,
    insulated elsewhere (the base): CG with algebraic multigrid to 1e-12."""
    import ufl

    import dolfinx.fem.petsc

    bcs = []
    for names, value in ((zero, 0.0), (one, 1.0)):
        dofs = np.unique(np.concatenate([domain.region_dofs(V, n) for n in names]))
        bcs.append(dolfinx.fem.dirichletbc(value, dofs.astype(np.int32), V))
    u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
    zero_rhs = dolfinx.fem.Constant(V.mesh, 0.0)
    problem = dolfinx.fem.petsc.LinearProblem(
        ufl.inner(ufl.grad(u), ufl.grad(v)) * ufl.dx, zero_rhs * v * ufl.dx, bcs=bcs,
        petsc_options_prefix=f"mefx_biv_{prefix}_",
        petsc_options={"ksp_type": "cg", "pc_type": "gamg", "ksp_rtol": 1e-12,
                       "ksp_atol": 1e-14, "ksp_max_it": 1000, "ksp_error_if_not_converged": True})
    t = problem.solve()
    t.name = f"t_{prefix}"
    return t


class WallHelixFibres:
    """The helix rule on a wall coordinate ``t`` (a scalar field on ``mesh``, 0 at the
    endocardium, 1 at the epicardium) and a nodal field ``g`` along its gradient: with
    n = g/|g| (the transmural direction, out of the cavity), e_c = ẑ × n/|ẑ × n|
    (circumferential, anticlockwise seen from the base; the projection of ŷ where n ∥ ẑ)
    and e_l = n × e_c (towards the base):

        f0 = cos α e_c + sin α e_l,   s0 = n,   n0 = f0 × s0,
        α = α_endo + (α_epi − α_endo) t     (``helix_deg``, degrees),

    unit and orthonormal wherever evaluated, f0 tangent to the wall where n is the
    surface's normal (on the endocardia and the epicardium t is constant). ``build(V)``
    and ``at_quadrature(mesh, degree)`` as the other fibre fields, on this mesh only."""

    def __init__(self, mesh, t, g, helix_deg):
        import ufl

        self.mesh = mesh
        n = g / ufl.sqrt(ufl.dot(g, g) + 1e-300)
        ez, ey = ufl.as_vector((0.0, 0.0, 1.0)), ufl.as_vector((0.0, 1.0, 0.0))
        c = ufl.cross(ez, n)
        y = ey - ufl.dot(ey, n) * n
        cn, yn = ufl.sqrt(ufl.dot(c, c)), ufl.sqrt(ufl.dot(y, y))
        e_c = ufl.as_vector([ufl.conditional(ufl.gt(cn, 1e-8), c[i] / (cn + 1e-300),
                                             y[i] / (yn + 1e-300)) for i in range(3)])
        e_l = ufl.cross(n, e_c)
        a0, a1 = (math.radians(a) for a in helix_deg)
        alpha = a0 + (a1 - a0) * t
        f = ufl.cos(alpha) * e_c + ufl.sin(alpha) * e_l
        self.wall_coordinate = t
        self.expressions = (f, n, ufl.cross(f, n))

    owner = "the wall's"

    def _same_mesh(self, mesh) -> None:
        if mesh is not self.mesh:
            raise GeometryError(f"{type(self).__name__}: the fibres live on {self.owner} "
                                "own mesh; another mesh was given")

    def build(self, V):
        """f0, s0, n0 as vector Lagrange Functions of V's degree (V on this mesh)."""
        self._same_mesh(V.mesh)
        W = dolfinx.fem.functionspace(V.mesh, ("Lagrange", V.ufl_element().embedded_superdegree,
                                               (3,)))
        out = []
        for expr, name in zip(self.expressions, ("f0", "s0", "n0")):
            fn = dolfinx.fem.Function(W, name=name)
            fn.interpolate(dolfinx.fem.Expression(expr, W.element.interpolation_points))
            out.append(fn)
        return tuple(out)

    def at_quadrature(self, mesh, degree: int):
        """f0, s0, n0 at the points of the quadrature rule of ``degree`` (quadrature
        Functions), where a form with that degree evaluates them."""
        import basix
        import basix.ufl

        self._same_mesh(mesh)
        element = basix.ufl.quadrature_element(mesh.basix_cell(), value_shape=(3,),
                                               degree=degree)
        Q = dolfinx.fem.functionspace(mesh, element)
        points, _ = basix.make_quadrature(mesh.basix_cell(), degree)
        imap = mesh.topology.index_map(mesh.topology.dim)
        cells = np.arange(imap.size_local + imap.num_ghosts, dtype=np.int32)
        dofs = Q.dofmap.list[cells].reshape(-1)
        out = []
        for expr, name in zip(self.expressions, ("f0", "s0", "n0")):
            values = dolfinx.fem.Expression(expr, points).eval(mesh, cells).reshape(-1, 3)
            fn = dolfinx.fem.Function(Q, name=name)
            fn.x.array.reshape(-1, 3)[dofs] = values
            out.append(fn)
        return tuple(out)


class LaplaceHelixFibres(WallHelixFibres):
    """:class:`WallHelixFibres` on wall coordinates from two Laplace solves on the
    biventricle's mesh (P1, insulated at the base):

        t_LV:  0 on ``lv_endocardium``, 1 on ``rv_endocardium`` and ``epicardium``,
        t_RV:  0 on ``rv_endocardium``, 1 on ``epicardium`` (insulated on the LV's),

    the LV's t_LV inside the LV's epicardial spheroid (the LV's wall and the whole septum:
    the septum's RV face is the LV's "epicardial" side, as in Bayer et al.'s LDRB), the RV's
    t_RV outside it (the RV's free wall); the rule is discontinuous where the RV's free
    wall meets the LV's. g is the nodal (lumped L2) projection of ∇t."""

    owner = "the biventricle's"

    def __init__(self, ventricle: Biventricle, domain: Domain):
        import ufl

        from mefx.geometry.ventricle import check_regions
        from mefx.projection import LumpedProjection

        check_regions(domain, FACETS)
        mesh = domain.mesh
        V = dolfinx.fem.functionspace(mesh, ("Lagrange", 1))
        W = dolfinx.fem.functionspace(mesh, ("Lagrange", 1, (3,)))
        self.t_lv = _laplace(domain, V, ("lv_endocardium",), ("rv_endocardium", "epicardium"),
                             "lv")
        self.t_rv = _laplace(domain, V, ("rv_endocardium",), ("epicardium",), "rv")
        project = LumpedProjection(W)
        g_lv = project("g_lv", ufl.grad(self.t_lv), dolfinx.fem.Function(W, name="g_lv"))
        g_rv = project("g_rv", ufl.grad(self.t_rv), dolfinx.fem.Function(W, name="g_rv"))

        x = ufl.SpatialCoordinate(mesh)
        s, l = ventricle.lv_epi
        inside = ufl.le((x[0] ** 2 + x[1] ** 2) / s ** 2 + x[2] ** 2 / l ** 2, 1 + 1e-6)
        t = ufl.conditional(inside, self.t_lv, self.t_rv)
        g = ufl.as_vector([ufl.conditional(inside, g_lv[i], g_rv[i]) for i in range(3)])
        super().__init__(mesh, t, g, ventricle.helix_deg)
