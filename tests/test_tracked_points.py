"""Tracked points (:mod:`mefx.analysis.points`, ``[analysis.points]``): on a solid moved
by a known affine displacement u(X, t) = g(t) (A X + b), points.csv holds the exact
values at the points at exactly the requested times (on steps and between them), on one
rank and on two; through a scenario, the file is the run's displacement at a node."""

import csv
import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from mpi4py import MPI

import dolfinx
from conftest import COUPLED, mefx_cmd, script_on_ranks
from mefx import scenario
from mefx.analysis.points import PointProbe, TrackedPoints, columns, sample_times
from mefx.errors import GeometryError

A = np.array([[0.1, 0.2, -0.3], [0.05, -0.1, 0.2], [0.3, 0.1, 0.0]])
B = np.array([0.01, -0.02, 0.03])
POINTS = {"p0": (0.5, 0.5, 0.5), "p1": (1.5, 0.25, 0.75), "corner": (2.0, 1.0, 1.0)}
DT_MS = 0.4
TIMES_S = [0.0, 0.0012, 0.002, 0.0031, 0.004]    # on steps (0, 2, 4 ms), between (1.2, 3.1)
STEPS = 10


def g(t_s: float) -> float:
    """The displacement's time factor: a zigzag between the steps (1 ± 0.3), linear
    within each, so a sample between two steps is their interpolation exactly, and an
    interpolation from any other step is not."""
    steps = np.arange(STEPS + 1) * DT_MS * 1e-3
    return float(np.interp(t_s, steps, 1 + 0.3 * (-1.0) ** np.arange(STEPS + 1)))


def run_affine(comm, folder: Path, cut_after: int | None = None) -> TrackedPoints:
    """A solid (P2 in a Taylor–Hood state, sub-function 0) on a box, u = g(t)(A X + b) at
    every step of a fake run of DT_MS steps; the cavity volume 2 g(t) mL. ``cut_after``: a
    new observer takes over after that step, started and then given the old one's
    checkpoint state (as a resumed run does)."""
    import basix.ufl

    mesh = dolfinx.mesh.create_box(comm, [[0, 0, 0], [2, 1, 1]], [4, 3, 3])
    P2 = basix.ufl.element("Lagrange", "tetrahedron", 2, shape=(3,))
    P1 = basix.ufl.element("Lagrange", "tetrahedron", 1)
    state = dolfinx.fem.Function(dolfinx.fem.functionspace(mesh, basix.ufl.mixed_element([P2, P1])))
    sim = SimpleNamespace(t=0.0, comm=comm)

    def move(t_ms):
        sim.t = t_ms
        state.sub(0).interpolate(lambda x: g(1e-3 * t_ms) * (A @ x + B[:, None]))

    def observer():
        return TrackedPoints(POINTS, TIMES_S, lambda s: state.sub(0),
                             volumes=lambda s: {"volume_ml": 2.0 * g(1e-3 * s.t)}, length_m=0.01)

    obs = observer()
    move(0.0)
    obs.start(sim)
    for n in range(1, STEPS + 1):
        move(n * DT_MS)
        obs.after_step(sim)
        if n == cut_after:
            saved = obs.checkpoint_state()
            obs = observer()
            obs.start(sim)
            obs.restore_state(saved)
    if comm.rank == 0:
        obs.write_outputs(SimpleNamespace(folder=folder))
    return obs


def read(path: Path):
    with open(path) as f:
        rows = list(csv.reader(f))
    return rows[0], np.array(rows[1:], float)


def check_file(path: Path) -> None:
    header, data = read(path)
    assert header == ["time_s", "p0_ux_m", "p0_uy_m", "p0_uz_m", "p1_ux_m", "p1_uy_m",
                      "p1_uz_m", "corner_ux_m", "corner_uy_m", "corner_uz_m", "volume_ml"]
    assert data[:, 0].tolist() == TIMES_S                       # exactly, as requested
    for row in data:
        t = row[0]
        want = [0.01 * g(t) * (A @ np.array(p) + B) for p in POINTS.values()]
        np.testing.assert_allclose(row[1:10], np.concatenate(want), rtol=1e-13, atol=1e-17)
        assert row[10] == pytest.approx(2.0 * g(t), rel=1e-13)


def test_the_file_holds_the_affine_displacement_at_the_requested_times(tmp_path):
    obs = run_affine(MPI.COMM_SELF, tmp_path)
    check_file(tmp_path / "points.csv")
    summary = obs.finish(None)["points"]
    assert summary["samples"] == 5 and summary["missed_samples"] == 0
    assert summary["longest_interpolation_s"] == pytest.approx(DT_MS * 1e-3)


def test_two_ranks_write_the_same_exact_values(tmp_path):
    script = f"""
import sys
from pathlib import Path
from mpi4py import MPI
sys.path.insert(0, {str(Path(__file__).parent)!r})
from test_tracked_points import run_affine
run_affine(MPI.COMM_WORLD, Path(sys.argv[1]))
"""
    script_on_ranks(script, tmp_path, ranks=2)
    check_file(tmp_path / "points.csv")


@pytest.mark.parametrize("cut_after", [5, 7], ids=["on a sample", "before one"])
def test_a_resumed_observer_writes_the_same_file(tmp_path, cut_after):
    """Cut after step 5 (2 ms, a sample) or 7 (2.8 ms: the 3.1 ms sample is due between
    steps 7 and 8, so step 7's values travel in the checkpoint)."""
    obs = run_affine(MPI.COMM_SELF, tmp_path, cut_after=cut_after)
    check_file(tmp_path / "points.csv")
    assert obs.finish(None)["points"]["samples"] == len(TIMES_S)


def test_sample_times_and_columns():
    assert sample_times(interval_s=0.01, until_s=1.0) == [k * 0.01 for k in range(101)]
    assert len(sample_times(interval_s=0.01, until_s=1.0)) == 101
    assert sample_times([0.0, 0.5]) == [0.0, 0.5]
    for bad, message in (([0.2, 0.1], "increase strictly"), ([-1.0], ">= 0"), ([], "at least")):
        with pytest.raises(ValueError, match=message):
            sample_times(bad)
    with pytest.raises(ValueError, match="exactly one"):
        sample_times([0.1], 0.1, 1.0)
    assert columns(["p0", "p1"], 3, ["volume_ml"]) == [
        "time_s", "p0_ux_m", "p0_uy_m", "p0_uz_m", "p1_ux_m", "p1_uy_m", "p1_uz_m", "volume_ml"]
    assert columns(["p2"], 2) == ["time_s", "p2_ux_m", "p2_uy_m"]


def test_a_point_outside_the_mesh_is_named():
    mesh = dolfinx.mesh.create_unit_cube(MPI.COMM_SELF, 2, 2, 2)
    with pytest.raises(GeometryError, match=r"^far \(2\.0, 0\.5, 0\.5\) lies outside the mesh$"):
        PointProbe(mesh, [(0.5, 0.5, 0.5), (2.0, 0.5, 0.5)], ["near", "far"])


SLAB_POINTS = """
[analysis.points]
at = {{ a = [1.0, 0.5], b = [{bx}, 1.0] }}
times_s = [0.0, 0.001, 0.002]
"""


def test_a_scenario_with_a_solid_writes_points_csv(tmp_path):
    """The coupled slab (cm) for 2 ms: the last row is the run's displacement at the
    nodes (1, 0.5) and (2, 1) cm (final.npz: deformed − reference), in m."""
    text = COUPLED.format(duration=2.0, mechanics="") + SLAB_POINTS.format(bx=2.0)
    (tmp_path / "s.toml").write_text(text)
    out = tmp_path / "out"
    r = mefx_cmd("run", tmp_path / "s.toml", "--out", out, "--json")
    assert r.returncode == 0, r.stderr
    header, data = read(out / "points.csv")
    assert header == ["time_s", "a_ux_m", "a_uy_m", "b_ux_m", "b_uy_m"]
    assert data[:, 0].tolist() == [0.0, 0.001, 0.002]
    assert np.abs(data[-1, 1:]).max() > 0                      # it moved
    final = np.load(out / "final.npz")
    X, x = final["coords"][:, :2], final["deformed_coords"][:, :2]
    for k, p in enumerate(((1.0, 0.5), (2.0, 1.0))):
        node = np.argmin(np.linalg.norm(X - p, axis=1))
        assert np.linalg.norm(X[node] - p) < 1e-12
        np.testing.assert_allclose(data[-1, 1 + 2 * k: 3 + 2 * k], 0.01 * (x[node] - X[node]),
                                   rtol=1e-5, atol=1e-12)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["points"]["samples"] == 3 and "points.csv" in summary["files"]


def test_a_scenario_point_outside_the_solid_is_refused_before_the_run(tmp_path):
    sc = scenario.from_dict(_toml(COUPLED.format(duration=2.0, mechanics="")
                                  + SLAB_POINTS.format(bx=3.0)), "slab")
    from mefx import runner

    with pytest.raises(scenario.ScenarioError, match=r"analysis\.points\.at: b \(3\.0, 1\.0, "
                                                     r"0\.0\) lies outside the mesh"):
        runner.run(sc, None, show_progress=False)


def _toml(text: str) -> dict:
    import tomllib

    return tomllib.loads(text)


@pytest.mark.parametrize("keys, message", [
    ({"at": {}}, "name at least one point"),
    ({"at": {"P0": [0, 0]}}, "lower case"),
    ({"at": {"p0": [0, 0]}, "times_s": [0.1], "interval_s": 0.1, "until_s": 1.0}, "not both"),
    ({"at": {"p0": [0, 0]}, "interval_s": 0.1}, "needs until_s"),
    ({"at": {"p0": [0, 0]}, "times_s": [0.2, 0.1]}, "increase strictly"),
])
def test_bad_keys_are_refused_naming_them(keys, message):
    data = _toml(COUPLED.format(duration=2.0, mechanics=""))
    data["analysis"] = {"points": keys}
    with pytest.raises(scenario.ScenarioError, match=rf"analysis\.points.*{message}"):
        scenario.from_dict(data, "slab")
