"""mefx.beat.metrics.pv_metrics against hand-made records whose answers are known in closed
form: a rectangular PV loop with a sin² pressure rise, a polygon inscribed in an ellipse
(its trapezoid sum of −∮p dV is the polygon's area, (N/2) a b sin(2π/N), exactly), and a
beat that never leaves filling. Units: ms, kPa, mL; 1 mmHg = 101.325/760 kPa."""

import math

import numpy as np
import pytest

from mefx.beat import pv_metrics

MMHG_KPA = 101.325 / 760.0            # written out here, not mefx's constant


def rows(t, p, V, phases, names=("t_ms", "cavity_pressure_kPa", "cavity_volume_mL")):
    """A beat's record: ``names`` of time, cavity pressure and volume (("t", "p", "V") in a
    record stored before issue 31)."""
    return [{names[0]: float(a), names[1]: float(b), names[2]: float(c), "phase": d}
            for a, b, c, d in zip(t, p, V, phases)]


# the rectangle: filled from the unloaded V_U at P_LO to V_B (end-diastole at T_ED), the
# pressure raised by P_LO + A sin²(ω τ) over T_IVC, ejected at P_HI to V_C, relaxed at V_C to
# P_LO, refilled at P_LO past V_B to V_D. Steps of 1 ms.
V_U, V_B, V_C, V_D = 2.0, 3.0, 2.4, 3.1      # mL: V_U < V_C, so ESV is not the unloaded volume,
#                                              and V_D > V_B, so EDV is not the largest volume
P_LO, A = 1.0, 10.0                           # kPa
P_HI = P_LO + A
T_ED, T_IVC, T_EJ, T_IVR, T_FILL = 10, 31, 20, 10, 10      # ms
OMEGA = math.pi / (2 * T_IVC)


def rectangle_loop():
    """The rectangle's t, p, V and phases."""
    t, p, V, ph = [0.0], [0.0], [V_U], ["filling"]
    # the filling ramp reaches P_LO in one step (1 kPa/ms: steeper than the contraction's
    # rise, which only counts from end-diastole on), then fills at P_LO
    for k in range(1, T_ED + 1):
        t.append(k)
        p.append(P_LO)
        V.append(V_U + 0.8 * (V_B - V_U) + 0.2 * (V_B - V_U) * (k - 1) / (T_ED - 1))
        ph.append("filling")
    assert V[-1] == pytest.approx(V_B, rel=1e-15)
    for k in range(1, T_IVC + 1):
        t.append(T_ED + k)
        p.append(P_LO + A * math.sin(OMEGA * k) ** 2)
        V.append(V_B)
        ph.append("isovolumic contraction")
    t0 = t[-1]
    for k in range(1, T_EJ + 1):
        t.append(t0 + k)
        p.append(P_HI)
        V.append(V_B + (V_C - V_B) * k / T_EJ)
        ph.append("ejection")
    t0 = t[-1]
    for k in range(1, T_IVR + 1):
        t.append(t0 + k)
        p.append(P_HI + (P_LO - P_HI) * k / T_IVR)
        V.append(V_C)
        ph.append("isovolumic relaxation")
    t0 = t[-1]
    for k in range(1, T_FILL + 1):
        t.append(t0 + k)
        p.append(P_LO)
        V.append(V_C + (V_D - V_C) * k / T_FILL)
        ph.append("filling")
    return t, p, V, ph


@pytest.fixture(scope="module")
def rectangle():
    return pv_metrics(rows(*rectangle_loop()))


def test_a_record_stored_under_the_names_before_issue_31_reads_the_same(rectangle):
    """A case's record written before the record took mefx.io.names's names (``t``, ``p``,
    ``V``; a stored lv-beat case, an older checkpoint) gives the same metrics."""
    old = pv_metrics(rows(*rectangle_loop(), names=("t", "p", "V")))
    assert old == rectangle and old["EF"] == pytest.approx((V_B - V_C) / V_B, rel=1e-12)


def test_volumes_and_ejection_fraction_of_a_rectangular_loop(rectangle):
    """EDV is the volume when the mitral valve closes (V_B, not the refilling's larger V_D),
    ESV the smallest from then on (V_C, not the unloaded V_U before it), EF = (EDV − ESV)/EDV
    = 0.6/3 = 0.2 (over ESV it would be 0.25)."""
    m = rectangle
    assert m["EDV_mL"] == pytest.approx(V_B, rel=1e-15)
    assert m["ESV_mL"] == pytest.approx(V_C, rel=1e-15)
    assert m["EF"] == pytest.approx(0.2, rel=1e-12)
    assert m["stroke_volume_mL"] == pytest.approx(0.6, rel=1e-12)
    assert m["ejected"] is True


def test_stroke_work_of_a_rectangular_loop_is_its_area(rectangle):
    """−∫p dV from end-diastole = the rectangle's area (P_HI − P_LO)(V_B − V_C) = 10 kPa ×
    0.6 mL = 6 mJ less the refilling past V_B, P_LO (V_D − V_B) = 0.1 mJ: 5.9 mJ. The
    ejection gives P_HI ΔV, the refilling takes P_LO ΔV back, the isovolumic legs nothing
    (the filling before end-diastole, −0.6 mJ, is not the beat's work)."""
    assert rectangle["stroke_work_mJ"] == pytest.approx(5.9, rel=1e-12)


def test_peak_pressure_and_dpdt_max_of_a_sin2_rise(rectangle):
    """p = P_LO + A sin²(ω τ) over the isovolumic contraction (τ = 0..31 ms, ω = π/62 /ms):
    the difference quotient over [τ, τ + Δt] is A sin(ω(2τ + Δt)) sin(ωΔt)/Δt, largest at
    τ = 15 (the step centred on the inflection): A sin(ω) kPa/ms = 506.6 kPa/s, within
    (ωΔt)²/6 of the continuous maximum A ω. The filling ramp's 1000 kPa/s is before
    end-diastole and does not count."""
    m = rectangle
    exact = 1000.0 * A * math.sin(OMEGA)                  # kPa/s
    assert m["dPdt_max_kPa_per_s"] == pytest.approx(exact, rel=1e-12)
    assert m["dPdt_max_kPa_per_s"] == pytest.approx(1000.0 * A * OMEGA, rel=OMEGA ** 2 / 6)
    assert m["dPdt_max_mmHg_per_s"] == pytest.approx(exact / MMHG_KPA, rel=1e-6)
    assert m["peak_pressure_kPa"] == pytest.approx(P_HI, rel=1e-15)
    assert m["peak_pressure_mmHg"] == pytest.approx(P_HI / MMHG_KPA, rel=1e-6)   # 82.5 mmHg


def test_phase_times_of_a_rectangular_loop(rectangle):
    """Each phase begins at the start of the first step that ends in it and lasts the sum
    of its steps: filling from 0 (10 ms, then 10 ms of refilling from 71 ms), isovolumic
    contraction from end-diastole at 10 ms (31 ms), ejection from 41 ms (20 ms), isovolumic
    relaxation from 61 ms (10 ms)."""
    m = rectangle
    assert m["end_diastole_ms"] == T_ED
    assert m["phase_starts_ms"] == {"filling": 0.0, "isovolumic contraction": 10.0,
                                    "ejection": 41.0, "isovolumic relaxation": 61.0}
    assert m["refilling_ms"] == 71.0
    assert m["phase_ms"] == {"filling": 20.0, "isovolumic contraction": 31.0,
                             "ejection": 20.0, "isovolumic relaxation": 10.0}


@pytest.mark.parametrize("n", [12, 40, 400])
def test_stroke_work_of_a_polygon_inscribed_in_an_ellipse(n):
    """V = V0 + b cos φ, p = p0 + a sin φ at φ_k = 2πk/n (end-diastole at φ = 0, one filling
    row before it at a lower pressure): the trapezoid sum −Σ p̄ ΔV over the closed polygon is
    its area (n/2) a b sin(2π/n) exactly, tending to the ellipse's π a b; EDV = V0 + b,
    ESV = V0 − b, EF = 2b/(V0 + b)."""
    V0, b, p0, a = 3.0, 0.5, 6.0, 5.0
    phi = 2 * np.pi * np.arange(n + 1) / n
    V = np.concatenate([[V0 + 0.9 * b], V0 + b * np.cos(phi)])
    p = np.concatenate([[0.0], p0 + a * np.sin(phi)])
    quarter = ["isovolumic contraction", "ejection", "isovolumic relaxation", "filling"]
    ph = ["filling", "filling"] + [quarter[min(3, int(4 * k / n))] for k in range(1, n + 1)]
    t = np.arange(n + 2, dtype=float)
    m = pv_metrics(rows(t, p, V, ph))
    polygon = 0.5 * n * a * b * math.sin(2 * math.pi / n)
    assert m["stroke_work_mJ"] == pytest.approx(polygon, rel=1e-12)
    assert polygon == pytest.approx(math.pi * a * b, rel=(2 * math.pi / n) ** 2 / 6 + 1e-15)
    assert m["EDV_mL"] == pytest.approx(V0 + b, rel=1e-15)
    assert m["ESV_mL"] == pytest.approx(V0 - b, rel=1e-12)
    assert m["EF"] == pytest.approx(2 * b / (V0 + b), rel=1e-12)
    assert m["end_diastole_ms"] == 1.0


def test_a_beat_that_never_leaves_filling():
    """No valve closed: EDV is the largest volume, nothing is ejected (EF 0, no refilling)."""
    t = np.arange(6, dtype=float)
    V = np.array([2.0, 2.5, 2.8, 2.9, 2.95, 2.97])
    p = np.array([0.0, 0.4, 0.8, 1.0, 1.0, 1.0])
    m = pv_metrics(rows(t, p, V, ["filling"] * 6))
    assert m["EDV_mL"] == m["ESV_mL"] == 2.97 and m["EF"] == 0.0
    assert m["ejected"] is False and m["refilling_ms"] is None
    assert m["phase_starts_ms"] == {"filling": 0.0} and m["phase_ms"] == {"filling": 5.0}


# -- a finite-element beat through the four phases ----------------------------------------

QUICK_ROW = {"EDV_mL": 3.1417, "ESV_mL": 2.4220, "EF": 0.2291, "peak_pressure_mmHg": 102.3,
             "stroke_work_mJ": 9.349, "dPdt_max_mmHg_per_s": 1623.0}
"""The ``--quick`` row without feedback (docs/ventricle.rst, lv_beat's docstring): 400 ms."""


@pytest.fixture(scope="module")
def whole_beat():
    """The quick reproduction without feedback (mefx.experiments.lv_beat.SIZES["quick"]:
    h = 0.4 cm, the solid every 10 ms, the EP refined once, the endocardium excited at
    20 ms) run on to 500 ms, past the mitral valve's opening (40 s on one idle core,
    2026-12-25; 111 s with the machine shared)."""
    from mefx.beat import Beat, BeatSetup
    from mefx.experiments.lv_beat import SIZES, setup_for

    params = {**SIZES["quick"], "feedback": "none", "duration": 500.0}
    setup = setup_for(params)
    assert isinstance(setup, BeatSetup) and setup.ep_refinement == 1
    with Beat(setup) as beat:
        out = beat.run()
    assert out["stopped"] is None, out["stopped"]
    return out


@pytest.mark.slow
def test_a_finite_element_beat_goes_through_the_four_phases_and_refills(whole_beat):
    """Filling, isovolumic contraction, ejection, isovolumic relaxation and filling again,
    in that order (measured: contraction from 20 ms, ejection from 100 ms, relaxation from
    250 ms, the mitral valve open again from 480 ms, each the start of the first step that
    ends in it); both isovolumic legs hold their volume to the circulation's tolerance
    while the pressure rises, then falls until the mitral valve opens, and the ventricle
    fills again (from 2.422 mL at 480 ms to 2.81 mL by 500 ms)."""
    rec = whole_beat["record"]
    phases = [r["phase"] for r in rec]
    order = [phases[0]] + [b for a, b in zip(phases, phases[1:]) if b != a]
    assert order == ["filling", "isovolumic contraction", "ejection", "isovolumic relaxation",
                     "filling"]
    m = pv_metrics(rec)
    assert m["phase_starts_ms"] == {"filling": 0.0, "isovolumic contraction": 20.0,
                                    "ejection": 100.0, "isovolumic relaxation": 250.0}
    assert m["refilling_ms"] == 480.0
    p_atrial = 6.0 * MMHG_KPA
    for phase, sign in (("isovolumic contraction", 1), ("isovolumic relaxation", -1)):
        held = [r for r in rec if r["phase"] == phase]
        V = np.array([r["cavity_volume_mL"] for r in held])
        p = np.array([r["cavity_pressure_kPa"] for r in held])
        assert np.ptp(V) <= 1e-6 * V[0], phase
        assert np.all(sign * np.diff(p) > 0), phase
    # the relaxation's last step held p above p_atrial (0.83 > 0.80 kPa); the next fell
    # below it, so the mitral valve opened and the filling ramp took p from there to p_ed
    last = max(k for k, ph in enumerate(phases) if ph == "isovolumic relaxation")
    refill = rec[last + 1:]
    assert rec[last]["cavity_pressure_kPa"] > p_atrial
    assert refill[-1]["cavity_pressure_kPa"] == pytest.approx(8.0 * MMHG_KPA, rel=1e-6)
    volumes = [rec[last]["cavity_volume_mL"]] + [r["cavity_volume_mL"] for r in refill]
    assert np.all(np.diff(volumes) > 0)                                     # it fills


@pytest.mark.slow
def test_a_finite_element_beat_has_the_documented_numbers_within_their_bands(whole_beat):
    """The quick reproduction's first 400 ms is the documented ``--quick`` row without
    feedback, to its printed digits (the beat is causal: running on to 500 ms changes
    nothing before). The whole beat's EF and peak pressure lie in bands that hold the
    same beat at the sizes measured (2026-12-25, EF / peak mmHg): this one 22.91 / 102.32;
    the solid every 5 ms 22.98 / 102.11; h = 0.35 cm (5 240 solid dofs) 22.95 / 102.07;
    the documented full beat (h = 0.35 cm, every 5 ms, the EP refined twice, 800 ms) 24.22 /
    99.9 — EF 0.21-0.26 and peak 95-110 mmHg, while EF over ESV (0.297), a peak in kPa
    (13.6) or a dP/dt in kPa/ms (1.6) fall outside them; dP/dt max 1581-1670 mmHg/s at those
    sizes, band 1450-1800; the stroke work from end-diastole to 400 ms 9.35 mJ, and less to
    500 ms (the refilling gives some of it back: the loop closes)."""
    rec = whole_beat["record"]
    first = pv_metrics([r for r in rec if r["t_ms"] <= 400.0 + 1e-9])
    print("\nto 400 ms: " + ", ".join(f"{k} {first[k]:.5g}" for k in QUICK_ROW))
    for key, documented in QUICK_ROW.items():
        digits = {"EDV_mL": 5e-5, "ESV_mL": 5e-5, "EF": 5e-5, "peak_pressure_mmHg": 0.05,
                  "stroke_work_mJ": 5e-4, "dPdt_max_mmHg_per_s": 0.5}[key]
        assert first[key] == pytest.approx(documented, abs=digits), key
    m = pv_metrics(rec)
    print(f"to 500 ms: EF {m['EF']:.4f}, peak {m['peak_pressure_mmHg']:.2f} mmHg, SW "
          f"{m['stroke_work_mJ']:.4f} mJ, dP/dt max {m['dPdt_max_mmHg_per_s']:.0f} mmHg/s")
    assert 0.21 < m["EF"] < 0.26
    assert 95.0 < m["peak_pressure_mmHg"] < 110.0
    assert 1450.0 < m["dPdt_max_mmHg_per_s"] < 1800.0
    assert 0 < m["stroke_work_mJ"] < first["stroke_work_mJ"]
