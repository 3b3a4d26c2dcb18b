"""Commotio cordis (issue 35): the impact's pulse law and patch, the [impact] section, the
SAC presets against their closed form, the outcome rule on constructed records (nothing, a
planar wave, a rotor, a dying rotor), the T-wave peak on a constructed ECG."""

import math

import numpy as np
import pytest
from mpi4py import MPI

from conftest import assert_scenario_rejected
from mefx.analysis.outcome import ImpactActivations, OutcomeRule, t_wave_peak
from mefx.experiments import commotio
from mefx.impact import Impact, PATCH, patch_facets
from mefx.loading import TimeLaw
from mefx.mef import StretchActivatedCurrent


# -- the pulse ---------------------------------------------------------------------------

def test_pulse_is_one_sin2_hump_and_then_nothing():
    law = TimeLaw("pulse", t2=100.0, period=10.0)
    for t in (0.0, 99.99, 110.01, 115.0, 200.0, 1e6):
        assert law.factor(t) == 0.0
    for t in (100.0, 101.0, 102.5, 105.0, 107.3, 110.0):
        assert law.factor(t) == pytest.approx(math.sin(math.pi * (t - 100.0) / 10.0) ** 2, abs=1e-15)
    assert law.factor(105.0) == pytest.approx(1.0)
    # sin2 goes on: the pulse is the law that stops after one period
    assert TimeLaw("sin2", t2=100.0, period=10.0).factor(115.0) == pytest.approx(1.0)


def test_impact_is_a_pressure_on_the_patch_with_the_pulse():
    imp = Impact(t_ms=50.0, peak=30.0, centre=(3.1, 6.2), radius=0.4, duration_ms=8.0)
    bc = imp.pressure()
    assert (bc.region, bc.value) == (PATCH, 30.0)
    assert bc.law == TimeLaw("pulse", t2=50.0, period=8.0)
    with pytest.raises(ValueError, match="Impact.radius"):
        Impact(50.0, 30.0, (3.1, 6.2), radius=0.0)
    with pytest.raises(ValueError, match="Impact.peak"):
        Impact(50.0, -1.0, (3.1, 6.2))


def test_patch_facets_by_distance_of_their_midpoints():
    mid = np.array([[0.05 + 0.1 * k, 1.0] for k in range(20)])
    inside = patch_facets(mid, (1.0, 1.0), 0.3)
    # midpoints 0.75, 0.85, …, 1.25 lie within 0.3 of x = 1 (0.7 and 1.3 are not midpoints)
    assert np.flatnonzero(inside).tolist() == [7, 8, 9, 10, 11, 12]


def test_with_patch_splits_the_top_edge():
    from mefx.geometry import Slab
    from mefx.impact import with_patch

    slab = Slab(2.0, 2.0, 20, 20)
    dom = with_patch(slab.domain(MPI.COMM_WORLD), "top", (1.0, 2.0), 0.3)
    _, top = dom.region("top")
    _, patch = dom.region(PATCH)
    _, bottom = dom.region("bottom")
    n = lambda a: MPI.COMM_WORLD.allreduce(len(a), op=MPI.SUM)  # noqa: E731
    assert n(top) == 20 and n(bottom) == 20 and n(patch) == 6     # as the midpoints above
    assert set(patch.tolist()) <= set(top.tolist())


# -- the scenario's [impact] ------------------------------------------------------------

SLAB = 'name = "i"\n[mesh]\nn = 8\n[time]\nduration = 1.0\n'
MECH = '[mechanics]\nbcs = [{kind = "fixed", region = "bottom"}]\n'


@pytest.mark.parametrize("toml, message", [
    (SLAB + '[impact]\nat_ms = 1.0\npeak = 3.0\ncentre = [3.1, 6.2]\n', "impact: a blow is a load on the solid"),
    (SLAB + MECH + '[impact]\nat_ms = 1.0\npeak = 3.0\ncentre = [3.1, 6.2, 0.0]\n', "impact.centre"),
    (SLAB + MECH + '[impact]\nat_ms = 1.0\npeak = 3.0\ncentre = [3.1, 6.2]\nsurface = "epi"\n',
     "impact.surface"),
    (SLAB + MECH + '[impact]\nat_ms = 1.0\npeak = -3.0\ncentre = [3.1, 6.2]\n', "impact.peak"),
    (SLAB + MECH + '[impact]\nat_ms = 1.0\npeak = 3.0\ncentre = [3.1, 6.2]\nduration_ms = 0\n',
     "impact.duration_ms"),
    (SLAB + MECH + '[impact]\nat_ms = 1.0\npeak = 3.0\ncentre = [3.1, 6.2]\nspeed = 40\n', "impact.speed"),
])
def test_a_bad_impact_section_is_refused_naming_its_key(tmp_path, toml, message):
    assert_scenario_rejected(tmp_path, toml, message)


def test_the_impact_joins_the_solid_bcs_and_a_loading_becomes_bcs():
    from mefx import scenario as scn
    from mefx.solid.bcs import Displacement, Fixed, Pressure

    sc = scn.from_dict({"mesh": {"n": 8}, "mechanics": {"loading": "cv-static"},
                        "impact": {"at_ms": 5.0, "peak": 2.0, "centre": [3.1, 6.2]}})
    ms = sc.mechanics_setup()
    assert ms.loading is None
    kinds = [type(b) for b in ms.bcs]
    assert kinds == [Fixed, Displacement, Pressure]
    assert ms.bcs[-1].law.kind == "pulse" and ms.bcs[-1].region == PATCH
    from mefx.impact import PatchedSlab, scenario_geometry

    g = scenario_geometry(sc)
    assert isinstance(g, PatchedSlab) and g.patch_centre == (3.1, 6.2)


# -- the SAC ------------------------------------------------------------------------------

def test_the_non_selective_preset_is_the_paper_current_with_its_reversal():
    """mefx's SAC G_s (λ−1)₊ (u_sac − u) with the preset's u_sac equals −g (λ−1)₊ (V − E) in
    mV / 100 mV at every λ, V: E = −10 mV is u = 0.75 on Fenton–Karma's −85…+15 mV."""
    ns = commotio.SAC_NONSELECTIVE
    eq = commotio.equivalent_sac([ns])
    assert eq == {"gs": ns.g, "u_sac": pytest.approx(0.75)}
    lam = np.array([0.9, 1.0, 1.05, 1.2, 1.6])
    V = np.array([-85.0, -60.0, -10.0, 5.0, 15.0])
    u = (V + 85.0) / 100.0
    ours = StretchActivatedCurrent(**eq).current(lam, u)
    closed = -ns.g * np.maximum(lam - 1.0, 0.0) * (V - ns.e_mv) / 100.0
    assert np.allclose(ours, closed, atol=1e-15)


def test_two_channels_sum_into_one():
    k = commotio.SacChannel("K", 0.05, -90.0, "")
    ns = commotio.SAC_NONSELECTIVE
    eq = commotio.equivalent_sac([ns, k])
    lam, V = 1.3, np.linspace(-90, 20, 12)
    u = (V + 85.0) / 100.0
    ours = StretchActivatedCurrent(**eq).current(np.full_like(u, lam), u)
    closed = -sum(c.g * (lam - 1.0) * (V - c.e_mv) for c in (ns, k)) / 100.0
    assert np.allclose(ours, closed, atol=1e-14)


# -- the outcome rule on constructed runs --------------------------------------------------

class FakeSim:
    """What ImpactActivations reads of a Simulation."""

    def __init__(self, n):
        self.comm = MPI.COMM_SELF
        self.t = 0.0
        self.u = type("F", (), {})()
        self.u.x = type("X", (), {"array": np.zeros(n)})()
        self.lam = type("F", (), {})()
        self.lam.x = type("X", (), {"array": np.ones(n)})()
        self.gatherer = type("G", (), {"n_owned": n})()


GRID = np.stack(np.meshgrid(np.linspace(-3, 3, 31), np.linspace(-3, 3, 31)), -1).reshape(-1, 2)
RULE = OutcomeRule(cycle_ms=100.0, n_cycles=2.0)
T_IMPACT = 10.0


def record(u_of_t, t_end=300.0, dt=1.0, tips_of_t=lambda t: 0):
    """Drive ImpactActivations with u(t) on GRID; tip samples every 2 ms from the impact."""
    sim = FakeSim(len(GRID))
    obs = ImpactActivations(T_IMPACT)
    sim.u.x.array[:] = u_of_t(0.0)
    obs.start(sim)
    tips_t, tips_n = [], []
    for k in range(1, int(round(t_end / dt)) + 1):
        sim.t = k * dt
        sim.u.x.array[:] = u_of_t(sim.t)
        obs.after_step(sim)
        if sim.t >= T_IMPACT and k % 2 == 0:
            tips_t.append(sim.t)
            tips_n.append(tips_of_t(sim.t))
    rec = obs.finish(sim)["impact_activations"]
    return rec, RULE.classify(rec, tips_t, tips_n, T_IMPACT)


def planar(t):
    """A wave entering at x = −3 at t = 20 ms, 0.1 cm/ms, 80 ms long."""
    s = t - 20.0 - (GRID[:, 0] + 3.0) / 0.1
    return ((s >= 0) & (s < 80.0)).astype(float)


def rotor(t, period=60.0, death=None):
    """A rotor about the origin from t = 20 ms: the excited arc a third of a turn; a
    ``death`` time ends it (everything at rest after)."""
    if t < 20.0 or (death is not None and t >= death):
        return np.zeros(len(GRID))
    theta = np.arctan2(GRID[:, 1], GRID[:, 0])
    phase = np.mod(theta - 2 * np.pi * (t - 20.0) / period, 2 * np.pi)
    core = np.hypot(*GRID.T) < 0.3
    return ((phase < 2 * np.pi / 3) & ~core).astype(float)


def test_nothing_after_the_impact_is_none():
    rec, out = record(lambda t: np.zeros(len(GRID)))
    assert out.kind == "none" and rec["fraction_once"] == 0.0 and rec["first_ms"] is None


def test_a_local_response_is_none():
    local = np.hypot(*GRID.T) < 0.5            # 2.6 % of the nodes: no propagated beat
    rec, out = record(lambda t: (local & (t > 15) & (t < 60)).astype(float))
    assert out.kind == "none" and 0 < rec["fraction_once"] < RULE.beat_fraction


def test_a_planar_wave_is_one_premature_beat():
    rec, out = record(planar)
    assert out.kind == "premature"
    assert rec["fraction_once"] == 1.0 and rec["fraction_twice"] == 0.0
    assert rec["first_ms"] == 20.0


def test_a_rotor_still_turning_two_cycles_later_is_sustained():
    rec, out = record(rotor, tips_of_t=lambda t: 1 if t >= 20 else 0)
    assert out.kind == "sustained" and out.tips_at_check == 1
    assert rec["fraction_twice"] > 0.9 and rec["max_count"] == 5     # 20 + 60 k < 300


def test_a_dying_rotor_is_non_sustained_reentry():
    rec, out = record(lambda t: rotor(t, death=150.0),
                      tips_of_t=lambda t: 1 if 20 <= t < 150 else 0)
    assert out.kind == "reentry" and out.tips_at_check == 0
    assert rec["fraction_twice"] > 0.9


def test_activity_before_the_impact_is_not_counted():
    rec, _ = record(lambda t: float(3.0 <= t < 8.0) * np.ones(len(GRID)))   # T_IMPACT = 10
    assert rec["fraction_once"] == 0.0


def test_a_run_that_ended_before_the_check_is_not_sustained():
    rec, _ = record(rotor, t_end=150.0, tips_of_t=lambda t: 1 if t >= 20 else 0)
    out = RULE.classify(rec, [148.0, 150.0], [1, 1], T_IMPACT)
    assert out.kind == "reentry" and "ended before" in out.reason


# -- the T wave --------------------------------------------------------------------------

def test_t_wave_peak_after_the_qrs():
    t = np.arange(0.0, 400.0, 1.0)
    qrs = 0.04 * np.exp(-((t - 70.0) / 25.0) ** 2)          # larger than the T wave
    tw = -0.02 * np.exp(-((t - 253.0) / 40.0) ** 2)
    peak = t_wave_peak(t, qrs + tw, qrs_end=140.0, beat_end=400.0)
    assert peak["t_ms"] == 253.0 and peak["sign"] == -1
    with pytest.raises(ValueError, match="no ECG sample"):
        t_wave_peak(t, qrs + tw, 500.0, 600.0)


# -- the window from outcomes ------------------------------------------------------------

def test_window_edges_are_the_middles_of_their_brackets():
    runs = {o: {"outcome": k} for o, k in [(-80.0, "none"), (-60.0, "premature"),
                                           (-50.0, "reentry"), (-40.0, "sustained"),
                                           (-30.0, "reentry"), (-20.0, "premature"),
                                           (0.0, "none")]}
    w = commotio.windows({40.0: runs})[40.0]
    assert (w["lower_ms"], w["upper_ms"], w["width_ms"]) == (-55.0, -25.0, 30.0)
    assert w["lower_bracket"] == [-60.0, -50.0] and w["upper_bracket"] == [-30.0, -20.0]
    assert commotio.windows({40.0: runs}, ("sustained",))[40.0]["width_ms"] == 10.0
    assert commotio.windows({40.0: {0.0: {"outcome": "none"}}})[40.0] is None


# -- the patch's stretch field ------------------------------------------------------------

def _stretch(peak, diagonal="crossed", n=16):
    from mefx import runner
    from mefx import scenario as scn

    sc = scn.from_dict({"mesh": {"n": n, "length": 2.0, "diagonal": diagonal},
                        "mechanics": {"bcs": [{"kind": "fixed", "region": "bottom"}],
                                      "scheme": "literal"},
                        "impact": {"at_ms": 0.0, "peak": peak, "centre": [1.0, 2.0],
                                   "radius": 0.3, "duration_ms": 10.0}})
    with runner.simulation(sc, MPI.COMM_SELF) as sim:
        sim.feedback.update(5.0, sim.monodomain)          # the pulse's peak: factor 1
        return sim.coords.copy(), sim.lam.x.array.copy()


def test_the_patch_stretch_is_local_symmetric_and_linear_at_small_load():
    """At a peak of 1e-3 c1 the solid is linear: doubling the pressure doubles λ − 1 (to the
    second-order terms, ~ε); on the crossed mesh the field is mirror symmetric about the
    patch's centre line x = 1; it is largest just under the patch (0.25 cm deep here) and
    under half that 1.2 cm away."""
    x, lam1 = _stretch(0.006)
    _, lam2 = _stretch(0.012)
    e1, e2 = lam1 - 1.0, lam2 - 1.0
    big = np.abs(e1).max()
    assert 1e-5 < big < 1e-2
    assert np.abs(e2 - 2 * e1).max() < 0.02 * big
    mirror = np.lexsort((x[:, 1], np.round(2.0 - x[:, 0], 9)))
    order = np.lexsort((x[:, 1], np.round(x[:, 0], 9)))
    assert np.allclose(e1[order], e1[mirror], atol=1e-6 * big)
    r = np.hypot(x[:, 0] - 1.0, x[:, 1] - 2.0)
    k = int(np.argmax(e1))
    assert e1[k] == big and r[k] < 0.6              # fibres along x stretch most just under it
    assert np.abs(e1[r > 1.2]).max() < 0.5 * big


# -- the scan's bisections on a known map --------------------------------------------------

T_PEAK = 1454.0


def truth(p, o):
    """Re-entry for p ≥ 44 + 0.2 (o + 27) on −27 ≤ o ≤ 2 ms from the T peak; a beat at
    p ≥ 38 after −20 ms; nothing otherwise."""
    if -27.0 <= o <= 2.0 and p >= 44.0 + 0.2 * (o + 27.0):
        return "reentry"
    return "premature" if p >= 38.0 and o > -20.0 else "none"


class KnownMap:
    """A context whose sweep answers from :func:`truth` with the records the rule reads."""

    def __init__(self):
        self.asked = []

    def sweep(self, cases, folder, label, fn=None):
        out = {}
        for c in cases:
            imp = c.params["scenario"]["impact"]
            p, o = imp["peak"], imp["at_ms"] - T_PEAK
            self.asked.append((p, round(o, 6)))
            f1, f2 = {"none": (0.0, 0.0), "premature": (1.0, 0.0),
                      "reentry": (1.0, 0.4)}[truth(p, o)]
            out[c.key] = {"impact_activations": {"fraction_once": f1, "fraction_twice": f2,
                                                 "lambda_max": 1.5, "first_ms": None},
                          "spiral_tips": {"series": {"t_ms": [imp["at_ms"]], "tips": [0]}}}
        return out


def test_the_scan_and_its_bisections_find_a_known_window(tmp_path):
    size = commotio.Sizes(50, 0.1, (-100.0, -70.0, -40.0, -10.0, 20.0, 50.0), (30.0, 40.0, 50.0),
                          3.75, 2.0, 20)
    rule = OutcomeRule(commotio.CYCLE_MS, size.n_cycles)
    ctx = KnownMap()
    sac = commotio.equivalent_sac([commotio.SAC_NONSELECTIVE])
    known = commotio._bisect_scan(ctx, tmp_path, size, T_PEAK, size.offsets, size.peaks, sac,
                                  "sac", rule)
    assert all(truth(p, o) == r["outcome"] for p in known for o, r in known[p].items())
    w = commotio.windows(known)
    assert w[30.0] is None and w[40.0] is None
    lo, hi = w[50.0]["lower_ms"], w[50.0]["upper_ms"]
    assert abs(lo - -27.0) <= 1.875 and abs(hi - 2.0) <= 1.875         # half the resolution
    for a, b in (w[50.0]["lower_bracket"], w[50.0]["upper_bracket"]):
        assert b - a <= size.resolution_ms
    th = commotio._bisect_pressure(ctx, tmp_path, size, T_PEAK, known, sac, rule)
    assert set(th) == set(w[50.0]["offsets_in"])
    for o, t in th.items():
        exact = 44.0 + 0.2 * (o + 27.0)
        assert t["bracket"][1] - t["bracket"][0] <= size.pressure_resolution
        assert t["bracket"][0] < exact <= t["bracket"][1]
    assert len(ctx.asked) == len(set(ctx.asked))                         # nothing run twice


def test_the_impact_block_of_the_docs_is_a_valid_scenario():
    import re
    import textwrap
    import tomllib

    from conftest import ROOT
    from mefx import scenario as scn

    page = (ROOT / "docs" / "commotio.rst").read_text()
    block = re.search(r"\.\. code-block:: toml\n\n((?:   .*\n|\n)+)", page).group(1)
    sc = scn.from_dict(tomllib.loads(textwrap.dedent(block)))
    assert sc.impact.build() == Impact(1434.0, 50.0, (3.1, 6.2), 0.6, 10.0, "top")
    assert sc.mechanics_setup().bcs[-1].region == PATCH
