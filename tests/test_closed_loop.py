"""BiventricularLoop (mefx.circulation.closed_loop): both ventricles supplied by the caller,
checked against the package's own integration of the same loop with its time-varying
elastance ventricles (forward Euler at 0.05 ms: an independent integrator), the caller's
"solid" two elastance chambers V_i(p, t) = V0_i + p/E_i(t) in closed form."""

from pathlib import Path

import numpy as np
import pytest


from circulation.regazzoni2020 import Regazzoni2020  # noqa: E402

from mefx.circulation import MMHG, CirculationError  # noqa: E402
from mefx.circulation.closed_loop import (BiventricularLoop, scaled_initial_state,  # noqa: E402
                                          scaled_parameters)

T_S = 0.8          # s: one beat of the package (HR 75)


def _reference(tmp_path, k=1.0, T=T_S, dt=5e-5):
    """The package's run: states at t = 0, 1, 2, ... ms (its store after step i holds
    the state at (i + 1) dt: the series is shifted by one output)."""
    own = k == 1.0                  # the package's defaults as they are
    ref = Regazzoni2020(parameters=None if own else scaled_parameters(k),
                        initial_state=None if own else scaled_initial_state(k),
                        outdir=Path(tmp_path) / "ref")
    ref.solve(T=T, dt=dt, dt_eval=1e-3)
    n = int(round(T * 1000))
    states = np.column_stack([ref.results_state[:, 0], ref.results_state[:, 2:n + 1]])
    return ref, states, ref.results_var[:, 1:n + 1]


def _run(tmp_path, dt_ms, ref, k=1.0, T=T_S):
    E = (ref._E_LV, ref._E_RV)
    V0 = [ref.parameters["chambers"][c]["V0"] for c in ("LV", "RV")]
    loop = BiventricularLoop(Path(tmp_path) / "mine", scale=k)

    def volumes(p):                 # the elastance chambers at the step's end
        t = (loop.t + dt_ms) / 1000.0
        return np.array([V0[i] + p[i] / MMHG / E[i](t) for i in range(2)])

    rows = []
    for _ in range(int(round(T * 1000 / dt_ms))):
        rows.append(loop.step(dt_ms, volumes))
    return loop, rows


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    return _reference(tmp_path_factory.mktemp("ref"))


def _errors(rows, states):
    rows = [r for r in rows if round(r.t) < states.shape[1]]
    idx = np.round([r.t for r in rows]).astype(int)
    V = np.array([r.volume for r in rows])
    return np.abs(V - states[[1, 3]][:, idx].T).max(axis=0)


def test_both_ventricles_follow_the_packages_own_integration(tmp_path, reference):
    """Δt = 1 ms: V_LV and V_RV within 0.5 mL of the package's over the beat (stroke volumes
    ~70 mL); 4 ms: the error grows about fourfold (first order: the ventricles are backward
    Euler), measured 0.35/1.3 mL (LV). Every phase in both ventricles, in order; the RV
    ejects into the pulmonary artery (Q_PV > 0), a few solid solves a step."""
    ref, states, _ = reference
    _, fine = _run(tmp_path, 1.0, ref)
    _, coarse = _run(tmp_path, 4.0, ref)
    e1, e4 = _errors(fine, states), _errors(coarse, states)
    assert np.all(e1 < 0.5), e1
    assert np.all(e4 / e1 > 2.5), (e1, e4)
    order = ["filling", "isovolumic contraction", "ejection", "isovolumic relaxation",
             "filling"]
    for k in range(2):
        phases = [r.phase[k] for r in fine]
        seen = [p for i, p in enumerate(phases) if i == 0 or p != phases[i - 1]]
        assert seen == order, (k, seen)
    assert max(r.flows["Q_PV"] for r in fine) > 100.0          # mL/s into the pulmonary artery
    p = np.array([r.pressure for r in fine]) / MMHG
    assert p[:, 0].max() == pytest.approx(ref.results_var[1].max(), rel=0.02)
    assert p[:, 1].max() == pytest.approx(ref.results_var[3].max(), rel=0.02)
    assert np.mean([r.solves for r in fine]) < 5


def test_the_scaled_loop_is_the_same_loop_at_k_times_the_volumes(tmp_path):
    """scale k: volumes and flows × k, pressures the same, at every output (the scaling is a
    similarity of the ODEs), here k = 0.3 over 100 ms."""
    _, one, var1 = _reference(tmp_path / "one", 1.0, T=0.1, dt=1e-4)
    _, small, var_k = _reference(tmp_path / "k", 0.3, T=0.1, dt=1e-4)
    for i in (0, 1, 2, 3, 8, 9, 10, 11):                      # volumes, flows
        assert small[i] == pytest.approx(0.3 * one[i], rel=1e-9)
    for i in (4, 5, 6, 7):                                    # pressures
        assert small[i] == pytest.approx(one[i], rel=1e-9)
    assert var_k[:4] == pytest.approx(var1[:4], rel=1e-9, abs=1e-9)


def test_a_step_that_cannot_converge_says_so(tmp_path):
    loop = BiventricularLoop(tmp_path, max_iterations=3)
    with pytest.raises(CirculationError, match="did not converge in 3 iterations"):
        loop.step(1.0, lambda p: np.array([50.0, 50.0]) + 1e3 * np.sin(50 * p))
    with pytest.raises(CirculationError, match="max_iterations"):
        BiventricularLoop(tmp_path, max_iterations=1)
