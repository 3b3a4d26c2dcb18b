"""The structured truncated ellipsoid (``geometry.structured``) against closed forms: the
wall's volume, the cavity the endocardium closes with the base plane, the base's and the
surfaces' areas; no inverted cell; every exterior facet in a region; the same mesh on 1 and
2 ranks."""

import numpy as np
import pytest
import ufl
from mpi4py import MPI
from scipy import integrate

import dolfinx

from mefx.geometry import GeometryError
from mefx.geometry.structured import StructuredEllipsoid, cap_volume, family
from conftest import BIN, ROOT


def spheroid_area(a: float, c: float, z0: float) -> float:
    """The area of the spheroid (x² + y²)/a² + z²/c² = 1 below z = z0, as a surface of
    revolution: 2π ∫ ρ √(1 + ρ'²) dz with ρ = a √(1 − z²/c²), i.e.
    2π ∫ √(ρ² + (a² z / c²)²) dz (the integrand stays finite at the apex)."""
    return 2 * np.pi * integrate.quad(
        lambda z: np.sqrt(a * a * (1 - z * z / (c * c)) + (a * a * z / (c * c)) ** 2), -c, z0,
        epsabs=1e-13, epsrel=1e-13)[0]


def measures(shape: StructuredEllipsoid, comm=MPI.COMM_WORLD):
    """(wall volume, cavity volume, base / endo / epi areas, min over cells of min/max
    det J at a degree-6 rule and the vertices, exterior facets in no region)."""
    import basix

    domain = shape.domain(comm)
    mesh = domain.mesh
    md = {"quadrature_degree": 6}
    dx = ufl.dx(domain=mesh, metadata=md)
    ds = ufl.Measure("ds", domain=mesh, subdomain_data=domain.tags[2], metadata=md)
    total = lambda form: mesh.comm.allreduce(dolfinx.fem.assemble_scalar(dolfinx.fem.form(form)))  # noqa: E731
    X, N = ufl.SpatialCoordinate(mesh), ufl.FacetNormal(mesh)
    tag = {name: domain.regions[name][1][0] for name in ("base", "endo", "epi")}
    volume = total(1.0 * dx)
    # the cavity by the divergence theorem: its boundary is the endocardium (normal −N, N
    # the wall's outward one) and the lid z = base_z, radius ρ(base_z) of the endocardium
    a, c = shape.endo
    lid = shape.base_z * np.pi * a * a * (1 - shape.base_z ** 2 / c ** 2)
    cavity = (total(-ufl.dot(X, N) * ds(tag["endo"])) + lid) / 3
    areas = {name: total(1.0 * ds(t)) for name, t in tag.items()}
    points, _ = basix.make_quadrature(basix.CellType.tetrahedron, 6)
    points = np.vstack([points, np.eye(3), np.zeros((1, 3))])
    n = mesh.topology.index_map(3).size_local
    J = dolfinx.fem.Expression(ufl.JacobianDeterminant(mesh), points).eval(
        mesh, np.arange(n, dtype=np.int32)).reshape(n, -1)
    quality = mesh.comm.allreduce(float((J.min(1) / J.max(1)).min()) if n else 1.0, op=MPI.MIN)
    mesh.topology.create_connectivity(2, 3)
    exterior = dolfinx.mesh.exterior_facet_indices(mesh.topology)
    owned = exterior[exterior < mesh.topology.index_map(2).size_local]
    untagged = mesh.comm.allreduce(len(np.setdiff1d(owned, domain.tags[2].indices)))
    return volume, cavity, areas, quality, untagged


@pytest.fixture(scope="module")
def coarse_and_fine():
    return [(s, measures(s)) for s in (StructuredEllipsoid(1, 4, 8), StructuredEllipsoid(2, 8, 16))]


def test_the_wall_and_the_cavity_have_their_closed_form_volumes_converging_fast(coarse_and_fine):
    """Curved (second-order) cells on nodes the exact map places: the volumes' errors fall
    like h⁴ (measured 1.8e-3 → 1.0e-4 halving every size; straight cells would give h²)."""
    errors = []
    for shape, (volume, cavity, *_) in coarse_and_fine:
        wall = cap_volume(*shape.epi, shape.base_z) - cap_volume(*shape.endo, shape.base_z)
        assert shape.wall_volume() == pytest.approx(wall, rel=1e-14)
        assert wall == pytest.approx(3234.734, rel=1e-6)        # π(100·(…) − 49·(…)) by hand
        errors.append((abs(volume / wall - 1), abs(cavity / shape.cavity_volume() - 1)))
    assert errors[1][0] < 2e-4 and errors[1][1] < 2e-4
    assert errors[1][0] < errors[0][0] / 10 and errors[1][1] < errors[0][1] / 10


def test_the_base_and_the_curved_surfaces_have_their_areas(coarse_and_fine):
    shape, (*_, areas, quality, untagged) = coarse_and_fine[1]
    z0 = shape.base_z
    rho2 = lambda a, c: a * a * (1 - z0 * z0 / (c * c))              # noqa: E731
    assert areas["base"] == pytest.approx(np.pi * (rho2(*shape.epi) - rho2(*shape.endo)), rel=2e-4)
    assert areas["endo"] == pytest.approx(spheroid_area(*shape.endo, z0), rel=2e-4)
    assert areas["epi"] == pytest.approx(spheroid_area(*shape.epi, z0), rel=2e-4)


def test_no_cell_is_inverted_and_every_exterior_facet_is_in_a_region(coarse_and_fine):
    """det J of the curved map keeps its (positive) sign over each cell, the apex ring (a
    prism collapsed onto the axis) included; a facet the neighbours did not share (a
    diagonal cut two ways) would be exterior and in no region."""
    for _, (*_, quality, untagged) in coarse_and_fine:
        assert quality > 0.2
        assert untagged == 0


def test_the_apex_is_a_node_on_the_axis_and_the_regions_are_the_gmsh_ellipsoids():
    shape = family(1)
    x, cells = shape.arrays()
    for which in ("endo", "epi"):
        assert np.min(np.linalg.norm(x - shape.apex(which), axis=1)) < 1e-12
    assert cells.shape[1] == 10 and len(np.unique(cells)) == len(x)   # every node used
    assert set(shape.domain(MPI.COMM_SELF).regions) == {"wall", "base", "endo", "epi"}
    with pytest.raises(GeometryError, match="n_v >= 3"):
        StructuredEllipsoid(1, 4, 2)


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="starts its own 2-rank run")
def test_two_ranks_build_the_same_mesh():
    """The mesh built on rank 0 and partitioned: the same volume, areas and facet counts on
    2 ranks as on 1."""
    import json
    import subprocess
    import sys

    code = ("import sys; sys.path.insert(0, 'tests'); import mefx, json; from mpi4py import MPI; "
            "from test_structured_ellipsoid "
            "import measures; from mefx.geometry.structured import StructuredEllipsoid as S; "
            "v, c, a, q, u = measures(S(2, 8, 16)); "
            "MPI.COMM_WORLD.rank or print(json.dumps([v, c, a, q, u]))")
    out = subprocess.run([str(BIN / "mpiexec"), "-n", "2", sys.executable, "-c", code],
                         capture_output=True, text=True, timeout=300, check=True, cwd=ROOT)
    v, c, a, q, u = json.loads(out.stdout.strip().splitlines()[-1])
    v1, c1, a1, q1, u1 = measures(StructuredEllipsoid(2, 8, 16), MPI.COMM_SELF)
    assert v == pytest.approx(v1, rel=1e-12) and c == pytest.approx(c1, rel=1e-12)
    assert a == pytest.approx(a1, rel=1e-12) and u == u1 == 0


def test_a_graded_mesh_keeps_the_volume_and_shortens_the_cells_at_both_ends():
    """g(s) = s − (γ/2π) sin 2πs moves nodes along the meridian only: the same wall, the
    first and last rings (1 − γ) times as long in s as the uniform grid's."""
    graded = StructuredEllipsoid(2, 8, 16, grading=0.5)
    volume, cavity, *_ = measures(graded)
    # measured 2.0e-4 (the uniform grid 1.0e-4: its longest cells are shorter)
    assert volume == pytest.approx(graded.wall_volume(), rel=4e-4)
    assert cavity == pytest.approx(graded.cavity_volume(), rel=4e-4)
    x = graded.map(np.zeros(3), np.array([0.0, 1 / 8, 1.0]), np.zeros(3))
    uniform = StructuredEllipsoid(2, 8, 16).map(np.zeros(3), np.array([0.0, 1 / 8, 1.0]), np.zeros(3))
    assert np.linalg.norm(x[1] - x[0]) < 0.6 * np.linalg.norm(uniform[1] - uniform[0])
    assert x[2] == pytest.approx(uniform[2], abs=1e-12)             # the base stays at z = 5
    with pytest.raises(GeometryError, match="grading"):
        StructuredEllipsoid(grading=1.0)


def test_the_mirrored_split_is_conforming_and_keeps_the_volume():
    """``split="reflected"`` (the Kuhn split mirrored in every axis whose cell index is
    odd): each shared face cut the same way from both sides, so no interior facet is left
    exterior and unmarked, and the same wall to the same accuracy as the plain split."""
    plain, mirrored = StructuredEllipsoid(2, 8, 16), StructuredEllipsoid(2, 8, 16, split="reflected")
    assert not np.array_equal(plain.arrays()[1], mirrored.arrays()[1])
    volume, cavity, areas, quality, untagged = measures(mirrored)
    assert untagged == 0 and quality > 0.2
    assert volume == pytest.approx(mirrored.wall_volume(), rel=2e-4)
    assert cavity == pytest.approx(mirrored.cavity_volume(), rel=2e-4)
    with pytest.raises(GeometryError, match="split"):
        StructuredEllipsoid(split="freudenthal")
