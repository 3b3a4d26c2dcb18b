"""The dynamic solid (inertia, viscosity, spring + damper; generalised α, mefx.solid.dynamics)
against closed forms and independent integrators, on blocks of a few cells:

- without density the midpoint state is the quasi-static solution at the midpoint's load
  and T_a, and the dynamic solution tends to it linearly in ρ;
- a stiff block of length L on a soft spring α on one face oscillates along the normal with
  the period 2π √(ρL/α) (the mass ρLA on the stiffness αA), the measured period converging
  at second order in Δt, and step by step as the scalar generalised-α recursion of
  m ẍ + c ẋ + k x = 0 written here from the scheme's relations;
- with a damper β it decays at δ = β/(2ρL) and swings at ω_d = √(α/(ρL) − δ²);
- a homogeneous uniaxial strain held by a spring relaxes through the viscous stress η Ė
  as the ODE η λ² λ̇ = −(λ S_el(λ) + α L (λ − 1)) that scipy's solve_ivp integrates;
- a checkpoint of the dynamic state resumes to the uninterrupted run bit for bit.
"""

import numpy as np
import pytest
from mpi4py import MPI
from scipy.integrate import solve_ivp

from mefx.geometry import Block
from mefx.loading import TimeLaw
from mefx.solid import (ActiveStress, CardiacModel, Displacement, Dynamics, Fixed,
                        Incompressible, NeoHookean, Penalty, Pressure, Solid, SolverPolicy, Spring,
                        density_in)

from conftest import script_on_ranks

ALPHA_M, ALPHA_F = 0.2, 0.4
RHO, L, ALPHA = 1.0, 1.0, 1.0                 # ω0 = √(α/(ρL)) = 1, T = 2π
#: A block stiff against its spring: its first elastic frequency is ~2400 ω0.
STIFF = CardiacModel(NeoHookean(1e6), active=None, volumetric=Penalty(1e6))
POLICY = SolverPolicy(rtol=1e-10, atol=1e-9, reference_scale=False)
V0 = 0.01                                     # initial velocity along x


def uniform(*c):
    return lambda x: np.vstack([np.full(x.shape[1], ci) for ci in c])


def mean_ux(solid) -> float:
    return float(solid.displacement().x.array.reshape(-1, 3)[:, 0].mean())


def oscillate(steps_per_period: int, periods: float, normal_only=True, damping=0.0,
              density=RHO, model=STIFF):
    """(t, x): the block's mean u_x at each step's end, from u = 0 with v = V0 e_x and the
    consistent a = −β V0/(ρL) e_x (m a = −βA v − αA u)."""
    solid = Solid(Block(L, 1.0, 1.0, 1, 1, 1).domain(), model,
                  [Spring("x0", ALPHA, normal_only=normal_only, damping=damping)], POLICY,
                  dynamics=Dynamics(density, alpha_m=ALPHA_M, alpha_f=ALPHA_F))
    solid.set_motion(velocity=uniform(V0, 0.0, 0.0),
                     acceleration=uniform(-damping * V0 / (density * L), 0.0, 0.0))
    dt = 2 * np.pi / steps_per_period
    n = int(round(periods * steps_per_period))
    x = [0.0]
    for _ in range(n):
        solid.step(dt)
        x.append(mean_ux(solid))
    solid.close()
    return dt * np.arange(n + 1), np.array(x)


def scalar_generalised_alpha(m, c, k, x0, v0, a0, dt, n):
    """x_n of m ẍ + c ẋ + k x = 0 by generalised α (Chung & Hulbert 1993), the inertia at
    n+1−α_m and the rest at n+1−α_f; linear, so each step is one division."""
    b, g = (1 - ALPHA_M + ALPHA_F) ** 2 / 4, 0.5 - ALPHA_M + ALPHA_F
    x, v, a, out = x0, v0, a0, [x0]
    for _ in range(n):
        # x1 = x + dt v + dt² ((½ − b) a + b a1), v1 = v + dt ((1 − g) a + g a1): a1 unknown
        xp, vp = x + dt * v + dt ** 2 * (0.5 - b) * a, v + dt * (1 - g) * a
        lhs = m * (1 - ALPHA_M) + c * (1 - ALPHA_F) * g * dt + k * (1 - ALPHA_F) * b * dt ** 2
        rhs = -(m * ALPHA_M * a + c * ((1 - ALPHA_F) * vp + ALPHA_F * v)
                + k * ((1 - ALPHA_F) * xp + ALPHA_F * x))
        a1 = rhs / lhs
        x, v, a = xp + b * dt ** 2 * a1, vp + g * dt * a1, a1
        out.append(x)
    return np.array(out)


def crossings(t, x, upward_only=False):
    """Times where x changes sign, linearly interpolated (error O(Δt³) at a sine's zero)."""
    up, down = (x[:-1] < 0) & (x[1:] >= 0), (x[:-1] > 0) & (x[1:] <= 0)
    k = np.nonzero(up if upward_only else up | down)[0]
    return t[k] - x[k] * (t[k + 1] - t[k]) / (x[k + 1] - x[k])


@pytest.mark.parametrize("normal_only", [True, False], ids=["normal", "full"])
def test_a_stiff_block_on_a_spring_oscillates_with_the_period_of_its_mass_on_the_spring(
        normal_only):
    """Period 2π √(ρL/α) = 2π (the mass ρLA on the spring αA, A = 1): the period measured
    from the upward zero crossings at 20, 40, 80 steps a period departs from it by
    ~1e-2, 2.4e-3, 6e-4 (second order: each halving of Δt divides it by 4 ± 0.4),
    below 1e-3 at 80; at 40 steps the trajectory is the scalar scheme's to 3e-6 of the
    amplitude (9e-7 measured: the block's own elasticity, ∝ 1/μ, is what is left)."""
    T = 2 * np.pi * np.sqrt(RHO * L / ALPHA)
    errors = []
    for n in (20, 40, 80):
        t, x = oscillate(n, 2.0, normal_only)
        up = crossings(t, x, upward_only=True)
        errors.append(abs(up[0] - T) / T)
        print(f"{n} steps a period: period {up[0]:.8f} (2π√(ρL/α) = {T:.8f}), "
              f"relative error {errors[-1]:.3e}")
        if n == 40:
            want = scalar_generalised_alpha(RHO * L, 0.0, ALPHA, 0.0, V0, 0.0, t[1], len(t) - 1)
            gap = np.abs(x - want).max() / V0
            print(f"  against the scalar generalised-α recursion: {gap:.2e} of the amplitude")
            assert gap < 3e-6
    assert errors[-1] < 1e-3
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    print("error ratios", ratios)
    assert np.all((ratios > 3.6) & (ratios < 4.4)), ratios


def test_an_incompressible_block_oscillates_as_the_scalar_scheme():
    """Taylor–Hood (u, p): the velocity and acceleration live on the displacement part; the
    rigid oscillation at 40 steps a period is the scalar scheme's to 3e-6 of V0."""
    model = CardiacModel(NeoHookean(1e6), active=None, volumetric=Incompressible())
    t, x = oscillate(40, 1.0, normal_only=False, model=model)
    want = scalar_generalised_alpha(RHO * L, 0.0, ALPHA, 0.0, V0, 0.0, t[1], len(t) - 1)
    gap = np.abs(x - want).max() / V0
    print(f"against the scalar generalised-α recursion: {gap:.2e} of V0")
    assert gap < 3e-6


def test_a_damped_block_decays_at_the_dampers_rate_with_the_damped_frequency():
    """With the damper β (normal-only, as on the epicardium): m ẍ + βA ẋ + αA x = 0, so
    x = V0/ω_d e^(−δt) sin ω_d t with δ = β/(2ρL) = 0.1, ω_d = √(α/(ρL) − δ²). Over three
    periods at 80 steps a period the zero crossings are π/ω_d apart (1e-3; 5.9e-4
    measured), the peaks decay at δ (1 %; 0.2 %), the trajectory is the closed form's to
    5e-3 of V0/ω_d (2.2e-3) and the scalar scheme's to 1e-6 of V0 (3e-7)."""
    beta = 0.2
    delta = beta / (2 * RHO * L)
    omega_d = np.sqrt(ALPHA / (RHO * L) - delta ** 2)
    t, x = oscillate(80, 3.0, normal_only=True, damping=beta)
    half = np.diff(crossings(t, x)).mean()
    peaks_t, peaks_x = [], []
    for k in range(1, len(x) - 1):                 # parabolic interpolation of each maximum
        if x[k] > x[k - 1] and x[k] >= x[k + 1]:
            c2 = 0.5 * (x[k + 1] - 2 * x[k] + x[k - 1])
            c1 = 0.5 * (x[k + 1] - x[k - 1])
            s = -c1 / (2 * c2)
            peaks_t.append(t[k] + s * (t[1] - t[0]))
            peaks_x.append(x[k] + c1 * s + c2 * s ** 2)
    rate = -np.polyfit(peaks_t, np.log(peaks_x), 1)[0]
    closed = V0 / omega_d * np.exp(-delta * t) * np.sin(omega_d * t)
    gap = np.abs(x - closed).max() / (V0 / omega_d)
    print(f"half period {half:.6f} (π/ω_d = {np.pi / omega_d:.6f}); decay rate {rate:.6f} "
          f"(β/(2ρL) = {delta:.6f}) from {len(peaks_t)} peaks; trajectory within {gap:.2e}")
    assert len(peaks_t) == 3
    assert abs(half * omega_d / np.pi - 1) < 1e-3
    assert abs(rate / delta - 1) < 1e-2
    assert gap < 5e-3
    want = scalar_generalised_alpha(RHO * L, beta, ALPHA, 0.0, V0, -beta * V0 / (RHO * L),
                                    t[1], len(t) - 1)
    scheme = np.abs(x - want).max() / V0
    print(f"against the scalar generalised-α recursion: {scheme:.2e} of V0")
    assert scheme < 1e-6


# -- viscosity: a homogeneous uniaxial strain relaxing on a spring ---------------------------

MU, KAPPA, K_END, ETA, STRETCH0 = 1.0, 10.0, 2.0, 1.0, 1.2


def s_elastic(lam):
    """S_xx of the isochoric neo-Hookean μ/2 (tr C̄ − 3) + κ/2 (J − 1)² at F = diag(λ, 1, 1)
    (J = λ, C = diag(λ², 1, 1)): μ J^(−2/3) (1 − tr C / (3 λ²)) + κ (J − 1) J / λ²."""
    return MU * lam ** (-2 / 3) * (1 - (lam ** 2 + 2) / (3 * lam ** 2)) + KAPPA * (lam - 1) / lam


def rate(lam):
    """λ̇ of η λ² λ̇ = −(λ S_el(λ) + α L (λ − 1)): P_xx = λ (S_el + η Ė_xx), Ė_xx = λ λ̇, met
    by the spring's −α u_x(L) = −α L (λ − 1) on x = L."""
    return -(lam * s_elastic(lam) + K_END * L * (lam - 1)) / (ETA * lam ** 2)


def relax(dt, t_end, viscosity=ETA):
    """λ(t_n) = 1 + u_x(L)/L of the block held in uniaxial strain (normal components fixed
    on x = 0 and the lateral faces, a normal spring on x = L), no inertia, from λ0 = 1.2
    with the consistent λ̇0 = rate(λ0) and λ̈0 = rate'(λ0) rate(λ0)."""
    model = CardiacModel(NeoHookean(MU), active=None, volumetric=Penalty(KAPPA))
    bcs = [Fixed("x0", (0,)), Fixed("y0", (1,)), Fixed("y1", (1,)), Fixed("z0", (2,)),
           Fixed("z1", (2,)), Spring("x1", K_END, normal_only=True)]
    solid = Solid(Block(L, 1.0, 1.0, 1, 1, 1).domain(), model, bcs,
                  SolverPolicy(rtol=1e-11, atol=1e-13, reference_scale=False),
                  dynamics=Dynamics(0.0, viscosity=viscosity))
    h = 1e-6
    v0 = rate(STRETCH0)
    a0 = (rate(STRETCH0 + h) - rate(STRETCH0 - h)) / (2 * h) * v0
    solid.state.interpolate(lambda x: np.vstack([(STRETCH0 - 1) * x[0], 0 * x[0], 0 * x[0]]))
    solid.set_motion(velocity=lambda x: np.vstack([v0 * x[0], 0 * x[0], 0 * x[0]]),
                     acceleration=lambda x: np.vstack([a0 * x[0], 0 * x[0], 0 * x[0]]))
    n = int(round(t_end / dt))
    lam = [STRETCH0]
    for _ in range(n):
        solid.step(dt)
        lam.append(1 + solid.deformed([[L, 0.5, 0.5]])[0, 0] - L)
    solid.close()
    return dt * np.arange(n + 1), np.array(lam)


def test_a_viscous_block_relaxes_on_its_spring_as_the_uniaxial_ode():
    """The viscous stress η Ė on a homogeneous uniaxial strain (20 % at first, η = 1,
    relaxation time ~0.08): λ(t) over 0.3 against solve_ivp of the ODE (rtol 1e-12) to
    3e-5 at Δt = 0.005 (1.6e-5 measured), the error falling by 4 ± 0.6 when Δt halves
    (second order)."""
    errors = []
    for dt in (0.01, 0.005):
        t, lam = relax(dt, 0.3)
        ode = solve_ivp(lambda _t, y: [rate(y[0])], (0.0, t[-1]), [STRETCH0], method="DOP853",
                        t_eval=t, rtol=1e-12, atol=1e-14)
        errors.append(np.abs(lam - ode.y[0]).max())
        print(f"dt {dt}: λ(0.3) {lam[-1]:.10f}, the ODE's {ode.y[0][-1]:.10f}; "
              f"max |Δλ| {errors[-1]:.3e} (λ falls {STRETCH0 - lam[-1]:.4f})")
    assert errors[-1] < 3e-5
    assert 3.4 < errors[0] / errors[1] < 4.6, errors


# -- the limit of no inertia -----------------------------------------------------------------

LAW = TimeLaw("sin2", t2=0.0, period=4.0)


def loaded_block(dynamics=None) -> Solid:
    """A soft penalty block on an all-component spring on x = 0, a follower pull on x = 1
    by LAW, and a fibre tension T_a along x (strains ~20 %)."""
    model = CardiacModel(NeoHookean(1.0), active=ActiveStress("fibre"), volumetric=Penalty(5.0))
    return Solid(Block(1.0, 1.0, 1.0, 1, 1, 1).domain(), model,
                 [Spring("x0", 2.0), Pressure("x1", -0.5, LAW)],
                 SolverPolicy(rtol=1e-11, atol=1e-13, reference_scale=False),
                 fibres=(1.0, 0.0, 0.0), dynamics=dynamics)


def tension(t):
    return 0.3 * np.sin(0.5 * t) ** 2


def test_without_density_the_midpoint_state_is_the_quasi_static_solution():
    """ρ = 0, η = 0: the step's residual is the quasi-static one at u_{n+1−α_f} = 0.6 u_{n+1}
    + 0.4 u_n, the load factor and T_a interpolated the same way, so that state is the
    quasi-static solid's at that load and T_a (1e-9); with ρ = 1e-4, 1e-6 the dynamic
    solution departs from the ρ = 0 one in proportion to ρ (×100 ± 5 %)."""
    dt, steps = 0.25, 6
    qs = loaded_block()
    runs = {}
    for rho in (0.0, 1e-4, 1e-6):
        solid = loaded_block(Dynamics(rho))
        states, prev = [], solid.displacement().x.array.copy()
        for n in range(1, steps + 1):
            t = n * dt
            solid.Ta.x.array[:] = tension(t)
            solid.step(dt, t=t)
            u = solid.displacement().x.array.copy()
            if rho == 0.0:
                mid = (1 - 0.4) * LAW.factor(t) + 0.4 * LAW.factor(t - dt)
                qs.Ta.x.array[:] = (1 - 0.4) * tension(t) + 0.4 * tension(t - dt)
                qs.solve(mid)
                gap = np.abs(0.6 * u + 0.4 * prev - qs.displacement().x.array).max()
                assert gap < 1e-9, (n, gap)
            states.append(u)
            prev = u
        runs[rho] = np.array(states)
        solid.close()
    assert np.abs(runs[0.0]).max() > 0.1
    d4, d6 = (np.abs(runs[r] - runs[0.0]).max() for r in (1e-4, 1e-6))
    print(f"max |u_ρ − u_0|: {d4:.3e} at ρ = 1e-4, {d6:.3e} at ρ = 1e-6")
    assert 98 < d4 / d6 < 102


def test_a_prescribed_displacement_is_met_at_the_end_of_the_step():
    """A Displacement's time law is read at t_{n+1} (not at the midpoint like the loads);
    the end-of-step factors given as ``factors`` step the same as the law at ``t``."""
    law = TimeLaw("sin2", t2=0.0, period=2.0)
    bcs = [Fixed("x0"), Displacement("x1", (0.01, None, None), law)]
    domain = Block(1.0, 1.0, 1.0, 1, 1, 1).domain()
    solid, given = (Solid(domain, STIFF, bcs, POLICY, dynamics=Dynamics(1.0)) for _ in range(2))
    for t in (0.1, 0.2):
        solid.step(0.1, t=t)
        given.step(0.1, factors=[law.factor(t)])
        np.testing.assert_allclose(solid.deformed([[1.0, 0.5, 0.5]])[0, 0] - 1.0,
                                   0.01 * law.factor(t), rtol=1e-12)
        np.testing.assert_array_equal(given.state.x.array, solid.state.x.array)
    np.testing.assert_allclose(solid.end_factors, [law.factor(0.2)])
    solid.close()
    given.close()


# -- checkpoints -----------------------------------------------------------------------------

def test_a_dynamic_solid_resumed_from_a_checkpoint_goes_on_bit_for_bit(tmp_path):
    """Inertia, viscosity and a damped spring on a pressed block: three steps, a checkpoint
    written and read back through mefx.io.checkpoint into a fresh solid, three more steps:
    state, velocity and acceleration equal the uninterrupted run's exactly."""
    from mefx.io.checkpoint import StateReader, write_state

    def block():
        model = CardiacModel(NeoHookean(1.0), active=ActiveStress("fibre"),
                             volumetric=Penalty(5.0))
        return Solid(Block(1.0, 1.0, 1.0, 1, 1, 1).domain(), model,
                     [Spring("x0", 2.0, damping=0.5), Pressure("x1", -0.5, LAW)],
                     SolverPolicy(rtol=1e-10, atol=1e-12, reference_scale=False),
                     fibres=(1.0, 0.0, 0.0), dynamics=Dynamics(1.0, viscosity=0.2))

    def steps(solid, ns):
        for n in ns:
            solid.Ta.x.array[:] = tension(n * 0.25)
            solid.step(0.25, t=n * 0.25)

    whole = block()
    steps(whole, range(1, 4))
    write_state(tmp_path / "c", whole.checkpoint_state(), MPI.COMM_WORLD, {})
    steps(whole, range(4, 7))
    resumed = block()
    resumed.restore_state(StateReader(tmp_path / "c", MPI.COMM_WORLD).fill(
        "", resumed.checkpoint_state()))
    steps(resumed, range(4, 7))
    assert np.abs(whole.velocity.x.array).max() > 1e-3
    for f in ("state", "velocity", "acceleration", "u_prev"):
        np.testing.assert_array_equal(getattr(resumed, f).x.array, getattr(whole, f).x.array)
    np.testing.assert_array_equal(resumed.end_factors, whole.end_factors)


PRESSED_BLOCK = """
import sys
from pathlib import Path
import numpy as np
from mpi4py import MPI
from mefx.geometry import Block
from mefx.loading import TimeLaw
from mefx.solid import (ActiveStress, CardiacModel, Dynamics, NeoHookean, Penalty, Pressure,
                        Solid, SolverPolicy, Spring)
model = CardiacModel(NeoHookean(1.0), active=ActiveStress("fibre"), volumetric=Penalty(5.0))
solid = Solid(Block(1.0, 1.0, 1.0, 2, 2, 2).domain(), model,
              [Spring("x0", 2.0, damping=0.5), Spring("y0", 1.0, normal_only=True, damping=0.3),
               Pressure("x1", -0.5, TimeLaw("sin2", t2=0.0, period=4.0))],
              SolverPolicy(rtol=1e-11, atol=1e-13, reference_scale=False),
              fibres=(1.0, 0.0, 0.0), dynamics=Dynamics(1.0, viscosity=0.2))
points = np.array([[1.0, 0.5, 0.5], [1.0, 1.0, 1.0], [0.5, 0.0, 0.25], [0.0, 0.7, 0.3]])
moved = []
for n in range(1, 5):
    solid.Ta.x.array[:] = 0.3 * np.sin(0.5 * n * 0.25) ** 2
    solid.step(0.25, t=n * 0.25)
    moved.append(solid.deformed(points) - points)
if MPI.COMM_WORLD.rank == 0:
    np.save(Path(sys.argv[1]) / f"moved-{MPI.COMM_WORLD.size}.npy", np.array(moved))
"""


@pytest.mark.mpi
def test_a_dynamic_solid_on_two_ranks_moves_as_on_one(tmp_path):
    """Inertia, viscosity, a full and a normal damped spring, a follower pull and T_a on a
    2 × 2 × 2 block: four steps on 1 and on 2 ranks move four points the same (1e-10)."""
    for ranks in (1, 2):
        script_on_ranks(PRESSED_BLOCK, tmp_path, ranks)
    one, two = (np.load(tmp_path / f"moved-{n}.npy") for n in (1, 2))
    print(f"max |u_1 − u_2| = {np.abs(one - two).max():.2e} of max |u| {np.abs(one).max():.3f}")
    assert np.abs(one).max() > 0.03
    np.testing.assert_allclose(two, one, rtol=0, atol=1e-10)


# -- inputs ----------------------------------------------------------------------------------

def test_the_dynamic_inputs_are_checked_with_errors_naming_the_field():
    with pytest.raises(ValueError, match=r"Dynamics\.density must be >= 0"):
        Dynamics(-1.0)
    with pytest.raises(ValueError, match=r"Dynamics\.viscosity must be >= 0"):
        Dynamics(1.0, viscosity=float("nan"))
    with pytest.raises(ValueError, match=r"Dynamics\.alpha_f must be in \[alpha_m, 1/2\]"):
        Dynamics(1.0, alpha_m=0.45, alpha_f=0.4)
    with pytest.raises(ValueError, match=r"Spring\.damping must be >= 0"):
        Spring("x0", 1.0, damping=-1.0)
    domain = Block(1.0, 1.0, 1.0, 1, 1, 1).domain()
    with pytest.raises(ValueError, match="the damper of the spring on 'x0' needs a dynamic"):
        Solid(domain, STIFF, [Spring("x0", 1.0, damping=1.0)])
    with pytest.raises(ValueError, match="Solid.dynamics must be a Dynamics"):
        Solid(domain, STIFF, [Spring("x0", 1.0)], dynamics=1.0)
    solid = Solid(domain, STIFF, [Spring("x0", 1.0)])
    with pytest.raises(ValueError, match="Solid.step needs dynamics"):
        solid.step(0.1)
    solid.close()
    solid = Solid(domain, STIFF, [Spring("x0", 1.0)], dynamics=Dynamics(1.0))
    with pytest.raises(ValueError, match=r"Solid\.step\.dt must be > 0"):
        solid.step(0.0)
    solid.close()
    beta = Dynamics(1.0)
    assert (beta.beta, beta.gamma) == pytest.approx((0.36, 0.7))


def test_density_in_the_solids_units():
    """1000 kg/m³ = 1000 Pa s²/m²: in Pa, cm, s 1000 × 0.01² = 0.1; in kPa, cm, ms
    1000 × 0.01² / (1e3 × 1e-6) = 100."""
    assert density_in(1000.0) == pytest.approx(0.1, rel=1e-15)
    assert density_in(1000.0, 0.01, 1e3, 1e-3) == pytest.approx(100.0, rel=1e-15)
