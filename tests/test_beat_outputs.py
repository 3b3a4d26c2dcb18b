"""What a beat leaves to look at (mefx.beat.outputs), read back and checked against the beat
itself and against quantities computed without the observers: the VTX file the run's field
writer writes on the solid's mesh (SolidFields) holds at the last step what the beat held, its displacement equals the solid's own point
evaluation, and its σ_ff integrates (through the lumped projection) to ∫ f0·CSC f0/(J λ²)
assembled from S; the epicardium's triangles lie on the epicardial ellipsoid; the
activation difference against a reference run shifted by a known field.

One short beat (2 ms, the solid every 0.5 ms: 4 mechanics steps while the cavity fills, the
whole wall excited within 0.5 ms) on h = 0.4 cm."""

import shutil
from pathlib import Path

import numpy as np
import pytest
import ufl

import dolfinx

from mefx.beat import Beat, BeatSetup
from mefx.beat.outputs import (ACTIVATION_FIGURE, FIELDS, SURFACE_FILE, EpicardialActivation,
                               SolidFields, activation_difference, solid_writer)
from mefx.circulation import Circulation, Windkessel
from mefx.geometry.ventricle import LeftVentricle

LV = LeftVentricle(h=0.4)
STEPS = 4


def on_epicardium(x, tol=1e-6):
    (rs, rl) = LV.epi
    return np.abs((x[:, 0] ** 2 + x[:, 1] ** 2) / rs ** 2 + x[:, 2] ** 2 / rl ** 2 - 1) < tol


class _State:
    def __init__(self, t, phase, volume):
        self.t, self.phase, self.volume = t, phase, volume


def short_setup() -> BeatSetup:
    circ = Circulation(Windkessel().scaled(LV.cavity_volume() / 120), filling_ms=2.0,
                       volume_rtol=5e-7)
    return BeatSetup(LV, circulation=circ, duration=2.0, stimulus_ms=0.0, mech_every=10,
                     excite="wall-apex-to-base", excite_speed=5.0)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("beat_outputs")
    setup = short_setup()
    observers = [solid_writer(folder / "fields.bp", setup),
                 solid_writer(folder / "every2.bp", setup, every=2, name="every2"),
                 solid_writer(folder / "single.bp", setup, precision="single", name="single"),
                 EpicardialActivation(folder / "case")]
    got = {"folder": folder}
    with Beat(setup, observers=observers) as beat:
        got["out"] = out = beat.run()
        assert out["stopped"] is None, out["stopped"]
        assert out["mechanics_steps"] == STEPS
        V = beat.sim.V
        got["coords"] = V.tabulate_dof_coordinates()
        got["lam"] = beat.lam.x.array.copy()
        got["Ta"] = beat.Ta.copy()
        got["V"] = beat.sim.u.x.array.copy()
        got["deformed"] = beat.solid.deformed(got["coords"])
        got["maps"] = {k: v.copy() for k, v in beat.maps.maps.items()}
        solid = beat.solid
        # σ_ff written anew from S: f0·(C S C) f0 / (J λ²), and ∫ φ_i of the P1 space
        C = solid.F.T * solid.F
        f0 = solid.f0
        s_ff = ufl.inner(f0, C * solid.S * C * f0) / (solid.J * ufl.inner(f0, C * f0))
        dx2 = ufl.dx(domain=V.mesh, metadata={"quadrature_degree": 2})
        got["int_sigma_ff"] = dolfinx.fem.assemble_scalar(dolfinx.fem.form(s_ff * dx2))
        got["mass"] = dolfinx.fem.assemble_vector(
            dolfinx.fem.form(ufl.TestFunction(V) * dx2)).array.copy()     # the projection's rule
        _, facets = beat.domain.region("epicardium")
        got["epi_facets"] = len(facets)
        # end-systole read from a sequence of phases (the real beat is too short to eject)
        es = EpicardialActivation(folder / "es")
        es.start(beat)
        for t, phase, vol in ((10, "filling", 3.0), (20, "isovolumic contraction", 3.0),
                              (30, "ejection", 2.6), (40, "ejection", 2.2),
                              (50, "isovolumic relaxation", 2.2000001),
                              (60, "filling", 2.5)):
            es.after_mechanics(beat, _State(float(t), phase, vol))
        got["es"] = es.finish(beat)
        # as if resumed from a checkpoint: the record holds the steps before
        resumed = solid_writer(folder / "fields.bp", setup)
        resumed.start(beat.sim)
        got["resumed_vtx"] = resumed.finish(beat.sim)["fields"]
        record = beat.record
        phases = [(0, "filling", 2.5), (10, "filling", 3.0), (20, "isovolumic contraction", 3.0),
                  (30, "ejection", 2.6), (40, "ejection", 2.2), (50, "isovolumic relaxation", 2.2)]
        for name, rows in (("before", phases), ("at", phases[:-1])):
            beat.record = [{"t_ms": float(t), "phase": ph, "cavity_volume_mL": v}
                           for t, ph, v in rows]
            obs = EpicardialActivation(folder / f"resumed-{name}")
            obs.start(beat)
            got[f"resumed_{name}"] = obs.finish(beat)
        beat.record = record
    return got


def frames(path):
    import adios2

    with adios2.FileReader(str(path)) as f:
        names = set(f.available_variables())
        n = f.num_steps()
        t = [float(np.atleast_1d(f.read("step", step_selection=[k, 1]))[0]) for k in range(n)]
        last = {name: f.read(name, step_selection=[n - 1, 1]) for name in FIELDS}
        geometry = f.read("geometry", step_selection=[0, 1])
    return names, t, last, geometry


def test_vtx_holds_every_step_and_the_beats_last_state(run):
    names, t, last, geometry = frames(run["folder"] / "fields.bp")
    assert set(FIELDS) <= names
    assert t == pytest.approx([0.5 * k for k in range(STEPS + 1)], abs=1e-12)
    assert np.array_equal(geometry, run["coords"])        # serial: the P1 dofs in order
    np.testing.assert_array_equal(last["lambda"].reshape(-1), run["lam"])
    np.testing.assert_array_equal(last["T_a"].reshape(-1), run["Ta"])
    np.testing.assert_array_equal(last["V"].reshape(-1), run["V"])
    assert run["lam"].max() > 1.005                       # the cavity filled: it stretched
    u = last["u"].reshape(len(geometry), -1)[:, :3]
    np.testing.assert_allclose(geometry + u, run["deformed"], rtol=0, atol=1e-10)
    assert np.abs(u).max() > 1e-3                         # cm: it moved
    out = run["out"]["outputs"]["fields"]
    assert out["frames"] == STEPS + 1 and sorted(out["names"]) == sorted(FIELDS)
    assert out["mesh"] == "solid" and out["dtype"] == "float64" and out["units"]["u"] == "cm"
    assert out["resumed_at_ms"] is None and out["path"] == "fields.bp"


def test_vtx_names_its_fields_by_the_outputs_convention(run):
    """The beat's VTX (beat.bp in lv-beat) holds only names of mefx.io.names's table."""
    from mefx.io import names
    from mefx.io.fields import read_fields

    written = set(read_fields(run["folder"] / "fields.bp")[0]) - {"t", "coords"}
    assert {"u", "V"} <= written and names.unknown("beat.bp", written) == []


def test_the_epicardium_and_the_record_use_the_tables_names(run):
    """epicardium.npz holds SURFACE_KEYS and the record's rows the table's RECORD names,
    nothing else; the peak potential of the record is the potential's."""
    from mefx.beat.outputs import SURFACE_KEYS
    from mefx.io import names

    s = np.load(run["folder"] / "case" / SURFACE_FILE)
    assert sorted(s.files) == sorted(SURFACE_KEYS)
    assert names.unknown(names.EPICARDIUM, s.files) == []
    rows = run["out"]["record"]
    assert {"t_ms", "cavity_pressure_kPa", "cavity_volume_mL", "V_max"} <= set(rows[-1])
    assert all(names.unknown(names.RECORD, r) == [] for r in rows)
    assert rows[-1]["V_max"] == pytest.approx(float(run["V"].max()), abs=0.0)


def test_vtx_sigma_ff_integrates_to_the_fibre_stress_written_from_S(run):
    *_, last, _ = frames(run["folder"] / "fields.bp")
    sigma = last["sigma_ff"].reshape(-1)
    lumped = float(np.dot(run["mass"], sigma))
    assert abs(run["int_sigma_ff"]) > 1e-3                 # kPa·cm³: the wall is loaded
    assert lumped == pytest.approx(run["int_sigma_ff"], rel=1e-10)


def test_vtx_every_second_step(run):
    _, t, last, _ = frames(run["folder"] / "every2.bp")
    assert t == pytest.approx([0.0, 1.0, 2.0], abs=1e-12)
    np.testing.assert_array_equal(last["lambda"].reshape(-1), run["lam"])
    assert run["out"]["outputs"]["every2"]["frames"] == 3


def test_vtx_in_single_precision_is_the_double_one_rounded(run):
    """precision = "single" on the solid's (curved, P2-geometry) mesh: the same frames, each
    value the double file's rounded to float32, the nodes within a few float32 roundings
    (dolfinx computes them in float32 from the float32 geometry nodes: 2 cm x 2^-24 x 8)."""
    from mefx.io.fields import read_fields

    double, single = (read_fields(run["folder"] / f) for f in ("fields.bp", "single.bp"))
    assert [f["t"] for f in single] == [f["t"] for f in double]
    for d, s in zip(double, single):
        assert s["coords"].dtype == np.float32
        np.testing.assert_allclose(s["coords"], d["coords"], rtol=0, atol=1e-6)
        for name in FIELDS:
            assert s[name].dtype == np.float32, name
            np.testing.assert_array_equal(s[name], d[name].astype(np.float32), err_msg=name)
    assert run["out"]["outputs"]["single"]["dtype"] == "float32"


def test_epicardium_saved_and_drawn_at_the_end_when_the_beat_did_not_eject(run):
    case = run["folder"] / "case"
    s = np.load(case / SURFACE_FILE)
    tri, X = s["triangles"], s["coords"]
    assert len(tri) == run["epi_facets"]
    assert on_epicardium(X[np.unique(tri)]).all()
    assert not on_epicardium(X).all()                     # the other nodes are not picked
    np.testing.assert_allclose(s["deformed_coords_end"], run["deformed"], atol=1e-10)
    assert np.isnan(s["t_end_systole_ms"])
    np.testing.assert_array_equal(s["activation_ms"], run["maps"]["activation_ms"])
    assert np.isfinite(s["activation_ms"]).all()          # the whole wall was excited
    out = run["out"]["outputs"]["activation_figure"]
    assert "did not eject" in out["drawn"] and out["t_end_systole_ms"] is None
    assert (case / ACTIVATION_FIGURE).stat().st_size > 20_000


def test_end_systole_is_the_smallest_volume_after_end_diastole(run):
    es = run["es"]
    assert es["t_end_systole_ms"] == 40.0
    assert "end-systole (t = 40 ms)" in es["drawn"]
    assert (run["folder"] / "es" / ACTIVATION_FIGURE).exists()


def test_activation_difference_against_a_reference_shifted_by_a_known_field(run, tmp_path):
    case = run["folder"] / "case"
    a = run["maps"]["activation_ms"]
    X = np.load(case / SURFACE_FILE)["coords"]
    sad, none = tmp_path / "sad", tmp_path / "none"
    shutil.copytree(case, sad)
    none.mkdir()
    np.savez_compressed(sad / "maps.npz", activation_ms=a)
    b = a - 0.1 * X[:, 2]                                  # so sad − none = 0.1 z
    b[0] = np.nan
    np.savez_compressed(none / "maps.npz", activation_ms=b)
    out = activation_difference(tmp_path / "diff.png", sad, none)
    epi = on_epicardium(X)
    epi[0] = False
    assert out["epicardium"]["max_abs_ms"] == pytest.approx(0.1 * np.abs(X[epi, 2]).max(),
                                                            rel=1e-12)
    assert out["epicardium"]["nodes"] == epi.sum()
    assert out["all_nodes"]["nodes"] == len(a) - 1
    assert out["all_nodes"]["mean_ms"] == pytest.approx(0.1 * X[1:, 2].mean(), rel=1e-12)
    assert (tmp_path / "diff.png").stat().st_size > 20_000
    np.savez_compressed(none / "maps.npz", activation_ms=b[:-1])
    with pytest.raises(ValueError, match="not on one mesh"):
        activation_difference(tmp_path / "x.png", sad, none)


def test_a_resumed_beat_writes_a_vtx_file_of_its_own_and_keeps_the_first(run):
    out = run["resumed_vtx"]
    assert out["path"] == "fields-from-2ms.bp" and out["resumed_at_ms"] == 2.0
    _, t, last, _ = frames(run["folder"] / out["path"])
    assert t == pytest.approx([2.0]) and out["frames"] == 1
    np.testing.assert_array_equal(last["lambda"].reshape(-1), run["lam"])
    _, t, _, _ = frames(run["folder"] / "fields.bp")
    assert len(t) == STEPS + 1


def test_a_resumed_beat_reads_the_phases_before_it_from_the_record(run):
    before, at = run["resumed_before"], run["resumed_at"]
    assert before["t_end_systole_ms"] == 40.0                # from the record
    assert "end-systole (t = 40 ms) came before the resume" in before["drawn"]
    s = np.load(run["folder"] / "resumed-before" / SURFACE_FILE)
    assert np.isnan(s["deformed_coords_end_systole"]).all() and s["t_end_systole_ms"] == 40.0
    assert at["drawn"] == "at end-systole (t = 40 ms)"        # the restored state is it
    s = np.load(run["folder"] / "resumed-at" / SURFACE_FILE)
    np.testing.assert_allclose(s["deformed_coords_end_systole"], run["deformed"], atol=1e-10)


def test_nonsense_output_settings_are_refused_naming_the_field(tmp_path):
    from mefx.io.fields import FieldWriter

    for every in (0, 1.5, -2, True):
        with pytest.raises(ValueError, match="outputs.every"):
            solid_writer(tmp_path / "f.bp", short_setup(), every=every)
    for interval in (0.0, -1.0, float("nan"), float("inf"), "1", True):
        with pytest.raises(ValueError, match="FieldWriter interval"):
            FieldWriter(tmp_path / "f.bp", interval=interval)
    with pytest.raises(KeyError, match=r"\['p'\] on the solid's mesh"):
        SolidFields(None, ("lambda", "p"))
    with pytest.raises(ValueError, match="outputs.at"):
        EpicardialActivation(tmp_path, at="diastole")


TWO_RANKS = """
import sys
from pathlib import Path

import mefx  # noqa: F401  (MPI before dolfinx)
sys.path.insert(0, {tests!r})
from test_beat_outputs import EpicardialActivation, short_setup, solid_writer
from mefx.beat import Beat
folder = Path(sys.argv[1])
setup = short_setup()
with Beat(setup, observers=[solid_writer(folder / "fields.bp", setup),
                            EpicardialActivation(folder)]) as beat:
    assert beat.run()["stopped"] is None
"""


def _by_position(x):
    return np.lexsort(np.round(x, 9).T)


@pytest.mark.mpi
@pytest.mark.slow
def test_two_ranks_write_the_same_fields_and_epicardium_as_one(run, tmp_path):
    """The same beat on 2 ranks: the VTX frames (blocks of both ranks, ghosts dropped) and
    the epicardium (triangles gathered in global numbering) are those of the 1-rank run,
    matched by node position (the partitioned mesh's coordinates differ by round-off)."""
    from mefx.io.fields import read_fields

    from conftest import script_on_ranks

    script_on_ranks(TWO_RANKS.format(tests=str(Path(__file__).parent)), tmp_path, 2, 300)
    one, two = (read_fields(f / "fields.bp") for f in (run["folder"], tmp_path))
    assert [f["t"] for f in two] == [f["t"] for f in one]
    a, b = _by_position(one[-1]["coords"]), _by_position(two[-1]["coords"])
    np.testing.assert_allclose(one[-1]["coords"][a], two[-1]["coords"][b], atol=1e-12)
    for name in FIELDS:
        x, y = one[-1][name][a], two[-1][name][b]
        assert np.abs(x - y).max() <= 1e-8 * max(np.abs(x).max(), 1.0), name
    s1, s2 = (np.load(f / SURFACE_FILE) for f in (run["folder"] / "case", tmp_path))
    a, b = _by_position(s1["coords"]), _by_position(s2["coords"])
    np.testing.assert_allclose(s1["coords"][a], s2["coords"][b], atol=1e-12)
    np.testing.assert_allclose(s1["deformed_coords_end"][a], s2["deformed_coords_end"][b],
                               atol=1e-10)
    np.testing.assert_allclose(s1["activation_ms"][a], s2["activation_ms"][b], atol=1e-9)

    def triangles(s, order):
        rank = np.empty_like(order)
        rank[order] = np.arange(len(order))
        return set(map(tuple, np.sort(rank[s["triangles"]], axis=1)))

    assert triangles(s1, a) == triangles(s2, b) and len(s2["triangles"]) == run["epi_facets"]
