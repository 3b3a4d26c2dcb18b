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
