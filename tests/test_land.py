"""`mefx reproduce land` end to end at coarse sizes, and the problem-3 fibre rule."""

import json

import numpy as np
import pytest

from mefx.experiments import land, reproduce
from mefx.geometry.fibres import EllipsoidFibres


def test_the_fibre_rule_is_longitudinal_at_the_walls_and_circumferential_mid_wall():
    rule = EllipsoidFibres()
    # on the equator u = −π/2, at v = π: x = (r_s, 0, 0); ∂x/∂u ∝ e_z, ∂x/∂v ∝ e_y
    x = np.array([[7.0, 0, 0], [8.5, 0, 0], [10.0, 0, 0]])
    np.testing.assert_allclose(rule.wall_coordinate(x), [0.0, 0.5, 1.0], atol=1e-12)
    f = rule.arrays(x)[0]
    np.testing.assert_allclose(np.abs(f), [[0, 0, 1], [0, 1, 0], [0, 0, 1]], atol=1e-12)
    # everywhere: unit, and tangent to the ellipsoid of its t (orthogonal to its normal)
    rng = np.random.default_rng(0)
    t = rng.uniform(0, 1, 200)
    u, v = rng.uniform(-np.pi + 0.1, -np.arccos(5 / 17), 200), rng.uniform(-np.pi, np.pi, 200)
    rs, rl = 7 + 3 * t, 17 + 3 * t
    pts = np.column_stack([rs * np.sin(u) * np.cos(v), rs * np.sin(u) * np.sin(v), rl * np.cos(u)])
    np.testing.assert_allclose(rule.wall_coordinate(pts), t, atol=1e-12)
    f = rule.arrays(pts)[0]
    normal = pts / np.column_stack([rs, rs, rl]) ** 2
    np.testing.assert_allclose(np.linalg.norm(f, axis=1), 1.0, atol=1e-12)
    assert np.abs(np.einsum("ij,ij->i", f, normal)).max() < 1e-12 * np.abs(normal).max()


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setattr(land, "BEAM_N_QUICK", (1, 2))
    mp.setattr(land, "STRUCTURED_QUICK", (1, 2))        # problems 2 and 3 (land.MESH_FAMILY)
    mp.setattr(land, "STEPS", {"problem1": 2, "problem2": 4, "problem3": 8})
    out = tmp_path_factory.mktemp("land")
    done = reproduce("land", out, quick=True, workers=1, progress=False)
    yield out, done["land"]
    mp.undo()


def test_results_hold_every_run_and_the_keys_at_the_finest_mesh(tiny):
    out, res = tiny
    saved = json.loads((out / "land" / "results.json").read_text())
    assert {(r["problem"], r["size"]) for r in saved["runs"]} == {
        ("problem1", 1.0), ("problem1", 2.0), ("problem2", 1.0), ("problem2", 2.0),
        ("problem3", 1.0), ("problem3", 2.0)}
    assert {(r["problem"], r["mesh"], r["energy"]) for r in saved["runs"]
            if r["problem"] != "problem1"} == {("problem2", "structured", "isochoric"),
                                               ("problem3", "structured", "full")}
    for k in ("problem1.z_mm", "problem2.apex_endo_z_mm", "problem2.apex_epi_z_mm",
              "problem3.apex_endo_z_mm", "problem3.apex_epi_z_mm"):
        finest = max((r for r in saved["runs"] if k.startswith(r["problem"])), key=lambda r: r["dofs"])
        assert saved[k] == finest[k]
    for r in saved["runs"]:
        assert r["newton_iterations"] >= r["load_steps"] > 0 and r["dofs"] > 0 and r["wall_s"] > 0
    assert 3.5 < saved["problem1.z_mm"] < 4.3                      # the beam bends up
    assert saved["problem2.apex_endo_z_mm"] < -17 and saved["problem2.apex_epi_z_mm"] < -20  # inflated
    for f in ("convergence.png", "beam.png", "ellipsoid.png", "ellipsoid_active.png"):
        assert (out / "land" / f).stat().st_size > 10_000
    report = (out / "report.md").read_text()
    assert "## Land et al. 2015 mechanics benchmark" in report
    assert "problem2.apex_endo_z_mm = " in report and "published about −26.61" in report
    assert "problem3.apex_endo_z_mm = " in report and "the benchmark's codes −11.6 to −13.8" in report
    assert "judged without 1×3×16 cells (t, u, v): one cell through the wall" in report


def test_the_html_report_is_one_file_with_every_figure_inside(tiny):
    import re

    out, res = tiny
    page = (out / "report.html").read_text()
    assert page.startswith("<!DOCTYPE html>") and "<title>mefx: community benchmarks" in page   # a benchmarks-only folder
    images = re.findall(r'<img[^>]*src="([^"]+)"', page)
    assert len(images) == len(res["figures"]) == 4
    assert all(src.startswith("data:image/png;base64,") for src in images)
    assert "<table>" in page and "problem2.apex_endo_z_mm" in page and "<footer>mefx " in page
