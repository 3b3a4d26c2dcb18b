"""The elastodynamics benchmark's cases as scenario files (scenarios/elastodynamics/): the
compressible model that reads the benchmark's law on C, each file loaded with the
benchmark's parameters under their own names, ``--set`` on any of them, bad keys and
values refused naming the key, and short coarse runs: points.csv's columns and sample
times, the cavity filling under pressure alone (0B) and emptying under activation alone
(0A)."""

import csv
from pathlib import Path

import numpy as np
import pytest
import ufl
from mpi4py import MPI
from typer.testing import CliRunner

import dolfinx
from mefx import scenario as scn
from mefx.cli import app
from mefx.elastodynamics.laws import BestelActiveStress, BestelPressure
from mefx.elastodynamics.problem import ElastodynamicsProblem
from mefx.solid import ActiveStress, CardiacModel, Compressible, MooneyRivlin, Penalty
from mefx.solid.materials import MATERIALS, BenchmarkHolzapfelOgden

ROOT = Path(__file__).resolve().parents[1] / "scenarios" / "elastodynamics"
CASES = {"0A": ROOT / "case-0a.toml", "0B": ROOT / "case-0b.toml", "1": ROOT / "case-1.toml"}
COLUMNS = ["time_s", "p0_ux_m", "p0_uy_m", "p0_uz_m", "p1_ux_m", "p1_uy_m", "p1_uz_m",
           "volume_ml"]
#: the coarse, short size of the runs here: cells of 15 mm, 10 ms steps
COARSE = ["mesh.h=0.015", "time.dt=0.01"]

# -- the model: the benchmark's law read on C, nothing added ------------------------------

# the benchmark's Ψ and its finite-difference stress, written once (in numpy) beside the
# material's own test
from test_benchmark_material import BASIS, MESH, fd_stress  # noqa: E402

RNG = np.random.default_rng(5)


def model_stress(model, F, ta) -> np.ndarray:
    one = dolfinx.fem.Constant(MESH, 1.0)
    fibres = tuple(ufl.as_vector(v.tolist()) for v in BASIS)
    S = model.pk2(one * ufl.as_matrix(F.tolist()), None, one * ta, fibres)
    e = dolfinx.fem.Expression(S + 0 * one * ufl.Identity(3), np.array([[0.25] * 3]),
                               comm=MPI.COMM_SELF)
    return e.eval(MESH, np.array([0], dtype=np.int32)).reshape(3, 3)


def test_the_compressible_model_is_the_benchmarks_energy_on_c_plus_the_fibre_stress():
    """S = 2 ∂Ψ/∂C (a finite difference of Ψ written in numpy, κ term included) + τ f0⊗f0,
    at a compressed and sheared F (J ≈ 0.9): nothing else is added; Penalty's reading
    (Ψ on C̄ plus its own κ term) is another stress there."""
    F = np.eye(3) + 0.1 * RNG.normal(size=(3, 3)) - 0.04 * np.eye(3)
    m, tau = BenchmarkHolzapfelOgden(), 2.0e4
    model = CardiacModel(m, ActiveStress("fibre"), Compressible())
    assert not model.incompressible
    want = fd_stress(m, F) + tau * np.outer(BASIS[0], BASIS[0])
    got = model_stress(model, F, tau)
    scale = np.abs(want).max()
    assert scale > 1e4
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-7 * scale)
    other = model_stress(CardiacModel(m, ActiveStress("fibre"), Penalty(1e6)), F, tau)
    assert np.abs(other - want).max() > 1e-2 * scale


def test_compressible_needs_a_material_with_its_own_volumetric_term():
    with pytest.raises(ValueError, match="volumetric.*MooneyRivlin has none"):
        CardiacModel(MooneyRivlin(), None, Compressible())
    with pytest.raises(ValueError, match="volumetric.*BenchmarkHolzapfelOgden has none"):
        CardiacModel(BenchmarkHolzapfelOgden(kappa=0.0), None, Compressible())
    assert MATERIALS["holzapfel-ogden-benchmark"] is BenchmarkHolzapfelOgden


# -- the files ----------------------------------------------------------------------------

@pytest.mark.parametrize("case", CASES)
def test_each_case_file_holds_the_benchmarks_parameters_under_its_names(case):
    p = scn.load(CASES[case])
    assert isinstance(p, ElastodynamicsProblem) and p.scenario.case == case
    sc = p.scenario
    assert sc.material.material() == BenchmarkHolzapfelOgden()
    assert (sc.material.eta, sc.material.rho) == (100.0, 1000.0)
    assert (sc.boundary.alpha_epi, sc.boundary.beta_epi, sc.boundary.alpha_base,
            sc.boundary.beta_base) == (1e8, 5e3, 1e5, 5e3)
    assert (sc.time.dt, sc.time.t_end, sc.time.alpha_m, sc.time.alpha_f) == (1e-3, 1.0, 0.2, 0.4)
    assert sc.mesh.h == 0.005
    active = BestelActiveStress() if case != "0B" else BestelActiveStress(sigma_0=0.0)
    pressure = (BestelPressure.monoventricle() if case != "0A"
                else BestelPressure(sigma_pre=0.0, sigma_mid=0.0))
    assert sc.active.law() == active and sc.pressure.law() == pressure
    pts = sc.analysis.points
    assert pts.times() == pytest.approx(np.linspace(0, 1, 101), abs=1e-15)
    assert pts.at == {"p0": (0.025, 0.03, 0.0), "p1": (0.0, 0.03, 0.0)} and pts.mesh_unit_m == 1


@pytest.mark.parametrize("assignment, read, value", [
    ("material.a_f=20000", lambda s: s.material.material().a_f, 20000.0),
    ("active.sigma_0=1.2e5", lambda s: s.active.law().sigma_0, 1.2e5),
    ("pressure.sigma_mid=1e4", lambda s: s.pressure.law().sigma_mid, 1e4),
    ("boundary.alpha_epi=2e8", lambda s: s.boundary.bcs()[1].stiffness, 2e8),
    ("boundary.beta_base=1e3", lambda s: s.boundary.bcs()[2].damping, 1e3),
    ("material.kappa=5e5", lambda s: s.material.material().kappa, 5e5),
    ("time.dt=5e-4", lambda s: s.time.dt, 5e-4),
])
def test_set_changes_one_parameter_of_a_case(assignment, read, value):
    base = scn.load(CASES["1"]).scenario
    changed = scn.load(CASES["1"], [assignment]).scenario
    assert read(changed) == value != read(base)


@pytest.mark.parametrize("assignment, message", [
    ("material.af=1.0", "material.af: unknown field; allowed: a, b, a_f"),
    ("boundaries.alpha_epi=1.0", "boundaries: unknown field; allowed: kind, name"),
    ("material.kappa=-1", "material.kappa: Input should be greater than 0"),
    ("active.sigma_0=strong", "active.sigma_0: Input should be a valid number"),
    ("time.alpha_f=0.7", "time.alpha_f: must lie in [alpha_m, 1/2]"),
    ("mesh.h=0.05", "mesh: monoventricle.h (0.05 m) must be smaller"),
    ("active.t_dias=0.1", "active: BestelActiveStress.t_dias must be after t_sys"),
])
def test_a_bad_key_or_value_is_refused_naming_the_key(assignment, message):
    with pytest.raises(scn.ScenarioError) as e:
        scn.load(CASES["1"], [assignment])
    assert message in str(e.value) and str(CASES["1"]) in str(e.value)
    result = CliRunner().invoke(app, ["run", str(CASES["1"]), "--out", "unused",
                                      "--set", assignment])
    assert result.exit_code == 2 and message in result.output


# -- short coarse runs --------------------------------------------------------------------

def read_points(folder: Path):
    with open(folder / "points.csv") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array(rows[1:], dtype=float)


def test_a_short_run_writes_points_csv_at_the_benchmarks_sample_times(tmp_path):
    """Case 0B through ``mefx run`` at 15 mm cells and 10 ms steps to 30 ms: the columns of
    the issue, the first four of the 101 sample times; the pressure alone fills the cavity
    (the endocardial follower load pushes the wall out of it), more as p(t) grows."""
    out = tmp_path / "0b"
    sets = [*COARSE, "time.t_end=0.03"]
    result = CliRunner().invoke(app, ["run", str(CASES["0B"]), "--out", str(out),
                                      *sum((["--set", s] for s in sets), [])])
    assert result.exit_code == 0, result.output
    header, rows = read_points(out)
    assert header == COLUMNS
    np.testing.assert_array_equal(rows[:, 0], [0.0, 0.01, 0.02, 0.03])
    volume = rows[:, -1]
    assert np.all(np.diff(volume) > 0), volume
    assert np.all(rows[0, 1:-1] == 0.0)
    import json

    summary = json.loads((out / "summary.json").read_text())
    assert summary["overrides"] == sets and summary["steps"] == 3
    assert summary["elastodynamics"]["case"] == "0B"
    assert summary["elastodynamics"]["volume_ml"]["max"] == pytest.approx(volume[-1])


def test_activation_alone_empties_the_cavity_and_pulls_the_base_to_the_apex(tmp_path):
    """Case 0A with systole from t = 0 (active.t_sys = 0, so τ rises at once, ≈ 21 kPa
    at 30 ms), coarse: the fibre stress shortens the wall, the cavity's volume falls
    and p0 (near the base) moves towards the apex (−x), as every code's case 0A does."""
    p = scn.load(CASES["0A"], [*COARSE, "time.t_end=0.03", "active.t_sys=0.0"])
    result = p.run(tmp_path / "0a", show_progress=False)
    header, rows = read_points(tmp_path / "0a")
    volume = rows[:, -1]
    assert np.all(np.diff(volume) < 0), volume
    assert rows[-1, header.index("p0_ux_m")] < 0
    assert result["elastodynamics"]["pressure_max_pa"] == 0.0
    assert result["elastodynamics"]["tau_max_pa"] > 1.5e4


def test_reading_a_case_imports_no_solver():
    """As every scenario file: checking one loads no dolfinx, PETSc, UFL, basix or FFCx
    (a fresh interpreter, this one has them)."""
    import subprocess
    import sys

    code = ("import sys, mefx.scenario as scn; scn.load(sys.argv[1], ['mesh.h=0.01']); "
            "print(sorted(m for m in ('dolfinx', 'petsc4py', 'ufl', 'basix', 'ffcx') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code, str(CASES["1"])], capture_output=True,
                         text=True, check=True).stdout.strip()
    assert out == "[]"


@pytest.mark.long
@pytest.mark.mpi
def test_two_ranks_write_the_same_points_csv_as_one(tmp_path):
    """Case 1, coarse, three 10 ms steps: ``mpiexec -n 2`` gives the serial file to round-off
    (measured 3e-13 mL, displacements far below)."""
    from conftest import mefx_cmd

    sets = sum((["--set", s] for s in [*COARSE, "time.t_end=0.03"]), [])
    for ranks in (1, 2):
        mefx_cmd("run", str(CASES["1"]), "--out", str(tmp_path / f"r{ranks}"), "--json", *sets,
                 ranks=ranks)
    (h1, one), (h2, two) = (read_points(tmp_path / f"r{r}") for r in (1, 2))
    assert h1 == h2 == COLUMNS and one.shape == (4, 8)
    assert np.abs(one[-1, 1:7]).max() > 1e-4                  # m: it moved
    np.testing.assert_allclose(two[:, 1:7], one[:, 1:7], rtol=0, atol=1e-12)
    np.testing.assert_allclose(two[:, 7], one[:, 7], rtol=1e-12)
