"""The vulnerable-window search, the spiral criterion and the AP wavelength (SPEC §8–§9),
against predicates, tip series and profiles whose answers are known."""

import numpy as np
import pytest

from mefx.analysis.wavelength import WavelengthAt, ap_wavelength
from mefx.analysis.window import SpiralCriterion, vulnerable_window
from mefx.geometry import Slab
from test_tips import FieldSim, mesh_arrays


class Counted:
    def __init__(self, fn):
        self.fn, self.asked = fn, []

    def __call__(self, t):
        self.asked.append(t)
        return self.fn(t)


def test_window_bounds_within_resolution_with_few_calls():
    lo, hi = 133.4, 147.2
    pred = Counted(lambda t: lo <= t <= hi)
    w = vulnerable_window(pred, 100.0, 300.0, 10.0, resolution=1.0)
    assert w.found and not w.open_lower and not w.open_upper
    assert 0.0 <= w.lower - lo <= 1.0 and 0.0 <= hi - w.upper <= 1.0
    (b_lo, b_hi) = w.brackets
    assert b_lo[0] < lo <= b_lo[1] and b_hi[0] <= hi < b_hi[1]
    assert b_lo[1] - b_lo[0] <= 1.0 and b_hi[1] - b_hi[0] <= 1.0
    assert len(pred.asked) == len(set(pred.asked)) == w.calls
    assert w.calls <= 21 + 2 * 4 < 201                 # vs a 1 ms scan of 100–300
    assert all(float(t).is_integer() for t in pred.asked)   # snapped to the 1 ms grid
    assert w.intervals == ((w.lower, w.upper),)
    assert w.as_dict()["width_ms"] == pytest.approx(w.upper - w.lower)


def test_no_window_is_said_plainly():
    pred = Counted(lambda t: False)
    w = vulnerable_window(pred, 100.0, 300.0, 10.0)
    assert not w.found and w.lower is None and w.upper is None and w.width is None
    assert w.calls == 21 and w.intervals == () and w.brackets == ()
    assert w.as_dict()["found"] is False


def test_window_open_ends_two_runs_and_an_odd_step():
    w = vulnerable_window(lambda t: t <= 131.7 or 200.0 <= t <= 260.0, 100.0, 300.0, 7.0, 0.5)
    assert w.open_lower and not w.open_upper and len(w.intervals) == 2
    assert w.lower == 100.0
    assert 0.0 <= 131.7 - w.intervals[0][1] <= 0.5
    assert 0.0 <= w.intervals[1][0] - 200.0 <= 0.5 and 0.0 <= 260.0 - w.upper <= 0.5
    with pytest.raises(ValueError):
        vulnerable_window(lambda t: True, 100.0, 90.0, 10.0)


def series_summary(t_end, tips_on, V_max=1.0, names=("t_ms", "V_max")):
    """A spiral_tips summary with tips in ``tips_on``; ``names``: its time and peak
    potential keys (("t", "u_max") before issue 31)."""
    t = np.arange(0.0, t_end + 0.5, 1.0)
    tips = np.where((t >= tips_on[0]) & (t <= tips_on[1]), 1, 0)
    return {"spiral_tips": {"series": {names[0]: t.tolist(), "tips": tips.tolist(),
                                       names[1]: np.full(len(t), V_max).tolist()}}}


def test_spiral_criterion_states_its_reasons():
    s = series_summary(1500.0, (330.0, 700.0))
    assert SpiralCriterion()(s, 300.0)                             # tip at 400 ms
    assert SpiralCriterion()(s["spiral_tips"], 300.0)              # the entry alone works too
    v = SpiralCriterion.survival().verdict(s, 300.0)               # 1300 ms: gone
    assert not v.spiral and v.tips == 0 and v.t_check_ms == 1300.0
    assert not SpiralCriterion(hold_ms=80.0)(s, 300.0)             # no tip at 320–329
    assert SpiralCriterion(hold_ms=60.0)(s, 300.0)
    v = SpiralCriterion().verdict(series_summary(1500.0, (330.0, 700.0), V_max=0.3), 300.0)
    assert not v.spiral and "activity" in v.reason
    v = SpiralCriterion.survival().verdict(series_summary(600.0, (330.0, 600.0)), 300.0)
    assert not v.spiral and "ended" in v.reason


@pytest.mark.parametrize("V_max", [1.0, 0.3])
def test_a_summary_stored_before_the_rename_gives_the_same_verdict(V_max):
    """Summaries written before issue 31 name the series' time ``t`` and the peak potential
    ``u_max``: the verdict reads them as it reads ``t_ms`` and ``V_max``."""
    crit = SpiralCriterion(hold_ms=20.0)
    new = crit.verdict(series_summary(900.0, (330.0, 700.0), V_max), 300.0)
    old = crit.verdict(series_summary(900.0, (330.0, 700.0), V_max, ("t", "u_max")), 300.0)
    assert old == new and new.spiral == (V_max > crit.u_active)


def test_window_search_with_the_criterion_as_predicate():
    """A stand-in 'simulation': tips from t_S2 + 20 to t_S2 + life(t_S2) ms."""
    def life(ts2):
        return 150.0 if 181.3 <= ts2 <= 236.6 else 60.0
    crit = SpiralCriterion()
    def simulate(ts2):
        return crit(series_summary(ts2 + 400, (ts2 + 20, ts2 + life(ts2))), ts2)

    w = vulnerable_window(simulate, 150.0, 300.0, 10.0)
    assert 181.3 <= w.lower <= 182.3 and 235.6 <= w.upper <= 236.6


SLAB = Slab.square(6.2, 50)


def trapezoid(x, a, b, ramp):
    return np.clip(np.minimum((x - (a - ramp)) / ramp, ((b + ramp) - x) / ramp), 0.0, 1.0)


def test_wavelength_of_a_trapezoid_and_a_step():
    X, _ = mesh_arrays(SLAB)
    h = SLAB.h
    a, b, ramp = 10 * h, 30 * h, 4 * h         # kinks on nodes: P1 is exact
    x = X[:, 0]
    u = trapezoid(x, a, b, ramp)
    w = ap_wavelength(X, u, SLAB.ly, threshold=0.1)
    assert w.length_cm == pytest.approx(b - a + 2 * 0.9 * ramp, abs=1e-12)
    assert w.start_cm == pytest.approx(a - 0.9 * ramp) and not w.at_edge
    assert w.line_y_cm == pytest.approx(3.1) and w.nodes == 51

    a, b = 1.234, 4.321                         # a step between nodes: right to within h
    w = ap_wavelength(X, ((x > a) & (x < b)).astype(float), SLAB.ly)
    assert abs(w.length_cm - (b - a)) < h

    two = np.where(x < 1.0, 1.0, 0.0) + np.where((x > 2.0) & (x < 5.0), 1.0, 0.0)
    w = ap_wavelength(X, two, SLAB.ly)
    assert abs(w.length_cm - 3.0) < h and not w.at_edge     # the longest run
    w = ap_wavelength(X, np.ones(len(x)), SLAB.ly)
    assert w.length_cm == pytest.approx(6.2) and w.at_edge
    assert ap_wavelength(X, np.zeros(len(x)), SLAB.ly).length_cm == 0.0
    stretch = np.stack([0.1 * X[:, 0], np.zeros(len(x))], axis=1)
    w = ap_wavelength(X, u, SLAB.ly, displacement=stretch)
    assert w.length_cm == pytest.approx(1.1 * (20 * h + 1.8 * ramp), abs=1e-12)


def test_wavelength_on_a_mesh_with_no_centre_row_takes_one_row():
    """An odd number of rows: y = L/2 lies between two; a zigzag over both would count
    every step across them too."""
    odd = Slab.square(6.2, 51)
    X, _ = mesh_arrays(odd)
    w = ap_wavelength(X, np.ones(len(X)), odd.ly)
    assert w.length_cm == pytest.approx(6.2) and w.nodes == 52
    assert w.line_y_cm == pytest.approx(25 * odd.h)


def test_wavelength_observer_at_a_time():
    """A trapezoid moving one cell per 10 ms: its kinks are on nodes at t = 100 ms."""
    h = SLAB.h
    sim = FieldSim(lambda X, t: trapezoid(X[:, 0] - 0.1 * h * t, 10 * h, 30 * h, 4 * h), 0.5,
                   slab=SLAB)
    out = sim.run(110.0, [WavelengthAt(100.0)])["wavelength"]
    assert out["t_ms"] == 100.0 and not out["at_edge"]
    assert out["start_x_cm"] == pytest.approx(20 * h - 3.6 * h)
    assert out["wavelength_cm"] == pytest.approx(20 * h + 7.2 * h)
