"""Bad input exits non-zero with one line naming the field, and writes nothing."""

import json

import numpy as np

import pytest
from typer.testing import CliRunner

from conftest import mefx_cmd
from mefx.cli import app

runner = CliRunner()

GOOD = """
name = "tiny"
[mesh]
n = 8
length = 1.0
[time]
duration = 3.0
[[stimulus]]
region = "strip"
"""

BAD = {
    "dt <= 0": ("[time]\ndt = 0.0\n", "time.dt", "greater than 0"),
    "n < 2": ("[mesh]\nn = 1\n", "mesh.n", "greater than or equal to 2"),
    "mistyped n": ('[mesh]\nn = "ten"\n', "mesh.n", "valid integer"),
    "unknown key": ("[mesh]\nsize = 3\n", "mesh.size", "unknown field"),
    "unknown section": ("[meshh]\nn = 3\n", "meshh", "unknown field"),
    "negative amplitude": ('[[stimulus]]\nregion = "strip"\namplitude = -1.0\n',
                           "stimulus[0].amplitude", "greater than or equal to 0"),
    "missing field": ('[[stimulus]]\nregion = "box"\nx = [0.0, 1.0]\n', "stimulus[0].y", "Field required"),
    "unknown region": ('[[stimulus]]\nregion = "circle"\n', "stimulus[0]", "region must be one of"),
    "unknown mass": ('[monodomain]\nmass = "diagonal"\n', "monodomain.mass", "'consistent' or 'lumped'"),
    "unknown preset": ('[ionic]\npreset = "xyz"\n', "ionic.preset", "'paper'"),
    "unknown ionic parameter": ('[ionic]\noverrides = { tau_q = 1.0 }\n', "ionic.overrides", "tau_q"),
    "indefinite tensor": ("[diffusion]\ntensor = [[1e-3, 0.0], [0.0, -1e-3]]\n", "diffusion.tensor",
                          "positive definite"),
    "invalid TOML": ("[mesh\nn = 3\n", "invalid TOML", ""),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_scenario_is_rejected_naming_the_field(tmp_path, case):
    text, field, allowed = BAD[case]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(path), "--out", str(out)])
    assert r.exit_code == 2, r.output
    lines = [l for l in r.stderr.splitlines() if l]
    assert len(lines) == 1, r.stderr
    assert field in lines[0] and allowed in lines[0], lines[0]
    assert lines[0].startswith("mefx: error: ")
    assert not out.exists(), "nothing may be written on a rejected scenario"


def test_missing_file(tmp_path):
    r = runner.invoke(app, ["run", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "cannot read" in r.stderr


@pytest.mark.parametrize("args,field", [(["--n", "1"], "--n"), (["--dt", "0"], "--dt"),
                                        (["--mass", "foo"], "--mass"), (["--rtol", "2"], "--rtol")])
def test_cv_options_are_validated(args, field):
    r = runner.invoke(app, ["cv", *args, "--json"])
    assert r.exit_code == 2
    assert field in r.stderr and r.stdout == ""


def test_run_writes_everything_and_refuses_to_overwrite(tmp_path):
    path = tmp_path / "good.toml"
    path.write_text(GOOD + "[output]\nsnapshots = [1.0]\nfield_interval = 1.0\n")
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(path), "--out", str(out), "--json"])
    assert r.exit_code == 0, r.output
    summary = json.loads(r.stdout)
    assert summary["steps"] == 30
    for f in ("summary.json", "activation.png", "probe.png", "activation.npz", "fields.bp",
              "frames/V_000001.0ms.png"):
        assert (out / f).exists(), f
    assert summary["fields"]["frames"] == 4
    r = runner.invoke(app, ["run", str(path), "--out", str(out)])
    assert r.exit_code == 2 and "--force" in r.stderr


def test_cv_command_prints_one_json_line():
    r = mefx_cmd("cv", "--n", "40", "--json")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert len(lines) == 1
    data = json.loads(lines[0])
    assert data["n"] == 40 and data["dt_ms"] == 0.1 and data["mass"] == "consistent"
    assert 0.35 < data["cv_m_per_s"] < 0.5
    assert r.stderr == ""  # quiet with --json: no progress bar


def test_demo_show_prints_the_builtin_scenario():
    r = runner.invoke(app, ["demo", "--show"])
    assert r.exit_code == 0 and 'region = "disc"' in r.stdout


def test_demo_runs_end_to_end_and_measures_the_cv_the_cv_command_measures(tmp_path):
    """`make demo` as a user runs it: the built-in scenario into a folder. Its first wave
    is the S1 of `mefx cv` (same slab, Δt, strip, solver), so the two commands' CVs are
    the same arithmetic: equal to round-off."""
    out = tmp_path / "demo"
    r = runner.invoke(app, ["demo", "--out", str(out), "--json"])
    assert r.exit_code == 0, r.output
    summary = json.loads(r.stdout)
    for f in ("summary.json", "final.npz", "activation.npz", "activation.png", "activation_1.png",
              "probe.png", "fields.bp"):
        assert (out / f).exists(), f
    frames = sorted(p.name for p in (out / "frames").iterdir())
    assert frames == [f"V_{t:08.1f}ms.png" for t in (20, 60, 100, 140, 400, 440, 480)]
    on_disk = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
    said = sum(summary["output_bytes"].values())
    assert said <= on_disk < said + 20_000                 # all but summary.json, said
    assert on_disk < 50e6, f"the demo wrote {on_disk / 1e6:.0f} MB (was 412 MB)"
    maps = np.load(out / "activation.npz")
    assert not np.isnan(maps["activation_ms"]).any() and not np.isnan(maps["activation_1_ms"]).any()
    assert maps["activation_1_ms"].min() >= 380.0            # the second wave starts at the disc
    cv = runner.invoke(app, ["cv", "--json"])
    assert cv.exit_code == 0, cv.output
    assert summary["cv_m_per_s"] == pytest.approx(json.loads(cv.stdout)["cv_m_per_s"], rel=1e-12)


def test_mechanics_list_names_every_loading_preset():
    from mefx.loading import PRESETS

    r = runner.invoke(app, ["mechanics", "--list"])
    assert r.exit_code == 0
    lines = r.stdout.strip().splitlines()
    assert [l.split()[0] for l in lines] == list(PRESETS)
    for line, item in zip(lines, PRESETS.values()):
        assert line.endswith(item.description)


def test_bicgstab_ilu_gives_the_direct_solvers_state():
    """The paper's linear solver (BiCGSTAB + ILU, absolute tolerance 1e-5) against MUMPS:
    the same Newton path and a stress that differs by the inner tolerance only (measured
    4e-6 of σ_xx ≈ 18 at n = 10)."""
    lines = {}
    for linear in ("mumps", "bicgstab-ilu"):
        r = runner.invoke(app, ["mechanics", "--n", "10", "--linear", linear, "--json"])
        assert r.exit_code == 0, r.output
        lines[linear] = json.loads(r.stdout)
    a, b = lines["mumps"], lines["bicgstab-ilu"]
    assert b["converged"] and b["newton_iterations"] == a["newton_iterations"]
    np.testing.assert_allclose(b["sigma_centre"], a["sigma_centre"], rtol=0, atol=1e-4)
    assert b["sigma_centre"] != a["sigma_centre"]          # it did run the other solver


def test_force_replaces_a_finished_run_and_leaves_other_files(tmp_path):
    path = tmp_path / "good.toml"
    path.write_text(GOOD + "[output]\nsnapshots = [1.0]\n")
    out = tmp_path / "out"
    assert runner.invoke(app, ["run", str(path), "--out", str(out), "--json"]).exit_code == 0
    (out / "notes.txt").write_text("mine")
    assert (out / "frames" / "V_000001.0ms.png").exists()
    shorter = tmp_path / "shorter.toml"
    shorter.write_text(GOOD.replace("duration = 3.0", "duration = 2.0"))
    r = runner.invoke(app, ["run", str(shorter), "--out", str(out), "--json", "--force"])
    assert r.exit_code == 0, r.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["steps"] == 20 and summary["scenario"]["time"]["duration"] == 2.0
    assert not (out / "frames").exists(), "a frame of the old run was left beside the new one"
    assert (out / "notes.txt").read_text() == "mine"


def test_cv_case_sets_the_papers_d1_and_gs():
    def cv(*args):
        r = runner.invoke(app, ["cv", "--n", "16", "--loading", "cv-static", "--json", *args])
        assert r.exit_code == 0, r.output
        return json.loads(r.stdout)

    for case, d1, gs in (("B", "-7.5e-5", "0"), ("C", "0", "0.125")):
        by_case, by_value = cv("--case", case), cv("--d1", d1, "--gs", gs)
        assert by_case["mef"]["d1"] == float(d1) and by_case["mef"]["gs"] == float(gs)
        assert by_case["cv_m_per_s"] == by_value["cv_m_per_s"]
    assert cv("--case", "C", "--gs", "0")["cv_m_per_s"] == cv("--case", "A")["cv_m_per_s"]
    bad = runner.invoke(app, ["cv", "--case", "E", "--json"])
    assert bad.exit_code == 2 and "--case" in bad.stderr


@pytest.mark.parametrize("command", [["run", "SCENARIO"], ["demo"], ["mechanics", "--n", "4"],
                                     ["reproduce", "baseline-cv", "--quick"]])
def test_out_pointing_at_a_file_is_refused_before_any_work(tmp_path, command):
    scenario = tmp_path / "good.toml"
    scenario.write_text(GOOD)
    target = tmp_path / "a-file"
    target.write_text("keep")
    args = [str(scenario) if a == "SCENARIO" else a for a in command]
    r = runner.invoke(app, [*args, "--out", str(target)])
    assert r.exit_code == 2, r.output
    assert r.stderr.strip() == f"mefx: error: --out {target}: exists and is not a folder"
    assert target.read_text() == "keep"
