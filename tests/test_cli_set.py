"""``mefx run --set section.key=value`` (and ``mefx demo --set``): the run is the run of the
file that says so; a bad override is refused with the file's one-line error naming the
field, exit 2, nothing written; summary.json records the overrides; a resume whose
overrides change the scenario is refused as a changed file is."""

import json

import pytest
from typer.testing import CliRunner

from mefx.cli import app

TINY = """
name = "tiny"
[mesh]
n = 8
length = 1.0
[time]
dt = 0.1
duration = 3.0
[output]
checkpoint_interval = 1.0
[[stimulus]]
region = "strip"
"""


def mefx(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


@pytest.fixture
def tiny(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    return path


def test_set_changes_the_run_as_the_edited_file_would(tmp_path, tiny):
    r = mefx("run", tiny, "--out", tmp_path / "set", "--set", "time.duration=1",
             "--set", "mesh.n=6", "--json")
    assert r.exit_code == 0, r.output
    summary = json.loads((tmp_path / "set" / "summary.json").read_text())
    assert summary["t_end_ms"] == pytest.approx(1.0)
    assert summary["steps"] == 10                           # 1 ms / 0.1 ms
    edited = tmp_path / "edited.toml"
    edited.write_text(TINY.replace("n = 8", "n = 6").replace("duration = 3.0", "duration = 1"))
    assert mefx("run", edited, "--out", tmp_path / "edited", "--json").exit_code == 0
    by_hand = json.loads((tmp_path / "edited" / "summary.json").read_text())
    assert summary["scenario"] == by_hand["scenario"]
    assert summary["dofs"] == by_hand["dofs"] and summary["steps"] == by_hand["steps"]


@pytest.mark.parametrize("assignment, old, new, field", [
    ("mesh.nn=6", "n = 8\n", "n = 8\nnn = 6\n", "mesh.nn: unknown field"),
    ('mesh.n="six"', "n = 8", 'n = "six"', "mesh.n: Input should be a valid integer"),
    ("time.dt=-0.1", "dt = 0.1", "dt = -0.1", "time.dt: Input should be greater than 0"),
])
def test_a_bad_set_is_refused_with_the_files_line_naming_the_field(tmp_path, tiny, assignment,
                                                                    old, new, field):
    out = tmp_path / "out"
    r = mefx("run", tiny, "--out", out, "--set", assignment)
    assert r.exit_code == 2, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0], lines
    assert not out.exists()
    in_file = tmp_path / "in-file" / "tiny.toml"
    in_file.parent.mkdir()
    in_file.write_text(TINY.replace(old, new))
    r2 = mefx("run", in_file, "--out", out)
    assert r2.exit_code == 2 and not out.exists()
    assert r2.stderr.replace(str(in_file), str(tiny)) == r.stderr


def test_a_set_that_is_not_an_assignment_is_one_line(tmp_path, tiny):
    r = mefx("run", tiny, "--out", tmp_path / "out", "--set", "mesh.n")
    assert r.exit_code == 2
    assert r.stderr.strip() == "mefx: error: --set mesh.n: give section.key=value"
    assert not (tmp_path / "out").exists()


def test_the_summary_records_the_overrides_and_the_run_says_them_first(tmp_path, tiny):
    r = mefx("run", tiny, "--out", tmp_path / "a", "--set", "time.duration=0.5",
             "--set", "stimulus[0].cells=2")
    assert r.exit_code == 0, r.output
    assert r.stderr.splitlines()[0] == "tiny: --set time.duration=0.5 --set stimulus[0].cells=2"
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert summary["overrides"] == ["time.duration=0.5", "stimulus[0].cells=2"]
    assert summary["scenario"]["stimulus"][0]["cells"] == 2
    plain = mefx("run", tiny, "--out", tmp_path / "b", "--set", "time.duration=0.5", "--json")
    assert json.loads(plain.stdout)["overrides"] == ["time.duration=0.5"]
    assert "--set" not in plain.stderr                     # --json: no progress, no echo
    none = mefx("run", tiny, "--out", tmp_path / "c", "--set", "time.duration=0.5",
                "--set", "time.duration=0.2", "--json")
    assert json.loads(none.stdout)["t_end_ms"] == pytest.approx(0.2)    # a later one wins


def test_a_resume_with_a_changed_override_is_refused_and_a_longer_one_goes_on(tmp_path, tiny):
    out = tmp_path / "run"
    first = ("--set", "mesh.n=6", "--set", "time.duration=2")
    assert mefx("run", tiny, "--out", out, *first, "--json").exit_code == 0
    (out / "summary.json").unlink()                         # killed after its 2 ms checkpoint
    for changed in (("--set", "mesh.n=7"), ("--set", "time.dt=0.05", "--set", "mesh.n=6"), ()):
        r = mefx("run", tiny, "--out", out, "--resume", *changed)
        assert r.exit_code == 2, (changed, r.output)
        assert "the scenario changed since the checkpoint" in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1
        assert not (out / "summary.json").exists()
    r = mefx("run", tiny, "--out", out, "--resume", "--set", "mesh.n=6", "--json")
    assert r.exit_code == 0, r.output
    summary = json.loads(r.stdout)
    assert summary["resumed_from_ms"] == pytest.approx(2.0)
    assert summary["t_end_ms"] == pytest.approx(3.0) and summary["overrides"] == ["mesh.n=6"]


def test_demo_takes_set(tmp_path):
    out = tmp_path / "demo"
    r = mefx("demo", "--out", out, "--set", "mesh.n=10", "--set", "time.duration=0.5", "--json")
    assert r.exit_code == 0, r.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"]["mesh"]["n"] == 10 and summary["t_end_ms"] == pytest.approx(0.5)
    assert summary["overrides"] == ["mesh.n=10", "time.duration=0.5"]
    bad = mefx("demo", "--out", tmp_path / "bad", "--set", "mesh.n=1")
    assert bad.exit_code == 2 and not (tmp_path / "bad").exists()
    assert bad.stderr.strip().splitlines() == [
        "mefx: error: <built-in demo>: mesh.n: Input should be greater than or equal to 2 (got 1)"]


def test_the_documented_set_lines_load():
    """The README's and the getting-started page's ``--set`` command lines name keys their
    scenario (a shipped file; my.toml is the demo's) has, with values it accepts."""
    import re
    import tomllib

    from conftest import ROOT
    from mefx import scenario
    from mefx.overrides import apply_overrides

    lines = [line for doc in ("README.md", "docs/getting-started.rst")
             for line in (ROOT / doc).read_text().splitlines()
             if "mefx run" in line and "--set" in line]
    assert len(lines) == 4, lines          # planar-cv, the two beats, my.toml
    for line in lines:
        sets = re.findall(r"--set (\S+)", line)
        path = re.search(r"mefx run (\S+)", line).group(1)
        if path == "my.toml":
            scenario.from_dict(apply_overrides(tomllib.loads(scenario.builtin_text("demo")), sets))
        else:
            sc = scenario.load(ROOT / path, sets)
            assert sc.model_dump() != scenario.load(ROOT / path).model_dump(), line


def test_a_run_stopped_by_a_signal_records_its_overrides(tmp_path, tiny):
    """The summary a SIGINT leaves (mefx.runner's stopped path) names the overrides too."""
    import os
    import signal

    from mefx import runner, scenario
    from mefx.signals import RunInterrupted, stop_on_signals

    class SignalAtStep:
        def start(self, sim):
            pass

        def after_step(self, sim):
            if sim.n == 3:
                os.kill(os.getpid(), signal.SIGINT)

        def finish(self, sim):
            return {}

    sets = ["mesh.n=6", "time.duration=2"]
    out = tmp_path / "stopped"
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(RunInterrupted), stop_on_signals():
            runner.run(scenario.load(tiny, sets), out, show_progress=False, overrides=sets,
                       extra_observers=[SignalAtStep()])
    finally:
        signal.signal(signal.SIGINT, previous)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stopped"]["kind"] == "signal" and summary["overrides"] == sets
