"""mpirun -n 2 gives the same activation times as one process; so does mpiexec -n 4 on
two cores, for an EP run and a coupled one.

Each rank count runs all of its scenarios in one process (one mpiexec), without the PNGs
(the numbers compared are the run's activation.npz, final.npz and summary.json)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial import cKDTree

from conftest import BIN, COUPLED, ROOT, assert_final_fields_match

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


EP_SMALL = SCENARIO.format(preconditioner="jacobi").replace("length = 3.1\nn = 40", "length = 2.0\nn = 20") \
    .replace("duration = 80.0", "duration = 20.0").replace("centre = [2.0, 1.0]", "centre = [1.4, 1.0]")
#: MPICH's ranks spin while they wait; four of them on two cores then take turns by the
#: scheduler's time slice (100 times slower here). A heavy yield (sleep) hands the core over.
OVERSUBSCRIBED = {"MPIR_CVAR_ENABLE_HEAVY_YIELD": "1"}
SCENARIOS = {
    "jacobi": SCENARIO.format(preconditioner="jacobi"),
    "icc": SCENARIO.format(preconditioner="icc"),            # icc: block Jacobi on 2 ranks
    "ep": EP_SMALL.replace("[output]", "[output]\nfields = false"),
    "coupled": COUPLED.format(duration=10.0, mechanics="").replace("[output]", "[output]\nfields = false"),
}
#: the scenarios each rank count runs (4: more ranks than the cores)
ON = {1: tuple(SCENARIOS), 2: ("jacobi", "icc"), 4: ("ep", "coupled")}

#: argv: the scenario files; each runs (as ``mefx run`` does, less the PNGs) into
#: NAME-n{ranks} beside its file
SCRIPT = """
import sys
from pathlib import Path

from mpi4py import MPI

from mefx import runner, scenario
from mefx.io import figures

for draw in ("isochrones", "surfaces", "trace"):
    setattr(figures, draw, lambda *a, **k: None)
for path in map(Path, sys.argv[1:]):
    runner.run(scenario.load(path), path.with_name(f"{path.stem}-n{MPI.COMM_WORLD.size}"),
               show_progress=False)
"""


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Every scenario on one rank, jacobi and icc on 2, ep and coupled on 4 (MPICH's Hydra
    allows more ranks than cores without a flag, Open MPI would need --oversubscribe):
    {(name, ranks): run folder}."""
    root = tmp_path_factory.mktemp("parallel")
    for name, text in SCENARIOS.items():
        (root / f"{name}.toml").write_text(text)
    (root / "run.py").write_text(SCRIPT)
    folders = {}
    for ranks, names in ON.items():
        cmd = [sys.executable, str(root / "run.py"), *(str(root / f"{n}.toml") for n in names)]
        if ranks > 1:
            if not (BIN / "mpiexec").exists():
                pytest.skip("no mpiexec beside the interpreter")
            cmd = [str(BIN / "mpiexec"), "-n", str(ranks), *cmd]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=ROOT,
                           env={**os.environ, "PYTHONUNBUFFERED": "1", **OVERSUBSCRIBED})
        assert r.returncode == 0, r.stderr[-3000:]
        for name in names:
            folders[name, ranks] = out = root / f"{name}-n{ranks}"
            assert json.loads((out / "summary.json").read_text())["ranks"] == ranks
    return folders


def activation_difference(a, b) -> float:
    """max |t_act(a) - t_act(b)| over the nodes, matched by position (the global numbering
    differs between partitions), which must activate in both or neither."""
    dist, idx = cKDTree(b["coords"]).query(a["coords"])
    assert dist.max() < 1e-12
    t1, t2 = a["activation_ms"], b["activation_ms"][idx]
    assert np.array_equal(np.isnan(t1), np.isnan(t2)) and np.mean(~np.isnan(t1)) > 0.1
    return np.nanmax(np.abs(t1 - t2))


@pytest.mark.mpi
@pytest.mark.parametrize("preconditioner", ["jacobi", "icc"])
def test_two_ranks_match_one(runs, preconditioner):
    one, two = runs[preconditioner, 1], runs[preconditioner, 2]
    diff = activation_difference(np.load(one / "activation.npz"), np.load(two / "activation.npz"))
    print(f"max |t_act(1 rank) - t_act(2 ranks)| = {diff:.2e} ms")
    assert diff < 1e-8
    s1, s2 = (json.loads((f / "summary.json").read_text()) for f in (one, two))
    assert s1["probe"]["apd_ms"] == pytest.approx(s2["probe"]["apd_ms"], abs=1e-8)


@pytest.mark.mpi
def test_four_ranks_oversubscribed_on_the_cores_match_one_as_two_do(runs):
    """``mpiexec -n 4`` whatever the cores (2 here): an EP run's activation times and a
    coupled run's final fields equal the serial run's to the tolerances the 2-rank tests
    hold (1e-8 ms; 1e-8 in every field)."""
    diff = activation_difference(*(np.load(runs["ep", n] / "activation.npz") for n in (1, 4)))
    print(f"EP: max |t_act(1 rank) - t_act(4 ranks)| = {diff:.2e} ms")
    assert diff < 1e-8
    a, b = (np.load(runs["coupled", n] / "final.npz") for n in (1, 4))
    fields = [k for k in a.files if k not in ("coords", "deformed_coords", "t_ms")]
    assert len(fields) >= 5
    assert_final_fields_match(a, b, names=fields, atol=1e-8)
    assert np.abs(a["deformed_coords"] - a["coords"]).max() > 1e-4    # the solid moved
