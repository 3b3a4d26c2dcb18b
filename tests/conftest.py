import os
import subprocess
import sys
from pathlib import Path

import pytest

import mefx  # noqa: F401  (MPI before dolfinx)

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent

# Under `make test` the MPI tests' ranks share the 2 cores with the other pytest worker;
# MPICH's waiting ranks spin by default, and yielding instead made an oversubscribed
# 4-rank EP run 8x faster (102 s -> 12 s of stepping, tests/test_parallel.py)
os.environ.setdefault("MPIR_CVAR_ENABLE_HEAVY_YIELD", "1")


def assert_run_rejects(tmp_path, section: str, text: str, message: str) -> str:
    """``mefx run`` on a scenario of ``[section]`` + ``text`` (and an S1 strip) exits 2 with
    one error line holding ``message`` and writes nothing; returns that line."""
    return assert_scenario_rejected(tmp_path, f"[{section}]\n{text}\n[[stimulus]]\nregion = \"strip\"\n",
                                    message)


def assert_scenario_rejected(tmp_path, toml: str, message: str) -> str:
    """``mefx run`` on the scenario ``toml`` exits 2 with one error line holding
    ``message`` and writes nothing; returns that line."""
    from typer.testing import CliRunner

    from mefx.cli import app

    path = tmp_path / "s.toml"
    path.write_text(toml)
    out = tmp_path / "out"
    r = CliRunner().invoke(app, ["run", str(path), "--out", str(out)])
    assert r.exit_code == 2, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], lines
    assert not out.exists(), "nothing may be written on a rejected scenario"
    return lines[0]


def mefx_cmd(*args, ranks: int = 1, timeout: float = 600):
    """Run the mefx command line (under mpiexec when ranks > 1)."""
    cmd = [sys.executable, "-m", "mefx", *map(str, args)]
    if ranks > 1:
        mpiexec = BIN / "mpiexec"
        if not mpiexec.exists():
            pytest.skip("no mpiexec beside the interpreter")
        cmd = [str(mpiexec), "-n", str(ranks), *cmd]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env, cwd=ROOT)


#: A short coupled run (dynamic traction, case D) shared by the tests of the coupled loop;
#: ``COUPLED.format(duration=..., mechanics="")`` (extra [mechanics] lines in ``mechanics``).
COUPLED = """
name = "coupled-short"
[mesh]
length = 2.0
n = 12
[time]
duration = {duration}
[mechanics]
loading = "dynamic-traction"
law = {{ kind = "sin2", t2 = 2.0, period = 40.0 }}
{mechanics}
[mef]
case = "D"
[[stimulus]]
region = "strip"
cells = 3
[output]
field_interval = 5.0
checkpoint_interval = 5.0
"""


def coupled_runs_on_one_and_two_ranks(tmp_path, scenario_text: str) -> dict:
    """``mefx run`` of the scenario on 1 and 2 ranks: {ranks: (final.npz, summary)}."""
    import json

    import numpy as np

    (tmp_path / "s.toml").write_text(scenario_text)
    runs = {}
    for ranks in (1, 2):
        out = tmp_path / f"n{ranks}"
        r = mefx_cmd("run", tmp_path / "s.toml", "--out", out, "--json", ranks=ranks)
        assert r.returncode == 0, r.stderr
        runs[ranks] = np.load(out / "final.npz"), json.loads((out / "summary.json").read_text())
    return runs


def assert_final_fields_match(a, b, names=("V", "v", "w", "T_a", "lambda"), atol=1e-8) -> None:
    """Two final.npz of one run on different partitions: nodes matched by position, each
    field and the deformed coordinates equal to ``atol``."""
    import numpy as np
    from scipy.spatial import cKDTree

    dist, idx = cKDTree(b["coords"]).query(a["coords"])
    assert dist.max() < 1e-12
    for name in names:
        diff = np.abs(a[name] - b[name][idx]).max()
        print(f"{name}: max |1 rank - 2 ranks| = {diff:.2e}")
        assert diff < atol, name
    np.testing.assert_allclose(a["deformed_coords"], b["deformed_coords"][idx], atol=atol)


def script_on_ranks(script_text: str, folder: Path, ranks: int = 2, timeout: float = 600) -> None:
    """Run a script under ``mpiexec -n ranks`` with ``folder`` as its argument (skipped where
    there is no mpiexec); it must end with status 0."""
    mpiexec = BIN / "mpiexec"
    if not mpiexec.exists():
        pytest.skip("no mpiexec beside the interpreter")
    script = folder / "script_on_ranks.py"
    script.write_text(script_text)
    r = subprocess.run([str(mpiexec), "-n", str(ranks), sys.executable, str(script), str(folder)],
                       capture_output=True, text=True, timeout=timeout,
                       env={**os.environ, "PYTHONUNBUFFERED": "1"})
    assert r.returncode == 0, r.stderr[-3000:]


def json_from_ranks(tmp_path, script_text: str, name: str) -> dict:
    """Run a script (which writes ``{argv[1]}.{rank}.json``) on 1 and 2 ranks:
    {ranks: [each rank's JSON]}."""
    import json

    mpiexec = BIN / "mpiexec"
    if not mpiexec.exists():
        pytest.skip("no mpiexec beside the interpreter")
    script = tmp_path / f"{name}.py"
    script.write_text(script_text)
    out = {}
    for ranks in (1, 2):
        stem = tmp_path / f"{name}-n{ranks}"
        r = subprocess.run([str(mpiexec), "-n", str(ranks), sys.executable, str(script), str(stem)],
                           capture_output=True, text=True, timeout=300,
                           env={**os.environ, "PYTHONUNBUFFERED": "1"})
        assert r.returncode == 0, r.stderr
        out[ranks] = [json.loads(Path(f"{stem}.{k}.json").read_text()) for k in range(ranks)]
    return out


def run_whole_and_killed_then_resumed(tmp_path, scenario: Path, kill_after_ms: float):
    """``mefx run`` of the scenario once whole, once killed (SIGKILL) as soon as a checkpoint
    at t ≥ ``kill_after_ms`` exists and then ``--resume``d: the two run folders."""
    whole = tmp_path / "whole"
    assert mefx_cmd("run", scenario, "--out", whole, "--json").returncode == 0
    cut = killed_run(scenario, tmp_path / "cut", kill_after_ms)
    r = mefx_cmd("run", scenario, "--out", cut, "--resume", "--json")
    assert r.returncode == 0, r.stderr
    return whole, cut


def killed_run(scenario: Path, out: Path, kill_after_ms: float, ranks: int = 1) -> Path:
    """``mefx run`` of the scenario on ``ranks`` ranks into ``out``, killed (SIGKILL, every
    rank) as soon as a checkpoint at t ≥ ``kill_after_ms`` exists; returns ``out``."""
    import json
    import signal
    import time

    cmd = [sys.executable, "-m", "mefx", "run", str(scenario), "--out", str(out), "--json"]
    if ranks > 1:
        if not (BIN / "mpiexec").exists():
            pytest.skip("no mpiexec beside the interpreter")
        cmd = [str(BIN / "mpiexec"), "-n", str(ranks), *cmd]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    meta = out / "checkpoint" / "meta.json"
    deadline = time.time() + 120
    while time.time() < deadline:
        if meta.exists() and json.loads(meta.read_text())["t_ms"] >= kill_after_ms:
            break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    _wait_until_gone(str(out))              # the ranks that mpiexec's proxies still end
    assert not (out / "summary.json").exists(), "the run finished before it could be killed"
    return out


def _wait_until_gone(marker: str, timeout: float = 30.0) -> None:
    """Until no process has ``marker`` in its command line."""
    import time

    def alive() -> bool:
        for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
            try:
                if marker in cmdline.read_bytes().decode(errors="replace"):
                    return True
            except OSError:
                pass
        return False

    deadline = time.time() + timeout
    while alive():
        assert time.time() < deadline, f"a process of {marker} outlived the kill"
        time.sleep(0.05)


#: The modules that take minutes (measured on a clean clone, 2 cores): handed to the
#: pytest-xdist workers first, so that `make test` does not end with one worker running a
#: long module while the other waits (with --dist loadfile a module stays on one worker).
HEAVY_FIRST = ("test_reproduce.py", "test_docs.py", "test_beat.py", "test_load_path.py",
               "test_biv_beat.py", "test_beat_run.py",
               "test_mef3d.py", "test_resume_any_ranks.py", "test_land_converged.py",
               "test_stop_summary.py", "test_scenario_files.py", "test_parallel.py",
               "test_land.py", "test_niederer.py", "test_beat_feedbacks.py",
               "test_beat_metrics.py", "test_sweep_dask.py", "test_commotio_run.py",
               "test_elastodynamics_cases.py")

#: Modules without MPI or long runs, each timed alone (s, all its tests, -p no:xdist, on the
#: 2 cores shared with other work, 2026-12-25): handed out last, longest first, so the
#: workers end on many short modules (a worker takes its next module while its last two
#: tests run) and finish together. Any module named in neither list goes between the two.
LIGHT_LAST = {
    "test_commotio.py": 5.3, "test_mesh_pair.py": 3.3, "test_couplings.py": 2.6,
    "test_benchmark_material.py": 1.6,
    "test_figures.py": 43.8, "test_mef_closed_form.py": 37.8, "test_beat_mesh_file.py": 37.4,
    "test_cells.py": 36.2, "test_docs_match_code.py": 15.6, "test_output_names.py": 15.5,
    "test_config_light.py": 13.3, "test_circulation.py": 12.3, "test_cli_set.py": 11.4,
    "test_closed_loop.py": 11.4, "test_tissue.py": 10.2, "test_ionic.py": 7.8,
    "test_mef_regions.py": 7.6, "test_contraction.py": 7.6, "test_beat_config.py": 4.2,
    "test_materials.py": 4.0, "test_symmetry.py": 3.7, "test_observer_registry.py": 3.4,
    "test_report_contents.py": 3.2, "test_observer_outputs.py": 3.1, "test_atomic.py": 2.8,
    "test_ionic_current.py": 2.6, "test_colour_ranges.py": 2.6, "test_ventricle.py": 2.3,
    "test_cli_help.py": 2.0, "test_probe_placement.py": 1.9, "test_maps.py": 1.7,
    "test_errors.py": 1.6, "test_solid_springs.py": 0.6, "test_elastodynamics_laws.py": 0.3,
    "test_models_validated.py": 0.3, "test_report_groups.py": 0.2, "test_overrides.py": 0.2,
    "test_docs_generated.py": 0.1, "test_elastodynamics_reference.py": 0.1,
    "test_projection.py": 0.1, "test_window.py": 0.1, "test_scenarios_and_stimuli.py": 0.0,
    "test_setup_validated.py": 0.0, "test_scenario_validated_once.py": 0.0}


def module_order(name: str) -> tuple:
    """Where a module's tests go: HEAVY_FIRST in its order, then the modules in neither
    list (in collection order: the sort is stable), then LIGHT_LAST longest first."""
    if name in HEAVY_FIRST:
        return 0, HEAVY_FIRST.index(name), ""
    if name in LIGHT_LAST:
        return 2, -LIGHT_LAST[name], name
    return 1, 0, ""


def pytest_collection_modifyitems(config, items):
    items.sort(key=lambda item: module_order(Path(str(item.fspath)).name))
