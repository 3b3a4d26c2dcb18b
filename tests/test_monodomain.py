"""The diffusion operator against closed forms: a Neumann cosine mode and conservation."""

import numpy as np
import pytest
import ufl

import dolfinx
from mefx.geometry import Slab
from mefx.monodomain import LinearSolver, Monodomain


def decay_error(n, d, mass, solver="cg", steps=50, dt=0.01, preconditioner="jacobi"):
    """Max nodal error of backward Euler on cos(πx)cos(πy) against the exact-in-space
    backward-Euler amplitude (1 + Δt λ)^-n; only the spatial error remains."""
    mesh = Slab(1.0, 1.0, n, n, "crossed").create_mesh()
    V = dolfinx.fem.functionspace(mesh, ("Lagrange", 1))
    x = V.tabulate_dof_coordinates()
    mode = np.cos(np.pi * x[:, 0]) * np.cos(np.pi * x[:, 1])
    ep = Monodomain(V, d, dt, mass, LinearSolver(solver, 1e-13, preconditioner=preconditioner))
    u, rhs = dolfinx.fem.Function(V), dolfinx.fem.Function(V)
    u.x.array[:] = mode
    for _ in range(steps):
        rhs.x.array[:] = u.x.array
        ep.solve(rhs, u)
    lam = np.pi ** 2 * (d[0][0] + d[1][1])
    return np.max(np.abs(u.x.array - mode * (1 + dt * lam) ** -steps))


@pytest.mark.parametrize("mass", ["consistent", "lumped"])
def test_cosine_mode_converges_second_order(mass):
    d = [[0.2, 0.0], [0.0, 0.05]]  # anisotropic: the decay rate sees d11 + d22
    errors = [decay_error(n, d, mass) for n in (8, 16, 32)]
    rates = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    print(f"{mass}: errors {errors}, observed orders {rates}")
    assert np.all(rates > 1.8) and np.all(rates < 2.3)


@pytest.mark.parametrize("preconditioner", ["jacobi", "icc"])
def test_direct_and_iterative_agree(preconditioner):
    d = [[0.1, 0.0], [0.0, 0.1]]
    assert decay_error(8, d, "consistent", "lu") == pytest.approx(
        decay_error(8, d, "consistent", "cg", preconditioner=preconditioner), rel=1e-9)


def test_varying_tensor_conserves_charge_and_rebuild_is_used():
    """Zero flux: 1ᵀM u is invariant for any D(X) (K 1 = 0), here an SPD UFL tensor of X."""
    mesh = Slab(2.0, 1.0, 20, 10).create_mesh()
    V = dolfinx.fem.functionspace(mesh, ("Lagrange", 1))
    X = ufl.SpatialCoordinate(mesh)
    scale = dolfinx.fem.Constant(mesh, 1.0)
    D = scale * 1e-2 * ufl.as_matrix([[1 + X[0], 0.3 * X[1]], [0.3 * X[1], 1 + X[1]]])
    ep = Monodomain(V, D, 0.5, solver=LinearSolver("cg", 1e-14))
    rng = np.random.default_rng(1)
    u, rhs = dolfinx.fem.Function(V), dolfinx.fem.Function(V)
    u.x.array[:] = rng.uniform(size=u.x.array.size)
    ones = dolfinx.fem.Function(V)
    ones.x.array[:] = 1.0

    def charge():
        return ones.x.petsc_vec.dot(_mult(ep.M, u))

    q0 = charge()
    for _ in range(10):
        rhs.x.array[:] = u.x.array
        ep.solve(rhs, u)
    assert charge() == pytest.approx(q0, rel=1e-11)
    before = u.x.array.copy()
    rhs.x.array[:] = u.x.array
    ep.solve(rhs, u)
    slow_change = np.abs(u.x.array - before).max()
    scale.value = 100.0  # D now 100× larger: the solve must see it only after rebuild()
    ep.rebuild()
    before = u.x.array.copy()
    rhs.x.array[:] = u.x.array
    ep.solve(rhs, u)
    assert np.abs(u.x.array - before).max() > 5 * slow_change
    assert charge() == pytest.approx(q0, rel=1e-11)


def _mult(M, f):
    y = M.createVecLeft()
    M.mult(f.x.petsc_vec, y)
    return y


@pytest.mark.parametrize("kind", ["cg", "lu"])
def test_operator_written_in_place_equals_an_assembled_one(kind):
    """The load-path scheme writes interpolated operator values straight into the solver's
    matrix: the solve must be the one of a freshly assembled operator with that D (with LU
    a stale factorisation would give another answer)."""
    mesh = Slab.square(1.0, 12).create_mesh()
    V = dolfinx.fem.functionspace(mesh, ("Lagrange", 1))
    Da, Db = np.array([[1e-3, 2e-4], [2e-4, 3e-3]]), np.array([[4e-3, -1e-4], [-1e-4, 1e-3]])
    mid = 0.3 * Da + 0.7 * Db
    a, b = Monodomain(V, Da, 0.1), Monodomain(V, Db, 0.1)
    fresh = Monodomain(V, mid, 0.1, solver=LinearSolver(rtol=1e-13))
    mixed = Monodomain(V, Da, 0.1, solver=LinearSolver(kind, rtol=1e-13))
    mixed.solve(_bump(V), dolfinx.fem.Function(V))          # so its preconditioner is set up
    mixed.set_operator_values(0.3 * a.operator_values() + 0.7 * b.operator_values())
    u1, u2 = dolfinx.fem.Function(V), dolfinx.fem.Function(V)
    fresh.solve(_bump(V), u1)
    mixed.solve(_bump(V), u2)
    np.testing.assert_allclose(u2.x.array, u1.x.array, atol=1e-12)
    view = mixed.operator_view()                            # in place, then notify
    view *= 0.0
    view += b.operator_values()
    mixed.operator_changed()
    ub, ub_ref = dolfinx.fem.Function(V), dolfinx.fem.Function(V)
    mixed.solve(_bump(V), ub)
    Monodomain(V, Db, 0.1, solver=LinearSolver(rtol=1e-13)).solve(_bump(V), ub_ref)
    np.testing.assert_allclose(ub.x.array, ub_ref.x.array, atol=1e-12)


def _bump(V):
    f = dolfinx.fem.Function(V)
    f.interpolate(lambda x: np.exp(-20 * ((x[0] - 0.4) ** 2 + (x[1] - 0.6) ** 2)))
    return f




def test_the_cg_start_extrapolates_the_last_corrections():
    """CG starts from rhs + the correction u − rhs extrapolated from the last steps: none,
    constant, linear, then quadratic, so corrections quadratic in the step number are
    predicted exactly from the fourth step on; a new Δt forgets them."""
    mesh = Slab(1.0, 1.0, 4, 4, "crossed").create_mesh()
    V = dolfinx.fem.functionspace(mesh, ("Lagrange", 1))
    ep = Monodomain(V, [[0.1, 0.0], [0.0, 0.1]], 0.05)
    rng = np.random.default_rng(3)
    a, b, c = (rng.normal(size=len(V.tabulate_dof_coordinates())) for _ in range(3))
    seq = [a + b * k + c * k ** 2 for k in range(6)]
    expected = [np.zeros_like(a), seq[0], 2 * seq[1] - seq[0], seq[3], seq[4], seq[5]]
    base, start = rng.normal(size=len(a)), np.empty_like(a)
    for k in range(6):
        np.testing.assert_allclose(ep._predicted_correction(), expected[k], rtol=1e-12, atol=1e-12)
        ep.start(base, start)             # the fused start: numpy's arithmetic bit for bit
        assert np.array_equal(start, base + ep._predicted_correction())
        ep._remember(seq[k])
    ep.rebuild(dt=0.1)
    assert not ep._predicted_correction().any()


MPI_SCRIPT = """
import sys, json
import numpy as np
import mefx
import dolfinx
from mpi4py import MPI
from mefx.geometry import Slab
from mefx.monodomain import LinearSolver, Monodomain
mesh = Slab.square(1.0, 12).create_mesh(MPI.COMM_WORLD)
V = dolfinx.fem.functionspace(mesh, ("Lagrange", 1))
Da, Db = np.array([[1e-3, 2e-4], [2e-4, 3e-3]]), np.array([[4e-3, -1e-4], [-1e-4, 1e-3]])
a, b = Monodomain(V, Da, 0.1), Monodomain(V, Db, 0.1)
bump = dolfinx.fem.Function(V)
bump.interpolate(lambda x: np.exp(-10 * ((x[0] - 0.3) ** 2 + (x[1] - 0.6) ** 2)))
fresh = dolfinx.fem.Function(V)
Monodomain(V, 0.3 * Da + 0.7 * Db, 0.1, solver=LinearSolver(rtol=1e-13)).solve(bump, fresh)
out = {{"fresh": fresh.x.array[:V.dofmap.index_map.size_local].tolist()}}
for kind, pc in (("cg", "jacobi"), ("cg", "icc"), ("lu", "jacobi")):
    mixed = Monodomain(V, Da, 0.1, solver=LinearSolver(kind, rtol=1e-13, preconditioner=pc))
    mixed.solve(bump, dolfinx.fem.Function(V))
    view = mixed.operator_view()
    np.multiply(b.operator_values() - a.operator_values(), 0.7, out=view)
    view += a.operator_values()
    mixed.operator_changed()
    u = dolfinx.fem.Function(V)
    mixed.solve(bump, u)
    out[kind + "-" + pc] = u.x.array[:V.dofmap.index_map.size_local].tolist()
out["x"] = V.tabulate_dof_coordinates()[:V.dofmap.index_map.size_local, :2].tolist()
with open(f"{{sys.argv[1]}}.{{MPI.COMM_WORLD.rank}}.json", "w") as fh:
    json.dump(out, fh)
"""


@pytest.mark.mpi
def test_operator_written_in_place_on_two_ranks():
    """In parallel the operator's values are one buffer over the on- and off-process
    blocks: an operator interpolated there solves as on one rank, with CG (Jacobi, block
    Jacobi ICC) and with MUMPS, whose factorisation must be refreshed."""
    import tempfile
    from pathlib import Path

    from scipy.spatial import cKDTree

    from conftest import json_from_ranks

    with tempfile.TemporaryDirectory() as tmp:
        runs = json_from_ranks(Path(tmp), MPI_SCRIPT.format(), "in_place")
    one = runs[1][0]
    two = {k: np.concatenate([np.asarray(r[k]) for r in runs[2]]) for k in one}
    dist, idx = cKDTree(two["x"]).query(np.asarray(one["x"]))
    assert dist.max() < 1e-12
    fresh = np.asarray(one["fresh"])
    assert np.abs(fresh - two["fresh"][idx]).max() < 1e-10
    for key in ("cg-jacobi", "cg-icc", "lu-jacobi"):
        diff = np.abs(fresh - two[key][idx]).max()
        print(f"{key}: max |assembled on 1 rank - written in place on 2| = {diff:.1e}")
        assert diff < 1e-10, key
        assert np.abs(fresh - np.asarray(one[key])).max() < 1e-10, key
