"""The biventricle (mefx.geometry.biventricle): its regions lie on the ellipsoids they are
named for, each cavity's meshed volume converges to a reference computed without the mesh
(the LV's closed form; the RV's by quadrature, itself checked where a closed form exists),
the same volumes on two ranks, the Laplace-rule fibres unit, orthonormal, tangent to the
wall with the stated helix angles, and bad input refused by field."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from mpi4py import MPI

import dolfinx

from conftest import BIN, ROOT
from mefx.geometry.biventricle import FACETS, Biventricle, _rv_volume
from mefx.geometry.domain import GeometryError
from mefx.geometry.ventricle import CavityVolume

BV = Biventricle(h=0.5, order=2)


@pytest.fixture(scope="module")
def domain():
    return BV.domain(MPI.COMM_WORLD)


def region_points(domain, name):
    """The geometry nodes on the facets of a region (this rank's)."""
    mesh = domain.mesh
    _, facets = domain.region(name)
    mesh.topology.create_connectivity(2, 3)
    nodes = dolfinx.mesh.entities_to_geometry(mesh, 2, facets, False)
    return mesh.geometry.x[np.unique(nodes.ravel())]


def spheroid_cap(rs, rl, zb):
    """π r_s² ∫_{−r_l}^{z_b} (1 − z²/r_l²) dz, by hand."""
    return math.pi * rs ** 2 * ((zb + rl) - (zb ** 3 + rl ** 3) / (3 * rl ** 2))


def test_every_region_is_there_and_lies_on_its_surfaces(domain):
    comm = MPI.COMM_WORLD
    for name in (*FACETS, "wall"):
        assert comm.allreduce(len(domain.region(name)[1])) > 0, name
    assert domain.region("wall")[0] == 3 and domain.region("base")[0] == 2
    tol = 2e-3                        # curved cells: nodes on the surface
    L = BV.levels(region_points(domain, "lv_endocardium"))
    assert np.abs(L["lv_endo"] - 1).max() < tol
    # the RV cavity: its free wall on the RV's inner ellipsoid, the septum's RV face on the
    # LV's epicardial spheroid inside it; both faces present
    L = BV.levels(region_points(domain, "rv_endocardium"))
    free, septum = np.abs(L["rv_endo"] - 1) < tol, np.abs(L["lv_epi"] - 1) < tol
    assert np.all(free | septum) and free.sum() > 30 and septum.sum() > 30
    assert np.all(L["rv_endo"][septum] < 1 + tol)
    L = BV.levels(region_points(domain, "epicardium"))
    lv, rv = np.abs(L["lv_epi"] - 1) < tol, np.abs(L["rv_epi"] - 1) < tol
    assert np.all(lv | rv) and lv.sum() > 30 and rv.sum() > 30
    assert np.all(L["rv_endo"][lv & ~rv] > 1 - tol)          # not the septum's RV face
    x = region_points(domain, "base")
    assert np.abs(x[:, 2] - BV.base_z).max() < 1e-9
    for name in ("lv_endocardium", "rv_endocardium", "epicardium"):
        assert region_points(domain, name)[:, 2].max() == pytest.approx(BV.base_z, abs=1e-9)
    # every curved cell keeps a positive Jacobian (the RV's corners at the septum included):
    # min det J 0.027 at h = 0.6 cm, 0.016 at 0.4, 0.006 at 0.3
    import basix
    import ufl

    mesh = domain.mesh
    points, _ = basix.make_quadrature(mesh.basix_cell(), 4)
    cells = np.arange(mesh.topology.index_map(3).size_local, dtype=np.int32)
    J = dolfinx.fem.Expression(ufl.JacobianDeterminant(mesh), points).eval(mesh, cells)
    assert comm.allreduce(float(J.min()), op=MPI.MIN) > 0


def test_the_rv_quadrature_gives_the_closed_forms_where_they_exist():
    """The RV's volume code against two shapes whose volume is known by hand: an RV far
    from the LV (no overlap: the ellipsoid's cap, π a_x a_y [...]) and an RV about the LV's
    axis holding the LV's epicardium whole below the base (the difference of two caps)."""
    rv, zb, lv = (2.6, 1.9, 3.8), 1.0, (1.5, 3.0)
    cap = math.pi * rv[0] * rv[1] * ((zb + rv[2]) - (zb ** 3 + rv[2] ** 3) / (3 * rv[2] ** 2))
    assert _rv_volume(rv, 10.0, lv, zb) == pytest.approx(cap, rel=1e-12)
    inner = spheroid_cap(*lv, zb)
    assert _rv_volume(rv, 0.0, lv, zb) == pytest.approx(cap - inner, rel=1e-10)
    assert BV.cavity_volume("lv") == pytest.approx(spheroid_cap(*BV.lv_endo, BV.base_z),
                                                   rel=1e-14)


def test_each_cavitys_meshed_volume_converges_to_its_reference(domain):
    """CavityVolume closing the named endocardium with the base plane, on curved cells at
    h = 0.5 and 0.35 cm: within 1e-4 and 2e-5, the error falling by more than 1.8 (the
    cells' O(h³) gives 2.9; measured 4.1 for the LV, 2.6 for the RV)."""
    fine = Biventricle(h=0.35, order=2).domain(MPI.COMM_WORLD)
    for which in ("lv", "rv"):
        ref = BV.cavity_volume(which)
        coarse, finer = (abs(CavityVolume(d, region=f"{which}_endocardium")() / ref - 1)
                         for d in (domain, fine))
        assert coarse < 1e-4 and finer < 2e-5, (which, coarse, finer)
        assert coarse / finer > 1.8, (which, coarse, finer)
    # the LV's cavity is not the RV's: each region closes its own
    assert BV.cavity_volume("rv") < 0.6 * BV.cavity_volume("lv")
    with pytest.raises(GeometryError, match="missing endocardium"):
        CavityVolume(domain)                      # the default is still the LV's region name
    assert CavityVolume(domain, endocardium="rv_endocardium")() == \
        CavityVolume(domain, region="rv_endocardium")()
    with pytest.raises(GeometryError, match="name two cavities"):
        CavityVolume(domain, endocardium="lv_endocardium", region="rv_endocardium")


def test_a_dilation_scales_each_cavity_by_the_cube(domain):
    """u = εX moves the base plane to z_b (1 + ε): each cavity's volume (1 + ε)³ V0."""
    W = dolfinx.fem.functionspace(domain.mesh, ("Lagrange", 2, (3,)))
    u = dolfinx.fem.Function(W)
    eps = 0.05
    u.interpolate(lambda x: eps * x)
    for which in ("lv", "rv"):
        V0 = CavityVolume(domain, region=f"{which}_endocardium")()
        assert CavityVolume(domain, u, region=f"{which}_endocardium")() == pytest.approx(
            (1 + eps) ** 3 * V0, rel=1e-12)


@pytest.fixture(scope="module")
def fibres(domain):
    return BV.fibres(domain)


def helix_angles(x, f, normal):
    """The angle (degrees) of f from the circumferential direction on the surface of
    normal N: e_c = ẑ × N/|·|, e_l = N × e_c."""
    e_c = np.cross([0.0, 0.0, 1.0], normal)
    e_c /= np.linalg.norm(e_c, axis=1)[:, None]
    e_l = np.cross(normal, e_c)
    return np.degrees(np.arctan2(np.sum(f * e_l, 1), np.sum(f * e_c, 1)))


def test_fibres_are_unit_orthonormal_and_tangent_to_the_wall_at_the_stated_angles(domain, fibres):
    V = dolfinx.fem.functionspace(domain.mesh, ("Lagrange", 1))
    f0, s0, n0 = (a.x.array.reshape(-1, 3) for a in fibres.build(V))
    for a in (f0, s0, n0):
        assert np.abs(np.linalg.norm(a, axis=1) - 1).max() < 1e-12
    assert np.abs(np.sum(f0 * s0, 1)).max() < 1e-12 and np.abs(np.sum(f0 * n0, 1)).max() < 1e-12
    for f in (fibres.at_quadrature(domain.mesh, 4)[0],
              fibres.build(dolfinx.fem.functionspace(domain.mesh, ("Lagrange", 2)))[0]):
        assert np.abs(np.linalg.norm(f.x.array.reshape(-1, 3), axis=1) - 1).max() < 1e-12

    x = V.tabulate_dof_coordinates()
    dofs = {n: domain.region_dofs(V, n) for n in FACETS}
    # each surface's own nodes (not on an edge shared with another region), by the
    # ellipsoid they lie on; the rule: s0 the surface's normal, f0 tangent, the helix angle
    # +60° where t = 0 (the LV's endocardium, the RV's free wall) and −60° where t = 1 (the
    # epicardium, the septum's RV face)
    cases = {("lv_endocardium", "lv_endo"): 60.0, ("rv_endocardium", "rv_endo"): 60.0,
             ("rv_endocardium", "lv_epi"): -60.0, ("epicardium", "lv_epi"): -60.0,
             ("epicardium", "rv_epi"): -60.0}
    for (region, surface), angle in cases.items():
        own = np.setdiff1d(dofs[region], np.concatenate([dofs[o] for o in FACETS if o != region]))
        levels = BV.levels(x[own])
        on = np.abs(levels[surface] - 1) < 2e-3
        for other in levels:
            if other != surface:
                on &= np.abs(levels[other] - 1) > 2e-2              # off the junctions
        assert on.sum() > 20, (region, surface)
        N = BV.normals(x[own][on], surface)
        f, s = f0[own][on], s0[own][on]
        tangent = np.abs(np.sum(f * N, 1))
        assert np.median(tangent) < 0.02 and np.quantile(tangent, 0.9) < 0.1, (region, surface)
        assert np.median(np.sum(s * N, 1)) > 0.999, (region, surface)        # out of the cavity
        alpha = helix_angles(x[own][on], f, N)
        assert np.median(np.abs(alpha - angle)) < 2.0, (region, surface, np.median(alpha))


def test_the_wall_coordinates_are_the_laplace_solutions(domain, fibres):
    """t_LV and t_RV within [0, 1] (the maximum principle), 0 and 1 where set (to the
    solver's tolerance), and t_LV the LV's transmural coordinate, septum included."""
    for t, zero, one in ((fibres.t_lv, "lv_endocardium", ("rv_endocardium", "epicardium")),
                         (fibres.t_rv, "rv_endocardium", ("epicardium",))):
        a = t.x.array
        assert a.min() > -1e-9 and a.max() < 1 + 1e-9
        V = t.function_space
        assert np.abs(a[domain.region_dofs(V, zero)]).max() < 1e-9
        for o in one:
            assert np.abs(a[domain.region_dofs(V, o)] - 1).max() < 1e-9
    # inside the LV's epicardial spheroid (its free wall, x < −0.5, and the septum under the
    # RV's cavity, x > 0.5) t_LV, at points inside the cells, is nearly the coordinate of
    # the LV's family of spheroids through the wall (0 on its endocardium, 1 on its
    # epicardial spheroid — the septum's RV face): at h = 0.5 cm, median 0.006 in both,
    # 95 % within 0.013 (free wall) and 0.027 (septum, whose edges meet the RV's corners)
    from mefx.geometry.ventricle import HelixFibres

    import basix
    import ufl

    mesh = domain.mesh
    points, _ = basix.make_quadrature(mesh.basix_cell(), 2)       # inside every cell
    cells = np.arange(mesh.topology.index_map(3).size_local, dtype=np.int32)
    x = dolfinx.fem.Expression(ufl.SpatialCoordinate(mesh), points).eval(mesh, cells)
    t = dolfinx.fem.Expression(fibres.t_lv, points).eval(mesh, cells).ravel()
    x = x.reshape(-1, 3)
    family = HelixFibres(BV.lv_endo, BV.lv_epi).wall_coordinate(x)
    L = BV.levels(x)
    lv = L["lv_epi"] < 1
    for part in (lv & (x[:, 0] < -0.5), lv & (x[:, 0] > 0.5) & (L["rv_endo"] < 1)):
        assert part.sum() > 100
        error = np.abs(t[part] - family[part])
        assert np.median(error) < 0.01 and np.quantile(error, 0.95) < 0.05, error


TWO_RANKS = """
import json, sys
from mpi4py import MPI
import numpy as np, ufl, dolfinx
from mefx.geometry.biventricle import Biventricle
from mefx.geometry.ventricle import CavityVolume
b = Biventricle(h=0.5, order=2)
d = b.domain(MPI.COMM_WORLD)
out = {w: CavityVolume(d, region=w + "_endocardium")() for w in ("lv", "rv")}
fib = b.fibres(d)
for name, t in (("t_lv", fib.t_lv), ("t_rv", fib.t_rv)):
    out[name] = MPI.COMM_WORLD.allreduce(dolfinx.fem.assemble_scalar(dolfinx.fem.form(t * ufl.dx)))
out["ranks"] = MPI.COMM_WORLD.size
out["cells"] = [d.mesh.topology.index_map(3).size_local]
out["cells"] = MPI.COMM_WORLD.allgather(out["cells"][0])
if MPI.COMM_WORLD.rank == 0:
    print("RESULT", json.dumps(out))
"""


@pytest.mark.mpi
def test_the_same_volumes_and_wall_coordinates_on_two_ranks(domain, fibres):
    """mpiexec -n 2: each cavity's volume to round-off (the same gmsh mesh, partitioned),
    ∫ t dx of each Laplace solution to the solver's tolerance."""
    import ufl

    mpiexec = BIN / "mpiexec"
    if not mpiexec.exists():
        pytest.skip("no mpiexec beside the interpreter")
    r = subprocess.run([str(mpiexec), "-n", "2", sys.executable, "-c", TWO_RANKS],
                       capture_output=True, text=True, timeout=300, cwd=ROOT,
                       env={**os.environ, "PYTHONUNBUFFERED": "1"})
    assert r.returncode == 0, r.stderr[-3000:]
    two = json.loads(r.stdout.split("RESULT", 1)[1])
    assert two["ranks"] == 2 and min(two["cells"]) > 0
    for which in ("lv", "rv"):
        one = CavityVolume(domain, region=f"{which}_endocardium")()
        assert two[which] == pytest.approx(one, rel=1e-12)
    for name in ("t_lv", "t_rv"):
        t = getattr(fibres, name)
        one = MPI.COMM_WORLD.allreduce(dolfinx.fem.assemble_scalar(dolfinx.fem.form(t * ufl.dx)))
        assert two[name] == pytest.approx(one, rel=1e-9)


@pytest.mark.parametrize("change, message", [
    ({"lv_endo": (1.7, -4.0)}, "biventricle.lv_endo must be two positive semi-axes"),
    ({"lv_epi": (1.6, 4.5)}, "biventricle.lv_epi (1.6, 4.5) must enclose biventricle.lv_endo"),
    ({"rv_endo": (2.6, 1.9)}, "biventricle.rv_endo must be three positive semi-axes"),
    ({"rv_epi": (3.0, float("nan"), 4.2)}, "biventricle.rv_epi must be three positive"),
    ({"rv_epi": (3.0, 1.9, 4.2)}, "the wall is 0 cm thick along y"),
    ({"rv_x": "1"}, "biventricle.rv_x must be an offset"),
    ({"rv_x": -0.5}, "the RV cavity must reach beyond the LV's epicardium"),
    ({"rv_endo": (3.8, 1.9, 3.8), "rv_epi": (4.2, 2.3, 4.2)},
     "the RV cavity must not reach around the LV"),
    ({"rv_epi": (3.3, 2.3, 4.2)}, "biventricle.rv_epi reaches x = -2.3"),
    ({"base_z": 4.0}, "must cut the LV cavity"),
    ({"base_z": 3.9}, "must cut the RV cavity"),
    ({"base_z": float("inf")}, "biventricle.base_z must be a height"),
    ({"h": 0.0}, "biventricle.h must be a positive cell size"),
    ({"h": 2.2}, "biventricle.h (2.2 cm) must be smaller"),
    ({"order": 3}, "biventricle.order must be 1 or 2"),
    ({"order": True}, "biventricle.order must be 1 or 2"),
    ({"helix_deg": (60.0, 200.0)}, "biventricle.helix_deg[1] must be an angle"),
])
def test_bad_input_is_refused_naming_the_field(change, message):
    with pytest.raises(GeometryError) as e:
        Biventricle(**change)
    text = str(e.value)
    assert message in text and "\n" not in text, text


def test_a_cavity_and_a_mesh_not_its_own_are_refused(domain, fibres):
    with pytest.raises(GeometryError, match="cavity must be 'lv' or 'rv', got 'la'"):
        BV.cavity_volume("la")
    other = dolfinx.mesh.create_unit_cube(MPI.COMM_WORLD, 1, 1, 1)
    with pytest.raises(GeometryError, match="the biventricle's own mesh"):
        fibres.build(dolfinx.fem.functionspace(other, ("Lagrange", 1)))


def test_a_construction_that_fails_is_one_line_naming_what(monkeypatch):
    """A face class left empty, or gmsh raising, is a GeometryError on every rank (here
    one) naming it, and gmsh is left finalised (a following build works)."""
    def no_septum(self, faces):
        return {n: ([] if n == "rv_endocardium" else [1]) for n in FACETS}

    def broken(self, occ):
        raise Exception("OpenCASCADE\nexception")

    import gmsh

    b = Biventricle(h=1.0, order=1)
    for name, fake, message in (("_classify", no_septum, "left no face for rv_endocardium"),
                                ("_wall", broken, "gmsh failed: OpenCASCADE exception")):
        with monkeypatch.context() as m:
            m.setattr(Biventricle, name, fake)
            with pytest.raises(GeometryError) as e:
                b.domain(MPI.COMM_WORLD)
        assert message in str(e.value) and "\n" not in str(e.value), str(e.value)
        assert not gmsh.isInitialized()
    assert MPI.COMM_WORLD.allreduce(len(b.domain(MPI.COMM_WORLD).region("wall")[1])) > 0
