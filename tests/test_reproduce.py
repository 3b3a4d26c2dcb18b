"""`mefx reproduce`: every experiment end to end at the smallest useful size, the report,
resumption, and the structure the sweeps and window searches must show."""

import contextlib
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from conftest import BIN, ROOT, mefx_cmd
from mefx import paper, report, runner
from mefx import scenario as scn
from mefx.analysis.window import SpiralCriterion, vulnerable_window
from mefx.experiments import ORDER, build, cases, planar, reproduce
from mefx.experiments.context import Context
from mefx.experiments.modes import QUICK
from mefx.experiments.prefix import check_shared, state_folder
from mefx.experiments.sweep import Case
from mefx.experiments.windows import Family, search

# every step of every experiment, as small as still runs each code path (one stress scale
# beside s = 1 runs the scaled cases, their order and the closest one)
TINY = QUICK.with_(name="tiny", n=10, d1_grid=(-1.5e-4, -0.75e-4, 0.0), gs_grid=(0.0, 0.125, 0.25),
                   stress_scales=(1.0, 0.5),
                   window=(60.0, 100.0, 40.0), resolution=40.0, window_delay_ms=20.0,
                   spiral_ms=256.0, chirality_ms=256.0, point_ms=20.0, corners_ms=20.0,
                   tips_every=10, frames_after_s2=(10.0,),
                   readings=("table_exact_plane-strain", "tenth_exact_plane-strain", "zero_paper_2d"))
TINY_POINT = TINY.with_(n=24)   # a 0.1 cm disc must excite its neighbours


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    """Every experiment into one folder, on one pool of two workers as ``reproduce all`` runs
    them (point at TINY_POINT's size): a reproduce() per experiment would spawn and import
    a pool of its own each time."""
    from mefx.experiments import context

    out = tmp_path_factory.mktemp("reproduce")
    done = {}
    with context.session_executor(2) as pool, pytest.MonkeyPatch.context() as mp:
        @contextlib.contextmanager
        def the_pool(workers):
            yield pool

        mp.setattr(context, "session_executor", the_pool)
        for name in ORDER:
            mode = TINY_POINT if name == "point" else TINY
            done |= reproduce(name, out, mode=mode, workers=2, progress=False)
    return out, done


@pytest.mark.parametrize("name", ORDER)
def test_each_experiment_writes_its_numbers_beside_the_paper_and_its_figures(reproduced, name):
    out, done = reproduced
    res = json.loads((out / name / "results.json").read_text())
    assert set(res) == set(done[name])
    assert res["experiment"] == name and res["quick"] and res["mode"]["name"] == "tiny"
    failed = {k: s["failed"] for k, s in res.get("sweeps", {}).items() if s.get("failed")}
    assert not failed and not res.get("failed"), (failed, res.get("notes"))   # no case raised
    assert res["rows"] or res["claims"]
    for r in res["rows"]:
        assert {"what", "ours", "paper", "verdict", "tolerance"} <= set(r)
        assert r["verdict"] in ("match", "mismatch", "—")
        if r["paper"] is not None:
            assert r["verdict"] != "—" and r["source"].startswith(paper.EXPERIMENTS)
    for c in res["claims"]:
        assert c["verdict"] in ("holds", "does not hold", "not testable") and c["test"]
    assert res["figures"] or name == "ambiguities"
    for f in res["figures"]:
        assert (out / name / f["file"]).stat().st_size > 1000
    assert res["options"]["mass matrix"] == "consistent"
    assert res["sweeps"] and res["case_wall_s"] > 0


def test_the_report_covers_every_experiment_and_says_it_is_quick(reproduced):
    out, done = reproduced
    text = (out / "report.md").read_text()
    assert text == report.render(out)
    assert "**Quick mode**" in text and "## Ours vs the paper" in text
    assert "## Readings of the [choice]s" in text
    for res in done.values():
        assert f"## {res['title']}" in text
        for f in res["figures"]:
            assert f"({res['experiment']}/{f['file']})" in text
    assert "## Ambiguities" in text and ("closest" in text or "no reading propagates" in text)
    assert text.count("| D2=") >= len(TINY.readings)             # its table, one row a reading


def test_specific_outputs(reproduced):
    out, done = reproduced
    sweep = done["cv-sweep"]
    assert np.array(sweep["grid"]["cv_m_per_s"], dtype=float).shape == (3, 3)
    assert {c["key"] for c in sweep["claims"]} == {c.key for c in paper.CV_SWEEP_CLAIMS}
    s1s2 = done["s1s2"]["measurements"]
    assert set(s1s2) == set(paper.CASES)
    for m in s1s2.values():                        # scan 60, 100; no bisection at 40 ms
        assert set(m["verdicts"]) == {"60", "100"}
    assert set(done["spiral-drift"]["stats"]) == {f"{ld}-{c}" for ld in
                                                 ("static-displacement", "dynamic-displacement",
                                                  "static-traction", "dynamic-traction")
                                                 for c in paper.CASES}
    amb = done["ambiguities"]
    assert len(amb["readings"]) == len(TINY.readings)
    # D2 = D1/10 makes d indefinite under cv-static for D1 < 0: recorded, not an error
    tenth = [r for r in amb["readings"] if r["reading"]["d2_rule"] == "tenth"]
    assert all(r["cv_m_per_s"]["B"] is None and "indefinite" in r["no_propagation"]["B"]
               for r in tenth)
    scales = amb["stress_scales"]
    assert [x["scale"] for x in scales] == sorted(TINY.stress_scales, reverse=True)
    default = next(r for r in amb["readings"] if r["reading"]["label"] == "D2=+1e-5, exact pull-back, plane-strain trace")
    assert scales[0]["cv_m_per_s"] == default["cv_m_per_s"]
    assert any("Stress-scale sensitivity" in n for n in amb["notes"])


def test_stress_scaled_cases_slow_case_a_as_the_stress_falls(tmp_path):
    """Case A has D1 = 0, so d = D0 I + D2 (sσ)²: the less stress, the slower; s = 1, given
    as an explicit D2, is the default case. At n = 30 (h 0.21 cm) the stress-free wave sits
    at the edge of propagation failure: D2 = 0 against 1e-12 decides whether it reaches the
    fit line; at n = 40 every case propagates."""
    mode = TINY.with_(n=40)
    ctx = Context(tmp_path, mode, None, progress=False)
    cases = [planar.case(ctx, "cv-static", build.stress_scaled("A", s)) for s in (1.0, 0.5, 0.0)]
    default = planar.case(ctx, "cv-static", "A")
    res = planar.measure(ctx, [default, *cases], "scales")
    cv = [res[c.key].cv for c in cases]
    print("case A CV at s = 1, 0.5, 0:", cv, "default", res[default.key].cv)
    assert cv[0] == pytest.approx(res[default.key].cv, rel=1e-12)   # s = 1 is the default
    assert cv[0] > cv[1] > cv[2]


def test_a_rerun_skips_finished_cases_and_a_killed_case_restarts(reproduced):
    out, done = reproduced
    again = reproduce("corners", out, mode=TINY, workers=1, progress=False)["corners"]
    assert again["sweeps"]["corners"]["run_now"] == 0 and again["sweeps"]["corners"]["skipped"] == 2
    assert again["rows"] == done["corners"]["rows"]
    killed = out / "corners" / "cases" / "control"
    (killed / "result.json").unlink()              # as if killed: partial files, no result
    (killed / "progress.json").write_text('{"t_ms": 3.0, "t_end_ms": 20.0, "wall_s": 1.0}')
    again = reproduce("corners", out, mode=TINY, workers=1, progress=False)["corners"]
    assert again["sweeps"]["corners"]["run_now"] == 1
    assert again["rows"] == done["corners"]["rows"]
    assert json.loads((killed / "progress.json").read_text())["t_ms"] == pytest.approx(20.0)


def test_under_all_a_failing_experiment_is_reported_and_the_others_still_run(reproduced, tmp_path,
                                                                           monkeypatch):
    import shutil

    from mefx.experiments import point

    out = tmp_path / "copy"
    shutil.copytree(reproduced[0], out)

    def broken(ctx):
        raise RuntimeError("deliberately broken")

    monkeypatch.setattr(point, "run", broken)
    done = reproduce("all", out, mode=TINY, workers=1, progress=False)
    assert done["point"]["error"] == "RuntimeError: deliberately broken"
    assert all(not r.get("error") for n, r in done.items() if n != "point")
    assert all(t["run_now"] == 0 for n, r in done.items() for t in r["sweeps"].values())
    assert "FAILED: RuntimeError: deliberately broken" in (out / "report.md").read_text()


def test_cv_sweep_over_d0_is_monotone_and_a_dead_wave_ends_early(tmp_path):
    """Plain EP on a 2 cm slab (h = 0.05 cm): CV grows like √D0; a stimulus too weak to
    excite ends the case once nothing has been excited for 30 ms."""
    ctx = Context(tmp_path, TINY, None, progress=False)

    def case(d0, amplitude=2.0):
        sc = {"name": "cv", "mesh": {"length": 2.0, "n": 40}, "time": {"duration": 150.0},
              "diffusion": {"d0": d0}, "output": {"fields": False, "checkpoint_interval": None},
              "stimulus": [{"region": "strip", "cells": 3, "amplitude": amplitude}]}
        return Case(f"d0={d0:g}_a={amplitude:g}", {"scenario": sc, "stop_when_cv_measured": True,
                                                   "quiescent_ms": 30.0})

    d0s = (0.5e-3, 1e-3, 2e-3)
    todo = [case(d) for d in d0s] + [case(1e-3, 0.05)]
    res = ctx.sweep(todo, tmp_path / "sweep", "d0")
    cv = [res[c.key]["cv_m_per_s"] for c in todo[:3]]
    assert cv[0] < cv[1] < cv[2]
    assert cv[2] / cv[0] == pytest.approx(2.0, rel=0.15)            # √(2e-3 / 0.5e-3)
    dead = res[todo[3].key]
    assert not dead["propagated"] and dead["stopped"]["kind"] == "quiescent"
    assert dead["t_end_ms"] < 40.0
    assert ctx.sweep(todo, tmp_path / "sweep", "d0").summary.skipped == 4


def test_a_pool_session_runs_a_sweep_on_worker_processes(tmp_path):
    from mefx.experiments import context

    todo = [Case(f"d0={d0:g}", {"scenario": {
        "name": "cv", "mesh": {"length": 1.0, "n": 8}, "time": {"duration": 2.0},
        "diffusion": {"d0": d0}, "output": {"fields": False, "checkpoint_interval": None},
        "stimulus": [{"region": "strip", "cells": 1}]}}) for d0 in (1e-3, 2e-3, 3e-3, 4e-3, 5e-3)]
    with context.session_executor(2) as pool:
        ctx = Context(tmp_path, TINY, pool, progress=False)
        res = ctx.sweep(todo, tmp_path / "s", "pool")
    assert list(res) == [c.key for c in todo] and res.summary.done == 5
    assert all(r["steps"] == 20 for r in res.values())
    assert ctx.tally["pool"]["run_now"] == 5


def test_window_search_finds_the_window_where_a_spiral_is_forced(tmp_path):
    """Plain EP, 50² on the 6.2 cm slab: S2 on the S1 wave's tail makes a spiral (t_S2 =
    200, 225), too early (175) the S2 wave dies, too late (250) it follows S1 out. The
    search's verdicts, from the shared S1 prefix, equal runs from rest. (Not 24²: there the
    front barely propagates and round-off grows from 1e-6 to 0.1 within 40 ms, so the
    verdicts are the solver's round-off, not the model's.)"""
    mode = TINY.with_(n=50, window=(150.0, 300.0, 50.0), resolution=25.0, window_delay_ms=100.0)
    ctx = Context(tmp_path, mode, None, progress=False)
    prefix = build.scenario(mode, "s1", 300.0, [build.S1])

    def target(t):
        return build.scenario(mode, f"s1s2-{t:g}", t, [build.S1, build.s2(t)])

    crit = SpiralCriterion()
    out = search(ctx, [Family("EP", prefix, target)], tmp_path / "w", crit, "w")["EP"]
    w = out.window
    assert w.found and not (w.open_lower or w.open_upper)
    assert 175.0 < w.lower <= 200.0 and 225.0 <= w.upper < 250.0
    assert w.calls == 6                               # 4 scan points, one bisection each side
    for t, verdict in out.verdicts.items():
        sc = target(t)
        sc["time"]["duration"] = t + crit.delay_ms
        sc["analysis"] = {"spiral_tips": True, "tips_every": mode.tips_every, "tips_from_ms": t}
        from_rest = runner.run(scn.from_dict(sc), None, show_progress=False, comm=MPI.COMM_SELF)
        v = crit.verdict(from_rest, t).as_dict()
        assert (v["spiral"], v["tips"]) == (verdict["spiral"], verdict["tips"])
        assert v["u_max"] == pytest.approx(verdict["u_max"], rel=1e-9)
    again = vulnerable_window(lambda t: out.verdicts[t]["spiral"], *mode.window, mode.resolution)
    assert again == w


def test_a_shared_prefix_state_continues_like_a_run_from_rest(tmp_path):
    """Coupled (cv-static, case D): S2 (lower right, ahead of the S1 wave) at 20 ms from the
    S1 run's state at 20 ms, against the same run from rest: the same fields to the Newton
    tolerance."""
    mode = TINY.with_(n=8)
    prefix = build.scenario(mode, "s1", 20.0, [build.S1], "cv-static", "D")
    target = build.scenario(mode, "s1s2", 30.0, [build.S1, build.s2(20.0, "lower-right")],
                            "cv-static", "D")
    assert "identical" in check_shared(prefix, target, 20.0)
    cases.run({"scenario": prefix, "save_states": [20.0]}, tmp_path / "p")
    a = cases.run({"scenario": target, "start_from": str(state_folder("p", 20.0))}, tmp_path / "a")
    b = cases.run({"scenario": target}, tmp_path / "b")
    assert a["started_from"]["t_ms"] == pytest.approx(20.0) and a["t_end_ms"] == b["t_end_ms"]
    fa, fb = np.load(tmp_path / "a" / "final.npz"), np.load(tmp_path / "b" / "final.npz")
    for name in ("V", "v", "w", "T_a", "lambda"):
        assert np.max(np.abs(fa[name] - fb[name])) < 1e-6, name


def test_check_shared_refuses_what_is_not_shared():
    m = TINY
    s1 = build.scenario(m, "s1", 240.0, [build.S1], "dynamic-traction", "A")
    with pytest.raises(ValueError, match="stimuli"):
        check_shared(s1, build.scenario(m, "x", 300.0, [build.S1, build.s2(100.0)],
                                        "dynamic-traction", "A"), 200.0)
    with pytest.raises(ValueError, match="acts before"):       # loaded from t = 0
        check_shared(s1, build.scenario(m, "x", 300.0, [build.S1], "cv-static", "A"), 200.0)
    with pytest.raises(ValueError, match="acts before"):       # past t2 = 250 ms
        check_shared(s1, build.scenario(m, "x", 300.0, [build.S1], "static-traction", "B"), 260.0)
    assert "no load" in check_shared(s1, build.scenario(m, "x", 300.0, [build.S1],
                                                        "static-traction", "B"), 249.9)
    late = {"law": {"kind": "rise", "t2": 400.0, "period": 400.0, "tau": 5.0, "absolute": False}}
    s1_late = build.scenario(m, "s1", 390.0, [build.S1], "dynamic-traction", "A",
                             mechanics={"law": late["law"] | {"kind": "sin2"}})
    assert "no load" in check_shared(s1_late, build.scenario(
        m, "x", 500.0, [build.S1], "static-traction", "B", mechanics=late), 399.9)
    with pytest.raises(ValueError, match="acts before"):       # the later law's t2 decides
        check_shared(s1_late, build.scenario(m, "x", 500.0, [build.S1], "static-traction", "B",
                                             mechanics=late), 400.5)


def test_paper_values_and_their_verdicts():
    cv = paper.S1S2_CV["B"]
    assert cv.matches(0.36 * 1.09) and not cv.matches(0.36 * 1.11) and cv.matches(None) is None
    assert paper.S1S2_WAVELENGTH_CM["C"].matches(1.9) and not paper.S1S2_WAVELENGTH_CM["C"].matches(2.1)
    assert paper.S1S2_WAVELENGTH_CM["A"].matches(6.2)          # a wave covering the whole line
    lo, hi = paper.S1S2_WINDOW_MS["A"]
    assert (lo.value, hi.value) == (225, 240) and lo.matches(229.0) and not lo.matches(231.0)
    from mefx.experiments import results
    assert results.row("x", None, cv)["verdict"] == "mismatch"
    assert results.row("x", 0.37, cv)["verdict"] == "match"
    assert results.row("x", 0.37)["verdict"] == "—"


def test_cli_reproduce_quick_and_bad_names(tmp_path):
    r = mefx_cmd("reproduce", "nonsense", "--out", tmp_path / "x")
    assert r.returncode == 2 and "unknown experiment" in r.stderr and not (tmp_path / "x").exists()
    r = mefx_cmd("reproduce", "baseline-cv", "--quick", "--workers", "1", "--out", tmp_path / "q")
    assert r.returncode == 0, r.stderr
    res = json.loads((tmp_path / "q" / "baseline-cv" / "results.json").read_text())
    assert res["mode"]["name"] == "quick" and res["mode"]["n"] == QUICK.n
    assert res["rows"][0]["ours"] is not None                # the unloaded wave propagates
    assert "report:" in r.stdout and (tmp_path / "q" / "report.md").exists()


def test_under_mpiexec_the_cases_run_on_the_other_ranks(tmp_path):
    mpiexec = BIN / "mpiexec"
    if not mpiexec.exists():
        pytest.skip("no mpiexec beside the interpreter")
    script = tmp_path / "mpi_reproduce.py"
    script.write_text(textwrap.dedent(f"""
        import json, sys
        from pathlib import Path
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from mpi4py import MPI
        from mefx.experiments import reproduce
        from test_reproduce import TINY
        done = reproduce("corners", Path({str(tmp_path / 'out')!r}), mode=TINY, progress=False)
        if MPI.COMM_WORLD.rank == 0:
            print(json.dumps(done["corners"]["executor"]))
        else:
            assert done is None
    """))
    r = subprocess.run([str(mpiexec), "-n", "3", sys.executable, str(script)], capture_output=True,
                       text=True, timeout=300, cwd=ROOT, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    assert r.returncode == 0, r.stderr[-3000:]
    assert "MPI" in r.stdout
    res = json.loads((tmp_path / "out" / "corners" / "results.json").read_text())
    assert res["ranks"] == 3 and res["sweeps"]["corners"]["run_now"] == 2


def test_the_html_report_renders_in_a_browser(reproduced):
    """report.html in headless chromium: its title, every embedded figure loads, the table
    of our numbers beside the paper's with verdicts, no console errors (screenshot kept)."""
    from browser import render

    out, _ = reproduced
    page = render(out / "report.html", "report")
    assert page.title == "mefx: reproduction of Loppini et al. (2018)"
    figures = sum(len(r.get("figures", [])) for r in
                  (json.loads((out / n / "results.json").read_text()) for n in ORDER))
    assert len(page.images) >= figures > 0
    assert page.broken_images() == []
    assert any("paper" in t and "verdict" in t for t in page.tables), page.tables
    assert "Ours vs the paper" in page.headings
    assert page.console_errors == [] and page.failed_requests == []
    assert page.screenshot.stat().st_size > 10_000


def test_the_spiral_study_on_a_larger_slab_keeps_h_and_scales_its_loads(tmp_path):
    """--length: twice the side at the same h is twice the squares; the loads and S2 scale
    with it (the run itself, whose results sit beside the paper's slab's and carry the
    meander metrics, is in the long lane)."""
    from mefx.experiments import sized

    mode = sized("spiral-drift", TINY, 12.4)
    assert mode.slab_n == 2 * TINY.n and mode.h_cm == TINY.h_cm
    # S2 when the S1 waveback reaches the centre line, the load 50 ms after it
    assert mode.spiral_s2_ms == pytest.approx(157.4 + 6.2 / 0.04506, abs=0.05)
    assert mode.spiral_t2_ms == mode.spiral_s2_ms + 50.0
    with pytest.raises(ValueError, match="only spiral-drift and chirality"):
        sized("s1s2", TINY, 12.4)
    with pytest.raises(ValueError, match="at least"):
        sized("chirality", TINY, 3 * TINY.h_cm)
    r = mefx_cmd("reproduce", "s1s2", "--length", "12.4", "--out", tmp_path / "x")
    assert r.returncode == 2 and "only spiral-drift and chirality" in r.stderr


@pytest.mark.long        # 2 min on 2 cores: every spiral-drift case on the larger slab
def test_the_spiral_study_runs_on_the_larger_slab_and_reports_meander(tmp_path):
    from mefx.experiments import sized

    mode = sized("spiral-drift", TINY, 12.4)
    small = TINY.with_(spiral_ms=mode.spiral_t2_ms + 40.0)
    done = reproduce("spiral-drift", tmp_path, mode=small, workers=2, progress=False, length=12.4)
    res = done["spiral-drift"]
    assert res["length_cm"] == 12.4 and "12.4 cm slab" in res["title"]
    folder = tmp_path / "spiral-drift-L12.4"
    case = json.loads((folder / "cases" / "static-traction-D" / "summary.json").read_text())
    assert case["scenario"]["mesh"]["length"] == 12.4 and case["scenario"]["mesh"]["n"] == 20
    assert case["scenario"]["mechanics"]["law"]["t2"] == mode.spiral_t2_ms
    assert case["scenario"]["mechanics"]["law"]["kind"] == "rise"      # static traction's law
    for s in res["stats"].values():
        assert {"lifetime_ms", "core_hull_area_cm2", "drift_velocity_cm_per_s", "meander",
                "length_cm"} <= set(s) and s["length_cm"] == 12.4
        assert s["meander"] in ("none", "circular", "epicycloidal", "erratic")
    assert "spiral-drift-L12.4" in (tmp_path / "report.md").read_text()


def test_chirality_under_a_stress_scale_scales_its_d2():
    """The chirality case is a dict (D1 = 0, G_s = 0.125), not a paper letter: under
    --stress-scale s its D2 must still become s² D2 (it once stayed 1e-5: the calibrated
    chirality runs were the literal ones)."""
    from mefx.experiments import chirality, sized

    assert chirality.mef_case(TINY) == {"d1": 0.0, "gs": 0.125}
    scaled = chirality.mef_case(sized("chirality", TINY, stress_scale=0.5))
    assert scaled == {"d1": 0.0, "gs": 0.125, "d2": pytest.approx(0.25e-5, rel=1e-12)}
