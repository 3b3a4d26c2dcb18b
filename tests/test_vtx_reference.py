"""fields.bp of a coupled run: the reference mesh X written once with the displacement u
beside the fields (x = X + u, ParaView's Warp By Vector on u), and ``[output] mesh =
"deformed"`` for the moving mesh in every frame; the values in float32 unless
``field_precision = "double"``. Truth: final.npz's ``coords``, ``deformed_coords`` and
fields (double), gathered by the run itself from the solid's state, not from the VTX file;
float32's rounding bound 2⁻²⁴ relative; the bytes a float32 or float64 value takes."""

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
#: float32's unit roundoff: round to nearest moves a value by at most this, relative
ROUND32 = 2.0 ** -24
#: the float32 geometry is dolfinx's push-forward of the reference nodes, in float32: a few
#: roundings of the mesh's size (measured: 1.9 on the 2D slab, 5.6 on a 3D one, Euclidean)
GEOMETRY32 = 8


def geometry_blocks(path) -> list[int]:
    """How many blocks of the mesh's geometry each step of a VTX file holds."""
    import adios2

    with adios2.FileReader(str(path)) as f:
        steps = f.num_steps()
        info = f.all_blocks_info("geometry")
    return [len(info[k]) if k < len(info) else 0 for k in range(steps)]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """``run(ranks, mesh, precision)``: (folder, final.npz, summary) of SHORT, each run once."""
    root, done = tmp_path_factory.mktemp("vtx"), {}

    def get(ranks=1, mesh=None, precision=None):
        key = ranks, mesh, precision
        if key not in done:
            name = f"n{ranks}-{mesh or 'default'}-{precision or 'default'}"
            text = SHORT if mesh is None else SHORT.replace("[output]", f'[output]\nmesh = "{mesh}"')
            if precision is not None:
                text = text.replace("[output]", f'[output]\nfield_precision = "{precision}"')
            (root / f"{name}.toml").write_text(text)
            out = root / name
            r = mefx_cmd("run", root / f"{name}.toml", "--out", out, "--json", ranks=ranks)
            assert r.returncode == 0, r.stderr[-3000:]
            done[key] = out, np.load(out / "final.npz"), json.loads(
                (out / "summary.json").read_text())
        return done[key]
    return get


def matched(frame_coords, coords, atol=1e-12):
    """Index into the frame's nodes of each of ``coords`` (nodes matched by position)."""
    dist, idx = cKDTree(frame_coords[:, :2]).query(coords[:, :2])
    assert dist.max() < atol and len(frame_coords) == len(coords)
    return idx


@pytest.mark.mpi
@pytest.mark.parametrize("ranks", [1, 2])
def test_the_reference_mesh_is_written_once_and_x_plus_u_is_the_deformed_mesh(run, ranks):
    """In double (``field_precision = "double"``): X, X + u and V to 1e-12."""
    out, final, summary = run(ranks, precision="double")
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
    assert fields["dtype"] == "float64"


def variables(path) -> dict[str, str]:
    """Name → ADIOS2 type of each variable of a VTX file."""
    import adios2

    with adios2.FileReader(str(path)) as f:
        return {k: v["Type"] for k, v in f.available_variables().items()}


@pytest.mark.mpi
@pytest.mark.parametrize("ranks", [1, 2])
def test_the_default_writes_float32_values_equal_to_the_runs_to_float32_rounding(run, ranks):
    """By default the fields (V and u with mechanics) are float32: each value read back is
    the run's (final.npz, double) rounded to float32, within 2⁻²⁴ relative; the geometry,
    float32 too, within a few roundings of the slab's size."""
    out, final, summary = run(ranks)
    assert summary["fields"]["dtype"] == "float32" and summary["fields"]["names"] == ["V", "u"]
    types = variables(out / "fields.bp")
    assert {types[k] for k in ("V", "u", "geometry")} == {"float"}, types
    frames = read_fields(out / "fields.bp")
    last = frames[-1]
    assert last["V"].dtype == last["u"].dtype == np.float32
    reference, deformed = final["coords"], final["deformed_coords"]
    size = np.abs(reference).max()
    idx = matched(last["coords"], reference, atol=GEOMETRY32 * ROUND32 * size)
    V = last["V"][idx].astype(np.float64)
    assert np.abs(V - final["V"]).max() <= ROUND32 * np.abs(final["V"]).max()
    assert np.abs(V - final["V"]).max() > 0                        # rounded, not double
    u = last["u"][idx, :2].astype(np.float64)
    moved = deformed - reference
    assert np.abs(moved).max() > 1e-3
    assert np.abs(u - moved).max() <= ROUND32 * np.abs(moved).max() + 1e-12
    x = last["coords"][idx, :2].astype(np.float64) + u
    assert np.abs(x - deformed).max() <= GEOMETRY32 * ROUND32 * size


def test_a_frame_of_float32_fields_takes_four_bytes_a_value_fewer_than_in_double(run):
    """The same run written in float32 and float64: the files differ by 4 bytes for each
    value of each frame (nodes x (1 + 3) for V and u) and of the geometry written once,
    plus the per-variable minimum and maximum ADIOS2 keeps in the value's type (4 bytes
    fewer each); the node ids and ghost flags are the same in both."""
    single, _, summary = run()
    double, final, _ = run(precision="double")
    frames, nodes = summary["fields"]["frames"], len(final["coords"])
    assert frames == 3
    data = [sum(p.stat().st_size for p in (o / "fields.bp").glob("data.*"))
            for o in (single, double)]
    values = frames * nodes * (1 + 3) + nodes * 3                  # the fields, the geometry
    characteristics = 2 * (2 * frames + 1)                         # min and max of V, u, geometry
    assert data[1] - data[0] == 4 * values + 4 * characteristics, (data, values)


def test_the_deformed_option_writes_the_moving_mesh_in_every_frame(run):
    """``mesh = "deformed"``: geometry in every step, the last one final.npz's deformed
    slab (in double: to 1e-12), and the file larger than the reference one."""
    out, final, summary = run(mesh="deformed", precision="double")
    _, _, ref_summary = run(precision="double")
    written = geometry_blocks(out / "fields.bp")
    assert written == [1, 1, 1]
    frames = read_fields(out / "fields.bp")
    idx = matched(frames[-1]["coords"], final["deformed_coords"])
    np.testing.assert_allclose(frames[-1]["coords"][idx, :2] - frames[-1]["u"][idx, :2],
                               final["coords"], rtol=0, atol=1e-12)
    matched(frames[0]["coords"], final["coords"])                 # u = 0 at t = 0
    assert summary["fields"]["geometry"] == "deformed"
    assert summary["output_bytes"]["fields.bp"] > ref_summary["output_bytes"]["fields.bp"]
    out, final, _ = run(mesh="deformed")                           # float32: the mesh moves too
    last = read_fields(out / "fields.bp")[-1]
    matched(last["coords"], final["deformed_coords"],
            atol=GEOMETRY32 * ROUND32 * np.abs(final["deformed_coords"]).max())


def test_a_mesh_that_is_neither_is_refused_naming_the_field():
    with pytest.raises(scenario.ScenarioError, match=r"output\.mesh") as e:
        scenario.from_dict(tomllib.loads(SHORT.replace("[output]", '[output]\nmesh = "moving"')))
    assert "\n" not in str(e.value)
    with pytest.raises(ValueError, match="FieldWriter mesh: 'moving'"):
        FieldWriter("x.bp", mesh="moving")
