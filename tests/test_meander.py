"""Tip meander metrics (mefx.analysis.meander) on synthetic trajectories whose answers are
known in closed form: circles (hull πr², or the area of the sampled regular polygon),
translating circles (the drift velocity put in), two-frequency flowers z = R₁e^{iω₁t} +
R₂e^{iω₂t} (E₁ = R₁²/(R₁² + R₂²)), Brownian random walks, and their damaged versions
(noise, NaN rows, time gaps, too short)."""

import json
import math

import numpy as np
import pytest

from mefx.analysis.meander import (CIRCULAR_CV, Meander, classify_meander, core_hull_area,
                                   drift_velocity, rotation_period_ms, trajectory_metrics)

R, PERIOD = 0.5, 100.0            # cm, ms


def circle(t, r=R, period=PERIOD, v=(0.0, 0.0), phase=0.3, centre=(1.0, -2.0)):
    """Counter-clockwise circle whose centre moves at v (cm/s)."""
    a = 2 * np.pi * t / period + phase
    return (centre[0] + r * np.cos(a) + v[0] * t / 1e3,
            centre[1] + r * np.sin(a) + v[1] * t / 1e3)


def flower(t, r1=0.5, p1=100.0, r2=0.2, p2=37.0, v=(0.0, 0.0)):
    """z = r1 e^{2πit/p1} + r2 e^{2πit/p2} (p2 < 0: hypocycloid), centre moving at v."""
    z = r1 * np.exp(2j * np.pi * t / p1) + r2 * np.exp(2j * np.pi * t / p2 + 1.1j)
    return z.real + v[0] * t / 1e3, z.imag + v[1] * t / 1e3


T1 = np.arange(0.0, 3000.0, 1.0)
T2 = np.arange(0.0, 3000.0, 2.0)


# --- hull ---------------------------------------------------------------------------------

def test_hull_of_a_sampled_circle_is_the_regular_polygon_and_close_to_pi_r2():
    x, y = circle(T1)                       # 100 distinct vertices, visited 30 times
    polygon = 0.5 * 100 * R**2 * np.sin(2 * np.pi / 100)
    assert core_hull_area(x, y) == pytest.approx(polygon, rel=1e-9)
    assert core_hull_area(x, y) == pytest.approx(np.pi * R**2, rel=0.02)


def test_hull_degenerate_cases_are_zero_and_nan_points_are_ignored():
    assert core_hull_area([], []) == 0.0
    assert core_hull_area([0.0, 1.0], [0.0, 1.0]) == 0.0
    assert core_hull_area([0.0, 1.0, 2.0, 3.0], [1.0, 3.0, 5.0, 7.0]) == 0.0   # collinear
    assert core_hull_area([1.0, 1.0, 1.0], [2.0, 2.0, 2.0]) == 0.0
    x = [0.0, 2.0, 2.0, 0.0, 1.0, np.nan, 50.0]
    y = [0.0, 0.0, 3.0, 3.0, 1.0, 40.0, np.nan]
    assert core_hull_area(x, y) == pytest.approx(6.0, rel=1e-12)


# --- circles ------------------------------------------------------------------------------

def test_circle_is_circular_with_its_period_radius_and_no_drift():
    x, y = circle(T1)
    m = classify_meander(T1, x, y)
    assert m.kind == "circular"
    assert m.period_ms == pytest.approx(PERIOD, rel=1e-3)
    assert rotation_period_ms(T1, x, y) == pytest.approx(PERIOD, rel=1e-3)
    assert m.direction == 1
    assert m.radius_mean_cm == pytest.approx(R, rel=1e-3)
    assert m.radius_cv < 1e-3
    assert m.line1_power_fraction > 0.999
    assert m.secondary_period_ms is None
    # 1e-3 cm/s is 3e-5 of the tip's orbital speed 2πR/P = 31 cm/s
    assert m.drift_speed_cm_per_s < 1e-3
    assert m.hull_area_cm2 == pytest.approx(np.pi * R**2, rel=0.02)


def test_clockwise_circle_has_direction_minus_one():
    x, y = circle(T1)
    m = classify_meander(T1, x, -y)
    assert (m.kind, m.direction) == ("circular", -1)
    assert m.period_ms == pytest.approx(PERIOD, rel=1e-3)


@pytest.mark.parametrize("t", [T1, T2[T2 < 2950.0]], ids=["1ms-3000ms", "2ms-2950ms"])
@pytest.mark.parametrize("v", [(1.5, -0.7), (-4.0, 2.5)])
def test_translating_circle_gives_back_its_velocity_and_stays_circular(t, v):
    x, y = circle(t, v=v)
    m = classify_meander(t, x, y)
    assert m.kind == "circular"
    assert m.drift_velocity_cm_per_s == pytest.approx(v, rel=0.02)
    assert m.drift_speed_cm_per_s == pytest.approx(math.hypot(*v), rel=0.02)
    assert m.period_ms == pytest.approx(PERIOD, rel=1e-2)
    d = drift_velocity(t, x, y)
    assert (d.vx, d.vy, d.speed) == pytest.approx((*v, math.hypot(*v)), rel=0.02)
    # given the period, and with the swept band's hull far above the core's own
    assert tuple(drift_velocity(t, x, y, period_ms=PERIOD))[:2] == pytest.approx(v, rel=0.02)
    assert m.hull_area_cm2 > 2 * np.pi * R**2
    assert m.comoving_hull_area_cm2 == pytest.approx(np.pi * R**2, rel=0.02)


def test_running_mean_beats_a_plain_fit_of_the_positions():
    """Over 2.5 turns the positions' own straight line is pulled by the half turn left
    over; the running mean over one period is not (what makes the drift worth its code)."""
    t = np.arange(0.0, 250.0, 1.0)
    v = (1.5, -0.7)
    x, y = circle(t, v=v, phase=0.0)
    naive = np.polyfit(t, x, 1)[0] * 1e3, np.polyfit(t, y, 1)[0] * 1e3
    assert abs(naive[0] - v[0]) > 0.1 * abs(v[0]) or abs(naive[1] - v[1]) > 0.1 * abs(v[1])
    assert tuple(drift_velocity(t, x, y))[:2] == pytest.approx(v, rel=0.02)


def test_noisy_circle_is_still_circular():
    rng = np.random.default_rng(7)
    x, y = circle(T1)
    sigma = 0.01 * R
    x, y = x + rng.normal(0.0, sigma, len(T1)), y + rng.normal(0.0, sigma, len(T1))
    m = classify_meander(T1, x, y)
    assert m.kind == "circular"
    assert m.period_ms == pytest.approx(PERIOD, rel=2e-3)
    assert m.radius_mean_cm == pytest.approx(R, rel=2e-3)
    # radial noise alone: CV ≈ σ/R = 0.01
    assert m.radius_cv == pytest.approx(sigma / R, rel=0.2)
    assert m.drift_speed_cm_per_s < 0.01


def test_circle_with_lost_tips_nan_rows_and_time_gaps():
    rng = np.random.default_rng(3)
    v = (1.5, -0.7)
    x, y = circle(T1, v=v)
    x, y = x.copy(), y.copy()
    lost = rng.random(len(T1)) < 0.1
    lost[1200:1230] = True                   # a 30 ms stretch without a tip
    x[lost] = np.nan
    y[lost[::-1]] = np.nan                   # NaN in either coordinate drops the row
    keep = (T1 < 2000.0) | (T1 > 2080.0)     # and rows simply missing for 80 ms
    t, x, y = T1[keep], x[keep], y[keep]
    m = classify_meander(t, x, y)
    ok = np.isfinite(x) & np.isfinite(y)
    assert m.points == int(ok.sum())
    assert m.kind == "circular"
    assert m.period_ms == pytest.approx(PERIOD, rel=2e-3)
    assert m.drift_velocity_cm_per_s == pytest.approx(v, rel=0.02)
    # an 80 ms straight bridge through the orbit would cost ~5 % of E₁ and smear the core
    assert m.line1_power_fraction > 0.999 and m.radius_cv < 1e-3
    assert m.comoving_hull_area_cm2 == pytest.approx(np.pi * R**2, rel=0.02)
    assert core_hull_area(x, y) == pytest.approx(core_hull_area(x[ok], y[ok]))


# --- flowers ------------------------------------------------------------------------------

@pytest.mark.parametrize("p2", [37.0, -37.0], ids=["epicycloid", "hypocycloid"])
def test_two_frequency_flower_is_epicycloidal(p2):
    r1, r2 = 0.5, 0.2
    x, y = flower(T1, r1=r1, r2=r2, p2=p2)
    m = classify_meander(T1, x, y)
    assert m.kind == "epicycloidal"
    assert m.period_ms == pytest.approx(100.0, rel=5e-3)
    assert m.secondary_period_ms == pytest.approx(37.0, rel=5e-3)
    assert m.frequency_ratio == pytest.approx(100.0 / p2, rel=5e-3)
    assert m.line1_power_fraction == pytest.approx(r1**2 / (r1**2 + r2**2), abs=0.01)
    assert m.line2_power_fraction > 0.999
    phi = np.linspace(0.0, 2 * np.pi, 20001)[:-1]
    rad = np.abs(r1 + r2 * np.exp(1j * phi))
    assert m.radius_cv == pytest.approx(rad.std() / rad.mean(), abs=0.01)
    assert m.radius_mean_cm == pytest.approx(rad.mean(), rel=0.01)
    assert m.drift_speed_cm_per_s < 1e-2


def test_drifting_flower_keeps_its_shape_and_gives_back_the_drift():
    v = (0.8, 1.2)
    x, y = flower(T2, v=v)
    m = classify_meander(T2, x, y)
    assert m.kind == "epicycloidal"
    assert m.drift_velocity_cm_per_s == pytest.approx(v, rel=0.02)


@pytest.mark.parametrize("rho,kind", [(0.05, "circular"), (0.4, "epicycloidal")])
def test_small_petals_count_as_circular(rho, kind):
    """With R₂/R₁ = ρ the radius CV is ≈ ρ/√2: below CIRCULAR_CV for ρ = 0.05 only."""
    x, y = flower(T1, r1=0.5, r2=0.5 * rho)
    assert (rho / math.sqrt(2) <= CIRCULAR_CV) == (kind == "circular")
    m = classify_meander(T1, x, y)
    assert m.kind == kind
    assert m.secondary_period_ms == pytest.approx(37.0, rel=5e-3)


# --- erratic and none ---------------------------------------------------------------------

@pytest.mark.parametrize("seed", [0, 1, 2])
def test_brownian_random_walk_is_erratic(seed):
    rng = np.random.default_rng(seed)
    step = 0.01 * np.sqrt(2.0)               # cm per √(2 ms): D = 2.5e-5 cm²/ms
    xy = np.cumsum(rng.normal(0.0, step, (len(T2), 2)), axis=0)
    m = classify_meander(T2, xy[:, 0], xy[:, 1])
    assert m.kind == "erratic"
    assert m.rotation_coherence < 0.5
    assert m.line2_power_fraction < 0.9


def test_white_jitter_about_a_point_is_erratic():
    rng = np.random.default_rng(11)
    xy = 2.0 + rng.normal(0.0, 0.05, (len(T2), 2))
    assert classify_meander(T2, xy[:, 0], xy[:, 1]).kind == "erratic"


def test_too_short_or_too_few_or_still_is_none():
    t = np.arange(0.0, 150.0, 1.0)           # 1.5 turns
    x, y = circle(t)
    m = classify_meander(t, x, y)
    assert m.kind == "none" and m.period_ms is None and m.drift_velocity_cm_per_s is None
    assert rotation_period_ms(t, x, y) is None
    assert m.hull_area_cm2 == pytest.approx(core_hull_area(x, y))
    t = np.arange(0.0, 250.0, 1.0)           # 2.5 turns: enough
    assert classify_meander(t, *circle(t)).kind == "circular"
    t = np.arange(0.0, 3000.0, 200.0)        # 15 samples < MIN_POINTS
    assert classify_meander(t, *circle(t, period=1000.0)).kind == "none"
    assert classify_meander(T1, np.full(len(T1), 1.0), np.full(len(T1), 2.0)).kind == "none"
    assert classify_meander([], [], []) == Meander("none", 0, 0.0, 0.0)
    assert classify_meander(T1, np.full(len(T1), np.nan), np.zeros(len(T1))).kind == "none"


# --- the summary dict ---------------------------------------------------------------------

KEYS = {"core_hull_area_cm2", "drift_velocity_cm_per_s", "drift_speed_cm_per_s",
        "rotation_period_ms", "meander"}


def test_trajectory_metrics_takes_the_last_window_and_is_json():
    """Three seconds of random walk, then three seconds of translating circle: the last
    3000 ms are the circle."""
    rng = np.random.default_rng(5)
    walk = np.cumsum(rng.normal(0.0, 0.02, (3000, 2)), axis=0)
    v = (1.5, -0.7)
    x, y = circle(T1, v=v, centre=tuple(walk[-1]))
    t = np.concatenate([T1 - 3000.0, T1])
    x, y = np.concatenate([walk[:, 0], x]), np.concatenate([walk[:, 1], y])
    x[::17] = np.nan
    out = trajectory_metrics(t, x, y, window_ms=2999.0)
    assert KEYS <= out.keys()
    json.dumps(out, allow_nan=False)
    assert out["meander"] == "circular"
    assert out["rotation_period_ms"] == pytest.approx(PERIOD, rel=2e-3)
    assert out["drift_velocity_cm_per_s"] == pytest.approx(list(v), rel=0.02)
    assert isinstance(out["drift_velocity_cm_per_s"], list)
    assert out["drift_speed_cm_per_s"] == pytest.approx(math.hypot(*v), rel=0.02)
    last = (t >= t[-1] - 2999.0) & np.isfinite(x)
    assert out["core_hull_area_cm2"] == pytest.approx(core_hull_area(x[last], y[last]))
    assert out["points"] == int(last.sum())
    whole = trajectory_metrics(t, x, y, window_ms=1e9)
    assert whole["meander"] == "erratic"
    assert whole["points"] == int(np.isfinite(x).sum())


def test_trajectory_metrics_of_nothing():
    for t, x, y in [([], [], []), ([1.0, 2.0], [np.nan, np.nan], [0.0, 0.0])]:
        out = trajectory_metrics(t, x, y)
        assert KEYS <= out.keys()
        json.dumps(out, allow_nan=False)
        assert out["meander"] == "none"
        assert all(out[k] is None for k in KEYS - {"meander"})
