"""CellML cell models: read by myokit, converted by gotranx, compiled like any .ode.

Checked two ways: a CellML file written from the shipped TP06 .ode runs the same beat as
the .ode itself, and a CellML file written elsewhere (Beeler–Reuter 1977, from myokit's
shipped model, exported by myokit) runs the beat that myokit's independent reading of it
gives (its own right-hand side, integrated by LSODA)."""

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mefx.cells import OdeModel, integrate
from mefx.cells.ode import CellModelError, resolve
from test_cells import TP06, first_beat


def test_a_cellml_export_of_tp06_beats_as_the_ode_file(tmp_path):
    from gotranx.myokit import gotran_to_cellml
    import gotranx

    cellml = tmp_path / "tp06.cellml"
    gotran_to_cellml(gotranx.load_ode(resolve(TP06)), cellml)
    via_cellml, direct = OdeModel.load(cellml), OdeModel.load(TP06)
    assert via_cellml.state_names == direct.state_names
    assert set(via_cellml.kernel.rush_larsen) == set(direct.kernel.rush_larsen)
    stim = lambda t: 52.0 if t < 1.0 else 0.0  # noqa: E731
    _, a = integrate(via_cellml, 0.02, 400.0, stim)
    _, b = integrate(direct, 0.02, 400.0, stim)
    assert max(np.abs(a[k] - b[k]).max() / max(np.abs(b[k]).max(), 1e-300) for k in b) < 1e-9
    assert a["V"].max() > 30


BEELER_REUTER = Path(__import__("myokit").__file__).parent / "_bin/beeler-1977.mmt"


@pytest.fixture(scope="module")
def beeler_reuter_cellml(tmp_path_factory):
    """Beeler–Reuter 1977 as CellML written by myokit (not by gotranx): the model myokit
    ships in its wheel, its pacing (a 1 ms pulse, here from t = 10 ms) folded into the file
    by myokit's exporter."""
    import myokit
    import myokit.formats
    import myokit.pacing

    model, _, _ = myokit.load(str(BEELER_REUTER))
    protocol = myokit.pacing.blocktrain(period=1000.0, duration=1.0, offset=10.0)
    path = tmp_path_factory.mktemp("br") / "br-1977.cellml"
    myokit.formats.exporter("cellml").model(str(path), model, protocol=protocol)
    return path


END = 400.0     # ms: past the first beat's 90 % repolarisation


def myokit_right_hand_side(m):
    """``f(t, y)``: the model's derivatives as myokit reads them, its equations in its
    solvable order written out as Python by myokit's own expression writer.
    ``m.evaluate_derivatives`` walks the same expression trees node by node (~4 ms a call,
    ~20 s of LSODA here); this is the same arithmetic at ~4 µs, checked against it."""
    import math

    import myokit

    w = myokit.python_writer()
    ids = {}

    def ident(lhs):
        key = ("d" if isinstance(lhs, myokit.Derivative) else "v", lhs.var().qname())
        return ids.setdefault(key, f"{key[0]}{len(ids)}")

    w.set_lhs_function(ident)
    states = [ident(myokit.Name(v)) for v in m.states()]
    time = next(v for v in m.variables(deep=True) if v.binding() == "time")
    body = [f"    {', '.join(states)}, = y", f"    {ident(myokit.Name(time))} = t"]
    for group in m.solvable_order().values():
        for eq in group:
            var = eq.lhs.var()
            if var.binding() or (isinstance(eq.lhs, myokit.Name) and var.is_state()):
                continue                          # given: the time and the state
            body.append(f"    {w.ex(eq.lhs)} = {w.ex(eq.rhs)}")
    derivatives = (ident(myokit.Derivative(myokit.Name(v))) for v in m.states())
    body.append(f"    return [{', '.join(derivatives)}]")
    scope = {"math": math}
    exec("def f(t, y):\n" + "\n".join(body), scope)   # noqa: S102
    return scope["f"]


@pytest.mark.slow
def test_beeler_reuter_from_cellml_beats_as_myokit_reads_it(beeler_reuter_cellml):
    """V against LSODA on myokit's own derivatives of the same file. Rush–Larsen
    converges at first order: halving Δt halves the peak's error, and 90 %
    repolarisation is within 0.1 ms."""
    import myokit

    m = myokit.formats.importer("cellml").model(str(beeler_reuter_cellml))
    names = [v.name() for v in m.states()]
    iv = names.index("V")

    f = myokit_right_hand_side(m)
    y0 = m.initial_values(as_floats=True)
    pieces, t0 = [], 0.0
    for t1, step in ((9.9, 1.0), (12.5, 0.005), (END, 0.5)):     # the pulse is 10-11 ms
        r = solve_ivp(f, (t0, t1), y0, method="LSODA", rtol=1e-9, atol=1e-10, max_step=step,
                      dense_output=True)
        assert r.success
        pieces.append(r)
        y0, t0 = r.y[:, -1], t1
    for p in pieces:                      # f is myokit's evaluate_derivatives, on the way
        for t, y in zip(p.t[::100], p.y.T[::100]):
            np.testing.assert_allclose(f(t, y), m.evaluate_derivatives(list(y), inputs={"time": t}),
                                       rtol=1e-13, atol=0)
    t_ref = np.arange(0.0, END, 0.001)
    v_ref = np.concatenate([p.sol(t_ref[(t_ref >= p.t[0]) & (t_ref < p.t[-1] + 1e-12)])[iv]
                            for p in pieces])[: len(t_ref)]
    model = OdeModel.load(beeler_reuter_cellml)
    assert model.kernel.initial["V"] == pytest.approx(m.initial_values(as_floats=True)[iv])
    rest = model.kernel.initial["V"]
    peak_ref, t90_ref = first_beat(t_ref[: len(v_ref)], v_ref, rest)
    errors = []
    for dt in (0.01, 0.005):
        t, y = integrate(model, dt, END)
        peak, t90 = first_beat(t, y["V"], rest)
        errors.append((abs(peak - peak_ref), abs(t90 - t90_ref)))
    print(f"BR1977: reference peak {peak_ref:.3f} mV, t90 {t90_ref:.3f} ms; errors {errors}")
    assert peak_ref > 20 and 250 < t90_ref < END - 50
    ratio = errors[0][0] / errors[1][0]
    assert ratio == pytest.approx(2.0, abs=0.5)     # first order: halving Δt halves the error
    assert errors[1][0] < 0.2 and max(e[1] for e in errors) < 0.1


def test_an_unreadable_cellml_file_is_one_line_naming_it(tmp_path):
    bad = tmp_path / "broken.cellml"
    bad.write_text("<model>not cellml</model>")
    with pytest.raises(CellModelError, match=r"broken.cellml: cannot be parsed"):
        OdeModel.load(bad)
