"""The pseudo-ECG against an independent quadrature of a planar front, its symmetries, its
two frames on a deformed tissue, the leads' identities, and serial against two ranks."""

import numpy as np
import pytest
from mpi4py import MPI
from scipy import integrate

import dolfinx
import ufl

from mefx.analysis.ecg import EcgSettings, assemble_local, intervals, lead_forms, twelve_leads
from mefx.geometry import Slab

from conftest import assert_scenario_rejected, mefx_cmd

L, W, D0 = 2.0, 0.05, 1e-3
FRONT = 1.3                                       # the front's position, cm


def front(x, at=FRONT):
    """A planar depolarisation front moving towards +x: V = 1 behind it, 0 ahead."""
    return 0.5 * (1.0 - np.tanh((x - at) / W))


def phi_on(n, electrodes, values, diagonal="right", D=D0, displacement=None):
    """Each electrode's φ for the nodal values ``values(X)`` (X: the coordinates, 3 × N)
    on the n × n slab."""
    mesh = Slab(L, L, n, n, diagonal).domain(MPI.COMM_WORLD).mesh
    V = dolfinx.fem.functionspace(mesh, ("Lagrange", 1))
    u = dolfinx.fem.Function(V)
    u.interpolate(values)
    s = EcgSettings(electrodes)
    owned = V.dofmap.index_map.size_local
    return {name: MPI.COMM_WORLD.allreduce(assemble_local(f) @ u.x.array[:owned])
            for name, f in zip(electrodes, lead_forms(V, D, s, displacement))}


def test_a_planar_front_gives_the_independent_quadrature_with_second_order_convergence():
    """φ(x₀) = −σ/(4πσ_b) ∫ ∂V/∂x (x₀ − x)/r³ dA of the analytic front by scipy's dblquad;
    the P1 interpolant's error falls as h²."""
    x0 = np.array([L / 2 + 1.5, L / 2 - 0.3, 0.8])
    s = EcgSettings({"e": tuple(x0)})
    scale = s.chi_cm / (4 * np.pi * s.sigma_b)     # χ C_m D: σ in mS/cm, σ_b's unit

    def integrand(y, x):
        d = x0[:2] - (x, y)
        dV = -0.5 / W / np.cosh((x - FRONT) / W) ** 2
        return -scale * D0 * dV * d[0] / (d @ d + x0[2] ** 2) ** 1.5

    exact, _ = integrate.dblquad(integrand, 0, L, 0, L, epsabs=1e-14, epsrel=1e-12)
    errors = [abs(phi_on(n, {"e": tuple(x0)}, lambda X: front(X[0]))["e"] - exact) / abs(exact)
              for n in (20, 40, 80)]
    print("relative errors", errors)
    assert errors[-1] < 1e-4 and errors[0] < 1e-3
    rates = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((rates > 1.8) & (rates < 2.5)), rates


def test_electrodes_placed_symmetrically_about_a_symmetric_activation_see_the_same():
    """A spot of depolarised tissue centred on x = L/2 on a mesh symmetric about that line
    (crossed diagonals): the electrodes at L/2 ± a see the same potential, their bipolar
    lead cancels. On the slab cut along one diagonal (not symmetric) it does not."""
    spot = lambda X: np.exp(-((X[0] - L / 2) ** 2 + (X[1] - 0.7) ** 2) / 0.3 ** 2)   # noqa: E731
    e = {"left": (L / 2 - 1.7, 0.6, 0.5), "right": (L / 2 + 1.7, 0.6, 0.5)}
    p = phi_on(20, e, spot, diagonal="crossed")
    assert abs(p["left"]) > 0
    assert abs(p["left"] - p["right"]) <= 1e-10 * abs(p["left"])
    q = phi_on(20, e, spot, diagonal="right")
    assert abs(q["left"] - q["right"]) > 1e-5 * abs(q["left"])


def test_the_lead_flips_sign_when_the_wave_reverses():
    e = {"left": (-0.5, 0.7, 0.3), "right": (L + 0.5, 0.7, 0.3)}
    forward = phi_on(20, e, lambda X: front(X[0]), diagonal="crossed")
    backward = phi_on(20, e, lambda X: front(L - X[0]), diagonal="crossed")
    lead = lambda p: p["right"] - p["left"]                          # noqa: E731
    assert lead(forward) > 0, "a wave moving towards +x deflects the right-minus-left lead up"
    assert abs(lead(forward) + lead(backward)) <= 1e-10 * abs(lead(forward))


def test_the_deformed_frame_is_the_integral_on_the_deformed_tissue():
    """A uniform stretch λ along x: the deformed reading on the reference slab, with the
    pulled-back D = J F⁻¹ (D0 I) F⁻ᵀ, equals the plain reading on a slab whose nodes were
    moved to x = X + u(X) (the same nodal V), to round-off; the reference reading differs."""
    lam = 1.2
    e = {"near": (L * lam + 0.4, 0.9, 0.4)}
    mesh = Slab(L, L, 16, 16).domain(MPI.COMM_WORLD).mesh
    V = dolfinx.fem.functionspace(mesh, ("Lagrange", 1))
    W2 = dolfinx.fem.functionspace(mesh, ("Lagrange", 1, (2,)))
    disp = dolfinx.fem.Function(W2)
    disp.interpolate(lambda X: np.vstack([(lam - 1.0) * X[0], 0.0 * X[1]]))
    F = ufl.Identity(2) + ufl.grad(disp)
    J = ufl.det(F)
    D_ref = J * ufl.inv(F) * (D0 * ufl.Identity(2)) * ufl.inv(F).T
    u = dolfinx.fem.Function(V)
    u.interpolate(lambda X: front(X[0]))
    s = EcgSettings(e)
    owned = V.dofmap.index_map.size_local
    comm = MPI.COMM_WORLD
    deformed = comm.allreduce(assemble_local(lead_forms(V, D_ref, s, disp)[0]) @ u.x.array[:owned])
    reference = comm.allreduce(assemble_local(lead_forms(V, D_ref, s)[0]) @ u.x.array[:owned])

    moved = Slab(L, L, 16, 16).domain(comm).mesh
    moved.geometry.x[:, 0] *= lam
    Vm = dolfinx.fem.functionspace(moved, ("Lagrange", 1))
    um = dolfinx.fem.Function(Vm)
    um.interpolate(lambda x: front(x[0] / lam))
    direct = comm.allreduce(assemble_local(lead_forms(Vm, D0, s)[0]) @ um.x.array[:Vm.dofmap.index_map.size_local])
    assert deformed == pytest.approx(direct, rel=1e-10)
    assert abs(reference - direct) > 0.01 * abs(direct)


def test_the_twelve_leads_obey_einthoven_and_goldberger():
    rng = np.random.default_rng(3)
    phi = {k: rng.normal(size=50) for k in ("RA", "LA", "LL", *(f"V{i}" for i in range(1, 7)))}
    leads = twelve_leads(phi)
    np.testing.assert_allclose(leads["I"] + leads["III"], leads["II"], atol=1e-14)
    np.testing.assert_allclose(leads["aVR"] + leads["aVL"] + leads["aVF"], 0.0, atol=1e-14)
    w = (phi["RA"] + phi["LA"] + phi["LL"]) / 3
    np.testing.assert_allclose(leads["V3"], phi["V3"] - w, atol=1e-15)
    assert len(leads) == 12


def test_qrs_and_qt_follow_the_stated_rule_on_a_synthetic_signal():
    t = np.arange(0.0, 400.0, 1.0)
    qrs = np.where((t >= 10) & (t <= 50), np.sin(np.pi * (t - 10) / 40), 0.0)
    twave = np.where((t >= 150) & (t <= 290), -0.2 * np.sin(np.pi * (t - 150) / 140), 0.0)
    out = intervals(t, qrs + twave)
    assert out["qrs_ms"] == pytest.approx(40.0, abs=2.0)
    assert 270 - 10 - 2 <= out["qt_ms"] <= 290 - 10
    assert intervals(t, 0 * t)["qrs_ms"] is None


ECG_RUN = """
[mesh]
n = 16
length = 1.0
[time]
duration = 30.0
[[stimulus]]
region = "strip"
[analysis.ecg]
electrodes = { east = [2.0, 0.5, 0.4], west = [-1.0, 0.3, 0.2] }
interval = 0.5
[output]
fields = false
checkpoint_interval = 10.0
"""


@pytest.mark.mpi
def test_a_run_writes_ecg_csv_equal_on_one_and_two_ranks(tmp_path):
    path = tmp_path / "ecg.toml"
    path.write_text(ECG_RUN)
    tables = {}
    for ranks in (1, 2):
        out = tmp_path / f"n{ranks}"
        r = mefx_cmd("run", path, "--out", out, "--json", ranks=ranks)
        assert r.returncode == 0, r.stderr
        tables[ranks] = np.genfromtxt(out / "ecg.csv", delimiter=",", names=True)
        assert (out / "ecg.png").exists()
    a, b = tables[1], tables[2]
    assert a.dtype.names == ("t_ms", "east", "west") and len(a) == 61
    for name in ("east", "west"):
        assert np.abs(a[name]).max() > 0
        np.testing.assert_allclose(b[name], a[name], rtol=0, atol=1e-10 * np.abs(a[name]).max())


@pytest.mark.parametrize("mesh, electrode, message", [
    ('n = 8\nlength = 1.0', "[0.5, 0.5]", "analysis.ecg.electrodes.in: (0.5, 0.5) lies inside the tissue"),
    ('n = 8\nlength = 1.0', "[0.5, 0.5, 0.0]", "lies inside the tissue"),
    ('kind = "box"\nsize = [0.4, 0.4, 0.2]\nh = 0.1', "[0.2, 0.2, 0.1]", "lies inside the tissue"),
    ('kind = "box"\nsize = [0.4, 0.4, 0.2]\nh = 0.1', "[0.2, 0.2]", "2 components on a 3D mesh"),
])
def test_an_electrode_inside_the_tissue_is_refused(tmp_path, mesh, electrode, message):
    stim = ('region = "ball"\ncentre = [0.1, 0.1, 0.1]\nradius = 0.1' if "box" in mesh
            else 'region = "strip"')
    assert_scenario_rejected(tmp_path, f"[mesh]\n{mesh}\n[analysis.ecg]\nelectrodes = {{ in = {electrode} }}\n"
                                       f"[[stimulus]]\n{stim}\n", message)


# --- an independent quadrature: numpy over the mesh's cells, no mefx.analysis.ecg --------

def _collapsed_gauss(dim: int, m: int = 7):
    """Points (barycentric-free: reference simplex coordinates) and weights of a Gauss rule
    collapsed onto the unit simplex (Duffy): exact for polynomials of degree 2m − 1 − dim."""
    g, w = np.polynomial.legendre.leggauss(m)
    g, w = 0.5 * (g + 1.0), 0.5 * w
    if dim == 2:
        a, b = np.meshgrid(g, g, indexing="ij")
        wa, wb = np.meshgrid(w, w, indexing="ij")
        pts = np.stack([a, b * (1 - a)], -1).reshape(-1, 2)
        return pts, (wa * wb * (1 - a)).ravel()
    a, b, c = np.meshgrid(g, g, g, indexing="ij")
    wa, wb, wc = np.meshgrid(w, w, w, indexing="ij")
    pts = np.stack([a, b * (1 - a), c * (1 - a) * (1 - b)], -1).reshape(-1, 3)
    return pts, (wa * wb * wc * (1 - a) ** 2 * (1 - b)).ravel()


def phi_by_hand(mesh, nodal, x0, sigma_over_sigma_b, D=1.0):
    r"""φ(x₀) = σ/(4π σ_b) ∫ −D̂ ∇V·(x₀ − x)/r³ dx of the P1 field with nodal values
    ``nodal(X)`` on the mesh's cells (serial): per cell the constant gradient from its
    vertices, the kernel by a collapsed Gauss rule (degree 10). σ = σ_scale D̂ with D̂ the
    (dimensionless) anisotropy ``D``; on a 2D mesh r² = |x₀' − x|² + z₀²."""
    gdim = mesh.geometry.dim
    X = mesh.geometry.x[:, :gdim]
    cells = mesh.geometry.dofmaps[0][: mesh.topology.index_map(gdim).size_local]
    P = X[cells]                                       # (cells, gdim + 1, gdim)
    v = nodal(mesh.geometry.x.T)[cells]
    A = P[:, 1:] - P[:, :1]                            # edges from vertex 0, as rows
    grad = np.linalg.solve(A, (v[:, 1:] - v[:, :1])[..., None])[..., 0]
    flux = grad @ np.broadcast_to(D, (gdim, gdim)).T if np.ndim(D) else D * grad
    ref, w = _collapsed_gauss(gdim)
    x = P[:, None, 0] + ref[None] @ A                  # (cells, points, gdim)
    x0 = np.asarray(x0, dtype=float)
    d = x0[:gdim] - x
    r3 = (np.sum(d * d, -1) + np.sum(x0[gdim:] ** 2)) ** 1.5
    kernel = np.einsum("q,cqi->ci", w, d / r3[..., None])
    total = np.sum(np.abs(np.linalg.det(A)) * np.sum(flux * kernel, -1))
    return -sigma_over_sigma_b / (4 * np.pi) * total


def phi_by_code(mesh, electrodes, nodal, D, sigma_b=2.0, chi_cm=1400.0, degree=4):
    """Each electrode's φ by :func:`lead_forms` (σ_b in mS/cm, χ C_m in µF/cm³, D in cm²/ms)."""
    V = dolfinx.fem.functionspace(mesh, ("Lagrange", 1))
    u = dolfinx.fem.Function(V)
    u.interpolate(nodal)
    s = EcgSettings(electrodes, sigma_b=sigma_b, chi_cm=chi_cm, quadrature_degree=degree)
    D = dolfinx.fem.Constant(mesh, np.asarray(D, dtype=float)) if np.ndim(D) else D
    owned = V.dofmap.index_map.size_local
    return {k: float(assemble_local(f) @ u.x.array[:owned])
            for k, f in zip(electrodes, lead_forms(V, D, s))}


#: σ = 0.14 S/m with χ = 1400 /cm, C_m = 1 µF/cm²: D = σ/(χ C_m) = 1e-3 cm²/ms; σ_b = 0.2 S/m
SIGMA, SIGMA_B, CHI_CM = 0.14, 0.2, 1400.0
D_OF_SIGMA = 1e3 * (SIGMA / 100) / CHI_CM           # cm²/ms: S/cm over µF/cm³, 1 S/µF = 1e3 /ms


def test_the_slab_electrodes_and_a_bipolar_lead_against_a_quadrature_by_hand():
    """Two electrodes over a spot of depolarised tissue on the slab: each φ and their
    difference (the bipolar lead) equal a numpy quadrature written here, cell by cell, with
    σ/σ_b = 0.7 from the conductivities in S/m (so the units are checked too). The code's
    degree-4 rule differs from the degree-10 one by its own quadrature error (< 1e-6 at an
    electrode 0.4 cm above h = 0.1 cells); at degree 8 the two agree to 1e-10."""
    assert D_OF_SIGMA == pytest.approx(1e-3)
    mesh = Slab(L, L, 20, 20).domain(MPI.COMM_SELF).mesh
    spot = lambda X: np.exp(-((X[0] - 0.6) ** 2 + (X[1] - 1.3) ** 2) / 0.4 ** 2)   # noqa: E731
    e = {"A": (-0.4, 0.5, 0.4), "B": (L + 0.7, 1.6, 0.9)}
    hand = {k: phi_by_hand(mesh, spot, p, SIGMA / SIGMA_B) for k, p in e.items()}
    lead = hand["B"] - hand["A"]
    assert abs(lead) > 0.2 * max(abs(hand["A"]), abs(hand["B"])) > 0
    for degree, tol in ((4, 1e-6), (8, 1e-10)):
        code = phi_by_code(mesh, e, spot, D_OF_SIGMA, sigma_b=10 * SIGMA_B, chi_cm=CHI_CM,
                           degree=degree)                   # σ_b 0.2 S/m = 2 mS/cm
        for k in e:
            print(f"degree {degree}, {k}: code {code[k]:.12e}, by hand {hand[k]:.12e}")
            assert code[k] == pytest.approx(hand[k], rel=tol), k
        assert code["B"] - code["A"] == pytest.approx(lead, rel=10 * tol)


def test_a_3d_block_with_an_oblique_anisotropic_front_against_a_quadrature_by_hand():
    """A tetrahedral block, a front along an oblique direction and D anisotropic along
    another (off-diagonal entries), electrodes on every side: each φ equals the numpy
    quadrature of the same dipole integral over the tetrahedra (degree 8 in the code:
    1e-10; its default degree 4: the rule's own error, < 1e-5 at 0.5 cm from h = 0.1)."""
    from mefx.geometry import Block

    mesh = Block(1.0, 0.6, 0.4, 10, 6, 4).domain(MPI.COMM_SELF).mesh
    n = np.array([0.8, 0.5, 0.33]) / np.linalg.norm([0.8, 0.5, 0.33])
    f = np.array([0.3, -0.6, 0.74]) / np.linalg.norm([0.3, -0.6, 0.74])
    Dhat = 0.25 * np.eye(3) + 0.75 * np.outer(f, f)          # d_t/d_l = 1/4
    wave = lambda X: front(n @ X[:3], at=0.6)                 # noqa: E731
    e = {"x+": (1.6, 0.3, 0.2), "x-": (-0.5, 0.1, 0.3), "y+": (0.4, 1.2, 0.1),
         "z+": (0.5, 0.3, 0.9), "z-": (0.2, 0.5, -0.6), "far": (3.0, -2.0, 1.5)}
    hand = {k: phi_by_hand(mesh, wave, p, SIGMA / SIGMA_B, Dhat) for k, p in e.items()}
    assert min(abs(v) for v in hand.values()) > 1e-3 * max(abs(v) for v in hand.values())
    for degree, tol in ((4, 1e-5), (8, 1e-10)):
        code = phi_by_code(mesh, e, wave, D_OF_SIGMA * Dhat, sigma_b=10 * SIGMA_B,
                           chi_cm=CHI_CM, degree=degree)
        for k in e:
            print(f"degree {degree}, {k}: code {code[k]:.12e}, by hand {hand[k]:.12e}")
            assert code[k] == pytest.approx(hand[k], rel=tol), k


#: Electrodes placed so that no two limb electrodes see the same φ (a swap shows).
TORSO = {"RA": (-1.2, 1.4, 0.8), "LA": (2.3, 1.1, 0.7), "LL": (0.9, -1.5, -0.6),
         **{f"V{k}": (0.1 + 0.25 * k, -0.4, 0.9 - 0.1 * k) for k in range(1, 7)}}


def test_the_twelve_leads_are_the_differences_of_the_named_electrodes_worked_by_hand():
    """A wave in a block seen from RA, LA, LL and V1–V6: the observer's signals (electrode
    φ by the code, leads by :func:`twelve_leads` under their names) equal the leads formed
    here from the hand-computed φ of each named electrode: I = LA − RA, II = LL − RA,
    III = LL − LA, aVR = RA − (LA + LL)/2, aVL = LA − (RA + LL)/2, aVF = LL − (RA + LA)/2,
    Vk − (RA + LA + LL)/3. The electrodes see different φ (≥ 10 % of the largest lead
    apart), so two limb electrodes swapped in a lead's definition fail."""
    from mefx.analysis.ecg import PseudoECG
    from mefx.geometry import Block

    mesh = Block(1.0, 0.6, 0.4, 8, 5, 4).domain(MPI.COMM_SELF).mesh
    wave = lambda X: front(0.9 * X[0] + 0.4 * X[1] - 0.2 * X[2], at=0.5)   # noqa: E731
    hand = {k: phi_by_hand(mesh, wave, p, SIGMA / SIGMA_B) for k, p in TORSO.items()}
    ra, la, ll = hand["RA"], hand["LA"], hand["LL"]
    want = {"I": la - ra, "II": ll - ra, "III": ll - la, "aVR": ra - (la + ll) / 2,
            "aVL": la - (ra + ll) / 2, "aVF": ll - (ra + la) / 2,
            **{f"V{k}": hand[f"V{k}"] - (ra + la + ll) / 3 for k in range(1, 7)}}
    size = max(abs(v) for v in want.values())
    assert min(abs(ra - la), abs(la - ll), abs(ll - ra)) > 0.1 * size
    code = phi_by_code(mesh, TORSO, wave, D_OF_SIGMA, sigma_b=10 * SIGMA_B, chi_cm=CHI_CM,
                       degree=8)
    ecg = PseudoECG(EcgSettings(TORSO))
    ecg.phi = {k: [v] for k, v in code.items()}
    got = ecg.signals()
    assert sorted(got) == sorted([*TORSO, *(f"lead {k}" for k in want)])
    for k in TORSO:
        assert got[k][0] == pytest.approx(hand[k], rel=1e-10), k
    for k, v in want.items():
        assert got[f"lead {k}"][0] == pytest.approx(v, rel=1e-9, abs=1e-12 * size), k


BOX_RUN = """
[mesh]
kind = "box"
size = [0.6, 0.4, 0.2]
h = 0.1
[time]
duration = 8.0
[tissue]
sigma_l = "0.14 S/m"
sigma_t = "0.14 S/m"
chi = "1400 /cm"
cm = "1 uF/cm^2"
[[stimulus]]
region = "box"
x = [0.0, 0.1]
y = [0.0, 0.4]
[analysis.ecg]
electrodes = { east = [1.1, 0.2, 0.1], top = [0.3, 0.2, 0.7] }
sigma_b = "0.2 S/m"
interval = 4.0
[output]
fields = false
"""


def test_a_box_run_writes_the_ecg_of_its_final_field_by_hand(tmp_path):
    """A 3D run end to end: the last row of ecg.csv equals the numpy quadrature of the run's
    final potential (final.npz, matched to the block's nodes), with σ/σ_b = 0.14/0.2 from
    the scenario's own conductivities."""
    from scipy.spatial import cKDTree
    from typer.testing import CliRunner

    from mefx.cli import app
    from mefx.geometry import Block

    path = tmp_path / "box.toml"
    path.write_text(BOX_RUN)
    r = CliRunner().invoke(app, ["run", str(path), "--out", str(tmp_path / "out"), "--json"])
    assert r.exit_code == 0, r.output
    table = np.genfromtxt(tmp_path / "out" / "ecg.csv", delimiter=",", names=True)
    assert table["t_ms"][-1] == pytest.approx(8.0)
    final = np.load(tmp_path / "out" / "final.npz")
    mesh = Block.with_spacing(0.6, 0.4, 0.2, 0.1).domain(MPI.COMM_SELF).mesh
    dist, idx = cKDTree(final["coords"]).query(mesh.geometry.x)
    assert dist.max() < 1e-12
    u = final["V" if "V" in final.files else "u"][idx]      # the potential (renamed u -> V)
    assert 0.1 < u.mean() < 0.9                        # mid-wave: the tissue is a source
    by_node = {tuple(p): value for p, value in zip(np.round(mesh.geometry.x, 12), u)}
    nodal = lambda X: np.array([by_node[p] for p in map(tuple, np.round(X.T, 12))])  # noqa: E731
    for name, p in (("east", (1.1, 0.2, 0.1)), ("top", (0.3, 0.2, 0.7))):
        hand = phi_by_hand(mesh, nodal, p, SIGMA / SIGMA_B)
        print(f"{name}: ecg.csv {table[name][-1]:.10e}, by hand {hand:.10e}")
        assert abs(hand) > 0
        assert table[name][-1] == pytest.approx(hand, rel=1e-6)   # 10 digits, degree 4
