"""Mooney–Rivlin on Taylor–Hood against closed forms (Taylor–Hood holds a homogeneous
state exactly, so these agree to round-off, far below the 1e-8 asked for)."""

import numpy as np
import pytest
import ufl

from mefx.geometry import Slab
from mefx.mechanics import Mechanics, MechanicsDiverged, MooneyRivlin

C1, C2 = 6.0, 2.0
POINT = (0.37, 0.61)


def uniaxial(lam, trace, axis=0, n=4, **kw):
    """Stretch λ along ``axis``: the opposite edge held normal, the adjacent one held
    normal to itself, the far edge displaced, the fourth free."""
    mesh = Slab.square(1.0, n).create_mesh()
    if axis == 0:
        dirichlet = (("left", 0), ("bottom", 1), ("right", 0))
    else:
        dirichlet = (("bottom", 1), ("left", 0), ("top", 1))
    m = Mechanics(mesh, (1.0, 1.0), MooneyRivlin(C1, C2, trace, **kw.pop("material", {})),
                  dirichlet=dirichlet, **kw)
    m.set_displacement(dirichlet[2][0], axis, lam - 1.0)
    m.solve()
    return m


def closed_form_sigma(lam, trace):
    return 2 * (C1 + C2 if trace == "plane-strain" else C1) * (lam ** 2 - lam ** -2)


@pytest.mark.parametrize("trace", ["plane-strain", "2d"])
@pytest.mark.parametrize("lam", [1.1, 1.2])
def test_uniaxial_matches_closed_form(lam, trace):
    m = uniaxial(lam, trace)
    sigma = m.cauchy_at(POINT)
    ref = closed_form_sigma(lam, trace)
    assert sigma[0, 0] == pytest.approx(ref, rel=1e-8)
    assert abs(sigma[1, 1]) < 1e-8 * ref and abs(sigma[0, 1]) < 1e-8 * ref
    phi = m.evaluate(ufl.split(m.state)[0], POINT)
    np.testing.assert_allclose(phi, [(lam - 1) * POINT[0], (1 / lam - 1) * POINT[1]], rtol=1e-8)


@pytest.mark.parametrize("trace", ["plane-strain", "2d"])
def test_rotated_problem_gives_rotated_stress(trace):
    lam = 1.15
    sx = uniaxial(lam, trace, axis=0).cauchy_at(POINT)
    sy = uniaxial(lam, trace, axis=1).cauchy_at(POINT[::-1])
    R = np.array([[0.0, -1.0], [1.0, 0.0]])
    np.testing.assert_allclose(sy, R @ sx @ R.T, atol=1e-9 * abs(sx[0, 0]))


def test_hydrostatic_active_tension_only_shifts_pressure():
    """T_a J C⁻¹ is a Cauchy T_a I: the displacement stays, p rises by exactly T_a."""
    passive = uniaxial(1.1, "plane-strain")
    active = uniaxial(1.1, "plane-strain", material={"active": "J-Cinv"})
    active.Ta.x.array[:] = 0.7
    active.solve()
    np.testing.assert_allclose(active.displacement().x.array, passive.displacement().x.array,
                               atol=1e-12)
    dp = active.pressure().x.array - passive.pressure().x.array
    np.testing.assert_allclose(dp, 0.7, atol=1e-10)


def test_impossible_load_raises_a_clear_error():
    mesh = Slab.square(1.0, 4).create_mesh()
    m = Mechanics(mesh, (1.0, 1.0), dirichlet=(("left", 0), ("left", 1), ("right", 0)), max_it=3)
    m.set_displacement("right", 0, 3.0)  # 300 % stretch in one step
    before = m.state.x.array.copy()
    with pytest.raises(MechanicsDiverged, match=r"did not converge.*right\.x.*3\.0.*residual history"):
        m.solve(t=12.5)
    np.testing.assert_array_equal(m.state.x.array, before)  # never an unconverged state
