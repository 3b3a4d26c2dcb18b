"""The solid on a coarser mesh than the electrophysiology: fields cross by non-matching
interpolation, the CV converges to the matching-mesh one as the solid is refined, and two
ranks (different partitions of the two meshes) give what one does."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from conftest import COUPLED, assert_final_fields_match, coupled_runs_on_one_and_two_ranks
from mefx.coupling import ElectroSetup, Simulation
from mefx.feedback import MechanicsSetup
from mefx.geometry import Slab
from mefx.loading import preset
from mefx.mef import CASES
from mefx.diffusion import StressAssistedDiffusion
from mefx.stimulus import Stimulus, strip


def simulation(n: int, k: int, scheme: str = "auto") -> Simulation:
    slab = Slab.square(6.2, n)
    ms = MechanicsSetup(preset("cv-static"), sad=StressAssistedDiffusion(d1=CASES["B"]["d1"]),
                        scheme=scheme, solid_coarsening=k)
    return Simulation(ElectroSetup(geometry=slab, mechanics=ms,
                                   stimuli=(Stimulus(strip("left", 3 * slab.h, 6.2, 6.2)),)))


def test_the_stretch_at_the_ep_nodes_is_the_solid_s_interpolated():
    """λ on the EP mesh is the solid's P1 λ evaluated there: equal at the nodes the two
    meshes share, and between them the mean of the coarse edge's ends (P1 on a line)."""
    with simulation(24, 2) as sim:
        fb = sim.feedback
        assert not fb.matching and fb.mech.mesh is not sim.mesh
        fb.prepare_output()                      # the load-path table's state into the solid
        coarse = fb.fields.stretch(fb._solid_p1)
        Xc = coarse.function_space.tabulate_dof_coordinates()[:, :2]
        Xf = sim.coords
        lam_c, lam_f = coarse.x.array, fb.lam.x.array
        d, idx = cKDTree(Xc).query(Xf)
        shared = d < 1e-12
        assert shared.sum() == len(Xc)           # every coarse node is a fine one (serial)
        np.testing.assert_allclose(lam_f[shared], lam_c[idx[shared]], rtol=0, atol=1e-13)
        h = 6.2 / 24
        mid = np.flatnonzero(~shared)
        tree = cKDTree(Xc)
        pairs = tree.query(Xf[mid], k=2)
        near = np.isclose(pairs[0][:, 0], pairs[0][:, 1]) & np.isclose(pairs[0][:, 0], h)
        ends = pairs[1][near]
        np.testing.assert_allclose(lam_f[mid[near]], lam_c[ends].mean(axis=1), atol=1e-12)
        assert near.sum() > 0.5 * len(mid)       # the axis-aligned midpoints: most of them
        assert fb.lam.x.array.max() > 1.1        # the slab is stretched (20 %)


def test_the_cv_converges_to_the_matching_mesh_one_as_the_solid_is_refined():
    cv = {}
    for k in (1, 2, 4):
        with simulation(40, k) as sim:
            from mefx.analysis.activation import ActivationTimes
            from mefx.analysis.cv import planar_cv

            act = ActivationTimes()
            sim.run(200.0, [act])
            deformed = sim.deformed_coords()
            cv[k] = planar_cv(sim.gatherer.coords, act.map, 6.2, 6.2, positions=deformed).cv_m_per_s
    e2, e4 = abs(cv[2] - cv[1]), abs(cv[4] - cv[1])
    print(f"CV k=1 {cv[1]:.6f}, k=2 {cv[2]:.6f} (err {e2:.2e}), k=4 {cv[4]:.6f} (err {e4:.2e})")
    assert 0 < e2 < e4 and e4 / e2 > 2.5            # the solid's error falls with its h
    assert e4 < 2e-3 * cv[1]


def test_the_literal_scheme_runs_across_meshes_and_keeps_ta_at_the_ep_nodes():
    with simulation(24, 3, scheme="literal") as sim:
        fb = sim.feedback
        sim.run(5.0)
        assert fb.solves >= 50 and fb.Ta is not fb.mech.Ta
        assert len(fb.Ta.x.array) == len(sim.u.x.array)
        # T_a reached the solid: its nodal values are the EP's at the shared nodes
        Xc = fb.mech.Ta.function_space.tabulate_dof_coordinates()[:, :2]
        d, idx = cKDTree(sim.coords).query(Xc)
        np.testing.assert_allclose(fb.mech.Ta.x.array, fb.Ta.x.array[idx], atol=1e-13)


def test_a_coarsening_that_does_not_divide_the_slab_is_refused():
    with pytest.raises(ValueError, match="must divide"):
        simulation(25, 2)
    with pytest.raises(ValueError, match="integer >= 1"):
        MechanicsSetup(preset("cv-static"), solid_coarsening=0)


def test_the_scenario_refuses_a_coarsening_that_does_not_divide(tmp_path):
    from conftest import assert_scenario_rejected

    assert_scenario_rejected(tmp_path, COUPLED.format(duration=5.0, mechanics="solid_coarsening = 5"),
                             "mechanics.solid_coarsening: 5 must divide the slab's 12 × 12 squares")


@pytest.mark.mpi
def test_two_ranks_match_one_with_the_solid_on_its_own_mesh(tmp_path):
    runs = coupled_runs_on_one_and_two_ranks(
        tmp_path, COUPLED.format(duration=20.0, mechanics="solid_coarsening = 2"))
    for _, summary in runs.values():
        assert summary["scenario"]["mechanics"]["solid_coarsening"] == 2
    assert_final_fields_match(runs[1][0], runs[2][0])


TRANSFER_SCRIPT = """
import sys, json
import numpy as np
import mefx
import dolfinx
from mpi4py import MPI
from mefx.transfer import MeshTransfer, evaluation_matrix_applies
comm = MPI.COMM_WORLD
tri = [dolfinx.mesh.create_rectangle(comm, [[0, 0], [1.5, 1.0]], [n, m]) for n, m in ((6, 4), (15, 10))]
tet = [dolfinx.mesh.create_box(comm, [[0, 0, 0], [1.0, 0.5, 0.5]], [n, m, m]) for n, m in ((4, 2), (8, 4))]
quad = [dolfinx.mesh.create_rectangle(comm, [[0, 0], [1.5, 1.0]], [n, m],
                                      dolfinx.mesh.CellType.quadrilateral) for n, m in ((6, 4), (15, 10))]
spaces = [("Lagrange", 1), ("Lagrange", 1, (2,)), ("DG", 0, (2, 2)), ("Lagrange", 2)]
out = {{}}
for name, (a, b) in (("2d", tri), ("3d", tet), ("quadrilateral", quad)):
    for el in spaces:
        for src_mesh, dst_mesh, way in ((a, b, "up"), (b, a, "down")):
            V0, V1 = dolfinx.fem.functionspace(src_mesh, el), dolfinx.fem.functionspace(dst_mesh, el)
            bs = V0.dofmap.index_map_bs
            u = dolfinx.fem.Function(V0)
            u.interpolate(lambda x: np.vstack([np.sin(1 + x[0] + k * x[1] - x[2] ** 2)
                                               for k in range(bs)]))
            ref, got = dolfinx.fem.Function(V1), dolfinx.fem.Function(V1)
            imap = dst_mesh.topology.index_map(dst_mesh.topology.dim)
            cells = np.arange(imap.size_local + imap.num_ghosts, dtype=np.int32)
            ref.interpolate_nonmatching(u, cells, dolfinx.fem.create_interpolation_data(
                V1, V0, cells, padding=1e-10))
            ref.x.scatter_forward()
            MeshTransfer()(got, u)
            key = f"{{name}} {{el}} {{way}}"
            out[key] = [float(np.abs(got.x.array - ref.x.array).max()),
                        bool(evaluation_matrix_applies(V1, V0))]
with open(f"{{sys.argv[1]}}.{{comm.rank}}.json", "w") as fh:
    json.dump(out, fh)
"""


@pytest.mark.mpi
def test_the_evaluation_matrix_gives_what_dolfinx_interpolation_gives(tmp_path):
    """The transfer's sparse matrix M_ij = φ_j(x_i) against dolfinx's own non-matching
    interpolation, coarse to fine and back, triangles and tetrahedra, scalar, vector and
    tensor fields, P1 and P2 (dofs off the vertices), on one rank and on two (where points
    cross ranks): equal to round-off. Quadrilaterals (not affine simplices) go through
    dolfinx's own path."""
    from conftest import json_from_ranks

    for ranks, outs in json_from_ranks(tmp_path, TRANSFER_SCRIPT.format(), "transfer").items():
        for out in outs:
            for key, (err, by_matrix) in out.items():
                assert err < 1e-12, (ranks, key, err)
                assert by_matrix == (not key.startswith("quadrilateral")), key
