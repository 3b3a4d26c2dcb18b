"""Tissue in physical units: conductivities to the monodomain tensor, checked against pint
and against the wave it carries along and across the fibres."""

import numpy as np
import pint
import pytest
from conftest import assert_run_rejects
from mefx import runner, scenario
from mefx.geometry import Slab
from mefx.tissue import Tissue, harmonic

NIEDERER = {"sigma_il": "0.17 S/m", "sigma_el": "0.62 S/m", "sigma_it": "0.019 S/m",
            "sigma_et": "0.24 S/m", "chi": "1400 /cm", "cm": "1 uF/cm^2"}


def test_niederer_tissue_gives_the_published_monodomain_conductivities():
    """BENCHMARKS.md: the harmonic means ≈ 0.1334 and 0.0176 S/m; D = σ/(χ C_m) computed
    here by pint from the strings, independently of mefx's own unit arithmetic."""
    t = scenario.from_dict({"tissue": NIEDERER}).tissue.build()
    assert t.sigma_l * 100 == pytest.approx(0.17 * 0.62 / 0.79, rel=1e-12)
    assert t.sigma_t * 100 == pytest.approx(0.019 * 0.24 / 0.259, rel=1e-12)
    assert round(t.sigma_l * 100, 4) == 0.1334 and round(t.sigma_t * 100, 4) == 0.0176
    Q = pint.UnitRegistry().Quantity
    for sigma, d in ((t.sigma_l, t.d_l), (t.sigma_t, t.d_t)):
        expected = (Q(sigma, "S/cm") / (Q("1400 /cm") * Q("1 uF/cm^2"))).to("cm^2/ms").magnitude
        assert d == pytest.approx(expected, rel=1e-12)
    assert t.stimulus_rate(50000.0) == pytest.approx(
        (Q("50000 uA/cm^3") / (Q("1400 /cm") * Q("1 uF/cm^2"))).to("uA/uF").magnitude, rel=1e-12)


def test_the_tensor_has_the_fibre_as_its_long_axis():
    t = Tissue(sigma_l=2e-3, sigma_t=5e-4, fibre=(1.0, 1.0))
    values, vectors = np.linalg.eigh(t.tensor())
    np.testing.assert_allclose(values, [t.d_t, t.d_l], rtol=1e-14)
    assert abs(abs(vectors[:, 1] @ np.array([1, 1]) / np.sqrt(2)) - 1) < 1e-14
    same = scenario.from_dict({"tissue": {"sigma_l": "0.2 S/m", "sigma_t": "0.05 S/m",
                                          "fibre": [0.0, 2.0]}})
    np.testing.assert_allclose(tensor_on_mesh(same.diffusion_value(), Slab(1, 1, 2, 2)),
                               np.diag([same.tissue.build().d_t, same.tissue.build().d_l]),
                               rtol=1e-14)


def tensor_on_mesh(diffusion, geometry):
    """The tensor a diffusion built on the mesh takes at every quadrature point, checked
    constant, as a matrix."""
    import dolfinx

    mesh = geometry.domain().mesh
    V = dolfinx.fem.functionspace(mesh, ("Lagrange", 1))
    D, _ = diffusion.on_mesh(V)
    cells = np.arange(mesh.topology.index_map(mesh.topology.dim).size_local, dtype=np.int32)
    points = np.array([[0.2, 0.3, 0.1][: mesh.topology.dim]])
    values = dolfinx.fem.Expression(D, points).eval(mesh, cells).reshape(len(cells), *ufl_shape(D))
    assert np.ptp(values, axis=0).max() < 1e-14
    return values[0]


def ufl_shape(expr):
    import ufl

    return ufl.shape(expr)


def test_a_volume_stimulus_becomes_a_rate_of_v():
    sc = scenario.from_dict({"tissue": NIEDERER,
                             "stimulus": [{"region": "strip", "amplitude": "50000 uA/cm^3"}]})
    assert sc.stimuli()[0].amplitude == pytest.approx(50000 / 1400)


def planar_cv(n: int, dt: float, fibre) -> float:
    h = 3.0 / n
    sc = scenario.from_dict({
        "mesh": {"length": 3.0, "height": 2 * h, "n": n, "ny": 2}, "time": {"dt": dt, "duration": 400.0},
        "tissue": {**NIEDERER, "fibre": fibre}, "stimulus": [{"region": "strip", "width": 0.11}],
        "output": {"fields": False}})
    return runner.run(sc, None, show_progress=False, stop_when_cv_measured=True)["cv_m_per_s"]


def test_cv_along_and_across_the_fibres_is_in_the_ratio_of_the_conductivities():
    """A planar Fenton–Karma wave along and across the fibres: CV scales with √D, so the
    ratio is √(σ_l/σ_t) = 2.7528 up to the discretisation error, which the slower, sharper
    cross-fibre front feels more. Measured ratio errors −1.69, −1.79, −0.62, −0.16 % at
    (h, Δt) = (0.02, 0.1), (0.01, 0.05), (0.005, 0.025), (0.0025, 0.0125): so it must fall
    over the last two refinements and end below 0.5 %."""
    exact = np.sqrt(harmonic(0.17, 0.62) / harmonic(0.019, 0.24))
    errors = []
    for n, dt in ((300, 0.05), (600, 0.025), (1200, 0.0125)):
        errors.append(planar_cv(n, dt, [1.0, 0.0]) / planar_cv(n, dt, [0.0, 1.0]) / exact - 1)
    print(f"CV ratio errors {errors}")
    assert abs(errors[2]) < abs(errors[1]) < abs(errors[0])
    assert abs(errors[2]) < 5e-3


BAD = {
    "a conductance, not a conductivity": ('sigma_l = "0.17 S"\nsigma_t = "0.02 S/m"',
                                          "tissue.sigma_l: not a conductivity"),
    "no unit": ('sigma_l = 0.17\nsigma_t = "0.02 S/m"', "tissue.sigma_l: give a value with its unit"),
    "unknown unit": ('sigma_l = "0.17 S/m"\nsigma_t = "0.02 foo/m"', "tissue.sigma_t: cannot read"),
    "chi in cm": ('sigma_l = "0.17 S/m"\nsigma_t = "0.02 S/m"\nchi = "1400 cm"',
                  "tissue.chi: not a surface-to-volume ratio"),
    "half a pair": ('sigma_il = "0.17 S/m"\nsigma_el = "0.62 S/m"', "the pairs need all of"),
    "both kinds": ('sigma_l = "0.17 S/m"\nsigma_t = "0.02 S/m"\nsigma_il = "0.17 S/m"', "not both"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_a_bad_quantity_is_one_line_naming_the_field(tmp_path, case):
    assert_run_rejects(tmp_path, "tissue", *BAD[case])
