"""The solid (mefx.solid) in 3D against closed forms: a homogeneous incompressible cube
under a dead traction, a follower pressure, fibre active stress, a spring, a time-lawed
displacement, Holzapfel-Ogden with its sheets, the penalty solid; the Land beam converging;
2 ranks as 1. (The 2D slab's closed forms: test_mechanics.py.)"""

import json
import subprocess
import sys

import numpy as np
import pytest
import ufl
from scipy.optimize import brentq

from conftest import BIN, ROOT
from mefx.geometry import Block
from mefx.solid import (ActiveStress, CardiacModel, Fixed, NeoHookean, Penalty, Pressure, Solid,
                        SolverPolicy, Traction)

MU = 3.0
SYMMETRY = [Fixed("x0", (0,)), Fixed("y0", (1,)), Fixed("z0", (2,))]


def tight(steps: int) -> SolverPolicy:
    """Full Newton to 1e-9 (1e-10 absolute), the loads in ``steps`` equal increments."""
    return SolverPolicy(rtol=1e-9, atol=1e-10, reference_scale=False, jacobian="full",
                        steps=steps, max_cuts=12)


def neo_hookean(domain, loads=(), steps=4, active=None, Ta=0.0, volumetric=None, fibres=None):
    model = CardiacModel(NeoHookean(MU), active, *(() if volumetric is None else (volumetric,)))
    s = Solid(domain, model, [*SYMMETRY, *loads], tight(steps), fibres=fibres)
    s.Ta.x.array[:] = Ta
    return s


def cube(loads=(), active=None, n=2, steps=4, Ta=0.0):
    domain = Block(1.0, 1.0, 1.0, n, n, n).domain()
    return neo_hookean(domain, loads, steps, active, Ta,
                       fibres=(ufl.as_vector([1.0, 0.0, 0.0]),) if active else None)


def stretch_of(solid):
    """λ along x, checked homogeneous: every corner moves as x → λx, (y, z) → (y, z)/√λ."""
    corners = np.array([[1.0, 1.0, 1.0], [1.0, 0.0, 0.5], [0.5, 1.0, 0.25]])
    x = solid.deformed(corners)
    lam = x[0, 0]
    np.testing.assert_allclose(x, corners * [lam, lam ** -0.5, lam ** -0.5], atol=1e-9)
    assert solid.volume() == pytest.approx(1.0, abs=1e-10)
    return lam


def test_a_dead_traction_stretches_as_the_first_piola_kirchhoff_stress_says():
    """P11 = μ (λ − λ⁻²) = t."""
    t = 2.0
    s = cube([Traction("x1", (t, 0.0, 0.0))])
    s.solve(1.0)
    assert stretch_of(s) == pytest.approx(brentq(lambda l: MU * (l - l ** -2) - t, 1, 3), abs=1e-9)


def test_a_follower_pressure_stretches_as_the_cauchy_stress_says():
    """A pull −π on the deformed face: σ11 = μ (λ² − λ⁻¹) = π, so a stiffer answer than the
    same value as a dead load (the face shrinks by 1/λ)."""
    pull = 2.0
    s = cube([Pressure("x1", -pull)])
    s.solve(1.0)
    lam = stretch_of(s)
    assert lam == pytest.approx(brentq(lambda l: MU * (l ** 2 - 1 / l) - pull, 1, 3), abs=1e-9)
    assert lam < brentq(lambda l: MU * (l - l ** -2) - pull, 1, 3)


@pytest.mark.parametrize("transverse", [0.0, 0.3])
def test_fibre_active_stress_contracts_a_free_cube_to_the_closed_form(transverse):
    """S = μ I − p C⁻¹ + T_a (f f + η (I − f f)), lateral faces free:
    (μ + T_a) λ³ = μ + η T_a (η = 0: λ = (μ/(μ + T_a))^⅓)."""
    Ta = 1.5
    s = cube(active=ActiveStress("fibre", transverse), steps=3, Ta=Ta)
    s.solve(1.0)
    lam = stretch_of(s)
    assert lam == pytest.approx(((MU + transverse * Ta) / (MU + Ta)) ** (1 / 3), abs=1e-9)


def test_the_land_beam_converges_towards_the_published_deflection():
    """Problem 1 at 1, 2, 3 cells across: z of (10, 0.5, 1) rises towards 4.17 mm and each
    refinement moves it less (measured 4.068, 4.141, 4.155)."""
    from mefx.experiments.land import run_one

    z = [run_one("problem1", n)["problem1.z_mm"] for n in (1, 2, 3)]
    print(z)
    assert z[0] < z[1] < z[2] < 4.19
    assert z[2] - z[1] < (z[1] - z[0]) / 3
    assert abs(z[2] - 4.17) / 4.17 < 0.01


def test_an_unknown_region_stops_the_solid_with_its_name():
    from mefx.geometry import GeometryError

    with pytest.raises(GeometryError, match="no region 'base'"):
        Solid(Block(1, 1, 1, 1, 1, 1).domain(), CardiacModel(NeoHookean(1.0)), [Fixed("base")])


@pytest.mark.mpi
def test_the_beam_bends_alike_on_one_and_two_ranks():
    mpiexec = BIN / "mpiexec"
    if not mpiexec.exists():
        pytest.skip("no mpiexec beside the interpreter")
    code = ("import json, mefx; from mefx.experiments.land import run_one; "
            "from mpi4py import MPI; r = run_one('problem1', 2); "
            "MPI.COMM_WORLD.rank or print(json.dumps(r))")
    out = {}
    for ranks in (1, 2):
        cmd = [sys.executable, "-c", code]
        if ranks > 1:
            cmd = [str(mpiexec), "-n", "2", *cmd]
        r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr
        out[ranks] = json.loads(r.stdout.strip().splitlines()[-1])
    assert out[2]["ranks"] == 2 and out[1]["dofs"] == out[2]["dofs"]
    assert abs(out[1]["problem1.z_mm"] - out[2]["problem1.z_mm"]) < 1e-8


@pytest.mark.parametrize("cell", ["tetrahedron", "hexahedron"])
def test_hexahedra_q2q1_and_tetrahedra_p2p1_give_the_closed_form(cell):
    t = 2.0
    domain = Block(1.0, 1.0, 1.0, 2, 2, 2, cell=cell).domain()
    s = neo_hookean(domain, [Traction("x1", (t, 0.0, 0.0))])
    s.solve(1.0)
    assert stretch_of(s) == pytest.approx(brentq(lambda l: MU * (l - l ** -2) - t, 1, 3), abs=1e-9)


def test_the_penalty_solid_is_the_closed_form_of_its_own_energy_and_nears_the_limit():
    """Ψ = μ/2 (J^(−2/3) I1 − 3) + κ/2 (J − 1)² under a dead traction: F = diag(λ, a, a) with
    P11 = t, P22 = 0, P from central differences of that energy in numpy (independent of
    UFL); and as κ grows, λ tends to the incompressible μ (λ − λ⁻²) = t at O(μ/κ)."""
    from scipy.optimize import fsolve

    t = 2.0

    def energy(F, kappa):
        J = np.linalg.det(F)
        return 0.5 * MU * (J ** (-2 / 3) * np.trace(F.T @ F) - 3) + 0.5 * kappa * (J - 1) ** 2

    def P(F, kappa, h=1e-6):
        out = np.zeros((3, 3))
        for i in range(3):
            for j in range(3):
                d = np.zeros((3, 3))
                d[i, j] = h
                out[i, j] = (energy(F + d, kappa) - energy(F - d, kappa)) / (2 * h)
        return out

    limit = brentq(lambda l: MU * (l - l ** -2) - t, 1, 3)
    gaps = []
    for kappa in (30.0, 300.0):
        def balance(x):
            p = P(np.diag([x[0], x[1], x[1]]), kappa)
            return [p[0, 0] - t, p[1, 1]]

        lam, lateral = fsolve(balance, [1.3, 0.9], xtol=1e-11)
        domain = Block(1.0, 1.0, 1.0, 2, 2, 2).domain()
        s = neo_hookean(domain, [Traction("x1", (t, 0.0, 0.0))], volumetric=Penalty(kappa))
        s.solve(1.0)
        x = s.deformed(np.array([[1.0, 1.0, 1.0]]))[0]
        assert x == pytest.approx([lam, lateral, lateral], abs=1e-7)
        gaps.append(abs(lam - limit))
    assert gaps[1] < gaps[0] / 5


def test_the_papers_hydrostatic_active_tension_leaves_an_incompressible_cube_at_rest():
    """J C⁻¹ T_a is a Cauchy T_a I: the pressure takes it all (p = T_a), nothing moves;
    C⁻¹ T_a likewise at rest (J = 1)."""
    for kind in ("J-Cinv", "Cinv"):
        s = cube(active=ActiveStress(kind), steps=2, Ta=1.5)
        s.solve(1.0)
        u = s.displacement().x.array
        assert np.abs(u).max() < 1e-10
        p = s.state.sub(1).collapse().x.array
        assert np.allclose(p, 1.5 + MU, atol=1e-9)        # S = μI − pC⁻¹ + T_a C⁻¹ = 0 at F = I


def test_a_load_history_is_a_sequence_of_solves_and_unloading_returns_to_rest():
    """Up to the full traction and back down (a time law, step by step): each state is the
    closed form of its load, and the cube returns to its reference shape."""
    t = 2.0
    s = cube([Traction("x1", (t, 0.0, 0.0))])
    for factor in (0.5, 1.0, 0.25, 0.0):
        s.solve(factor)
        want = brentq(lambda l: MU * (l - l ** -2) - factor * t, 0.5, 3)
        assert stretch_of(s) == pytest.approx(want, abs=1e-9)
    assert np.abs(s.displacement().x.array).max() < 1e-9


def test_a_linear_spring_on_the_pulled_face_balances_the_traction_as_the_closed_form():
    """A dead traction t on x1 held back by a normal spring k there (Robin: −k (u·N) N):
    the cube stays homogeneous and μ (λ − λ⁻²) = t − k (λ − 1); without the spring the
    free stretch is larger."""
    from mefx.solid import Spring

    t, k = 2.0, 1.5
    s = cube([Traction("x1", (t, 0.0, 0.0)), Spring("x1", k, normal_only=True)])
    s.solve(1.0)
    want = brentq(lambda l: MU * (l - l ** -2) - (t - k * (l - 1)), 1, 3)
    assert stretch_of(s) == pytest.approx(want, abs=1e-9)
    assert want < brentq(lambda l: MU * (l - l ** -2) - t, 1, 3) - 0.05


def test_a_prescribed_displacement_gives_the_stretch_and_its_time_law_scales_it():
    """x1 moved by (λ − 1) in x (y, z free): the homogeneous stretch λ; at the time law's
    factor s(t), the stretch 1 + s (λ − 1)."""
    from mefx.loading import TimeLaw
    from mefx.solid import Displacement

    lam, law = 1.25, TimeLaw("sin2", t2=0.0, period=40.0)
    s = cube([Displacement("x1", (lam - 1, None, None), law)])
    s.solve(t=10.0)                          # sin²(π/4) = ½
    assert s.load == pytest.approx(0.5, rel=1e-14)
    assert stretch_of(s) == pytest.approx(1 + 0.5 * (lam - 1), abs=1e-12)
    s.solve(1.0)
    assert stretch_of(s) == pytest.approx(lam, abs=1e-12)


def test_holzapfel_ogden_takes_its_sheets_and_stretches_as_its_closed_form():
    """Holzapfel–Ogden with f0 = e1, s0 = e2 under a dead traction t along the fibres: F =
    diag(λ, λ^-½, λ^-½), the sheets compressed (they bear nothing), S22 = 0 gives p, and
    P11 = λ S11 = a e^{b(I1−3)} (λ − λ⁻²) + 2 a_f (λ² − 1) e^{b_f (λ² − 1)²} λ = t.
    Without the sheet direction the solid is refused, saying so."""
    from mefx.solid import HolzapfelOgden

    m = HolzapfelOgden()
    t = 3.0
    e = [ufl.as_vector(v) for v in ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0])]
    domain = Block(1.0, 1.0, 1.0, 2, 2, 2).domain()
    s = Solid(domain, CardiacModel(m, active=None), [*SYMMETRY, Traction("x1", (t, 0.0, 0.0))],
              tight(4), fibres=tuple(e))
    s.solve(1.0)

    def P11(lam):
        i1 = lam ** 2 + 2 / lam
        return (m.a * np.exp(m.b * (i1 - 3)) * (lam - lam ** -2)
                + 2 * m.a_f * (lam ** 2 - 1) * np.exp(m.b_f * (lam ** 2 - 1) ** 2) * lam)

    assert stretch_of(s) == pytest.approx(brentq(lambda l: P11(l) - t, 1, 2), abs=1e-9)
    with pytest.raises(ValueError, match="needs 2 fibre direction"):
        Solid(domain, CardiacModel(m, active=None), SYMMETRY, tight(1), fibres=(e[0],))


def test_an_unloaded_state_restores_into_a_solid_with_other_loads_and_a_loaded_one_does_not():
    """A state shared by runs that differ only in loading (the spirals' unloaded prefix):
    with every factor zero it means the same for a solid with other loads; with a load on,
    it does not, and restoring refuses in one line."""
    from mefx.io.checkpoint import CannotResume

    one = cube([Traction("x1", (2.0, 0.0, 0.0))])
    two = cube([Traction("x1", (2.0, 0.0, 0.0)), Traction("y1", (0.0, 1.0, 0.0))])
    state = one.checkpoint_state()
    state["state"] = one.state.x.array.copy()
    two.restore_state(state)
    assert list(two.factors) == [0.0, 0.0]
    one.solve(1.0)
    loaded = one.checkpoint_state()
    loaded["state"] = one.state.x.array.copy()
    with pytest.raises(CannotResume, match="1 loaded conditions and this one 2"):
        two.restore_state(loaded)
