"""`mefx reproduce niederer` end to end on a block coarse enough for seconds: the runs in
results.json, the findings computed from them, the figures and the report section."""

import json

import numpy as np
import pytest

from mefx.experiments import niederer, reproduce


@pytest.fixture(scope="module")
def tiny(tmp_path_factory, monkeypatch_module):
    monkeypatch_module.setattr(niederer, "QUICK", ((1.0, 0.1), (1.0, 0.05)))
    monkeypatch_module.setattr(niederer, "VARIANTS_QUICK", ((1.0, 0.1),))
    monkeypatch_module.setattr(niederer, "FAST_QUICK", ((1.0, 0.025),))
    full = niederer.grid(False)
    assert len(full) == 7 + 2 + 4 + 3
    assert {(p["dx_mm"], p["dt_ms"]) for p in full if p["fast"]} == {(0.1, 0.01), (0.1, 0.005)}
    assert all(p["mass"] == "consistent" and p["ionic_current"] == "nodal"
               for p in full if p["fast"])
    monkeypatch_module.setattr(niederer, "T_END_MS", 60.0)
    out = tmp_path_factory.mktemp("niederer")
    done = reproduce("niederer", out, quick=True, workers=1, progress=False)
    return out, done["niederer"]


@pytest.fixture(scope="module")
def monkeypatch_module():
    mp = pytest.MonkeyPatch()
    yield mp
    mp.undo()


def test_results_hold_every_run_with_the_benchmark_outputs(tiny):
    out, res = tiny
    saved = json.loads((out / "niederer" / "results.json").read_text())
    runs = saved["runs"]
    assert {(r["dx_mm"], r["dt_ms"], r["mass"], r["ionic_current"]) for r in runs} == {
        (1.0, 0.1, "consistent", "nodal"), (1.0, 0.05, "consistent", "nodal"),
        (1.0, 0.025, "consistent", "nodal"),
        (1.0, 0.1, "lumped", "nodal"), (1.0, 0.1, "consistent", "quadrature")}
    # the fast evaluation reached the run it was asked for, and only that one
    fast = [(r["dx_mm"], r["dt_ms"]) for r in runs
            if r["v_table"] == list(niederer.V_TABLE) and r["preconditioner"] == "icc"]
    assert fast == [(1.0, 0.025)]
    assert all(r["v_table"] is None and r["preconditioner"] == "jacobi"
               for r in runs if r["dt_ms"] != 0.025)
    for r in runs:
        a = r["activation_ms"]
        assert list(a) == [f"P{k}" for k in range(1, 10)]
        assert r["vertices"] == 21 * 8 * 4 and r["wall_s"] > 0
        assert 0 < a["P1"] < 3                               # P1 in the stimulus
        d = np.array(r["diagonal_ms"], float)
        assert len(d) == niederer.DIAGONAL_POINTS and d[0] == pytest.approx(a["P1"])
    # 1 mm is too coarse for the nodal current to cross the fibres (the slow direction fails:
    # None, not activated; lumped mass fails along them too); at the quadrature points every
    # point activates, P8 last
    quadrature = next(r for r in runs if r["ionic_current"] == "quadrature")
    q = quadrature["activation_ms"]
    assert all(v is not None for v in q.values())
    assert q["P1"] < q["P5"] < q["P2"] and q["P1"] < q["P9"] < q["P8"]
    assert quadrature["diagonal_ms"][-1] == pytest.approx(q["P8"])
    text = " ".join(saved["notes"])
    nodal = {r["dt_ms"]: r["activation_ms"]["P3"] for r in runs
             if r["mass"] == "consistent" and r["ionic_current"] == "nodal"}
    assert all(v is not None and 3 < v < 60 for v in nodal.values())
    assert "P8 never activated" in text
    assert "quadrature points at Δx 1 mm, Δt 0.1 ms: P8" not in text   # no difference with None


def test_figures_and_the_report_section(tiny):
    out, res = tiny
    for f in ("p8_vs_dx.png", "diagonal.png", "activation_map.png"):
        assert (out / "niederer" / f).stat().st_size > 10_000
    report = (out / "report.md").read_text()
    assert "## Niederer et al. 2011 EP benchmark" in report
    assert "37.8 and 48.7" in report and "QUICK" in report
    assert ("mefx at its finest run here (Δx 1 mm, Δt 0.025 ms; tables over V, CG + ICC): "
            "P8 never activated by 60 ms (conduction failed), **outside** the published") in report
    assert "lookup tables over V and CG + ICC" in report and "Δx 1 mm, Δt 0.025 ms." in report


def test_a_run_ends_once_the_block_has_activated_with_the_outputs_of_a_full_run(tiny):
    """The benchmark's outputs are first activation times: once every node has one the run
    stops (what makes --quick quick: its quadrature-current run took 301 of 330 s to
    150 ms), and its numbers are those of the run to the end."""
    out, res = tiny
    runs = {(r["dt_ms"], r["mass"], r["ionic_current"]): r for r in res["runs"]}
    quadrature = runs[(0.1, "consistent", "quadrature")]
    last = max(quadrature["activation_ms"].values())
    # every node activated (at most 20 steps, the check's interval, before it stopped)
    assert last <= quadrature["t_end_ms"] < niederer.T_END_MS - 5
    assert runs[(0.1, "consistent", "nodal")]["t_end_ms"] == pytest.approx(niederer.T_END_MS)
    full = niederer.run_one(1.0, 0.1, "consistent", "quadrature", niederer.T_END_MS)
    assert full["t_end_ms"] == pytest.approx(niederer.T_END_MS)
    assert quadrature["activation_ms"] == full["activation_ms"]
    assert quadrature["diagonal_ms"] == full["diagonal_ms"]


def test_a_rerun_skips_the_finished_runs_and_reports_the_wall_time_of_both(tiny):
    out, first = tiny
    again = reproduce("niederer", out, quick=True, workers=1, progress=False)["niederer"]
    assert again["wall_s"] < first["wall_s"] / 3
    assert again["runs"] == first["runs"]
    assert [a["cases_run"] for a in again["attempts"]] == [5, 0]
    assert [a["cases_skipped"] for a in again["attempts"]] == [0, 5]
    assert [a["wall_s"] for a in again["attempts"]] == [first["wall_s"], again["wall_s"]]
    assert again["wall_total_s"] == pytest.approx(first["wall_s"] + again["wall_s"])
    report = (out / "report.md").read_text()
    assert f"{again['wall_total_s']:.0f} s wall over 2 attempts (the last {again['wall_s']:.0f} s)" in report


# -- what the benchmark measures, at the benchmark's own resolutions ----------------------

RECORD = ('.venv/bin/python -c "from mefx.experiments import niederer; '
          "print(niederer.run_one(DX, 0.05, until_activated=True)['activation_ms'])\"")

#: P1–P9 (ms) of the 0.5 mm / 0.05 ms run, recorded with RECORD (DX = 0.5) at 0fdad28 on
#: the 2-core development machine (the docs' table has P8 = 55.13).
RECORDED_05 = {"P1": 1.3027550265094519, "P2": 49.36304843622108, "P3": 34.87295354382866,
               "P4": 57.43959925615309, "P5": 12.242771351479144, "P6": 47.705865380624225,
               "P7": 33.916682556994324, "P8": 55.13191109234823, "P9": 24.62829987806236}
#: the same for DX = 0.2 (the docs' table has P8 = 40.23).
RECORDED_02 = {"P1": 1.303069216423048, "P2": 29.39469473659208, "P3": 33.56950284636034,
               "P4": 40.480040578055416, "P5": 9.086981085809521, "P6": 29.684810997895713,
               "P7": 33.654869177960066, "P8": 40.2273352082776, "P9": 18.737637281378674}

#: (earlier, later): the second point lies farther from the stimulated corner along x or y
#: only (z, and so the face, the same), or is P9 between P1 and P8, or P5 above P1.
ORDER = [("P1", "P2"), ("P1", "P3"), ("P2", "P4"), ("P3", "P4"),
         ("P5", "P6"), ("P5", "P7"), ("P6", "P8"), ("P7", "P8"),
         ("P1", "P9"), ("P9", "P8"), ("P1", "P5")]


def assert_ordered(a: dict) -> None:
    """P1 (in the stimulus) first, P4 and P8 (the far edge x = 20, y = 7 mm) the last two,
    and each pair of ORDER in order. Not P8 last: the order of P4 (z = 0) and P8 (z = 3) is
    the mesh's at these resolutions (test_the_z_order_at_the_far_edge_is_the_meshs)."""
    assert 0 < a["P1"] < 2.0 and min(a, key=a.get) == "P1"
    assert set(sorted(a, key=a.get)[-2:]) == {"P4", "P8"}
    assert [(p, q) for p, q in ORDER if not a[p] < a[q]] == []


@pytest.fixture(scope="module")
def run_05():
    """The 0.5 mm / 0.05 ms run, to 150 ms or full activation (t_end given: the module's
    ``tiny`` fixture patches niederer.T_END_MS)."""
    return niederer.run_one(0.5, 0.05, t_end=150.0, until_activated=True)


def test_the_05_mm_run_gives_the_recorded_activation_times_in_order(run_05):
    """A regression pin, not a verification: P1–P9 of the 0.5 mm / 0.05 ms run are the
    numbers recorded with RECORD (DX = 0.5) to 1e-6 ms (round-off of another BLAS or CG
    path, far under any change of the scheme), and they are in the order the geometry
    gives (assert_ordered). Measured P8 55.13 ms, 6.4 ms above the published range: Δx
    0.5 mm is the benchmark's coarsest. Its P4 (57.44) activates after P8 (55.13): see the
    mirror test below."""
    a = run_05["activation_ms"]
    print(a)
    assert a == pytest.approx(RECORDED_05, rel=0, abs=1e-6)
    assert_ordered(a)
    assert run_05["vertices"] == 41 * 15 * 7 and run_05["t_end_ms"] < 60


def test_the_z_order_at_the_far_edge_is_the_meshs(run_05):
    """The continuum problem with the stimulus in the mirrored corner [0, 1.5]² × [1.5, 3] mm
    is the mirror image of the benchmark's (z → 3 − z): every point's time equals its image's.
    On the block of tetrahedra it does not, by far more than between P4 and P8: the cells'
    diagonals have a direction. Measured (0.5 mm, 0.05 ms), image of P4 / P8: 52.98 / 55.98
    against 57.44 / 55.13 ms unmirrored; the mirrored run has P8's image last. So whether
    P8 or P4 activates last is the mesh's doing here (at 0.2 mm still P4 by 0.25 ms), and
    assert_ordered does not ask for it."""
    import dataclasses

    from mpi4py import MPI

    from mefx.analysis.activation import ActivationTimes, at_points
    from mefx.coupling import Simulation
    from mefx.stimulus import Box

    su = niederer.setup(0.5, 0.05)
    stim = su.stimuli[0]
    mm = niederer.MM
    su = dataclasses.replace(su, stimuli=(dataclasses.replace(
        stim, region=Box(0.0, 1.5 * mm, 0.0, 1.5 * mm, 1.5 * mm, 3.0 * mm)),))
    with Simulation(su, MPI.COMM_WORLD) as sim:
        act = ActivationTimes(threshold=0.0)
        owned = np.arange(sim.V.dofmap.index_map.size_local)
        sim.run(150.0, [act], stop=lambda s: act.all_activated(owned))
        names = list(niederer.POINTS_MM)
        images = np.array([niederer.POINTS_MM[k] for k in names], float)
        images[:, 2] = niederer.SIDES_MM[2] - images[:, 2]
        mirrored = dict(zip(names, at_points(sim.V, act.times, images * mm)))
    a = run_05["activation_ms"]
    print({k: round(float(v), 3) for k, v in mirrored.items()})
    assert mirrored["P8"] > mirrored["P4"] and a["P8"] < a["P4"]
    assert abs(mirrored["P4"] - a["P4"]) > abs(a["P4"] - a["P8"])   # 4.46 against 2.31 ms
    assert mirrored["P1"] == pytest.approx(a["P1"], abs=0.01)    # in the stimulus either way


@pytest.mark.slow
@pytest.mark.long
def test_the_02_mm_run_puts_p8_inside_the_published_range():
    """Δx 0.2 mm, Δt 0.05 ms (58 176 vertices; 53 s on the 2-core machine alone, 92 s with
    it shared, so marked slow; it runs in make test): P8 inside 37.8–48.7 ms, the range of the eleven codes at the finest
    resolution (measured 40.23 ms), P1–P9 as recorded (RECORD with DX = 0.2, a regression
    pin as above) and in order."""
    r = niederer.run_one(0.2, 0.05, t_end=150.0, until_activated=True)
    a = r["activation_ms"]
    print(a)
    lo, hi = niederer.PUBLISHED_P8_MS
    assert lo <= a["P8"] <= hi
    assert a == pytest.approx(RECORDED_02, rel=0, abs=1e-6)
    assert_ordered(a)


def injected_charge(dx_mm: float) -> float:
    """The charge (nC) the benchmark's stimulus puts into the block, from mefx's own
    stimulus field and the monodomain's own mass matrix: the solve's right-hand side is
    M (u + Δt (f + I_ext)), so each step injects χ C_m Δt 1ᵀ M I_ext, the nodal stimulus
    integrated over the mesh as its P1 interpolant; summed over the steps it is on."""
    import dolfinx
    from mpi4py import MPI

    from mefx.coupling import Simulation

    su = niederer.setup(dx_mm, 0.05)
    t = niederer.tissue()
    charge, n = 0.0, 0
    with Simulation(su, MPI.COMM_SELF) as sim:
        i_ext, m_i = dolfinx.fem.Function(sim.V), dolfinx.fem.Function(sim.V)
        while n * su.dt < su.stimuli[0].end + 1.0:
            if sim.stimulus.apply(n * su.dt, i_ext.x.array):
                sim.monodomain.M.mult(i_ext.x.petsc_vec, m_i.x.petsc_vec)
                charge += t.chi * t.cm * su.dt * m_i.x.petsc_vec.sum()
            n += 1
    return charge      # µA/µF · µF/cm² · /cm · ms · cm³ = µA ms = nC


def test_the_injected_stimulus_charge_against_the_benchmarks_and_its_change_with_dx():
    """The benchmark asks for 50 000 µA/cm³ × (1.5 mm)³ × 2 ms = 337.5 nC. mefx applies the
    current at the nodes in the cube, so it injects the integral of their P1 interpolant,
    which is 1 on the cubes of nodes inside and falls to 0 one element beyond: between
    (1.5 − Δx)³ and (1.5 + Δx)³ mm³ × 100 nC/mm³, an error that goes to 0 with Δx but not
    monotonically (it depends on whether 1.5 mm is a node). Measured: 375.0, 546.875,
    431.64, 339.0 nC (+11.1, +62.0, +27.9, +0.44 %) at Δx 1.0, 0.5, 0.25, 0.2 mm, and
    372.78 nC (+10.5 %, 1.5 mm a node again) at 0.1 mm (not run here: 25 s, 1.3 GB). Between
    the benchmark's 0.5 and 0.2 mm it shrinks 140-fold."""
    target = 50000.0 * 0.15 ** 3 * 2.0
    measured = {1.0: 375.0, 0.5: 546.875, 0.25: 431.640625, 0.2: 339.0}
    got = {dx: injected_charge(dx) for dx in measured}
    print({dx: f"{q:.6g} nC ({q / target - 1:+.3%})" for dx, q in got.items()})
    for dx, q in got.items():
        assert q == pytest.approx(measured[dx], rel=1e-9), dx
        assert (1.5 - dx) ** 3 * 100 <= q <= (1.5 + dx) ** 3 * 100, dx
    assert abs(got[0.2] - target) < abs(got[0.5] - target) / 100
    assert abs(got[0.2] / target - 1) < 0.005


QUADRATURE_SCRIPT = """
import json, sys
import numpy as np
import mefx
from mpi4py import MPI
from mefx.analysis.activation import ActivationTimes
from mefx.coupling import Simulation
from mefx.experiments import niederer

with Simulation(niederer.setup(1.0, 0.05, current="quadrature"), MPI.COMM_WORLD) as sim:
    act = ActivationTimes(threshold=0.0)
    sim.run(20.0, [act])
    n = sim.V.dofmap.index_map.size_local
    out = {"x": sim.coords[:n].tolist(), "V": sim.u.x.array[:n].tolist(),
           "Ca_i": sim.states["Ca_i"].x.array[:n].tolist(),
           "act": np.nan_to_num(act.times[:n], nan=-1.0, posinf=-1.0).tolist()}
with open(f"{sys.argv[1]}.{MPI.COMM_WORLD.rank}.json", "w") as fh:
    json.dump(out, fh)
"""


@pytest.mark.mpi
def test_the_quadrature_point_current_on_one_and_two_ranks_is_one_run(tmp_path):
    """The benchmark's block at Δx 1 mm with the ionic current at the quadrature points
    (``[ionic] current = "quadrature"``: the cell model at the points of each cell, the load
    assembled across the ranks' shared vertices), 20 ms on 1 and 2 ranks: V, Ca_i and the
    activation times at every node (matched by position) equal to 1e-10 (measured: V
    4e-12 mV, CG's rtol 1e-10), with part of the block activated (259 of 672 nodes) and V
    away from the nodal current's run by millivolts (the option took effect)."""
    from mpi4py import MPI
    from scipy.spatial import cKDTree

    from conftest import json_from_ranks
    from mefx.coupling import Simulation

    runs = json_from_ranks(tmp_path, QUADRATURE_SCRIPT, "quadrature")
    one = {k: np.asarray(v) for k, v in runs[1][0].items()}
    two = {k: np.concatenate([np.asarray(r[k]) for r in runs[2]]) for k in one}
    assert all(len(r["x"]) > 0 for r in runs[2])                 # both ranks own nodes
    dist, idx = cKDTree(two["x"]).query(one["x"])
    assert len(one["x"]) == len(two["x"]) == 672 and dist.max() < 1e-12
    for key in ("V", "Ca_i", "act"):
        diff = np.abs(one[key] - two[key][idx]).max()
        print(f"{key}: max |1 rank - 2 ranks| = {diff:.2e}")
        assert diff < 1e-10, key
    activated = one["act"] >= 0
    assert 100 < activated.sum() < len(activated)
    with Simulation(niederer.setup(1.0, 0.05), MPI.COMM_SELF) as sim:
        sim.run(20.0, [])
        d, j = cKDTree(sim.coords).query(one["x"])
        assert np.abs(sim.u.x.array[j] - one["V"]).max() > 1.0
