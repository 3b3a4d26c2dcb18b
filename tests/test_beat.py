"""The beating ventricle's wiring (issue 23), each against a truth computed without the beat
loop: with the feedback ``none`` the EP equals the EP run alone on the fixed ventricle; the
isovolumic contraction holds the cavity volume (recomputed from the solid's state by a
separately compiled cavity integral) while the pressure rises; an unactivated ventricle
filled to Land et al. 2015 problem 2's pressure through the circulation equals the plain
solid's answer to that problem (and the published apex within the coarse mesh's error).

All on a coarse ventricle (h = 0.4 cm: 227 EP nodes, 4 187 solid dofs; at h = 0.5 cm
Newton stalls near 2.7 kPa on problem 2: the curved cells are too poor there). A beat
saved mid-ejection resumes to the same loop; serial, 2 and 4 ranks give the same one; the
cavity pressure as an unknown of the solid's Newton (the default) gives the secant's."""

import json
import math
from dataclasses import replace
from pathlib import Path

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


def ep_alone(setup: BeatSetup, domain):
    """The EP of ``setup`` run alone on ``domain`` (a Simulation with the tissue's fibre
    tensor of the domain's own fibres, no solid), to the setup's duration."""
    from mefx.cells import OdeModel
    from mefx.coupling import ElectroSetup, Simulation
    from mefx.feedback import solid_fibres

    f = solid_fibres(setup.ventricle.fibres(), domain.mesh)[0]
    t = setup.tissue
    D = t.d_t * ufl.Identity(3) + (t.d_l - t.d_t) * ufl.outer(f, f)
    alone = Simulation(ElectroSetup(geometry=_Built(domain), ionic=OdeModel.load(setup.ionic_model),
                                    diffusion=D, dt=setup.dt, stimuli=stimuli(setup)))
    alone.run(setup.duration)
    return alone


def test_feedback_none_EP_equals_the_EP_alone_on_the_fixed_ventricle():
    """2 ms (40 EP steps, 2 solid steps) from an endocardial stimulus at t = 0 while the
    cavity fills: u and every TP06 state equal the EP run alone (a Simulation with the
    tissue's fibre tensor, no solid) to 1e-12, though the solid moved."""
    setup = short("none", duration=2.0, stimulus_ms=0.0)
    with Beat(setup) as beat:
        out = beat.run()
        assert out["stopped"] is None, out["stopped"]
        volumes = [r["cavity_volume_mL"] for r in out["record"]]
        assert volumes[-1] > 1.05 * volumes[0]                                   # it did fill
        assert out["record"][-1]["lambda_max"] > 1.01
        beat_u = beat.sim.u.x.array.copy()
        beat_states = {k: f.x.array.copy() for k, f in beat.sim.states.items()}
    alone = ep_alone(setup, LV.domain())
    assert alone.n == 40
    assert np.abs(alone.u.x.array - beat_u).max() <= 1e-12
    assert alone.u.x.array.max() > 0.0                # the endocardium is excited
    for k, f in alone.states.items():
        np.testing.assert_allclose(beat_states[k], f.x.array, rtol=1e-12, atol=1e-15, err_msg=k)
    alone.close()


@pytest.fixture(scope="module")
def contraction():
    """50 ms, the wall excited at 2 ms (apex to base), the solid every 5 ms (10 s: T_a
    rises from 30 ms on)."""
    setup = short("none", duration=50.0, stimulus_ms=2.0, mech_every=100,
                  excite="wall-apex-to-base")
    with Beat(setup) as beat:
        out = beat.run()
        out["final_volume"] = cavity_volume(beat.domain, beat.solid.displacement())
    return out


def test_isovolumic_contraction_holds_the_volume_while_the_pressure_rises(contraction):
    out = contraction
    assert out["stopped"] is None, out["stopped"]
    rec = out["record"]
    ivc = [r for r in rec if r["phase"] == "isovolumic contraction"]
    assert len(ivc) >= 6
    held = ivc[0]["cavity_volume_mL"]
    V = np.array([r["cavity_volume_mL"] for r in ivc])
    p = np.array([r["cavity_pressure_kPa"] for r in ivc])
    assert np.abs(V / held - 1).max() <= 1e-6
    # kPa: the pressure moves, by 0.270 with the rate in the solid (the default), by 0.606
    # with λ alone (land-no-rate; measured 2026-12-25): the distortions resist the fibres'
    # shortening, T_a max 3.66 vs 8.63 kPa. The bound was 0.3 when λ alone was the model;
    # the band holds the default's 0.27 and fails λ alone (or no contraction).
    assert 0.2 < p.max() - p.min() < 0.4
    assert np.all(np.diff(p) > -1e-9)                # and only up while T_a rises
    if rec[-1]["phase"] == "isovolumic contraction":  # recomputed from the state itself
        assert abs(out["final_volume"] / held - 1) <= 1e-6
    m = pv_metrics(rec)
    assert m["EDV_mL"] == pytest.approx(held, rel=1e-6)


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
        assert out["record"][-1]["cavity_pressure_kPa"] == pytest.approx(10.0, rel=1e-14)
        assert np.all(beat.Ta == 0.0)
        apex = beat.solid.deformed(np.array([[0.0, 0.0, -1.7]]))[0, 2]
        u_beat = beat.solid.displacement().x.array.copy()
        V_beat = out["record"][-1]["cavity_volume_mL"]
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


def test_a_beat_stopped_mid_ejection_resumes_to_the_same_loop(tmp_path):
    """A beat saved mid-ejection (its state written to a folder as a checkpoint) and
    continued in a new Beat from that folder gives the same loop as the run that went on,
    bit for bit up to 1e-10 (both drop the solid's factorisation at the checkpoint: the
    chord Newton's path is part of the arithmetic). ``sad+sac``: D of the solid's state
    and the SAC in the EP, so every part of the state must come back (with the rate in the
    solid: the distortions and the inputs of the last step's T_a(F), which D reads). The
    aortic valve opens at 110 ms (by 100 ms with λ alone)."""
    setup = short("sad+sac", duration=160.0, stimulus_ms=2.0, mech_every=200,
                  excite="wall-apex-to-base")
    with Beat(setup) as whole:
        whole.run(until=140.0)
        assert whole.record[-1]["phase"] == "ejection"
        assert whole.record[-3]["phase"] == "ejection"           # well into it
        whole.save(tmp_path / "cut")
        out = whole.run()
        u_whole, v_whole = whole.solid.state.x.array.copy(), whole.sim.u.x.array.copy()
    with Beat(setup) as resumed:
        resumed.load(tmp_path / "cut")
        assert len(resumed.record) == 15 and resumed.sim.t == pytest.approx(140.0)
        again = resumed.run()
        u_again, v_again = resumed.solid.state.x.array, resumed.sim.u.x.array
    assert again["stopped"] is None and out["stopped"] is None
    a, b = out["record"], again["record"]
    assert [r["t_ms"] for r in a] == [r["t_ms"] for r in b] and len(a) == 17
    for key in ("cavity_pressure_kPa", "cavity_volume_mL", "arterial_pressure_kPa",
                "outflow_mL_per_ms", "lambda_max", "T_a_max"):
        x, y = np.array([r[key] for r in a]), np.array([r[key] for r in b])
        assert np.abs(x - y).max() <= 1e-10 * np.abs(x).max(), key
    assert b[-1]["cavity_volume_mL"] < b[-3]["cavity_volume_mL"]            # still ejecting after it
    assert np.abs(u_whole - u_again).max() <= 1e-10 * np.abs(u_whole).max()
    assert np.abs(v_whole - v_again).max() <= 1e-10 * np.abs(v_whole).max()
    assert again["maps"]["activation"] == out["maps"]["activation"]


@pytest.mark.slow
def test_a_reproduction_case_killed_mid_beat_goes_on_from_its_checkpoint(tmp_path,
                                                                         monkeypatch):
    """``lv_beat.case`` saves the beat every ``checkpoint_ms``; killed after a save (here:
    the save raises KeyboardInterrupt once it is written), the case's rerun — its folder
    emptied by the sweep but for ``resume/`` — loads it and ends with the record of the run
    never killed (which saved at the same times), to 1e-10."""
    from mefx.experiments import lv_beat
    from mefx.experiments.sweep import _empty

    params = {"feedback": "sac", "h": 0.4, "mech_every": 200, "duration": 40.0,
              "stimulus_ms": 2.0, "checkpoint_ms": 20.0}
    whole = lv_beat.case(params, tmp_path / "whole")
    assert whole["resumed_at_ms"] is None

    save = lv_beat._checkpoint

    def save_then_die(beat, folder):
        save(beat, folder)
        raise KeyboardInterrupt
    monkeypatch.setattr(lv_beat, "_checkpoint", save_then_die)
    with pytest.raises(KeyboardInterrupt):
        lv_beat.case(params, tmp_path / "killed")
    monkeypatch.setattr(lv_beat, "_checkpoint", save)
    _empty(tmp_path / "killed")                  # what the sweep does before the rerun
    assert [p.name for p in (tmp_path / "killed").iterdir()] == ["resume"]
    again = lv_beat.case(params, tmp_path / "killed")
    assert again["resumed_at_ms"] == pytest.approx(20.0)
    assert len(again["record"]) == len(whole["record"]) == 5
    for a, b in zip(again["record"], whole["record"]):
        assert a["phase"] == b["phase"]
        for k in ("t_ms", "cavity_pressure_kPa", "cavity_volume_mL", "arterial_pressure_kPa",
                  "lambda_max", "T_a_max"):
            assert a[k] == pytest.approx(b[k], rel=1e-10, abs=1e-14), k
    assert again["maps"] == whole["maps"]


@pytest.mark.long
def test_the_monolithic_step_equals_the_secant_over_whole_solid_solves():
    """The cavity pressure as an unknown of the solid's Newton (the bordered system, dV/du
    from the derivative of the cavity form) against the circulation's secant over whole
    solid solves (V(p) by the plain solid): the same filling and isovolumic contraction,
    p and V to 1e-6, both converged to volume_rtol 1e-10."""
    circ = Circulation(Windkessel().scaled(LV.cavity_volume() / 120), filling_ms=2.0,
                       volume_rtol=1e-10)
    runs = {}
    for coupling in ("monolithic", "secant"):
        setup = short("none", duration=60.0, stimulus_ms=2.0, mech_every=200, circulation=circ,
                      excite="wall-apex-to-base", coupling=coupling,
                      policy=replace(BeatSetup().policy, rtol=1e-10))
        with Beat(setup) as beat:
            runs[coupling] = beat.run()
    a, b = runs["monolithic"]["record"], runs["secant"]["record"]
    assert [r["phase"] for r in a] == [r["phase"] for r in b]
    # the contraction loads it: p 1.068 -> 1.882 kPa by 60 ms, 1.76x, with the rate in the
    # solid (measured 2026-12-25); 2.47x with λ alone (1.071 -> 2.641), the model when the
    # bound was 2x. The band holds the default's 1.76 and fails λ alone.
    assert a[-1]["phase"] == "isovolumic contraction"
    p = [r["cavity_pressure_kPa"] for r in a]
    assert p[-1] / p[2] == pytest.approx(1.8, abs=0.2)       # 1.6-2.0x, measured 1.76
    for key in ("cavity_pressure_kPa", "cavity_volume_mL"):
        x, y = np.array([r[key] for r in a]), np.array([r[key] for r in b])
        assert np.abs(x - y).max() <= 1e-6 * np.abs(x).max(), key
    assert runs["monolithic"]["solid_solves"] < runs["secant"]["solid_solves"] / 2


def parallel_setup(ep_refinement: int = 0) -> BeatSetup:
    """Filling then isovolumic contraction, 4 mechanics steps, the solid and the volume
    converged far below the default tolerances (so the two partitions' answers differ by
    round-off, not by where Newton stopped); the EP on the solid's mesh refined
    ``ep_refinement`` times."""
    policy = replace(BeatSetup().policy, rtol=1e-12)
    circ = Circulation(Windkessel().scaled(LV.cavity_volume() / 120), filling_ms=2.0,
                       volume_rtol=1e-12)
    return BeatSetup(LV, feedback="sad+sac", duration=40.0, stimulus_ms=2.0, mech_every=200,
                     excite="wall-apex-to-base", circulation=circ, policy=policy,
                     ep_refinement=ep_refinement)


ON_RANKS = """
import json, sys
from pathlib import Path
sys.path.insert(0, {tests!r})
from mpi4py import MPI
from mefx.beat import Beat
from test_beat import parallel_setup
root, size = Path(sys.argv[1]), MPI.COMM_WORLD.size
for refinement in {refinements!r}:
    with Beat(parallel_setup(refinement)) as beat:
        beat.run(until=20.0)
        beat.save(root / f"cut{{size}}-{{refinement}}")
        out = beat.run()
    if MPI.COMM_WORLD.rank == 0:
        (root / f"ranks{{size}}-{{refinement}}.json").write_text(json.dumps(out["record"]))
"""
"""``parallel_setup``'s beat of each refinement on the script's ranks, saved at 20 ms
(``cut<ranks>-<refinement>``), its record in ``ranks<ranks>-<refinement>.json``."""


def beats_on_ranks(folder: Path, ranks: int, refinements) -> Path:
    """ON_RANKS under ``mpiexec -n ranks`` (one start of the ranks for every refinement)."""
    from conftest import script_on_ranks

    script_on_ranks(ON_RANKS.format(tests=str(Path(__file__).parent),
                                    refinements=tuple(refinements)), folder, ranks, 600)
    return folder


@pytest.fixture(scope="module")
def two_ranks(tmp_path_factory):
    """Both refinements' beats on 2 ranks, in one mpiexec."""
    return beats_on_ranks(tmp_path_factory.mktemp("two-ranks"), 2, (0, 1))


@pytest.fixture(scope="module")
def serial_loop():
    """refinement -> the record of ``parallel_setup``'s beat on this one rank (run once)."""
    records = {}

    def loop(refinement: int) -> list:
        if refinement not in records:
            with Beat(parallel_setup(refinement)) as beat:
                records[refinement] = beat.run()["record"]
        return records[refinement]
    return loop


def assert_same_loop(one: list, other: list) -> None:
    """Through filling and isovolumic contraction, the same phases, and p, V, the
    Windkessel, the stretch range and the EP's peak to 1e-8 of each series' size."""
    phases = [r["phase"] for r in one]
    assert phases == [r["phase"] for r in other]
    assert phases[1] == "filling" and phases[-1] == "isovolumic contraction"
    assert one[-1]["cavity_pressure_kPa"] > one[1]["cavity_pressure_kPa"]   # the contraction loads it
    for key in ("cavity_pressure_kPa", "cavity_volume_mL", "arterial_pressure_kPa",
                "lambda_min", "lambda_max", "T_a_max", "V_max"):
        x, y = np.array([r[key] for r in one]), np.array([r[key] for r in other])
        assert np.abs(x - y).max() <= 1e-8 * np.abs(x).max(), key


@pytest.mark.mpi
@pytest.mark.slow
@pytest.mark.parametrize("refinement", [0, 1])
def test_serial_and_two_ranks_give_the_same_pv_loop_and_resume_each_other(two_ranks,
                                                                          serial_loop,
                                                                          refinement):
    """The same beat on 1 and 2 ranks (sad+sac through filling and isovolumic contraction;
    the EP on the solid's mesh, or on it refined once, its vertices named partition-free):
    p, V, the Windkessel, the stretch range and the EP's peak agree to 1e-8; the 2-rank
    run's checkpoint at 20 ms resumed on 1 rank ends where both did."""
    two = json.loads((two_ranks / f"ranks2-{refinement}.json").read_text())
    one = serial_loop(refinement)
    with Beat(parallel_setup(refinement)) as beat:
        beat.load(two_ranks / f"cut2-{refinement}")
        resumed = beat.run()["record"]
    for other in (two, resumed):
        assert_same_loop(one, other)


@pytest.mark.mpi
@pytest.mark.slow
def test_four_ranks_oversubscribed_on_the_cores_give_the_serial_pv_loop_as_two_do(tmp_path,
                                                                                  serial_loop):
    """``mpiexec -n 4`` whatever the cores (2 here: MPICH's Hydra runs more ranks than
    cores without a flag; conftest makes the waiting ranks yield): the beat with the EP
    refined once (its vertices named partition-free across four parts) gives the serial
    loop to the 2-rank test's 1e-8."""
    four = beats_on_ranks(tmp_path, 4, (1,))
    assert_same_loop(serial_loop(1), json.loads((four / "ranks4-1.json").read_text()))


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
    for f in ("pv_loops.png", "pressure_volume_time.png", "activation_none.png",
              "activation_sad_minus_none.png"):
        assert (tmp_path / "lv-beat" / f).stat().st_size > 1000
    sad = next(r for r in res["runs"] if r["feedback"] == "sad")
    assert sad["outputs"]["fields"]["frames"] == sad["mechanics_steps"] + 1   # and t = 0
    assert (tmp_path / "lv-beat" / "runs" / "sad" / "beat.bp").is_dir()
    diff = res["activation_sad_minus_none"]      # the epicardium is a part of every node
    assert diff["epicardium"]["nodes"] < diff["all_nodes"]["nodes"]
    assert diff["epicardium"]["max_abs_ms"] <= diff["all_nodes"]["max_abs_ms"]
    assert "lv-beat" in (tmp_path / "report.md").read_text()


# -- the stretch rate inside the solid's Newton (land-implicit, the default) ---------------

def second_difference(x) -> float:
    """max |x_{k+1} − 2 x_k + x_{k−1}| over the record, relative to max |x|."""
    x = np.asarray(x, float)
    return float(np.abs(x[2:] - 2 * x[1:-1] + x[:-2]).max() / np.abs(x).max())


@pytest.fixture(scope="module")
def rate_beats():
    """The same 160 ms (the wall excited at 2 ms, the solid every 4 ms, through the
    twitch's rise into ejection) with the rate implicit and with λ alone."""
    runs = {}
    for contraction in ("land-implicit", "land-no-rate"):
        setup = short("none", duration=160.0, stimulus_ms=2.0, mech_every=80,
                      excite="wall-apex-to-base", contraction=contraction)
        with Beat(setup) as beat:
            runs[contraction] = beat.run()
    return runs


def test_the_implicit_rate_gives_a_smooth_tension_and_resists_shortening(rate_beats):
    """With the rate in the solid's Newton, T_a has no step-to-step oscillation: the
    largest second difference of max T_a over the mechanics steps is below 5 % of its peak
    (measured 1.6 %; λ alone 0.9 %; the explicit quotient at 2 ms gave 3.0, 0.8, 31, 1.2,
    55 kPa on consecutive steps, a second difference above the peak) and its steps change
    sign at most twice (rise, fall). The distortions resist shortening: the fibres shorten
    less than with λ alone and the beat ejects less."""
    imp, only = rate_beats["land-implicit"], rate_beats["land-no-rate"]
    for out in (imp, only):
        assert out["stopped"] is None, out["stopped"]
    a, b = imp["record"], only["record"]
    Ta_imp, Ta_only = [r["T_a_max"] for r in a], [r["T_a_max"] for r in b]
    d2 = second_difference(Ta_imp), second_difference(Ta_only)
    m = pv_metrics(a), pv_metrics(b)
    print(f"\nmax T_a second difference / peak: implicit {d2[0]:.4f}, λ only {d2[1]:.4f}; "
          f"peak T_a {max(Ta_imp):.2f} / {max(Ta_only):.2f} kPa; "
          + "; ".join(f"{k} EDV {x['EDV_mL']:.4f} ESV {x['ESV_mL']:.4f} EF {x['EF']:.4f}"
                      for k, x in zip(("implicit", "λ only"), m)))
    assert max(Ta_imp) > 10.0                                   # kPa: it contracted
    assert d2[0] < 0.05 and d2[1] < 0.05, d2
    steps = np.diff(Ta_imp)
    steps = steps[np.abs(steps) > 1e-3 * max(Ta_imp)]
    assert np.count_nonzero(np.diff(np.sign(steps))) <= 2, np.round(Ta_imp, 3)
    assert min(r["lambda_min"] for r in a) > min(r["lambda_min"] for r in b)
    # the same filling (T_a = 0 before the excitation; the EDV is fixed when T_a starts)
    assert m[0]["EDV_mL"] == pytest.approx(m[1]["EDV_mL"], rel=1e-3)
    assert m[0]["ESV_mL"] > m[1]["ESV_mL"]
    assert imp["setup"]["contraction"] == "land-implicit"


def test_a_beat_on_springs_moves_its_base_and_closes_the_cavity_on_the_bases_centroid():
    """``supports="springs"`` (10 kPa/cm on the base, all components, and normal-only on
    the epicardium): the beat fills and contracts with the base moving out of its plane.
    CavityVolume closes the endocardium's rim by the cone from the deformed base's
    centroid c (on that cone (x − c)·n = 0, so it adds nothing): the record's V equals that
    volume written out again here (1e-12), the isovolumic phase holds it to 1e-6 (the
    bordered Newton's dV/du leaves out c's motion, yet converges), and closing on the rim's
    own centroid instead changes V by less than 0.5 %."""
    import dolfinx
    from mpi4py import MPI

    setup = short("none", duration=50.0, stimulus_ms=2.0, mech_every=100,
                  excite="wall-apex-to-base", supports="springs")
    with Beat(setup) as beat:
        out = beat.run()
        assert out["stopped"] is None, out["stopped"]
        domain, mesh = beat.domain, beat.domain.mesh
        u = beat.solid.displacement()
        tags = domain.tags[mesh.topology.dim - 1]
        ds = ufl.Measure("ds", domain=mesh, subdomain_data=tags)
        base, endo = (tuple(domain.regions[k][1]) for k in ("base", "endocardium"))
        X = ufl.SpatialCoordinate(mesh)
        F = ufl.Identity(3) + ufl.grad(u)
        x, nda = X + u, ufl.det(F) * ufl.inv(F).T * ufl.FacetNormal(mesh)

        def integral(e, region):
            return mesh.comm.allreduce(dolfinx.fem.assemble_scalar(dolfinx.fem.form(
                e * ds(region))), op=MPI.SUM)
        area = integral(1.0, base)
        c = np.array([integral(x[i], base) for i in range(3)]) / area
        cavity = -sum(integral((x[i] - c[i]) * nda[i], endo) for i in range(3)) / 3
        assert out["record"][-1]["cavity_volume_mL"] == pytest.approx(cavity, rel=1e-12)
        # the base moved and is no longer planar: u_z minus its best-fit plane in (X, Y)
        basis = [1.0, X[0], X[1]]
        G = np.array([[integral(a * b, base) for b in basis] for a in basis])
        coef = np.linalg.solve(G, [integral(a * u[2], base) for a in basis])
        plane = coef[0] + coef[1] * X[0] + coef[2] * X[1]
        off_plane = math.sqrt(integral((u[2] - plane) ** 2, base) / area)
        moved = math.sqrt(integral(ufl.dot(u, u), base) / area)
        # the rim's centroid: the endocardial facets' vertices on the base plane
        rim = _rim_centroid(beat, u)
        flux = np.array([integral(nda[i], endo) for i in range(3)])
        other = cavity - float(np.dot(c - rim, flux)) / 3      # (x − c') = (x − c) + (c − c')
        print(f"\nsprings: base rms |u| {moved * 1e4:.1f} µm, out of plane {off_plane * 1e4:.2f} "
              f"µm; V {cavity:.6f} mL, closed on the rim's centroid {other:.6f} mL")
    assert moved > 1e-3 and off_plane > 1e-5                    # cm
    assert abs(other / cavity - 1) < 5e-3
    rec = out["record"]
    ivc = [r["cavity_volume_mL"] for r in rec if r["phase"] == "isovolumic contraction"]
    assert len(ivc) >= 2 and np.abs(np.array(ivc) / ivc[0] - 1).max() <= 1e-6


def _rim_centroid(beat, u) -> np.ndarray:
    """The mean deformed position of the endocardium's nodes on the base plane (the rim),
    from the solid's point evaluation (collective)."""
    from mpi4py import MPI

    import dolfinx

    lv = beat.setup.ventricle
    mesh = beat.domain.mesh
    fdim = mesh.topology.dim - 1
    endo = beat.domain.region("endocardium")[1]
    mesh.topology.create_connectivity(fdim, 0)
    mesh.topology.create_connectivity(0, mesh.topology.dim)
    verts = dolfinx.mesh.compute_incident_entities(mesh.topology, endo, fdim, 0)
    nodes = dolfinx.mesh.entities_to_geometry(mesh, 0, verts).reshape(-1)
    X = mesh.geometry.x[nodes]
    owned = verts < mesh.topology.index_map(0).size_local
    X = X[owned & (np.abs(X[:, 2] - lv.base_z) < 1e-8)]
    allX = np.concatenate(mesh.comm.allgather(X))
    return beat.solid.deformed(allX).mean(axis=0)
