"""Electrophysiology on a 3D block of tetrahedra: symmetry, fibres, serial vs 2 ranks."""

import json
import sys

import numpy as np
import pytest
from scipy.spatial import cKDTree

from conftest import BIN, ROOT
from mefx.analysis.activation import ActivationTimes
from mefx.analysis.cv import planar_cv
from mefx.coupling import ElectroSetup, Simulation
from mefx.geometry import Block
from mefx.monodomain import LinearSolver
from mefx.stimulus import Box, Stimulus
from mefx.tissue import Tissue, harmonic


def activation(block, diffusion, region, t_end, dt=0.1, rtol=1e-13, stop_at=None):
    setup = ElectroSetup(geometry=block, diffusion=diffusion, dt=dt,
                         stimuli=(Stimulus(region, 0.0, 2.0, 2.0),), solver=LinearSolver("cg", rtol))
    with Simulation(setup) as sim:
        act = ActivationTimes()
        stop = None if stop_at is None else (lambda s: not np.isnan(act.times[stop_at(s)]).any())
        sim.run(t_end, [act], stop=stop)
        return sim.gatherer.coords, act.map


SYMMETRIES = {
    "point reflection": lambda c: 1.0 - c,
    "x <-> y": lambda c: c[:, [1, 0, 2]],
    "y <-> z": lambda c: c[:, [0, 2, 1]],
    "x -> y -> z -> x": lambda c: c[:, [2, 0, 1]],
}


@pytest.fixture(scope="module")
def cube():
    return activation(Block(1.0, 1.0, 1.0, 12, 12, 12), 1e-3,
                      Box(0.4, 0.6, 0.4, 0.6, 0.4, 0.6), 40.0)


@pytest.mark.parametrize("name", list(SYMMETRIES))
def test_a_centred_stimulus_in_a_cube_activates_symmetrically(cube, name):
    """dolfinx's box splits each cube into the six tetrahedra of the Kuhn triangulation,
    which every permutation of the axes and the point reflection map onto itself: a
    centred cube stimulus with isotropic D must give maps with those symmetries to
    round-off (the other reflections, x → 1 − x alone, are not symmetries of the mesh)."""
    coords, times = cube
    assert not np.isnan(times).any()
    dist, idx = cKDTree(coords).query(SYMMETRIES[name](coords))
    assert dist.max() < 1e-12
    err = np.abs(times - times[idx]).max()
    print(f"{name}: max |Δt_act| = {err:.2e} ms")
    assert err < 1e-8


def bar_cv(n: int, dt: float, fibre) -> float:
    """A planar wave along x in a 3 cm bar two cells thick each way."""
    h = 3.0 / n
    t = Tissue(1400.0, 1.0, harmonic(0.17, 0.62) / 100, harmonic(0.019, 0.24) / 100, fibre)
    coords, times = activation(Block(3.0, 2 * h, 2 * h, n, 2, 2), t.tensor().tolist(),
                               Box(0.0, 0.11, -1, 1, -1, 1), 400.0, dt, rtol=1e-10,
                               stop_at=lambda s: s.coords[:, 0] <= 2.0 + 1e-9)
    return planar_cv(coords[:, :2], times, 3.0, 2 * h).cv_m_per_s


def test_cv_along_and_across_the_fibres_in_3d_is_in_the_ratio_of_the_conductivities():
    """As in 2D (test_tissue): the ratio of along- to across-fibre CV converges to
    √(σ_l/σ_t) with h and Δt; here with the fibre along x, then along z. Measured ratio
    errors −1.70, −0.62, −0.16 % at (h, Δt) = (0.01, 0.05), (0.005, 0.025), (0.0025,
    0.0125) cm, ms; the two coarser levels are run here: the error falls below 1 %."""
    exact = np.sqrt(harmonic(0.17, 0.62) / harmonic(0.019, 0.24))
    errors = [bar_cv(n, dt, (1.0, 0.0, 0.0)) / bar_cv(n, dt, (0.0, 0.0, 1.0)) / exact - 1
              for n, dt in ((300, 0.05), (600, 0.025))]
    print(f"3D CV ratio errors {errors}")
    assert abs(errors[1]) < 0.5 * abs(errors[0])
    assert abs(errors[1]) < 1e-2


@pytest.mark.mpi
def test_niederer_block_activates_alike_on_one_and_two_ranks():
    import subprocess

    mpiexec = BIN / "mpiexec"
    if not mpiexec.exists():
        pytest.skip("no mpiexec beside the interpreter")
    out = {}
    for ranks in (1, 2):
        cmd = [sys.executable, "benchmarks/niederer.py", "--dx", "0.5", "--dt", "0.05",
               "--t-end", "60", "--json"]
        if ranks > 1:
            cmd = [str(mpiexec), "-n", "2", *cmd]
        r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr
        out[ranks] = json.loads(r.stdout.strip().splitlines()[-1])
    a, b = out[1]["activation_ms"], out[2]["activation_ms"]
    print(a, b)
    assert out[2]["ranks"] == 2 and out[1]["vertices"] == out[2]["vertices"] == 4305
    assert all(np.isfinite(v) for v in a.values())
    for name in a:
        assert abs(a[name] - b[name]) < 1e-8, name


def test_a_block_of_hexahedra_refuses_the_solid():
    """The MEF solid runs on triangles and tetrahedra (tests/test_mef3d.py); a block of
    hexahedra is refused with a message naming what it is."""
    from mefx.feedback import MechanicsSetup
    from mefx.loading import preset

    setup = ElectroSetup(geometry=Block(1.0, 1.0, 1.0, 2, 2, 2, cell="hexahedron"),
                         mechanics=MechanicsSetup(preset("cv-static")))
    with pytest.raises(ValueError, match="a Block of hexahedron takes no"):
        Simulation(setup)
