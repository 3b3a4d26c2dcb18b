"""mpirun -n 2 gives the same activation times as one process."""

import json

import numpy as np
import pytest
from scipy.spatial import cKDTree

from conftest import mefx_cmd

SCENARIO = """
name = "parallel-check"
[mesh]
length = 3.1
n = 40
[time]
duration = 80.0
[monodomain]
rtol = 1e-13
preconditioner = "{preconditioner}"
[[stimulus]]
region = "strip"
cells = 3
[[stimulus]]
region = "disc"
centre = [2.0, 1.0]
radius = 0.3
start = 5.0
[output]
field_interval = 20.0
"""


@pytest.mark.mpi
@pytest.mark.parametrize("preconditioner", ["jacobi", "icc"])   # icc: block Jacobi on 2 ranks
def test_two_ranks_match_one(tmp_path, preconditioner):
    (tmp_path / "s.toml").write_text(SCENARIO.format(preconditioner=preconditioner))
    runs = {}
    for ranks in (1, 2):
        out = tmp_path / f"n{ranks}"
        r = mefx_cmd("run", tmp_path / "s.toml", "--out", out, "--json", ranks=ranks)
        assert r.returncode == 0, r.stderr
        summary = json.loads((out / "summary.json").read_text())
        assert summary["ranks"] == ranks
        runs[ranks] = np.load(out / "activation.npz"), summary
    (a, s1), (b, s2) = runs[1], runs[2]
    # the global numbering differs between partitions: match nodes by position
    dist, idx = cKDTree(b["coords"]).query(a["coords"])
    assert dist.max() < 1e-12
    t1, t2 = a["activation_ms"], b["activation_ms"][idx]
    assert np.array_equal(np.isnan(t1), np.isnan(t2))
    diff = np.nanmax(np.abs(t1 - t2))
    print(f"max |t_act(1 rank) - t_act(2 ranks)| = {diff:.2e} ms")
    assert diff < 1e-8
    assert s1["probe"]["apd_ms"] == pytest.approx(s2["probe"]["apd_ms"], abs=1e-8)



EP_SMALL = SCENARIO.format(preconditioner="jacobi").replace("length = 3.1\nn = 40", "length = 2.0\nn = 20") \
    .replace("duration = 80.0", "duration = 20.0").replace("centre = [2.0, 1.0]", "centre = [1.4, 1.0]")
#: MPICH's ranks spin while they wait; four of them on two cores then take turns by the
#: scheduler's time slice (100 times slower here). A heavy yield (sleep) hands the core over.
OVERSUBSCRIBED = {"MPIR_CVAR_ENABLE_HEAVY_YIELD": "1"}


def run_on(ranks: int, scenario, out):
    """``mefx run`` on ``ranks`` ranks (4: more than the cores; MPICH's Hydra allows that
    without a flag, Open MPI would need --oversubscribe)."""
    import os
    import subprocess
    import sys

    from conftest import BIN, ROOT

    cmd = [sys.executable, "-m", "mefx", "run", str(scenario), "--out", str(out), "--json"]
    if ranks > 1:
        if not (BIN / "mpiexec").exists():
            pytest.skip("no mpiexec beside the interpreter")
        cmd = [str(BIN / "mpiexec"), "-n", str(ranks), *cmd]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=ROOT,
                       env={**os.environ, "PYTHONUNBUFFERED": "1", **OVERSUBSCRIBED})
    assert r.returncode == 0, r.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ranks"] == ranks
    return summary


@pytest.mark.mpi
def test_four_ranks_oversubscribed_on_the_cores_match_one_as_two_do(tmp_path):
    """``mpiexec -n 4`` whatever the cores (2 here): an EP run's activation times and a
    coupled run's final fields equal the serial run's to the tolerances the 2-rank tests
    hold (1e-8 ms; 1e-8 in every field)."""
    from conftest import COUPLED, assert_final_fields_match

    for kind, text in (("ep", EP_SMALL), ("coupled", COUPLED.format(duration=10.0, mechanics=""))):
        (tmp_path / f"{kind}.toml").write_text(text.replace("[output]", "[output]\nfields = false"))
        for ranks in (1, 4):
            run_on(ranks, tmp_path / f"{kind}.toml", tmp_path / f"{kind}-n{ranks}")
    a, b = (np.load(tmp_path / f"ep-n{n}" / "activation.npz") for n in (1, 4))
    dist, idx = cKDTree(b["coords"]).query(a["coords"])
    assert dist.max() < 1e-12
    t1, t4 = a["activation_ms"], b["activation_ms"][idx]
    assert np.array_equal(np.isnan(t1), np.isnan(t4)) and np.mean(~np.isnan(t1)) > 0.1
    diff = np.nanmax(np.abs(t1 - t4))
    print(f"EP: max |t_act(1 rank) - t_act(4 ranks)| = {diff:.2e} ms")
    assert diff < 1e-8
    a, b = (np.load(tmp_path / f"coupled-n{n}" / "final.npz") for n in (1, 4))
    fields = [k for k in a.files if k not in ("coords", "deformed_coords", "t_ms")]
    assert len(fields) >= 5
    assert_final_fields_match(a, b, names=fields, atol=1e-8)
    assert np.abs(a["deformed_coords"] - a["coords"]).max() > 1e-4    # the solid moved
