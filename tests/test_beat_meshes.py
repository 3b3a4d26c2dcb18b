"""The EP on the solid's mesh refined (issue 23: EP fine, solid coarse), each piece against
a truth computed another way: the refined regions against the coarse ones' areas (straight
cells: equal) and the ellipsoids (curved cells: the fine vertices on the curved surface,
where dolfinx's own coordinate map puts them); the transfers against interpolation of
the same closed-form field on each mesh, against mefx.transfer.MeshTransfer (point
location) and against dolfinx's evaluation of the coarse field at the fine vertices; F
and S through the parent map against the coarse cell that dolfinx's collision search
finds around each fine cell's centroid; the EP of a beat without feedback against the EP
run alone on the refined ventricle. Serial against 2 ranks with the EP refined:
tests/test_beat.py (the one-mesh test, parametrised by the refinement)."""

import numpy as np
import pytest
import ufl
from mpi4py import MPI

import dolfinx
import dolfinx.geometry

from mefx.beat.meshes import NestedMeshes
from mefx.geometry.nested import refine, straight_mesh
from mefx.geometry.ventricle import LeftVentricle
from test_beat import LV, ep_alone, short       # the one-mesh beat tests' helpers

STRAIGHT = LeftVentricle(h=0.4, order=1)
CURVED = LeftVentricle(h=0.4, order=2)


@pytest.fixture(scope="module")
def straight():
    return STRAIGHT.domain(MPI.COMM_WORLD)


@pytest.fixture(scope="module")
def curved():
    return CURVED.domain(MPI.COMM_WORLD)


def total(form_integrand) -> float:
    return MPI.COMM_WORLD.allreduce(
        dolfinx.fem.assemble_scalar(dolfinx.fem.form(form_integrand)), op=MPI.SUM)


def areas(domain) -> dict:
    ds = ufl.Measure("ds", domain=domain.mesh, subdomain_data=domain.tags[2])
    out = {n: total(1.0 * ds(domain.regions[n][1][0])) for n in ("endocardium", "epicardium",
                                                                 "base")}
    out["wall"] = total(1.0 * ufl.dx(domain=domain.mesh))
    return out


def region_vertices(domain, name) -> np.ndarray:
    mesh = domain.mesh
    _, facets = domain.region(name)
    mesh.topology.create_connectivity(2, 3)
    return mesh.geometry.x[np.unique(dolfinx.mesh.entities_to_geometry(mesh, 2, facets, False))]


def p1(mesh, f) -> dolfinx.fem.Function:
    u = dolfinx.fem.Function(dolfinx.fem.functionspace(mesh, ("Lagrange", 1)))
    u.interpolate(f)
    return u


def linear(x):
    return 1.0 + 2.0 * x[0] - 3.0 * x[1] + 0.5 * x[2]


def wavy(x):
    return np.sin(3 * x[0]) * np.cos(2 * x[1]) + x[2] ** 2


@pytest.mark.parametrize("levels", [1, 2])
def test_straight_cells_keep_every_region_s_area_and_the_wall_s_volume(straight, levels):
    fine = refine(straight, levels).fine
    tdim = 3
    n_c = straight.mesh.topology.index_map(tdim).size_global
    assert fine.mesh.topology.index_map(tdim).size_global == 8 ** levels * n_c
    a, b = areas(straight), areas(fine)
    for name in a:
        assert b[name] == pytest.approx(a[name], rel=1e-12), name
    assert a["endocardium"] > 0 and a["base"] > 0
    names = np.asarray(fine.mesh.geometry.input_global_indices)
    n_nodes = fine.mesh.geometry.index_map().size_global
    if MPI.COMM_WORLD.size == 1:
        assert len(np.unique(names)) == len(names) == n_nodes


def test_curved_cells_put_the_fine_vertices_on_the_curved_surfaces(curved):
    """The fine mesh interpolates the curved coarse one: its vertices where dolfinx's own
    coordinate map of the parent cell puts them, its boundary vertices on the ellipsoids
    to the coarse P2 surface's accuracy; the areas and the wall volume approach the curved
    mesh's, by about 4× per level (the chords' O(h²))."""
    ref, err = areas(curved), {}
    chords = type(curved)(straight_mesh(curved.mesh), "", curved.tags, curved.regions)
    err[0] = {n: abs(v / ref[n] - 1) for n, v in areas(chords).items()}

    def off_surface(domain, name, axes):
        x = region_vertices(domain, name)
        rs, rl = axes
        return np.abs((x[:, 0] ** 2 + x[:, 1] ** 2) / rs ** 2 + x[:, 2] ** 2 / rl ** 2 - 1).max()

    for levels in (1, 2):
        nested = refine(curved, levels)
        fine = nested.fine
        err[levels] = {n: abs(v / ref[n] - 1) for n, v in areas(fine).items()}
        straight_fine = refine(chords, levels).fine
        for name, axes in (("endocardium", CURVED.endo), ("epicardium", CURVED.epi)):
            # P2's error at h = 0.4 cm, against the chords' midpoints (sagitta h²/8R)
            assert off_surface(fine, name, axes) < 0.02, name
            assert off_surface(fine, name, axes) < off_surface(straight_fine, name, axes) / 4
        cmap = curved.mesh.geometry.cmaps[0]
        g, gc = fine.mesh.geometry, curved.mesh.geometry
        for c in range(0, len(nested.parent), 97):
            X = gc.x[gc.dofmaps[0][nested.parent[c]]]
            np.testing.assert_allclose(cmap.push_forward(nested.xi[c], X),
                                       g.x[g.dofmaps[0][c]], rtol=0, atol=1e-13)
    for name in ("endocardium", "epicardium", "wall"):
        assert err[1][name] < err[0][name] / 2.5, (name, err)
        assert err[2][name] < err[1][name] / 2.5, (name, err)


@pytest.mark.parametrize("levels", [1, 2])
def test_the_transfers_reproduce_linear_fields_and_inject_at_the_shared_vertices(straight,
                                                                                 levels):
    """Straight cells: λ (solid P1 → EP P1) of a linear field is the linear field at the
    fine vertices, and what point location (MeshTransfer) gives; Ca_i (EP → solid) of
    any field is its value at the coarse vertices (injection), a constant stays one."""
    from mefx.transfer import MeshTransfer

    V = dolfinx.fem.functionspace(straight.mesh, ("Lagrange", 1))
    m = NestedMeshes(straight, levels, STRAIGHT.fibres(), V)
    fine = m.ep_domain.mesh
    coarse_linear = p1(straight.mesh, linear)
    got = np.empty(len(m.V_ep.dofmap.index_map.ghosts) + m.V_ep.dofmap.index_map.size_local)
    m.to_ep(coarse_linear.x.array, got)
    np.testing.assert_allclose(got, p1(fine, linear).x.array, rtol=0, atol=1e-13)
    by_points = dolfinx.fem.Function(m.V_ep)
    MeshTransfer()(by_points, coarse_linear)
    n = m.V_ep.dofmap.index_map.size_local
    np.testing.assert_allclose(got[:n], by_points.x.array[:n], rtol=0, atol=1e-13)
    ones = np.ones(len(coarse_linear.x.array))
    m.to_ep(ones, got)
    assert np.all(got == 1.0)
    ca = m.to_solid(p1(fine, wavy).x.array)      # (each mesh's dof points: x0 + J ξ, round-off)
    np.testing.assert_allclose(ca, p1(straight.mesh, wavy).x.array, rtol=0, atol=1e-14)
    assert np.all(m.to_solid(np.full(len(got), 0.25)) == 0.25)


def test_on_curved_cells_lambda_is_the_coarse_field_evaluated_at_the_fine_vertices(curved):
    """The coarse P1 field on curved cells, evaluated by dolfinx (its pull-back of each
    point) at the fine vertices, is what the transfer gives."""
    V = dolfinx.fem.functionspace(curved.mesh, ("Lagrange", 1))
    m = NestedMeshes(curved, 1, CURVED.fibres(), V)
    lam = p1(curved.mesh, wavy)
    got = np.empty(m.V_ep.dofmap.index_map.size_local + m.V_ep.dofmap.index_map.num_ghosts)
    m.to_ep(lam.x.array, got)
    n = m.V_ep.dofmap.index_map.size_local
    x = m.V_ep.tabulate_dof_coordinates()[:n]
    tree = dolfinx.geometry.bb_tree(curved.mesh, 3)
    cells = dolfinx.geometry.compute_colliding_cells(
        curved.mesh, dolfinx.geometry.compute_collisions_points(tree, x), x)
    first = np.array([cells.links(i)[0] if len(cells.links(i)) else -1 for i in range(n)])
    ok = first >= 0
    assert ok.mean() > 0.99          # (a point on a curved facet may miss by round-off)
    values = lam.eval(x[ok], first[ok].astype(np.int32))[:, 0]
    np.testing.assert_allclose(got[:n][ok], values, rtol=0, atol=1e-10)
    ca = m.to_solid(p1(m.ep_domain.mesh, wavy).x.array)
    np.testing.assert_allclose(ca, lam.x.array, rtol=0, atol=1e-14)


def test_the_solid_state_reaches_each_fine_cell_from_the_coarse_cell_around_it(straight):
    """F and S (here coarse DG0 tensors with a different value in every cell) reach each
    fine cell as the value of the coarse cell dolfinx's collision search finds around the
    fine cell's centroid; before the first update F is I and S is 0."""
    V = dolfinx.fem.functionspace(straight.mesh, ("Lagrange", 1))
    m = NestedMeshes(straight, 1, STRAIGHT.fibres(), V)
    T = dolfinx.fem.functionspace(straight.mesh, ("DG", 0, (3, 3)))
    F, S = dolfinx.fem.Function(T), dolfinx.fem.Function(T)
    F.interpolate(lambda x: np.vstack([x[i % 3] * (1 + i) + np.sin(7 * x[(i + 1) % 3])
                                       for i in range(9)]))
    S.interpolate(lambda x: np.vstack([np.cos(5 * x[i % 3]) + i for i in range(9)]))
    F_ep, S_ep = m.state(F, S, stress=True)
    n_f = len(m.nested.parent)
    assert np.allclose(F_ep.x.array.reshape(-1, 9), np.eye(3).reshape(-1))
    assert np.all(S_ep.x.array == 0.0)
    m.update()
    fine = m.ep_domain.mesh
    mid = dolfinx.mesh.compute_midpoints(fine, 3, np.arange(n_f, dtype=np.int32))
    tree = dolfinx.geometry.bb_tree(straight.mesh, 3)
    hits = dolfinx.geometry.compute_colliding_cells(
        straight.mesh, dolfinx.geometry.compute_collisions_points(tree, mid), mid)
    around = np.array([hits.links(i)[0] for i in range(n_f)])
    assert all(len(hits.links(i)) == 1 for i in range(n_f))     # inside one cell
    for coarse, fine_f in ((F, F_ep), (S, S_ep)):
        c_vals = coarse.x.array.reshape(-1, 9)[T.dofmap.list[around, 0]]
        f_vals = fine_f.x.array.reshape(-1, 9)[fine_f.function_space.dofmap.list[:, 0]]
        np.testing.assert_allclose(f_vals, c_vals, rtol=1e-14, atol=1e-14)


def test_refinement_levels_are_checked(straight):
    from mefx.geometry.domain import GeometryError

    for bad in (0, -1, 1.5, True):
        with pytest.raises(GeometryError, match="refinement levels"):
            refine(straight, bad)


NESTED_ON_RANKS = """
import json, sys
import numpy as np
import ufl
from mpi4py import MPI
import dolfinx
from mefx.beat.meshes import NestedMeshes
from mefx.geometry.ventricle import LeftVentricle
comm = MPI.COMM_WORLD
out = {}
for order in (1, 2):
    lv = LeftVentricle(h=0.4, order=order)
    d = lv.domain(comm)
    V = dolfinx.fem.functionspace(d.mesh, ("Lagrange", 1))
    m = NestedMeshes(d, 1, lv.fibres(), V)
    fine = m.ep_domain.mesh
    ds = ufl.Measure("ds", domain=fine, subdomain_data=m.ep_domain.tags[2])
    out[f"areas {order}"] = [comm.allreduce(dolfinx.fem.assemble_scalar(
        dolfinx.fem.form(1.0 * ds(k))), op=MPI.SUM) for k in (1, 2, 3)]
    g = fine.geometry
    n = g.index_map().size_local
    names = np.concatenate(comm.allgather(np.asarray(g.input_global_indices)[:n]))
    x = np.concatenate(comm.allgather(g.x[:n]))
    out[f"unique names {order}"] = int(len(np.unique(names))) == len(names)
    out[f"x by name {order}"] = x[np.argsort(names)].tolist()
    f = dolfinx.fem.Function(V)
    f.interpolate(lambda x: 1 + 2 * x[0] - 3 * x[1] + 0.5 * x[2])
    got = np.empty(m.interpolation.shape[0])
    m.to_ep(f.x.array, got)
    ref = dolfinx.fem.Function(m.V_ep)
    ref.interpolate(lambda x: 1 + 2 * x[0] - 3 * x[1] + 0.5 * x[2])
    out[f"linear {order}"] = comm.allreduce(float(np.abs(got - ref.x.array).max()), op=MPI.MAX)
    ref.interpolate(lambda x: np.sin(3 * x[0]) * x[2])
    f.interpolate(lambda x: np.sin(3 * x[0]) * x[2])
    out[f"injection {order}"] = comm.allreduce(
        float(np.abs(m.to_solid(ref.x.array) - f.x.array).max()), op=MPI.MAX)
with open(f"{sys.argv[1]}.{comm.rank}.json", "w") as fh:
    json.dump(out, fh)
"""


@pytest.mark.mpi
def test_two_ranks_refine_to_the_same_named_vertices_and_transfer_alike(tmp_path):
    """On 1 and 2 ranks: the same areas, every fine vertex under the same partition-free
    name at the same place (the names a checkpoint reads), linear fields (straight cells)
    carried exactly and the coarse vertices' values injected, ghosts included."""
    from conftest import json_from_ranks

    runs = json_from_ranks(tmp_path, NESTED_ON_RANKS, "nested")
    one = runs[1][0]
    for out in runs[2]:
        for order in (1, 2):
            assert out[f"unique names {order}"]
            np.testing.assert_allclose(out[f"areas {order}"], one[f"areas {order}"], rtol=1e-12)
            np.testing.assert_allclose(np.array(out[f"x by name {order}"]),
                                       np.array(one[f"x by name {order}"]), rtol=0, atol=1e-13)
            assert out[f"injection {order}"] < 1e-14
        assert out["linear 1"] < 1e-13


# -- the beat with the EP on the refined mesh --------------------------------------------

def test_feedback_none_EP_on_the_refined_mesh_equals_the_EP_alone_on_it():
    """ep_refinement = 1, 2 ms from an endocardial stimulus while the cavity fills: u and
    every TP06 state equal the EP run alone (a Simulation on the refined fixed ventricle,
    D of its own fibres, no solid) to 1e-12; Land ran on the solid's nodes with the EP's
    Ca_i there."""
    from mefx.beat import Beat

    setup = short("none", duration=2.0, stimulus_ms=0.0, ep_refinement=1)
    with Beat(setup) as beat:
        out = beat.run()
        assert out["stopped"] is None, out["stopped"]
        volumes = [r["cavity_volume_mL"] for r in out["record"]]
        assert volumes[-1] > 1.05 * volumes[0]                                   # it did fill
        assert out["dofs"]["ep"] > 4 * beat.lam.function_space.dofmap.index_map.size_global
        beat_u = beat.sim.u.x.array.copy()
        beat_states = {k: f.x.array.copy() for k, f in beat.sim.states.items()}
        ca_solid = beat.meshes.to_solid(beat.sim.states["Ca_i"].x.array).copy()
        assert len(beat.land_states[0]) == len(beat.lam.x.array)
    alone = ep_alone(setup, refine(LV.domain(), 1).fine)
    assert alone.n == 40
    assert np.abs(alone.u.x.array - beat_u).max() <= 1e-12
    assert alone.u.x.array.max() > 0.0                # the endocardium is excited
    for k, g in alone.states.items():
        np.testing.assert_allclose(beat_states[k], g.x.array, rtol=1e-12, atol=1e-15, err_msg=k)
    # the Ca_i Land saw at the solid's vertices: the EP's at the same points
    coarse = dolfinx.fem.functionspace(LV.domain().mesh, ("Lagrange", 1))
    xc = coarse.tabulate_dof_coordinates()
    xf = alone.V.tabulate_dof_coordinates()
    from scipy.spatial import cKDTree
    dist, idx = cKDTree(xf).query(xc)
    assert dist.max() < 1e-12
    np.testing.assert_allclose(ca_solid, alone.states["Ca_i"].x.array[idx], rtol=0, atol=1e-18)
    alone.close()


def test_refined_once_the_wave_from_the_endocardium_crosses_the_wall(tmp_path):
    """A case of ``mefx reproduce lv-beat`` (40 ms, the endocardium excited at 2 ms): on
    the solid's mesh the wave stays on the endocardium; on the mesh refined once every node
    of the wall activates, the epicardium after the endocardium."""
    from mefx.experiments import lv_beat

    runs = {}
    for r in (0, 1):
        params = {"feedback": "none", "h": 0.4, "mech_every": 200, "duration": 40.0,
                  "stimulus_ms": 2.0, "excite": "endocardium", "ep_refinement": r}
        runs[r] = lv_beat.case(params, tmp_path / f"r{r}")
        assert runs[r]["stopped"] is None and runs[r]["setup"]["ep_refinement"] == r
    assert runs[0]["maps"]["activation"]["fraction"] < 0.6
    act = runs[1]["maps"]["activation"]
    assert act["fraction"] == 1.0 and act["max_ms"] > act["min_ms"] + 10.0
    # the outputs on both: the VTX on the solid's mesh (its P1 nodes), the epicardium on
    # the EP's, each coarse triangle split into 4 by the refinement
    for r in (0, 1):
        assert runs[r]["outputs"]["fields"]["frames"] == runs[0]["outputs"]["fields"]["frames"]
        assert runs[r]["outputs"]["fields"]["mesh"] == "solid"
    from mefx.io.fields import read_fields

    solid = [read_fields(tmp_path / f"r{r}" / "beat.bp")[-1] for r in (0, 1)]
    assert len(solid[0]["coords"]) == runs[0]["dofs"]["ep"] < runs[1]["dofs"]["ep"]
    order = [np.lexsort(np.round(f["coords"], 9).T) for f in solid]
    np.testing.assert_array_equal(solid[1]["coords"][order[1]], solid[0]["coords"][order[0]])
    tri = {r: runs[r]["outputs"]["activation_figure"]["triangles"] for r in (0, 1)}
    assert tri[1] == 4 * tri[0]
    surface = np.load(tmp_path / "r1" / "epicardium.npz")
    assert len(surface["coords"]) == len(surface["activation_ms"]) == runs[1]["dofs"]["ep"]
    assert np.isfinite(surface["deformed_coords_end"]).all()
    moved = np.linalg.norm(surface["deformed_coords_end"] - surface["coords"], axis=1)
    assert moved.max() > 1e-3                               # cm: the EP's surface moved with it


def test_ep_refinement_is_checked():
    for bad in (-1, 4, 1.0, True):
        with pytest.raises(ValueError, match="beat.ep_refinement"):
            short(ep_refinement=bad)
