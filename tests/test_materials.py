"""Every material's S = 2 ∂Ψ/∂C (UFL) against its closed form written here in numpy, at a
random deformation in a random fibre basis."""

import numpy as np
import pytest
import ufl
from mpi4py import MPI

import dolfinx
from mefx.solid.materials import Guccione, HolzapfelOgden, MooneyRivlin, NeoHookean, pk2

MESH = dolfinx.mesh.create_unit_cube(MPI.COMM_SELF, 1, 1, 1)
RNG = np.random.default_rng(7)
F_NP = np.eye(3) + 0.3 * RNG.normal(size=(3, 3))
BASIS = np.linalg.qr(RNG.normal(size=(3, 3)))[0].T       # rows f, s, n: orthonormal


def evaluate(expr) -> np.ndarray:
    expr = expr + dolfinx.fem.Constant(MESH, 0.0) * ufl.Identity(3)   # a constant S has no mesh
    e = dolfinx.fem.Expression(expr, np.array([[0.25, 0.25, 0.25]]), comm=MPI.COMM_SELF)
    return e.eval(MESH, np.array([0], dtype=np.int32)).reshape(ufl.shape(expr))


def ufl_F():
    one = dolfinx.fem.Constant(MESH, 1.0)          # an Expression needs the mesh in it
    return one * ufl.as_matrix(F_NP.tolist())


def fibres():
    return tuple(ufl.as_vector(v.tolist()) for v in BASIS)


def test_neo_hookean_and_mooney_rivlin():
    C = F_NP.T @ F_NP
    assert np.allclose(evaluate(pk2(NeoHookean(3.0), ufl_F())), 3.0 * np.eye(3), atol=1e-13)
    c1, c2 = 2.0, 6.0
    want = 2 * (c1 + c2 * np.trace(C)) * np.eye(3) - 2 * c2 * C
    assert np.allclose(evaluate(pk2(MooneyRivlin(c1, c2), ufl_F())), want, rtol=1e-13, atol=1e-12)


def test_guccione_is_the_weighted_strain_in_the_fibre_basis():
    """S = C e^Q (b ∘ E) in the (f, s, n) basis, b_ff = b_f, b_ss = b_nn = b_sn = b_t, the
    fibre–cross terms b_fs; symmetric (the differentiation of |E f|² alone is not)."""
    m = Guccione(2.0, 8.0, 2.0, 4.0)
    E = 0.5 * (F_NP.T @ F_NP - np.eye(3))
    Eb = BASIS @ E @ BASIS.T
    b = np.array([[8.0, 4.0, 4.0], [4.0, 2.0, 2.0], [4.0, 2.0, 2.0]])
    Q = np.sum(b * Eb ** 2)
    want = BASIS.T @ (m.C * np.exp(Q) * b * Eb) @ BASIS
    got = evaluate(pk2(m, ufl_F(), fibres()))
    assert np.allclose(got, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
    iso = Guccione(10.0, 1.0, 1.0, 1.0)
    assert np.allclose(evaluate(pk2(iso, ufl_F())), iso.C * np.exp(np.sum(E ** 2)) * E, rtol=1e-12)
    with pytest.raises(ValueError, match="needs fibres"):
        pk2(m, ufl_F())


@pytest.mark.parametrize("stretch", [1.2, 0.8], ids=["fibres stretched", "fibres compressed"])
def test_holzapfel_ogden_and_its_fibres_that_bear_no_compression(stretch):
    m = HolzapfelOgden()
    f, s, n = BASIS
    F = F_NP + (stretch - 1) * np.outer(F_NP @ f, f)    # stretch along f on top of F
    C = F.T @ F
    i1, i4f, i4s, i8 = np.trace(C), f @ C @ f, s @ C @ s, f @ C @ s
    plus = lambda x: max(x, 0.0)  # noqa: E731
    want = (m.a * np.exp(m.b * (i1 - 3)) * np.eye(3)
            + 2 * m.a_f * plus(i4f - 1) * np.exp(m.b_f * plus(i4f - 1) ** 2) * np.outer(f, f)
            + 2 * m.a_s * plus(i4s - 1) * np.exp(m.b_s * plus(i4s - 1) ** 2) * np.outer(s, s)
            + m.a_fs * i8 * np.exp(m.b_fs * i8 ** 2) * (np.outer(f, s) + np.outer(s, f)))
    one = dolfinx.fem.Constant(MESH, 1.0)
    got = evaluate(pk2(m, one * ufl.as_matrix(F.tolist()), fibres()))
    assert np.allclose(got, want, rtol=1e-11, atol=1e-11 * np.abs(want).max())


@pytest.mark.parametrize("trace", ["plane-strain", "2d"])
def test_the_papers_mooney_rivlin_on_the_2d_slab_is_its_closed_form(trace):
    """The 2D solid's S (the paper's slab, p = T_a = 0) is 2 ∂Ψ/∂C of Ψ = c1 (I1 − 3)
    + c2 (I2 − 3) = 2 (c1 + c2 I1) I − 2 c2 C, written here in numpy: with the invariants of
    the 3×3 C with C33 = 1 (plane strain, I1 = tr C + 1), or of the 2×2 C (2d); and the
    plane-strain reading is the 3D energy's upper-left block at C33 = 1."""
    one = dolfinx.fem.Constant(MESH, 1.0)
    F2 = F_NP[:2, :2]
    C2 = F2.T @ F2
    i1 = np.trace(C2) + (1.0 if trace == "plane-strain" else 0.0)
    want = 2 * (6.0 + 2.0 * i1) * np.eye(2) - 2 * 2.0 * C2
    got = pk2(MooneyRivlin(6.0, 2.0, trace), one * ufl.as_matrix(F2.tolist()))
    zero = dolfinx.fem.Constant(MESH, 0.0) * ufl.Identity(2)
    e = dolfinx.fem.Expression(got + zero, np.array([[0.25] * 3]), comm=MPI.COMM_SELF)
    cell = np.array([0], dtype=np.int32)
    np.testing.assert_allclose(e.eval(MESH, cell).reshape(2, 2), want, rtol=1e-13)
    if trace == "plane-strain":
        F3 = np.eye(3)
        F3[:2, :2] = F2
        S3 = evaluate(pk2(MooneyRivlin(6.0, 2.0), one * ufl.as_matrix(F3.tolist())))
        np.testing.assert_allclose(S3[:2, :2], want, rtol=1e-13)
    with pytest.raises(ValueError, match="trace must be one of"):
        MooneyRivlin(6.0, 2.0, "3d")
