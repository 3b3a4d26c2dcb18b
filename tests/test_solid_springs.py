"""The all-component spring (``Spring`` without ``normal_only``: traction −k u per reference
area, the beat's support of the base) against closed forms on a bar held only by it: a
load on the sprung face itself moves the bar rigidly by t̄/k in every component (exact at
any load); in series with the bar, a shear moves it as u_y = τ (1/k + X/μ) (exact for an
incompressible neo-Hookean at any shear) and a pull as the small-strain u = t (1/k + X/E)
(to first order in the load)."""

import numpy as np
import pytest

from mefx.geometry import Block
from mefx.solid import CardiacModel, NeoHookean, Penalty, Solid, SolverPolicy, Spring, Traction

MU, K, LENGTH = 3.0, 4.0, 2.0
#: Points through the bar (reference, cm), the sprung face x = 0 among them.
POINTS = np.array([[0.0, 0.5, 0.5], [0.0, 0.0, 1.0], [0.5, 0.2, 0.7], [1.0, 1.0, 0.0],
                   [1.5, 0.5, 0.3], [2.0, 0.5, 0.5], [2.0, 1.0, 1.0]])


def bar(loads, model=CardiacModel(NeoHookean(MU), active=None), steps=2) -> Solid:
    """The 2 × 1 × 1 cm bar held by nothing but an all-component spring k on x = 0."""
    policy = SolverPolicy(rtol=1e-11, atol=1e-13, reference_scale=False, jacobian="full",
                          steps=steps, max_cuts=12)
    domain = Block(LENGTH, 1.0, 1.0, 4, 2, 2).domain()
    return Solid(domain, model, [Spring("x0", K), *loads], policy)


def moved(solid) -> np.ndarray:
    return solid.deformed(POINTS) - POINTS


def test_a_load_on_the_sprung_face_translates_the_bar_by_the_traction_over_the_stiffness():
    """t̄ on x = 0 itself, with normal and both tangential parts: u = t̄/k everywhere is
    strain-free and balances it exactly (−k u + t̄ = 0 on the face), so it is the answer
    at a finite load; the stiffness is not scaled by the load factor (at s: s t̄/k)."""
    t = np.array([-1.2, 2.0, 0.6])
    s = bar([Traction("x0", tuple(t))], steps=3)
    for factor in (1.0, 0.5):
        s.solve(factor)
        np.testing.assert_allclose(moved(s), np.tile(factor * t / K, (len(POINTS), 1)),
                                   rtol=0, atol=1e-10)
    np.testing.assert_allclose(s.pressure().x.array, MU, rtol=0, atol=1e-9)   # S = μI − pC⁻¹ = 0


def first_order(case, loads=(1e-3, 5e-4)):
    """The largest |u − u_lin| / |u_lin| at two loads (the closed form is the small-strain
    solution; the nonlinear answer departs from it at first order in the load)."""
    return [np.abs(moved(s) - want).max() / np.abs(want).max()
            for s, want in (case(load) for load in loads)]


def test_a_pulled_bar_on_a_spring_stretches_as_bar_and_spring_in_series():
    """A dead pull t on x = L, the spring on x = 0, lateral faces free; a compressible
    isochoric neo-Hookean with κ = 2μ/3, whose small-strain Poisson ratio is 0 (E = 2μ):
    the bar stretches uniaxially with no lateral strain, so the spring sees a uniform face
    and u = (t (1/k + X/E), 0, 0), the end moving t (1/k + L/E) (F (1/(kA) + L/(EA)) with
    A = 1). At strains 1e-4 to 4e-4 the nonlinear answer departs from it by O(strain):
    below 1e-3 relative, halving with the load."""
    model = CardiacModel(NeoHookean(MU), active=None, volumetric=Penalty(2 * MU / 3))
    E = 2 * MU

    def case(strain):
        t = E * strain
        s = bar([Traction("x1", (t, 0.0, 0.0))], model=model)
        s.solve(1.0)
        want = np.zeros_like(POINTS)
        want[:, 0] = t * (1 / K + POINTS[:, 0] / E)
        print(f"strain {strain:g}: end moves {moved(s)[-2, 0]:.12e}, "
              f"t (1/k + L/E) = {t * (1 / K + LENGTH / E):.12e}")
        return s, want

    errors = first_order(case, (4e-4, 2e-4, 1e-4))
    print("relative departures", errors)
    assert errors[0] < 1e-3
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 1.8) & (ratios < 2.2)), ratios


def test_a_sheared_bar_on_a_spring_shears_as_bar_and_tangential_spring_in_series():
    """Simple shear held by the spring's tangential part: τ along y on x = L, the
    complementary shear ±τ along x on y = 1 and y = 0 (the moment balanced), the spring on
    x = 0; incompressible neo-Hookean. F = I + γ e2⊗e1 with p = μ gives P = μγ (e1⊗e2 +
    e2⊗e1) exactly (the Poynting stress μγ² sits in σ_yy, not in P), so the dead loads
    are met at any γ = τ/μ, the spring's −k u_y = −τ on x = 0 holds the base, and
    u = (0, τ (1/k + X/μ), 0): the free end moves τ (1/k + L/μ) sideways, at γ = 0.2
    and 0.5 (1e-10)."""
    for shear in (0.2, 0.5):
        tau = MU * shear
        s = bar([Traction("x1", (0.0, tau, 0.0)), Traction("y1", (tau, 0.0, 0.0)),
                 Traction("y0", (-tau, 0.0, 0.0))], steps=4)
        s.solve(1.0)
        want = np.zeros_like(POINTS)
        want[:, 1] = tau * (1 / K + POINTS[:, 0] / MU)
        print(f"shear {shear:g}: end moves {moved(s)[-2, 1]:.12e} sideways, "
              f"τ (1/k + L/μ) = {tau * (1 / K + LENGTH / MU):.12e}")
        np.testing.assert_allclose(moved(s), want, rtol=0, atol=1e-10)
        np.testing.assert_allclose(s.pressure().x.array, MU, rtol=0, atol=1e-9)


def test_a_spring_needs_a_positive_stiffness():
    with pytest.raises(ValueError, match="spring on 'x0': stiffness must be > 0, got 0.0"):
        Spring("x0", 0.0)
