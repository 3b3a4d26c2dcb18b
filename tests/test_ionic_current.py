"""The ionic current at the quadrature points (state-variable interpolation) against what
it must reduce to: the mass matrix on P1 data, the nodal current on uniform tissue, and
the nodal current again as the mesh is refined."""

import numpy as np
import pytest

import dolfinx
from mefx.analysis.activation import ActivationTimes
from mefx.analysis.cv import planar_cv
from mefx.coupling import ElectroSetup, Simulation
from mefx.geometry import Block, Slab
from mefx.ionic_current import QuadratureCurrent
from mefx.monodomain import LinearSolver
from mefx.stimulus import Box, Stimulus


@pytest.mark.parametrize("geometry", [Slab(1.0, 0.7, 7, 5), Block(1.0, 0.7, 0.4, 5, 4, 3)],
                         ids=["triangles", "tetrahedra"])
def test_the_quadrature_load_of_p1_data_is_the_mass_matrix_product(geometry):
    """Degree-2 quadrature integrates φ_i φ_j exactly, so Σ_q w_q (Πg)(x_q) φ_i(x_q) = (M g)_i."""
    sim = Simulation(ElectroSetup(geometry=geometry))
    rng = np.random.default_rng(3)
    g = dolfinx.fem.Function(sim.V)
    g.x.array[:] = rng.normal(size=g.x.array.shape)
    g.x.scatter_forward()
    q = QuadratureCurrent(sim.V, sim.reaction, len(sim.states))
    load = dolfinx.fem.Function(sim.V)
    load.x.array[:] = q.integrate(q.interpolate(g.x.array, np.empty(q.points)))
    load.x.scatter_reverse(dolfinx.la.InsertMode.add)
    Mg = sim.monodomain.M.createVecLeft()
    sim.monodomain.M.mult(g.x.petsc_vec, Mg)
    n = sim.V.dofmap.index_map.size_local
    assert np.allclose(load.x.array[:n], Mg.array, rtol=0, atol=1e-14 * np.abs(Mg.array).max())
    assert q.points == 3 * 2 * 35 if geometry.__class__ is Slab else q.points == 4 * 6 * 60
    sim.close()


def test_uniform_tissue_sees_the_same_current_at_the_points_and_at_the_nodes():
    """Without gradients every interpolant is the nodal value: the two evaluations agree
    through an action potential (stimulus everywhere)."""
    traces = {}
    for current in ("nodal", "quadrature"):
        stim = (Stimulus(Box(-1, 2, -1, 2), 0.0, 2.0, 0.3),)
        with Simulation(ElectroSetup(geometry=Slab(1.0, 1.0, 4, 4), dt=0.1, stimuli=stim,
                                     ionic_current=current)) as sim:
            trace = []
            for _ in range(3000):
                sim.step()
                trace.append(sim.u.x.array.copy())
        traces[current] = np.array(trace)
    a, b = traces["nodal"], traces["quadrature"]
    assert a.max() > 0.9 and a[-1].max() < 0.1              # a whole AP, back to rest
    assert np.abs(a - b).max() < 1e-10


def test_the_two_currents_give_one_conduction_velocity_as_the_mesh_is_refined():
    """Their CV difference is a discretisation error: it shrinks under refinement at
    second order or better (measured ratio 4–5 per halving of h)."""
    gaps = []
    for n in (40, 80, 160):
        cv = {}
        for current in ("nodal", "quadrature"):
            slab = Slab(2.0, 2.0 / n, n, 1)
            setup = ElectroSetup(geometry=slab, dt=0.02, ionic_current=current,
                                 stimuli=(Stimulus(Box(-1, 0.1, -1, 2), 0.0, 2.0, 0.5),),
                                 solver=LinearSolver("cg", 1e-12))
            with Simulation(setup) as sim:
                act = ActivationTimes()
                sim.run(45.0, [act])
                cv[current] = planar_cv(sim.gatherer.coords, act.map, 2.0, 2.0 / n).cv_m_per_s
        gaps.append(cv["quadrature"] - cv["nodal"])
    print(gaps)
    assert gaps[0] > 0.01                  # the points conduct faster on the coarse mesh (measured 0.023)
    assert abs(gaps[1]) < abs(gaps[0]) / 3 and abs(gaps[2]) < abs(gaps[1]) / 3


def test_the_quadrature_current_wants_a_known_option_and_a_simplex_mesh():
    with pytest.raises(ValueError, match="ionic_current"):
        ElectroSetup(ionic_current="gauss")
