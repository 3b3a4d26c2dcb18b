"""The Land 2017 contraction model (mefx.contraction, the gotranx file
cells/contraction/land2017.ode) against a separately written NumPy right-hand side under
scipy's LSODA, and its steady state against the closed form derived by hand from the
equations (the force–pCa curve, Ca50 shifted by stretch)."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mefx.cells.ode import CellModelError
from mefx.contraction import Land2017

P = dict(ktrpn=0.1, ntrpn=2.0, cat50_ref=0.805, beta_1=-2.4, ku=0.04, ntm=2.4, Trpn50=0.35,
         kuw=0.182, kws=0.012, rw=0.5, rs=0.25, gammas=0.0085, gammaw=0.615, phi=2.23,
         Tot_A=25.0, Tref=120.0, beta_0=2.3)
"""Written out again here, from the model's parameter table (simcardems, fenicsx-pulse)."""


@pytest.fixture(scope="module")
def land():
    return Land2017.load()


def calcium(t, t0=5.0, tau1=20.0, tau2=110.0, ca_rest=0.09, ca_peak=1.45):
    """A prescribed transient (µM): the bi-exponential of Rice et al. 2008, scaled so its
    peak is ca_peak."""
    s = np.maximum(np.asarray(t, float) - t0, 0.0)
    t_peak = math.log(tau2 / tau1) * tau1 * tau2 / (tau2 - tau1)
    norm = math.exp(-t_peak / tau2) - math.exp(-t_peak / tau1)
    return ca_rest + (ca_peak - ca_rest) * (np.exp(-s / tau2) - np.exp(-s / tau1)) / norm


def h_of(lam):
    l12 = min(lam, 1.2)
    return max(0.0, 1.0 + P["beta_0"] * (l12 + min(l12, 0.87) - 1.87))


def rhs(t, y, ca, lam, dlam):
    """The six states (CaTrpn, B, W, S, ζ_w, ζ_s) of Land et al. 2017."""
    catrpn, B, W, S, zw, zs = y
    l12 = min(lam(t), 1.2)
    ca50 = P["cat50_ref"] + P["beta_1"] * (l12 - 1.0)
    rs, rw = P["rs"], P["rw"]
    U = 1.0 - B - W - S
    k_wu = P["kuw"] * (1.0 / rw - 1.0) - P["kws"]
    k_su = P["kws"] * rw * (1.0 / rs - 1.0)
    k_b = P["ku"] * P["Trpn50"] ** P["ntm"] / ((1.0 - rs) * (1.0 - rw))
    A = P["Tot_A"] * rs / ((1.0 - rs) * rw + rs)
    c_s = P["phi"] * P["kws"] * (1.0 - rs) * rw / rs
    c_w = P["phi"] * P["kuw"] * (1.0 - rw) / rw
    g_wu = P["gammaw"] * abs(zw)
    g_su = P["gammas"] * (zs if zs > 0 else (-1.0 - zs if zs < -1 else 0.0))
    c = max(catrpn, 0.0)
    half = P["ntm"] / 2
    return [P["ktrpn"] * ((ca(t) / ca50) ** P["ntrpn"] * (1.0 - catrpn) - catrpn),
            k_b * min(100.0, c ** -half if c > 0 else math.inf) * U - P["ku"] * c ** half * B,
            P["kuw"] * U - (k_wu + P["kws"] + g_wu) * W,
            P["kws"] * W - (k_su + g_su) * S,
            A * dlam(t) - c_w * zw,
            A * dlam(t) - c_s * zs]


def tension(y, lam):
    catrpn, B, W, S, zw, zs = y
    return h_of(lam) * P["Tref"] / P["rs"] * ((1.0 + zs) * S + zw * W)


Y0 = [0.01, 1.0, 0.0, 0.0, 0.0, 0.0]
ORDER = ("CaTrpn", "TmB", "XW", "XS", "Zetaw", "Zetas")


def reference(t_end, lam, dlam, t_eval):
    sol = solve_ivp(rhs, (0.0, t_end), Y0, method="LSODA", t_eval=t_eval, rtol=1e-10,
                    atol=1e-12, max_step=0.5, args=(calcium, lam, dlam))
    assert sol.success
    return np.array([tension(sol.y[:, k], lam(t)) for k, t in enumerate(sol.t)]), sol.y


def kernel_run(land, dt, t_end, lam, dlam, n_out):
    states = land.initial_states(1)
    for name, v in zip(ORDER, Y0):
        assert land.initial_values[name] == v                   # the file's initial state
    Ta = np.empty(1)
    steps = int(round(t_end / dt))
    every = steps // n_out
    out = []
    for n in range(steps):
        t = n * dt
        land.step(states, calcium(t), lam(t), dlam(t), t, dt, Ta)
        if (n + 1) % every == 0:
            out.append(Ta[0])
    return np.array(out)


def test_the_model_has_the_papers_states_and_parameters(land):
    assert sorted(land.state_names) == sorted(ORDER)
    assert set(land.kernel.rush_larsen) == set(ORDER)         # all six linear in themselves
    defaults = dict(land.kernel.default_parameters)
    assert defaults == pytest.approx(P) and set(defaults) == set(P)


@pytest.mark.parametrize("stretch", [1.0, 1.1])
def test_a_twitch_matches_lsoda_on_an_independent_rhs(land, stretch):
    """Fixed λ: T_a(t) of the gotranx kernel (Rush–Larsen, Δt = 0.05 ms) against LSODA
    (rtol 1e-10) on the NumPy right-hand side above, every 5 ms over 600 ms: within 0.2 %
    of the peak everywhere, and first order (Δt = 0.1 ms doubles the error)."""
    lam, dlam = (lambda t: stretch), (lambda t: 0.0)
    t_eval = np.arange(1, 121) * 5.0
    ref, _ = reference(600.0, lam, dlam, t_eval)
    errors = {}
    for dt in (0.1, 0.05):
        got = kernel_run(land, dt, 600.0, lam, dlam, 120)
        errors[dt] = np.abs(got - ref).max() / ref.max()
    assert errors[0.05] < 2e-3, errors
    assert errors[0.1] / errors[0.05] == pytest.approx(2.0, rel=0.15), errors   # first order
    assert ref.max() > 20.0 and ref[-1] < 0.2 * ref.max()      # kPa: a twitch that relaxes


def test_tension_rises_with_stretch(land):
    """Length dependence: the peak of the twitch at λ = 1.1 exceeds λ = 1's by more than
    h(1.1)/h(1) = 1.23 (the calcium sensitivity rises too: Ca50 falls with β_1 < 0)."""
    zero = lambda t: 0.0                                         # noqa: E731
    peaks = [kernel_run(land, 0.05, 300.0, (lambda t, s=s: s), zero, 300).max()
             for s in (1.0, 1.1)]
    assert peaks[1] > h_of(1.1) / h_of(1.0) * peaks[0]


def test_a_stretch_rate_matches_lsoda(land):
    """λ(t) = 1.05 + 0.04 sin(2π t/250): the distortions ζ_s, ζ_w move the tension; the
    kernel against LSODA within 0.5 % of the peak (the inputs are held over a step)."""
    lam = lambda t: 1.05 + 0.04 * math.sin(2 * math.pi * t / 250.0)               # noqa: E731
    dlam = lambda t: 0.04 * 2 * math.pi / 250.0 * math.cos(2 * math.pi * t / 250.0)  # noqa: E731
    t_eval = np.arange(1, 101) * 5.0
    ref, y = reference(500.0, lam, dlam, t_eval)
    got = kernel_run(land, 0.05, 500.0, lam, dlam, 100)
    assert np.abs(got - ref).max() / ref.max() < 5e-3
    assert np.abs(y[4]).max() > 0.01                             # ζ_w did move
    # and the rate matters: without it the tension differs by more than the tolerance
    still = kernel_run(land, 0.05, 500.0, lam, lambda t: 0.0, 100)
    assert np.abs(still - ref).max() / ref.max() > 5e-2


def steady_tension(ca, lam):
    """The closed-form steady state at constant Ca_i (µM) and λ (ζ = 0):
    T_a = h(λ) T_ref / (1 + TRPN_50^n_tm min(100, c^(−n_tm/2)) / c^(n_tm/2)),
    c = x/(1 + x), x = (Ca_i/Ca50(λ))^n_trpn — a Hill curve in Ca_i where the cap is
    inactive, Ca50 shifted by β_1 (λ − 1)."""
    ca50 = P["cat50_ref"] + P["beta_1"] * (min(lam, 1.2) - 1.0)
    x = (ca / ca50) ** P["ntrpn"]
    c = x / (1 + x)
    half = P["ntm"] / 2
    return h_of(lam) * P["Tref"] / (1 + P["Trpn50"] ** P["ntm"] * np.minimum(100, c ** -half)
                                    / c ** half)


def test_steady_force_pca_curve_matches_the_closed_form(land):
    """pCa 7.5 … 5 at λ = 1 and 1.1, every Ca a node of one kernel run long enough to
    settle (Rush–Larsen keeps the fixed points exactly): within 1e-8 relative."""
    pca = np.linspace(7.5, 5.0, 26)
    ca = 10.0 ** (6.0 - pca)                                     # µM
    for lam in (1.0, 1.1):
        states = land.initial_states(len(ca))
        Ta = np.empty(len(ca))
        for n in range(6000):
            land.step(states, ca, lam, 0.0, n * 5.0, 5.0, Ta)
        exact = steady_tension(ca, lam)
        assert Ta == pytest.approx(exact, rel=1e-8, abs=1e-10 * P["Tref"])
        assert exact[-1] > 0.9 * h_of(lam) * P["Tref"] and exact[0] < 1e-3 * exact[-1]
    # the half-maximal calcium (of the tension at saturation, h T_ref / (1 + TRPN_50^n_tm))
    # moves with Ca50: T_a/T_sat is a function of Ca_i/Ca50 alone where the cap is off
    from scipy.optimize import brentq
    half = []
    for lam in (1.0, 1.1):
        sat = h_of(lam) * P["Tref"] / (1 + P["Trpn50"] ** P["ntm"])
        half.append(brentq(lambda c: steady_tension(c, lam) - 0.5 * sat, 0.05, 50.0, xtol=1e-14))
    assert half[1] / half[0] == pytest.approx((0.805 - 0.24) / 0.805, rel=1e-9)


def test_unknown_parameter_is_refused_naming_it():
    with pytest.raises(CellModelError, match="k_nonsense"):
        Land2017.load({"k_nonsense": 1.0})


def test_a_changed_parameter_changes_the_tension(land):
    other = Land2017.load({"Tref": 60.0})
    s1, s2 = land.initial_states(1), other.initial_states(1)
    T1, T2 = np.empty(1), np.empty(1)
    for n in range(400):
        land.step(s1, 1.0, 1.0, 0.0, n * 0.5, 0.5, T1)
        other.step(s2, 1.0, 1.0, 0.0, n * 0.5, 0.5, T2)
    assert T2[0] == pytest.approx(0.5 * T1[0], rel=1e-12)


def test_the_contraction_model_is_not_offered_as_a_cell_model():
    """``[ionic] model`` names only models with a membrane potential: every built-in one
    loads as a cell model, and Land 2017 is not among them."""
    from mefx.cells.ode import builtin_models
    from mefx.contraction import LAND2017

    assert LAND2017.is_file() and LAND2017.stem not in builtin_models()
    assert LAND2017.parent not in {p.parent for p in builtin_models().values()}
