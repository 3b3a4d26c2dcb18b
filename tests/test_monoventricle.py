"""The elastodynamics benchmark's monoventricle, built by mefx's gmsh shell: its cavity
against the closed form of a truncated ellipsoid, its regions on the surfaces of the
definition (the conical base included), the tracked points in the wall, and its fibres'
helix angle on the endocardium and the epicardium."""

import math

import numpy as np
import pytest
from mpi4py import MPI

import dolfinx
from mefx.geometry.domain import GeometryError
from mefx.geometry.monoventricle import (FROM_BENCHMARK, POINTS, AxialCavityVolume,
                                         Monoventricle)
from mefx.geometry.ventricle import HelixFibres

MONO = Monoventricle(h=0.01, order=2)


@pytest.fixture(scope="module")
def built():
    domain = MONO.domain(MPI.COMM_SELF)
    V = dolfinx.fem.functionspace(domain.mesh, ("Lagrange", 1))
    return domain, V, MONO.fibres(domain).build(V)


def region_nodes(domain, V, name) -> np.ndarray:
    return np.unique(domain.region_dofs(V, name))


def test_the_cavity_is_the_truncated_ellipsoids(built):
    """π r_s² [(x_b + r_l) − (x_b³ + r_l³)/(3 r_l²)] with x_b = r_l 5/17: 168.29 mL; the
    curved P2 mesh at h = 1 cm within 0.05 % (measured 0.02 %); the reference volume the
    benchmark's codes report (median 167.58 mL on the linear 5 mm mesh) is that low."""
    domain, _, _ = built
    rs, rl = MONO.endo
    xb = rl * 5 / 17
    exact = math.pi * rs ** 2 * ((xb + rl) - (xb ** 3 + rl ** 3) / (3 * rl ** 2))
    assert MONO.cavity_volume() == pytest.approx(exact, rel=1e-14)
    assert exact * 1e6 == pytest.approx(168.286, abs=1e-3)
    assert AxialCavityVolume(domain)() == pytest.approx(exact, rel=5e-4)


def test_its_regions_are_the_definitions_surfaces(built):
    domain, V, _ = built
    x = V.tabulate_dof_coordinates()
    rho = np.hypot(x[:, 1], x[:, 2])
    (s0, l0), (s1, l1) = MONO.endo, MONO.epi
    for name, (rs, rl) in (("endo", MONO.endo), ("epi", MONO.epi)):
        p = region_nodes(domain, V, name)
        assert len(p) > 50
        # OCC holds the dilated sphere as a B-spline, to ~2e-7
        np.testing.assert_allclose(rho[p] ** 2 / rs ** 2 + x[p, 0] ** 2 / rl ** 2, 1, atol=1e-6)
    xe, xp = l0 * 5 / 17, l1 * 5 / 20                       # the rims: 26.47 and 24.25 mm
    re, rp = s0 * math.sqrt(1 - (5 / 17) ** 2), s1 * math.sqrt(1 - (5 / 20) ** 2)
    b = region_nodes(domain, V, "base")
    assert len(b) > 10
    np.testing.assert_allclose(x[b, 0], xe + (rho[b] - re) * (xp - xe) / (rp - re), atol=1e-9)
    assert rho[b].min() == pytest.approx(re, abs=1e-8)
    assert rho[b].max() == pytest.approx(rp, abs=1e-8)
    assert x[:, 0].min() == pytest.approx(-l1) and x[:, 0].max() == pytest.approx(xe)
    assert domain.regions["endocardium"] == domain.regions["endo"]
    assert len(domain.region("wall")[1]) == domain.mesh.topology.index_map(3).size_local
    # p0 0.11 mm below the base, p1 on the equator: both in the wall
    tree = dolfinx.geometry.bb_tree(domain.mesh, 3)
    points = np.array(list(POINTS.values()))
    cells = dolfinx.geometry.compute_colliding_cells(
        domain.mesh, dolfinx.geometry.compute_collisions_points(tree, points), points)
    assert all(len(cells.links(i)) > 0 for i in range(len(points)))


def benchmark_frame(x, rs, rl):
    """e_μ (towards the apex), e_θ (about +x) and the outward normal of the ellipsoid
    (rs, rl) at its points x, as the definition writes them."""
    rho = np.hypot(x[:, 1], x[:, 2])
    mu = np.arctan2(rho / rs, x[:, 0] / rl)
    theta = np.arctan2(x[:, 2], x[:, 1])
    e_mu = np.column_stack([-rl * np.sin(mu), rs * np.cos(mu) * np.cos(theta),
                            rs * np.cos(mu) * np.sin(theta)])
    e_theta = np.column_stack([0 * mu, -np.sin(theta), np.cos(theta)])
    normal = np.column_stack([x[:, 0] / rl ** 2, x[:, 1] / rs ** 2, x[:, 2] / rs ** 2])
    return [v / np.linalg.norm(v, axis=1, keepdims=True) for v in (e_mu, e_theta, normal)]


@pytest.mark.parametrize("surface, alpha", [("endo", -60.0), ("epi", 60.0)])
def test_the_fibres_turn_from_minus_to_plus_60_degrees(built, surface, alpha):
    """On each surface (t = 0, 1) the helix angle atan2(f·e_μ, f·e_θ) is the definition's,
    the sheet normal is the surface's outward normal and the sheet lies in the wall, ⊥ f;
    and the field is mefx's HelixFibres rule (+60° at the endocardium with e_l towards the
    base) turned into the benchmark's frame."""
    domain, V, (f, s, n) = built
    x = V.tabulate_dof_coordinates()
    p = region_nodes(domain, V, surface)
    p = p[np.hypot(x[p, 1], x[p, 2]) > 1e-3]                 # off the apex
    x = x[p]
    f, s, n = (v.x.array.reshape(-1, 3)[p] for v in (f, s, n))
    e_mu, e_theta, normal = benchmark_frame(x, *getattr(MONO, surface))
    angle = np.degrees(np.arctan2(np.sum(f * e_mu, 1), np.sum(f * e_theta, 1)))
    np.testing.assert_allclose(angle, alpha, atol=1e-6)
    np.testing.assert_allclose(np.sum(n * normal, 1), 1, atol=1e-9)
    np.testing.assert_allclose(np.sum(s * normal, 1), 0, atol=1e-9)
    np.testing.assert_allclose(np.sum(s * f, 1), 0, atol=1e-9)
    helix = HelixFibres(MONO.endo, MONO.epi, (60.0, -60.0)).arrays(x[:, FROM_BENCHMARK])[0]
    np.testing.assert_allclose(helix[:, [2, 0, 1]], f, atol=1e-6)


def test_the_wall_coordinate_is_harmonic_between_zero_and_one(built):
    domain, _, _ = built
    t = MONO.fibres(domain).wall_coordinate.x.array
    assert t.min() == pytest.approx(0.0, abs=1e-12) and t.max() == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("kwargs, message", [
    ({"base_cos": (0.3, 0.9)}, r"^monoventricle\.base_cos \(0\.3, 0\.9\): the epicardial rim"),
    ({"base_cos": (1.0, 0.25)}, r"^monoventricle\.base_cos must be two cosines"),
    ({"h": 0.04}, r"^monoventricle\.h \(0\.04 m\) must be smaller"),
    ({"order": 3}, r"^monoventricle\.order must be 1 or 2"),
    ({"epi": (0.02, 0.097)}, r"^monoventricle\.epi"),
])
def test_bad_shapes_are_refused_naming_the_field(kwargs, message):
    with pytest.raises(GeometryError, match=message):
        Monoventricle(**kwargs)


@pytest.mark.parametrize("base_z_epi", [4.0, 6.0], ids=["narrowing up", "widening up"])
def test_the_shell_cuts_its_base_on_the_cone_through_both_rims(base_z_epi):
    """TruncatedEllipsoid's conical base, both ways up (Land's shell, mm): every base node
    on the line from the endocardial rim (z = 5) to the epicardial one."""
    from mefx.geometry.shapes import TruncatedEllipsoid

    shell = TruncatedEllipsoid(h=3.0, base_z_epi=base_z_epi)
    domain = shell.domain(MPI.COMM_SELF)
    V = dolfinx.fem.functionspace(domain.mesh, ("Lagrange", 1))
    x = V.tabulate_dof_coordinates()
    b = region_nodes(domain, V, "base")
    rho = np.hypot(x[b, 0], x[b, 1])
    re, rp = 7.0 * math.sqrt(1 - (5 / 17) ** 2), 10.0 * math.sqrt(1 - (base_z_epi / 20) ** 2)
    np.testing.assert_allclose(x[b, 2], 5.0 + (rho - re) * (base_z_epi - 5.0) / (rp - re),
                               atol=1e-9)
    assert rho.min() == pytest.approx(re, abs=1e-6) and rho.max() == pytest.approx(rp, abs=1e-6)
    assert x[:, 2].max() == pytest.approx(max(5.0, base_z_epi))
    with pytest.raises(GeometryError, match=r"^TruncatedEllipsoid\.base_z_epi must cut the "
                                            r"epicardium, between -20 and 20 \(got 21\.0\)$"):
        TruncatedEllipsoid(base_z_epi=21.0)


def test_the_axial_cavity_volume_follows_an_affine_motion(built):
    """x = A X + b with A's first row (a, 0, 0): the rim's plane stays normal to x, so the
    deformed cavity is det A times the reference one (of this mesh, to round-off); a tilt
    of that plane (A_xy ≠ 0) is what the formula does not close."""
    domain, _, _ = built
    W = dolfinx.fem.functionspace(domain.mesh, ("Lagrange", 2, (3,)))
    u = dolfinx.fem.Function(W)
    cavity, ref = AxialCavityVolume(domain, u), AxialCavityVolume(domain)()
    A = np.array([[0.9, 0.0, 0.0], [0.1, 1.1, 0.05], [-0.2, 0.03, 0.95]])
    b = np.array([0.004, -0.002, 0.001])
    u.interpolate(lambda X: (A - np.eye(3)) @ X + b[:, None])
    assert cavity() == pytest.approx(np.linalg.det(A) * ref, rel=1e-12)
    A[0, 1] = 0.2
    u.interpolate(lambda X: (A - np.eye(3)) @ X + b[:, None])
    assert abs(cavity() / (np.linalg.det(A) * ref) - 1) > 1e-3


PARTITIONED = """
import json, sys
from pathlib import Path
from mpi4py import MPI
import dolfinx
from mefx.analysis.points import PointProbe
from mefx.geometry.monoventricle import POINTS, AxialCavityVolume, Monoventricle

mono = Monoventricle(h=0.01, order=2)
domain = mono.domain(MPI.COMM_WORLD)
V = dolfinx.fem.functionspace(domain.mesh, ("Lagrange", 1))
field = mono.fibres(domain)
probe = PointProbe(domain.mesh, list(POINTS.values()), list(POINTS))
out = {"volume": AxialCavityVolume(domain)(),
       "t": probe(field.wall_coordinate).ravel().tolist(),
       "f0": probe(field.build(V)[0]).tolist()}
if MPI.COMM_WORLD.rank == 0:
    (Path(sys.argv[1]) / "mono.json").write_text(json.dumps(out))
"""


def test_two_ranks_build_the_same_ventricle_and_fibres(tmp_path):
    """The cavity, the wall coordinate and f0 at p0 and p1 on 2 ranks as on 1 (the
    Laplace solve to 1e-12): the fibres at the benchmark's points do not depend on the
    partition."""
    import json

    from conftest import script_on_ranks

    script_on_ranks(PARTITIONED, tmp_path, ranks=1)
    serial = json.loads((tmp_path / "mono.json").read_text())
    script_on_ranks(PARTITIONED, tmp_path, ranks=2)
    parallel = json.loads((tmp_path / "mono.json").read_text())
    assert parallel["volume"] == pytest.approx(serial["volume"], rel=1e-12)
    np.testing.assert_allclose(parallel["t"], serial["t"], atol=1e-8)
    np.testing.assert_allclose(parallel["f0"], serial["f0"], atol=1e-8)
    assert all(0.2 < t < 0.8 for t in serial["t"])          # both mid-wall
