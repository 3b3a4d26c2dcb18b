"""The circulation (mefx.circulation) against independent truth: the Windkessel against
its closed forms, and one beat of a time-varying-elastance ventricle against the same
circuit's ODEs integrated by scipy (LSODA, its own event location), written here from the
equations, not from mefx's step."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mefx.beat import pv_metrics
from mefx.circulation import (EJECTION, FILLING, ISOVOLUMIC_CONTRACTION, CirculationState,
                              ISOVOLUMIC_RELAXATION, MMHG, Circulation, CirculationError,
                              Windkessel)

WK = Windkessel()


def test_windkessel_diastolic_decay_matches_its_closed_form():
    """Valve closed: p_a(t) = p_v + (p_a0 − p_v) e^{−t/(R_p C)}, stepped with uneven steps."""
    wk = Windkessel(R_c=5.0, R_p=120.0, C=12.0, p_venous=0.4)
    rng = np.random.default_rng(0)
    p, t = 11.0, 0.0
    for dt in rng.uniform(0.01, 5.0, 1500):
        p, t = wk.advance(p, 0.0, dt), t + dt
        exact = 0.4 + (11.0 - 0.4) * math.exp(-t / (120.0 * 12.0))
        assert p == pytest.approx(exact, rel=1e-8, abs=0)
    assert t > 3000 and p < 0.4 + 10.6 * math.exp(-2)          # it did decay


def test_windkessel_constant_flow_matches_its_closed_form():
    """Constant Q: p_a → p_v + R_p Q with the same time constant."""
    Q, p0 = 0.05, 9.0
    p = p0
    for k in range(1, 401):
        p = WK.advance(p, Q, 2.5)
        steady = WK.p_venous + WK.R_p * Q
        assert p == pytest.approx(steady + (p0 - steady) * math.exp(-2.5 * k / WK.tau),
                                  rel=1e-8)


def test_aortic_pressure_is_affine_in_the_steps_flow():
    a, b = WK.aortic_affine(10.0, 0.7)
    for Q in (0.0, 0.1, 0.4):
        assert a + b * Q == pytest.approx(WK.advance(10.0, Q, 0.7) + WK.R_c * Q, rel=1e-13)


@pytest.mark.parametrize("kwargs, field", [
    (dict(R_c=-1.0), "windkessel.R_c"), (dict(R_p=0.0), "windkessel.R_p"),
    (dict(C=math.nan), "windkessel.C"), (dict(p_venous=math.inf), "windkessel.p_venous")])
def test_impossible_windkessel_is_refused_naming_the_field(kwargs, field):
    with pytest.raises(CirculationError, match=field.replace(".", r"\.")):
        Windkessel(**kwargs)


@pytest.mark.parametrize("kwargs, field", [
    (dict(p_ed=-1.0), "circulation.p_ed"), (dict(filling_ms=0.0), "circulation.filling_ms"),
    (dict(p_ed=0.5, p_atrial=1.0), "circulation.p_ed"),
    (dict(volume_rtol=-1e-9), "circulation.volume_rtol"),
    (dict(max_iterations=1), "circulation.max_iterations")])
def test_impossible_circulation_is_refused_naming_the_field(kwargs, field):
    with pytest.raises(CirculationError, match=field.replace(".", r"\.")):
        Circulation(**kwargs)


# -- one beat of a time-varying elastance ventricle ----------------------------------------
V0, E_MIN, E_MAX = 10.0, 0.06 * MMHG, 2.5 * MMHG            # mL, kPa/mL
T_ON, T_TWITCH = 300.0, 400.0                                # ms
P_A0 = 80.0 * MMHG


def elastance(t):
    s = (t - T_ON) / T_TWITCH
    return E_MIN + (E_MAX - E_MIN) * (math.sin(math.pi * s) ** 2 if 0 <= s <= 1 else 0.0)


def beat(dt, t_end=900.0):
    circ = Circulation()
    state = circ.initial_state(lambda p: V0 + p / elastance(0.0), P_A0)
    states = [state]
    while state.t < t_end - 1e-9:
        t1 = state.t + dt
        state = circ.step(state, dt, lambda p, E=elastance(t1): V0 + p / E)
        states.append(state)
    return circ, states


def valve_events(circ):
    """solve_ivp's events of the elastance ventricle (y[0] its volume, y[1] the arterial
    pressure): the aortic valve opens, the flow reverses, the mitral valve opens."""
    def opens(t, y):
        return elastance(t) * (y[0] - V0) - y[1]
    opens.terminal, opens.direction = True, 1

    def reverses(t, y):
        return elastance(t) * (y[0] - V0) - y[1]
    reverses.terminal, reverses.direction = True, -1

    def mitral(t, y):
        return elastance(t) * (y[0] - V0) - circ.p_atrial
    mitral.terminal, mitral.direction = True, -1
    return opens, reverses, mitral


def reference_beat(circ):
    """The same ventricle and Windkessel as ODEs, from the mitral valve's closing (the
    onset of contraction, the ventricle at p_ed) to the mitral valve's opening."""
    wk = circ.windkessel
    V_ed = V0 + circ.p_ed / E_MIN
    p_a_on = wk.p_venous + (P_A0 - wk.p_venous) * math.exp(-T_ON / wk.tau)

    def closed(t, y):
        return [0.0, -(y[1] - wk.p_venous) / (wk.R_p * wk.C)]

    def ejecting(t, y):
        Q = (elastance(t) * (y[0] - V0) - y[1]) / wk.R_c
        return [-Q, (Q - (y[1] - wk.p_venous) / wk.R_p) / wk.C]

    opens, reverses, mitral = valve_events(circ)

    kw = dict(method="LSODA", rtol=1e-10, atol=1e-10, max_step=0.5)
    ivc = solve_ivp(closed, (T_ON + 1e-9, 900), [V_ed, p_a_on], events=opens, **kw)
    ej = solve_ivp(ejecting, (ivc.t[-1], 900), ivc.y[:, -1], events=reverses, dense_output=True,
                   **kw)
    ivr = solve_ivp(closed, (ej.t[-1], 900), ej.y[:, -1], events=mitral, **kw)
    t = np.linspace(ej.t[0], ej.t[-1], 4001)
    p = np.array([elastance(s) for s in t]) * (ej.sol(t)[0] - V0)
    return dict(V_ed=V_ed, t_open=ivc.t[-1], t_close=ej.t[-1], V_es=ej.y[0, -1],
                p_max=p.max(), p_a_close=ej.y[1, -1], t_mitral=ivr.t[-1])


def summary(states):
    phases = [s.phase for s in states]
    first = {ph: next(i for i, x in enumerate(phases) if x == ph)
             for ph in (ISOVOLUMIC_CONTRACTION, EJECTION, ISOVOLUMIC_RELAXATION)}
    i_close = first[ISOVOLUMIC_RELAXATION] - 1                # the last ejection step
    refill = next(i for i in range(first[ISOVOLUMIC_RELAXATION], len(phases))
                  if phases[i] == FILLING)
    return dict(V_ed=states[first[ISOVOLUMIC_CONTRACTION]].volume,
                t_open=states[first[EJECTION]].t, t_close=states[i_close].t,
                V_es=states[i_close].volume, p_max=max(s.pressure for s in states),
                p_a_close=states[i_close].p_arterial, t_mitral=states[refill].t)


@pytest.fixture(scope="module")
def beats():
    return {dt: beat(dt) for dt in (0.1, 0.05)}


def test_a_beat_goes_through_the_four_phases_in_order(beats):
    _, states = beats[0.05]
    order = [states[0].phase]
    for s in states[1:]:
        if s.phase != order[-1]:
            order.append(s.phase)
    assert order == [FILLING, ISOVOLUMIC_CONTRACTION, EJECTION, ISOVOLUMIC_RELAXATION, FILLING]


def test_isovolumic_phases_hold_the_volume_while_the_pressure_moves(beats):
    _, states = beats[0.05]
    for phase in (ISOVOLUMIC_CONTRACTION, ISOVOLUMIC_RELAXATION):
        held = [s for s in states if s.phase == phase]
        V = np.array([s.volume for s in held])
        p = np.array([s.pressure for s in held])
        assert np.abs(V / held[0].held_volume - 1).max() <= 1e-6
        # the held volume is the one the phase began with
        k = states.index(held[0])
        assert held[0].held_volume == states[k - 1].volume
        assert p.max() - p.min() > 5.0                     # kPa: not a constant
        # and the ventricle's own law holds there: p = E(t) (V − V0)
        for s in held[::50]:
            assert s.pressure == pytest.approx(elastance(s.t) * (s.volume - V0), rel=1e-8)


def test_the_pv_loop_matches_the_circuits_odes_to_first_order(beats):
    """Volumes, pressures and valve times against LSODA on the same circuit: the discrete
    step (backward Euler in V, exact in p_a) is first order, so the volume and pressure
    errors halve with Δt (1e-4 relative at Δt = 0.05 ms); a valve moves at the first step
    end past its event, so within one Δt of LSODA's event time."""
    ref = reference_beat(beats[0.05][0])
    errors = {}
    for dt, (_, states) in beats.items():
        got = summary(states)
        assert got["V_ed"] == pytest.approx(ref["V_ed"], rel=1e-9)
        errors[dt] = {k: abs(got[k] - ref[k]) / abs(ref[k]) for k in ("V_es", "p_max", "p_a_close")}
        for key in ("t_open", "t_close", "t_mitral"):
            assert abs(got[key] - ref[key]) <= dt + 1e-6, (key, got[key], ref[key])
    for key, e in errors[0.05].items():
        assert e < 1e-4, (key, e, ref)
    for key in ("V_es", "p_max"):
        ratio = errors[0.1][key] / errors[0.05][key]
        assert ratio == pytest.approx(2.0, rel=0.15), (key, errors)     # first order in Δt
    # mefx's own numbers of its loop (pv_metrics of the states) against the reference's,
    # also first order (2.4e-5 relative at Δt = 0.05 ms, twice that at 0.1), and a sensible
    # loop: the ejection fraction and pressures of a human left ventricle
    ef_ref = 1 - ref["V_es"] / ref["V_ed"]
    mine = {dt: pv_metrics(records(states)) for dt, (_, states) in beats.items()}
    for key, exact in (("EF", ef_ref), ("peak_pressure_kPa", ref["p_max"])):
        e = {dt: abs(m[key] / exact - 1) for dt, m in mine.items()}
        assert e[0.05] < 1e-4, (key, e)
        assert e[0.1] / e[0.05] == pytest.approx(2.0, rel=0.15), (key, e)
    m = mine[0.05]
    assert m["EDV_mL"] == pytest.approx(ref["V_ed"], rel=1e-9)
    assert 0.5 < m["EF"] < 0.75
    assert 90 * MMHG < m["peak_pressure_kPa"] < 160 * MMHG
    assert m["peak_pressure_mmHg"] == pytest.approx(m["peak_pressure_kPa"] / 0.13332237, rel=1e-6)


def records(states) -> list[dict]:
    """The states as the beat's record rows (what mefx.beat.pv_metrics reads)."""
    return [{"t": s.t, "p": s.pressure, "V": s.volume, "phase": s.phase} for s in states]


def reference_work(circ, t_end=900.0):
    """The loop's work −∮p dV from end-diastole to ``t_end`` on the circuit's own equations,
    not on mefx's steps: over the ejection ∫ p Q dt integrated by LSODA beside the ODEs
    (Q = (p − p_a)/R_c), over the refilling −∫ p dV/dt dt by quad, with the filling law
    p(t) = p_atrial + (p_ed − p_atrial) min(1, (t − t_m)/filling_ms) from the mitral valve's
    opening t_m and V = V0 + p/E(t); the isovolumic legs give nothing. Also the largest
    dp/dt over the contraction and the ejection (the ODE's p = E(t)(V − V0) differentiated:
    E'(t)(V − V0) + E(t) dV/dt), kPa/ms."""
    from scipy.integrate import quad

    wk = circ.windkessel

    def dE(t):
        s = (t - T_ON) / T_TWITCH
        return (E_MAX - E_MIN) * math.pi / T_TWITCH * math.sin(2 * math.pi * s) if 0 <= s <= 1 \
            else 0.0

    def closed(t, y):
        return [0.0, -(y[1] - wk.p_venous) / (wk.R_p * wk.C), 0.0]

    def ejecting(t, y):
        p = elastance(t) * (y[0] - V0)
        Q = (p - y[1]) / wk.R_c
        return [-Q, (Q - (y[1] - wk.p_venous) / wk.R_p) / wk.C, p * Q]

    opens, reverses, mitral = valve_events(circ)

    kw = dict(method="LSODA", rtol=1e-10, atol=1e-10, max_step=0.5)
    V_ed = V0 + circ.p_ed / E_MIN
    p_a_on = wk.p_venous + (P_A0 - wk.p_venous) * math.exp(-T_ON / wk.tau)
    ivc = solve_ivp(closed, (T_ON + 1e-9, t_end), [V_ed, p_a_on, 0.0], events=opens, **kw)
    ej = solve_ivp(ejecting, (ivc.t[-1], t_end), ivc.y[:, -1], events=reverses,
                   dense_output=True, **kw)
    ivr = solve_ivp(closed, (ej.t[-1], t_end), ej.y[:, -1], events=mitral, **kw)
    t_m, p_at, ramp = ivr.t[-1], circ.p_atrial, circ.filling_ms

    def p_fill(t):
        return p_at + (circ.p_ed - p_at) * min(1.0, (t - t_m) / ramp)

    def power(t):
        dp = (circ.p_ed - p_at) / ramp if t < t_m + ramp else 0.0
        E = elastance(t)
        return -p_fill(t) * (dp / E - p_fill(t) * dE(t) / E ** 2)

    kinks = [x for x in (T_ON + T_TWITCH, t_m + ramp) if t_m < x < t_end]
    refill, _ = quad(power, t_m, t_end, points=kinks, epsabs=0, epsrel=1e-12, limit=200)
    t_ivc = np.linspace(T_ON, ivc.t[-1], 2001)
    rise = [dE(t) * (V_ed - V0) for t in t_ivc]
    t_ej = np.linspace(ej.t[0], ej.t[-1], 20001)
    V, p_a = ej.sol(t_ej)[:2]
    E = np.array([elastance(t) for t in t_ej])
    Q = (E * (V - V0) - p_a) / wk.R_c
    rise_ej = np.array([dE(t) for t in t_ej]) * (V - V0) - E * Q
    return {"ejection": ej.y[2, -1], "refilling": refill, "t_mitral": t_m,
            "dpdt_max": max(max(rise), rise_ej.max())}


def test_stroke_work_and_dpdt_max_of_the_loop_against_the_circuits_equations(beats):
    """mefx's stroke work (pv_metrics: −∫p dV from end-diastole, trapezoid over the steps)
    against reference_work (the ejection's ∫ p Q dt by LSODA, the refilling's −∫ p dV by
    quad on the filling law): 1.3e-4 relative at Δt = 0.05 ms, 3.4e-4 at 0.1 (first order:
    the valves move at a step's end). The refilling gives back 5 % of the ejection's work
    (the loop closes on the way to p_ed). dP/dt max against the ODE's largest dp/dt
    (kPa/ms = 1000 kPa/s): 2.6e-4 relative at Δt = 0.05 ms, 5.3e-4 at 0.1."""
    ref = reference_work(beats[0.05][0])
    work = ref["ejection"] + ref["refilling"]
    assert ref["ejection"] > 0 > ref["refilling"] > -0.1 * ref["ejection"]
    mine = {dt: pv_metrics(records(states)) for dt, (_, states) in beats.items()}
    e = {dt: abs(m["stroke_work_mJ"] / work - 1) for dt, m in mine.items()}
    print(f"\nstroke work: reference {work:.6g} mJ (ejection {ref['ejection']:.6g}, refilling "
          f"{ref['refilling']:.6g}); relative error {e}")
    assert e[0.05] < 3e-4 and e[0.1] > 1.5 * e[0.05], e
    d = {dt: abs(m["dPdt_max_kPa_per_s"] / (1000.0 * ref["dpdt_max"]) - 1)
         for dt, m in mine.items()}
    print(f"dP/dt max: reference {1000 * ref['dpdt_max']:.6g} kPa/s; relative error {d}")
    assert d[0.05] < 1e-3, d


def test_residual_interface_agrees_with_step():
    """A coupled solver with p as its own unknown: target() gives the step's equation and
    accept() the state; the same as step() with the volume callable."""
    circ = Circulation()
    _, states = beat(0.1, t_end=420.0)
    state = next(s for s in states if s.phase == EJECTION)
    dt, E = 0.1, elastance(state.t + 0.1)
    target = circ.target(state, dt)
    # Newton on r(p, V(p)) with dV/dp = 1/E
    p = state.pressure
    for _ in range(5):
        V = V0 + p / E
        p -= target.residual(p, V) / (target.dr_dp + target.dr_dV / E)
    mine = circ.accept(state, target, p, V0 + p / E)
    theirs = circ.step(state, dt, lambda q: V0 + q / E)
    assert mine.phase == theirs.phase == EJECTION
    assert mine.pressure == pytest.approx(theirs.pressure, rel=1e-9)


def test_a_volume_that_is_not_a_number_stops_with_the_phase_and_time():
    circ = Circulation()
    state = circ.initial_state(lambda p: 100.0 + p, P_A0)
    with pytest.raises(CirculationError, match=r"filling at t = 1 ms"):
        circ.step(state, 1.0, lambda p: math.nan)


# -- the closed loop of the circulation package (optional) --------------------------------
def test_regazzoni_loop_through_mefx_is_the_packages_own_run(tmp_path):
    """The package's own elastance ventricle, given to the loop as volume(p) (its inverse),
    one beat at Δt = 1 ms: V_LV and p_LV equal the package's own forward-Euler run (which
    calls p_LV(V) directly) to 1e-8, and the root logger is left as it was."""
    pytest.importorskip("circulation")
    import logging

    from circulation.regazzoni2020 import Regazzoni2020

    from mefx.circulation.regazzoni import RegazzoniLoop

    root = logging.getLogger()
    saved = (list(root.handlers), root.level)
    for h in saved[0]:
        root.removeHandler(h)                        # an unconfigured root, as in a script
    try:
        loop = RegazzoniLoop(tmp_path / "mefx")
        assert root.handlers == [] and root.level == saved[1]
        own = Regazzoni2020(outdir=tmp_path / "own")
        assert root.handlers != []                   # the package alone configures it
    finally:
        for h in list(root.handlers):
            root.removeHandler(h)
        for h in saved[0]:
            root.addHandler(h)
        root.setLevel(saved[1])
    assert (tmp_path / "mefx" / "parameters.json").is_file()
    history = own.solve(num_beats=1, dt=1e-3, method="forward_euler")
    V0 = own.parameters["chambers"]["LV"]["V0"]
    steps = len(history["time"]) - 1
    V, p, phases = [loop.volume], [], []
    for n in range(steps):
        E = own._E_LV(n * 1e-3)                                  # mmHg/mL
        pressure, phase = loop.step(1.0, lambda q: V0 + (q / MMHG) / E)
        V.append(loop.volume)
        p.append(pressure / MMHG)
        phases.append(phase)
    assert np.allclose(V, history["V_LV"], rtol=1e-8, atol=0)
    assert np.allclose(p, history["p_LV"][1:], rtol=1e-8, atol=1e-8)   # [0]: before any step
    assert {EJECTION, FILLING} <= set(phases)
    assert max(V) - min(V) > 40.0                                 # mL: it beats


def test_a_scaled_windkessel_gives_the_same_pressures_for_a_scaled_ventricle():
    """Volumes × k with the load scaled by k: the same pressures and phases, volumes × k
    (to round-off) — how the human defaults serve a small ventricle."""
    k = 1 / 48
    wk = Windkessel().scaled(k)
    assert wk.tau == pytest.approx(WK.tau, rel=1e-14)
    runs = []
    for circ, scale in ((Circulation(), 1.0), (Circulation(windkessel=wk), k)):
        state = circ.initial_state(lambda p: scale * (V0 + p / elastance(0.0)), P_A0)
        out = [state]
        for n in range(1, 6001):
            state = circ.step(state, 0.1, lambda p, E=elastance(0.1 * n): scale * (V0 + p / E))
            out.append(state)
        runs.append(out)
    for a, b in zip(*runs):
        assert a.phase == b.phase
        assert b.pressure == pytest.approx(a.pressure, rel=1e-7, abs=1e-9)
        assert b.volume == pytest.approx(k * a.volume, rel=1e-9)
    with pytest.raises(CirculationError, match=r"windkessel\.scaled\.volume_ratio"):
        WK.scaled(0.0)


def test_a_beat_resumed_from_a_saved_state_is_the_same_beat():
    """The state is a frozen dataclass of numbers: through JSON and back, the rest of the
    beat is the uninterrupted one, bit for bit."""
    import dataclasses
    import json

    circ = Circulation()
    _, states = beat(0.1, t_end=450.0)                       # mid-ejection
    mid = next(s for s in states if s.phase == EJECTION and s.t > 400)
    back = CirculationState(**json.loads(json.dumps(dataclasses.asdict(mid))))
    for f in dataclasses.fields(mid):
        x, y = getattr(mid, f.name), getattr(back, f.name)
        assert x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y)), f.name
    a, b = mid, back
    for n in range(1, 3001):
        V = lambda p, E=elastance(mid.t + 0.1 * n): V0 + p / E       # noqa: E731
        a, b = circ.step(a, 0.1, V), circ.step(b, 0.1, V)
        assert (a.pressure, a.volume, a.phase, a.p_arterial) == (b.pressure, b.volume, b.phase,
                                                                  b.p_arterial)
    assert a.phase == FILLING                                 # it went on through relaxation


@pytest.mark.parametrize("after", [1.0, 0.7])
def test_a_contraction_too_weak_to_eject_never_ejects(after):
    """E_max = 3 E_min: the pressure never reaches p_a and the volume stays held through
    the twitch. Back at E_min the pressure is p_ed again (> p_atrial: the mitral valve
    stays shut); a ventricle that relaxes further (E → 0.7 E_min after the twitch) falls
    below p_atrial and refills."""
    circ = Circulation()

    def E(t):
        s = (t - T_ON) / T_TWITCH
        if s > 1:
            return after * E_MIN
        return E_MIN * (1 + 2.0 * (math.sin(math.pi * s) ** 2 if 0 <= s else 0.0))

    state = circ.initial_state(lambda p: V0 + p / E(0.0), P_A0)
    phases, held, p_max = [state.phase], [], 0.0
    for n in range(1, 9001):
        state = circ.step(state, 0.1, lambda p, e=E(0.1 * n): V0 + p / e)
        if state.phase != phases[-1]:
            phases.append(state.phase)
        if state.phase == ISOVOLUMIC_CONTRACTION:
            held.append(state.volume)
        p_max = max(p_max, state.pressure)
    assert p_max == pytest.approx(3 * circ.p_ed, rel=1e-6)
    assert np.ptp(held) <= 1e-6 * held[0]
    if after == 1.0:
        assert phases == [FILLING, ISOVOLUMIC_CONTRACTION]
        assert state.pressure == pytest.approx(circ.p_ed, rel=1e-9)
    else:
        assert phases == [FILLING, ISOVOLUMIC_CONTRACTION, FILLING]
        assert state.volume == pytest.approx(V0 + circ.p_ed / (after * E_MIN), rel=1e-9)


@pytest.mark.parametrize("phase, p_arterial", [(EJECTION, 0.5), (ISOVOLUMIC_CONTRACTION, 20.0)])
def test_the_bordered_newton_solves_the_phase_equation_of_the_plain_solid(phase, p_arterial):
    """One step of the passive ventricle (Land 2015 problem 2's Guccione, the base fixed)
    with the cavity pressure an unknown of the solid's Newton (mefx.circulation.monolithic):
    a plain solid solved separately at the pressure it returns has its volume, and that
    (p, V) solves the step's equation (ejection into a Windkessel; a held volume 2 % above
    the start) to the tolerance, while p moved from the start."""
    from mefx.circulation.monolithic import MonolithicStep
    from mefx.feedback import solid_fibres
    from mefx.geometry.ventricle import CavityVolume, LeftVentricle
    from mefx.solid import CardiacModel, Fixed, Guccione, Pressure, Solid, SolverPolicy

    lv = LeftVentricle(h=0.4)
    domain = lv.domain()
    policy = SolverPolicy(rtol=1e-10, modified_max_it=4, max_cuts=10)

    def solid():
        return Solid(domain, CardiacModel(Guccione(10.0, 1.0, 1.0, 1.0)),
                     [Pressure("endocardium", 1.0), Fixed("base")], policy,
                     fibres=solid_fibres(lv.fibres(), domain.mesh))

    s = solid()
    s.solve(1.0)                                             # filled to 1 kPa
    s.accept_converged()
    cavity = CavityVolume(domain, s.u)
    V0 = cavity()
    circ = Circulation(WK.scaled(V0 / 120.0), volume_rtol=1e-10)
    start = CirculationState(0.0, phase, 1.0, V0, p_arterial, held_volume=1.02 * V0)
    new, report = MonolithicStep(s, cavity, circ).step(start, 5.0)
    assert new.phase == phase and report.solves == 1 and report.iterations <= 15
    assert abs(new.pressure - 1.0) > 5e-3                    # the pressure is an unknown
    plain = solid()
    plain.solve(new.pressure)
    V = CavityVolume(domain, plain.u)()
    assert V == pytest.approx(new.volume, rel=1e-8)
    target = circ.target(start, 5.0)
    assert abs(target.residual(new.pressure, V)) <= 1e-7 * V0
    if phase == EJECTION:
        assert new.flow > 0 and new.p_arterial > start.p_arterial
    s.close()
    plain.close()
