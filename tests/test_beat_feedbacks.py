"""The beat's feedbacks (mefx.beat.FEEDBACKS) each act, in their direction, by their size.

- geometric: D at quadrature points of the filled ventricle equals the pull-back
  J F⁻¹ d F⁻ᵀ written out here (d the tissue's fibre tensor along the deformed fibre
  F f0/|F f0|, F by central differences of the solid's deformed positions), and differs
  from the reference D;
- sac: one EP step after the first mechanics step, the potential of the ``sac`` beat
  exceeds the ``geometric`` one's (the same beat but for the SAC) by Δt times the current
  I = (V_peak − V_rest) G_s (λ − 1)⁺ (u_sac − ũ) at the beat's own λ and u;
- all: over the quick reproduction's first 60 ms (h = 0.4 cm, the EP refined once,
  excited from the endocardium at 20 ms after a 20 ms filling ramp), the deformation
  (``geometric``) brings the activation earlier, SAD's stress terms change D and move it by
  their small amount, the SAC brings it earlier again; with a feedback switched off its
  difference vanishes. The differences are the
  ones docs/ventricle.rst and lv_beat's docstring give for ``--quick``.

The file takes 36 s on one idle core (2026-12-25): the five 60 ms beats, built once.
"""

from dataclasses import replace

import numpy as np
import pytest
import ufl

from mefx.beat import Beat, BeatSetup
from mefx.geometry.ventricle import LeftVentricle

import dolfinx  # after mefx, which sets up MPI first

QUICK = BeatSetup(LeftVentricle(h=0.4), mech_every=200, duration=60.0, stimulus_ms=20.0,
                  ep_refinement=1, excite="endocardium")
"""The quick reproduction (mefx.experiments.lv_beat.SIZES["quick"]) cut at 60 ms (the whole wall
is activated by then; by 50 ms 99.2 % of the nodes are)."""


class AtStimulus:
    """The EP's potential, λ and D's cell averages after the mechanics step at the stimulus
    time (before it)."""

    name = "at_stimulus"

    def start(self, beat):
        self.u = self.lam = None

    def after_mechanics(self, beat, state):
        if abs(state.t - beat.setup.stimulus_ms) < 1e-9:
            self.u = beat.sim.u.x.array.copy()
            self.lam = beat.sim.lam.x.array.copy()
            n = beat.meshes.ep_cells[2]                   # D's cell averages, owned cells
            self.D = beat.meshes.ep_average("D", beat.D)[:n].reshape(-1, 3, 3)

    def finish(self, beat):
        return None


@pytest.fixture(scope="module")
def quick():
    """The five feedbacks over the first 60 ms: per feedback the run, its per-node
    activation map and the observer at the stimulus."""
    runs = {}
    for feedback in ("none", "geometric", "sad", "sac", "sad+sac"):
        seen = AtStimulus()
        with Beat(replace(QUICK, feedback=feedback), observers=[seen]) as beat:
            out = beat.run()
            act = beat.maps.local()["activation_ms"].copy()
        runs[feedback] = {"out": out, "activation": act, "seen": seen}
    return runs


@pytest.fixture(scope="module")
def first_step():
    """``geometric`` and ``sac`` on the solid's own mesh (h = 0.4 cm) stopped after the
    first mechanics step (10 ms, the cavity filling, stimulus at 20 ms): identical up to
    there (λ = 1 before it, so no SAC current), the Beats left open."""
    base = BeatSetup(LeftVentricle(h=0.4), mech_every=200, duration=30.0, stimulus_ms=20.0,
                     excite="endocardium")
    beats = {f: Beat(replace(base, feedback=f)) for f in ("geometric", "sac")}
    for b in beats.values():
        b.run(until=10.0)
    yield beats
    for b in beats.values():
        b.close()


def _at_points(expr, mesh, points, cells):
    return dolfinx.fem.Expression(expr, points).eval(mesh, cells)


def test_geometric_D_is_the_pull_back_of_the_deformed_fibre_tensor(first_step):
    """At the degree-2 quadrature points of 20 cells of the filled ventricle: D of the beat
    equals J F⁻¹ d F⁻ᵀ, d = d_t I + (d_l − d_t) f ⊗ f, f = F f0/|F f0|, with F by central
    differences (h = 1e-5 cm) of the solid's deformed positions — exact for the quadratic
    displacement up to the geometry's curvature: agreement 1e-6 relative. The filled wall
    changed D by a few per cent of the reference tensor (measured below)."""
    import basix

    beat = first_step["geometric"]
    assert beat.record[-1]["t_ms"] == pytest.approx(10.0) and beat.record[-1]["phase"] == "filling"
    mesh = beat.domain.mesh
    tissue = beat.setup.tissue
    n_local = mesh.topology.index_map(3).size_local
    cells = np.linspace(0, n_local - 1, 20).astype(np.int32)
    points, _ = basix.make_quadrature(mesh.basix_cell(), 2)
    D = _at_points(beat.D, mesh, points, cells).reshape(-1, 3, 3)
    X = _at_points(ufl.SpatialCoordinate(mesh), mesh, points, cells).reshape(-1, 3)
    f0 = _at_points(beat.solid.f0, mesh, points, cells).reshape(-1, 3)
    # the fibre D reads is the helix rule's at the point, to the P2 interpolation's error
    # (cos of the angle within 0.5 % of 1 at h = 0.4 cm)
    rule = beat.setup.ventricle.fibres().arrays(X)[0]
    assert np.abs(np.abs(np.sum(f0 * rule, axis=1)) - 1).max() < 1e-2
    h = 1e-5
    worst, changed = 0.0, []
    for x, Dk, fk in zip(X, D, f0):
        F = np.empty((3, 3))
        for j in range(3):
            e = np.zeros(3)
            e[j] = h
            plus, minus = beat.solid.deformed(np.array([x + e, x - e]))
            F[:, j] = (plus - minus) / (2 * h)
        f = F @ fk / np.linalg.norm(F @ fk)
        d = tissue.d_t * np.eye(3) + (tissue.d_l - tissue.d_t) * np.outer(f, f)
        Finv = np.linalg.inv(F)
        hand = np.linalg.det(F) * Finv @ d @ Finv.T
        worst = max(worst, np.abs(Dk - hand).max() / np.abs(hand).max())
        reference = tissue.d_t * np.eye(3) + (tissue.d_l - tissue.d_t) * np.outer(fk, fk)
        changed.append(np.abs(Dk - reference).max() / np.abs(reference).max())
    print(f"\ngeometric D against the hand pull-back: {worst:.2e}; D - D_reference: "
          f"max {max(changed):.3f}, median {np.median(changed):.3f} of |D|")
    assert worst < 1e-6
    assert max(changed) > 0.02             # the deformation acts on D


def test_the_sac_depolarises_the_stretched_wall_by_its_closed_form(first_step):
    """One EP step (Δt = 0.05 ms) from the same state, λ of the first mechanics step in the
    EP: u_sac − u_geometric = Δt I_sac smoothed by one implicit diffusion solve (relative
    effect Δt D/h² ≈ 1e-3), I_sac = (V_peak − V_rest) G_s (λ − 1)⁺ (0.4 − ũ),
    ũ = (u − V_rest)/(V_peak − V_rest), G_s = 0.125 /ms, range (−85.23, 40) mV."""
    geo, sac = first_step["geometric"], first_step["sac"]
    u0 = sac.sim.u.x.array.copy()
    assert np.array_equal(u0, geo.sim.u.x.array)          # identical up to here
    lam = sac.sim.lam.x.array.copy()
    assert np.array_equal(lam, sac.lam.x.array)           # the solid's λ, in the EP
    assert lam.max() > 1.01                               # the filled wall is stretched
    assert geo.sim.mef is None and sac.sim.mef is not None  # geometric: no λ acts in the EP
    rest, peak = sac.setup.potential_range
    span = peak - rest
    current = span * sac.setup.gs * np.maximum(lam - 1.0, 0.0) * (0.4 - (u0 - rest) / span)
    for b in (geo, sac):
        b.sim.step()
    du = sac.sim.u.x.array - geo.sim.u.x.array
    dt = sac.setup.dt
    err = np.abs(du - dt * current).max() / np.abs(dt * current).max()
    print(f"\nSAC one step: max Δu {du.max():.4g} mV, Δt I_sac max {dt * current.max():.4g} mV, "
          f"relative difference {err:.2e}")
    assert err < 0.02
    assert du.max() > 0.9 * dt * current.max() > 0


@pytest.mark.slow
def test_the_sac_depolarises_the_resting_stretched_wall_before_the_stimulus(quick):
    """At 20 ms, after 20 ms of filling and before the stimulus, the stretched wall of the
    ``sac`` beat rests above the ``geometric`` one's: at the nodes stretched by more than
    3 % by 0.67 mV on average (0.85 at most; λ up to 1.05), elsewhere by little either way
    (−0.012 mV at the least: the depolarised neighbours' currents)."""
    geo, sac = quick["geometric"]["seen"], quick["sac"]["seen"]
    du = sac.u - geo.u
    stretched = sac.lam > 1.03
    print(f"\nat 20 ms: λ max {sac.lam.max():.4f}; u_sac - u_geometric over λ > 1.03 "
          f"({stretched.sum()} nodes): mean {du[stretched].mean():.4f}, max {du.max():.4f} mV;"
          f" min anywhere {du.min():.2e}")
    assert stretched.sum() > 50
    assert du.min() > -0.05
    assert du[stretched].mean() > 0.5


ACTIVATION_MINUS_NONE = {"geometric": -0.913, "sad": -0.923, "sac": -1.742, "sad+sac": -1.750}
"""Mean per-node activation time minus ``none``'s, ms: docs/ventricle.rst and lv_beat's
docstring for ``--quick`` (400 ms; the activation is over by 60 ms, so the same)."""


@pytest.mark.slow
def test_each_feedback_moves_the_activation_by_its_documented_amount(quick):
    """Per node, activation − none's, averaged: the documented quick numbers to 0.002 ms
    (they are printed to 3 decimals). Directions: the deformation earlier (the filled wall
    stretched and thinned: the wave crosses it sooner), the SAC earlier again (it
    depolarises the stretched wall towards threshold: the test above), SAD's stress terms
    by a measured −0.010 ms (they lower tr D by 0.28 % on average at the stimulus, by up
    to 0.54 % in a cell, raise it by up to 0.14 %: the net of the terms along and across
    the fibres, measured rather than predicted). Each difference vanishes with its
    feedback switched off, which the bounds on each part below refuse."""
    base = quick["none"]
    assert base["out"]["maps"]["activation"]["fraction"] == 1.0
    assert base["out"]["maps"]["activation"]["mean_ms"] == pytest.approx(32.97, abs=0.006)
    diff = {}
    for f, documented in ACTIVATION_MINUS_NONE.items():
        run = quick[f]
        assert run["out"]["stopped"] is None, run["out"]["stopped"]
        assert run["out"]["maps"]["activation"]["fraction"] == 1.0
        diff[f] = float(np.mean(run["activation"] - base["activation"]))
    print("\nactivation - none, mean ms: " + ", ".join(f"{k} {v:+.4f}" for k, v in diff.items()))
    trace = {f: np.trace(quick[f]["seen"].D, axis1=1, axis2=2) for f in ("geometric", "sad")}
    change = trace["sad"] / trace["geometric"] - 1
    print(f"tr D sad / geometric - 1 at 20 ms over cells: mean {change.mean():+.3e}, "
          f"min {change.min():+.3e}, max {change.max():+.3e}")
    assert -5e-3 < change.mean() < -1e-3                          # SAD acts on D
    for f, documented in ACTIVATION_MINUS_NONE.items():
        assert diff[f] == pytest.approx(documented, abs=0.002), f
    # each feedback's own part, with its sign
    assert diff["geometric"] < -0.5                               # the deformation
    assert diff["sac"] - diff["geometric"] < -0.5                 # the SAC on top of it
    assert -0.05 < diff["sad"] - diff["geometric"] < -0.002       # SAD's stress terms
    assert diff["sad+sac"] - diff["sac"] < -0.002


@pytest.mark.slow
def test_each_feedback_changes_the_pv_loop_its_own_way(quick):
    """Over the first 60 ms (filling, then isovolumic contraction from 20 ms): the same
    end-diastole in all five (the feedbacks act on the EP only); the earlier activation
    raises the pressure sooner — by 60 ms the SAC beats' pressure is above the others'."""
    p = {f: np.array([r["cavity_pressure_kPa"] for r in run["out"]["record"]])
         for f, run in quick.items()}
    V = {f: np.array([r["cavity_volume_mL"] for r in run["out"]["record"]])
         for f, run in quick.items()}
    for f in p:
        n_fill = 3                                            # 0, 10, 20 ms
        # to the circulation's volume_rtol 5e-7 (2.6e-8 apart at 20 ms: the SAC's
        # depolarisation moves Ca_i and so Land's states by a trace before the stimulus)
        np.testing.assert_allclose(V[f][:n_fill], V["none"][:n_fill], rtol=5e-7, err_msg=f)
    print("\np at 60 ms (kPa): " + ", ".join(f"{f} {x[-1]:.5f}" for f, x in p.items()))
    assert p["sac"][-1] > p["geometric"][-1] > p["none"][-1]
