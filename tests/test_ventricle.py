"""The left ventricle (mefx.geometry.ventricle): its surfaces lie where the ellipsoids are,
its cavity volume against the closed form of the truncated ellipsoid and under
displacements whose effect on the volume is known exactly, and its fibres against the
mesh's own normals and the stated helix angles."""

import math

import numpy as np
import pytest
from mpi4py import MPI

import dolfinx

from mefx.geometry.domain import Domain, GeometryError
from mefx.geometry.ventricle import (CavityVolume, HelixFibres, LeftVentricle, cavity_volume,
                                     check_regions)

LV = LeftVentricle(h=0.25, order=2)


@pytest.fixture(scope="module")
def domain():
    return LV.domain(MPI.COMM_WORLD)


def closed_form(rs, rl, zb, a=0.0):
    """π r_s² ∫_{−r_l}^{z_b} (1 − z²/r_l²)(1 + 2 a z) dz: the cavity, and the cavity
    mapped by z → z + a z² (its Jacobian 1 + 2 a z), integrated by hand."""
    def F(z):
        return (z - z ** 3 / (3 * rl ** 2)) + a * (z ** 2 - z ** 4 / (2 * rl ** 2))
    return math.pi * rs ** 2 * (F(zb) - F(-rl))


def region_points(domain, name):
    """The geometry nodes (P2: vertices and edge midpoints) on the facets of a region."""
    mesh = domain.mesh
    _, facets = domain.region(name)
    mesh.topology.create_connectivity(2, 3)
    nodes = dolfinx.mesh.entities_to_geometry(mesh, 2, facets, False)
    return mesh.geometry.x[np.unique(nodes.ravel())]


def test_the_three_surfaces_lie_on_the_ellipsoids_and_the_base_plane(domain):
    for name in ("endocardium", "epicardium", "base", "wall"):
        assert name in domain.regions
    for name, (rs, rl) in (("endocardium", LV.endo), ("epicardium", LV.epi)):
        x = region_points(domain, name)
        assert len(x) > 50
        level = x[:, 0] ** 2 / rs ** 2 + x[:, 1] ** 2 / rs ** 2 + x[:, 2] ** 2 / rl ** 2
        assert np.abs(level - 1).max() < 1e-3, name     # curved cells: nodes on the surface
        assert x[:, 2].max() == pytest.approx(LV.base_z, abs=1e-9)
    x = region_points(domain, "base")
    assert np.abs(x[:, 2] - LV.base_z).max() < 1e-9


def test_reference_cavity_volume_matches_the_truncated_ellipsoid(domain):
    """Curved (second-order) cells: within 0.5 % (in fact ~1e-4 at h = 0.25 cm); straight
    cells miss it by percent."""
    exact = closed_form(*LV.endo, LV.base_z)
    assert exact == pytest.approx(LV.cavity_volume(), rel=1e-14)
    V = cavity_volume(domain)
    assert V == pytest.approx(exact, rel=5e-3)
    assert abs(V / exact - 1) < 1e-3
    V1 = cavity_volume(LeftVentricle(h=0.25, order=1).domain(MPI.COMM_WORLD))
    assert abs(V1 / exact - 1) > 10 * abs(V / exact - 1)


def displaced(domain, f):
    mesh = domain.mesh
    W = dolfinx.fem.functionspace(mesh, ("Lagrange", 2, (3,)))
    u = dolfinx.fem.Function(W)
    u.interpolate(f)
    return u


def test_volume_under_known_displacements(domain):
    """u = εX: (1 + ε)³ V0; u = (εx, εy, 0): (1 + ε)² V0; a rigid translation and a rigid
    rotation: V0 — all to round-off (the maps are exact in P2, the formula exact for a
    planar base)."""
    V0 = cavity_volume(domain)
    W = dolfinx.fem.functionspace(domain.mesh, ("Lagrange", 2, (3,)))
    u = dolfinx.fem.Function(W)
    volume = CavityVolume(domain, u)
    assert volume() == pytest.approx(V0, rel=1e-13)                        # u = 0
    eps = 0.07
    u.interpolate(lambda x: eps * x)
    assert volume() == pytest.approx((1 + eps) ** 3 * V0, rel=1e-12)
    u.interpolate(lambda x: np.vstack([eps * x[0], eps * x[1], 0 * x[2]]))
    assert volume() == pytest.approx((1 + eps) ** 2 * V0, rel=1e-12)
    u.interpolate(lambda x: np.vstack([0.3 + 0 * x[0], -0.2 + 0 * x[1], 0.45 + 0 * x[2]]))
    assert volume() == pytest.approx(V0, rel=1e-12)
    c, s = math.cos(0.4), math.sin(0.4)                                    # about the x axis
    u.interpolate(lambda x: np.vstack([0 * x[0], (c - 1) * x[1] - s * x[2],
                                       s * x[1] + (c - 1) * x[2]]))
    assert volume() == pytest.approx(V0, rel=1e-12)
    c0 = CavityVolume(domain).centroid()                               # the base moved with it
    assert volume.centroid() == pytest.approx([c0[0], c * c0[1] - s * c0[2],
                                               s * c0[1] + c * c0[2]], rel=1e-12, abs=1e-12)
    assert c0 == pytest.approx([0, 0, LV.base_z], abs=1e-6)


def test_volume_under_a_nonuniform_stretch_matches_its_closed_form(domain):
    """z → z + a z² (the base stays a plane): the ratio to the reference against the
    ellipsoid's closed form, within the P2 interpolation error of u."""
    a = 0.08
    u = displaced(domain, lambda x: np.vstack([0 * x[0], 0 * x[1], a * x[2] ** 2]))
    ratio = cavity_volume(domain, u) / cavity_volume(domain)
    exact = closed_form(*LV.endo, LV.base_z, a) / closed_form(*LV.endo, LV.base_z)
    assert exact < 0.95                                            # a real change
    assert ratio == pytest.approx(exact, rel=1e-3)


def test_deformed_volume_equals_the_deformed_cavity_meshs(domain):
    """A smooth non-linear displacement (shear, twist-like and bulging terms; the base
    stays the plane it was, u_z ∝ z − z_b there), given as a UFL expression so neither
    side interpolates it: the surface integral on the wall's mesh against ∫ det F dx over
    a mesh of the cavity itself — within 1e-5 (the two meshes' endocardia are meshed
    apart), while the volume changes by 10 %."""
    import ufl

    zb = LV.base_z

    def u_of(mesh):
        x = ufl.SpatialCoordinate(mesh)
        return ufl.as_vector([0.1 * x[0] * x[2] ** 2 + 0.05 * x[1],
                              0.08 * x[1] * ufl.sin(x[2]) - 0.05 * x[0],
                              (x[2] - zb) * (0.15 * (x[0] ** 2 + x[1] ** 2) + 0.05)])

    cavity = LV.cavity_domain(MPI.COMM_WORLD)
    F = ufl.Identity(3) + ufl.grad(u_of(cavity.mesh))
    meshed = MPI.COMM_WORLD.allreduce(dolfinx.fem.assemble_scalar(dolfinx.fem.form(
        ufl.det(F) * ufl.dx(domain=cavity.mesh))), op=MPI.SUM)
    V = cavity_volume(domain, u_of(domain.mesh))
    assert V == pytest.approx(meshed, rel=1e-5)
    assert V / cavity_volume(domain) > 1.09


def test_fibres_follow_the_rule_and_the_meshs_own_normals(domain):
    fib = LV.fibres()
    # on the endocardium the sheet direction s0 is the surface normal: against the normals
    # of the mesh's own facets (the cross product of their vertices), pointing out of the wall
    mesh = domain.mesh
    _, facets = domain.region("endocardium")
    verts = dolfinx.mesh.entities_to_geometry(mesh, 2, facets, False)[:, :3]
    p = mesh.geometry.x[verts]
    normal = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    centre = p.mean(axis=1)
    f0, s0, n0 = fib.arrays(centre)
    cos = np.abs(np.sum(normal * s0, axis=1))
    # (flat facets on a curved surface: within a few degrees, the worst near the apex)
    assert np.median(cos) > 0.999 and np.percentile(cos, 2) > 0.99 and cos.min() > 0.95
    # orthonormal everywhere in the wall, and the helix angle as stated at both surfaces
    V = dolfinx.fem.functionspace(mesh, ("Lagrange", 1))
    x = V.tabulate_dof_coordinates()
    f0, s0, n0 = fib.arrays(x)
    Q = np.stack([f0, s0, n0], axis=1)
    assert np.abs(Q @ Q.transpose(0, 2, 1) - np.eye(3)).max() < 1e-12
    for name, angle in (("endocardium", 60.0), ("epicardium", -60.0)):
        y = region_points(domain, name)
        y = y[np.hypot(y[:, 0], y[:, 1]) > 0.3]                 # away from the apex
        f = fib.arrays(y)[0]
        e_c = np.column_stack([-y[:, 1], y[:, 0], 0 * y[:, 0]])
        e_c /= np.linalg.norm(e_c, axis=1)[:, None]
        along = f @ np.array([0, 0, 1.0])                          # rises towards the base
        helix = np.degrees(np.arctan2(np.sign(along) * np.linalg.norm(
            f - np.sum(f * e_c, axis=1)[:, None] * e_c, axis=1), np.sum(f * e_c, axis=1)))
        assert np.abs(helix - angle).max() < 0.5, name


def test_helix_fibres_as_functions(domain):
    V = dolfinx.fem.functionspace(domain.mesh, ("Lagrange", 1))
    f0, s0, n0 = LV.fibres().build(V)
    a = f0.x.array.reshape(-1, 3)
    assert np.allclose(np.linalg.norm(a, axis=1), 1.0)


def one_line_error(call, field: str) -> str:
    """``call()`` raises a GeometryError of one line that names ``field``; returns it."""
    with pytest.raises(GeometryError) as e:
        call()
    text = str(e.value)
    assert "\n" not in text, text
    assert field in text, text
    return text


@pytest.mark.parametrize("kwargs, field", [
    (dict(helix_deg=(200.0, -60.0)), "ventricle.helix_deg[0]"),
    (dict(helix_deg=(60.0, math.nan)), "ventricle.helix_deg[1]"),
    (dict(helix_deg=(60.0, -180.5)), "ventricle.helix_deg[1]"),
    (dict(helix_deg=(60.0,)), "ventricle.helix_deg"),
    (dict(epi=(0.6, 2.0)), "ventricle.epi"),                 # no wall at the equator
    (dict(epi=(1.0, 1.7)), "ventricle.epi"),                 # none at the apex
    (dict(endo=(0.7, -1.7)), "ventricle.endo"),
    (dict(epi=(1.0, math.inf)), "ventricle.epi"),
    (dict(base_z=1.8), "ventricle.base_z"),                  # above the cavity
    (dict(base_z=1.7), "ventricle.base_z"),
    (dict(base_z=-1.7), "ventricle.base_z"),                 # at the apex
    (dict(base_z=math.nan), "ventricle.base_z"),
    (dict(h=0.0), "ventricle.h"),
    (dict(h=-0.1), "ventricle.h"),
    (dict(h=math.nan), "ventricle.h"),
    (dict(h=1.0), "ventricle.h"),                            # the size of the ventricle
    (dict(order=3), "ventricle.order"),
    (dict(order=True), "ventricle.order")])
def test_impossible_ventricles_are_refused_naming_the_field(kwargs, field):
    one_line_error(lambda: LeftVentricle(**kwargs), field)


def test_sizes_at_the_edge_of_sense_are_accepted():
    LeftVentricle(base_z=-1.69, h=0.99, helix_deg=(180.0, -180.0), order=1)
    LeftVentricle(epi=(np.float64(0.71), 1.71), h=np.float64(0.3))


def test_wall_thickness_is_stated_in_the_refusal():
    text = one_line_error(lambda: LeftVentricle(epi=(0.6, 2.0)), "ventricle.epi")
    assert "-0.1 cm thick at the equator" in text and "0.3 cm at the apex" in text


def test_fibre_angles_outside_180_are_refused():
    one_line_error(lambda: HelixFibres(helix_deg=(60.0, -190.0)), "fibres.helix_deg[1]")
    one_line_error(lambda: HelixFibres(helix_deg=(math.inf, 0.0)), "fibres.helix_deg[0]")
    one_line_error(lambda: HelixFibres(epi=(0.5, 2.0)), "fibres.epi")


def test_a_mesh_without_the_regions_is_refused_naming_them(domain):
    bare = Domain(domain.mesh, "some\nmesh", domain.tags, {"wall": domain.regions["wall"]})
    text = one_line_error(lambda: check_regions(bare), "missing endocardium, epicardium, base")
    assert "some mesh" in text and "(it has wall)" in text
    one_line_error(lambda: cavity_volume(bare), "missing endocardium")
    # named but empty: a tag no facet carries
    empty = Domain(domain.mesh, "m", domain.tags, {**domain.regions, "base": (2, (999,))})
    text = one_line_error(lambda: check_regions(empty), "missing base (named, but no entity")
    assert "endocardium (" not in text
    check_regions(domain)                                    # the real one has all three


def test_an_unloaded_holzapfel_ogden_ventricle_stays_at_rest_and_its_fibres_unstretched():
    """No pressure, no T_a: u = 0 solves the solid exactly, and λ = |F f0| = 1 everywhere.
    Both fail where the fibre triad is only renormalised per vector (an interpolated sheet
    with a part along f gives I_8fs ≠ 0: the wall moved 0.12 mm) or where the lumped mass
    and the projection integrate with different rules on curved cells (λ = 1 ± 2e-4)."""
    from mefx.feedback import solid_fibres
    from mefx.projection import LumpedProjection
    from mefx.solid import (ActiveStress, CardiacModel, Fixed, HolzapfelOgden, Pressure, Solid,
                            SolverPolicy)

    lv = LeftVentricle(h=0.4, order=2)
    d = lv.domain(MPI.COMM_WORLD)
    fibres = solid_fibres(lv.fibres(), d.mesh)
    V = dolfinx.fem.functionspace(d.mesh, ("Lagrange", 1))
    solid = Solid(d, CardiacModel(HolzapfelOgden(), ActiveStress("fibre")),
                  [Pressure("endocardium", 1.0), Fixed("base")], SolverPolicy(), fibres=fibres,
                  V1=V)
    lam = LumpedProjection(V)("lambda", solid.fibre_stretch, dolfinx.fem.Function(V))
    assert np.abs(lam.x.array - 1.0).max() < 1e-12
    solid.solve(0.0, t=0.0)
    assert np.abs(solid.displacement().x.array).max() < 1e-12
