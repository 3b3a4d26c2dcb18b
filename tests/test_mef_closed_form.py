"""The terms that make the paper what it is, against closed forms (SPEC §3, §4).

Under the ``uniaxial`` loading (left edge x-fixed, bottom y-fixed, right edge moved by
(λ − 1) L, top free) the plane-strain incompressible solid is homogeneous:
F = diag(λ, 1/λ), J = 1, σ = diag(σ11, 0) with σ11 = 2(c1 + c2)(λ² − λ⁻²), and the total
second Piola–Kirchhoff stress is S = F⁻¹ σ F⁻ᵀ = diag(σ11/λ², 0) whatever the hydrostatic
active tension (it only shifts the pressure). So the reference diffusion tensor is a
constant, written here by hand from SPEC §3 alone:

    exact:  D = J D0 C⁻¹ + D1 S + (D2/J) S C S  →  D11 = (D0 + D1 σ11 + D2 σ11²)/λ²
    paper:  D = D0 C⁻¹ + (D1/J) S + (D2/J²) S²   →  D11 = (D0 + D1 σ11)/λ² + D2 σ11²/λ⁴
    both:   D22 = D0 λ², D12 = 0

(at J = 1 the pull-backs differ only in the D2 term). A planar wave along x on the
stretched slab is then the same discrete problem as on the unloaded slab with that
constant tensor, so the reference-frame CVs agree to round-off, and x = λX makes the
physical CV exactly λ times the reference one.
"""

import numpy as np
import pytest
import ufl
from scipy.optimize import brentq

from mefx import runner, scenario
from mefx.coupling import ElectroSetup, Simulation
from mefx.diffusion import StressAssistedDiffusion
from mefx.feedback import MechanicsSetup
from mefx.geometry import Slab
from mefx.ionic import FentonKarma
from mefx.loading import Loading, Traction, preset
from mefx.solid import ActiveStress, CardiacModel, MooneyRivlin, Solid, SolverPolicy
from mefx.solid.slab import slab_solid
from mefx.mef import StretchActivatedCurrent

C1, C2, D0 = 6.0, 2.0, 1e-3
LAM = 1.2                                   # the uniaxial preset: right edge at +0.2 L
SIGMA11 = 2 * (C1 + C2) * (LAM ** 2 - LAM ** -2)
L, N = 3.1, 50                              # h = 0.062 cm, the paper's
H = L / N


def closed_form_D(d1: float, d2: float, pullback: str) -> np.ndarray:
    S11 = SIGMA11 / LAM ** 2
    if pullback == "exact":
        d11 = D0 / LAM ** 2 + d1 * S11 + d2 * S11 * LAM ** 2 * S11
    else:
        d11 = D0 / LAM ** 2 + d1 * S11 + d2 * S11 ** 2
    return np.array([[d11, 0.0], [0.0, D0 * LAM ** 2]])


def strip(**sections) -> scenario.Scenario:
    """A strip two cells high: a planar wave does not depend on y."""
    return scenario.from_dict({
        "mesh": {"length": L, "height": 2 * H, "n": N, "ny": 2},
        "time": {"dt": 0.1, "duration": 200.0},
        "stimulus": [{"region": "strip", "cells": 3}], "output": {"fields": False}, **sections})


class FirstState:
    """Observer: what the EP receives from the solid at t = 0 (D per cell, λ per node) and
    the last displacement component (u_z on a 3D slab)."""

    def start(self, sim):
        d = sim.mesh.geometry.dim
        self.D = sim.feedback.D.x.array.reshape(-1, d, d).copy()
        self.lam = sim.lam.x.array.copy()
        self.u_last = sim.feedback.displacement().x.array.reshape(-1, d)[:, -1].copy()

    def after_step(self, sim):
        pass

    def finish(self, sim):
        return {}


SAD_CASES = {                    # D1 only, D2 only, both; each under both pull-backs
    "D1-exact": (-3e-5, 0.0, "exact"), "D1-paper": (-3e-5, 0.0, "paper"),
    "D2-exact": (0.0, 1e-5, "exact"), "D2-paper": (0.0, 1e-5, "paper"),
    "both-exact": (-3e-5, 1e-5, "exact"), "both-paper": (-3e-5, 1e-5, "paper"),
}


@pytest.mark.parametrize("name", list(SAD_CASES))
def test_stress_assisted_diffusion_is_the_closed_form_tensor(name):
    """D cell by cell equals the hand-written tensor, and the wave it carries is the one
    the unloaded slab carries with that tensor: measured differences 1e-13 relative
    (4e-11 for D1 only, where D11 is small), so 1e-8 (the CG tolerance is 1e-10)."""
    d1, d2, pullback = SAD_CASES[name]
    expected = closed_form_D(d1, d2, pullback)
    seen = FirstState()
    loaded = runner.run(strip(mechanics={"loading": "uniaxial"},
                              mef={"d1": d1, "d2": d2, "pullback": pullback, "gs": 0.0}),
                        None, show_progress=False, stop_when_cv_measured=True,
                        extra_observers=[seen])
    np.testing.assert_allclose(seen.D, np.broadcast_to(expected, seen.D.shape),
                               rtol=0, atol=1e-9 * expected.max())
    np.testing.assert_allclose(seen.lam, LAM, rtol=0, atol=1e-9)
    plain = runner.run(strip(diffusion={"tensor": expected.tolist()}), None,
                       show_progress=False, stop_when_cv_measured=True)
    ref, phys, unloaded = (loaded["cv_reference_m_per_s"], loaded["cv_m_per_s"],
                           plain["cv_m_per_s"])
    print(f"{name}: D11 = {expected[0, 0]:.6e}, reference CV {ref:.10f}, unloaded with D "
          f"{unloaded:.10f} m/s (rel {ref / unloaded - 1:.1e}), physical/reference {phys / ref:.12f}")
    assert ref == pytest.approx(unloaded, rel=1e-8, abs=0)
    assert phys == pytest.approx(LAM * ref, rel=1e-9, abs=0)


class WorstD:
    """Observer: the largest deviation of D from a constant tensor over a run."""

    def __init__(self, expected):
        self.expected, self.error = expected, 0.0

    def start(self, sim):
        pass

    def after_step(self, sim):
        D = sim.feedback.D.x.array.reshape(-1, 2, 2)
        self.error = max(self.error, float(np.abs(D - self.expected).max()))

    def finish(self, sim):
        return {}


def test_the_literal_scheme_converges_to_the_closed_form_with_the_newton_tolerance():
    """The paper's scheme solves the solid every step as T_a moves. A re-solve stops (or
    is skipped) once ‖R‖ ≤ rtol ‖R_ref‖, so the pressure lags T_a by up to that tolerance
    and the total S, and D with it, carries an error of that order: measured max |ΔD|/|D|
    2.8e-5, 2.9e-7, 3.0e-9 and CV −1.5e-4, −4.3e-6, −3.2e-8 at rtol 1e-6, 1e-8, 1e-10. So:
    the error falls with rtol (at least 1e3 over four decades) and at 1e-10 the wave is
    the closed-form one within 1e-7. (The load-path scheme has none of it: T_a does not
    enter its S.)"""
    d1, d2, pullback = SAD_CASES["both-paper"]
    expected = closed_form_D(d1, d2, pullback)
    plain = runner.run(strip(diffusion={"tensor": expected.tolist()}), None,
                       show_progress=False, stop_when_cv_measured=True)["cv_m_per_s"]
    errors, cvs = [], []
    for rtol in (1e-6, 1e-10):
        worst = WorstD(expected)
        loaded = runner.run(strip(mechanics={"loading": "uniaxial", "scheme": "literal", "rtol": rtol},
                                  mef={"d1": d1, "d2": d2, "pullback": pullback, "gs": 0.0}),
                            None, show_progress=False, stop_when_cv_measured=True,
                            extra_observers=[worst])
        assert loaded["mechanics"]["scheme"] == "literal"
        errors.append(worst.error / expected.max())
        cvs.append(loaded["cv_reference_m_per_s"] / plain - 1)
    print(f"literal scheme: max |ΔD|/|D| {errors}, CV rel. error {cvs} at rtol 1e-6, 1e-10")
    assert errors[1] < 1e-3 * errors[0] and errors[1] < 1e-7
    assert abs(cvs[1]) < 1e-7 and abs(cvs[1]) < 1e-2 * abs(cvs[0])


def sac_rest(gs: float, lam: float, m: FentonKarma = FentonKarma()) -> float:
    """The resting potential with I_sac, from SPEC §2–3 alone: at rest u < u_c (p = 0),
    v = w = 1, so 0 = −I_so − I_si + I_sac, i.e.
    u/τ_o − (1 + tanh(k (u − u_c^si)))/(2 τ_si) = G_s (λ − 1)(u_sac − u)."""
    def balance(u):
        i_ion = u / m.tau_o - (1 + np.tanh(m.k * (u - m.u_c_si))) / (2 * m.tau_si)
        return -i_ion + gs * max(lam - 1, 0.0) * (0.4 - u)
    u = brentq(balance, 0.0, m.u_c, xtol=1e-15)
    assert u < m.u_c
    return u


@pytest.mark.parametrize("scheme", ["literal", "load-path"])
@pytest.mark.parametrize("gs", [0.05, 0.125])
def test_stretch_activated_current_settles_the_stretched_slab_at_its_closed_form_rest(gs, scheme):
    """λ fed to I_sac is √C11 = λ at every node, and unstimulated tissue relaxes (rate
    ≳ 1/τ_o) to the resting potential of the SAC balance: after 250 ms to round-off."""
    slab = Slab.square(1.0, 4)
    ms = MechanicsSetup(preset("uniaxial"), sac=StretchActivatedCurrent(gs), scheme=scheme)
    sim = Simulation(ElectroSetup(geometry=slab, mechanics=ms))
    np.testing.assert_allclose(sim.lam.x.array, LAM, rtol=0, atol=1e-9)
    summary = sim.run(250.0)
    assert "stopped" not in summary
    expected = sac_rest(gs, LAM)
    print(f"G_s = {gs}, {scheme}: u = {sim.u.x.array.mean():.12f}, SAC balance {expected:.12f}")
    np.testing.assert_allclose(sim.lam.x.array, LAM, rtol=0, atol=1e-9)
    np.testing.assert_allclose(sim.u.x.array, expected, rtol=0, atol=1e-10)
    np.testing.assert_allclose(sim.states["v"].x.array, 1.0, atol=1e-12)
    sim.close()


def unit_square(loading, model: CardiacModel, n: int = 4) -> Solid:
    """Newton to 1e-11: a traction-driven state is only as exact as the solve (at the
    default 1e-6 the displacement is off by ~5e-8 relative)."""
    return slab_solid(Slab.square(1.0, n), loading, model, SolverPolicy(rtol=1e-11))


@pytest.mark.parametrize("trace", ["plane-strain", "2d"])
@pytest.mark.parametrize("t0,ta", [(0.0, 3.0), (5.0, 2.0), (5.0, -1.5)])
def test_fibre_active_stress_matches_the_closed_form_homogeneous_state(t0, ta, trace):
    """S_a = T_a a0⊗a0 on a slab pulled by a nominal traction t0 (left x-fixed, bottom
    y-fixed, top free): homogeneous F = diag(λ, 1/λ) with
    P11 = 2(c1 + c2)(λ − λ⁻³) + T_a λ = t0 (plane strain; 2 c1 for the 2d trace).
    With t0 = 0 and T_a > 0 the free slab shortens along the fibre."""
    load = Loading("pull", ("left.x", "bottom.y"), (), (Traction("right"),), t0)
    m = unit_square(load, CardiacModel(MooneyRivlin(C1, C2, trace), ActiveStress("fibre")))
    m.Ta.x.array[:] = ta
    m.solve(1.0)
    mu = C1 + C2 if trace == "plane-strain" else C1
    lam = brentq(lambda x: 2 * mu * (x - x ** -3) + ta * x - t0, 0.5, 2.0, xtol=1e-15)
    point = (0.37, 0.61)
    phi = m.evaluate(ufl.split(m.state)[0], point)
    print(f"t0 = {t0}, T_a = {ta}, {trace}: λ = {1 + phi[0] / point[0]:.12f}, closed form {lam:.12f}")
    np.testing.assert_allclose(phi, [(lam - 1) * point[0], (1 / lam - 1) * point[1]], rtol=1e-8)
    sigma = m.cauchy_at(point)
    assert sigma[0, 0] == pytest.approx(t0 * lam, rel=1e-8, abs=1e-8)
    assert abs(sigma[1, 1]) < 1e-8 and abs(sigma[0, 1]) < 1e-8
    if t0 == 0.0:
        assert lam < 1.0
    m.close()


def test_hydrostatic_active_tension_shifts_pressure_by_a_nonuniform_field_exactly():
    """T_a J C⁻¹ is a Cauchy T_a I: on the inhomogeneous cv-static state, with T_a varying
    in space, the displacement stays and p rises by T_a node by node (p and T_a are both
    P1, so p + T_a is in the pressure space). Both solved to 1e-11, so the comparison
    is of the equations, not of two Newton stops."""
    slab = Slab.square(1.0, 8)
    tight = SolverPolicy(rtol=1e-11)
    passive = slab_solid(slab, preset("cv-static"), policy=tight)
    passive.solve(1.0)
    active = slab_solid(slab, preset("cv-static"), policy=tight)
    active.Ta.interpolate(lambda x: 2.0 + 3.0 * np.sin(3 * x[0]) * x[1])
    active.solve(1.0)
    np.testing.assert_allclose(active.displacement().x.array, passive.displacement().x.array,
                               rtol=0, atol=1e-10)
    shift = active.pressure()
    shift.x.array[:] -= passive.pressure().x.array
    ta_on_p = active.pressure()
    ta_on_p.interpolate(active.Ta)
    np.testing.assert_allclose(shift.x.array, ta_on_p.x.array, rtol=0, atol=1e-9)
    assert np.ptp(ta_on_p.x.array) > 1.0
    passive.close()
    active.close()


def test_load_path_with_a_moving_active_term_is_refused_naming_the_field():
    with pytest.raises(ValueError, match="load-path scheme needs the hydrostatic active term"):
        MechanicsSetup(preset("cv-static"), model=CardiacModel(active=ActiveStress("Cinv")),
                       scheme="load-path")
    for active in ("Cinv", "fibre"):
        with pytest.raises(scenario.ScenarioError, match=r"mechanics\.scheme: the load-path scheme "
                           r"needs .*" + active + ".*use scheme = literal or auto"):
            scenario.from_dict({"mechanics": {"active": active, "scheme": "load-path"}})


@pytest.mark.parametrize("active,expected", [("J-Cinv", "load-path"), ("Cinv", "literal"),
                                             ("fibre", "literal")])
def test_auto_picks_the_scheme_its_rule_names_and_the_summary_says_why(active, expected):
    slab = Slab.square(1.0, 4)
    ms = MechanicsSetup(preset("cv-static"), model=CardiacModel(active=ActiveStress(active)))
    with Simulation(ElectroSetup(geometry=slab, mechanics=ms)) as sim:
        mech = sim.run(0.3)["mechanics"]
    assert mech["scheme"] == expected and mech["requested_scheme"] == "auto"
    assert mech["scheme_reason"].startswith(f"auto -> {expected}: the active term {active}")


@pytest.mark.parametrize("pullback", ["exact", "paper"])
def test_pull_backs_of_a_compressed_state_follow_their_definitions(pullback):
    """Incompressibility makes J = 1 in every closed form above, so the J factors of the
    pull-backs are checked here on a general F (J = 0.825) and symmetric S, against SPEC §3
    written in numpy: exact by its definition D = J F⁻¹ d(σ) F⁻ᵀ with σ = J⁻¹ F S Fᵀ (not
    the expanded form the code uses); paper term by term."""
    import dolfinx

    rng = np.random.default_rng(7)
    F = np.array([[1.05, 0.25], [-0.15, 0.75]])
    A = rng.normal(size=(2, 2))
    S = 10 * (A + A.T)
    J = np.linalg.det(F)
    sad = StressAssistedDiffusion(d0=1e-3, d1=-7e-5, d2=1e-5, pullback=pullback)
    mesh = Slab.square(1.0, 2).create_mesh()
    Fc, Sc = dolfinx.fem.Constant(mesh, F), dolfinx.fem.Constant(mesh, S)
    expr = dolfinx.fem.Expression(sad.reference(Fc, Sc), np.zeros((1, 2)))
    D = expr.eval(mesh, np.array([0], dtype=np.int32)).reshape(2, 2)
    Finv = np.linalg.inv(F)
    if pullback == "exact":
        sigma = F @ S @ F.T / J
        d = sad.d0 * np.eye(2) + sad.d1 * sigma + sad.d2 * sigma @ sigma
        expected = J * Finv @ d @ Finv.T
    else:
        expected = sad.d0 * np.linalg.inv(F.T @ F) + sad.d1 / J * S + sad.d2 / J ** 2 * S @ S
    assert abs(J - 1) > 0.1
    np.testing.assert_allclose(D, expected, rtol=1e-13, atol=1e-18)
