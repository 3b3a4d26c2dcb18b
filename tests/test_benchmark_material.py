"""The elastodynamics benchmark's Holzapfel–Ogden law: its S = 2 ∂Ψ/∂C (UFL) against a
central finite difference of Ψ written here in numpy, and its smoothed Heaviside against
HolzapfelOgden's switch as k grows."""

from dataclasses import replace

import numpy as np
import pytest
import ufl
from mpi4py import MPI

import dolfinx
from mefx.solid.materials import BenchmarkHolzapfelOgden, HolzapfelOgden, describe, pk2

MESH = dolfinx.mesh.create_unit_cube(MPI.COMM_SELF, 1, 1, 1)
RNG = np.random.default_rng(11)
F0 = np.eye(3) + 0.12 * RNG.normal(size=(3, 3))
BASIS = np.linalg.qr(RNG.normal(size=(3, 3)))[0].T       # rows f, s, n: orthonormal


def evaluate(expr) -> np.ndarray:
    expr = expr + dolfinx.fem.Constant(MESH, 0.0) * ufl.Identity(3)
    e = dolfinx.fem.Expression(expr, np.array([[0.25, 0.25, 0.25]]), comm=MPI.COMM_SELF)
    return e.eval(MESH, np.array([0], dtype=np.int32)).reshape(3, 3)


def stress(m, F) -> np.ndarray:
    one = dolfinx.fem.Constant(MESH, 1.0)
    return evaluate(pk2(m, one * ufl.as_matrix(F.tolist()),
                        tuple(ufl.as_vector(v.tolist()) for v in BASIS)))


def psi_numpy(m, C) -> float:
    """Ψ of the benchmark's definition, from its formula alone."""
    f, s = BASIS[0], BASIS[1]
    J = np.sqrt(np.linalg.det(C))
    i1 = J ** (-2 / 3) * np.trace(C)
    i4f, i4s, i8 = f @ C @ f, s @ C @ s, f @ C @ s
    chi = lambda x: 1 / (1 + np.exp(-m.k * (x - 1)))  # noqa: E731
    return (m.a / (2 * m.b) * (np.exp(m.b * (i1 - 3)) - 1)
            + m.a_f / (2 * m.b_f) * chi(i4f) * (np.exp(m.b_f * (i4f - 1) ** 2) - 1)
            + m.a_s / (2 * m.b_s) * chi(i4s) * (np.exp(m.b_s * (i4s - 1) ** 2) - 1)
            + m.a_fs / (2 * m.b_fs) * (np.exp(m.b_fs * i8 ** 2) - 1)
            + m.kappa / 4 * (J ** 2 - 1 - 2 * np.log(J)))


def fd_stress(m, F, h=1e-6) -> np.ndarray:
    """S_ij = 2 ∂Ψ/∂C_ij of a symmetric C: C_ij and C_ji moved together by h change Ψ by
    (S_ij/2 + S_ji/2) h off the diagonal, S_ii h/2 on it."""
    C = F.T @ F
    S = np.zeros((3, 3))
    for i in range(3):
        for j in range(i, 3):
            E = np.zeros((3, 3))
            E[i, j] = E[j, i] = h
            d = (psi_numpy(m, C + E) - psi_numpy(m, C - E)) / (2 * h)
            S[i, j] = S[j, i] = 2 * d if i == j else d
    return S


def stretched(i4f: float, i4s: float) -> np.ndarray:
    """F0 (I + (λf − 1) f0⊗f0 + (λs − 1) s0⊗s0), λ chosen so that I4f and I4s are those
    given (F f0 = λf F0 f0, F s0 = λs F0 s0)."""
    f, s = BASIS[0], BASIS[1]
    lf, ls = (np.sqrt(i4) / np.linalg.norm(F0 @ v) for i4, v in ((i4f, f), (i4s, s)))
    return F0 @ (np.eye(3) + (lf - 1) * np.outer(f, f) + (ls - 1) * np.outer(s, s))


@pytest.mark.parametrize("kappa", [0.0, 1e6], ids=["no volumetric", "kappa 1e6"])
@pytest.mark.parametrize("target_i4f", [1.15, 1.008, 0.85],
                         ids=["fibres stretched", "in the switch", "fibres compressed"])
def test_its_stress_is_the_derivative_of_its_energy(kappa, target_i4f):
    f = BASIS[0]
    F = stretched(target_i4f, 1.1)
    assert np.isclose(f @ F.T @ F @ f, target_i4f)
    m = BenchmarkHolzapfelOgden(kappa=kappa)
    got, want = stress(m, F), fd_stress(m, F)
    scale = np.abs(want).max()
    assert scale > 50.0                          # Pa: the terms are there
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-7 * scale)


def test_the_benchmarks_parameters_are_its_defaults_and_bad_ones_are_refused():
    m = BenchmarkHolzapfelOgden()
    assert (m.a, m.b, m.a_f, m.b_f, m.a_s, m.b_s, m.a_fs, m.b_fs, m.k, m.kappa) == \
        (59.0, 8.023, 18472.0, 16.026, 2481.0, 11.12, 216.0, 11.436, 100.0, 1e6)
    assert m.compressible and not replace(m, kappa=0.0).compressible
    assert describe(m)["material"] == "holzapfel-ogden-benchmark"
    assert np.allclose(stress(m, np.eye(3)), 0.0, atol=1e-9)     # stress-free reference
    for field, value, rule in (("a", 0.0, "> 0"), ("b_f", -1.0, "> 0"), ("k", 0.0, "> 0"),
                               ("a_s", -2.0, ">= 0"), ("kappa", float("nan"), ">= 0"),
                               ("b", True, "> 0")):
        with pytest.raises(ValueError, match=rf"^BenchmarkHolzapfelOgden\.{field} must be "
                                             rf"{rule} \(got {value!r}\)$"):
            BenchmarkHolzapfelOgden(**{field: value})
    one = dolfinx.fem.Constant(MESH, 1.0)
    with pytest.raises(ValueError, match="needs the fibre and sheet"):
        pk2(m, one * ufl.as_matrix(np.eye(3).tolist()))


@pytest.mark.parametrize("i4", [(1.03, 0.97), (0.97, 1.03)],
                         ids=["fibres stretched, sheets compressed",
                              "fibres compressed, sheets stretched"])
def test_as_k_grows_its_fibres_are_holzapfel_ogdens_switch(i4):
    """The fibre and sheet part of S (S less that of the same law with a_f = a_s = 0):
    at k = 1000 the benchmark's χ(I4) (e^{b (I4 − 1)²} − 1) is HolzapfelOgden's
    (I4 − 1)₊ switch to round-off at |I4 − 1| = 0.03 (χ and χ' within k e^{−30} ~ 1e−10
    of the step's); at the benchmark's k = 100 it is not (χ(1.03) = 0.95)."""
    F = stretched(*i4)
    C = F.T @ F
    assert np.allclose([v @ C @ v for v in BASIS[:2]], i4)
    ho = HolzapfelOgden(a=0.059e3, a_f=18.472e3, a_s=2.481e3, a_fs=0.216e3)

    def anisotropic(m):
        return stress(m, F) - stress(replace(m, a_f=0.0, a_s=0.0), F)

    want = anisotropic(ho)
    big_k = anisotropic(BenchmarkHolzapfelOgden(k=1000.0, kappa=0.0))
    scale = np.abs(want).max()
    assert scale > 100.0
    np.testing.assert_allclose(big_k, want, rtol=0, atol=1e-8 * scale)
    k100 = anisotropic(BenchmarkHolzapfelOgden(kappa=0.0))
    assert np.abs(k100 - want).max() > 1e-2 * scale
