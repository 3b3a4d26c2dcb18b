"""Bad input exits non-zero with one line naming the field, and writes nothing."""

import json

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
              "frames/u_000001.0ms.png"):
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
