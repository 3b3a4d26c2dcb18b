"""The paper's MEF model on a 3D slab: the 3 × 3 stress in SAD, λ = |F e1| in the SAC, the
loadings on the x and y faces, u_z = 0 on the z faces.

With u_z = 0 on both z faces and a z-uniform stimulus the 3D slab is the 2D plane-strain
slab extruded: under the ``uniaxial`` loading its state is the closed form
F = diag(λ, 1/λ, 1) with σ11 = 2(c1 + c2)(λ² − λ⁻²) (as in 2D: I1 = λ² + λ⁻² + 1 is the
plane-strain invariant), σ22 = 0 and now also σ33 = 2(1 − λ⁻²)(c1 + c2 λ²), which the 2D
model never sees. With F33 = 1 both pull-backs give D33 = D0 + D1 σ33 + D2 σ33².
"""

import json

import numpy as np
import pytest
from scipy.spatial import cKDTree

from conftest import (COUPLED, assert_final_fields_match, assert_scenario_rejected, killed_run,
                      mefx_cmd)
from mefx import runner, scenario
from test_mef_closed_form import C1, C2, D0, LAM, SIGMA11, FirstState, closed_form_D

L, N = 3.1, 50
H = L / N
SIGMA33 = 2 * (1 - LAM ** -2) * (C1 + C2 * LAM ** 2)


def closed_form_D3(d1: float, d2: float, pullback: str) -> np.ndarray:
    D = np.zeros((3, 3))
    D[:2, :2] = closed_form_D(d1, d2, pullback)
    D[2, 2] = D0 + d1 * SIGMA33 + d2 * SIGMA33 ** 2
    return D


def bar(**sections) -> scenario.Scenario:
    """A bar two cells high and one thick: a planar wave depends on x alone."""
    return scenario.from_dict({
        "mesh": {"kind": "box", "size": [L, 2 * H, H], "h": H},
        "time": {"dt": 0.1, "duration": 200.0},
        "stimulus": [{"region": "strip", "cells": 3}], "output": {"fields": False}, **sections})


@pytest.mark.parametrize("d1, d2, pullback", [(-3e-5, 1e-5, "exact"), (-3e-5, 1e-5, "paper")])
def test_the_3d_slab_carries_the_closed_form_3x3_tensor_and_stretch(d1, d2, pullback):
    """D cell by cell is the hand-written 3 × 3 tensor (σ33 included), λ = 1.2 and u_z = 0
    at every node; the wave it carries is the one the unloaded bar carries with that
    constant tensor, and the physical CV is λ times the reference one."""
    expected = closed_form_D3(d1, d2, pullback)
    seen = FirstState()
    loaded = runner.run(bar(mechanics={"loading": "uniaxial"},
                            mef={"d1": d1, "d2": d2, "pullback": pullback, "gs": 0.0}),
                        None, show_progress=False, stop_when_cv_measured=True,
                        extra_observers=[seen])
    np.testing.assert_allclose(seen.D, np.broadcast_to(expected, seen.D.shape),
                               rtol=0, atol=1e-9 * np.abs(expected).max())
    np.testing.assert_allclose(seen.lam, LAM, rtol=0, atol=1e-9)
    assert np.abs(seen.u_last).max() < 1e-12            # u_z
    plain = runner.run(bar(diffusion={"tensor": expected.tolist()}), None,
                       show_progress=False, stop_when_cv_measured=True)
    ref, phys = loaded["cv_reference_m_per_s"], loaded["cv_m_per_s"]
    print(f"D33 = {expected[2, 2]:.6e} (σ33 = {SIGMA33:.4f}, σ11 = {SIGMA11:.4f}); reference CV "
          f"{ref:.10f}, unloaded with D {plain['cv_m_per_s']:.10f} m/s")
    assert ref == pytest.approx(plain["cv_m_per_s"], rel=1e-8, abs=0)
    assert phys == pytest.approx(LAM * ref, rel=1e-9, abs=0)


class Activation:
    """The first activation map and the nodes it is on (rank 0)."""

    def start(self, sim):
        from mefx.analysis.activation import ActivationTimes

        self.times = ActivationTimes()
        self.times.start(sim)

    def after_step(self, sim):
        self.times.after_step(sim)

    def finish(self, sim):
        self.times.finish(sim)
        self.coords = sim.gatherer.coords
        return {}


def slab_cv(case: str, n: int, dim: int, k: int = 2, z_faces: str = "plane"):
    h = 6.2 / n
    mesh = {"length": 6.2, "n": n} if dim == 2 else {"kind": "box", "size": [6.2, 6.2, h], "h": h}
    mechanics = {"loading": "cv-static", "solid_coarsening": k}
    if dim == 3:
        mechanics["z_faces"] = z_faces
    sc = scenario.from_dict({"mesh": mesh, "time": {"duration": 372.0},
                             "stimulus": [{"region": "strip", "cells": 3}],
                             "output": {"fields": False}, "mechanics": mechanics,
                             "mef": {"case": case}})
    act = Activation()
    r = runner.run(sc, None, show_progress=False, stop_when_cv_measured=True, extra_observers=[act])
    return r, act


@pytest.fixture(scope="module")
def finer_2d_case_b():
    return slab_cv("B", 100, 2)


@pytest.fixture(scope="module")
def slab_2d():
    """slab_cv(case, 50, 2), run once a case: the plane-strain CV check and the free-z-faces
    check compare against the same 2D run of case B."""
    runs = {}

    def get(case: str):
        if case not in runs:
            runs[case] = slab_cv(case, 50, 2)
        return runs[case]
    return get


@pytest.mark.parametrize("case", list("ABCD"))
def test_the_3d_slab_reproduces_the_2d_plane_strain_cv(case, finer_2d_case_b, slab_2d):
    """cv-static, n = 50, one layer of cubes, the solid on 25² (× 1) squares in both: the
    3D CV within 1 % of the 2D one (measured +0.10 to +0.41 %; 0.13 % for case B at the
    paper's n = 100 with the solid on the EP mesh, ``mefx cv --dim 3``). For case B the
    activation maps on the nodes the two meshes share differ by less than the 2D map's own
    mesh error (2D n = 50 against n = 100)."""
    two, act2 = slab_2d(case)
    three, act3 = slab_cv(case, 50, 3)
    assert two["propagated"] and three["propagated"]
    rel = three["cv_m_per_s"] / two["cv_m_per_s"] - 1
    print(f"case {case}: 2D {two['cv_m_per_s']:.5f}, 3D {three['cv_m_per_s']:.5f} m/s ({rel:+.3%})")
    assert abs(rel) < 0.01
    assert three["mechanics"]["scheme"] == "load-path"
    if case != "B":
        return
    dist, idx = cKDTree(act3.coords[:, :2]).query(act2.coords)
    assert dist.max() < 1e-12
    t2, t3 = act2.times.map, act3.times.map[idx]
    _, fine = finer_2d_case_b
    dist, fidx = cKDTree(fine.coords).query(act2.coords)
    tf = fine.times.map[fidx]
    both = ~np.isnan(t2) & ~np.isnan(t3) & ~np.isnan(tf)
    assert both.sum() > 0.3 * len(t2)
    gap, mesh_error = np.abs(t3 - t2)[both].max(), np.abs(tf - t2)[both].max()
    print(f"max |t_3D − t_2D| = {gap:.3f} ms; 2D mesh error max |t_50 − t_100| = {mesh_error:.3f} ms")
    assert gap < mesh_error


def test_free_z_faces_are_not_plane_strain(slab_2d):
    """The check above can fail: with the z faces free the slab thins in z (plane stress
    in effect), and case B's CV moves by more than the 1 % the plane slab keeps."""
    two, _ = slab_2d("B")
    free, _ = slab_cv("B", 50, 3, z_faces="free")
    rel = free["cv_m_per_s"] / two["cv_m_per_s"] - 1
    print(f"free z faces: {rel:+.2%}")
    assert abs(rel) > 0.01


COUPLED_3D = COUPLED.replace("[mesh]\nlength = 2.0\nn = 12",
                             '[mesh]\nkind = "box"\nsize = [1.24, 1.24, 0.248]\nh = 0.124')


#: the load-path table refined to 10x the default tolerances (17 nodes instead of 57, a solve
#: each, on every rank count): the ranks are held to one another, not the table to the solid
COARSE_TABLE = "\nload_path = { tol_D = 1e-2, tol_lambda = 1e-3 }"


def coupled_3d(scheme: str, k: int) -> str:
    """The coupled loop's short run (conftest.COUPLED) on a 3D slab, 20 ms."""
    table = COARSE_TABLE if scheme == "load-path" else ""
    return COUPLED_3D.format(duration=20.0, mechanics=f'scheme = "{scheme}"\nsolid_coarsening = {k}{table}')


def run_3d(folder, text: str, ranks: int = 1):
    """``mefx run`` of the scenario ``text`` on ``ranks`` ranks into folder/n{ranks}."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "s.toml").write_text(text)
    out = folder / f"n{ranks}"
    r = mefx_cmd("run", folder / "s.toml", "--out", out, "--json", ranks=ranks)
    assert r.returncode == 0, r.stderr
    return out


@pytest.fixture(scope="module")
def literal_3d_one_rank(tmp_path_factory):
    """The literal scheme's 3D run (solid on the coarser mesh) on one rank, run once: the
    2-rank comparison and the killed-and-resumed run are both held against it."""
    return run_3d(tmp_path_factory.mktemp("literal-3d"), coupled_3d("literal", 2))


@pytest.mark.mpi
@pytest.mark.parametrize("scheme, k", [pytest.param("load-path", 1, marks=pytest.mark.long),
                                        ("literal", 2)])
def test_two_ranks_match_one_on_a_3d_coupled_run(tmp_path, request, scheme, k):
    """SAD (D1 ≠ 0) + SAC + active tension under dynamic traction on a 3D slab, 20 ms:
    fields after the run within 1e-8 on one and two ranks, with the load-path scheme on
    one mesh and the literal scheme with the solid on a coarser mesh."""
    text = coupled_3d(scheme, k)
    one = (request.getfixturevalue("literal_3d_one_rank") if scheme == "literal"
           else run_3d(tmp_path, text))
    two = run_3d(tmp_path, text, ranks=2)
    final = np.load(one / "final.npz")
    assert_final_fields_match(final, np.load(two / "final.npz"))
    summary = json.loads((one / "summary.json").read_text())
    assert summary["mechanics"]["scheme"] == scheme
    assert final["coords"].shape[1] == 3
    assert np.abs(final["deformed_coords"] - final["coords"]).max() > 1e-3
    for name in ("activation.png", "activation_deformed.png"):        # the faces, drawn
        assert (one / name).stat().st_size > 10_000, name
    from mefx.io.fields import read_fields            # ParaView: the reference slab, warped by u

    frames = read_fields(one / "fields.bp", ("u", "V"))
    np.testing.assert_array_equal(frames[-1]["coords"], frames[0]["coords"])
    dist, _ = cKDTree(final["deformed_coords"]).query(frames[-1]["coords"] + frames[-1]["u"])
    # fields.bp's default float32: the geometry, computed in float32, within a few roundings
    float32 = 16 * 2.0 ** -24 * np.abs(final["coords"]).max()
    assert dist.max() < float32 and len(frames[-1]["u"]) == len(final["coords"])
    assert np.abs(frames[-1]["u"]).max() > 1e-3


def test_cv_in_3d_prints_what_the_2d_command_prints():
    """``mefx cv --dim 3`` speaks the 2D command's JSON (the same keys), on a box of
    tetrahedra with the z faces held."""
    import json

    from typer.testing import CliRunner

    from mefx.cli import app

    lines = {}
    for dim in (2, 3):                  # in this process: the command, less a start of Python
        r = CliRunner().invoke(app, ["cv", "--json", "--n", "12", "--dim", str(dim), "--nz", "1",
                                     "--loading", "cv-static", "--case", "B"])
        assert r.exit_code == 0, r.output
        lines[dim] = json.loads(r.stdout)
    assert set(lines[2]) == set(lines[3])
    assert lines[3]["dim"] == 3 and lines[3]["nz"] == 1 and lines[2]["nz"] is None
    assert lines[3]["mechanics"]["scheme"] == "load-path"
    r = CliRunner().invoke(app, ["cv", "--json", "--dim", "4"])
    assert r.exit_code == 2 and "--dim must be 2 or 3" in r.stderr


BOX = """
[mesh]
kind = "box"
size = [1.0, 1.0, 0.2]
h = 0.1
{cell}
[time]
duration = 5
[output]
fields = false
[[stimulus]]
region = "strip"
{extra}
"""


def test_what_a_3d_slab_cannot_take_is_refused_naming_the_field(tmp_path):
    assert_scenario_rejected(tmp_path, BOX.format(cell='cell = "hexahedron"',
                                                  extra="[mechanics]\nloading = \"cv-static\""),
                             "[mechanics] runs on simplices: a box of tetrahedra, not of hexahedron")
    assert_scenario_rejected(tmp_path, BOX.format(cell="", extra="[diffusion]\ntensor = [[1e-3, 0], [0, 1e-3]]"),
                             "diffusion.tensor: a 2×2 tensor on a 3D box mesh; give 3×3")
    assert_scenario_rejected(tmp_path, BOX.format(
        cell="", extra="[mechanics]\nloading = \"cv-static\"\nz_faces = \"glued\""),
        "mechanics.z_faces")


THETA = np.radians(30.0)
D_FIBRE = 3e-3


@pytest.mark.parametrize("dim", [2, 3])
def test_a_fibre_axis_sets_the_stretch_and_the_tissue_tensor(dim):
    """f0 at 30° to the stretch, an anisotropic tissue (D_f = 3 D0 along the deformed
    fibre): under ``uniaxial`` λ = abs(F f0) = √(λ² cos²θ + λ⁻² sin²θ) at every node and D is
    the closed form plus J (D_f − D0) f0 ⊗ f0 / λ_f² (F⁻¹ f ⊗ f F⁻ᵀ = f0 ⊗ f0 / λ_f²),
    on the slab and on the 3D slab; the wave it carries is the one of that constant tensor."""
    f0 = np.zeros(dim)
    f0[:2] = np.cos(THETA), np.sin(THETA)
    lam_f = np.sqrt(LAM ** 2 * np.cos(THETA) ** 2 + LAM ** -2 * np.sin(THETA) ** 2)
    d1, d2 = -3e-5, 1e-5
    expected = (closed_form_D3(d1, d2, "exact")[:dim, :dim]
                + (D_FIBRE - D0) * np.outer(f0, f0) / lam_f ** 2)
    mesh = ({"kind": "box", "size": [L, 2 * H, H], "h": H} if dim == 3 else
            {"length": L, "height": 2 * H, "n": N, "ny": 2})

    def run(**sections):
        seen = FirstState() if "mechanics" in sections else None
        sc = scenario.from_dict({"mesh": mesh, "time": {"dt": 0.1, "duration": 200.0},
                                 "stimulus": [{"region": "strip", "cells": 3}],
                                 "output": {"fields": False}, **sections})
        r = runner.run(sc, None, show_progress=False, stop_when_cv_measured=True,
                       extra_observers=[seen] if seen else [])
        return r, seen

    # a fibre given unnormalised is normalised
    loaded, seen = run(mechanics={"loading": "uniaxial", "fibre": (2 * f0).tolist()},
                       mef={"d1": d1, "d2": d2, "gs": 0.0, "d_fibre": D_FIBRE})
    np.testing.assert_allclose(seen.D, np.broadcast_to(expected, seen.D.shape), rtol=0,
                               atol=1e-9 * np.abs(expected).max())
    np.testing.assert_allclose(seen.lam, lam_f, rtol=0, atol=1e-9)
    plain, _ = run(diffusion={"tensor": expected.tolist()})
    print(f"{dim}D: λ_f = {lam_f:.6f}, D12 = {expected[0, 1]:.4e}; reference CV "
          f"{loaded['cv_reference_m_per_s']:.10f}, with the constant tensor {plain['cv_m_per_s']:.10f}")
    assert loaded["cv_reference_m_per_s"] == pytest.approx(plain["cv_m_per_s"], rel=1e-8, abs=0)


FK_IN_MV = """
# Fenton-Karma with its potential in mV: V = V_rest + A u (V_rest = -85 mV, A = 100 mV)
parameters("FK mV",
    tau_d = 0.25, tau_r = 50.0, tau_si = 45.0, tau_o = 8.3, tau_v_plus = 3.33,
    tau_v1_minus = 1000.0, tau_v2_minus = 19.6, tau_w_plus = 667.0, tau_w_minus = 11.0,
    u_c = 0.13, u_v = 0.055, u_c_si = 0.85, k = 10.0, V_rest = -85.0, A = 100.0,
)
states("FK mV", V = -85.0, v = 1.0, w = 1.0)
expressions("FK mV")
u = (V - V_rest) / A
p = Conditional(Ge(u, u_c), 1, 0)
q = Conditional(Ge(u, u_v), 1, 0)
I_fi = -v / tau_d * p * (1 - u) * (u - u_c)
I_so = u / tau_o * (1 - p) + p / tau_r
I_si = -w / (tau_si * (1 + exp(-2 * k * (u - u_c_si))))
tau_v_minus = q * tau_v1_minus + (1 - q) * tau_v2_minus
dV_dt = -A * (I_fi + I_so + I_si)
dv_dt = (1 - p) * (1 - v) / tau_v_minus - p * v / tau_v_plus
dw_dt = (1 - p) * (1 - w) / tau_w_minus - p * w / tau_w_plus
"""


def test_the_sac_and_active_tension_follow_a_model_in_other_potential_units(tmp_path):
    """Fenton–Karma written in mV (V = −85 + 100 u) with ``potential_range = [-85, 15]``
    runs the coupled model (SAD, SAC, T_a, dynamic traction) as the nondimensional one does:
    V = −85 + 100 u, T_a and λ equal, to round-off. Without the scaling of I_sac by
    V_peak − V_rest the SAC would be a hundred times too weak: the SAC-only difference
    between the two runs with and without it shows the check can fail. A model in other
    units without a range is refused, naming the field."""
    (tmp_path / "fk_mv.ode").write_text(FK_IN_MV)

    def run(ionic, amplitude, mef_extra, name):
        sc = scenario.from_dict({
            "mesh": {"length": 1.24, "n": 20}, "time": {"dt": 0.1, "duration": 22.0},
            "monodomain": {"rtol": 1e-13},       # CG's relative test sees the −85 mV offset
            "ionic": ionic, "mechanics": {"loading": "dynamic-traction",
                                          "law": {"kind": "sin2", "t2": 2.0, "period": 40.0}},
            "mef": {"case": "D", **mef_extra},
            "stimulus": [{"region": "strip", "cells": 3, "amplitude": amplitude}],
            "output": {"fields": False}}, name)
        runner.run(sc, tmp_path / name, show_progress=False)
        return np.load(tmp_path / name / "final.npz")

    fk = run({"model": "fenton-karma", "potential": "u"}, 2.0, {"potential_range": [0.0, 1.0]}, "fk")
    mv = run({"model": str(tmp_path / "fk_mv.ode"), "potential": "V"}, 200.0,
             {"potential_range": [-85.0, 15.0]}, "mv")
    assert fk["V"].max() > 0.5 and fk["lambda"].max() > 1.01       # excited and stretched
    np.testing.assert_allclose(mv["V"], -85.0 + 100.0 * fk["V"], rtol=0, atol=1e-8)   # mV
    np.testing.assert_allclose(mv["T_a"], fk["T_a"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(mv["lambda"], fk["lambda"], rtol=0, atol=1e-12)
    no_sac = run({"model": str(tmp_path / "fk_mv.ode"), "potential": "V"}, 200.0,
                 {"potential_range": [-85.0, 15.0], "gs": 0.0}, "mv0")
    assert np.abs(no_sac["V"] - mv["V"]).max() > 1e-2                # the SAC matters here
    with pytest.raises(scenario.ScenarioError, match="mef.potential_range"):
        scenario.from_dict({"ionic": {"model": str(tmp_path / "fk_mv.ode")},
                            "mechanics": {"loading": "cv-static"}}, "no range")


@pytest.mark.long        # the 2D kill and the any-ranks resumes stay in make test
def test_a_killed_3d_coupled_run_resumes_to_the_same_fields(tmp_path, literal_3d_one_rank):
    """The literal scheme with the solid on a coarser 3D mesh, killed after its 10 ms
    checkpoint and resumed: the fields at 20 ms are those of the run that was not killed
    (the one the 2-rank comparison above also uses)."""
    scenario = tmp_path / "s.toml"
    scenario.write_text(coupled_3d("literal", 2))
    cut = killed_run(scenario, tmp_path / "cut", 10.0)
    r = mefx_cmd("run", scenario, "--out", cut, "--resume", "--json")
    assert r.returncode == 0, r.stderr
    a, b = np.load(literal_3d_one_rank / "final.npz"), np.load(cut / "final.npz")
    for name in ("V", "v", "w", "T_a", "lambda", "deformed_coords"):
        np.testing.assert_allclose(b[name], a[name], atol=1e-12, rtol=0, err_msg=name)
