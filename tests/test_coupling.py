"""The coupled electromechanical loop (SPEC §3, §5, §6) against independent truth."""

import gc
import json
import shutil
import weakref

import numpy as np
import pytest

from conftest import COUPLED, mefx_cmd, run_whole_and_killed_then_resumed
from mefx.analysis.activation import ActivationTimes
from mefx.coupling import ElectroSetup, MechanicsSetup, Simulation
from mefx.diffusion import StressAssistedDiffusion
from mefx.geometry import Slab
from mefx.loading import TimeLaw, preset
from mefx.mef import ActiveTension, FeedbackStep, StretchActivatedCurrent
from mefx.monodomain import Monodomain
from mefx.stimulus import Stimulus, strip


def mefx_here(*args):
    """The mefx command line in this process (the same commands, less a start of Python
    each): returncode, stdout and stderr as conftest.mefx_cmd gives them."""
    from types import SimpleNamespace

    from typer.testing import CliRunner

    from mefx.cli import app

    r = CliRunner().invoke(app, [str(a) for a in args])
    if r.exception is not None and not isinstance(r.exception, SystemExit):
        raise r.exception
    return SimpleNamespace(returncode=r.exit_code, stdout=r.stdout, stderr=r.stderr)


def cv(*args):
    r = mefx_here("cv", "--json", *args)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_geometry_alone_keeps_the_physical_speed(tmp_path):
    """D1 = D2 = G_s = 0 under cv-static: D = J D0 C⁻¹ is isotropic D0 on the deformed
    slab, so the physical CV is the unloaded one (within 1 %, on a slab fine enough that
    the stretched cells do not add visible mesh error: 1.55 cm, h = 0.031). The
    physical/reference CV ratio is the local stretch dx/dX averaged over the fit line;
    on the centre line dx/dX = λ = √C11 (φ_y = 0 there by symmetry), so the ratio lies in
    the range of the solid's own λ field over the fit nodes (measured 1.273–1.301).
    The homogeneous case, where it is exactly λ, is in test_mef_closed_form."""
    unloaded = cv("--n", "50", "--length", "1.55")
    loaded = cv("--n", "50", "--length", "1.55", "--loading", "cv-static", "--d2-rule", "zero")
    assert loaded["cv_m_per_s"] == pytest.approx(unloaded["cv_m_per_s"], rel=0.01)
    ratio = loaded["cv_m_per_s"] / loaded["cv_reference_m_per_s"]
    r = mefx_here("mechanics", "--n", "50", "--length", "1.55", "--json", "--out", tmp_path)
    assert r.returncode == 0, r.stderr
    state = np.load(tmp_path / "state.npz")
    X = state["coords"]
    on_line = (np.abs(X[:, 1] - 0.775) < 1e-9) & (X[:, 0] >= 1.55 / 3 - 1e-9) & (X[:, 0] <= 2 * 1.55 / 3 + 1e-9)
    lam = state["lambda"][on_line]
    print(f"CV ratio {ratio:.5f}, λ on the fit line {lam.min():.5f}…{lam.max():.5f}")
    assert on_line.sum() == loaded["fit"]["fit_nodes"]
    assert lam.min() > 1.1
    assert lam.min() <= ratio <= lam.max()


def test_stretch_activated_current_is_the_formula_pointwise():
    rng = np.random.default_rng(1)
    u, lam = rng.uniform(-0.1, 1.2, 1000), rng.uniform(0.8, 1.4, 1000)
    i_ext = rng.uniform(0, 1, 1000)
    sac, act = StretchActivatedCurrent(gs=0.2, u_sac=0.4), ActiveTension()
    ta = rng.uniform(0, 5, 1000)
    ta0, out = ta.copy(), np.empty(1000)
    FeedbackStep(sac, act)(u, lam, ta, i_ext, 0.1, out)
    expected = i_ext + np.where(lam > 1, 0.2 * (lam - 1) * (0.4 - u), 0.0)
    np.testing.assert_allclose(out, expected, rtol=1e-14, atol=1e-15)
    assert np.all(out[lam < 1] == i_ext[lam < 1])
    eps = np.where(u < 0.005, 0.1, 1.0)
    np.testing.assert_allclose(ta, ta0 + 0.1 * eps * (9.58 * u - ta0), rtol=1e-14)


def _s1(slab):
    return (Stimulus(strip("left", 3 * slab.h, slab.lx, slab.ly), 0.0, 2.0, 2.0),)


def _coupled_vs_deformed_mesh(n):
    slab = Slab.square(3.1, n)
    ms = MechanicsSetup(preset("cv-static"), sad=StressAssistedDiffusion(d2=0.0))
    coupled = Simulation(ElectroSetup(geometry=slab, stimuli=_s1(slab), mechanics=ms))
    a = ActivationTimes()
    coupled.run(130.0, [a])

    plain = Simulation(ElectroSetup(geometry=slab, stimuli=_s1(slab)))
    coupled.feedback.prepare_output()
    phi = coupled.feedback.fields.displacement          # P1 at the vertices
    phi.interpolate(coupled.mechanics.state.sub(0))
    x, geo = plain.mesh.geometry.x, plain.mesh.geometry.dofmaps[0]
    node_dof = np.empty(len(x), dtype=np.int64)     # same mesh construction, same numbering
    node_dof[geo.reshape(-1)] = phi.function_space.dofmap.list.reshape(-1)
    x[:, :2] += phi.x.array.reshape(-1, 2)[node_dof]
    plain.monodomain = Monodomain(plain.V, 1e-3, plain.dt)
    b = ActivationTimes()
    plain.run(130.0, [b])
    assert np.all(~np.isnan(a.times)) and np.all(~np.isnan(b.times))
    return np.abs(a.times - b.times), b.times


def test_coupled_run_equals_plain_ep_on_the_deformed_mesh():
    """G_s = D1 = D2 = 0: the coupled run (reference mesh, D = J D0 C⁻¹ of the P2
    displacement) against plain EP with D0 on the mesh moved to x = X + φ (P1 geometry).
    They differ by how the geometry is represented, an error that vanishes with h. On a
    3.1 cm slab (activation over ~90 ms), measured: 24² max 0.41 ms / mean 0.092 ms,
    48² max 0.17 ms / mean 0.016 ms; an unloaded slab is ~25 ms off. (The maxima carry a
    jitter of the Heaviside switches: D perturbed by 3e-6 relative moves single nodes by up
    to 0.09 ms at 24², 0.04 ms at 48².)"""
    coarse, _ = _coupled_vs_deformed_mesh(24)
    fine, deformed_times = _coupled_vs_deformed_mesh(48)
    print(f"max/mean |coupled - deformed mesh|: 24² {coarse.max():.3f}/{coarse.mean():.4f} ms, "
          f"48² {fine.max():.3f}/{fine.mean():.4f} ms")
    assert fine.max() < 0.3 and fine.mean() < 0.03
    assert fine.max() < coarse.max() / 2 and fine.mean() < coarse.mean() / 4
    slab = Slab.square(3.1, 48)
    unloaded = Simulation(ElectroSetup(geometry=slab, stimuli=_s1(slab)))
    c = ActivationTimes()
    unloaded.run(130.0, [c])
    assert np.nanmax(np.abs(c.times - deformed_times)) > 50 * fine.max()


def test_indefinite_diffusion_stops_with_where_and_when():
    args = ("cv", "--n", "20", "--loading", "cv-static", "--d1", "-7.5e-5", "--d2-rule", "tenth")
    r = mefx_here(*args)
    assert r.returncode == 4
    assert "not positive definite: smallest eigenvalue -" in r.stderr and "at t = 0 ms" in r.stderr
    assert "cm (reference)" in r.stderr
    r = mefx_here(*args, "--record-indefinite", "--json")
    assert r.returncode == 0, r.stderr
    line = json.loads(r.stdout)
    assert line["propagated"] is False and "indefinite diffusion" in line["reason"]


def test_a_non_finite_field_stops_the_run_and_says_where():
    """u is checked every step, every field each FULL_CHECK_EVERY-th: a NaN gate that does
    not reach u (FK's v below u_c) stops the run at the next full check, still named."""
    from mefx.coupling import FULL_CHECK_EVERY

    slab = Slab.square(1.0, 8)
    sim = Simulation(ElectroSetup(geometry=slab, stimuli=_s1(slab)))
    sim.states["v"].x.array[17] = np.nan
    summary = sim.run(3.0)
    stop = summary["stopped"]
    assert stop["kind"] == "non-finite"
    assert stop["t_ms"] == pytest.approx(FULL_CHECK_EVERY * 0.1)
    assert stop["message"].startswith("v is not finite")
    np.testing.assert_allclose(stop["where_cm"], sim.coords[17])
    assert summary["steps"] == FULL_CHECK_EVERY


@pytest.mark.parametrize("scheme", ["literal", "load-path"])
def test_a_closed_simulation_frees_its_solid(scheme):
    """A sweep runs many coupled cases in one process: the solid (its SNES refers back to
    it through PETSc, a cycle the collector cannot see) must go when the run does."""
    slab = Slab.square(2.0, 6)
    ms = MechanicsSetup(preset("cv-static"), scheme=scheme)
    with Simulation(ElectroSetup(geometry=slab, stimuli=_s1(slab), mechanics=ms)) as sim:
        sim.run(0.5)
        solid = weakref.ref(sim.mechanics)
    del sim
    gc.collect()
    assert solid() is None


@pytest.mark.parametrize("scheme", ["literal", "load-path"])
def test_dynamic_traction_follows_its_law_and_reports_the_cost_split(scheme):
    law = TimeLaw("sin2", t2=2.0, period=40.0)
    slab = Slab.square(2.0, 10)
    ms = MechanicsSetup(preset("dynamic-traction").with_(law=law), scheme=scheme)
    sim = Simulation(ElectroSetup(geometry=slab, stimuli=_s1(slab), mechanics=ms))

    class LoadSeen:
        def start(self, sim):
            self.seen = []

        def after_step(self, sim):
            if scheme == "literal":
                self.seen.append((sim.t, sim.mechanics.boundary_data()["right.traction"]))
            else:
                self.seen.append((sim.t, 9.0 * sim.feedback.table_s))

        def finish(self, sim):
            return {}

    obs = LoadSeen()
    summary = sim.run(30.0, [obs])
    t, traction = np.array(obs.seen).T
    expected = np.where(t >= 2.0, 9.0 * np.sin(np.pi * (t - 2.0) / 40.0) ** 2, 0.0)
    np.testing.assert_allclose(traction, expected, atol=1e-12)
    assert summary["mechanics"]["load_factor"] == pytest.approx(np.sin(np.pi * 28 / 40) ** 2)
    split = summary["split_ms_per_step"]
    assert {"reaction", "ep_solve", "mechanics", "d_assembly", "analysis"} <= set(split)
    if scheme == "literal":
        assert summary["mechanics"]["solves"] == 1 + 300  # the equilibrium at t = 0, then each step
    else:
        assert summary["mechanics"]["solves"] == summary["mechanics"]["table_nodes"]
        assert summary["mechanics"]["fallback"] is None


# 2 ranks against 1 on this short coupled run (20 ms, both schemes, fields within 1e-8):
# test_resume_any_ranks.py::test_the_uninterrupted_coupled_run_on_two_ranks_matches_one,
# on the runs its resumes are held against.


def test_resume_after_a_kill_ends_with_the_same_fields(tmp_path):
    scenario = tmp_path / "s.toml"
    analysis = "[analysis]\nspiral_tips = true\ntips_every = 5\nwavelength_at_ms = 5.0\n"
    scenario.write_text(COUPLED.format(duration=30.0, mechanics="") + analysis)
    whole, cut = run_whole_and_killed_then_resumed(tmp_path, scenario, 10.0)
    summary = json.loads((cut / "summary.json").read_text())
    assert summary["resumed_from_ms"] >= 10.0
    a, b = np.load(whole / "final.npz"), np.load(cut / "final.npz")
    for name in ("V", "v", "w", "T_a", "lambda", "deformed_coords"):
        np.testing.assert_allclose(b[name], a[name], atol=1e-12, rtol=0, err_msg=name)
    w = json.loads((whole / "summary.json").read_text())
    np.testing.assert_allclose(summary["activation"]["last_ms"], w["activation"]["last_ms"], atol=1e-12)
    assert len(w["spiral_tips"]["series"]["t_ms"]) == 30 * 10 // 5
    assert summary["spiral_tips"]["series"] == w["spiral_tips"]["series"]
    assert summary["spiral_tips"]["tracks"] == w["spiral_tips"]["tracks"]
    assert w["wavelength"] is not None and w["wavelength"]["wavelength_cm"] > 0
    assert summary["wavelength"] == w["wavelength"]
    r = mefx_cmd("run", scenario, "--out", cut, "--resume")
    assert r.returncode == 2 and "finished" in r.stderr


def test_resume_without_the_named_checkpoint_file_says_so(tmp_path):
    scenario = tmp_path / "s.toml"
    scenario.write_text(COUPLED.format(duration=10.0, mechanics=""))
    out = tmp_path / "run"
    assert mefx_here("run", scenario, "--out", out, "--json").returncode == 0
    named = json.loads((out / "checkpoint" / "meta.json").read_text())["state"]
    shutil.rmtree(out / "checkpoint" / named)
    (out / "summary.json").unlink()
    r = mefx_here("run", scenario, "--out", out, "--resume")
    assert r.returncode == 2 and f"meta.json names {named} but it is missing" in r.stderr, r.stderr
