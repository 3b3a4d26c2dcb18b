"""A whole beat of the biventricle in the closed loop (mefx.beat.biventricle): both cavities
of one solid, the Regazzoni 2020 loop around them (mefx.circulation.closed_loop).

One coarse beat (h = 0.8 cm curved cells, 1289 of them; quadrature degree 2; the EP at
Δt 0.1 ms on the solid's mesh, excited apex to base; the solid every 10 ms) is run once
for the module, built from the beat file's tiny size (scenarios/biv-beat.toml,
``[sizes.tiny]``): 87–91 s of one core (process time; 4–9 min of wall on a machine at a
load of 4 to 9), of which the filling at t = 0 takes ~9 s (mefx.beat.biventricle.FILLING:
no cut; 20.5 s with the four increments it had, 4 cuts).

Measured (LV / RV): EDV 43.4 / 22.8 mL, ESV 38.1 / 10.2 mL, EF 12 % / 55 %, peak pressure
90.2 / 23.0 mmHg, stroke work 61.8 / 32.0 mJ, the LV refilling at 490 ms, the RV at
350 ms."""

from pathlib import Path

import pytest
from mpi4py import MPI

pytestmark = pytest.mark.slow      # one beat of 500 ms: ~80 s of one core (module docstring)

from mefx.beat import config  # noqa: E402
from mefx.circulation import MMHG  # noqa: E402
from mefx.coupling import Simulation  # noqa: E402

FILE = Path(__file__).resolve().parents[1] / "scenarios" / "biv-beat.toml"
SETUP = config.load(FILE, size="tiny").setup()
"""The beat file's tiny size (a BiventricleSetup): h 0.8 cm, the EP at Δt 0.1 ms excited apex
to base at 5 ms, the solid every 10 ms to 1e-6 of its reference residual with quadrature
degree 2, the loop's volumes to 1e-5 (the same numbers as 1e-8 and 1e-6 to ~1e-6, in 3/4
of the time)."""
BIV = SETUP.biventricle
DURATION = SETUP.duration
PHASES = ["filling", "isovolumic contraction", "ejection", "isovolumic relaxation", "filling"]


CUT_MS = 480.0
"""The beat's checkpoint (the run's Checkpointer, the resume tests' start): two solid steps
before the end, across the LV's mitral valve opening (the step from 490 ms) with the RV
filling, so the resumed steps need the loop's state, its valves and the solid's; nearer the
end than the 460 ms it was, each resume costs half (the EP's 200 steps and two solid steps
instead of 400 and four)."""


@pytest.fixture(scope="module")
def beat(tmp_path_factory):
    import time

    from mefx.io import checkpoint

    folder = tmp_path_factory.mktemp("biv")
    t0 = time.process_time()
    coupling = SETUP.build_coupling()
    with Simulation(coupling.electro_setup(), MPI.COMM_WORLD, coupling=coupling) as sim:
        out = sim.run(DURATION, [checkpoint.Checkpointer(folder, CUT_MS, "biv")])
        summary = coupling.summary()
        loop = coupling.loop
        cpu = time.process_time() - t0
        print(f"biventricle beat: {cpu:.1f} s of CPU")
        yield {"out": out, "summary": summary, "coupling": coupling, "loop": loop,
               "cpu_s": cpu, "folder": folder}


def _phases(record):
    phases = [r["phase"] for r in record]
    return [p for i, p in enumerate(phases) if i == 0 or p != phases[i - 1]]


def test_each_cavitys_volume_at_the_start_is_the_biventricles(beat):
    """The undeformed mesh's cavities closed by the base plane: Biventricle.cavity_volume
    to the h = 0.8 cm mesh's error (measured 2.8e-4 LV, 8.8e-5 RV; 1.6e-4, 2.8e-5 at
    h = 0.7: O(h³) from tests/test_biventricle.py's 1e-4 at h = 0.5); at t = 0 the loop's V_LV, V_RV are the
    filled solid's, above the reference."""
    c = beat["coupling"]
    for which in ("lv", "rv"):
        ref = BIV.cavity_volume(which)
        assert c.reference_volumes[which] == pytest.approx(ref, rel=5e-4), which
    lv0, rv0 = beat["summary"]["records"]["lv"][0], beat["summary"]["records"]["rv"][0]
    assert lv0["cavity_volume_mL"] > c.reference_volumes["lv"]
    assert rv0["cavity_volume_mL"] > c.reference_volumes["rv"]
    assert lv0["cavity_pressure_kPa"] == pytest.approx(8.0 * MMHG)
    assert rv0["cavity_pressure_kPa"] == pytest.approx(4.0 * MMHG)


def test_both_ventricles_go_through_the_four_phases_with_positive_stroke_work(beat):
    """Both PV loops close: filling, isovolumic contraction, ejection, isovolumic
    relaxation, filling again, in that order; each ejects (ESV < EDV) with positive
    stroke work −∮ p dV; the LV's peak pressure above the RV's."""
    assert beat["out"].get("stopped") is None, beat["out"].get("stopped")
    s = beat["summary"]
    for which in ("lv", "rv"):
        record = s["records"][which]
        seen = _phases(record)
        # before its contraction the RV's pressure may rise with the septum (LV filling)
        # and both valves shut: "isovolumic contraction" early, then contraction proper
        assert seen[-4:] == PHASES[1:], (which, seen)
        m = s["pv"][which]
        assert m["stroke_work_mJ"] > 0 and m["EF"] > 0.05, (which, m)
        assert m["refilling_ms"] is not None, which
    assert s["pv"]["lv"]["peak_pressure_kPa"] > 1.5 * s["pv"]["rv"]["peak_pressure_kPa"]


def test_the_right_ventricle_ejects_into_the_pulmonary_artery(beat):
    """During the RV's ejection the loop's pulmonary valve passes forward flow (Q_PV > 0)
    and the RV's volume falls by what went through it."""
    rv = beat["summary"]["records"]["rv"]
    ej = [k for k, r in enumerate(rv) if r["phase"] == "ejection"]
    assert ej and all(rv[k]["outflow_mL_per_ms"] > 0 for k in ej)
    assert rv[ej[-1]]["cavity_volume_mL"] < rv[ej[0] - 1]["cavity_volume_mL"]
    dt = beat["summary"]["setup"]["dt_mech_ms"]
    # the volume lost over the ejection steps against the valve's flow at their ends
    lost = rv[ej[0] - 1]["cavity_volume_mL"] - rv[ej[-1]]["cavity_volume_mL"]
    through = sum(rv[k]["outflow_mL_per_ms"] for k in ej) * dt
    assert lost == pytest.approx(through, rel=0.35)


def test_a_beat_saved_and_resumed_goes_on_as_the_one_that_did_not_stop(beat):
    """The beat's checkpoint at 480 ms (the LV in isovolumic relaxation, its mitral valve
    opening in the step from 490 ms; the RV filling), written by the
    run's Checkpointer, resumed in a new coupling to 500 ms: the same records to 1e-10 (the
    loop's ODE state, its carried compliance and drift, the Land states and the solid all
    come back; the run that went on dropped the solid's factorisation there too)."""
    from mefx.io import checkpoint

    lv = [r["phase"] for r in beat["coupling"].record[48:]]       # 480, 490, 500 ms
    assert lv == ["isovolumic relaxation", "isovolumic relaxation", "filling"], lv
    again = SETUP.build_coupling()
    with Simulation(again.electro_setup(), MPI.COMM_WORLD, coupling=again) as sim:
        checkpoint.restore(sim, beat["folder"], "biv")
        assert len(again.record) == 49 and sim.t == pytest.approx(CUT_MS)
        sim.run(DURATION)
    whole = beat["coupling"]
    for x, y in ((whole.record, again.record), (whole.record_rv, again.record_rv)):
        assert [r["t_ms"] for r in x] == [r["t_ms"] for r in y] and len(x) == 51
        for key in ("cavity_pressure_kPa", "cavity_volume_mL", "outflow_mL_per_ms",
                    "T_a_max", "lambda_max"):
            u = [r[key] for r in x]
            v = [r[key] for r in y]
            assert max(abs(p - q) for p, q in zip(u, v)) <= 1e-10 * max(map(abs, u)), key
        assert [r["phase"] for r in x] == [r["phase"] for r in y]


def test_a_resume_needs_nothing_of_the_filling_at_t0(beat, monkeypatch):
    """A resumed beat's coupling fills the solid at t = 0 while the run is built, before the
    checkpoint is restored (the run's construction attaches the coupling; the restore comes
    after): harmless. Built with the filling replaced by a state that solves nothing (the
    solid at the reference, the loop at its defaults, every number NaN), the beat resumed at
    480 ms goes on bit for bit as the one that did not stop: the checkpoint brings back all
    the filling sets (the solid's state and loads, the loop's ODE state, pressures and
    carried compliance, the counters). A serial statement: on 2 ranks two runs of the same
    40 ms beat differ from each other at 1e-12 relative (measured), so bits say nothing
    there."""
    from mefx.circulation.closed_loop import LoopStep
    from mefx.couplings.cavities import LoopCavities
    from mefx.io import checkpoint

    nan = float("nan")
    monkeypatch.setattr(LoopCavities, "initial_state", lambda self, p_arterial=None: LoopStep(
        0.0, (nan, nan), (nan, nan), ("filling", "filling"),
        {k: nan for k in ("Q_MV", "Q_AV", "Q_TV", "Q_PV")}, (nan, nan), 1, 0))
    again = SETUP.build_coupling()
    with Simulation(again.electro_setup(), MPI.COMM_WORLD, coupling=again) as sim:
        assert again.solves == 0
        checkpoint.restore(sim, beat["folder"], "biv")
        sim.run(DURATION)
    whole = beat["coupling"]
    assert len(again.record) == 51
    assert again.record == whole.record and again.record_rv == whole.record_rv
