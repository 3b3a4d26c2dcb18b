"""Restart on any number of ranks (issue 22): a run killed (SIGKILL, every rank) after a
checkpoint on 2 ranks resumes on 1, one killed on 1 resumes on 2, and each ends where the
runs that were never stopped do, on 1 rank and on 2, observers included, within a multiple
of the partition's own effect; a killed ten Tusscher–Panfilov block run resumes on another
number of ranks with all 19 states; a checkpoint of the old per-rank format is refused."""

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial import cKDTree
from typer.testing import CliRunner

from conftest import (BIN, COUPLED, ROOT, _wait_until_gone, assert_final_fields_match, killed_run,
                      mefx_cmd)
from mefx.cli import app

EP = """
name = "ep-short"
[mesh]
length = 2.0
n = 12
[time]
duration = DURATION
[[stimulus]]
region = "strip"
cells = 3
[analysis]
spiral_tips = true
tips_every = 5
[output]
field_interval = 5.0
checkpoint_interval = 5.0
"""

SCENARIOS = {
    "ep": EP,
    "literal": COUPLED.format(duration="DURATION", mechanics='scheme = "literal"'),
    "load-path": COUPLED.format(duration="DURATION", mechanics='scheme = "load-path"'),
}
CUT, END = 10.0, 20.0
PARTITION_MULTIPLE, ROUND_OFF = 10.0, 1e-14
PROBE = (1.0, 1.0)             # the wave reaches it after the cut

#: This module's run_phase in a process of its own (under mpiexec for 2 ranks).
#: argv: phase[,phase] root [name] (a cut also names its run folder, for the kill to find)
SCRIPT = """
import sys
from pathlib import Path
sys.path.insert(0, {tests!r})
from test_resume_any_ranks import run_phase
for phase in sys.argv[1].split(","):
    run_phase(phase, Path(sys.argv[2]), sys.argv[3:4] or None)
"""
STALL_S = 0.2                  # per step after the cut: the kill lands before the next checkpoint


class Stall:
    """Observer: after the cut, sleeps in every step (the run is SIGKILLed inside one of
    them, with the cut's checkpoint the last written); the numbers are untouched."""

    def start(self, sim):
        pass

    def after_step(self, sim):
        if sim.t > CUT + 1e-9:
            import time

            time.sleep(STALL_S)

    def finish(self, sim):
        return {}


def run_phase(phase: str, root, names=None) -> None:
    """(Without figures.) Each scenario (or those in ``names``) whole (``NAME-whole<ranks>``),
    or to be killed after the cut (``NAME-from<ranks>``: stalled once its checkpoint at the
    cut is written), or the resume of the other rank count's killed run; rank 0 saves an
    extra probe's trace."""
    import tomllib

    from mpi4py import MPI

    from mefx import runner, scenario
    from mefx.analysis.apd import ProbeTrace

    from mefx.io import figures

    for draw in ("isochrones", "surfaces", "trace"):     # PNGs: most of the time, not the point
        setattr(figures, draw, lambda *a, **k: None)
    ranks = MPI.COMM_WORLD.size
    for name, text in SCENARIOS.items():
        if names is not None and name not in names:
            continue
        sc = scenario.from_dict(tomllib.loads(text.replace("DURATION", repr(END))), name)
        out = root / {"whole": f"{name}-whole{ranks}", "cut": f"{name}-from{ranks}",
                      "resume": f"{name}-from{3 - ranks}"}[phase]
        probe = ProbeTrace(PROBE)
        extra = [probe, Stall()] if phase == "cut" else [probe]
        runner.run(sc, out, show_progress=False, resume=phase == "resume", extra_observers=extra)
        if MPI.COMM_WORLD.rank == 0:
            np.savez(out / "probe-trace.npz", t=probe.t, u=probe.u)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Every scenario whole on 1 rank and on 2; killed (SIGKILL) after the cut on 2 ranks
    and resumed on 1 (``NAME-from2``), killed on 1 rank and resumed on 2 (``NAME-from1``).
    The 1-rank whole runs and resumes in this process."""
    root = tmp_path_factory.mktemp("any-ranks")
    with pytest.MonkeyPatch.context() as mp:
        from mefx.io import figures

        for draw in ("isochrones", "surfaces", "trace"):
            mp.setattr(figures, draw, getattr(figures, draw))    # put back afterwards
        _runs(root)
    return root


def _runs(root) -> None:
    if not (BIN / "mpiexec").exists():
        pytest.skip("no mpiexec beside the interpreter")
    script = root / "phase.py"
    script.write_text(SCRIPT.format(tests=str(ROOT / "tests")))
    _kill_each_after_the_cut(root, script)
    run_phase("whole", root)
    r = subprocess.run([str(BIN / "mpiexec"), "-n", "2", sys.executable, str(script),
                        "whole,resume", str(root)], capture_output=True, text=True, timeout=600,
                       cwd=ROOT, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    assert r.returncode == 0, r.stderr[-3000:]
    run_phase("resume", root)               # NAME-from2


def _kill_each_after_the_cut(root, script) -> None:
    """Every scenario's run on 1 and on 2 ranks, all at once, each SIGKILLed (every rank)
    as soon as its checkpoint at the cut is written, while it steps on: left with that
    checkpoint, half-written outputs and no summary."""
    import signal
    import time

    procs = {}
    for ranks in (1, 2):
        for name in SCENARIOS:
            out = root / f"{name}-from{ranks}"
            cmd = [sys.executable, str(script), "cut", str(root), name, str(out)]
            if ranks > 1:
                cmd = [str(BIN / "mpiexec"), "-n", str(ranks), *cmd]
            with open(root / f"{out.name}.stderr", "w") as err:
                procs[out] = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL,
                                              stderr=err, start_new_session=True)
    deadline = time.time() + 300
    while procs and time.time() < deadline:
        for out, proc in list(procs.items()):
            meta = out / "checkpoint" / "meta.json"
            if proc.poll() is not None:
                pytest.fail(f"{out.name} ended before the kill: "
                            f"{(root / f'{out.name}.stderr').read_text()[-2000:]}")
            if meta.exists() and json.loads(meta.read_text())["t_ms"] >= CUT - 1e-9:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
                _wait_until_gone(str(out))
                del procs[out]
        time.sleep(0.02)
    assert not procs, f"no checkpoint at the cut within 300 s: {sorted(p.name for p in procs)}"
    for ranks in (1, 2):
        for name in SCENARIOS:
            out = root / f"{name}-from{ranks}"
            meta = json.loads((out / "checkpoint" / "meta.json").read_text())
            assert (meta["ranks"], meta["t_ms"]) == (ranks, pytest.approx(CUT)), meta
            assert not (out / "summary.json").exists() and not (out / "final.npz").exists()


def _matched(a, b):
    """Index into b of each of a's nodes (final.npz / activation.npz / maps.npz)."""
    dist, idx = cKDTree(b["coords"]).query(a["coords"])
    assert dist.max() < 1e-12 and len(a["coords"]) == len(b["coords"])
    return idx


@pytest.mark.mpi
@pytest.mark.parametrize("written_on", (2, 1))
@pytest.mark.parametrize("name", SCENARIOS)
def test_a_run_resumed_on_another_number_of_ranks_ends_as_the_uninterrupted_run(runs, name,
                                                                               written_on):
    """Killed on ``written_on`` ranks after the cut's checkpoint, resumed on the other
    count: each final field within 1e-10 of the uninterrupted runs on 1 and on 2 ranks, and
    no further from either than PARTITION_MULTIPLE times the partition's own effect (the
    uninterrupted 1-rank against the 2-rank run, measured here) plus round-off of the
    field's size; its observers' records as the uninterrupted run's."""
    whole, cut = runs / f"{name}-whole1", runs / f"{name}-from{written_on}"
    summary = json.loads((cut / "summary.json").read_text())
    assert summary["resumed_from_ms"] == pytest.approx(CUT)
    assert summary["ranks"] == 3 - written_on and summary["t_end_ms"] == pytest.approx(END)
    a, b = np.load(whole / "final.npz"), np.load(cut / "final.npz")
    idx = _matched(a, b)
    names = [k for k in a.files if k not in ("coords", "t_ms")]
    assert {"V", "v", "w", "T_a", "lambda", "deformed_coords"} <= set(names)
    a2 = np.load(runs / f"{name}-whole2" / "final.npz")
    idx2 = _matched(a, a2)
    for field in names:
        diff = np.abs(b[field][idx] - a[field]).max()
        diff2 = np.abs(b[field][idx] - a2[field][idx2]).max()
        partition = np.abs(a2[field][idx2] - a[field]).max()
        bound = PARTITION_MULTIPLE * partition + ROUND_OFF * np.abs(a[field]).max()
        print(f"{name}, killed on {written_on} rank(s): max |{field} - whole| = {diff:.1e} on 1 "
              f"rank, {diff2:.1e} on 2; the partition's effect {partition:.1e}")
        assert max(diff, diff2) < 1e-10, field
        assert max(diff, diff2) <= bound, (field, diff, diff2, partition)
    if name != "ep":                              # the solid moved, and moved on after the cut
        assert np.abs(a["deformed_coords"] - a["coords"]).max() > 1e-3

    act_a, act_b = np.load(whole / "activation.npz"), np.load(cut / "activation.npz")
    i = _matched(act_a, act_b)
    m_a, m_b = act_a["activation_ms"], act_b["activation_ms"][i]
    np.testing.assert_array_equal(np.isnan(m_a), np.isnan(m_b))
    ok = ~np.isnan(m_a)
    assert (m_a[ok] < CUT).any() and (m_a[ok] > CUT).any()    # crossings before and after
    np.testing.assert_allclose(m_b[ok], m_a[ok], rtol=0, atol=1e-10)
    maps_a, maps_b = np.load(whole / "maps.npz"), np.load(cut / "maps.npz")
    i = _matched(maps_a, maps_b)
    for k in ("activation_ms", "repolarisation_ms", "apd90_ms", "apd_ms"):
        np.testing.assert_allclose(maps_b[k][i], maps_a[k], rtol=0, atol=1e-10, err_msg=k)

    p_a, p_b = np.load(whole / "probe-trace.npz"), np.load(cut / "probe-trace.npz")
    assert len(p_a["t"]) == len(p_b["t"]) == round(END / 0.1) + 1
    np.testing.assert_allclose(p_b["t"], p_a["t"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(p_b["u"], p_a["u"], rtol=0, atol=1e-10)
    before = p_a["t"] <= CUT
    assert p_a["u"][~before].max() > 0.5 > p_a["u"][before].max() > p_a["u"][0] + 1e-3
    w = json.loads((whole / "summary.json").read_text())
    assert summary["activation"]["activated_fraction"] == w["activation"]["activated_fraction"]
    if name == "ep":                             # rank 0's samples, restored to rank 0
        got, want = summary["spiral_tips"]["series"], w["spiral_tips"]["series"]
        np.testing.assert_allclose(got.pop("V_max"), want.pop("V_max"), rtol=0, atol=1e-10)
        assert got == want
        assert summary["spiral_tips"]["samples"] == END / 0.1 / 5
    else:
        assert summary["mechanics"]["scheme"] == name
        assert summary["mechanics"]["solves"] >= w["mechanics"]["solves"]


@pytest.mark.mpi
@pytest.mark.parametrize("name", ("literal", "load-path"))
def test_the_uninterrupted_coupled_run_on_two_ranks_matches_one(runs, name):
    """The coupled loop's short run (conftest.COUPLED, 20 ms) under either scheme, never
    stopped: its final fields on 2 ranks within 1e-8 of those on 1 (what the resumes above
    are also held against, and what test_coupling checked of its own two runs)."""
    a, b = (np.load(runs / f"{name}-whole{n}" / "final.npz") for n in (1, 2))
    assert_final_fields_match(a, b)
    for n in (1, 2):
        s = json.loads((runs / f"{name}-whole{n}" / "summary.json").read_text())
        assert (s["ranks"], s["mechanics"]["scheme"]) == (n, name)
    assert np.abs(a["deformed_coords"] - a["coords"]).max() > 1e-3


TP06_BLOCK = """
name = "tp06-block"
[mesh]
kind = "box"
size = [0.6, 0.3, 0.1]
h = 0.05
[time]
dt = 0.05
duration = 60.0
[ionic]
model = "tentusscher-panfilov-2006-epi"
[diffusion]
d0 = 9.53e-4
[[stimulus]]
region = "box"
x = [0.0, 0.1]
y = [0.0, 0.3]
amplitude = 40.0
[analysis]
activation_threshold = 0.0
[output]
fields = false
checkpoint_interval = 2.0
"""


@pytest.mark.mpi
@pytest.mark.long
def test_a_killed_tentusscher_block_run_resumes_with_all_19_states_on_one_rank_and_on_two(
        tmp_path, monkeypatch):
    """Killed (SIGKILL) while the wave crosses the block, resumed on 1 rank: all 19 states
    of the cell model end as in the run that was never killed (1e-10). The same checkpoint
    resumed on 2 ranks ends there to the partition's own round-off: the uninterrupted run
    on 2 ranks differs from the one on 1 by 4e-8 mV in V (CG stops at a relative residual
    of 1e-10) and 4e-10 in r, so there the bound is 1e-8 of each state's size."""
    from mefx.io import figures

    for draw in ("isochrones", "surfaces", "trace"):     # in this process: no PNGs
        monkeypatch.setattr(figures, draw, lambda *a, **k: None)
    scenario = tmp_path / "s.toml"
    scenario.write_text(TP06_BLOCK)
    whole = tmp_path / "whole"
    mefx = CliRunner()
    r = mefx.invoke(app, ["run", str(scenario), "--out", str(whole), "--json"])
    assert r.exit_code == 0, r.output
    cut = killed_run(scenario, tmp_path / "cut", 4.0)
    cut2 = tmp_path / "cut-on-2"
    shutil.copytree(cut, cut2)
    a = np.load(whole / "final.npz")
    states = [k for k in a.files if k not in ("coords", "deformed_coords", "t_ms", "T_a", "lambda")]
    assert len(states) == 19 and {"V", "Ca_i", "Ca_SR", "K_i", "Na_i", "Xr1", "fCass"} <= set(states)
    first = json.loads((whole / "summary.json").read_text())["activation"]
    assert first["activated_fraction"] == 1.0 and first["last_ms"] > 5.0   # mid-wave at 4 ms
    for folder, ranks in ((cut, 1), (cut2, 2)):
        if ranks == 1:
            r = mefx.invoke(app, ["run", str(scenario), "--out", str(folder), "--resume", "--json"])
            assert r.exit_code == 0, r.output
        else:
            r = mefx_cmd("run", scenario, "--out", folder, "--resume", "--json", ranks=ranks)
            assert r.returncode == 0, r.stderr
        summary = json.loads((folder / "summary.json").read_text())
        assert summary["ranks"] == ranks and 4.0 <= summary["resumed_from_ms"] < 60.0
        b = np.load(folder / "final.npz")
        idx = _matched(a, b)
        for name in states:
            diff = np.abs(b[name][idx] - a[name]).max()
            bound = 1e-10 if ranks == 1 else 1e-8 * np.abs(a[name]).max() + 1e-15
            print(f"{name}, resumed on {ranks}: max |resumed - whole| = {diff:.1e} (< {bound:.0e})")
            assert diff < bound, name


def test_a_checkpoint_of_the_old_per_rank_format_is_refused(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(EP.replace("DURATION", "5.0"))
    out = tmp_path / "run"
    mefx = CliRunner()
    r = mefx.invoke(app, ["run", str(path), "--out", str(out), "--json"])
    assert r.exit_code == 0, r.output
    (out / "summary.json").unlink()
    folder = out / "checkpoint"
    meta = json.loads((folder / "meta.json").read_text())
    r = mefx.invoke(app, ["run", str(path), "--out", str(out), "--json", "--resume"])
    assert r.exit_code == 0, r.output                  # the new format resumes
    (out / "summary.json").unlink()
    for p in folder.iterdir():                          # what an older mefx left
        shutil.rmtree(p) if p.is_dir() else p.unlink()
    (folder / "rank0-50.pkl").write_bytes(b"\x80\x05N.")
    old = {k: meta[k] for k in ("t_ms", "n", "ranks", "fingerprint", "wall_s")}
    (folder / "meta.json").write_text(json.dumps(old))
    r = mefx.invoke(app, ["run", str(path), "--out", str(out), "--resume"])
    assert r.exit_code == 2
    assert "written by an older mefx (one file per rank, format 1)" in r.stderr, r.output
    assert not (out / "summary.json").exists()


def test_a_checkpoint_is_refused_by_a_run_on_another_mesh_or_with_other_fields(tmp_path):
    """What ``start_from`` (which vouches for the scenario itself) could otherwise mix up."""
    import tomllib

    from mefx import runner, scenario
    from mefx.coupling import Simulation
    from mefx.io import checkpoint

    def sim(**changes):
        data = tomllib.loads(EP.replace("DURATION", "1.0"))
        data["mesh"] |= changes.pop("mesh", {})
        return Simulation(runner.electro_setup(scenario.from_dict(data | changes)))

    with sim() as s:
        s.run(0.5)
        saver = checkpoint.Checkpointer(tmp_path, 1e30, "fp")
        saver.start(s)
        saver.write(s)
    with sim(mesh={"n": 10}) as s, pytest.raises(checkpoint.CannotResume,
                                                 match="the mesh is not the checkpoint's"):
        checkpoint.restore(s, tmp_path, "fp")
    with sim(ionic={"model": "tentusscher-panfilov-2006-epi"}) as s, \
            pytest.raises(checkpoint.CannotResume, match="does not fit this run: it has "
                          "/simulation/states/v, /simulation/states/w, which this run has not"):
        checkpoint.restore(s, tmp_path, "fp")
    with sim() as s:                                 # the same run takes it
        meta, observers = checkpoint.restore(s, tmp_path, "fp")
        assert s.n == meta["n"] == 5 and s.t == pytest.approx(0.5)
