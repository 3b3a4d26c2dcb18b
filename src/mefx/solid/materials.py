"""Hyperelastic materials as strain energies Ψ(C; f0, s0, n0); every stress comes from
differentiating Ψ (S = 2 ∂Ψ/∂C, by UFL), so no formula is written twice.

Units: Ψ and S are in the stress units of the material's moduli (the paper's slab:
nondimensional c1, c2; the Land benchmark: kPa, with mm lengths); the exponents b are
nondimensional. Each material is a frozen dataclass whose docstring prints its Ψ;
``strain_energy(C, fibres)`` returns it as UFL, ``fibres`` the (f0, s0, n0) unit vectors in
the reference configuration (None for isotropic ones); ``fibres_needed`` says how many of
them it reads. The incompressibility constraint is not part of Ψ: the cardiac model
(:mod:`mefx.solid.model`) adds −p (J − 1) or a volumetric penalty. The one exception is
:class:`BenchmarkHolzapfelOgden`, the elastodynamics benchmark's compressible law, whose Ψ
holds the benchmark's own κ/4 (J² − 1 − 2 ln J) (SI units).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from mefx.checks import nonnegative, positive


TRACES = ("plane-strain", "2d")


def invariants(C, plane_strain: bool = False):
    """I1 = tr C, I2 = ½ (I1² − tr C²); with ``plane_strain`` (a 2 × 2 C) those of the 3 × 3
    C with C33 = 1: I1 = tr C + 1, I2 = ½ (I1² − tr C² − 1)."""
    import ufl

    extra = 1.0 if plane_strain and ufl.shape(C)[0] == 2 else 0.0
    i1 = ufl.tr(C) + extra
    return i1, 0.5 * (i1 ** 2 - (ufl.tr(C * C) + extra))


def green_lagrange(C):
    import ufl

    return 0.5 * (C - ufl.Identity(ufl.shape(C)[0]))


@dataclass(frozen=True)
class NeoHookean:
    """Ψ = μ/2 (I1 − 3), μ the shear modulus (stress units); μ > 0 (a solid: the
    reference state stable, Ψ convex)."""

    mu: float
    fibres_needed = 0

    def __post_init__(self):
        positive("NeoHookean", "mu", self.mu)

    def strain_energy(self, C, fibres=None):
        return 0.5 * self.mu * (invariants(C)[0] - 3)


@dataclass(frozen=True)
class MooneyRivlin:
    """Ψ = c1 (I1 − 3) + c2 (I2 − 3), so S = 2 (c1 + c2 I1) I − 2 c2 C (c1, c2 in stress
    units; the paper's slab: c1 = 6, c2 = 2, nondimensional).

    In 2D ``trace`` reads the invariants of the paper's 2 × 2 C: ``plane-strain`` (default)
    those of the 3 × 3 C with C33 = 1 (I1 = tr C + 1; the only reading that agrees with the
    paper's σ = 2c1 B − 2c2 B⁻¹ − pI), ``2d`` those of the 2 × 2 C (I1 = tr C, the c2 term
    then hydrostatic). In 3D the invariants of the full C (``trace`` does not apply: with
    u_z = 0 on the z faces it is the plane-strain reading).

    c1 > 0, c2 ≥ 0: both ≥ 0 make Ψ polyconvex (stable for every deformation), the shear
    modulus 2 (c1 + c2) > 0; c1 > 0 also with the ``2d`` trace, where the c2 term is
    hydrostatic and c1 alone resists shear (c2 = 0: neo-Hookean)."""

    c1: float = 6.0
    c2: float = 2.0
    trace: str = "plane-strain"
    fibres_needed = 0

    def __post_init__(self):
        if self.trace not in TRACES:
            raise ValueError(f"trace must be one of {TRACES}, got {self.trace!r}")
        positive("MooneyRivlin", "c1", self.c1)
        nonnegative("MooneyRivlin", "c2", self.c2)

    def strain_energy(self, C, fibres=None):
        i1, i2 = invariants(C, self.trace == "plane-strain")
        return self.c1 * (i1 - 3) + self.c2 * (i2 - 3)


@dataclass(frozen=True)
class Guccione:
    """Ψ = C/2 (e^Q − 1),
    Q = b_f E_ff² + b_t (E_ss² + E_nn² + E_sn² + E_ns²) + b_fs (E_fs² + E_sf² + E_fn² + E_nf²),

    E = ½ (C − I) in the fibre basis (f0, s0, n0). Transversely isotropic, so only f0 is
    needed: with E_f = E f0, E_ff = f0·E f0,
    Q = b_f E_ff² + b_t (E:E − 2 ‖E_f‖² + E_ff²) + 2 b_fs (‖E_f‖² − E_ff²).
    b_f = b_t = b_fs gives the isotropic Q = b E:E (Land et al. 2015, problem 2). C in stress
    units (Land: 2 kPa), b_f, b_t, b_fs nondimensional.

    All four > 0: then Q is a positive definite quadratic form of E and Ψ convex in E,
    zero and stress-free only at E = 0 (a zero b leaves that strain mode without
    stiffness; a negative one makes Ψ fall along it)."""

    C: float = 2.0
    b_f: float = 8.0
    b_t: float = 2.0
    b_fs: float = 4.0
    fibres_needed = 1

    def __post_init__(self):
        for name in ("C", "b_f", "b_t", "b_fs"):
            positive("Guccione", name, getattr(self, name))

    def strain_energy(self, C, fibres=None):
        import ufl

        E = green_lagrange(C)
        if fibres is None:
            if not (self.b_f == self.b_t == self.b_fs):
                raise ValueError("a transversely isotropic Guccione material needs fibres")
            Q = self.b_f * ufl.inner(E, E)
        else:
            f = fibres[0]
            Ef = E * f
            Eff = ufl.inner(f, Ef)
            EfEf = ufl.inner(Ef, Ef)
            Q = (self.b_f * Eff ** 2 + self.b_t * (ufl.inner(E, E) - 2 * EfEf + Eff ** 2)
                 + 2 * self.b_fs * (EfEf - Eff ** 2))
        return 0.5 * self.C * (ufl.exp(Q) - 1)


@dataclass(frozen=True)
class HolzapfelOgden:
    """Ψ = a/(2b) (e^{b (I1 − 3)} − 1)
         + a_f/(2 b_f) (e^{b_f (I4f − 1)₊²} − 1) + a_s/(2 b_s) (e^{b_s (I4s − 1)₊²} − 1)
         + a_fs/(2 b_fs) (e^{b_fs I8fs²} − 1),

    I4f = f0·C f0, I4s = s0·C s0, I8fs = f0·C s0; (x)₊ = max(x, 0): the fibres and sheets
    bear no load in compression (Holzapfel & Ogden 2009). Default parameters: their Table 1
    (a in kPa, b nondimensional).

    Every b > 0 (each term is divided by its b, and a negative one makes it soften without
    bound); a > 0, the isotropic matrix that alone resists shear when the fibres are in
    compression; a_f, a_s, a_fs ≥ 0 (each term convex; 0 leaves it out)."""

    a: float = 0.059
    b: float = 8.023
    a_f: float = 18.472
    b_f: float = 16.026
    a_s: float = 2.481
    b_s: float = 11.120
    a_fs: float = 0.216
    b_fs: float = 11.436
    fibres_needed = 2

    def __post_init__(self):
        positive("HolzapfelOgden", "a", self.a)
        for name in ("a_f", "a_s", "a_fs"):
            nonnegative("HolzapfelOgden", name, getattr(self, name))
        for name in ("b", "b_f", "b_s", "b_fs"):
            positive("HolzapfelOgden", name, getattr(self, name))

    def strain_energy(self, C, fibres=None):
        import ufl

        if fibres is None or len(fibres) < 2:
            raise ValueError("a Holzapfel–Ogden material needs the fibre and sheet directions")
        f, s = fibres[0], fibres[1]
        i1 = ufl.tr(C)
        i4f, i4s, i8fs = ufl.inner(f, C * f), ufl.inner(s, C * s), ufl.inner(f, C * s)

        def plus(x):
            return ufl.conditional(ufl.gt(x, 0), x, 0)

        return (self.a / (2 * self.b) * (ufl.exp(self.b * (i1 - 3)) - 1)
                + self.a_f / (2 * self.b_f) * (ufl.exp(self.b_f * plus(i4f - 1) ** 2) - 1)
                + self.a_s / (2 * self.b_s) * (ufl.exp(self.b_s * plus(i4s - 1) ** 2) - 1)
                + self.a_fs / (2 * self.b_fs) * (ufl.exp(self.b_fs * i8fs ** 2) - 1))


@dataclass(frozen=True)
class BenchmarkHolzapfelOgden:
    """The cardiac elastodynamics benchmark's Holzapfel–Ogden law (Aróstica et al. 2025;
    its FEniCS implementation, finsberg/cardiac_benchmark ``material.py``), compressible,
    read on C itself (not on C̄):

        Ψ = a/(2b) (e^{b (Ī1 − 3)} − 1)
          + Σ_{i = f, s} a_i/(2 b_i) χ(I4i) (e^{b_i (I4i − 1)²} − 1)
          + a_fs/(2 b_fs) (e^{b_fs I8fs²} − 1)
          + κ/4 (J² − 1 − 2 ln J),

    Ī1 = J^(−2/3) tr C (the only isochoric invariant), I4f = f0·C f0, I4s = s0·C s0,
    I8fs = f0·C s0 (of C, not C̄), J = √det C, and the smoothed Heaviside

        χ(x) = 1/(1 + e^{−k (x − 1)}) = ½ (1 + tanh(k (x − 1)/2)),

    so the fibres and sheets resist stretch only (k → ∞: the switch of
    :class:`HolzapfelOgden`); written with tanh, whose derivative does not overflow at
    any k. The volumetric term is the benchmark's κ/4 (J² − 1 − 2 ln J) (S_vol =
    κ/2 (J² − 1) C⁻¹), not :class:`mefx.solid.model.Penalty`'s κ/2 (J − 1)² on C̄: a model
    using this material adds no volumetric term of its own (``compressible``: κ > 0).
    The benchmark's active term τ/2 (I4f − 1) is the active stress's, not Ψ's.

    Defaults: the benchmark's parameters in SI units (a, a_f, a_s, a_fs, κ in Pa; b's and
    k nondimensional). a > 0 and every b > 0 (each term is divided by its b), a_f, a_s,
    a_fs ≥ 0 (0 leaves the term out), k > 0, κ ≥ 0 (0: no volumetric term, for an
    incompressible model)."""

    a: float = 59.0
    b: float = 8.023
    a_f: float = 18472.0
    b_f: float = 16.026
    a_s: float = 2481.0
    b_s: float = 11.12
    a_fs: float = 216.0
    b_fs: float = 11.436
    k: float = 100.0
    kappa: float = 1e6
    fibres_needed = 2

    def __post_init__(self):
        owner = "BenchmarkHolzapfelOgden"
        positive(owner, "a", self.a)
        for name in ("a_f", "a_s", "a_fs", "kappa"):
            nonnegative(owner, name, getattr(self, name))
        for name in ("b", "b_f", "b_s", "b_fs", "k"):
            positive(owner, name, getattr(self, name))

    @property
    def compressible(self) -> bool:
        """It carries its own volumetric energy (κ > 0): read it on C, add no penalty."""
        return self.kappa > 0

    def heaviside(self, x):
        """χ(x) of the docstring (UFL)."""
        import ufl

        return 0.5 * (1 + ufl.tanh(0.5 * self.k * (x - 1)))

    def strain_energy(self, C, fibres=None):
        import ufl

        if fibres is None or len(fibres) < 2:
            raise ValueError("a Holzapfel–Ogden material needs the fibre and sheet directions")
        f, s = fibres[0], fibres[1]
        J = ufl.sqrt(ufl.det(C))
        i1 = J ** (-2.0 / 3.0) * ufl.tr(C)
        i4f, i4s, i8fs = ufl.inner(f, C * f), ufl.inner(s, C * s), ufl.inner(f, C * s)
        psi = (self.a / (2 * self.b) * (ufl.exp(self.b * (i1 - 3)) - 1)
               + self.a_f / (2 * self.b_f) * self.heaviside(i4f)
               * (ufl.exp(self.b_f * (i4f - 1) ** 2) - 1)
               + self.a_s / (2 * self.b_s) * self.heaviside(i4s)
               * (ufl.exp(self.b_s * (i4s - 1) ** 2) - 1)
               + self.a_fs / (2 * self.b_fs) * (ufl.exp(self.b_fs * i8fs ** 2) - 1))
        if self.kappa > 0:
            psi = psi + 0.25 * self.kappa * (J ** 2 - 1 - 2 * ufl.ln(J))
        return psi


@dataclass(frozen=True)
class Isochoric:
    """``material``'s Ψ read on the isochoric part of C: Ψ(C̄), C̄ = J^(−2/3) C, J² = det C.
    With the incompressible model's −p (J − 1) the continuum problem is the same (J = 1,
    so C̄ = C; the two S differ by a multiple of C⁻¹, which p takes up); discretely it is
    not. Taylor–Hood holds J = 1 only against P1 multipliers, so J departs from 1 inside
    cells (0.75–1.2 on the Land benchmark's structured meshes), and a Ψ(C) such as
    Guccione's e^(E:E) of the Green–Lagrange strain does not resist a loss of volume: as
    J → 0 with C → 0, E → −½ I and Ψ stays bounded. Ψ(C̄) is blind to J, so only p resists
    a volume change (Land problem 2 on the structured ellipsoid converges so, and not with
    Ψ(C): docs: benchmarks)."""

    material: object

    def __post_init__(self):
        if not callable(getattr(self.material, "strain_energy", None)):
            raise ValueError(f"Isochoric.material must be a material with a strain_energy "
                             f"(got {type(self.material).__name__})")

    @property
    def fibres_needed(self) -> int:
        return getattr(self.material, "fibres_needed", 0)

    def strain_energy(self, C, fibres=None):
        import ufl

        return self.material.strain_energy(ufl.det(C) ** (-1.0 / 3.0) * C, fibres)


MATERIALS = {"neo-hookean": NeoHookean, "mooney-rivlin": MooneyRivlin, "guccione": Guccione,
             "holzapfel-ogden": HolzapfelOgden,
             "holzapfel-ogden-benchmark": BenchmarkHolzapfelOgden}


def pk2(material, F, fibres=None):
    """S = 2 ∂Ψ/∂C at C = FᵀF (UFL), its symmetric part: UFL differentiates with respect to
    each of the nine entries of C, so a term such as ‖E f0‖² (which reads E₂₁ but not E₁₂)
    would otherwise give half its shear stress to one side of the diagonal only."""
    import ufl

    C = ufl.variable(F.T * F)
    return ufl.sym(2 * ufl.diff(material.strain_energy(C, fibres), C))


def describe(material) -> dict:
    if isinstance(material, Isochoric):
        return {**describe(material.material), "read": "isochoric (Ψ of C̄ = J^(−2/3) C)"}
    name = next(k for k, v in MATERIALS.items() if isinstance(material, v))
    return {"material": name, **asdict(material)}
