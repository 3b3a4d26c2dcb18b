"""The coupled MEF loop on the left ventricle, ``[mesh] kind = "lv-ellipsoid"`` (issue 23):
the shipped scenario (Fenton–Karma, the helix fibres, Guccione, an endocardial
pressure, the base fixed, SAD and SAC) at a small size. The mesh is the ventricle of the
sizes the scenario names (its cavity holds the closed-form volume of that ellipsoid); the
solid gets the helix rule with the mesh's surfaces; at rest λ = 1 and D is the fibre tensor
at every point; the endocardial pressure alone (no stimulus, T_a = 0) inflates the cavity
with the base held; where the stimulus raises T_a the fibres shorten. Bad sizes are refused
naming the field."""

from pathlib import Path

import numpy as np
import pytest

from mefx import runner, scenario
from mefx.coupling import Simulation
from mefx.geometry.ventricle import CavityVolume, HelixFibres, LeftVentricle

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "lv-mef.toml"
STEPS = 3
H = 0.5                # cm: 137 nodes, the coarsest mesh with two cells through most of the wall
D_FIBRE = 3e-3         # the scenario's tissue D along the fibres (D0 = 1e-3 across), cm²/ms


def data(stimulus: bool = True, pressure: bool = True, **mesh) -> dict:
    d = scenario.load(SCENARIO).model_dump(exclude_unset=True)
    d["mesh"] |= {"h": H, **mesh}
    d["mef"]["ta0"] = 0.0                         # T_a(0) = 0: the wall starts at rest
    d["time"] = {"dt": 0.1, "duration": STEPS * 0.1}
    # the pressure at 1 - e^{-1.5} = 78 % of its 1 kPa by the last step
    d["mechanics"]["bcs"][1]["law"]["tau"] = 0.2
    if not stimulus:
        d["stimulus"] = []
    if not pressure:
        d["mechanics"]["bcs"][1]["value"] = 0.0
    return d


def simulation(**kw) -> Simulation:
    return Simulation(runner.electro_setup(scenario.from_dict(data(**kw), "lv test")))


@pytest.fixture(scope="module")
def sim():
    s = simulation(stimulus=False)
    yield s
    s.close()


def test_the_scenario_names_the_ventricle_its_fibres_and_its_solid():
    sc = scenario.load(SCENARIO)
    assert sc.mesh.geometry() == LeftVentricle(h=0.25, order=1)
    m = sc.mechanics
    assert m.fibre_field(sc.mesh) == HelixFibres((0.7, 1.7), (1.0, 2.0), (60.0, -60.0))
    assert [(b.kind, b.region) for b in m.bcs] == [("fixed", "base"), ("pressure", "endocardium")]
    assert m.material == "guccione" and m.active == "fibre"
    assert sc.mef.values()["d1"] != 0 and sc.mef.values()["gs"] > 0      # SAD and SAC on
    # the helix rule takes the surfaces of the mesh it is on
    other = scenario.from_dict(data(endo=[0.8, 1.6], epi=[1.2, 2.1]), "s")
    assert other.mechanics.fibre_field(other.mesh) == HelixFibres((0.8, 1.6), (1.2, 2.1))


@pytest.mark.parametrize("sizes", [{}, {"endo": [0.8, 1.6], "epi": [1.2, 2.1], "base_z": 0.3}])
def test_the_mesh_is_the_ventricle_of_the_sizes_named(sizes):
    """The cavity the built endocardium and base enclose against the closed form of the
    ellipsoid the scenario names (curved cells: within 1 % at h = 0.5 cm)."""
    sc = scenario.from_dict(data(order=2, **sizes), "s")
    domain = sc.mesh.geometry().domain()
    named = LeftVentricle(**{k: tuple(v) if isinstance(v, list) else v for k, v in sizes.items()})
    assert CavityVolume(domain)() == pytest.approx(named.cavity_volume(), rel=0.01)


def test_at_rest_nothing_is_stretched_and_D_is_the_fibre_tensor(sim):
    """λ = 1 and tr D = 2 D0 + D_f at every point: only where the helix fibres reached the
    solid as unit vectors."""
    np.testing.assert_allclose(sim.lam.x.array, 1.0, rtol=0, atol=1e-12)
    D = sim.feedback.D.x.array.reshape(-1, 3, 3)
    d0 = sim.feedback.setup.sad.d0
    np.testing.assert_allclose(np.trace(D, axis1=1, axis2=2), 2 * d0 + D_FIBRE, rtol=1e-12)
    eig = np.linalg.eigvalsh(D)
    assert eig.max() > d0 + 0.5 * (D_FIBRE - d0)


def test_the_endocardial_pressure_inflates_the_cavity_with_the_base_held(sim):
    fb = sim.feedback
    before = CavityVolume(fb.mech.domain, fb.mech.u)()
    summary = sim.run(STEPS * sim.dt)
    assert sim.stopped is None, sim.stopped
    assert fb.mech.load == pytest.approx(1 - np.exp(-STEPS * sim.dt / 0.2), rel=1e-12)
    after = CavityVolume(fb.mech.domain, fb.mech.u)()
    assert after > 1.01 * before, (before, after)
    x = fb.mech.domain.mesh.geometry.x
    base = np.isclose(x[:, 2], 0.5, atol=1e-9)
    moved = fb.mech.deformed(x[base]) - x[base]
    assert base.any() and np.abs(moved).max() < 1e-10
    assert sim.lam.x.array.max() > 1.0 + 1e-4                  # the wall stretched
    assert summary["mechanics"]["D_min_eigenvalue"] > 0


def test_the_active_tension_shortens_the_fibres_where_the_wave_starts():
    with simulation(pressure=False) as s:
        s.run(STEPS * s.dt)
        assert s.stopped is None, s.stopped
        ta, lam = s.Ta.x.array, s.lam.x.array
        active = ta > 0.5 * ta.max()
        assert ta.max() > 0.1 and active.any() and not active.all()
        assert lam[active].max() < 1.0 - 1e-3


@pytest.mark.parametrize("mesh, field", [
    ({"h": -0.1}, "mesh: h must be a positive cell size (cm), got -0.1"),
    ({"h": 0.0}, "mesh: h must be a positive cell size"),
    ({"epi": [0.6, 2.0]}, "mesh: epi (0.6, 2.0) must enclose endo (0.7, 1.7)"),
    ({"endo": [0.7, -1.0]}, "mesh: endo must be two positive semi-axes"),
    ({"base_z": 2.0}, "mesh: base_z (2 cm) must cut the cavity"),
    ({"order": 3}, "mesh: order must be 1 or 2, got 3"),
    ({"size": 1.0}, "mesh.size: unknown field"),
])
def test_bad_sizes_are_refused_naming_the_field(mesh, field):
    with pytest.raises(scenario.ScenarioError) as e:
        scenario.from_dict({"mesh": {"kind": "lv-ellipsoid", **mesh}}, "s")
    assert field in str(e.value), str(e.value)


@pytest.mark.parametrize("change, field", [
    ({"mechanics": {"fibres": {"kind": "helix", "helix_deg": [200.0, 0.0]}}},
     "mechanics.fibres: helix_deg[0] must be an angle within ±180°"),
    ({"mechanics": {"bcs": [{"kind": "fixed", "region": "top"}]}},
     "mechanics.bcs[0].region: the lv-ellipsoid has no boundary region 'top'"),
    ({"mesh": {"kind": "box", "size": [1.0, 1.0, 1.0], "h": 0.5},
      "mechanics": {"bcs": [{"kind": "fixed", "region": "x0"}]}, "stimulus": []},
     "mechanics.fibres: the helix rule takes its surfaces from an lv-ellipsoid mesh"),
])
def test_bad_fibres_and_regions_are_refused_naming_the_field(change, field):
    d = data()
    for section, value in change.items():
        d[section] = d[section] | value if isinstance(value, dict) and section != "mesh" else value
    with pytest.raises(scenario.ScenarioError) as e:
        scenario.from_dict(d, "s")
    assert field in str(e.value), str(e.value)


@pytest.mark.mpi
@pytest.mark.long
def test_two_ranks_match_one_on_the_ventricle(tmp_path):
    """The coupled run (stimulus, pressure, fibre active stress, SAD, SAC), 3 steps, on one
    and two ranks: every field and the deformed nodes within 1e-8."""
    from conftest import assert_final_fields_match, coupled_runs_on_one_and_two_ranks

    text = SCENARIO.read_text().replace("h = 0.25", f"h = {H}").replace(
        "duration = 300.0", "duration = 0.3").replace("tau = 20.0", "tau = 0.2")
    runs = coupled_runs_on_one_and_two_ranks(tmp_path, text)
    assert runs[2][1]["ranks"] == 2 and runs[1][1]["mechanics"]["solves"] == 4
    assert_final_fields_match(runs[1][0], runs[2][0])
    assert np.abs(runs[1][0]["deformed_coords"] - runs[1][0]["coords"]).max() > 1e-4


def test_the_tissue_takes_the_helix_rule_on_the_mesh_it_is_on():
    """[tissue.fibres] kind = "helix" (an EP run on the ventricle): the tissue's D follows the
    helix of the mesh's surfaces, with the angles stated."""
    mesh = {"kind": "lv-ellipsoid", "endo": [0.8, 1.6], "epi": [1.1, 1.9]}
    tissue = {"sigma_l": "0.17 S/m", "sigma_t": "0.02 S/m",
              "fibres": {"kind": "helix", "helix_deg": [70.0, -50.0]}}
    sc = scenario.from_dict({"mesh": mesh, "tissue": tissue}, "s")
    assert sc.diffusion_value().fibres == HelixFibres((0.8, 1.6), (1.1, 1.9), (70.0, -50.0))


def test_under_land_problem_2s_load_the_ventricle_lands_in_the_ellipsoids_band():
    """The left ventricle's MEF scenario under Land's problem 2 (its material and 10 kPa;
    tests/test_mef_ellipsoid.py shows the ellipsoid's pair of meshes converging to the
    benchmark's consensus): at h = 3 mm the apex lies as the ellipsoid's does at that size,
    1.3 % (endo) and 1.0 % (epi) above the consensus; the bands are those rounded up."""
    from test_mef_ellipsoid import LAND_PROBLEM_2, problem_2_apex

    endo, epi = problem_2_apex(SCENARIO, 0.3)
    assert LAND_PROBLEM_2["endo"] < endo < LAND_PROBLEM_2["endo"] * (1 - 0.015)
    assert LAND_PROBLEM_2["epi"] < epi < LAND_PROBLEM_2["epi"] * (1 - 0.012)
