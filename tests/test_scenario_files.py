"""The floor (issue 31): every scenario file under scenarios/ and scenarios/paper/ (found by
glob, so a new file is picked up) runs to its end, shortened by overrides (a coarse mesh,
STEPS steps, a checkpoint every CUT steps), and passes its checkpoints; some of them,
2D and 3D, coupled and not, cut at their first checkpoint and resumed, end bit for bit as
the run that was never cut (one rank; 1e-10 for a checkpoint written on two). A run that
writes no checkpoint leaves no checkpoint/ folder, and the left ventricle's curved cells
(mesh.order = 2) write their fields (fields.bp) on the reference mesh, with u."""

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from conftest import ROOT, script_on_ranks
from mefx import runner, scenario
from mefx.beat.config import is_beat_scenario
from mefx.overrides import apply_overrides

#: The beat files (``kind = "beat"``, mefx.beat.config) are not scenarios of mefx.runner:
#: tests/test_beat_config.py checks them.
SHIPPED = sorted(p for p in (ROOT / "scenarios").glob("*.toml")
                 if not is_beat_scenario(tomllib.loads(p.read_text())))
PAPER = sorted((ROOT / "scenarios" / "paper").glob("*.toml"))
FILES = {p.stem: p for p in (*SHIPPED, *PAPER)}
STEPS, CUT = 4, 2
#: The figures of the 25 paper files (one slab, different loadings) are the slab's figures,
#: drawn for the shipped slab scenarios; left out there, they would be most of the time.
DRAWINGS = ("isochrones", "surfaces", "trace", "potential")
#: Resumed from their first checkpoint: 3D coupled (literal on the LV and the ellipsoid,
#: the block with a coarser solid and filaments), 2D coupled (SAD + SAC, dynamic traction)
#: and 2D electrophysiology alone (S1-S2).
RESUMED = ("lv-mef", "ellipsoid-mef", "scroll-mef3d", "dynamic-traction-D", "s1s2")
#: Loads that start after the few steps run here start at once (sin² over 4 ms), so the
#: solid moves before and after the cut (the floor runs these files so too).
LOAD_NOW = {name: ("mechanics.law={ kind = \"sin2\", t2 = 0.0, period = 4.0 }",)
            for name in ("scroll-mef3d", "dynamic-traction-D")}


def shortening(data: dict, steps: int = STEPS) -> list[str]:
    """The overrides that make a scenario file a few steps on a coarse mesh, with a
    checkpoint every CUT steps and fields and snapshots within the run."""
    dt = data.get("time", {}).get("dt", scenario.TimeConfig().dt)
    mesh = data.get("mesh", {})
    kind = mesh.get("kind", "slab")
    if kind == "slab":
        sets = ["mesh.n=12"]
    elif kind == "box":                  # 8 x 8 x 4 cubes: a solid_coarsening of 2 or 4 divides
        h = mesh["h"]
        sets = [f"mesh.size=[{8 * h!r}, {8 * h!r}, {4 * h!r}]"]
    elif kind in ("ellipsoid", "lv-ellipsoid"):
        sets = ["mesh.h=0.5"]
    else:
        raise AssertionError(f"a scenario file on a {kind} mesh: add its shortening here")

    def t(k):
        return repr(round(k * dt, 12))

    sets += [f"time.duration={t(steps)}", f"output.checkpoint_interval={t(CUT)}",
             f"output.field_interval={t(CUT)}"]
    if data.get("output", {}).get("snapshots"):
        sets.append(f"output.snapshots=[{t(CUT)}]")
    return sets


def shortened(path: Path, steps: int = STEPS, extra: tuple[str, ...] = ()) -> scenario.Scenario:
    data = tomllib.loads(path.read_text())
    return scenario.from_dict(apply_overrides(data, [*shortening(data, steps), *extra]), str(path))


def run(path: Path, out: Path, steps: int = STEPS, resume: bool = False,
        extra: tuple[str, ...] = ()) -> dict:
    """``runner.run`` of the shortened file into ``out`` (the paper files without figures)."""
    with pytest.MonkeyPatch.context() as mp:
        if path in PAPER:
            from mefx.io import figures

            for draw in DRAWINGS:
                mp.setattr(figures, draw, lambda *a, **k: None)
        return runner.run(shortened(path, steps, extra), out, show_progress=False,
                          resume=resume, force=not resume)


@pytest.fixture(scope="module")
def floor(tmp_path_factory):
    """name -> the folder of its whole shortened run (run once, on first use)."""
    root, done = tmp_path_factory.mktemp("floor"), {}

    def whole(name: str) -> Path:
        if name not in done:
            run(FILES[name], root / name, extra=LOAD_NOW.get(name, ()))
            done[name] = root / name
        return done[name]

    return whole


def test_every_directory_has_its_files():
    assert len(SHIPPED) >= 6 and len(PAPER) >= 25      # the globs found them


def marked(names):
    """The names, those on a 3D mesh marked slow (several seconds each)."""
    def kind(name):
        return tomllib.loads(FILES[name].read_text()).get("mesh", {}).get("kind", "slab")

    return [name if kind(name) == "slab" else pytest.param(name, marks=pytest.mark.slow)
            for name in names]


@pytest.mark.parametrize("name", marked(FILES))
def test_every_scenario_file_runs_to_its_end_through_its_checkpoints(floor, name):
    summary = json.loads((floor(name) / "summary.json").read_text())
    dt = summary["scenario"]["time"]["dt"]
    assert summary.get("stopped") is None, summary.get("stopped")
    assert summary["t_end_ms"] == pytest.approx(STEPS * dt)
    assert summary["checkpoints"]["written"] == STEPS // CUT
    meta = json.loads((floor(name) / "checkpoint" / "meta.json").read_text())
    assert meta["n"] == STEPS
    assert not [w for w in summary["warnings"] if "not written" in w], summary["warnings"]
    assert {"final.npz", "activation.npz", "checkpoint"} <= set(summary["files"])


def assert_same_end(whole: Path, resumed: Path, atol: float = 0.0) -> None:
    """final.npz and activation.npz of the two runs equal: bit for bit (``atol`` 0, one
    partition: the same node order), or to ``atol`` with the nodes matched by position."""
    for file in ("final.npz", "activation.npz"):
        a, b = np.load(whole / file), np.load(resumed / file)
        assert set(a.files) == set(b.files)
        if atol == 0.0:
            for key in a.files:
                np.testing.assert_array_equal(b[key], a[key], err_msg=f"{file}: {key}")
            continue
        dist, idx = cKDTree(b["coords"]).query(a["coords"])
        assert dist.max() < 1e-12 and len(a["coords"]) == len(b["coords"])
        for key in set(a.files) - {"coords", "cells"}:      # cells: numbered by the partition
            got = b[key][idx] if b[key].ndim else b[key]
            np.testing.assert_allclose(got, a[key], rtol=0, atol=atol, err_msg=f"{file}: {key}")


def cut_at_first_checkpoint(path: Path, out: Path, extra: tuple[str, ...] = ()) -> None:
    """A run of CUT steps, its summary removed: what a run killed after its first
    checkpoint leaves."""
    from mpi4py import MPI

    run(path, out, steps=CUT, extra=extra)
    if MPI.COMM_WORLD.rank == 0:
        (out / "summary.json").unlink()
    MPI.COMM_WORLD.barrier()
    assert json.loads((out / "checkpoint" / "meta.json").read_text())["n"] == CUT


@pytest.mark.parametrize("name", marked(RESUMED))
def test_a_scenario_resumed_from_its_first_checkpoint_ends_bit_for_bit_as_the_whole_run(
        floor, name, tmp_path):
    whole, cut = floor(name), tmp_path / name
    cut_at_first_checkpoint(FILES[name], cut, LOAD_NOW.get(name, ()))
    with np.load(cut / "final.npz") as f:            # the resume writes final.npz again
        at_cut = dict(f)
    summary = run(FILES[name], cut, resume=True, extra=LOAD_NOW.get(name, ()))
    assert summary["resumed_from_ms"] == pytest.approx(CUT * summary["scenario"]["time"]["dt"])
    assert summary.get("stopped") is None
    end = np.load(whole / "final.npz")
    assert np.abs(end["V"] - at_cut["V"]).max() > 1e-6          # it moved on after the cut
    if "mechanics" in summary:
        assert np.abs(end["deformed_coords"] - at_cut["deformed_coords"]).max() > 1e-9
    assert_same_end(whole, cut)


RESUME_ON_ONE = """
import sys
from pathlib import Path
sys.path.insert(0, {tests!r})
from test_scenario_files import FILES, cut_at_first_checkpoint
cut_at_first_checkpoint(FILES[{name!r}], Path(sys.argv[1]) / "cut")
"""


@pytest.mark.mpi
@pytest.mark.slow
def test_the_left_ventricle_checkpointed_on_two_ranks_resumes_on_one(floor, tmp_path):
    """The 3D coupled checkpoint written on 2 ranks, resumed on 1: the end of the run on 1
    rank that was never cut, to 1e-10 (measured 1.4e-15)."""
    script_on_ranks(RESUME_ON_ONE.format(tests=str(ROOT / "tests"), name="lv-mef"), tmp_path)
    meta = json.loads((tmp_path / "cut" / "checkpoint" / "meta.json").read_text())
    assert meta["ranks"] == 2
    run(FILES["lv-mef"], tmp_path / "cut", resume=True)
    assert_same_end(floor("lv-mef"), tmp_path / "cut", atol=1e-10)


def test_a_run_that_writes_no_checkpoint_leaves_no_checkpoint_folder(tmp_path):
    """A checkpoint interval longer than the run: no checkpoint/ (an empty one would look
    like a run to resume); the same run with a checkpoint has it."""
    summary = run(FILES["pacing"], tmp_path / "none", extra=("output.checkpoint_interval=1.0",))
    assert summary["checkpoints"]["written"] == 0
    assert not (tmp_path / "none" / "checkpoint").exists()
    assert "checkpoint" not in summary["files"]
    run(FILES["pacing"], tmp_path / "some")
    assert (tmp_path / "some" / "checkpoint" / "meta.json").exists()


def test_the_curved_left_ventricle_writes_its_fields_on_the_reference_mesh_with_u(tmp_path):
    """mesh.order = 2 (the lv-ellipsoid's default) with the default [output] fields: every
    frame of fields.bp is written on the reference vertices, the last with x = X + u at
    each node and V there as in final.npz."""
    from mefx.io.fields import read_fields

    out = tmp_path / "lv2"
    summary = run(FILES["lv-mef"], out, steps=CUT,
                  extra=("mesh.order=2", "output.fields=true", "output.field_interval=0.1",
                         "output.field_precision=double"))
    assert summary.get("stopped") is None, summary.get("stopped")
    assert summary["scenario"]["mesh"]["order"] == 2
    frames = read_fields(out / "fields.bp")
    assert [f["t"] for f in frames] == pytest.approx([0.0, 0.1, 0.2])
    final = np.load(out / "final.npz")
    last = frames[-1]
    moved = final["deformed_coords"] - final["coords"]
    assert np.abs(moved).max() > 1e-3
    dist, idx = cKDTree(final["coords"]).query(last["coords"])
    assert len(last["coords"]) == len(final["coords"]) and dist.max() < 1e-12
    np.testing.assert_allclose(last["coords"] + last["u"], final["deformed_coords"][idx],
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(last["V"], final["V"][idx], rtol=0, atol=1e-12)
