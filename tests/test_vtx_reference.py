"""fields.bp of a coupled run: the reference mesh X written once with the displacement u
beside the fields (x = X + u, ParaView's Warp By Vector on u), and ``[output] mesh =
"deformed"`` for the moving mesh in every frame. Truth: final.npz's ``coords`` and
``deformed_coords``, gathered by the run itself from the solid's state, not from the VTX
file."""

import json
import tomllib

import numpy as np
import pytest
from scipy.spatial import cKDTree

from conftest import COUPLED, mefx_cmd
from mefx import scenario
from mefx.io.fields import FieldWriter, read_fields

#: 10 ms of the coupled loop's short run (12 x 12 slab): frames at 0, 5 and 10 ms.
SHORT = COUPLED.format(duration=10.0, mechanics="").replace("checkpoint_interval = 5.0",
                                                            "checkpoint_interval = 100.0")


def geometry_blocks(path) -> list[int]:
    """How many blocks of the mesh's geometry each step of a VTX file holds."""
    import adios2

    with adios2.FileReader(str(path)) as f:
        steps = f.num_steps()
        info = f.all_blocks_info("geometry")
    return [len(info[k]) if k < len(info) else 0 for k in range(steps)]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """``run(ranks, mesh)``: (folder, final.npz, summary) of SHORT, each run once."""
    root, done = tmp_path_factory.mktemp("vtx"), {}

    def get(ranks=1, mesh=None):
        if (ranks, mesh) not in done:
            name = f"n{ranks}-{mesh or 'default'}"
            text = SHORT if mesh is None else SHORT.replace("[output]", f'[output]\nmesh = "{mesh}"')
            (root / f"{name}.toml").write_text(text)
            out = root / name
            r = mefx_cmd("run", root / f"{name}.toml", "--out", out, "--json", ranks=ranks)
            assert r.returncode == 0, r.stderr[-3000:]
            done[ranks, mesh] = out, np.load(out / "final.npz"), json.loads(
                (out / "summary.json").read_text())
        return done[ranks, mesh]
    return get


def matched(frame_coords, coords):
    """Index into the frame's nodes of each of ``coords`` (nodes matched by position)."""
    dist, idx = cKDTree(frame_coords[:, :2]).query(coords[:, :2])
    assert dist.max() < 1e-12 and len(frame_coords) == len(coords)
    return idx


@pytest.mark.mpi
@pytest.mark.parametrize("ranks", [1, 2])
def test_the_reference_mesh_is_written_once_and_x_plus_u_is_the_deformed_mesh(run, ranks):
    out, final, summary = run(ranks)
    path = out / "fields.bp"
    written = geometry_blocks(path)
    assert len(written) == 3 and written[0] == ranks and sum(written[1:]) == 0, written
    frames = read_fields(path)
    assert [f["t"] for f in frames] == pytest.approx([0.0, 5.0, 10.0])
    reference, deformed = final["coords"], final["deformed_coords"]
    assert np.abs(deformed - reference).max() > 1e-3              # the slab has moved
    last = frames[-1]
    idx = matched(last["coords"], reference)                      # the geometry is X
    np.testing.assert_array_equal(last["coords"][idx, 2], 0.0)
    x = last["coords"][idx] + last["u"][idx]
    np.testing.assert_allclose(x[:, :2], deformed, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(x[:, 2], 0.0)
    np.testing.assert_allclose(last["V"][idx], final["V"], rtol=0, atol=1e-12)
    fields = summary["fields"]
    assert fields["names"][-1] == "u" and fields["geometry"].startswith("reference")


def test_the_deformed_option_writes_the_moving_mesh_in_every_frame(run):
    """``mesh = "deformed"``: geometry in every step, the last one final.npz's deformed
    slab, and the file larger than the default one."""
    out, final, summary = run(mesh="deformed")
    _, _, ref_summary = run()
    written = geometry_blocks(out / "fields.bp")
    assert written == [1, 1, 1]
    frames = read_fields(out / "fields.bp")
    idx = matched(frames[-1]["coords"], final["deformed_coords"])
    np.testing.assert_allclose(frames[-1]["coords"][idx, :2] - frames[-1]["u"][idx, :2],
                               final["coords"], rtol=0, atol=1e-12)
    matched(frames[0]["coords"], final["coords"])                 # u = 0 at t = 0
    assert summary["fields"]["geometry"] == "deformed"
    assert summary["output_bytes"]["fields.bp"] > ref_summary["output_bytes"]["fields.bp"]


def test_a_mesh_that_is_neither_is_refused_naming_the_field():
    with pytest.raises(scenario.ScenarioError, match=r"output\.mesh") as e:
        scenario.from_dict(tomllib.loads(SHORT.replace("[output]", '[output]\nmesh = "moving"')))
    assert "\n" not in str(e.value)
    with pytest.raises(ValueError, match="FieldWriter mesh: 'moving'"):
        FieldWriter("x.bp", mesh="moving")
