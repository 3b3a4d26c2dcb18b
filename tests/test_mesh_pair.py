"""How the EP's mesh and the solid's relate (mefx.mesh_pair), checked against fields whose
values at every node are known: a P1 field linear in x is the same linear field on any
mesh that resolves it, so it must cross a coarsened slab or a nested refinement exactly
(to round-off), each component of a vector field alike; a field of the EP's moved to the
solid's nodes of a nested pair is its value there (the coarse vertices are EP vertices).
The slab's mechanics builds its solid through the pair."""

import numpy as np
import pytest
from mpi4py import MPI

import dolfinx

from mefx.geometry import Block, Slab
from mefx.geometry.ventricle import LeftVentricle
from mefx.mesh_pair import (RELATIONS, CoarsenedSlab, NestedMeshes, SameMesh, nested_pair,
                            slab_pair)

SLAB = Slab(lx=1.2, ly=0.8, nx=12, ny=8)


def linear(x):
    return 1.0 + 2.0 * x[0] - 3.0 * x[1] + 0.5 * x[2]


def p1(mesh, f, shape=()):
    u = dolfinx.fem.Function(dolfinx.fem.functionspace(mesh, ("Lagrange", 1, shape)))
    u.interpolate(f)
    return u


def vector2(x):
    return np.vstack([0.1 * x[0] - 0.2 * x[1] + 0.3, -0.4 * x[0] + 0.05 * x[1]])


def vector3(x):
    return np.vstack([0.1 * x[0] - 0.2 * x[1] + 0.3, -0.4 * x[0] + 0.05 * x[1],
                      0.7 * x[2] + x[0]])


def test_a_coarsened_slab_moves_linear_fields_exactly_both_ways():
    ep = SLAB.domain(MPI.COMM_WORLD)
    pair = slab_pair(SLAB, ep, 4)
    assert isinstance(pair, CoarsenedSlab) and pair.relation == "coarsened" in RELATIONS
    solid = pair.solid_domain.mesh
    n_solid = solid.topology.index_map(0).size_global
    assert n_solid == (12 // 4 + 1) * (8 // 4 + 1)                   # 3 x 2 squares
    assert pair.ep_domain is ep
    for shape, f in (((), linear), ((2,), vector2)):
        on_solid, on_ep = p1(solid, f, shape), p1(ep.mesh, f, shape)
        moved = dolfinx.fem.Function(on_ep.function_space)
        pair.move(moved, on_solid)
        np.testing.assert_allclose(moved.x.array, on_ep.x.array, rtol=0, atol=1e-13)
        back = dolfinx.fem.Function(on_solid.function_space)
        pair.move(back, on_ep)
        np.testing.assert_allclose(back.x.array, on_solid.x.array, rtol=0, atol=1e-13)
    # the nodal arrays' moves are the Functions'
    on_solid, on_ep = p1(solid, linear), p1(ep.mesh, linear)
    out = np.empty(len(on_ep.x.array))
    pair.to_ep(on_solid.x.array, out)
    np.testing.assert_allclose(out, on_ep.x.array, rtol=0, atol=1e-13)
    np.testing.assert_allclose(pair.to_solid(on_ep.x.array), on_solid.x.array, rtol=0,
                               atol=1e-13)
    pair.close()


def test_a_coarsened_box_keeps_the_cubes_its_thickness_has():
    box = Block(lx=0.8, ly=0.8, lz=0.4, nx=4, ny=4, nz=2)
    ep = box.domain(MPI.COMM_WORLD)
    pair = slab_pair(box, ep, 2)
    solid = pair.solid_domain.mesh
    assert solid.topology.index_map(0).size_global == 3 * 3 * 2      # nz = 2 // 2
    on_solid, on_ep = p1(solid, vector3, (3,)), p1(ep.mesh, vector3, (3,))
    moved = pair.move(dolfinx.fem.Function(on_ep.function_space), on_solid)
    np.testing.assert_allclose(moved.x.array, on_ep.x.array, rtol=0, atol=1e-13)


def test_the_same_mesh_moves_nothing():
    ep = SLAB.domain(MPI.COMM_WORLD)
    V = dolfinx.fem.functionspace(ep.mesh, ("Lagrange", 1))
    pair = slab_pair(SLAB, ep, 1, V)
    assert isinstance(pair, SameMesh) and pair.solid_domain is pair.ep_domain is ep
    assert pair.V_solid is V
    f = p1(ep.mesh, linear)
    assert pair.move(f, f) is f
    g = pair.move(dolfinx.fem.Function(V), f)
    assert np.array_equal(g.x.array, f.x.array)
    assert np.shares_memory(pair.to_solid(f.x.array), f.x.array)
    out = np.empty_like(f.x.array)
    pair.to_ep(f.x.array, out)
    assert np.array_equal(out, f.x.array)


def test_coarsening_what_it_cannot_is_refused_naming_the_key():
    ep = SLAB.domain(MPI.COMM_WORLD)
    with pytest.raises(ValueError, match=r"solid_coarsening 3 must divide the slab's 12 × 8"):
        slab_pair(SLAB, ep, 3)
    lv = LeftVentricle(h=0.6, order=1)
    with pytest.raises(ValueError, match="solid_coarsening needs a slab or a box"):
        CoarsenedSlab(lv, lv.domain(MPI.COMM_WORLD), 2)


def test_a_nested_pair_moves_a_vector_field_exactly_and_injects_it_back():
    lv = LeftVentricle(h=0.6, order=1)                     # straight cells: P1 exact
    domain = lv.domain(MPI.COMM_WORLD)
    V = dolfinx.fem.functionspace(domain.mesh, ("Lagrange", 1))
    assert isinstance(nested_pair(domain, 0, lv.fibres(), V), SameMesh)
    pair = nested_pair(domain, 1, lv.fibres(), V)
    assert isinstance(pair, NestedMeshes) and pair.relation == "nested"
    assert pair.solid_domain is domain and pair.V_solid is V
    fine = pair.ep_domain.mesh
    on_solid, on_ep = p1(domain.mesh, vector3, (3,)), p1(fine, vector3, (3,))
    moved = pair.move(dolfinx.fem.Function(on_ep.function_space), on_solid)
    np.testing.assert_allclose(moved.x.array, on_ep.x.array, rtol=0, atol=1e-13)
    back = pair.move(dolfinx.fem.Function(on_solid.function_space), on_ep)
    np.testing.assert_allclose(back.x.array, on_solid.x.array, rtol=0, atol=1e-13)
    with pytest.raises(ValueError, match="one field on each mesh"):
        pair.move(dolfinx.fem.Function(on_ep.function_space), on_ep)


def test_the_slab_mechanics_builds_its_solid_through_the_pair():
    """A coupled slab with solid_coarsening 2: the feedback's solid lies on its pair's
    coarse mesh, and λ at the EP nodes that are solid nodes is the solid's there; on one
    mesh (a SameMesh) λ is the solid's at every node."""
    from scipy.spatial import cKDTree

    from mefx.coupling import ElectroSetup, Simulation
    from mefx.feedback import MechanicsSetup
    from mefx.loading import preset

    for k, relation in ((2, "coarsened"), (1, "same")):
        ms = MechanicsSetup(preset("cv-static"), solid_coarsening=k)
        with Simulation(ElectroSetup(geometry=Slab.square(6.2, 8), mechanics=ms)) as sim:
            fb = sim.feedback
            assert fb.meshes.relation == relation and fb.matching == (k == 1)
            assert fb.mech.mesh is fb.meshes.solid_domain.mesh
            assert (fb.mech.mesh is sim.mesh) == (k == 1)
            assert fb.meshes.ep_domain.mesh is sim.mesh
            fb.prepare_output()              # the load-path table's state into the solid
            solid = fb.fields.stretch(dolfinx.fem.Function(fb.meshes.V_solid))
            assert solid.x.array.max() > 1.1                   # stretched (20 %)
            X = fb.meshes.V_solid.tabulate_dof_coordinates()
            d, idx = cKDTree(sim.V.tabulate_dof_coordinates()).query(X)
            assert d.max() < 1e-12                # serial: every solid node is an EP node
            np.testing.assert_allclose(fb.lam.x.array[idx], solid.x.array, rtol=0, atol=1e-13)
