"""The beat as a scenario like any other: ``mefx run scenarios/lv-beat.toml`` runs the
ventricle's coupling in the one coupled run, so the runner's observers (maps, probe,
pseudo-ECG, fields, checkpoints) watch it and its checkpoint resumes it.

Each against a truth computed another way: the record of the file's beat run by the runner
equals (bit for bit to its first checkpoint, 1e-10 after it) the record of the same
BeatSetup driven from Python (``Beat``: the
same run without the runner's observers, which only read); the displacement written beside
the fields is the final state's; a run cut at a checkpoint (its summary removed: a killed
run) and resumed ends as the whole run. (The pseudo-ECG against an independent quadrature
on a 3D mesh: tests/test_ecg.py.)"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
FILE = ROOT / "scenarios" / "lv-beat.toml"

#: the tests' size (h 0.4 cm, the EP refined once), 20 ms, excited at 2 ms; sad+sac so the
#: SAC and D of the solid's state are in the state a resume must bring back
SMALL = ("mesh.h=0.4", "ep.refinement=1", "time.mech_every=200", "time.duration=20.0",
         "stimulus.at_ms=2.0", "feedback.kind=\"sad+sac\"", "output.checkpoint_interval=10.0",
         "output.field_interval=10.0", "analysis.ecg.interval=5.0")


def load(*extra):
    from mefx import scenario

    return scenario.load(FILE, (*SMALL, *extra))


def run(out: Path, *extra, resume=False):
    from mefx import runner

    return runner.run(load(*extra), out, show_progress=False, resume=resume, force=not resume)


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    out = tmp_path_factory.mktemp("beat") / "whole"
    return out, run(out)


@pytest.fixture(scope="module")
def cut_at_10(tmp_path_factory):
    """The beat run to its first checkpoint (10 ms) on one rank, its summary removed: a
    run killed after that checkpoint. Each test resumes a copy of it."""
    cut = tmp_path_factory.mktemp("beat") / "cut"
    run(cut, "time.duration=10.0")
    (cut / "summary.json").unlink()
    return cut


def copy_of(cut: Path, folder: Path) -> Path:
    import shutil

    return Path(shutil.copytree(cut, folder / "cut"))


def test_the_beat_file_is_a_beat_and_names_its_keys_when_wrong():
    from mefx.beat.problem import BeatProblem
    from mefx.scenario import ScenarioError

    assert isinstance(load(), BeatProblem)
    with pytest.raises(ScenarioError, match=r"analysis\.probe"):
        load("analysis.probe=[1.0]")
    with pytest.raises(ScenarioError, match=r"output\.field_interval"):
        load("output.field_interval=-1.0")


def test_the_runner_runs_the_same_beat_as_python(whole):
    from mefx.beat import Beat

    out, summary = whole
    assert summary.get("stopped") is None, summary.get("stopped")
    with Beat(load().setup()) as beat:
        mine = beat.run()
    got = summary["mechanics"]["record"]
    assert len(got) == len(mine["record"]) == 3
    assert got[:2] == mine["record"][:2]                      # bit for bit to the checkpoint
    # from there to 1e-10: the checkpoint at 10 ms drops the solid's factorisation (so a
    # resume takes the same path), which changes the chord Newton's last bits (4e-13)
    for key in ("cavity_pressure_kPa", "cavity_volume_mL", "T_a_max", "V_max", "lambda_max"):
        x = np.array([r[key] for r in got])
        y = np.array([r[key] for r in mine["record"]])
        assert np.abs(x - y).max() <= 1e-10 * np.abs(y).max(), key
    assert [r["phase"] for r in got] == [r["phase"] for r in mine["record"]]
    assert summary["mechanics"]["pv"]["peak_pressure_kPa"] == max(
        r["cavity_pressure_kPa"] for r in got)
    a, b = summary["maps"]["activation"], mine["maps"]["activation"]
    assert a["fraction"] == b["fraction"] > 0.3              # the wave is half-way
    assert (a["min_ms"], a["mean_ms"], a["max_ms"]) == pytest.approx(
        (b["min_ms"], b["mean_ms"], b["max_ms"]), rel=1e-10)


def test_every_observer_writes_its_files_on_the_beat(whole):
    """The runner's own outputs, on the ventricle: fields with u, the maps, the probe
    inside the wall (no warning), the ECG at its three electrodes, a checkpoint."""
    from mefx.io.fields import read_fields

    out, summary = whole
    for name in ("fields.bp", "maps.npz", "ecg.csv", "ecg.png", "activation.npz", "final.npz",
                 "probe.png"):
        assert (out / name).exists(), name
    assert summary["warnings"] == []
    frames = read_fields(out / "fields.bp")
    assert [f["t"] for f in frames] == pytest.approx([0.0, 10.0, 20.0])
    final = np.load(out / "final.npz")
    moved = final["deformed_coords"] - final["coords"]
    assert np.abs(frames[-1]["u"] - moved).max() <= 2.0 ** -24 * np.abs(moved).max() + 1e-12  # float32
    assert np.abs(frames[-1]["u"]).max() > 1e-3                # the filled wall moved (cm)
    table = np.genfromtxt(out / "ecg.csv", delimiter=",", names=True)
    assert list(table.dtype.names) == ["t_ms", "left", "right", "apex"]
    assert table["t_ms"] == pytest.approx(np.arange(0.0, 20.1, 5.0))
    assert np.abs(table["left"]).max() > 0                    # the wave is on


def test_a_beat_cut_at_a_checkpoint_resumes_to_the_whole_run(whole, cut_at_10, tmp_path):
    out, summary = whole
    cut = copy_of(cut_at_10, tmp_path)
    resumed = run(cut, resume=True)
    assert resumed["resumed_from_ms"] == pytest.approx(10.0)
    assert resumed["mechanics"]["record"] == summary["mechanics"]["record"]
    a, b = np.load(out / "final.npz"), np.load(cut / "final.npz")
    for key in ("V", "T_a", "lambda", "deformed_coords"):
        assert np.abs(a[key] - b[key]).max() <= 1e-12 * max(np.abs(a[key]).max(), 1.0), key


# -- stopped by a signal, resumed on the same and on another number of ranks ---------------

def _mefx(args, ranks: int = 1, **kwargs):
    from conftest import BIN

    cmd = [sys.executable, "-m", "mefx", *map(str, args)]
    if ranks > 1:
        cmd = [str(BIN / "mpiexec"), "-n", str(ranks), *cmd]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=ROOT, env={**os.environ, "PYTHONUNBUFFERED": "1"}, **kwargs)


def _sets(*extra):
    return [a for s in (*SMALL, *extra) for a in ("--set", s)]


def _close(a: Path, b: Path, rtol: float) -> dict:
    """Per field of final.npz, max |a − b| (asserted within rtol of the field's size)."""
    x, y = np.load(a / "final.npz"), np.load(b / "final.npz")
    out = {}
    for key in ("V", "Ca_i", "T_a", "lambda", "deformed_coords"):
        d = float(np.abs(x[key] - y[key]).max())
        assert d <= rtol * max(np.abs(x[key]).max(), 1.0), (key, d)
        out[key] = d
    return out


@pytest.mark.slow
def test_sigint_mid_beat_then_resume_ends_as_the_beat_never_stopped(whole, tmp_path):
    """``mefx run`` of the beat file, SIGINT once its first checkpoint (10 ms) is written:
    exit 130, a stopped summary and a checkpoint at the stop; ``--resume`` ends within 1e-10
    of the whole run (the checkpoint at the stop drops the solid's factorisation, so the
    chord Newton's last bits differ from the run that went on)."""
    out, summary = whole
    cut = tmp_path / "cut"
    p = _mefx(["run", FILE, "--out", cut, *_sets()])
    meta = cut / "checkpoint" / "meta.json"
    deadline = time.monotonic() + 300
    while not meta.exists() and p.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=300)
    assert p.returncode == 130, err
    stopped = json.loads((cut / "summary.json").read_text())["stopped"]
    assert stopped["kind"] == "signal" and 10.0 <= stopped["t_ms"] < 20.0, stopped
    r = _mefx(["run", FILE, "--out", cut, "--resume", *_sets()])
    _, err = r.communicate(timeout=300)
    assert r.returncode == 0, err
    again = json.loads((cut / "summary.json").read_text())
    assert again["resumed_from_ms"] == pytest.approx(stopped["t_ms"])
    a, b = summary["mechanics"]["record"], again["mechanics"]["record"]
    assert [x["t_ms"] for x in a] == [x["t_ms"] for x in b]
    for key in ("cavity_pressure_kPa", "cavity_volume_mL", "T_a_max", "V_max"):
        x, y = np.array([r[key] for r in a]), np.array([r[key] for r in b])
        assert np.abs(x - y).max() <= 1e-10 * np.abs(x).max(), key
    _close(out, cut, 1e-10)


def _by_position(final) -> dict:
    """final.npz's nodal arrays in the order of the nodes' reference positions (the
    refined EP mesh numbers its nodes by partition)."""
    order = np.lexsort(np.round(final["coords"], 9).T[::-1])
    return {k: final[k][order] for k in ("V", "Ca_i", "T_a", "lambda", "deformed_coords")}


@pytest.mark.slow
@pytest.mark.mpi
def test_a_beat_cut_on_one_rank_resumes_on_two_within_the_partition_effect(whole, cut_at_10,
                                                                          tmp_path):
    """Cut at 10 ms on one rank (a killed run: its summary removed), resumed on two: its
    end lies within 10× the partition effect of the same beat run whole on one rank and on
    two (the solvers' tolerances make those differ; measured 2026-12-25: V 7.7e-10 mV, T_a
    4e-14 kPa, positions 1.6e-15 cm; the resume lay 7.4e-10 mV from the one-rank run and
    8.1e-10 from the two-rank one). Nodes are matched by position: the refined EP mesh numbers them
    by partition."""
    from conftest import BIN

    if not (BIN / "mpiexec").exists():
        pytest.skip("no mpiexec beside the interpreter")
    one, _ = whole
    two, cut = tmp_path / "two", copy_of(cut_at_10, tmp_path)
    for args in (["--out", two], ["--out", cut, "--resume"]):     # one at a time: 2 cores
        proc = _mefx(["run", FILE, *args, "--json", *_sets()], ranks=2)
        _, err = proc.communicate(timeout=600)
        assert proc.returncode == 0, err
    resumed = json.loads((cut / "summary.json").read_text())      # not a run from 0
    assert resumed["ranks"] == 2 and resumed["resumed_from_ms"] == pytest.approx(10.0)
    x1, x2, xr = (_by_position(np.load(p / "final.npz")) for p in (one, two, cut))
    for key in ("V", "Ca_i", "T_a", "lambda", "deformed_coords"):
        effect = float(np.abs(x1[key] - x2[key]).max())
        print(f"{key}: partition effect {effect:.2e}, resumed - one "
              f"{np.abs(xr[key] - x1[key]).max():.2e}, - two {np.abs(xr[key] - x2[key]).max():.2e}")
        scale = max(np.abs(x1[key]).max(), 1.0)
        assert effect <= 1e-6 * scale, (key, effect)       # the partition effect is small
        for ref in (x1, x2):
            assert np.abs(xr[key] - ref[key]).max() <= 10 * effect + 1e-12 * scale, key
