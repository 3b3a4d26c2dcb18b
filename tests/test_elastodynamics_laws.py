"""The elastodynamics benchmark's active stress and pressure laws (mefx.elastodynamics.laws)
against independent truth: scipy's solve_ivp (DOP853, rtol 1e-12) of the equations as the
benchmark's definition writes them (typed here, with its parameters, not taken from mefx),
the order of the integrator measured, the curves' plateaus, peaks and decays against the
closed forms of the definition with sharp switches, and the FEniCS implementation's own
pinned maxima."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mefx.elastodynamics.laws import BENCHMARK_DT, BestelActiveStress, BestelPressure

GAMMA = 0.005


def s_plus(d):
    return 0.5 * (1 + math.tanh(d / GAMMA))


def s_minus(d):
    return 0.5 * (1 - math.tanh(d / GAMMA))


def tau_rhs(t, tau):
    """The definition: dτ/dt = −|a| τ + σ₀ |a|₊, a = 5 f − 30 (1 − f),
    f = S⁺(t − 0.16) S⁻(t − 0.484), σ₀ = 150 kPa."""
    f = s_plus(t - 0.16) * s_minus(t - 0.484)
    a = 5.0 * f - 30.0 * (1 - f)
    return -abs(a) * tau + 150e3 * max(a, 0.0)


# (σ_pre, σ_mid, α_pre, α_mid): the monoventricle, the biventricle's LV and RV
PRESSURES = {"mono": (7e3, 16e3, 5.0, 1.0), "lv": (12e3, 16e3, 5.0, 15.0),
             "rv": (3e3, 4e3, 1.0, 10.0)}
LAWS = {"mono": BestelPressure.monoventricle(), "lv": BestelPressure.biventricle_lv(),
        "rv": BestelPressure.biventricle_rv()}


def pressure_rhs(params):
    s_pre, s_mid, a_pre_, a_mid = params

    def rhs(t, p):
        f_pre = s_plus(t - 0.17) * s_minus(t - 0.484)
        g_pre = s_minus(t - 0.484)
        b = 5.0 * f_pre - 30.0 * (1 - f_pre) + a_pre_ * g_pre + a_mid
        return -abs(b) * p + s_mid * max(b, 0.0) + s_pre * abs(g_pre)
    return rhs


def reference(rhs, times):
    r = solve_ivp(rhs, (times[0], times[-1]), [0.0], method="DOP853", t_eval=times,
                  rtol=1e-12, atol=1e-8, max_step=1e-3)
    assert r.success
    return r.y[0]


TIMES = np.linspace(0.0, 1.0, 101)
TAU_REF = reference(tau_rhs, TIMES)
P_REF = {k: reference(pressure_rhs(v), TIMES) for k, v in PRESSURES.items()}


# -- against solve_ivp ---------------------------------------------------------------------

def test_active_stress_at_the_benchmark_step_matches_solve_ivp_of_the_definition():
    tau = BestelActiveStress().integrate(TIMES)
    assert np.abs(tau - TAU_REF).max() < 1.5e-4 * TAU_REF.max()      # 8.7 Pa of 118 kPa
    fine = BestelActiveStress().integrate(TIMES, dt=BENCHMARK_DT / 8)
    assert np.abs(fine - TAU_REF).max() < 3e-6 * TAU_REF.max()


@pytest.mark.parametrize("case", sorted(PRESSURES))
def test_pressure_at_the_benchmark_step_matches_solve_ivp_of_the_definition(case):
    p = LAWS[case].integrate(TIMES)
    ref = P_REF[case]
    assert np.abs(p - ref).max() < 2e-4 * ref.max()
    fine = LAWS[case].integrate(TIMES, dt=BENCHMARK_DT / 8)
    assert np.abs(fine - ref).max() < 5e-6 * ref.max()


def test_rhs_is_the_definitions():
    law, t = BestelActiveStress(), np.linspace(0, 1, 57)
    assert np.allclose(law.rhs(t, 3e4), [tau_rhs(s, 3e4) for s in t], rtol=1e-13, atol=1e-8)
    for case, params in PRESSURES.items():
        got = LAWS[case].rhs(t, 2e3)
        assert np.allclose(got, [pressure_rhs(params)(s, 2e3) for s in t], rtol=1e-13, atol=1e-8)


@pytest.mark.parametrize("case", ["tau", "mono", "lv", "rv"])
def test_the_integrator_converges_at_second_order(case):
    law, ref = (BestelActiveStress(), TAU_REF) if case == "tau" else (LAWS[case], P_REF[case])
    steps = [1e-3, 5e-4, 2.5e-4, 1.25e-4]
    errors = [np.abs(law.integrate(TIMES, dt=h) - ref).max() for h in steps]
    rates = np.log2(np.array(errors[:-1]) / errors[1:])
    assert np.all((rates > 1.75) & (rates < 2.25)), rates


def test_steps_end_on_the_rates_sign_changes_the_closed_form_gives():
    """a = 0 where f = −α_min/(α_max − α_min) = 6/7: t_sys + γ atanh(5/7) on the rise
    and t_dias − γ atanh(5/7) on the fall."""
    kinks = BestelActiveStress().kinks(0.0, 1.0)
    w = GAMMA * math.atanh(5 / 7)
    assert kinks == pytest.approx([0.16 + w, 0.484 - w], abs=1e-10)


def test_a_huge_step_keeps_tau_between_zero_and_sigma_0():
    """Each step is a convex combination of τ and its target (σ₀ or 0): any step is safe."""
    tau = BestelActiveStress().integrate(np.linspace(0, 1, 11), dt=0.1)
    assert np.all(tau >= 0) and np.all(tau <= 150e3) and tau.max() > 1e4
    p = BestelPressure().integrate(np.linspace(0, 1, 11), dt=0.1)
    assert np.all(p >= 0) and p.max() < 16e3 + 7e3


def test_it_reproduces_the_fenics_implementations_pinned_maxima():
    """finsberg/cardiac_benchmark's tests pin max τ = 118068.748 Pa and the monoventricle's
    max p = 16073.142 Pa, sampled at t_n − α_f Δt (Δt = 1 ms, α_f = 0.4) of scipy's Radau
    at its default tolerances: this rhs by the same call gives the same numbers; the
    exponential midpoint rule is within Radau's rtol 1e-3 of them."""
    dt = 1e-3
    t_eval = np.arange(dt, 1, dt) - 0.4 * dt
    for law, pinned in ((BestelActiveStress(), 118068.74829471917),
                        (BestelPressure(), 16073.142358747114)):
        r = solve_ivp(law.rhs, (0, 1), [0.0], t_eval=t_eval, method="Radau")
        assert r.y[0].max() == pytest.approx(pinned, rel=2e-6)
        ours = law.integrate(np.r_[0.0, t_eval])[1:].max()
        assert ours == pytest.approx(pinned, rel=1e-3)


# -- the curves' shape --------------------------------------------------------------------

FINE = np.arange(0.0, 1.0 + 1e-12, 1e-4)


def test_tau_is_zero_until_the_rise_peaks_where_a_falls_through_zero_and_decays_at_alpha_min():
    tau = BestelActiveStress().integrate(FINE)
    w = GAMMA * math.atanh(5 / 7)
    assert np.all(tau[FINE <= 0.16 + w] == 0.0)
    peak = FINE[tau.argmax()]
    assert peak == pytest.approx(0.484 - w, abs=1e-4)
    # sharp switches: τ = σ₀ (1 − e^{−α_max (t − t_on)}) from the rise's a = 0 on
    sharp = 150e3 * (1 - math.exp(-5.0 * (peak - (0.16 + w))))
    assert tau.max() == pytest.approx(sharp, rel=1e-2)
    i, j = np.searchsorted(FINE, [0.6, 0.9])
    assert math.log(tau[j] / tau[i]) / (FINE[j] - FINE[i]) == pytest.approx(-30.0, rel=1e-6)


@pytest.mark.parametrize("case", sorted(PRESSURES))
def test_pressure_preload_systole_peak_and_decay_follow_the_sharp_switch_closed_forms(case):
    s_pre, s_mid, a_pre_, a_mid = PRESSURES[case]
    p = LAWS[case].integrate(FINE)
    # before systole b = α_min + α_pre + α_mid < 0: p = σ_pre/|b| (1 − e^{−|b| t})
    b0 = -30.0 + a_pre_ + a_mid
    pre = s_pre / abs(b0) * (1 - np.exp(b0 * FINE))
    early = FINE <= 0.15
    assert np.allclose(p[early], pre[early], rtol=2e-4, atol=1e-6)
    # systole b = α_max + α_pre + α_mid: p → σ_mid + σ_pre/b from p(t_sys_pre)
    bs = 5.0 + a_pre_ + a_mid
    target, start = s_mid + s_pre / bs, s_pre / abs(b0) * (1 - math.exp(b0 * 0.17))
    k = np.searchsorted(FINE, 0.47)
    sharp = target + (start - target) * math.exp(-bs * (0.47 - 0.17))
    assert p[k] == pytest.approx(sharp, rel=5e-3)
    # the peak just after b falls through 0, where (α_max − α_min + α_pre) S⁻ = −α_min − α_mid
    s0 = -(-30.0 + a_mid) / (5.0 + 30.0 + a_pre_)
    t_b0 = 0.484 + GAMMA * math.atanh(1 - 2 * s0)
    assert t_b0 <= FINE[p.argmax()] <= t_b0 + 5e-4
    # diastole b = α_min + α_mid
    i, j = np.searchsorted(FINE, [0.6, 0.8])
    assert math.log(p[j] / p[i]) / (FINE[j] - FINE[i]) == pytest.approx(-30.0 + a_mid, rel=1e-6)


# -- refusals -----------------------------------------------------------------------------

@pytest.mark.parametrize("cls, kwargs, field", [
    (BestelActiveStress, {"gamma": 0.0}, "BestelActiveStress.gamma"),
    (BestelActiveStress, {"sigma_0": -1.0}, "BestelActiveStress.sigma_0"),
    (BestelActiveStress, {"alpha_max": float("nan")}, "BestelActiveStress.alpha_max"),
    (BestelActiveStress, {"t_dias": 0.1}, "BestelActiveStress.t_dias"),
    (BestelPressure, {"sigma_pre": -5.0}, "BestelPressure.sigma_pre"),
    (BestelPressure, {"alpha_mid": float("inf")}, "BestelPressure.alpha_mid"),
    (BestelPressure, {"t_dias_pre": 0.0}, "BestelPressure.t_dias_pre"),
])
def test_a_bad_field_is_refused_by_name(cls, kwargs, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        cls(**kwargs)


def test_bad_sample_times_are_refused():
    with pytest.raises(ValueError, match="non-decreasing"):
        BestelActiveStress().integrate([0.0, 0.2, 0.1])
    with pytest.raises(ValueError, match="finite"):
        BestelPressure().integrate([0.0, float("nan")])
    with pytest.raises(ValueError, match="dt"):
        BestelPressure().integrate([0.0, 1.0], dt=0.0)
