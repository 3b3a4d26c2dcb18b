"""What a coupled run does when something goes wrong or is interrupted: the load-path
scheme falling back, a solid that diverges, resume guards, and what the outputs hold."""

import json
import logging
import tomllib

import numpy as np
import pytest
from scipy.spatial import cKDTree

from typer.testing import CliRunner

from conftest import COUPLED, mefx_cmd
from mefx import runner, scenario
from mefx.cli import app


def mefx(*args):
    """The command line in this process (no interpreter start-up); .returncode etc."""
    r = CliRunner().invoke(app, [str(a) for a in args])
    r.returncode = r.exit_code
    return r
from mefx.io.fields import read_fields

def coupled(duration=20.0, mechanics=""):
    return COUPLED.format(duration=duration, mechanics=mechanics)


def test_an_unmet_load_path_tolerance_falls_back_to_the_literal_scheme_and_says_so(tmp_path, caplog):
    """Forced: one refinement allowed, a tolerance no table meets. The run goes on under
    the literal scheme, the summary and the log say so, and it ends with the fields of a
    run that asked for the literal scheme. Both solve the solid to 1e-10: the failed table
    leaves the solid where it was, but the first re-solve starts a new Newton history, and
    at the default 1e-6 the two differ by 3e-8 in u (the tolerance, not the scheme)."""
    forced = scenario.from_dict(tomllib.loads(coupled(
        mechanics="rtol = 1e-10\nload_path = { tol_D = 1e-14, max_depth = 1 }")))
    literal = scenario.from_dict(tomllib.loads(coupled(mechanics="rtol = 1e-10\nscheme = \"literal\"")))
    with caplog.at_level(logging.WARNING, logger="mefx.feedback"):
        a = runner.run(forced, tmp_path / "forced", show_progress=False)
    b = runner.run(literal, tmp_path / "literal", show_progress=False)
    mech = a["mechanics"]
    assert mech["requested_scheme"] == "auto" and mech["scheme"] == "literal"
    assert mech["fallback"].startswith("load-path table: interpolation error")
    assert "after 1 refinements" in mech["fallback"]
    assert any("falling back to the literal scheme" in r.getMessage() for r in caplog.records)
    assert "stopped" not in a and b["mechanics"]["scheme"] == "literal"
    fa, fb = np.load(tmp_path / "forced" / "final.npz"), np.load(tmp_path / "literal" / "final.npz")
    for name in ("V", "v", "w", "T_a", "lambda", "deformed_coords"):
        np.testing.assert_allclose(fa[name], fb[name], rtol=0, atol=1e-12, err_msg=name)


DIVERGING = """
[mechanics]
loading = "static-displacement"
amplitude = 3.0
law = {{ kind = "step", t2 = 1.0 }}
continuation = false
max_it = 4
scheme = "{scheme}"
[[stimulus]]
region = "strip"
[output]
field_interval = 0.5
[time]
duration = 3.0
[mesh]
length = 1.0
n = 6
"""


@pytest.mark.parametrize("scheme", ["literal", "load-path"])
def test_a_solid_that_diverges_mid_run_stops_it_with_exit_4_and_readable_outputs(tmp_path, scheme):
    """The right edge jumps to 3 L at t2 = 1 ms with 4 Newton iterations and no
    continuation: the solve fails at t = 1 ms. Exit code 4, summary.json names it, and
    what was written before is readable: final.npz finite, fields.bp up to the stop."""
    path = tmp_path / "s.toml"
    path.write_text(DIVERGING.format(scheme=scheme))
    out = tmp_path / "out"
    r = mefx("run", path, "--out", out, "--json")
    assert r.returncode == 4, r.stderr
    assert "the run stopped at t = 1 ms: Newton did not converge at t = 1.0 ms" in r.stderr
    summary = json.loads((out / "summary.json").read_text())
    stop = summary["stopped"]
    assert stop["kind"] == "mechanics-diverged" and stop["t_ms"] == pytest.approx(1.0)
    assert summary["steps"] == 10 and summary["mechanics"]["scheme"] == scheme
    final = np.load(out / "final.npz")
    assert final["t_ms"] == pytest.approx(1.0)
    for name in ("V", "v", "w", "T_a", "lambda", "deformed_coords"):
        assert np.all(np.isfinite(final[name])), name
    frames = read_fields(out / "fields.bp", ("V", "u"))
    assert [f["t"] for f in frames] == pytest.approx([0.0, 0.5])
    assert np.all(np.isfinite(frames[-1]["V"]))


def test_fields_bp_holds_the_fields_of_final_npz_on_the_reference_slab_with_u(tmp_path):
    """fields.bp read back with ADIOS2: its last frame is t_end; u, T_a and λ there equal
    final.npz node by node, the geometry is the reference slab and X + u the deformed one
    of final.npz."""
    path = tmp_path / "s.toml"
    path.write_text(coupled(duration=10.0).replace(        # every field, in double
        "[output]", '[output]\nfields = "all"\nfield_precision = "double"'))
    out = tmp_path / "out"
    assert mefx("run", path, "--out", out, "--json").returncode == 0
    final = np.load(out / "final.npz")
    frames = read_fields(out / "fields.bp")
    assert [f["t"] for f in frames] == pytest.approx([0.0, 5.0, 10.0])
    last = frames[-1]
    dist, idx = cKDTree(last["coords"][:, :2]).query(final["coords"])
    assert dist.max() < 1e-12
    for name in ("V", "T_a", "lambda"):
        np.testing.assert_allclose(last[name][idx], final[name], rtol=0, atol=1e-14, err_msg=name)
    disp = last["u"][idx, :2]
    np.testing.assert_allclose(final["coords"] + disp, final["deformed_coords"], atol=1e-14)
    assert np.abs(disp).max() > 1e-3                     # it is loaded by then
    assert {"J", "p", "D_min_eigenvalue", "D_max_eigenvalue"} <= set(last)


@pytest.fixture(scope="module")
def two_rank_runs(tmp_path_factory):
    """A 2-rank run to 20 ms, and one to 10 ms whose summary is then removed: a run
    killed just after its 10 ms checkpoint."""
    root = tmp_path_factory.mktemp("resume2")
    for name, duration in (("whole", 20.0), ("cut", 10.0)):
        # fields.bp in double, so the resumed frames are checked to 1e-12 as final.npz is
        (root / f"{name}.toml").write_text(coupled(duration=duration).replace(
            "[output]", '[output]\nfield_precision = "double"'))
        r = mefx_cmd("run", root / f"{name}.toml", "--out", root / name, "--json", ranks=2)
        assert r.returncode == 0, r.stderr
    (root / "cut" / "summary.json").unlink()
    return root


@pytest.mark.mpi
def test_a_resume_on_two_ranks_ends_equal_to_the_uninterrupted_two_rank_run(two_rank_runs):
    root = two_rank_runs
    r = mefx_cmd("run", root / "whole.toml", "--out", root / "cut", "--resume", "--json", ranks=2)
    assert r.returncode == 0, r.stderr
    summary = json.loads((root / "cut" / "summary.json").read_text())
    assert summary["resumed_from_ms"] == pytest.approx(10.0) and summary["ranks"] == 2
    a, b = np.load(root / "whole" / "final.npz"), np.load(root / "cut" / "final.npz")
    np.testing.assert_array_equal(a["coords"], b["coords"])
    for name in ("V", "v", "w", "T_a", "lambda", "deformed_coords"):
        np.testing.assert_allclose(b[name], a[name], atol=1e-12, rtol=0, err_msg=name)
    frames = read_fields(root / "cut" / "fields-from-10ms.bp", ("V", "u"))
    assert [f["t"] for f in frames] == pytest.approx([10.0, 15.0, 20.0])
    deformed = frames[-1]["coords"] + frames[-1]["u"]            # the reference mesh, warped
    dist, idx = cKDTree(deformed[:, :2]).query(a["deformed_coords"])
    assert dist.max() < 1e-12 and len(frames[-1]["V"]) == len(a["V"])   # ghosts dropped
    np.testing.assert_allclose(frames[-1]["V"][idx], a["V"], atol=1e-12, rtol=0)


def test_resume_refuses_a_changed_scenario_and_a_folder_without_a_checkpoint(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(coupled(duration=10.0))
    out = tmp_path / "run"
    assert mefx("run", path, "--out", out, "--json").returncode == 0
    (out / "summary.json").unlink()
    changed = tmp_path / "changed.toml"
    changed.write_text(coupled(duration=10.0).replace('case = "D"', 'case = "B"'))
    r = mefx("run", changed, "--out", out, "--resume")
    assert r.returncode == 2 and "the scenario changed since the checkpoint" in r.stderr, r.stderr
    longer = tmp_path / "longer.toml"                      # the duration may change
    longer.write_text(coupled(duration=12.0).replace("field_interval = 5.0", "field_interval = 1.0"))
    r = mefx("run", longer, "--out", out, "--resume", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["t_end_ms"] == pytest.approx(12.0)
    r = mefx("run", path, "--out", tmp_path / "empty", "--resume")
    assert r.returncode == 2 and "no complete checkpoint to resume from" in r.stderr, r.stderr
    assert not (tmp_path / "empty" / "summary.json").exists()
