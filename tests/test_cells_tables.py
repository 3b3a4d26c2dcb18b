"""The generated fast paths of a cell model (mefx.cells.fast) against the exact kernel:
lookup tables over V (their error on a TP06 action potential and on the Niederer
benchmark's P8, second order in ΔV, exact outside the table) and the ionic current at the
quadrature points evaluated by one fused loop (equal to the generic path, which steps
the whole model at every point)."""

import numpy as np
import pytest

from mefx.cells import CellModelError, OdeModel, integrate
from mefx.experiments import niederer

TP06 = "tentusscher-panfilov-2006-epi"
TABLE = (-100.0, 80.0, 0.05)                     # mV: what the benchmark uses


def stim(t):
    return 52.0 if 1.0 <= t < 2.0 else 0.0       # µA/µF for 1 ms


def ap_measures(t, v):
    """Rest (end), peak, max dV/dt and APD90 (from the −40 mV upstroke crossing)."""
    up = np.flatnonzero((v[:-1] < -40) & (v[1:] >= -40))[0]
    peak = v.max()
    thr = peak - 0.9 * (peak - v[0])
    down = up + np.flatnonzero((v[up:-1] >= thr) & (v[up + 1:] < thr))[0]

    def cross(k, level):
        return t[k] + (level - v[k]) / (v[k + 1] - v[k]) * (t[k + 1] - t[k])

    return {"rest": v[-1], "peak": peak, "dvdt": np.diff(v).max() / (t[1] - t[0]),
            "apd90": cross(down, thr) - cross(up, -40.0)}


@pytest.fixture(scope="module")
def tp06():
    return OdeModel.load(TP06)


@pytest.fixture(scope="module")
def exact_ap(tp06):
    return integrate(tp06, 0.05, 450.0, stim)


def test_tables_follow_the_exact_action_potential_at_second_order_in_dv(tp06, exact_ap):
    """TP06, one paced beat at Δt 0.05 ms: with ΔV 0.05 mV the trace stays within 2e-3 mV of
    the exact evaluation's (measured 4.9e-4), rest, peak and APD90 within 1e-3 mV / ms and
    max dV/dt within 1e-3 mV/ms; halving ΔV divides the error by about 4 (linear
    interpolation; measured 4.3 from 0.1 to 0.05 mV)."""
    t, exact = exact_ap
    ref = ap_measures(t, exact["V"])
    assert ref["peak"] > 30 and 250 < ref["apd90"] < 330          # a whole AP
    errors = {}
    for dv in (0.1, 0.05):
        _, y = integrate(tp06.with_tables((-100.0, 80.0, dv)), 0.05, 450.0, stim)
        errors[dv] = np.abs(y["V"] - exact["V"]).max()
        if dv == 0.05:
            got = ap_measures(t, y["V"])
            print({k: got[k] - ref[k] for k in ref})
            assert all(abs(got[k] - ref[k]) < 1e-3 for k in ref)
    print(errors)
    assert 0 < errors[0.05] < 2e-3
    assert 3.0 < errors[0.1] / errors[0.05] < 6.0


def test_a_potential_outside_the_table_takes_the_exact_expressions(tp06, exact_ap):
    """A table that V never enters: every step takes the fallback branch, the exact
    expressions (Rush–Larsen written as y e^{gΔt} + f0 (e^{gΔt} − 1)/g): the exact trace to
    round-off."""
    t, exact = exact_ap
    _, y = integrate(tp06.with_tables((500.0, 600.0, 1.0)), 0.05, 450.0, stim)
    assert np.abs(y["V"] - exact["V"]).max() < 1e-8
    assert np.abs(y["Ca_i"] - exact["Ca_i"]).max() < 1e-12


def test_a_table_that_cannot_be_evaluated_is_refused_and_bad_ranges_too(tp06):
    step = tp06.with_tables((-5000.0, 80.0, 1.0)).reaction_step()   # τ_m underflows to 0
    one = np.array([-85.0])
    states = [np.array([tp06.initial_values[s]]) for s in tp06.state_names]
    with pytest.raises(CellModelError, match="not finite"):
        step(one, states, np.zeros(1), 0.0, 0.05, np.empty(1))
    for bad in ((0.0, -1.0, 0.1), (-100.0, 80.0, 0.0)):
        with pytest.raises(CellModelError, match="v_table"):
            tp06.with_tables(bad)


def test_the_tables_cover_the_gates_of_v_alone():
    """Which Rush–Larsen gates have a rate and steady state of V alone: all of TP06's but
    fCass and R′ (they depend on Ca_ss), which stay exact."""
    k = OdeModel.load(TP06).kernel
    assert set(k.rush_larsen) - set(k.tabulated_gates) == {"fCass", "R_prime"}
    assert {f"_E_{g}" for g in k.tabulated_gates} <= set(k.table_columns)


def test_i_k1_is_tabulated_over_v_minus_e_k_as_the_paper_writes_it():
    """I_K1 is a function of V − E_K alone (its 4 exps): the second table holds it over
    W = V − E_K. Its values against the formula of ten Tusscher & Panfilov 2006 (their
    appendix, with the model's own G_K1 and K_o), written here independently, at W where
    the rectification bends."""
    model = OdeModel.load(TP06)
    k = model.kernel
    assert k.shifted_columns == (("i_K1", "E_K"),)
    step = model.with_tables(TABLE).reaction_step()
    w = np.array([-60.0, -10.0, -1.0, 0.0, 2.5, 10.0, 40.0, 120.0])
    got = np.empty((len(w), 1))
    k.tabulate_shifted(w, 0.05, step.parameters, got)
    p = dict(zip(k.parameter_names, step.parameters))
    alpha = 0.1 / (1 + np.exp(0.06 * (w - 200)))
    beta = (3 * np.exp(0.0002 * (w + 100)) + np.exp(0.1 * (w - 10))) / (1 + np.exp(-0.5 * w))
    paper = p["g_K1"] * np.sqrt(p["K_o"] / 5.4) * alpha / (alpha + beta) * w
    np.testing.assert_allclose(got[:, 0], paper, rtol=1e-12, atol=1e-14)


class _Generic:
    """The cell model's step without its fused quadrature kernel: QuadratureCurrent then
    steps the whole model at every point (the path every hand-written model takes)."""

    def __init__(self, step):
        self.step = step

    def __call__(self, *args):
        return self.step(*args)


@pytest.mark.parametrize("v_table", [None, TABLE], ids=["exact", "tables"])
def test_the_fused_quadrature_current_is_the_generic_one(v_table):
    """The Niederer block at Δx 1 mm, states from a run 12 ms in (a front inside): the load
    vector of the fused loop (17 interpolated states, dV/dt only) equals that of the
    generic path (19 states, the whole step at every point) to round-off, exact or with
    tables (the generic path then steps with tables too)."""
    from mefx.coupling import Simulation
    from mefx.ionic_current import QuadratureCurrent

    setup = niederer.setup(1.0, 0.05, current="quadrature", v_table=v_table)
    with Simulation(setup) as sim:
        sim.run(12.0, [])
        u, states = sim.u.x.array, sim._state_arrays
        assert u.max() > 0 > u.min()
        fused = sim.quadrature_current(u, states, sim.t, sim.dt).x.array.copy()
        generic = QuadratureCurrent(sim.V, _Generic(sim.reaction), len(states))
        plain = generic(u, states, sim.t, sim.dt).x.array
        scale = np.abs(plain).max()
        assert scale > 0
        assert np.abs(fused - plain).max() < 1e-12 * scale


@pytest.mark.parametrize("pc", ["jacobi", "icc"])
def test_p8_at_05_mm_with_tables_is_the_exact_evaluations(pc):
    """The benchmark at Δx 0.5 mm, Δt 0.05 ms with TABLE: P1–P9 within 0.05 ms of the
    exact evaluation's, the run test_niederer pins (measured 2026-12-17: P8 differs by
    2e-5 ms, every point by < 5e-5; with I_K1 tabulated over V − E_K too, 1.1e-5 and
    < 4e-5), with CG + Jacobi as pinned or + ICC(0), which
    benchmarks/niederer.py --pc icc offers (alone: within 8e-8 ms of the pin)."""
    from test_niederer import RECORDED_05 as exact

    tables = niederer.run_one(0.5, 0.05, until_activated=True, v_table=TABLE,
                              preconditioner=pc)["activation_ms"]
    print({k: tables[k] - exact[k] for k in exact})
    assert exact["P8"] > 50                                         # the run activated
    assert all(abs(tables[k] - exact[k]) < 0.05 for k in exact)


@pytest.mark.slow
@pytest.mark.long
def test_p8_at_02_mm_with_tables_is_the_exact_evaluations():
    """The same at Δx 0.2 mm, Δt 0.05 ms (58 176 vertices; ~1 min on this machine): the
    exact evaluation's times are the ones test_niederer's 0.2 mm run computes and pins to
    1e-6 ms (RECORDED_02), so they are not computed twice."""
    from test_niederer import RECORDED_02 as exact

    tables = niederer.run_one(0.2, 0.05, until_activated=True, v_table=TABLE)["activation_ms"]
    print({k: tables[k] - exact[k] for k in exact})
    assert 37 < exact["P8"] < 49
    assert all(abs(tables[k] - exact[k]) < 0.05 for k in exact)



def test_a_scenario_asks_for_the_tables_and_a_preset_cannot():
    """``[ionic] v_table`` reaches the run's reaction step (its table is built at the first
    step, for the run's Δt); the Fenton–Karma preset has no tables to give."""
    from mefx import runner, scenario
    from mefx.coupling import Simulation

    sc = scenario.from_dict({"mesh": {"n": 4}, "time": {"dt": 0.05},
                             "ionic": {"model": TP06, "v_table": list(TABLE)}})
    with Simulation(runner.electro_setup(sc)) as sim:
        sim.step()
        assert sim.reaction.v_table == TABLE
        assert sim.reaction.table(0.05).shape == (3601, len(sim.setup.ionic.kernel.table_columns))
    with pytest.raises(ValueError, match="v_table needs a model"):
        scenario.from_dict({"ionic": {"v_table": list(TABLE)}})


def test_a_model_with_nothing_to_tabulate_compiles_and_its_tables_are_the_exact_step(tmp_path):
    """Aliev–Panfilov (demo 4) has no voltage-only rate: the generated module, tables
    variant included, must still compile (an empty branch once broke every such model),
    and its 'tables' step is the exact one to the bit."""
    path = tmp_path / "aliev_panfilov.ode"
    path.write_text('parameters("AP", k=8.0, a=0.15, eps0=0.002, mu1=0.2, mu2=0.3)\n'
                    'states("AP", v=0.0, r=0.0)\n'
                    'expressions("AP")\n'
                    "eps = eps0 + mu1*r/(v + mu2)\n"
                    "dv_dt = -k*v*(v - a)*(v - 1) - v*r\n"
                    "dr_dt = eps*(-r - k*v*(v - a - 1))\n")
    model = OdeModel.load(path, potential="v")
    kick = lambda t: 0.5 if t < 1.0 else 0.0    # noqa: E731
    _, exact = integrate(model, 0.05, 40.0, kick)
    _, tabled = integrate(model.with_tables((-0.5, 1.5, 0.01)), 0.05, 40.0, kick)
    assert exact["v"].max() > 0.9
    np.testing.assert_array_equal(tabled["v"], exact["v"])
