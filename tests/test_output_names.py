"""One name per quantity in every output (issue 31): each writer names what it writes from
the one table of mefx.io.names, and docs/outputs.rst shows that table."""

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import mefx
from mefx.io import names
from mefx.io.fields import read_fields

DOCS = Path(__file__).parents[1] / "docs" / "outputs.rst"

COUPLED_WITH_ECG = {
    "mesh": {"length": 2.0, "n": 8}, "time": {"duration": 2.0},
    "mechanics": {"loading": "dynamic-traction",
                  "law": {"kind": "sin2", "t2": 0.0, "period": 40.0}},
    "mef": {"case": "D"},
    "stimulus": [{"region": "strip", "cells": 2}],
    "analysis": {"ecg": {"electrodes": {"RA": [-1.0, 1.0, 1.0], "LA": [3.0, 1.0, 1.0],
                                        "LL": [1.0, -1.0, 1.0]}}},
    "output": {"fields": "all", "field_interval": 1.0, "checkpoint_interval": None},
}


@pytest.fixture(scope="module", params=[1, 2], ids=["one-mesh", "solid-coarsened"])
def coupled_run(tmp_path_factory, request):
    """The solid on the EP's mesh, or on one twice as coarse (then the displacement is
    carried to the EP's mesh by another function)."""
    out = tmp_path_factory.mktemp("names") / "run"
    d = {**COUPLED_WITH_ECG, "mechanics": {**COUPLED_WITH_ECG["mechanics"],
                                            "solid_coarsening": request.param}}
    summary = mefx.run(mefx.scenario_from_dict(d), out, show_progress=False)
    return out, summary


def test_the_docs_table_is_the_table_in_code():
    assert names.rst_table() in DOCS.read_text(), \
        "docs/outputs.rst: paste `python -m mefx.io.names`"


def test_each_name_is_one_quantity():
    assert len(names.BY_NAME) == len(names.QUANTITIES)


def test_a_coupled_run_writes_only_the_tables_names(coupled_run):
    out, summary = coupled_run
    states = ("v", "w")                                  # Fenton-Karma's
    frame = read_fields(out / "fields.bp")[-1]
    written = set(frame) - {"t", "coords"}
    assert {"V", "u", "T_a", "lambda", "p", "J"} <= written
    assert names.unknown("fields.bp", written, states) == []
    assert sorted(summary["fields"]["names"]) == sorted(written)     # the summary says what is there
    final = np.load(out / "final.npz")
    assert {"V", "v", "w", "T_a", "lambda"} <= set(final.files)
    assert names.unknown("final.npz", final.files, states) == []
    for npz in ("activation.npz", "maps.npz"):
        assert names.unknown(npz, np.load(out / npz, allow_pickle=True).files) == [], npz
    header = (out / "ecg.csv").read_text().splitlines()[0].split(",")
    leads = [k for k in header if k not in ("t_ms", "RA", "LA", "LL")]
    assert {"lead I", "lead II", "lead aVF"} <= set(leads)
    assert names.unknown("ecg.csv", header, electrodes=("RA", "LA", "LL"), leads=leads) == []


def test_the_csvs_of_tips_and_filaments_use_the_tables_names(tmp_path):
    from mefx.analysis.filaments import ScrollFilaments
    from mefx.analysis.tips import write_tips_csv

    write_tips_csv(tmp_path / "tips.csv", [])
    fil = ScrollFilaments()
    fil.frames = []
    fil.write_csv(tmp_path / "filaments.csv")
    for csv in ("tips.csv", "filaments.csv"):
        header = (tmp_path / csv).read_text().splitlines()[0].split(",")
        assert header[0] == "t_ms" and names.unknown(csv, header) == [], (csv, header)


def test_the_beats_vtx_names_are_in_the_table():
    from mefx.beat.outputs import FIELDS, SURFACE_KEYS

    assert names.unknown("beat.bp", FIELDS) == []
    assert names.unknown(names.EPICARDIUM, SURFACE_KEYS) == []      # the file: test_beat_outputs


def test_mefx_mechanics_writes_the_tables_names(tmp_path):
    from mefx.cli import app

    r = CliRunner().invoke(app, ["mechanics", "--n", "6", "--length", "1.0", "--out",
                                 str(tmp_path / "m")])
    assert r.exit_code == 0, r.output
    state = np.load(tmp_path / "m" / "state.npz")
    assert "u" in state.files and names.unknown("state.npz", state.files) == []
    written = set(read_fields(tmp_path / "m" / "state.bp")[0]) - {"t", "coords"}
    assert "u" in written and names.unknown("state.bp", written) == []


@pytest.mark.parametrize("fields", [["u", "v"], {"u": 1.0}])
def test_the_old_name_of_the_potential_is_refused_naming_the_new_one(fields):
    with pytest.raises(mefx.ScenarioError, match=r"^scenario: output\.fields: 'u' is now 'V' "):
        mefx.scenario_from_dict({"output": {"fields": fields}})


def test_the_tips_and_filaments_series_use_the_tables_names():
    """The series of the spiral_tips and scroll_filaments summaries (summary.json): the
    time t_ms and the peak potential V_max beside their counts."""
    from mefx.analysis.filaments import ScrollFilaments
    from mefx.analysis.tips import SpiralTips

    for series, file in ((SpiralTips().series, names.TIPS_SERIES),
                         (ScrollFilaments().series, names.FILAMENTS_SERIES)):
        assert {"t_ms", "V_max"} <= set(series) and names.unknown(file, series) == [], file


def test_the_old_names_map_onto_the_tables_names_of_their_output():
    """Each renamed output's old names read as new ones of the same output (and no old name
    is a current name of it, so the shim cannot read the wrong quantity)."""
    for file, renamed in names.OLD_NAMES.items():
        assert names.unknown(file, renamed) == [], file
        assert not set(renamed.values()) & names.names_in(file), file
    old = {"t": 1.0, "phase": "ejection", "p": 2.0, "V": 3.0, "u_max": 30.0, "Ta_max": 4.0,
           "lambda_min": 0.9}
    row = names.upgraded(old, names.RECORD)
    assert row == {"t_ms": 1.0, "phase": "ejection", "cavity_pressure_kPa": 2.0,
                   "cavity_volume_mL": 3.0, "V_max": 30.0, "T_a_max": 4.0, "lambda_min": 0.9}
    assert names.unknown(names.RECORD, row) == []
    assert [names.read(r, "cavity_volume_mL", names.RECORD) for r in (old, row)] == [3.0, 3.0]
    with pytest.raises(KeyError):
        names.read({"V": 1.0}, "V_max", names.RECORD)   # V was the volume, not the peak


def test_the_snapshots_are_named_by_the_table_and_older_ones_still_compare(tmp_path):
    """The experiments' snapshot V_at_<t>ms.npz holds coords, V, t_ms; a folder written
    before issue 31 (u_at_<t>ms.npz holding u) compares the same (chirality's
    field_asymmetry, here of a run with itself under the identity: 0, and against its
    snapshot shifted by 0.25: 0.25)."""
    from mefx.experiments import snapshots
    from mefx.experiments.chirality import field_asymmetry

    sc = mefx.scenario_from_dict({"mesh": {"length": 1.0, "n": 4}, "time": {"duration": 1.0},
                                  "stimulus": [{"region": "strip", "cells": 1}],
                                  "output": {"fields": False, "checkpoint_interval": None}})
    (tmp_path / "new").mkdir()
    mefx.run(sc, tmp_path / "run", show_progress=False,
             extra_observers=[snapshots.FieldSnapshots(tmp_path / "new", [0.5])])
    new = tmp_path / "new" / "V_at_0.5ms.npz"
    s = np.load(new)
    assert names.unknown(names.SNAPSHOT, s.files) == [] and "V" in s.files
    assert float(s["t_ms"]) == pytest.approx(0.5) and s["V"].max() > 0.5
    old = tmp_path / "old"
    old.mkdir()
    np.savez_compressed(old / "u_at_0.5ms.npz", coords=s["coords"], u=s["V"] + 0.25,
                        t_ms=s["t_ms"])
    assert snapshots.stored(old, 0.5) == old / "u_at_0.5ms.npz"
    assert snapshots.stored(tmp_path / "new", 0.5) == new
    assert field_asymmetry(tmp_path / "new", tmp_path / "new", lambda X: X, 0.5) == 0.0
    assert field_asymmetry(tmp_path / "new", old, lambda X: X, 0.5) == pytest.approx(0.25)
    assert field_asymmetry(tmp_path / "new", old, lambda X: X, 0.7) is None
