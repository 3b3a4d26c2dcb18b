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

from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
FILE = ROOT / "scenarios" / "lv-beat.toml"

#: the tests' size (h 0.4 cm, the EP refined once), 30 ms, excited at 2 ms; sad+sac so the
#: SAC and D of the solid's state are in the state a resume must bring back
SMALL = ("mesh.h=0.4", "ep.refinement=1", "time.mech_every=200", "time.duration=30.0",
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
    assert len(got) == len(mine["record"]) == 4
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
    assert a["fraction"] == b["fraction"] > 0.9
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
    assert [f["t"] for f in frames] == pytest.approx([0.0, 10.0, 20.0, 30.0])
    final = np.load(out / "final.npz")
    assert np.abs(frames[-1]["u"] - (final["deformed_coords"] - final["coords"])).max() < 1e-12
    assert np.abs(frames[-1]["u"]).max() > 1e-3                # the filled wall moved (cm)
    table = np.genfromtxt(out / "ecg.csv", delimiter=",", names=True)
    assert list(table.dtype.names) == ["t_ms", "left", "right", "apex"]
    assert table["t_ms"] == pytest.approx(np.arange(0.0, 30.1, 5.0))
    assert np.abs(table["left"]).max() > 0                    # the wave is on


def test_a_beat_cut_at_a_checkpoint_resumes_to_the_whole_run(whole, tmp_path):
    out, summary = whole
    cut = tmp_path / "cut"
    run(cut, "time.duration=20.0")
    (cut / "summary.json").unlink()                 # as a run killed after its checkpoint
    resumed = run(cut, resume=True)
    assert resumed["resumed_from_ms"] == pytest.approx(20.0)
    assert resumed["mechanics"]["record"] == summary["mechanics"]["record"]
    a, b = np.load(out / "final.npz"), np.load(cut / "final.npz")
    for key in ("V", "T_a", "lambda", "deformed_coords"):
        assert np.abs(a[key] - b[key]).max() <= 1e-12 * max(np.abs(a[key]).max(), 1.0), key
