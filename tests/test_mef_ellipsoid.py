"""The coupled MEF loop on the Land truncated ellipsoid (issue 22): the shipped scenario
(Fenton–Karma, the benchmark's fibre rule, Guccione, an endocardial pressure) at a small
size. At rest the fibre stretch is 1 and D the fibre tensor D0 I + (D_f − D0) f0⊗f0 (SAD's
anisotropic stress-free part) at every point, which holds only if the fibres are unit where
the forms evaluate them; under the rising pressure alone (no
stimulus, T_a = 0) the cavity inflates (the apex moves down, the wall stretches along its
fibres); where the stimulus raises T_a, the fibres there shorten."""

from pathlib import Path

import numpy as np
import pytest
import ufl

import dolfinx

from mefx import runner, scenario
from mefx.coupling import Simulation
from mefx.geometry.fibres import EllipsoidFibres

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "ellipsoid-mef.toml"
STEPS = 6


D_FIBRE = 3e-3        # cm²/ms: the tissue's D along the fibres (D0 = 1e-3 across)


def simulation(stimulus: bool, pressure: bool, d_fibre: float | None = None) -> Simulation:
    data = scenario.load(SCENARIO).model_dump(exclude_unset=True)
    if d_fibre is not None:
        data["mef"]["d_fibre"] = d_fibre
    data["mesh"]["h"] = 0.4                          # cm: 4 200 solid dofs
    data["mef"]["ta0"] = 0.0                         # T_a(0) = 0: the wall starts at rest
    data["time"] = {"dt": 0.1, "duration": STEPS * 0.1}
    if not stimulus:
        data["stimulus"] = []
    if not pressure:
        data["mechanics"]["bcs"][1]["value"] = 0.0
    return Simulation(runner.electro_setup(scenario.from_dict(data, "ellipsoid test")))


@pytest.fixture(scope="module")
def sim():
    s = simulation(stimulus=False, pressure=True, d_fibre=D_FIBRE)
    yield s
    s.close()


def test_at_rest_the_fibre_stretch_is_one_and_D_is_the_tissue_tensor(sim):
    """At rest D = D0 I + (D_f − D0) f0⊗f0 (the fibre tensor of SAD's stress-free part): its
    trace is 2 D0 + D_f at every point where f0 is unit, so in every cell's average, and
    its eigenvalues lie in [D0, D_f]."""
    fb = sim.feedback
    assert fb.mech.load == 0.0 and fb.mech.law.kind == "rise"
    np.testing.assert_allclose(sim.lam.x.array, 1.0, rtol=0, atol=1e-12)
    d0 = fb.setup.sad.d0
    D = fb.D.x.array.reshape(-1, 3, 3)
    np.testing.assert_allclose(np.trace(D, axis1=1, axis2=2), 2 * d0 + D_FIBRE, rtol=1e-12)
    np.testing.assert_allclose(D, D.transpose(0, 2, 1), rtol=0, atol=1e-15)
    eig = np.linalg.eigvalsh(D)
    assert eig.min() > d0 * (1 - 1e-12) and eig.max() < D_FIBRE * (1 + 1e-12)
    assert eig.max() > d0 + 0.5 * (D_FIBRE - d0)        # the fibres do orient D
    # the same rule on the P2 nodes, not renormalised, is not unit inside the cells
    mesh = fb.mech.mesh
    P2 = dolfinx.fem.functionspace(mesh, ("Lagrange", 2))
    f = EllipsoidFibres((0.7, 1.7), 0.3).build(P2)[0]
    dx = ufl.dx(domain=mesh, metadata={"quadrature_degree": 4})
    dev = dolfinx.fem.assemble_scalar(dolfinx.fem.form((ufl.sqrt(ufl.inner(f, f)) - 1) ** 2 * dx))
    vol = dolfinx.fem.assemble_scalar(dolfinx.fem.form(1.0 * dx))
    assert np.sqrt(mesh.comm.allreduce(dev) / mesh.comm.allreduce(vol)) > 1e-3
    unit = fb.mech.f0
    dev = dolfinx.fem.assemble_scalar(
        dolfinx.fem.form((ufl.sqrt(ufl.inner(unit, unit)) - 1) ** 2 * dx))
    assert np.sqrt(mesh.comm.allreduce(dev) / mesh.comm.allreduce(vol)) < 1e-13


def test_the_endocardial_pressure_inflates_the_ventricle(sim):
    apex = np.array([[0.0, 0.0, -1.7], [0.0, 0.0, -2.0]])
    summary = sim.run(STEPS * sim.dt)
    assert sim.stopped is None, sim.stopped
    fb = sim.feedback
    s = fb.mech.load
    assert s == pytest.approx(1 - np.exp(-STEPS * sim.dt / 20.0), rel=1e-12)
    x = fb.mech.deformed(apex)
    assert np.all(x[:, 2] < apex[:, 2] - 1e-5)      # endo and epi apex pushed down
    lam = sim.lam.x.array
    assert lam.max() > 1.0 + 1e-5                     # stretched along its fibres
    assert summary["mechanics"]["D_min_eigenvalue"] > 0
    assert summary["mechanics"]["solves"] == STEPS + 1


def test_the_active_tension_shortens_the_fibres_where_the_wave_starts():
    with simulation(stimulus=True, pressure=False) as sim:
        sim.run(STEPS * sim.dt)
        assert sim.stopped is None, sim.stopped
        ta, lam = sim.Ta.x.array, sim.lam.x.array
        active = ta > 0.5 * ta.max()
        assert ta.max() > 1.0 and active.any()
        assert lam[active].max() < 1.0 - 1e-4        # shortened along the fibres


@pytest.mark.mpi
@pytest.mark.long
def test_two_ranks_match_one_on_the_ellipsoid(tmp_path):
    """The coupled run on the ellipsoid (stimulus, pressure, fibre active stress, SAD, SAC),
    4 steps, on one and two ranks: every field and the deformed nodes within 1e-8 (before
    the fibre rule fixed its direction on the axis, an apex node's f0 followed the
    round-off of its coordinates, and λ differed by 5e-4 between the partitions)."""
    from conftest import assert_final_fields_match, coupled_runs_on_one_and_two_ranks

    text = SCENARIO.read_text().replace("h = 0.3", "h = 0.4").replace(
        "duration = 300.0", "duration = 0.4")
    runs = coupled_runs_on_one_and_two_ranks(tmp_path, text)
    assert runs[2][1]["ranks"] == 2 and runs[1][1]["mechanics"]["solves"] == 5
    assert_final_fields_match(runs[1][0], runs[2][0])
    assert np.abs(runs[1][0]["deformed_coords"] - runs[1][0]["coords"]).max() > 1e-5


@pytest.mark.parametrize("mechanics, field", [
    ({"material": "guccione", "parameters": {"Q": 1.0}}, "parameters: 'Q' is not a guccione"),
    ({"material": "neo-hookean", "c1": 3.0}, "c1 is a Mooney–Rivlin parameter"),
    ({"material": "holzapfel-ogden"}, "fibres: the holzapfel-ogden material needs the fibre and sheet"),
    ({"bcs": [{"kind": "fixed", "region": "top"}]}, "mechanics.bcs[0].region: the ellipsoid has no"),
    ({"bcs": [{"kind": "fixed", "region": "base", "value": 1.0}]}, "value does not apply to a fixed"),
    ({"bcs": [{"kind": "spring", "region": "epi"}]}, "stiffness: a spring needs"),
    ({"bcs": [{"kind": "pressure", "region": "endo", "value": [1.0, 2.0]}]}, "value: a pressure is one"),
    ({"loading": "cv-static", "bcs": [{"kind": "fixed", "region": "base"}]}, "loading loads the slab"),
    ({"active": "J-Cinv", "transverse": 0.2, "bcs": [{"kind": "fixed", "region": "base"}]},
     "transverse: a transverse part needs"),
    ({}, "mechanics.bcs: the ellipsoid mesh has no slab edges"),
])
def test_a_scenario_names_the_solid_and_refuses_bad_input_by_field(mechanics, field):
    data = {"mesh": {"kind": "ellipsoid"}, "mechanics": mechanics}
    with pytest.raises(scenario.ScenarioError) as e:
        scenario.from_dict(data, "s")
    assert field in str(e.value), str(e.value)


def test_a_scenario_builds_the_bcs_material_and_fibres_it_names():
    from mefx.solid import Fixed, Guccione, Pressure, Spring

    sc = scenario.from_dict({"mesh": {"kind": "ellipsoid"}, "mechanics": {
        "material": "guccione", "parameters": {"C": 1.5}, "active": "fibre", "transverse": 0.1,
        "fibres": {"kind": "ellipsoid"},
        "bcs": [{"kind": "fixed", "region": "base", "components": [2]},
                {"kind": "spring", "region": "epi", "stiffness": 0.5, "normal_only": True},
                {"kind": "pressure", "region": "endo", "value": 2.0,
                 "law": {"kind": "sin2", "t2": 0.0}}]}})
    m = sc.mechanics
    model = m.model()
    assert model.material == Guccione(C=1.5) and model.active.transverse == 0.1
    bcs = m.build_bcs()
    assert bcs[0] == Fixed("base", (2,)) and bcs[1] == Spring("epi", 0.5, True)
    assert isinstance(bcs[2], Pressure) and bcs[2].law.factor(100.0) == pytest.approx(0.5)
    assert m.build_loading() is None and m.fibre_field() == EllipsoidFibres((0.7, 1.7), 0.3)


LAND_PROBLEM_2 = {"endo": -26.61, "epi": -28.28}
"""Land et al. 2015, problem 2 (the ellipsoid inflated to 10 kPa, Guccione C = 10 kPa,
b_f = b_t = b_fs = 1, the base held): the benchmark codes' consensus for the deformed
endocardial and epicardial apex z, mm."""


def problem_2_apex(path: Path, h: float) -> np.ndarray:
    """The shipped MEF scenario ``path`` (EP, SAD and SAC on) under Land's problem 2: its
    material and pressure, applied in full at the first step (the solid's continuation
    ramps it), no stimulus, T_a = 0. The deformed endo/epi apex z after one EP step, mm."""
    data = scenario.load(path).model_dump(exclude_unset=True)
    data["mesh"]["h"] = h
    data["mef"]["ta0"] = 0.0
    data["stimulus"] = []
    data["mechanics"] |= {"parameters": {"C": 10.0, "b_f": 1.0, "b_t": 1.0, "b_fs": 1.0},
                          "rtol": 1e-8}
    bcs = [dict(b) for b in data["mechanics"]["bcs"]]
    bcs[1] |= {"value": 10.0, "law": {"kind": "step", "t2": 0.0}}
    data["mechanics"]["bcs"] = bcs
    data["time"] = {"dt": 0.1, "duration": 0.1}
    with Simulation(runner.electro_setup(scenario.from_dict(data, "problem 2"))) as s:
        s.run(0.1)
        assert s.stopped is None and s.feedback.mech.load == 1.0
        endo, epi = data["mesh"].get("endo", (0.7, 1.7)), data["mesh"].get("epi", (1.0, 2.0))
        x = s.feedback.mech.deformed(np.array([[0.0, 0.0, -endo[1]], [0.0, 0.0, -epi[1]]]))
    return 10.0 * x[:, 2]


def test_under_land_problem_2s_load_the_mef_loop_converges_to_the_published_apex():
    """The coupled run under load against a number with a source: the scenario's solid,
    driven by the MEF loop, inflated as Land's problem 2. Straight cells (the scenario's)
    at h = 4 and 3 mm: endo −26.06, −26.25 mm, epi −27.85, −28.00 (2.1 → 1.3 % and 1.5 →
    1.0 % from the consensus), each finer mesh nearer; the extrapolation of the pair at
    the straight cells' geometric order 2 lands within 0.5 % of the consensus (−26.50,
    −28.20: the spread the benchmark allows its codes)."""
    coarse, fine = problem_2_apex(SCENARIO, 0.4), problem_2_apex(SCENARIO, 0.3)
    for k, name in enumerate(("endo", "epi")):
        published = LAND_PROBLEM_2[name]
        assert abs(fine[k] - published) < abs(coarse[k] - published), name
        assert fine[k] == pytest.approx(published, rel=0.02) and fine[k] > published, name
        extrapolated = fine[k] + (fine[k] - coarse[k]) * 0.3**2 / (0.4**2 - 0.3**2)
        assert extrapolated == pytest.approx(published, rel=5e-3), (name, extrapolated)
