"""Runs a user can trust: what a scenario implies is checked before the first step, a run
that fails mid-way ends cleanly with readable outputs, a signal stops it resumably, and
its outputs are of a sensible size and say where they came from. Each test here was a
failure a user met (it failed before the fix)."""

import json
import signal
import subprocess
import sys
import time
from io import StringIO

import numpy as np
import pytest

import mefx
from mefx import runner
from mefx import scenario as scn
from mefx.io.fields import read_fields

from conftest import ROOT, assert_scenario_rejected, mefx_cmd

SMALL = {"mesh": {"n": 12, "length": 1.0}, "time": {"duration": 6.0},
         "stimulus": [{"region": "strip"}]}
TP06 = {"mesh": {"n": 8, "length": 0.5}, "time": {"dt": 0.05, "duration": 8.0},
        "ionic": {"model": "tentusscher-panfilov-2006-epi"}, "diffusion": {"d0": 9.53e-4},
        "analysis": {"activation_threshold": 0.0}, "output": {"checkpoint_interval": None}}


def small(**sections) -> scn.Scenario:
    return scn.from_dict({**SMALL, **sections}, "test")


# -- checked before the first step ---------------------------------------------------------

@pytest.mark.parametrize("mesh, section, value, field", [
    ({"n": 4}, "tissue", {"sigma_l": "0.13 S/m", "sigma_t": "0.018 S/m", "fibre": [0, 0, 1]},
     "tissue.fibre: 3 components on a slab mesh (2D); give 2"),
    ({"kind": "box", "size": [0.2, 0.2, 0.1], "h": 0.05}, "tissue",
     {"sigma_l": "0.13 S/m", "sigma_t": "0.018 S/m", "fibre": [0, 1]},
     "tissue.fibre: 2 components on a box mesh (3D); give 3"),
    ({"n": 4}, "analysis", {"probe": [1.0, 1.0, 0.0]}, "analysis.probe: 3 components"),
])
def test_a_vector_of_the_wrong_length_is_refused_naming_the_field(mesh, section, value, field):
    """Before: a 3-vector fibre on the slab was cut to (0, 0) and the run died in PETSc
    (reason -9); a 2-vector on a box was padded with a zero, silently."""
    with pytest.raises(scn.ScenarioError, match=field.replace("(", r"\(").replace(")", r"\)")):
        scn.from_dict({"mesh": mesh, section: value})


def test_a_stimulus_that_reaches_no_node_is_refused_before_anything_is_written(tmp_path):
    """Before: it ran to the end with activated_fraction 0 and exit 0."""
    line = assert_scenario_rejected(tmp_path, """
[mesh]
n = 10
[[stimulus]]
region = "box"
x = [10.0, 11.0]
y = [0.0, 1.0]
""", "stimulus[0]: its box region")
    assert "holds no node of the mesh" in line


def test_an_output_the_mesh_cannot_take_is_refused_before_the_run(tmp_path):
    assert_scenario_rejected(tmp_path, """
[mesh]
kind = "box"
size = [0.3, 0.3, 0.1]
h = 0.05
[analysis]
spiral_tips = true
[[stimulus]]
region = "ball"
centre = [0.1, 0.1, 0.05]
radius = 0.1
""", "analysis.spiral_tips: tips are found on a 2D mesh of triangles")
    assert_scenario_rejected(tmp_path, """
[output]
fields = ["V", "Ca_i"]
[[stimulus]]
region = "strip"
""", "output.fields: no output field(s) ['Ca_i']")


def test_a_stimulus_too_weak_to_excite_a_cell_warns_with_the_number(tmp_path):
    """Before: a ten Tusscher–Panfilov scenario without an amplitude (the default adds
    4 mV) ran to the end without a word. The warning gives the single cell's peak, which
    an independent look at the same cell confirms is below the threshold; a stimulus
    that excites draws no warning."""
    weak = scn.from_dict({**TP06, "stimulus": [{"region": "strip"}]})
    r = runner.run(weak, None, show_progress=False)
    warned = [w for w in r["warnings"] if w.startswith("stimulus[0]:")]
    assert len(warned) == 1 and "the activation threshold is 0" in warned[0]
    peak = float(warned[0].split("at most ")[1].split(" ")[0])
    model = mefx.OdeModel.load("tentusscher-panfilov-2006-epi")
    rest = model.initial_values[model.potential]
    assert rest < peak < rest + 5.0                         # 2 mV/ms × 2 ms, then decay
    assert any(w.startswith("no node reached the activation threshold") for w in r["warnings"])
    strong = scn.from_dict({**TP06, "stimulus": [{"region": "strip", "amplitude": 40.0}]})
    r = runner.run(strong, None, show_progress=False)
    assert not r["warnings"] and r["activation"]["activated_fraction"] > 0


# -- the Python API keeps the command line's guards ------------------------------------------

def test_the_python_api_refuses_a_finished_run_and_force_replaces_it_whole(tmp_path):
    """Before: mefx.run overwrote a finished run without a word, leaving the old run's
    frames beside the new summary."""
    out = tmp_path / "run"
    first = small(output={"snapshots": [2.0, 4.0]})
    mefx.run(first, out, show_progress=False)
    assert len(list((out / "frames").iterdir())) == 2
    with pytest.raises(runner.RunFolderError, match="holds a finished run"):
        mefx.run(small(), out, show_progress=False)
    (out / "notes.txt").write_text("mine")
    mefx.run(small(), out, show_progress=False, force=True)
    assert not (out / "frames").exists(), "the old run's frames stay beside the new run"
    assert (out / "notes.txt").read_text() == "mine", "force removes only a run's outputs"


# -- clean stops --------------------------------------------------------------------------

class FailsAt:
    """An observer that raises at t (on ``rank``, or on all ranks)."""

    def __init__(self, t, rank=None):
        self.t, self.rank = t, rank

    def start(self, sim):
        self._step = int(round(self.t / sim.dt))

    def after_step(self, sim):
        if sim.n == self._step and self.rank in (None, sim.comm.rank):
            raise ValueError("the observer broke")

    def finish(self, sim):
        return {}


def test_an_exception_mid_run_stops_cleanly_with_readable_outputs(tmp_path):
    """Before: an exception in the loop (a figure of a 3D run) left fields.bp, an empty
    checkpoint/ and no summary.json. Now the summary says when, what and where the
    traceback is, and every output up to the stop is readable."""
    out = tmp_path / "run"
    sc = small(output={"field_interval": 1.0})
    r = runner.run(sc, out, show_progress=False, extra_observers=[FailsAt(3.0)])
    stop = r["stopped"]
    assert stop["kind"] == "error" and "ValueError in FailsAt: the observer broke" in stop["message"]
    assert "Traceback" in stop["traceback"]
    assert 3.0 <= stop["t_ms"] <= 3.0 + 2 * sc.time.dt
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stopped"]["kind"] == "error"
    frames = read_fields(out / "fields.bp")
    assert frames[-1]["t"] >= 3.0 and np.all(np.isfinite(frames[-1]["V"]))
    assert np.load(out / "final.npz")["t_ms"] == pytest.approx(r["t_end_ms"])


@pytest.mark.mpi
def test_an_observer_failing_on_one_rank_stops_both_ranks_at_the_same_step(tmp_path):
    """An exception on rank 0 alone (a figure drawn there) must not leave rank 1 waiting in
    the next collective: both ranks stop after the same step, with the same summary."""
    script = tmp_path / "fail.py"
    script.write_text(f"""
import json, sys
sys.path.insert(0, {str(ROOT / 'tests')!r})
import mefx
from mpi4py import MPI
from test_trust import FailsAt, small
r = mefx.run(small(), None, show_progress=False, extra_observers=[FailsAt(2.0, rank=0)])
stop = MPI.COMM_WORLD.bcast(r.get("stopped"), root=0)
print(json.dumps({{"rank": MPI.COMM_WORLD.rank, "kind": stop["kind"], "t": stop["t_ms"]}}))
""")
    from conftest import BIN
    r = subprocess.run([str(BIN / "mpiexec"), "-n", "2", sys.executable, str(script)],
                       capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    seen = [json.loads(m) for m in __import__("re").findall(r"\{[^{}]*\}", r.stdout)]
    assert sorted(s["rank"] for s in seen) == [0, 1]
    assert {s["kind"] for s in seen} == {"error"} and len({s["t"] for s in seen}) == 1


def test_sigterm_stops_a_run_quietly_and_resume_ends_where_the_whole_run_does(tmp_path):
    """Before: SIGTERM killed the run with PETSc's error blocks and no checkpoint at the
    stop. Now: exit 143, one line naming the time, a checkpoint there, and --resume ends
    with the fields of a run never interrupted (1e-12)."""
    text = ('[mesh]\nn = 16\nlength = 1.0\n[time]\nduration = {d}\n[[stimulus]]\n'
            'region = "strip"\nperiod = 300.0\ncount = 100\n[output]\ncheckpoint_interval = 1000.0\n'
            'fields = false\n')
    long = tmp_path / "long.toml"
    long.write_text(text.format(d=30000.0))
    cut = tmp_path / "cut"
    proc = subprocess.Popen([sys.executable, "-m", "mefx", "run", str(long), "--out", str(cut)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    meta = cut / "checkpoint" / "meta.json"
    deadline = time.time() + 120
    while not meta.exists() and time.time() < deadline:        # the loop has started
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert "Traceback" not in err and "PETSC ERROR" not in err
    line = [x for x in err.splitlines() if x.startswith("mefx:")]
    assert len(line) == 1 and "interrupted by SIGTERM at t = " in line[0] and "--resume" in line[0]
    t_stop = json.loads((cut / "checkpoint" / "meta.json").read_text())["t_ms"]
    assert t_stop > 0 and f"t = {t_stop:g} ms" in line[0]
    stopped = json.loads((cut / "summary.json").read_text())["stopped"]     # not finished
    assert (stopped["kind"], stopped["signal"], stopped["t_ms"]) == ("signal", "SIGTERM", t_stop)
    end = float(np.ceil(t_stop / 10.0) * 10.0 + 20.0)        # a little past the stop
    short = tmp_path / "short.toml"
    short.write_text(text.format(d=end))
    assert mefx_cmd("run", short, "--out", cut, "--resume", "--json").returncode == 0
    resumed = json.loads((cut / "summary.json").read_text())
    first = json.loads((cut / "checkpoint" / "meta.json").read_text())
    assert resumed["wall_s_all_attempts"] > resumed["setup_s"] + resumed["wall_s"] + 0.5
    assert first["wall_s"] == pytest.approx(resumed["wall_s_all_attempts"], rel=0.5)
    assert mefx_cmd("run", short, "--out", tmp_path / "whole", "--json").returncode == 0
    a, b = np.load(tmp_path / "whole" / "final.npz"), np.load(cut / "final.npz")
    assert a["t_ms"] == pytest.approx(end)
    for name in ("V", "v", "w"):
        np.testing.assert_allclose(b[name], a[name], atol=1e-12, rtol=0, err_msg=name)


# -- outputs of a sensible size that say where they came from ----------------------------

def test_fields_are_chosen_by_name_and_interval_and_the_mesh_is_written_once(tmp_path):
    """Before: every state every 2 ms, and the mesh again in every frame."""
    import adios2

    out = tmp_path / "pick"
    r = mefx.run(small(output={"fields": {"V": 1.0, "v": 3.0}, "field_precision": "double"}), out,
                 show_progress=False)
    a, b = read_fields(out / "fields-1ms.bp"), read_fields(out / "fields-3ms.bp")
    assert [f["t"] for f in a] == pytest.approx(np.arange(0.0, 6.01, 1.0))
    assert [f["t"] for f in b] == pytest.approx([0.0, 3.0, 6.0])
    assert set(a[0]) == {"t", "coords", "V"} and set(b[0]) == {"t", "coords", "v"}
    final = np.load(out / "final.npz")
    np.testing.assert_array_equal(np.sort(a[-1]["V"]), np.sort(final["V"]))
    with adios2.FileReader(str(out / "fields-1ms.bp")) as f:
        written = [len(blocks) for blocks in f.all_blocks_info("geometry")]
    assert written[0] >= 1 and sum(written[1:]) == 0, "the fixed mesh is written once"
    assert r["output_bytes"]["fields-1ms.bp"] > 0
    default = mefx.run(small(), tmp_path / "default", show_progress=False)
    assert default["fields"]["names"] == ["V"]
    every = mefx.run(small(output={"fields": "all"}), tmp_path / "all", show_progress=False)
    assert every["fields"]["names"] == ["V", "v", "w"]


def test_the_summary_says_what_produced_it_and_the_tissue_it_derived(tmp_path):
    """Versions of mefx, dolfinx, PETSc and the commit; D from the conductivities, checked
    by hand: 0.13 S/m / (1400 /cm × 1 µF/cm²) = 0.0013 S/cm / 1.4e-3 F/cm³ = 0.92857 cm²/s."""
    import dolfinx
    from petsc4py import PETSc

    sc = scn.from_dict({"mesh": {"n": 6, "length": 0.5}, "time": {"duration": 1.0},
                        "tissue": {"sigma_l": "0.13 S/m", "sigma_t": "0.018 S/m"},
                        "stimulus": [{"region": "strip", "amplitude": "50000 uA/cm^3"}]})
    r = mefx.run(sc, tmp_path / "run", show_progress=False)
    v = r["versions"]
    assert v["dolfinx"] == dolfinx.__version__ and v["mefx"] == mefx.__version__
    assert v["petsc"] == ".".join(map(str, PETSc.Sys.getVersion()))
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True,
                          text=True)
    if v["commit"] is not None:                  # run from a checkout (not an installed wheel)
        assert v["commit"] == head.stdout.strip()
    t = r["tissue"]
    assert t["d_l_cm2_per_ms"] == pytest.approx(0.0013 / 1.4e-3 * 1e-3, rel=1e-12)
    assert t["d_t_cm2_per_ms"] == pytest.approx(0.00018 / 1.4e-3 * 1e-3, rel=1e-12)
    assert t["stimulus_rates_per_ms"] == pytest.approx([50000 / 1400])
    fibres = read_fields(tmp_path / "run" / "fibres.bp")      # for ParaView, once
    assert len(fibres) == 1
    f0 = fibres[0]["f0"]
    np.testing.assert_allclose(f0[:, :2], np.tile([1.0, 0.0], (len(f0), 1)), atol=1e-14)


def test_version_names_the_libraries():
    from typer.testing import CliRunner

    import dolfinx
    from mefx.cli import app

    r = CliRunner().invoke(app, ["--version"])
    assert r.exit_code == 0 and r.stdout.startswith(f"mefx {mefx.__version__}")
    assert f"dolfinx {dolfinx.__version__}" in r.stdout and "PETSc 3." in r.stdout


def test_a_run_without_a_terminal_prints_progress_lines_with_an_estimate():
    """Before: with output to a file a long run printed nothing until it ended."""
    from mefx.progress import ProgressLines

    clock = iter(np.arange(0.0, 1000.0, 1.0))          # one second of wall time per call
    stream = StringIO()
    update = ProgressLines(100.0, "run", stream=stream, every_s=1e9, quiet_s=5.0,
                           clock=lambda: float(next(clock)))
    for t in np.arange(1.0, 100.01, 1.0):
        update(float(t))
    lines = stream.getvalue().splitlines()
    assert 9 <= len(lines) <= 11                            # every tenth, after a quiet start
    assert lines[-1].startswith("run: t = 100.0 / 100 ms (100 %)")
    assert "about" in lines[0] and "to go" in lines[0]
    middle = next(x for x in lines if "(50 %)" in x)
    assert "50 s elapsed, about 50 s to go" in middle


def test_every_option_of_every_command_says_what_it_does():
    """Before: several options (demo --out, --json, ...) had no help text."""
    import click
    import typer

    from mefx.cli import app

    group = typer.main.get_command(app)
    missing = [f"{name} {p.opts[0]}" for name, cmd in group.commands.items()
               for p in cmd.params if isinstance(p, click.Option) and not (p.help or "").strip()]
    assert not missing, missing
    assert len(group.commands) >= 6
