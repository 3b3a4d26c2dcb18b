"""A run stopped by SIGTERM or SIGINT says so (issue 31): ``mefx run`` stopped before its
first checkpoint interval, on 1 and on 2 ranks, leaves its checkpoint and summary.json with
a ``stopped`` record (the signal, t, steps, wall time, the files so far), one line on
stderr and exit 128 + the signal, and ``--resume`` from that folder ends with the fields of
the run never stopped; a signal during the set-up (here: inside the Simulation's
construction, on one rank only) stops before the first step just as cleanly; a folder so
stopped is refused without ``--resume``/``--force``; a sweep never takes a stopped case as
done; a beat driven from Python ends like ``mefx run`` (a checkpoint, the record, one line,
128 + the signal) and resumes from it to the beat never stopped."""

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from conftest import BIN, ROOT

SCENARIO = """
name = "stop-summary"
[mesh]
length = 1.0
n = 8
[time]
duration = {duration}
[[stimulus]]
region = "strip"
period = 200.0
count = 1000
[output]
field_interval = 50.0
checkpoint_interval = {interval}
"""

#: ``mefx.cli.main`` with every Simulation's construction first sending SIGTERM to the
#: last rank: a signal that comes during the set-up, at a known point, on one rank only.
SIGNAL_IN_SET_UP = """
import os, signal, sys
from mpi4py import MPI
from mefx import coupling
build = coupling.Simulation.__init__
def build_after_a_signal(self, *args, **kwargs):
    if MPI.COMM_WORLD.rank == MPI.COMM_WORLD.size - 1:
        os.kill(os.getpid(), signal.SIGTERM)
    build(self, *args, **kwargs)
coupling.Simulation.__init__ = build_after_a_signal
from mefx.cli import main
sys.argv = ["mefx", *sys.argv[1:]]
main()
"""


def _command(args, ranks: int, script: Path | None = None) -> list[str]:
    cmd = [sys.executable, *([str(script)] if script else ["-m", "mefx"]), *map(str, args)]
    if ranks > 1:
        if not (BIN / "mpiexec").exists():
            pytest.skip("no mpiexec beside the interpreter")
        cmd = [str(BIN / "mpiexec"), "-n", str(ranks), *cmd]
    return cmd


def _mefx(args, ranks: int = 1, script: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(_command(args, ranks, script), capture_output=True, text=True,
                          timeout=600, cwd=ROOT, env={**os.environ, "PYTHONUNBUFFERED": "1"})


def _whole(path: Path, out: Path, ranks: int) -> None:
    """The run never stopped, the reference a resume must end equal to: on 1 rank through
    the CLI in this process (the same ``mefx run``, without another interpreter's start-up)."""
    if ranks > 1:
        r = _mefx(["run", path, "--out", out, "--json"], ranks)
        assert r.returncode == 0, r.stderr
        return
    from mefx.cli import app

    r = CliRunner().invoke(app, ["run", str(path), "--out", str(out), "--json"])
    assert r.exit_code == 0, r.output


def _scenario(folder: Path, duration: float, interval: float = 1e5) -> Path:
    path = folder / f"s-{duration:g}.toml"
    path.write_text(SCENARIO.format(duration=duration, interval=interval))
    return path


def _one_line(stderr: str, signame: str) -> str:
    assert "Traceback" not in stderr and "PETSC ERROR" not in stderr, stderr
    lines = [x for x in stderr.splitlines() if x.startswith("mefx:")]
    assert len(lines) == 1 and f"interrupted by {signame} at t = " in lines[0], stderr
    return lines[0]


def _assert_stopped_folder(out: Path, ranks: int, signame: str = "SIGTERM") -> dict:
    """summary.json's ``stopped`` record and the checkpoint beside it, at the same step."""
    summary = json.loads((out / "summary.json").read_text())
    meta = json.loads((out / "checkpoint" / "meta.json").read_text())
    stopped = summary["stopped"]
    assert stopped["kind"] == "signal" and stopped["signal"] == signame
    assert stopped["signum"] == getattr(signal, signame)
    assert stopped["t_ms"] == pytest.approx(meta["t_ms"]) == pytest.approx(summary["t_end_ms"])
    assert stopped["steps"] == meta["n"] == summary["steps"]
    assert stopped["checkpoint"] == {"t_ms": meta["t_ms"], "n": meta["n"]}
    assert stopped["wall_s"] >= summary["wall_s"] > 0 and stopped["wall_s"] >= summary["setup_s"]
    assert {"checkpoint", "fields.bp"} <= set(stopped["files"]) == set(summary["files"])
    assert "final.npz" not in stopped["files"]              # a stopped run is not finished
    assert summary["ranks"] == meta["ranks"] == ranks
    return summary


def _assert_same_fields(a: Path, b: Path) -> None:
    x, y = np.load(a / "final.npz"), np.load(b / "final.npz")
    assert x["t_ms"] == pytest.approx(float(y["t_ms"]))
    np.testing.assert_array_equal(x["coords"], y["coords"])
    names = [k for k in x.files if k not in ("coords", "deformed_coords", "t_ms")]
    assert len(names) >= 3 and set(names) == set(y.files) - {"coords", "deformed_coords", "t_ms"}
    for name in names:                        # the potential, v, w, T_a, λ
        np.testing.assert_allclose(y[name], x[name], rtol=0, atol=1e-12, err_msg=name)


@pytest.mark.parametrize("ranks", (1, pytest.param(2, marks=pytest.mark.mpi)))
def test_sigterm_before_the_first_checkpoint_leaves_the_checkpoint_and_a_stopped_summary(
        tmp_path, ranks):
    """SIGTERM once the loop is about to start (fields.bp written by its observers), the
    first checkpoint interval (1e5 ms) far off; on 2 ranks it goes to mpiexec, which hands
    it to both. Then ``--resume`` to a little past the stop equals the run never stopped,
    on the same ranks (1e-12), and its summary replaces the stopped one."""
    cut = tmp_path / "cut"
    proc = subprocess.Popen(_command(["run", _scenario(tmp_path, 1e5), "--out", cut, "--json"],
                                     ranks), cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 300
    while not (cut / "fields.bp").exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 128 + signal.SIGTERM, err
    line = _one_line(err, "SIGTERM")
    summary = _assert_stopped_folder(cut, ranks)
    t_stop = summary["stopped"]["t_ms"]
    assert f"t = {t_stop:g} ms" in line and "--resume" in line and "summary.json" in line
    assert t_stop < 1e5 / 2

    end = math.floor(t_stop) + 3.0
    short = _scenario(tmp_path, end)
    r = _mefx(["run", short, "--out", cut, "--resume", "--json"], ranks)
    assert r.returncode == 0, r.stderr
    resumed = json.loads((cut / "summary.json").read_text())
    assert "stopped" not in resumed and resumed["resumed_from_ms"] == pytest.approx(t_stop)
    assert resumed["wall_s_all_attempts"] > summary["stopped"]["wall_s"]
    _whole(short, tmp_path / "whole", ranks)
    _assert_same_fields(tmp_path / "whole", cut)


@pytest.mark.parametrize("ranks", (1, pytest.param(2, marks=pytest.mark.mpi)))
def test_a_signal_during_the_set_up_stops_before_the_first_step_with_a_summary(tmp_path, ranks):
    """SIGTERM inside the Simulation's construction (on the last rank only: the ranks agree
    before the first step): exit 143, one line, summary.json with ``stopped`` at t = 0
    after 0 steps and a checkpoint there; the folder is refused without ``--resume`` or
    ``--force``; ``--resume`` ends as the run never stopped."""
    script = tmp_path / "signal_in_set_up.py"
    script.write_text(SIGNAL_IN_SET_UP)
    path = _scenario(tmp_path, 6.0, interval=2.0)
    cut = tmp_path / "cut"
    r = _mefx(["run", path, "--out", cut], ranks, script)
    assert r.returncode == 128 + signal.SIGTERM, r.stderr
    assert "t = 0 ms" in _one_line(r.stderr, "SIGTERM")
    summary = _assert_stopped_folder(cut, ranks)
    assert summary["stopped"]["steps"] == 0 and summary["stopped"]["t_ms"] == 0.0

    from mefx.cli import app

    again = CliRunner().invoke(app, ["run", str(path), "--out", str(cut)])
    assert again.exit_code == 2
    assert "holds an unfinished run (checkpoint at t = 0 ms): --resume" in again.stderr
    r = _mefx(["run", path, "--out", cut, "--resume", "--json"], ranks)
    assert r.returncode == 0, r.stderr
    resumed = json.loads((cut / "summary.json").read_text())
    assert "stopped" not in resumed and resumed["resumed_from_ms"] == 0.0
    assert resumed["steps"] == 60
    _whole(path, tmp_path / "whole", ranks)
    _assert_same_fields(tmp_path / "whole", cut)


class SignalAtStep:
    """Observer: sends this process ``signum`` after step ``n``."""

    def __init__(self, n: int, signum: int):
        self.n, self.signum = n, signum

    def start(self, sim):
        pass

    def after_step(self, sim):
        if sim.n == self.n:
            os.kill(os.getpid(), self.signum)

    def finish(self, sim):
        return {}


def test_the_python_api_stops_at_the_next_step_and_a_run_without_checkpoints_says_so(tmp_path):
    """``mefx.run`` inside ``stop_on_signals``: SIGINT after step 3 stops it after step 4
    (the whole step in progress), RunInterrupted carries the summary written to the folder;
    without checkpoints (checkpoint_interval unset) the record says none was written and a
    rerun is told to use --force, not --resume."""
    import tomllib

    from mefx import runner, scenario
    from mefx.signals import RunInterrupted, stop_on_signals

    data = tomllib.loads(SCENARIO.format(duration=6.0, interval=1.0))
    data["output"]["checkpoint_interval"] = None
    sc = scenario.from_dict(data, "api")
    out = tmp_path / "api"
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)   # as at a terminal
    try:
        with pytest.raises(RunInterrupted) as got, stop_on_signals():
            runner.run(sc, out, show_progress=False,
                       extra_observers=[SignalAtStep(3, signal.SIGINT)])
    finally:
        signal.signal(signal.SIGINT, previous)
    e = got.value
    assert (e.signum, e.exit_code, e.checkpoint) == (signal.SIGINT, 130, False)
    assert e.t == pytest.approx(0.4)
    stopped = json.loads((out / "summary.json").read_text())["stopped"]
    assert stopped == e.summary["stopped"]
    assert (stopped["signal"], stopped["steps"], stopped["checkpoint"]) == ("SIGINT", 4, None)
    assert not (out / "checkpoint").exists()
    with pytest.raises(runner.RunFolderError, match="stopped by a signal before any "
                       "checkpoint .*--force to start over"):
        runner.prepare_folder(out)
    runner.prepare_folder(out, force=True)
    assert not (out / "summary.json").exists()


# -- a sweep never takes a stopped case as done -------------------------------------------

def returns_a_stopped_summary(params: dict, case_dir: Path) -> dict:
    """What a case that caught RunInterrupted and returned its summary would give."""
    from mefx import signals

    if params.get("stop"):
        return {"steps": 3, "stopped": signals.stopped_record(signal.SIGTERM, 0.3, 3)}
    return {"steps": 10}


def raises_run_interrupted(params: dict, case_dir: Path) -> dict:
    from mefx.signals import RunInterrupted

    raise RunInterrupted(signal.SIGTERM, 0.3, True)


def test_a_sweep_never_takes_a_case_stopped_by_a_signal_as_done(tmp_path):
    from mefx.experiments.sweep import Case, Interrupted, RESULT_FILE, run_cases

    cases = [Case("a", {"stop": True}), Case("b", {})]
    res = run_cases(cases, returns_a_stopped_summary, tmp_path / "s", workers=1, progress=False)
    assert res["a"]["failed"] and "stopped by SIGTERM" in res["a"]["error"]
    assert res["b"] == {"steps": 10}
    assert not (tmp_path / "s" / "a" / RESULT_FILE).exists()
    again = run_cases(cases, returns_a_stopped_summary, tmp_path / "s", workers=1, progress=False)
    assert (again.summary.skipped, again.summary.failed) == (1, 1)     # "a" is run again

    with pytest.raises(Interrupted) as got:
        run_cases([Case("c", {})], raises_run_interrupted, tmp_path / "t", workers=1,
                  progress=False)
    assert got.value.signum == signal.SIGTERM and got.value.done == 0
    assert not (tmp_path / "t" / "c" / RESULT_FILE).exists()


def test_inside_a_sweep_a_cases_own_stop_on_signals_defers_to_the_sweep():
    """The sweep ends its cases itself (one line for the whole sweep): a run or beat inside
    interrupt_on_signals leaves its handlers alone; outside it they are swapped."""
    from mefx import signals
    from mefx.experiments.sweep import interrupt_on_signals

    with interrupt_on_signals():
        sweeps = signal.getsignal(signal.SIGTERM)
        with signals.stop_on_signals():
            assert signal.getsignal(signal.SIGTERM) is sweeps
    with signals.stop_on_signals():
        assert signal.getsignal(signal.SIGTERM) is signals._record
        with signals.stop_on_signals():                     # nested: the outer one's
            assert signal.getsignal(signal.SIGTERM) is signals._record
        assert signal.getsignal(signal.SIGTERM) is signals._record
    assert signal.getsignal(signal.SIGTERM) is not signals._record


# -- a beat driven from Python ------------------------------------------------------------

#: A 2 ms beat (2 mechanics steps) whose first mechanics step sends it ``argv[2]``; saved
#: to ``argv[1]`` on the stop. Beat.run is called as a script would, nothing around it.
BEAT = """
import os, signal, sys
sys.path.insert(0, {tests!r})
signal.signal(signal.SIGINT, signal.default_int_handler)   # as at a terminal
from test_stop_summary import small_beat
from mefx.beat import Beat

class SignalAtTheFirstStep:
    name = "signal"
    def start(self, beat): pass
    def after_mechanics(self, beat, state):
        if len(beat.record) == 2:
            os.kill(os.getpid(), getattr(signal, sys.argv[2]))
    def finish(self, beat): return None

with Beat(small_beat(), observers=[SignalAtTheFirstStep()]) as beat:
    beat.run(checkpoint=sys.argv[1])
print("not reached", flush=True)
"""


def small_beat():
    """The 2 ms beat of tests/test_beat.py's first test (h = 0.4 cm, 2 mechanics steps)."""
    sys.path.insert(0, str(ROOT / "tests"))
    from test_beat import short

    return short("none", duration=2.0, stimulus_ms=0.0)


@pytest.mark.slow
@pytest.mark.parametrize("signame", ("SIGTERM", "SIGINT"))
def test_a_beat_run_from_python_stops_on_a_signal_with_a_checkpoint_and_one_line(tmp_path,
                                                                                 signame):
    """Before: SIGINT ended a beat in a KeyboardInterrupt traceback, SIGTERM silently, with
    nothing saved. Now: the EP step in progress ends (the signal comes in the observers of
    step 20, the first mechanics step's, so the run stops after step 21, between
    mechanics steps), the beat is saved with ``stopped.json``, one line, status 128 + the
    signal; loaded into a new Beat it ends as the beat never stopped (SIGTERM; SIGINT
    checks the ending only)."""
    from mefx.beat import Beat

    script = tmp_path / "beat.py"
    script.write_text(BEAT.format(tests=str(ROOT / "tests")))
    saved = tmp_path / "saved"
    r = subprocess.run([sys.executable, str(script), str(saved), signame], capture_output=True,
                       text=True, timeout=600, cwd=ROOT)
    assert r.returncode == 128 + getattr(signal, signame), r.stderr
    assert "not reached" not in r.stdout
    line = _one_line(r.stderr, signame)
    assert "t = 1.05 ms" in line and str(saved) in line
    stopped = json.loads((saved / "stopped.json").read_text())
    assert stopped["kind"] == "signal" and stopped["signal"] == signame
    assert (stopped["t_ms"], stopped["steps"], stopped["mechanics_steps"]) == (
        pytest.approx(1.05), 21, 1)
    assert (saved / "checkpoint" / "meta.json").exists()
    if signame == "SIGINT":
        return
    with Beat(small_beat()) as whole:
        out = whole.run()
    with Beat(small_beat()) as resumed:
        resumed.load(saved)
        assert len(resumed.record) == 2 and resumed.sim.t == pytest.approx(1.05)
        again = resumed.run()
    assert again["stopped"] is None and len(again["record"]) == len(out["record"]) == 3
    for key in ("cavity_pressure_kPa", "cavity_volume_mL", "lambda_max", "T_a_max", "V_max"):
        x, y = np.array([r[key] for r in out["record"]]), np.array([r[key] for r in again["record"]])
        assert np.abs(x - y).max() <= 1e-10 * np.abs(x).max(), key


@pytest.mark.slow
def test_a_signal_while_the_beat_is_built_stops_it_before_its_first_step(tmp_path):
    """SIGTERM while the Beat is built, inside a stop_on_signals block: Beat.run stops
    before the first mechanics step (t = 0, the begun state saved); outside the block the
    same Beat then runs its whole 2 ms."""
    from mefx.beat import Beat
    from mefx.signals import RunInterrupted, stop_on_signals

    with stop_on_signals():
        os.kill(os.getpid(), signal.SIGTERM)
        beat = Beat(small_beat())
        with pytest.raises(RunInterrupted) as got:
            beat.run(checkpoint=tmp_path / "saved")
    stopped = got.value.summary["stopped"]
    assert (stopped["t_ms"], stopped["steps"], stopped["mechanics_steps"]) == (0.0, 0, 0)
    assert json.loads((tmp_path / "saved" / "stopped.json").read_text()) == stopped
    assert (tmp_path / "saved" / "checkpoint" / "meta.json").exists() and len(beat.record) == 1
    with beat:
        out = beat.run()
    assert out["stopped"] is None and out["mechanics_steps"] == 2
