"""Mooney–Rivlin on Taylor–Hood against closed forms, invariance, refinement, and the
solver's promises (warm start, chord Newton, continuation, clear failure)."""

import json

import numpy as np
import pytest
import ufl
from scipy.spatial import cKDTree

from conftest import mefx_cmd
from mefx.geometry import Slab
from mefx.loading import Displaced, Loading, Traction, preset
from mefx.solid import ActiveStress, CardiacModel, MooneyRivlin, SolidDiverged, SolverPolicy
from mefx.solid.slab import slab_solid
from mefx.static import StaticProblem, solve

C1, C2 = 6.0, 2.0
POINT = (0.37, 0.61)
ALONG_Y = Loading("uniaxial-y", ("bottom.y", "left.x"), (Displaced("top", None, 1.0),))


def unit_square(loading, trace="plane-strain", n=4, material=None, **newton):
    model = CardiacModel(MooneyRivlin(C1, C2, trace), ActiveStress(**(material or {})))
    return slab_solid(Slab.square(1.0, n), loading, model, SolverPolicy(**newton))


def uniaxial(lam, trace, axis=0, **kw):
    """Stretch λ along ``axis`` (the `uniaxial` preset or its 90° rotation)."""
    load = (preset("uniaxial") if axis == 0 else ALONG_Y).with_(amplitude=lam - 1.0)
    m = unit_square(load, trace, **kw)
    m.solve(1.0)
    return m


def closed_form_sigma(lam, trace):
    return 2 * (C1 + C2 if trace == "plane-strain" else C1) * (lam ** 2 - lam ** -2)


@pytest.mark.parametrize("trace", ["plane-strain", "2d"])
@pytest.mark.parametrize("lam", [1.1, 1.2])
def test_uniaxial_matches_closed_form(lam, trace):
    m = uniaxial(lam, trace)
    sigma = m.cauchy_at(POINT)
    ref = closed_form_sigma(lam, trace)
    assert sigma[0, 0] == pytest.approx(ref, rel=1e-8)
    assert abs(sigma[1, 1]) < 1e-8 * ref and abs(sigma[0, 1]) < 1e-8 * ref
    phi = m.evaluate(ufl.split(m.state)[0], POINT)
    np.testing.assert_allclose(phi, [(lam - 1) * POINT[0], (1 / lam - 1) * POINT[1]], rtol=1e-8)


def test_dead_load_traction_matches_closed_form():
    """Nominal traction t0 on the right edge: P11 = σ11/λ = 2(c1+c2)(λ − λ⁻³)."""
    t0 = 5.0
    load = Loading("pull", ("left.x", "bottom.y"), (), (Traction("right"),), t0)
    m = unit_square(load)
    m.solve(1.0)
    lam = 1.0 + m.evaluate(ufl.split(m.state)[0], (1.0, 0.5))[0]
    assert 2 * (C1 + C2) * (lam - lam ** -3) == pytest.approx(t0, rel=1e-8)
    assert m.cauchy_at(POINT)[0, 0] == pytest.approx(t0 * lam, rel=1e-8)


@pytest.mark.parametrize("trace", ["plane-strain", "2d"])
def test_rotated_problem_gives_rotated_stress(trace):
    lam = 1.15
    sx = uniaxial(lam, trace, axis=0).cauchy_at(POINT)
    sy = uniaxial(lam, trace, axis=1).cauchy_at(POINT[::-1])
    R = np.array([[0.0, -1.0], [1.0, 0.0]])
    np.testing.assert_allclose(sy, R @ sx @ R.T, atol=1e-9 * abs(sx[0, 0]))


def test_hydrostatic_active_tension_only_shifts_pressure():
    """T_a J C⁻¹ is a Cauchy T_a I: the displacement stays, p rises by exactly T_a."""
    passive = uniaxial(1.1, "plane-strain")
    active = uniaxial(1.1, "plane-strain", material={"kind": "J-Cinv"})
    active.Ta.x.array[:] = 0.7
    active.solve()
    np.testing.assert_allclose(active.displacement().x.array, passive.displacement().x.array,
                               atol=1e-12)
    dp = active.pressure().x.array - passive.pressure().x.array
    np.testing.assert_allclose(dp, 0.7, atol=1e-10)


def test_cv_static_converges_at_second_order_and_is_incompressible_inside():
    """σ at the centre of the cv-static slab has no closed form, so the test is the
    convergence itself. Taylor–Hood P2/P1: the stress (a P1 gradient) converges at order 2
    away from the clamped corners. Measured σ_xx 18.2982, 18.2249, 18.2053, 18.2006 and
    σ_yy 0.5504, 0.5820, 0.5899, 0.5919 at n = 10, 20, 40, 80: orders 1.9, 2.05. So: the
    observed order of both is 2 ± 0.4, and the Richardson model fitted to n = 10, 20, 40
    predicts n = 80 to within a quarter of its last increment (measured 10 %). J → 1 in the
    interior [L/10, 9L/10]²."""
    sig, dev = [], []
    for n in (10, 20, 40, 80):
        r = solve(StaticProblem(preset("cv-static"), Slab.square(6.2, n))).numbers
        s_ = np.array(r["sigma_centre"])
        sig.append([s_[0, 0], s_[1, 1]])
        dev.append(max(1 - r["interior"]["J_min"], r["interior"]["J_max"] - 1))
    sig = np.array(sig)
    d = np.diff(sig, axis=0)
    orders = np.log2(d[:-1] / d[1:])
    predicted = sig[2] + d[1] / 2 ** orders[0]
    print(f"sigma_xx, sigma_yy (centre): {sig.tolist()}, orders {orders.tolist()}, "
          f"n = 80 predicted {predicted}, |J-1| interior = {dev}")
    assert np.all(np.abs(orders - 2.0) < 0.4)
    assert np.all(np.abs(predicted - sig[3]) < 0.25 * np.abs(d[2]))
    assert dev[3] < dev[2] < dev[1] < dev[0] and dev[2] < 1e-4


def test_warm_chord_newton_agrees_with_full_newton():
    """Reusing the previous factorisation changes the answer only within the tolerance,
    and a re-solve at an unchanged load costs no iteration."""
    results = {}
    for jac in ("modified", "full"):
        m = unit_square(preset("cv-static"), n=12, jacobian=jac)
        m.solve(1.0)
        r = m.solve(1.01)
        results[jac] = (m.displacement().x.array.copy(), r)
    (a, ra), (b, rb) = results["modified"], results["full"]
    assert ra.jacobians == 0 and rb.jacobians >= 1
    scale = np.abs(b).max()
    assert np.abs(a - b).max() < 1e-5 * scale
    m = unit_square(preset("cv-static"), n=12)
    m.solve(1.0)
    again = m.solve(1.0)
    assert again.iterations == 0 and again.skipped


def test_continuation_cuts_the_increment_and_reaches_the_ramped_state():
    big = preset("cv-static").with_(amplitude=3.0)
    m = unit_square(big, n=6, max_it=10)
    report = m.solve(1.0)
    assert report.cuts >= 1
    ramp = unit_square(big, n=6, max_it=10, continuation=False)
    for s in np.linspace(0.1, 1.0, 10):
        ramp.solve(s)
    np.testing.assert_allclose(m.displacement().x.array, ramp.displacement().x.array,
                               atol=1e-6 * 3.0)


def test_impossible_load_raises_a_clear_error():
    m = unit_square(preset("cv-static").with_(amplitude=3.0), n=4, max_it=3, continuation=False)
    before = m.state.x.array.copy()
    with pytest.raises(SolidDiverged,
                       match=r"at t = 12\.5 ms: load factor 0 -> 1 .*right\.x.*3\.0.*residual history"):
        m.solve(1.0, t=12.5)
    np.testing.assert_array_equal(m.state.x.array, before)  # never an unconverged state
    assert m.converged_load == 0.0


def test_cli_reports_non_convergence_with_exit_code():
    r = mefx_cmd("mechanics", "--n", "6", "--amplitude", "3.0", "--no-continuation",
                 "--max-it", "4", "--json")
    assert r.returncode == 3
    assert json.loads(r.stdout)["converged"] is False
    assert "did not converge" in r.stderr and "residual history" in r.stderr


@pytest.mark.mpi
def test_two_ranks_give_the_same_displacement(tmp_path):
    states = {}
    for ranks in (1, 2):
        out = tmp_path / f"n{ranks}"
        r = mefx_cmd("mechanics", "--loading", "dynamic-traction", "--t", "350", "--n", "16",
                     "--json", "--out", out, ranks=ranks)
        assert r.returncode == 0, r.stderr
        assert json.loads(r.stdout)["ranks"] == ranks
        states[ranks] = np.load(out / "state.npz")
    a, b = states[1], states[2]
    dist, idx = cKDTree(b["coords"]).query(a["coords"])
    assert dist.max() < 1e-12
    diff = np.abs(a["u"] - b["u"][idx]).max()
    print(f"max |phi(1 rank) - phi(2 ranks)| = {diff:.2e} cm")
    assert diff < 1e-8
