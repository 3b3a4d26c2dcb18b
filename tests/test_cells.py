"""Cell models from gotranx ``.ode`` files: the generated kernel against the hand-written
Fenton–Karma kernel, the Rush–Larsen scheme against scipy, the cache, and bad input."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from typer.testing import CliRunner

from mefx import ionic, runner, scenario
from mefx.analysis.apd import action_potential_durations
from mefx.cells import CellModelError, OdeModel, integrate
from conftest import assert_run_rejects
from mefx.cli import app
from test_ionic import reference_ap, stim  # noqa: F401 (reference_ap is a fixture)

FK_ODE = "fenton-karma"


def fk(**kw) -> OdeModel:
    return OdeModel.load(FK_ODE, potential="u", **kw)


def random_states(n=20000, seed=0):
    rng = np.random.default_rng(seed)
    return (rng.uniform(-0.1, 1.1, n), rng.uniform(0, 1, n), rng.uniform(0, 1, n),
            rng.uniform(0, 0.5, n))


def test_the_gates_of_fenton_karma_are_found_from_the_equations():
    """v and w obey dy/dt = a(u) − b(u) y: linear in themselves; u is not."""
    assert fk().kernel.rush_larsen == ("v", "w")
    assert fk(rush_larsen=()).kernel.rush_larsen == ()
    assert fk().state_names == ("v", "w") and fk().initial_values == {"u": 0.0, "v": 1.0, "w": 1.0}


@pytest.mark.parametrize("overrides", [{}, {"tau_o": 9.5, "u_c": 0.12}])
def test_generated_forward_euler_kernel_equals_the_hand_written_one(overrides):
    """The shipped fenton_karma.ode, forward Euler for every state, is the same step as
    mefx.ionic's fused kernel (itself checked against SPEC §2 in test_ionic): equal to
    round-off on states all over the phase space, with parameters overridden alike."""
    u, v, w, i_extra = random_states()
    generated = fk(rush_larsen=(), parameters=overrides).reaction_step()
    hand = ionic.FentonKarma().with_(**overrides).reaction_step()
    out = []
    for step in (generated, hand):
        s, rhs = [v.copy(), w.copy()], np.empty_like(u)
        step(u, s, i_extra, 0.0, 0.1, rhs)
        out.append((rhs, *s))
    for a, b, name in zip(*out, ("rhs", "v", "w")):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-15, err_msg=name)


def strip_scenario(ionic_section: dict) -> scenario.Scenario:
    h = 0.062
    return scenario.from_dict({
        "mesh": {"length": 3.1, "height": 2 * h, "n": 50, "ny": 2},
        "time": {"dt": 0.1, "duration": 100.0}, "ionic": ionic_section,
        "stimulus": [{"region": "strip", "cells": 3}], "output": {"fields": False}})


def test_a_tissue_run_with_the_generated_kernel_is_the_hand_kernels_run():
    generated = runner.run(strip_scenario({"model": FK_ODE, "potential": "u", "rush_larsen": []}),
                           None, show_progress=False, stop_when_cv_measured=True)
    hand = runner.run(strip_scenario({}), None, show_progress=False, stop_when_cv_measured=True)
    assert generated["scenario"]["ionic"]["model"] == FK_ODE
    assert generated["cv_m_per_s"] == pytest.approx(hand["cv_m_per_s"], rel=1e-12)


def test_rush_larsen_converges_at_first_order_to_solve_ivp(reference_ap):
    """Rush–Larsen for v, w and forward Euler for u is a first-order scheme: the APD error
    against LSODA (rtol 1e-10) halves with Δt. Measured errors at Δt 0.1, 0.05, 0.025 and
    their ratios are printed; the ratio must be 2 ± 0.5."""
    apd_ref = action_potential_durations(*reference_ap, 0.1)[0]
    errors = []
    for dt in (0.1, 0.05, 0.025):
        t, y = integrate(fk(), dt, 400.0, stim)
        errors.append(abs(action_potential_durations(t, y["u"], 0.1)[0] - apd_ref))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    print(f"APD errors {errors} ms, ratios {ratios}")
    assert np.all(np.abs(ratios - 2.0) < 0.5)


def test_a_second_process_loads_the_cached_kernel_without_gotranx(tmp_path):
    env = {**os.environ, "MEFX_CACHE": str(tmp_path)}
    code = ("import sys, time, mefx; from mefx.cells import OdeModel; t = time.perf_counter(); "
            "m = OdeModel.load('fenton-karma', potential='u'); "
            "print(int('gotranx' in sys.modules), time.perf_counter() - t)")
    runs = [subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
            for _ in range(2)]
    for r in runs:
        assert r.returncode == 0, r.stderr
    (first, t_first), (second, t_second) = [r.stdout.split() for r in runs]
    print(f"load: first {float(t_first):.2f} s (parse + generate), second {float(t_second):.2f} s")
    assert first == "1" and second == "0"
    assert runs[0].stdout.count("\n") == 1, "gotranx's log must not reach stdout"
    assert len(list(tmp_path.glob("cells/cell_*.py"))) == 1


BAD_MODELS = {
    "no such file": ('model = "nope.ode"', "no such file, and not a built-in model"),
    "unparsable": ('model = "BAD"', "cannot be parsed"),
    "no potential": ('model = "fenton-karma"\npotential = "V"', "no state 'V' to be the membrane potential"),
    "unknown parameter": ('model = "fenton-karma"\npotential = "u"\nparameters = { tau_q = 1.0 }',
                          "unknown parameter(s) ['tau_q']"),
    "unknown gate": ('model = "fenton-karma"\npotential = "u"\nrush_larsen = ["h"]',
                     "rush_larsen names unknown state(s) ['h']"),
    "both kinds": ('model = "fenton-karma"\npotential = "u"\npreset = "paper"', "not both"),
}


@pytest.mark.parametrize("case", list(BAD_MODELS))
def test_a_bad_cell_model_is_one_line_naming_the_field_and_nothing_is_written(tmp_path, case):
    text, message = BAD_MODELS[case]
    (tmp_path / "BAD").write_text("states(x = 1)\nthis is not an ode file (\n")
    line = assert_run_rejects(tmp_path, "ionic", text, message)
    assert line.startswith(f"mefx: error: {tmp_path / 's.toml'}: ionic: "), line


TP06 = "tentusscher-panfilov-2006-epi"


def first_beat(t, V, v_rest=-85.23):
    """Peak and the time V falls back through 90 % repolarisation (interpolated)."""
    peak = int(np.argmax(V))
    v90 = V[peak] - 0.9 * (V[peak] - v_rest)
    k = peak + int(np.argmax(V[peak:] < v90))
    return V[peak], t[k - 1] + (t[k] - t[k - 1]) * (V[k - 1] - v90) / (V[k - 1] - V[k])


@pytest.fixture(scope="module")
def tp06_reference():
    """The shipped TP06 file through gotranx's own numpy right-hand side (a code path
    independent of mefx's kernel generator) and LSODA at rtol 1e-10; stimulus 52 pA/pF
    for 1 ms, as mefx applies it (added to dV/dt)."""
    import gotranx
    from gotranx.codegen import PythonCodeGenerator
    from gotranx.codegen.python import Format

    from mefx.cells.ode import resolve

    cg = PythonCodeGenerator(gotranx.load_ode(resolve(TP06)), format=Format.none)
    ns: dict = {}
    exec("\n".join(["import math", "import numpy", cg.parameter_index(), cg.state_index(),
                    cg.initial_parameter_values(), cg.initial_state_values(), cg.rhs()]), ns)
    p, y0, iv = ns["init_parameter_values"](), ns["init_state_values"](), ns["state_index"]("V")

    def f(t, y, amp):
        d = ns["rhs"](t, y, p)
        d[iv] += amp
        return d

    a = solve_ivp(f, (0, 1), y0, args=(52.0,), method="LSODA", rtol=1e-10, atol=1e-10, max_step=0.01)
    b = solve_ivp(f, (1, 500), a.y[:, -1], args=(0.0,), method="LSODA", rtol=1e-10, atol=1e-10,
                  dense_output=True, max_step=0.5)
    assert a.success and b.success
    t = np.arange(1.0, 500.0, 0.001)
    return first_beat(t, b.sol(t)[iv])


def test_tp06_converges_at_first_order_to_solve_ivp(tp06_reference):
    """One beat of the shipped ten Tusscher–Panfilov 2006 epicardial model with the
    compiled kernel (Rush–Larsen for its 13 gates, forward Euler for V and the
    concentrations) against LSODA on the same equations. Measured: peak 39.31, 38.22,
    37.71 mV against 37.21 at Δt 0.02, 0.01, 0.005 ms; the 90 % repolarisation time
    converges likewise (≈ 291.07 ms). Errors halve with Δt (2 ± 0.5)."""
    model = OdeModel.load(TP06)
    assert set(model.kernel.rush_larsen) == {"m", "h", "j", "d", "f", "f2", "fCass", "r", "s",
                                             "Xr1", "Xr2", "Xs", "R_prime"}
    peak_ref, t90_ref = tp06_reference
    errors = []
    for dt in (0.02, 0.01, 0.005):
        t, y = integrate(model, dt, 500.0, lambda t: 52.0 if t < 1.0 else 0.0)
        peak, t90 = first_beat(t, y["V"])
        errors.append((abs(peak - peak_ref), abs(t90 - t90_ref)))
    errors = np.array(errors)
    ratios = errors[:-1] / errors[1:]
    print(f"TP06 reference peak {peak_ref:.3f} mV, t90 {t90_ref:.3f} ms; errors {errors.tolist()}, "
          f"ratios {ratios.tolist()}")
    assert np.all(np.abs(ratios - 2.0) < 0.5)
    assert errors[-1, 0] < 1.0 and errors[-1, 1] < 0.1


def test_tp06_carries_a_planar_wave_in_tissue(tmp_path):
    """Smoke test of a physical-units model in tissue: D = σ/(χ C_m) (0.1334 S/m, 1400 /cm,
    1 µF/cm² → 9.53e-4 cm²/ms), the Niederer stimulus 50 000 µA/cm³ /(χ C_m) = 35.7 µA/µF,
    activation at 0 mV. It propagates, every fit node activates, and the states are
    reported by the model's own names."""
    path = tmp_path / "tp06.toml"
    path.write_text('''
[mesh]
length = 1.0
height = 0.04
n = 50
ny = 2
[time]
dt = 0.02
duration = 40.0
[ionic]
model = "tentusscher-panfilov-2006-epi"
[diffusion]
d0 = 9.53e-4
[[stimulus]]
region = "strip"
cells = 5
amplitude = 35.7
[analysis]
activation_threshold = 0.0
apd_threshold = -70.0
''')
    r = CliRunner().invoke(app, ["run", str(path), "--out", str(tmp_path / "out"), "--json"])
    assert r.exit_code == 0, r.output
    summary = json.loads(r.stdout)
    print(f"TP06 planar CV at h = 0.2 mm, dt = 0.02 ms: {summary['cv_m_per_s']:.3f} m/s")
    assert summary["propagated"] and 0.3 < summary["cv_m_per_s"] < 1.0
    final = np.load(tmp_path / "out" / "final.npz")
    assert {"V", "Ca_i", "K_i", "m", "h", "j"} <= set(final.files)
