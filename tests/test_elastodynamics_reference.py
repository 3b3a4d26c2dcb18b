"""The vendored curves of the cardiac elastodynamics benchmark (mefx.elastodynamics.reference)
read back whole, and the consensus the paper states computed from them: in step 1 the
point p0's u_x reaches about −35 mm near t = 0.48 s with the codes within about ±0.7 mm,
and the cavity empties from 167.5 mL to about 81–83 mL (the codes that report a volume,
less the three whose volume differs, named here)."""

import numpy as np
import pytest

from mefx.elastodynamics import reference

MONO = {"4c", "ambit", "carpentry", "cheart", "chimera", "comsol", "lifex", "simula",
        "simvascular_p1p1", "simvascular_p2"}
ML, MM = 1e-6, 1e-3


@pytest.mark.parametrize("case", reference.CASES)
def test_every_code_of_every_case_loads_whole(case):
    curves = reference.load(case)
    points = ("p0", "p1", "p2") if case.startswith("biventricle") else ("p0", "p1")
    want = {"time_s"} | {f"{p}_u{c}_m" for p in points for c in "xyz"}
    assert len(curves) == {"biventricle_coarse": 9, "biventricle_coarse_p1": 5}.get(case, 10)
    for code, cols in curves.items():
        assert want <= set(cols) <= want | {"volume_m3"}, code
        t = cols["time_s"]
        assert len(t) in (51, 101) and t[0] <= 1e-3 and t[-1] >= 0.999 and np.all(np.diff(t) > 0)
        assert all(np.all(np.isfinite(v)) and v.shape == t.shape for v in cols.values())
        # displacements of a beating ventricle: centimetres, not metres or micrometres
        peak = max(np.abs(cols[f"{p}_u{c}_m"]).max() for p in points for c in "xyz")
        assert 3 * MM < peak < 60 * MM, (code, peak)
        assert code in reference.LABELS


def test_the_monoventricle_codes_and_which_report_no_volume():
    for case in ("monoventricle_0A", "monoventricle_0B", "monoventricle_1"):
        curves = reference.load(case)
        assert set(curves) == MONO
        assert {c for c, cols in curves.items() if "volume_m3" not in cols} == {"comsol", "lifex"}
    assert all("volume_m3" not in cols for cols in reference.load("biventricle_coarse").values())


def test_case_1_p0_ux_reaches_about_minus_35_mm_at_0_48_s_within_0_7_mm():
    c = reference.consensus("monoventricle_1", "p0_ux_m")
    i = int(c.median.argmin())
    assert c.time_s[i] == pytest.approx(0.48, abs=0.005)
    assert -36 * MM < c.median[i] < -35 * MM
    assert c.half_range[i] == pytest.approx(0.7 * MM, abs=0.1 * MM)
    assert c.low[i] <= c.median[i] <= c.high[i] and len(c.codes) == 10
    for code, cols in reference.load("monoventricle_1").items():   # each code's own minimum
        assert abs(cols["time_s"][cols["p0_ux_m"].argmin()] - 0.48) <= 0.011, code


def test_case_1_cavity_empties_from_167_5_to_81_83_ml_for_all_but_three_codes():
    curves = reference.load("monoventricle_1")
    vol = {c: cols["volume_m3"] for c, cols in curves.items() if "volume_m3" in cols}
    start = {c: v[0] / ML for c, v in vol.items()}
    least = {c: v.min() / ML for c, v in vol.items()}
    assert {c for c in start if abs(start[c] - 167.5) > 0.3} == {"ambit"}      # 177.7 mL
    assert {c for c in least if not 81 <= least[c] <= 83} == {"ambit", "cheart", "chimera"}
    c = reference.consensus("monoventricle_1", "volume_m3")
    assert c.median[0] / ML == pytest.approx(167.5, abs=0.2)
    assert 81 < c.median.min() / ML < 83
    assert 0.46 <= c.time_s[c.median.argmin()] <= 0.50
    assert set(c.codes) == set(vol)


def test_consensus_puts_a_code_on_the_sample_times_by_linear_interpolation():
    """chimera_p1 reports every 20 ms: alone, its consensus is its own curve at its samples
    and the mean of its neighbours between them."""
    curves = reference.load("biventricle_coarse_p1")
    own = curves["chimera_p1"]
    c = reference.consensus("biventricle_coarse_p1", "p2_ux_m",
                            exclude=tuple(k for k in curves if k != "chimera_p1"))
    assert c.codes == ("chimera_p1",) and c.time_s.size == 101
    assert np.allclose(c.median[::2], own["p2_ux_m"], rtol=0, atol=1e-15)
    assert np.allclose(c.median[1::2], 0.5 * (own["p2_ux_m"][:-1] + own["p2_ux_m"][1:]))
    assert np.array_equal(c.low, c.high)


def test_consensus_is_the_median_and_extremes_across_codes():
    curves = reference.load("monoventricle_0A")
    c = reference.consensus("monoventricle_0A", "p1_uz_m")
    k = 37                                                         # t = 0.37 s, all on grid
    values = sorted(float(np.interp(0.37, v["time_s"], v["p1_uz_m"])) for v in curves.values())
    assert c.median[k] == pytest.approx(0.5 * (values[4] + values[5]), rel=1e-12)
    assert (c.low[k], c.high[k]) == pytest.approx((values[0], values[-1]), rel=1e-12)


def test_a_bad_case_or_column_is_refused_by_name():
    with pytest.raises(ValueError, match="monoventricle_1"):
        reference.load("monoventricle_2")
    with pytest.raises(ValueError, match="volume_m3"):
        reference.consensus("biventricle_coarse", "volume_m3")


def test_a_missing_data_folder_is_named(monkeypatch, tmp_path):
    monkeypatch.setattr(reference, "ROOT", tmp_path)
    with pytest.raises(FileNotFoundError, match="monoventricle_1"):
        reference.load("monoventricle_1")


def test_the_licence_and_provenance_lie_beside_the_data():
    licence = (reference.ROOT / "LICENSE").read_text()
    assert licence.startswith("MIT License") and "Reidmen Arostica" in licence
    readme = (reference.ROOT / "README.md").read_text()
    assert "cardiac_benchmark_toolkit" in readme and "e8d4755" in readme
    size = sum(p.stat().st_size for p in reference.ROOT.rglob("*") if p.is_file())
    assert size < 600_000


def test_the_docs_page_states_the_consensus_the_data_give():
    text = " ".join((reference.ROOT.parents[2] / "docs" / "elastodynamics.rst").read_text().split())
    c = reference.consensus("monoventricle_1", "p0_ux_m")
    i = int(c.median.argmin())
    v = reference.consensus("monoventricle_1", "volume_m3")
    others = reference.consensus("monoventricle_1", "p0_ux_m", exclude=("ambit",))
    for stated in (f"{c.median[i] / MM:.2f} mm, at t = {c.time_s[i]:.2f} s",
                   f"between {c.low[i] / MM:.2f} and {c.high[i] / MM:.2f} mm",
                   f"±{c.half_range[i] / MM:.2f} mm", f"±{others.half_range[i] / MM:.2f} mm",
                   f"from {v.median[0] / ML:.2f} mL to {v.median.min() / ML:.2f} mL"):
        assert stated.replace("-", "−") in text, stated
