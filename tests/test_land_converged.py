"""What the Land 2015 benchmark rests on: fibres that are unit where the stress is evaluated,
a follower pressure on a curved, second-order surface against a closed form, and the
benchmark's numbers pinned at a coarse mesh."""

import numpy as np
import pytest
import ufl
from mpi4py import MPI
from scipy import integrate, optimize

import dolfinx

from mefx.experiments import land
from mefx.geometry.domain import Domain
from mefx.geometry.fibres import EllipsoidFibres
from mefx.geometry.shapes import TruncatedEllipsoid
from mefx.solid import CardiacModel, Fixed, NeoHookean, Pressure, Solid, SolverPolicy


def test_problem_3s_fibres_are_unit_at_the_solids_quadrature_points():
    """Before: the rule lived on the P2 nodes and was interpolated, so across the wall (the
    angle turning 180° over two cells) |f0|² averaged 0.86 at h = 3 mm, weakening T_a and
    b_f by a mesh-dependent amount: problem 3 jumped from −18 to −12 mm with refinement."""
    mesh = TruncatedEllipsoid(h=4.0, order=2).domain(MPI.COMM_WORLD).mesh
    dx = ufl.dx(domain=mesh, metadata={"quadrature_degree": land.QUADRATURE_DEGREE})

    def deviation(f):
        one = dolfinx.fem.assemble_scalar(dolfinx.fem.form(1.0 * dx))
        dev = dolfinx.fem.assemble_scalar(dolfinx.fem.form((ufl.inner(f, f) - 1) ** 2 * dx))
        return np.sqrt(mesh.comm.allreduce(dev) / mesh.comm.allreduce(one))

    quadrature = EllipsoidFibres().at_quadrature(mesh, land.QUADRATURE_DEGREE)[0]
    assert deviation(quadrature) < 1e-12
    nodal = EllipsoidFibres().build(dolfinx.fem.functionspace(mesh, ("Lagrange", 2)))[0]
    assert deviation(nodal) > 0.05                    # what the benchmark ran on before
    solid, _ = land.ellipsoid("problem3", 4.0, MPI.COMM_WORLD)
    assert solid.fibres[0] is not None and solid.fibres[0].function_space.ufl_element().family_name \
        == "quadrature"
    solid.close()


def octant_shell(inner: float, outer: float, h: float, comm=MPI.COMM_WORLD) -> Domain:
    """The octant x, y, z ≥ 0 of a spherical shell, curved (second-order) cells; regions
    inner, outer (the spheres) and x0, y0, z0 (the symmetry planes)."""
    import gmsh
    from dolfinx.io.gmsh import model_to_mesh

    if comm.rank == 0:
        gmsh.initialize(interruptible=False)
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("shell")
        occ = gmsh.model.occ
        big = occ.addSphere(0, 0, 0, outer)
        small = occ.addSphere(0, 0, 0, inner)
        shell, _ = occ.cut([(3, big)], [(3, small)])
        box = occ.addBox(0, 0, 0, 2 * outer, 2 * outer, 2 * outer)
        shell, _ = occ.intersect(shell, [(3, box)])
        occ.synchronize()
        groups = {"inner": [], "outer": [], "x0": [], "y0": [], "z0": []}
        for _, tag in gmsh.model.getBoundary(shell, oriented=False):
            lo = np.array(gmsh.model.getBoundingBox(2, tag)[:3])
            hi = np.array(gmsh.model.getBoundingBox(2, tag)[3:])
            flat = np.flatnonzero(hi - lo < 1e-3 * outer)
            if len(flat):
                groups["xyz"[flat[0]] + "0"].append(tag)
            else:
                c = gmsh.model.occ.getCenterOfMass(2, tag)
                groups["inner" if np.linalg.norm(c) < 0.5 * (inner + outer) else "outer"].append(tag)
        gmsh.model.addPhysicalGroup(3, [t for _, t in shell], 1, name="wall")
        for k, (name, tags) in enumerate(groups.items(), start=1):
            gmsh.model.addPhysicalGroup(2, tags, k, name=name)
        gmsh.option.setNumber("Mesh.MeshSizeMax", h)
        gmsh.option.setNumber("Mesh.MeshSizeMin", 0.5 * h)
        gmsh.model.mesh.generate(3)
        gmsh.model.mesh.setOrder(2)
    try:
        data = model_to_mesh(gmsh.model, comm, 0, gdim=3)
    finally:
        if comm.rank == 0:
            gmsh.finalize()
    regions = {name: (g.dim, (int(g.tag),)) for name, g in data.physical_groups.items()}
    return Domain(data.mesh, "octant shell", {3: data.cell_tags, 2: data.facet_tags}, regions)


def inflated_radius(pressure: float, mu: float, A: float, B: float) -> float:
    """The deformed inner radius a of an incompressible neo-Hookean spherical shell (A, B)
    under internal pressure: radial equilibrium, P = 2μ ∫_a^b (λ² − λ⁻⁴) dr / r with
    λ = r/R, R³ = r³ − a³ + A³ (volume kept), b³ = B³ + a³ − A³."""
    def p_of(a):
        b = (B ** 3 + a ** 3 - A ** 3) ** (1 / 3)
        lam = lambda r: r / (r ** 3 - a ** 3 + A ** 3) ** (1 / 3)          # noqa: E731
        return 2 * mu * integrate.quad(lambda r: (lam(r) ** 2 - lam(r) ** -4) / r, a, b,
                                       epsabs=1e-14, epsrel=1e-13)[0]
    return optimize.brentq(lambda a: p_of(a) - pressure, A, 3 * A, xtol=1e-14)


@pytest.mark.long
def test_a_follower_pressure_inflates_a_curved_shell_to_the_closed_form():
    """Every earlier follower check was on a flat face. Here the load acts on a curved,
    second-order surface and follows it as it grows by ~15 %: the inner radius against the
    closed form of the incompressible neo-Hookean shell: the error of the inflation a − A
    falls from 0.2 % (h = 0.4 A, 4 100 dofs) to 0.02 % (h = 0.15 A, 14 600 dofs)."""
    A, B, mu, P = 1.0, 1.6, 1.0, 0.35
    exact = inflated_radius(P, mu, A, B)
    assert exact > 1.1 * A                                          # a large deformation
    errors = []
    for h in (0.4, 0.15):
        domain = octant_shell(A, B, h)
        solid = Solid(domain, CardiacModel(NeoHookean(mu), active=None),
                      [*(Fixed(f"{c}0", (k,)) for k, c in enumerate("xyz")), Pressure("inner", P)],
                      SolverPolicy(rtol=1e-9, atol=1e-10, reference_scale=False,
                                   jacobian="full", steps=6))
        solid.solve(1.0)
        points = np.array([[A, 0, 0], [0, A, 0], [0, 0, A], [A, A, A] / np.sqrt(3)])
        radii = np.linalg.norm(solid.deformed(points), axis=1)
        solid.close()
        errors.append(np.abs(radii - exact).max() / (exact - A))
    print("relative errors of the inflation", errors)
    assert errors[-1] < 1e-3 and errors[-1] < errors[0] / 3


@pytest.mark.long
def test_problem_2_at_h_3_is_within_1_percent_of_the_published_apex():
    """A pin of the benchmark itself (before, a test only asked that the apex moved):
    the consensus of the benchmark's codes is −26.61 / −28.28 mm (endo / epi apex). The
    gmsh mesh is one cell through the wall here: −26.615 / −28.088 with Ψ on C̄
    (``land.ENERGY``), −26.515 / −28.249 with Ψ(C)."""
    r = land.run_one("problem2", 3.0, MPI.COMM_WORLD)
    assert r["problem2.apex_endo_z_mm"] == pytest.approx(-26.61, rel=0.01)
    assert r["problem2.apex_epi_z_mm"] == pytest.approx(-28.28, rel=0.01)


@pytest.mark.long
def test_problem_3_at_h_4_is_within_1_percent_of_the_fine_meshes():
    """A pin of problem 3, recorded (``land.run_one("problem3", h)``, fibres at the
    quadrature points): endo / epi apex z = −11.568 / −15.512 (h 4), −11.629 / −15.449 (3),
    −11.593 / −15.444 (2.5), −11.593 / −15.403 (2), −11.612 / −15.445 mm (1.75). From h = 4
    to 1.75 the values stay within 0.5 % of each other (unstructured, non-nested meshes: not
    monotone at that level), so the coarse mesh is held to 1 % of the h = 1.75 value. (h =
    1.5 gives −11.977 / −15.561, a 3 % jump that problem 2 shows at the same mesh too: the
    first mesh two cells through the wall, :data:`land.WALL_RESOLVED`; every mesh above is
    one cell thick, so this pins the one-cell value, not a converged one.) The benchmark's
    codes: endo −11.6 to −13.8, epi −15.2 to −16.0."""
    r = land.run_one("problem3", 4.0, MPI.COMM_WORLD)
    assert r["problem3.apex_endo_z_mm"] == pytest.approx(-11.612, rel=0.01)
    assert r["problem3.apex_epi_z_mm"] == pytest.approx(-15.445, rel=0.01)


def test_a_trend_is_judged_only_on_meshes_two_cells_through_the_wall():
    """Why the apex jumped at h = 1.5 mm: not the apex (a mesh vertex; every colliding cell
    maps it back to 1e-13), the base (all its facets on z = 5, no exterior facet untagged)
    or the cells (det J > 0, min/max 0.65 in every curved cell), but the wall: gmsh makes
    the 3 mm wall one cell thick for h ≥ 2 and two from h = 1.5, so h 4 → 1.75 refined along
    the wall only and its flat series was no sign of convergence. Before, the report called
    that series' trend over every mesh; now the one-cell meshes are named and left out."""
    from mefx.geometry.shapes import TruncatedEllipsoid

    def spanning(h):
        shape = TruncatedEllipsoid(h=h, order=2)
        return shape.cells_spanning_wall(shape.domain(MPI.COMM_WORLD))

    assert spanning(3.0) > 0.9 and spanning(1.5) < land.WALL_RESOLVED
    thin = {"cells_spanning_wall": 0.99}
    runs = [{"problem": "problem3", "size": h, "size_label": f"h {h:g} mm", "dofs": d,
             "problem3.apex_endo_z_mm": z, **(thin if h > 1.5 else {"cells_spanning_wall": 0.0})}
            for h, d, z in ((3.0, 1, -11.63), (2.0, 2, -11.60), (1.75, 3, -11.61),
                            (1.5, 4, -11.98))]
    assert [land.resolves_wall(r) for r in runs] == [False, False, False, True]
    assert land._trend([r["problem3.apex_endo_z_mm"] for r in runs if land.resolves_wall(r)]) \
        == "1 mesh resolving the wall: no trend"


STRUCTURED_FINEST = {"problem3.apex_endo_z_mm": -12.336, "problem3.apex_epi_z_mm": -15.486}
"""Problem 3 on the finest structured mesh measured (``land.run_one("problem3", 6,
mesh="structured")``: 6 × 18 × 16 cells, 46 366 dofs, 2 ranks). The series over levels 2–6
(two to six cells through the wall): endo −11.828, −11.941, −12.109, −12.244, −12.336, epi
−15.619, −15.501, −15.497, −15.491, −15.486 mm, each monotone; the epicardium's two finest
0.03 % apart, the endocardium's 0.75 % (not yet converged: the singular apex point; 1.4 mm
from it the wall moves 0.004 mm from level 5 to 6)."""


@pytest.mark.long
def test_problem_3_on_the_coarse_structured_mesh_is_within_its_band_of_the_finest():
    """Level 2 (two cells through the wall, 5 826 dofs, ~40 s) against the finest measured:
    the band is level 2's distance to level 6 (endo 4.1 %, epi 0.86 %) plus level 6's own last
    step (0.75 %, 0.03 %), rounded up: 5 % and 1.5 %. It also holds the side the error lies
    on: the coarse endocardial apex is higher (less negative), the epicardial one lower.
    The nodal (interpolated) fibres put the apex near −18 mm: far outside."""
    r = land.run_one("problem3", 2, MPI.COMM_WORLD, mesh="structured")
    endo, epi = r["problem3.apex_endo_z_mm"], r["problem3.apex_epi_z_mm"]
    assert endo == pytest.approx(STRUCTURED_FINEST["problem3.apex_endo_z_mm"], rel=0.05)
    assert epi == pytest.approx(STRUCTURED_FINEST["problem3.apex_epi_z_mm"], rel=0.015)
    assert endo > STRUCTURED_FINEST["problem3.apex_endo_z_mm"]
    assert epi < STRUCTURED_FINEST["problem3.apex_epi_z_mm"]
    assert r["cells_spanning_wall"] == 0.0 and r["failed_steps"] == 0


def test_the_isochoric_reading_differs_from_the_full_one_by_a_pressure_at_unit_volume():
    """Problem 2 reads Guccione's Ψ on C̄ = J^(−2/3) C (``mefx.solid.Isochoric``) because
    Ψ(C) lets the Taylor–Hood wall collapse on the structured meshes. Whether that is the
    same continuum problem: at det F = 1, Ψ(C̄) = Ψ(C), and the two S = 2 ∂Ψ/∂C may differ
    only by a multiple of C⁻¹ (the multiplier p takes it up); and only the isochoric one
    is blind to a change of volume."""
    from mefx.solid import Guccione, Isochoric, pk2

    mesh = dolfinx.mesh.create_unit_cube(MPI.COMM_SELF, 1, 1, 1)
    rng = np.random.default_rng(3)
    A = np.eye(3) + 0.4 * rng.standard_normal((3, 3))
    material = Guccione(10.0, 1.0, 1.0, 1.0)

    def stresses(F):
        Fc = dolfinx.fem.Constant(mesh, F)
        pts = np.zeros((1, 3))
        cell = np.array([0], np.int32)
        full = dolfinx.fem.Expression(pk2(material, Fc, None), pts).eval(mesh, cell)
        iso = dolfinx.fem.Expression(pk2(Isochoric(material), Fc, None),
                                     pts).eval(mesh, cell)
        return full.reshape(3, 3), iso.reshape(3, 3)

    F = A / np.cbrt(np.linalg.det(A))                   # det F = 1, a large distortion
    full, iso = stresses(F)
    C = F.T @ F
    gap = (full - iso) @ C                              # a multiple of I when ∝ C⁻¹
    assert np.abs(gap - np.trace(gap) / 3 * np.eye(3)).max() < 1e-10 * np.abs(full).max()
    assert np.abs(np.trace(gap)) > 1e-3 * np.abs(full).max()      # not equal: p shifts
    # Ψ(C̄) does not see a change of volume: S(aF) = a⁻² S(F), where Ψ(C)'s does
    full_a, iso_a = stresses(1.1 * F)
    np.testing.assert_allclose(iso_a, iso / 1.21, atol=1e-12 * np.abs(iso).max())
    assert np.abs(full_a - full / 1.21).max() > 0.1 * np.abs(full).max()


PROBLEM2_FINEST = {"problem2.apex_endo_z_mm": -26.6196, "problem2.apex_epi_z_mm": -28.2823}
"""Problem 2 on the finest structured mesh measured (``land.run_one("problem2", 6,
mesh="structured")``: 6 × 18 × 16 cells, 46 366 dofs, Ψ on C̄, 2 ranks). The series over
levels 2–6: endo −26.6665, −26.6390, −26.6258, −26.6217, −26.6196 mm (monotone, steps
0.028, 0.013, 0.004, 0.002), epi −28.2819, −28.2815, −28.2808, −28.2818, −28.2823 (within
0.0015 mm: flat, not monotone at that level). Published (converged entries): about −26.61
/ −28.28."""


def test_problem_2_on_the_coarse_structured_mesh_is_within_its_band_of_the_finest():
    """Level 2 (two cells through the wall, 5 826 dofs, ~20 s) against the finest measured:
    the endocardial band is level 2's distance to the finest (0.18 %) plus the finest's own
    last step (0.008 %), rounded up to 0.3 %, and the coarse apex lies below the finest
    (the series rises monotonically); the epicardial series lies within 0.005 % from level
    2 on, its band ten times that, 0.05 %. Before, with Ψ(C), Newton stalled at 2.9 of the
    10 kPa on this mesh. Beside it the published apices, within the benchmark's 0.5 %."""
    r = land.run_one("problem2", 2, MPI.COMM_WORLD, mesh="structured")
    endo, epi = r["problem2.apex_endo_z_mm"], r["problem2.apex_epi_z_mm"]
    assert r["energy"] == "isochoric" and r["failed_steps"] == 0 and r["cells_spanning_wall"] == 0.0
    assert endo == pytest.approx(PROBLEM2_FINEST["problem2.apex_endo_z_mm"], rel=3e-3)
    assert epi == pytest.approx(PROBLEM2_FINEST["problem2.apex_epi_z_mm"], rel=5e-4)
    assert endo < PROBLEM2_FINEST["problem2.apex_endo_z_mm"]
    assert endo == pytest.approx(-26.61, rel=land.TOLERANCE["problem2.apex_endo_z_mm"])
    assert epi == pytest.approx(-28.28, rel=land.TOLERANCE["problem2.apex_epi_z_mm"])


@pytest.mark.long
def test_problem_2_read_on_the_full_c_stalls_on_the_structured_mesh():
    """Why problem 2 reads Ψ on C̄ (``land.ENERGY``): with Ψ(C) Newton finds no state past
    about 3 kPa on the same mesh; the continuation halves its step to the limit and stops
    (measured: 2.94 kPa, det F 0.45 at the endocardium 2.6 mm below the base). Three cuts
    bracket the stall to 1/8 of a load step, between 2.875 and 3 kPa (the benchmark's
    twelve find 2.9380; five 2.9375 in 31 s of solves, three 2.875 in 18 s, measured)."""
    from dataclasses import replace

    from mefx.solid import SolidDiverged

    solid, _ = land.ellipsoid("problem2", 2, MPI.COMM_WORLD, mesh="structured", energy="full")
    solid.policy = replace(solid.policy, max_cuts=3)
    with pytest.raises(SolidDiverged):
        solid.solve(1.0)
    assert 0.2 < solid.converged_load < 0.5
    solid.close()
