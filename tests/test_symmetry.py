"""A centred point stimulus on a mesh with the square's symmetries gives a symmetric map."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from mefx.analysis.activation import ActivationTimes
from mefx.coupling import ElectroSetup, Simulation
from mefx.geometry import Slab
from mefx.monodomain import LinearSolver
from mefx.stimulus import Disc, Stimulus

L = 3.1


def activation_map(diagonal, n=40):
    slab = Slab.square(L, n, diagonal)
    setup = ElectroSetup(geometry=slab, stimuli=(Stimulus(Disc(L / 2, L / 2, 0.25)),),
                         solver=LinearSolver("cg", 1e-13))
    sim = Simulation(setup)
    act = ActivationTimes()
    sim.run(45.0, [act])
    g = sim.gatherer
    return g.coords, act.map


def mirror_error(coords, times, transform):
    tree = cKDTree(coords)
    dist, idx = tree.query(transform(coords))
    assert dist.max() < 1e-9, "the transformed nodes are not nodes"
    assert not np.isnan(times).any(), "run too short: not everything activated"
    return np.max(np.abs(times - times[idx]))


REFLECTIONS = {
    "x -> L - x": lambda c: np.c_[L - c[:, 0], c[:, 1]],
    "y -> L - y": lambda c: np.c_[c[:, 0], L - c[:, 1]],
    "x <-> y": lambda c: c[:, ::-1].copy(),
    "point": lambda c: L - c,
}


@pytest.fixture(scope="module")
def crossed():
    return activation_map("crossed")


@pytest.fixture(scope="module")
def right():
    return activation_map("right")


@pytest.mark.parametrize("name", list(REFLECTIONS))
def test_crossed_mesh_map_is_symmetric_to_round_off(crossed, name):
    err = mirror_error(*crossed, REFLECTIONS[name])
    print(f"crossed mesh, {name}: max |Δt_act| = {err:.2e} ms")
    assert err < 1e-8


def test_right_diagonal_mesh_has_only_the_point_symmetry(right):
    """dolfinx's default diagonal maps onto itself only under (x, y) → (L−x, L−y); the
    x → L−x asymmetry is discretisation error: the diagonals (1, 1) and (1, −1) are
    resolved differently. Being discretisation error it must vanish with h: measured
    max |Δt_act| 5.01, 2.72, 1.02 ms (of ~40 ms) at n = 40, 80, 160 (orders 0.9, 1.4,
    rising towards the scheme's 2). So: it falls at every refinement, the last one at
    better than first order, and stays far above round-off (the point symmetry)."""
    point = mirror_error(*right, REFLECTIONS["point"])
    axis = [mirror_error(*right, REFLECTIONS["x -> L - x"])]
    for n in (80, 160):
        coords, times = activation_map("right", n)
        assert mirror_error(coords, times, REFLECTIONS["point"]) < 1e-8
        axis.append(mirror_error(coords, times, REFLECTIONS["x -> L - x"]))
    print(f"right mesh: point reflection {point:.2e} ms, x -> L-x {axis} ms at n = 40, 80, 160")
    assert point < 1e-8
    assert axis[1] < axis[0] and axis[2] < 0.5 * axis[1]
    assert axis[2] > 1e6 * point
