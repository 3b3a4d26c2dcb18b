"""``mefx reproduce biv-beat`` without a beat: the table, rows and figure of both ventricles
assembled from hand-made records whose EF and stroke work are known by hand, and the five
cases' setups read from the beat file (differing in their feedback only). The one
biventricle beat of the suite is tests/test_biv_beat.py's."""

import pytest

from mefx.beat import FEEDBACKS, config
from mefx.circulation import MMHG
from mefx.experiments import biv_beat


def _rectangle(V_ed, V_es, p_low, p_high, t0=0.0):
    """A rectangular PV loop (kPa, mL): filled at p_low to V_ed, isovolumic up to p_high,
    ejecting at p_high to V_es, isovolumic down, refilling. EF (V_ed − V_es)/V_ed, stroke
    work −∮ p dV = (p_high − p_low)(V_ed − V_es) mJ."""
    rows = [("filling", p_low, V_ed), ("isovolumic contraction", p_high, V_ed),
            ("ejection", p_high, V_es), ("isovolumic relaxation", p_low, V_es),
            ("filling", p_low, V_ed)]
    return [{"t_ms": t0 + 10.0 * k, "phase": ph, "cavity_pressure_kPa": p,
             "cavity_volume_mL": V, "lambda_min": 0.9 + 0.01 * k, "lambda_max": 1.1 - 0.01 * k}
            for k, (ph, p, V) in enumerate(rows)]


def _runs():
    # LV: EF 0.4, SW (10 − 0.5) · 4 = 38 mJ; RV: EF 0.6, SW (3 − 0.2) · 3 = 8.4 mJ
    return [{**biv_beat.metrics_of(fb, _rectangle(10.0, 6.0, 0.5, 10.0),
                                   _rectangle(5.0, 2.0, 0.2, 3.0)),
             "maps": None, "newton_iterations": 7, "wall_s": 1.0} for fb in FEEDBACKS]


def test_the_table_rows_and_figure_of_both_ventricles(tmp_path):
    runs = _runs()
    table = biv_beat.pv_table(runs)
    assert table["header"][:7] == ["feedback", "ventricle", "EDV mL", "ESV mL", "EF %",
                                   "peak mmHg", "stroke work mJ"]
    assert [(r[0], r[1]) for r in table["rows"]] == [(fb, v) for fb in FEEDBACKS
                                                     for v in ("LV", "RV")]
    lv, rv = table["rows"][0], table["rows"][1]
    assert lv[2:] == ["10.000", "6.000", "40.00", f"{10.0 / MMHG:.1f}", "38.000"]
    assert rv[2:] == ["5.000", "2.000", "60.00", f"{3.0 / MMHG:.1f}", "8.400"]

    rows = {(r["case"], r["what"]): r["ours"] for r in biv_beat.rows_of(runs, {})}
    for fb in FEEDBACKS:
        assert rows[fb, "LV EF"] == pytest.approx(0.4)
        assert rows[fb, "RV EF"] == pytest.approx(0.6)
        assert rows[fb, "LV stroke work"] == pytest.approx(38.0)
        assert rows[fb, "RV stroke work"] == pytest.approx(8.4)
        assert rows[fb, "RV ESV"] == pytest.approx(2.0)
        assert rows[fb, "LV peak pressure"] == pytest.approx(10.0 / MMHG)
        assert rows[fb, "fibre stretch, min"] == pytest.approx(0.9)

    curves = biv_beat.pv_curves(runs)
    assert [(c["feedback"], c["ventricle"]) for c in curves] == [
        (fb, v) for fb in FEEDBACKS for v in ("lv", "rv")]
    assert curves[1]["volume_mL"] == [5.0, 5.0, 2.0, 2.0, 5.0]
    assert curves[1]["pressure_mmHg"] == pytest.approx([x / MMHG for x in (0.2, 3, 3, 0.2, 0.2)])
    assert "EF 40.0 %" in curves[0]["label"] and "EF 60.0 %" in curves[1]["label"]
    fig = biv_beat.pv_figure(tmp_path, runs)
    assert fig["file"] == "pv_loops.png" and (tmp_path / "pv_loops.png").stat().st_size > 10_000


@pytest.mark.parametrize("size", ["full", "quick", "tiny"])
def test_the_five_cases_read_from_the_file_differ_only_in_feedback(size):
    """What ``run`` passes each case (SIZES[size] and the feedback) builds the file's setup
    at that size, the feedback set; with it put back the five are one."""
    setups = [biv_beat.setup_for({"feedback": fb, **biv_beat.SIZES[size]}) for fb in FEEDBACKS]
    assert [s.feedback for s in setups] == list(FEEDBACKS)
    assert all(s.with_feedback("none") == setups[0] for s in setups)
    assert len(set(setups)) == len(FEEDBACKS)
    from_file = config.load(biv_beat.scenario_path(), size=None if size == "full" else size)
    assert setups[2] == from_file.setup("sad")


def test_biv_beat_is_a_reproduction_beside_lv_beat():
    from mefx import registry
    from mefx.experiments import module

    assert "biv-beat" in registry.BENCHMARKS and "biv-beat" in registry.NAMES
    assert module("biv-beat") is biv_beat
    assert biv_beat.SIZES["tiny"]["h"] == 0.8 and biv_beat.SIZES["quick"]["h"] == 0.7


class _Built(Exception):
    pass


def test_mefx_run_builds_the_biventricles_coupling_for_a_biventricle_file(monkeypatch):
    """BeatProblem.simulation asks the BiventricleSetup for its coupling (stopped there: the
    coupling itself is test_biv_beat's), the left ventricle's file for VentricleCoupling."""
    from mefx import scenario
    from mefx.beat import coupling as lv_coupling
    from mefx.beat.biventricle import BiventricleSetup

    def built(self, comm=None, progress=None):
        raise _Built(type(self).__name__)

    monkeypatch.setattr(BiventricleSetup, "build_coupling", built)
    monkeypatch.setattr(lv_coupling.VentricleCoupling, "__init__", built)
    with pytest.raises(_Built, match="^BiventricleSetup$"):
        scenario.load(biv_beat.scenario_path()).simulation()
    with pytest.raises(_Built, match="^VentricleCoupling$"):
        scenario.load(biv_beat.scenario_path().parent / "lv-beat.toml").simulation()


def test_mefx_run_prints_each_ventricles_numbers(capsys):
    from mefx import cli

    runs = _runs()
    mech = {"pv": {"lv": runs[0]["lv"], "rv": runs[0]["rv"]}}
    cli._report({"steps": 1, "wall_s": 1.0, "ms_per_step": 1.0, "ranks": 1,
                 "mechanics": mech}, False, None)
    out = capsys.readouterr().out
    assert "beat LV: EDV 10 mL, ESV 6 mL, EF 40.0 %" in out
    assert "beat RV: EDV 5 mL, ESV 2 mL, EF 60.0 %" in out


def test_the_repository_file_is_the_packaged_one():
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1] / "scenarios" / "biv-beat.toml"
    assert repo.read_text() == biv_beat.scenario_path().read_text()
    assert config.is_beat_scenario(config.tomllib.loads(repo.read_text()))
