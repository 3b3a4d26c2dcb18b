"""The Fenton-Karma kernel against an independent transcription of SPEC §2 and scipy."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mefx import ionic
from mefx.analysis.apd import action_potential_durations

P = dict(tau_d=0.25, tau_r=50, tau_si=45, tau_o=8.3, tau_vp=3.33, tau_v1m=1000, tau_v2m=19.6,
         tau_wp=667, tau_wm=11, u_c=0.13, u_v=0.055, u_csi=0.85, k=10)


def reference_rhs(t, y, stim):
    """SPEC §2 written out again, independently of mefx.ionic."""
    u, v, w = y
    p = 1.0 if u >= P["u_c"] else 0.0
    q = 1.0 if u >= P["u_v"] else 0.0
    i_fi = -v / P["tau_d"] * p * (1 - u) * (u - P["u_c"])
    i_so = u / P["tau_o"] * (1 - p) + p / P["tau_r"]
    i_si = -w / (2 * P["tau_si"]) * (1 + np.tanh(P["k"] * (u - P["u_csi"])))
    tau_vm = q * P["tau_v1m"] + (1 - q) * P["tau_v2m"]
    return [-(i_fi + i_so + i_si) + stim(t),
            (1 - p) * (1 - v) / tau_vm - p * v / P["tau_vp"],
            (1 - p) * (1 - w) / P["tau_wm"] - p * w / P["tau_wp"]]


def stim(t):
    return 2.0 if t < 2.0 else 0.0


@pytest.fixture(scope="module")
def reference_ap():
    t = np.linspace(0, 400, 40001)
    sol = solve_ivp(reference_rhs, (0, 400), [0, 1, 1], args=(stim,), method="LSODA",
                    t_eval=t, max_step=0.01, rtol=1e-10, atol=1e-12)
    assert sol.success
    return sol.t, sol.y[0]


@pytest.mark.parametrize("dt", [0.1, 0.01])
def test_single_cell_apd_matches_solve_ivp(reference_ap, dt):
    t_ref, u_ref = reference_ap
    apd_ref = action_potential_durations(t_ref, u_ref, 0.1)[0]
    t, u, v, w = ionic.integrate_cell(ionic.FentonKarma(), dt, 400.0, stim)
    apd = action_potential_durations(t, u, 0.1)[0]
    print(f"APD(u>0.1): solve_ivp {apd_ref:.3f} ms, mefx forward Euler dt={dt}: {apd:.3f} ms")
    assert 150 < apd_ref < 175  # SPEC §10: single cell 162.6 ms
    assert abs(apd - apd_ref) / apd_ref < 0.01
    assert np.max(u) == pytest.approx(np.max(u_ref), abs=0.02)


def test_kernel_currents_match_reference():
    rng = np.random.default_rng(0)
    u, v, w = rng.uniform(-0.1, 1.1, 5000), rng.uniform(0, 1, 5000), rng.uniform(0, 1, 5000)
    step = ionic.ReactionStep(ionic.FentonKarma())
    got = step.ionic_current(u, v, w)
    want = np.array([-reference_rhs(0, (a, b, c), lambda t: 0.0)[0] for a, b, c in zip(u, v, w)])
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14)
    # and the full step: rhs = u + dt(-I_ion + I), gates by forward Euler
    dt, i_ext = 0.1, rng.uniform(0, 2, 5000)
    rhs = np.empty_like(u)
    v1, w1 = v.copy(), w.copy()
    step(u, [v1, w1], i_ext, 0.0, dt, rhs)
    ref = np.array([reference_rhs(0, (a, b, c), lambda t: 0.0) for a, b, c in zip(u, v, w)])
    np.testing.assert_allclose(rhs, u + dt * (ref[:, 0] + i_ext), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(v1, v + dt * ref[:, 1], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(w1, w + dt * ref[:, 2], rtol=1e-12, atol=1e-14)


def test_presets_and_validation():
    assert ionic.preset("paper") == ionic.FentonKarma()
    assert set(ionic.PRESETS) >= {"paper", "fk1998-br", "fk1998-mbr", "fk1998-mlr1", "fk1998-gp"}
    with pytest.raises(ValueError, match="unknown Fenton-Karma preset"):
        ionic.preset("nope")
    with pytest.raises(ValueError, match="tau_o"):
        ionic.FentonKarma(tau_o=0.0)
    # every preset produces an action potential that returns to rest
    for name in ionic.PRESETS:
        t, u, _, _ = ionic.integrate_cell(ionic.preset(name), 0.01, 1000.0, stim)
        assert u.max() > 0.8 and abs(u[-1]) < 0.01, name
