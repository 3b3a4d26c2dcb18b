"""The beating ventricle's wiring (issue 23), each against a truth computed without the beat
loop: with the feedback ``none`` the EP equals the EP run alone on the fixed ventricle; the
isovolumic contraction holds the cavity volume (recomputed from the solid's state by a
separately compiled cavity integral) while the pressure rises; an unactivated ventricle
filled to Land et al. 2015 problem 2's pressure through the circulation equals the plain
solid's answer to that problem (and the published apex within the coarse mesh's error).

All on a coarse ventricle (h = 0.4 cm: 227 EP nodes, 4 187 solid dofs; at h = 0.5 cm
Newton stalls near 2.7 kPa on problem 2: the curved cells are too poor there)."""

from dataclasses import replace

import numpy as np
import pytest
import ufl


from mefx.beat import Beat, BeatSetup, pv_metrics
from mefx.beat.loop import _Built, stimuli
from mefx.circulation import Circulation, CirculationError, Windkessel
from mefx.geometry.ventricle import LeftVentricle, cavity_volume

LV = LeftVentricle(h=0.4)


def short(feedback="none", **kw) -> BeatSetup:
    kw.setdefault("circulation", Circulation(Windkessel().scaled(LV.cavity_volume() / 120),
                                             filling_ms=2.0, volume_rtol=5e-7))
    return BeatSetup(LV, feedback=feedback, **kw)


def test_feedback_none_EP_equals_the_EP_alone_on_the_fixed_ventricle():
    """2 ms (40 EP steps, 2 solid steps) from an endocardial stimulus at t = 0 while the
    cavity fills: u and every TP06 state equal the EP run alone (a Simulation with the
    tissue's fibre tensor, no solid) to 1e-12, though the solid moved."""
    from mefx.cells import OdeModel
    from mefx.coupling import ElectroSetup, Simulation
    from mefx.feedback import solid_fibres

    setup = short("none", duration=2.0, stimulus_ms=0.0)
    with Beat(setup) as beat:
        out = beat.run()
        assert out["stopped"] is None, out["stopped"]
        assert out["record"][-1]["V"] > 1.05 * out["record"][0]["V"]      # it did fill
        assert out["record"][-1]["lambda_max"] > 1.01
        beat_u = beat.sim.u.x.array.copy()
        beat_states = {k: f.x.array.copy() for k, f in beat.sim.states.items()}
    domain = LV.domain()
    f = solid_fibres(LV.fibres(), domain.mesh)[0]
    t = setup.tissue
    D = t.d_t * ufl.Identity(3) + (t.d_l - t.d_t) * ufl.outer(f, f)
    alone = Simulation(ElectroSetup(geometry=_Built(domain), ionic=OdeModel.load(setup.ionic_model),
                                    diffusion=D, dt=setup.dt, stimuli=stimuli(setup)))
    alone.run(setup.duration)
    assert alone.n == 40
    assert np.abs(alone.u.x.array - beat_u).max() <= 1e-12
    assert alone.u.x.array.max() > 0.0                # the endocardium is excited
    for k, f in alone.states.items():
        np.testing.assert_allclose(beat_states[k], f.x.array, rtol=1e-12, atol=1e-15, err_msg=k)
    alone.close()


@pytest.fixture(scope="module")
def contraction():
    """50 ms, the wall excited at 2 ms (apex to base), the solid every 5 ms (about a
    minute: T_a rises from 30 ms on)."""
    setup = short("none", duration=50.0, stimulus_ms=2.0, mech_every=100,
                  excite="wall-apex-to-base")
    with Beat(setup) as beat:
        out = beat.run()
        out["final_volume"] = cavity_volume(beat.domain, beat.solid.displacement())
    return out


@pytest.mark.long
def test_isovolumic_contraction_holds_the_volume_while_the_pressure_rises(contraction):
    out = contraction
    assert out["stopped"] is None, out["stopped"]
    rec = out["record"]
    ivc = [r for r in rec if r["phase"] == "isovolumic contraction"]
    assert len(ivc) >= 6
    held = ivc[0]["V"]
    V = np.array([r["V"] for r in ivc])
    p = np.array([r["p"] for r in ivc])
    assert np.abs(V / held - 1).max() <= 1e-6
    assert p.max() - p.min() > 0.3                   # kPa: the pressure moves
    assert np.all(np.diff(p) > -1e-9)                # and only up while T_a rises
    if rec[-1]["phase"] == "isovolumic contraction":  # recomputed from the state itself
        assert abs(out["final_volume"] / held - 1) <= 1e-6
    m = pv_metrics(rec)
    assert m["EDV_mL"] == pytest.approx(held, rel=1e-6)


@pytest.mark.long
def test_unactivated_ventricle_filled_to_land_problem2_equals_the_plain_solid():
    """Land 2015 problem 2 (Guccione C = 10 kPa, b = 1, the base fixed, 10 kPa on the
    endocardium) through the beat: no tension (T_ref = 0), the circulation's filling ramp
    to p_ed = 10 kPa over 10 ms; the state equals one Solid solve of the problem."""
    from mefx.solid import ActiveStress, CardiacModel, Fixed, Guccione, Pressure, Solid

    material = Guccione(10.0, 1.0, 1.0, 1.0)
    circ = Circulation(Windkessel().scaled(LV.cavity_volume() / 120), p_ed=10.0,
                       filling_ms=10.0, volume_rtol=5e-7)
    setup = BeatSetup(LV, material=material, circulation=circ, duration=10.0, stimulus_ms=5.0,
                      stimulus_amplitude=0.0, mech_every=40,
                      contraction_parameters=(("Tref", 0.0),))
    with Beat(setup) as beat:
        out = beat.run()
        assert out["stopped"] is None, out["stopped"]
        assert out["record"][-1]["p"] == pytest.approx(10.0, rel=1e-14)
        assert np.all(beat.Ta == 0.0)
        apex = beat.solid.deformed(np.array([[0.0, 0.0, -1.7]]))[0, 2]
        u_beat = beat.solid.displacement().x.array.copy()
        V_beat = out["record"][-1]["V"]
    domain = LV.domain()
    from mefx.feedback import solid_fibres
    plain = Solid(domain, CardiacModel(material, ActiveStress("fibre")),
                  [Fixed("base"), Pressure("endocardium", 10.0)], replace(setup.policy, steps=5),
                  fibres=solid_fibres(LV.fibres(), domain.mesh))
    plain.solve(1.0)
    u = plain.displacement().x.array
    assert np.abs(u - u_beat).max() <= 1e-7 * np.abs(u).max()
    assert V_beat == pytest.approx(cavity_volume(domain, plain.displacement()), rel=1e-8)
    # the published endocardial apex, -26.61 mm (Land et al. 2015), within this mesh's error
    assert apex == pytest.approx(-2.661, rel=0.03)
    plain.close()


def test_impossible_input_is_refused_naming_the_field():
    with pytest.raises(CirculationError, match="windkessel.R_c"):
        Windkessel(R_c=-1.0)
    with pytest.raises(ValueError, match="beat.feedback"):
        BeatSetup(LV, feedback="sad+")
    with pytest.raises(ValueError, match="beat.duration"):
        BeatSetup(LV, duration=10.5, mech_every=20, stimulus_ms=1.0)


def test_a_pressure_that_inverts_cells_stops_the_beat_naming_phase_and_time():
    circ = Circulation(Windkessel().scaled(LV.cavity_volume() / 120), p_ed=5000.0,
                       filling_ms=1.0, volume_rtol=5e-7)
    setup = short("none", circulation=circ, duration=2.0, stimulus_ms=1.0,
                  policy=replace(BeatSetup().policy, max_cuts=2))
    with Beat(setup) as beat:
        out = beat.run()
    assert out["stopped"] is not None
    msg = out["stopped"]["message"]
    assert "filling at t = " in msg and ("inverts cells" in msg or "cannot carry" in msg), msg


@pytest.mark.long
def test_reproduce_lv_beat_writes_every_feedback_with_its_numbers_and_figures(tmp_path):
    """``mefx reproduce lv-beat`` at its test size (60 ms, h = 0.4 cm): one run per feedback,
    results.json with the PV numbers and the maps' differences, both figures."""
    import json

    from mefx.beat import FEEDBACKS
    from mefx.experiments import reproduce
    from mefx.experiments.modes import Mode

    reproduce("lv-beat", tmp_path, mode=Mode("tiny", n=10), workers=1, progress=False)
    res = json.loads((tmp_path / "lv-beat" / "results.json").read_text())
    assert res["failed"] == [], res["notes"]
    assert sorted(r["feedback"] for r in res["runs"]) == sorted(FEEDBACKS)
    for r in res["runs"]:
        assert r["stopped"] is None, r["stopped"]
        assert r["EDV_mL"] > LV.cavity_volume()            # filled from the unloaded cavity
        assert r["maps"]["activation"]["fraction"] == 1.0   # the whole wall excited
    assert set(res["map_differences"]) == {"geometric", "sad", "sac", "sad-sac"}
    for f in ("pv_loops.png", "pressure_volume_time.png"):
        assert (tmp_path / "lv-beat" / f).stat().st_size > 1000
    assert "lv-beat" in (tmp_path / "report.md").read_text()
