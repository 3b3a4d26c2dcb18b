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


# -- the stretch rate implicitly: the distortions advanced with the solid ------------------

def test_only_the_distortions_see_the_rate_and_their_constants_are_the_models(land):
    """dλ/dt enters only dζ_s/dt and dζ_w/dt, both of the form A dλ/dt − c ζ; A, c_s, c_w
    (from the .ode's expressions at its parameters) against the paper's formulas typed
    here; T_a's states are XS, XW, ζ_s, ζ_w."""
    rs, rw = P["rs"], P["rw"]
    assert land.rate_states == ("Zetas", "Zetaw")
    d = {x.state: x for x in land.distortions}
    A = P["Tot_A"] * rs / ((1.0 - rs) * rw + rs)
    assert d["Zetas"].A == pytest.approx(A, rel=1e-14) and d["Zetaw"].A == pytest.approx(A)
    assert d["Zetas"].c == pytest.approx(P["phi"] * P["kws"] * (1 - rs) * rw / rs, rel=1e-14)
    assert d["Zetaw"].c == pytest.approx(P["phi"] * P["kuw"] * (1 - rw) / rw, rel=1e-14)
    assert set(land.tension_states) == {"XS", "XW", "Zetas", "Zetaw"}
    # an overridden parameter reaches them (and T_a's expression)
    other = Land2017.load({"phi": 1.0, "Tref": 60.0})
    assert {x.state: x.c for x in other.distortions}["Zetaw"] == pytest.approx(
        P["kuw"] * (1 - rw) / rw)
    y = dict(XS=0.1, XW=0.05, Zetas=-0.2, Zetaw=0.1)
    for lam in (0.8, 0.95, 1.1, 1.3):
        expect = h_of(lam) * P["Tref"] / rs * ((1 + y["Zetas"]) * y["XS"] + y["Zetaw"] * y["XW"])
        assert land.tension(np.array([lam]), y)[0] == pytest.approx(expect, rel=1e-14)
        assert other.tension(np.array([lam]), y)[0] == pytest.approx(expect / 2, rel=1e-14)


def test_the_held_kernel_leaves_the_distortions_and_advances_the_rest(land):
    states = land.initial_states(1)
    index = {k: i for i, k in enumerate(land.state_names)}
    states[index["Zetas"]][:], states[index["Zetaw"]][:] = -0.1, 0.05
    Ta = np.empty(1)
    for n in range(200):
        land.step(states, 1.0, 1.05, 0.001, n * 0.05, 0.05, Ta, hold_distortions=True)
    assert states[index["Zetas"]][0] == -0.1 and states[index["Zetaw"]][0] == 0.05
    assert states[index["XS"]][0] > 1e-4 and states[index["CaTrpn"]][0] > 0.1


def split_run(land, lam, dt_mech, t_end, dt=0.05):
    """The beat's split scheme at one node, λ(t) prescribed: per mechanics step, N EP-rate
    kernel steps with ζ held, λ of the last mechanics step held and dλ/dt its last
    difference quotient; then ζ of the new λ (Distortion.after: the exact solution at the
    constant rate over Δt_mech) and T_a of the model's expression. Returns (t, T_a) at the
    mechanics steps."""
    states = land.initial_states(1)
    index = {k: i for i, k in enumerate(land.state_names)}
    every = int(round(dt_mech / dt))
    Ta = np.empty(1)
    lam_n, rate, n = lam(0.0), 0.0, 0
    times, out = [], []
    for _ in range(int(round(t_end / dt_mech))):
        for _ in range(every):
            land.step(states, calcium(n * dt), lam_n, rate, n * dt, dt, Ta,
                      hold_distortions=True)
            n += 1
        t = n * dt
        lam_new = lam(t)
        for d in land.distortions:
            z = states[index[d.state]]
            z[:] = d.after(z, lam_new, lam_n, dt_mech)
        rate = (lam_new - lam_n) / dt_mech
        lam_n = lam_new
        times.append(t)
        out.append(land.tension(np.array([lam_new]), {k: states[i] for k, i in index.items()})[0])
    return np.array(times), np.array(out)


SHORTENING = (lambda t: 1.05 - 0.12 * math.sin(math.pi * min(max(t - 20.0, 0.0), 300.0) / 300.0)
              ** 2)
"""λ(t): held at 1.05, then shortening by 12 % and back over 20–320 ms (a twitch's fibre
strain), the rate up to 1.3e-3 /ms."""


def shortening_rate(t):
    if not 20.0 < t < 320.0:
        return 0.0
    a = math.pi * (t - 20.0) / 300.0
    return -0.12 * 2 * math.sin(a) * math.cos(a) * math.pi / 300.0


def test_the_split_scheme_converges_to_lsoda_with_the_mechanics_step(land):
    """λ(t) prescribed (SHORTENING, no solid), T_a at every 10 ms over 500 ms. The split
    scheme (split_run, EP-rate Δt = 0.05 ms) at Δt_mech = 10, 5, 2.5 ms against LSODA
    (rtol 1e-10) on the independent right-hand side with dλ/dt given: within 1.1 %, 0.6 %,
    0.35 % of the peak (measured 0.98, 0.53, 0.31 %; the EP-rate kernel's own error at
    Δt = 0.05 ms with the exact rate, 0.14 %, is the floor). Against that kernel (the same
    Δt, the exact rate: the splitting alone) the error is first order in Δt_mech (measured
    1.05, 0.54, 0.28 %: ratio 1.95 per halving; asserted 1.8-2.2). λ alone misses by more
    than 10 %: the rate matters."""
    t_eval = np.arange(1, 51) * 10.0
    ref, y = reference(500.0, SHORTENING, shortening_rate, t_eval)
    assert np.abs(y[5]).max() > 0.1                            # ζ_s did move
    exact_rate = kernel_run(land, 0.05, 500.0, SHORTENING, shortening_rate, 50)
    floor = np.abs(exact_rate - ref).max() / ref.max()
    assert floor < 2e-3
    errors, splitting = {}, {}
    for dt_mech in (10.0, 5.0, 2.5):
        t, got = split_run(land, SHORTENING, dt_mech, 500.0)
        keep = np.isin(np.round(t, 6), np.round(t_eval, 6))
        assert keep.sum() == len(t_eval)
        errors[dt_mech] = np.abs(got[keep] - ref).max() / ref.max()
        splitting[dt_mech] = np.abs(got[keep] - exact_rate).max() / ref.max()
    print(f"split scheme, max |T_a - LSODA| / peak by Δt_mech (ms): {errors}; against the "
          f"EP-rate kernel with the exact rate: {splitting}; that kernel's own {floor:.2e}")
    for dt_mech, bound in ((10.0, 1.1e-2), (5.0, 6e-3), (2.5, 3.5e-3)):
        assert errors[dt_mech] < bound, errors
    ratios = np.array([splitting[10.0] / splitting[5.0], splitting[5.0] / splitting[2.5]])
    assert np.all((ratios > 1.8) & (ratios < 2.2)), ratios    # first order: 2 per halving
    still = kernel_run(land, 0.05, 500.0, SHORTENING, lambda t: 0.0, 50)
    assert np.abs(still - ref).max() / ref.max() > 0.1


# -- the solid carrying T_a(λ(F)) ---------------------------------------------------------

MU = 3.0
XS0, XW0, DT_MECH = 0.05, 0.025, 10.0


def zeta_of(lam, lam_n, c, dt=DT_MECH):
    """ζ(λ) from ζⁿ = 0, λⁿ at the constant rate (λ − λⁿ)/Δt, written out again."""
    rs, rw = P["rs"], P["rw"]
    A = P["Tot_A"] * rs / ((1.0 - rs) * rw + rs)
    return A * (lam - lam_n) * (1.0 - math.exp(-c * dt)) / (c * dt)


def land_tension_cube(land, tension=True, n=1):
    """A unit cube of neo-Hookean (μ = 3 kPa) incompressible tissue, fibres along x, the
    three symmetry planes on rollers, the other faces free; T_a Land's of λ(F) over one
    mechanics step from rest (λⁿ = 1, ζⁿ = 0) with XS, XW held."""
    import ufl

    from mefx.geometry import Block
    from mefx.solid import ActiveStress, CardiacModel, Fixed, NeoHookean, Solid, SolverPolicy
    from mefx.solid.problem import fibre_stretch

    f0 = ufl.as_vector([1.0, 0.0, 0.0])

    def of_F(F):
        lam = fibre_stretch(F, f0)
        z = {d.state: d.after(0.0, lam, 1.0, DT_MECH) for d in land.distortions}
        return land.tension(lam, {"XS": XS0, "XW": XW0, **z}, backend="ufl")
    policy = SolverPolicy(rtol=1e-10, atol=1e-11, reference_scale=False, jacobian="full",
                          steps=4, max_cuts=12)
    return Solid(Block(1.0, 1.0, 1.0, n, n, n).domain(),
                 CardiacModel(NeoHookean(MU), ActiveStress("fibre")),
                 [Fixed("x0", (0,)), Fixed("y0", (1,)), Fixed("z0", (2,))], policy,
                 fibres=(f0,), tension=of_F if tension else None)


def test_the_solid_with_lands_tension_of_F_contracts_to_the_closed_form(land):
    """Homogeneous uniaxial contraction: σ22 = 0 gives p = μ/λ, σ11 = 0 then
    μ (λ⁻³ − 1) = T_a(λ) with T_a(λ) = h(λ) T_ref/r_s ((1 + ζ_s(λ)) XS + ζ_w(λ) XW): the
    solid's λ equals the root (brentq on the formulas typed here) to 1e-9, and the last
    Newton increment converges quadratically (each residual below 10 r²/r₀ of the one
    before, where not at round-off)."""
    from scipy.optimize import brentq

    d = {x.state: x.c for x in land.distortions}

    def balance(lam):
        T = h_of(lam) * P["Tref"] / P["rs"] * ((1 + zeta_of(lam, 1.0, d["Zetas"])) * XS0
                                               + zeta_of(lam, 1.0, d["Zetaw"]) * XW0)
        return MU * (lam ** -3 - 1.0) - T
    exact = brentq(balance, 0.7, 1.0, xtol=1e-14)
    solid = land_tension_cube(land)
    report = solid.solve(1.0)
    x = solid.deformed(np.array([[1.0, 1.0, 1.0], [1.0, 0.3, 0.6]]))
    lam = x[0, 0]
    np.testing.assert_allclose(x, [[lam, lam ** -0.5, lam ** -0.5],
                                   [lam, 0.3 * lam ** -0.5, 0.6 * lam ** -0.5]], atol=1e-9)
    assert lam == pytest.approx(exact, abs=1e-9)
    assert 0.8 < exact < 0.97                                   # it contracted, the rate resists
    last = report.residuals[-1]
    pairs = [(a, b) for a, b in zip(last, last[1:]) if b > 1e-10 * last[0]]
    assert pairs and all(b <= 10 * a * a / last[0] for a, b in pairs), last
    # the T_a it carries at the nodes: the model's value at the solution
    expect = MU * (exact ** -3 - 1.0)
    assert solid.Ta.x.array == pytest.approx(expect, rel=1e-6)
    solid.close()


def test_the_jacobian_holds_the_tensions_derivative(land):
    """At a deformed, unbalanced state the assembled Jacobian's action on a direction
    equals the central difference of the residual (1e-7 relative; measured 5e-10); a
    Jacobian that takes T_a as a field (its value at the state, no dT_a/dF) misses by more
    than 1 % (measured 89 %)."""
    import dolfinx
    import dolfinx.fem.petsc
    from petsc4py import PETSc

    rng = np.random.default_rng(4)
    solids = [land_tension_cube(land, n=2), land_tension_cube(land, tension=False, n=2)]
    state = 0.02 * rng.standard_normal(len(solids[0].state.x.array))
    direction = rng.standard_normal(len(state))
    # a smooth shortening along x on top of the noise
    Vx, ux = solids[0].W.sub(0).sub(0).collapse()
    state[ux] += -0.1 * Vx.tabulate_dof_coordinates()[:, 0]

    def residual(solid, x):
        solid.state.x.array[:] = x
        solid.state.x.scatter_forward()
        b = dolfinx.fem.petsc.assemble_vector(solid.problem.F)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        return b.array.copy()

    def jacobian_action(solid, x):
        solid.state.x.array[:] = x
        solid.state.x.scatter_forward()
        A = dolfinx.fem.petsc.assemble_matrix(solid.problem.J)
        A.assemble()
        v, out = A.createVecRight(), A.createVecLeft()
        v.array[:] = direction
        A.mult(v, out)
        return out.array.copy()
    eps = 1e-6
    a, b = solids
    fd = (residual(a, state + eps * direction) - residual(a, state - eps * direction)) / (2 * eps)
    exact = jacobian_action(a, state)
    # the same residual with T_a frozen at its nodal value: its Jacobian lacks dT_a/dF
    residual(a, state)
    b.Ta.x.array[:] = a._nodal_tension()
    frozen = jacobian_action(b, state)
    misses = [np.linalg.norm(j - fd) / np.linalg.norm(fd) for j in (exact, frozen)]
    print(f"|J d - central difference| / |central difference|: {misses[0]:.2e}; "
          f"without dT_a/dF {misses[1]:.2e}")
    assert misses[0] <= 1e-7 and misses[1] > 1e-2
    for s in solids:
        s.close()
