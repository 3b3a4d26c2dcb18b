"""Spiral tips (SPEC §8) against fields whose tips are known exactly, and a real
Fenton–Karma spiral.

Synthetic fields are u = 1/2 + 1/2 tanh(Re W / s): with ∂u/∂t from W's time dependence
the tips (u = 1/2, ∂u/∂t = 0) are the zeros of W, or for a front rotating rigidly about
x0 the point of the front nearest x0. None lies on a node, and tanh makes the fields
nonlinear inside every triangle, so the P1 answer is not exact by construction.
"""

from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

import dolfinx

from mefx.analysis.tips import (SpiralTips, TipTracker, find_tips, locate_tips, read_tips_csv,
                                rotation_period)
from mefx.analysis.window import SpiralCriterion
from mefx.geometry import Slab
from mefx.io import figures
from mefx.io.gather import P1Gatherer

SLAB = Slab.square(4.0, 32)          # h = 0.125 cm
H = SLAB.h
S = 0.3                              # tanh width, cm


def mesh_arrays(slab=SLAB, comm=MPI.COMM_SELF):
    V = dolfinx.fem.functionspace(slab.create_mesh(comm), ("Lagrange", 1))
    g = P1Gatherer(V)
    return g.coords, g.cells


def complex_field(W):
    """u and the exact ∂u/∂t of u = 1/2 + 1/2 tanh(Re W / s), given W and ∂W/∂t."""
    w, dw = W
    a = np.real(w) / S
    return 0.5 + 0.5 * np.tanh(a), 0.5 * np.real(dw) / S / np.cosh(a) ** 2


def archimedean(X, c, omega, t, k=2.0):
    """W = (z − c) exp(−i(ωt + k|z − c|)): one arm twisted by k rad/cm, tip at c."""
    z = X[:, 0] + 1j * X[:, 1] - complex(*c)
    w = z * np.exp(-1j * (omega * t + k * np.abs(z)))
    return w, -1j * omega * w


def rotating_front(X, t, x0, r0, omega):
    """A straight front at distance r0 from x0, its normal turning at ω about x0."""
    e = np.array([np.cos(omega * t), np.sin(omega * t)])
    return 0.5 + 0.5 * np.tanh(((X - x0) @ e - r0) / S)


C = (2.0 + 0.37 * H, 2.0 - 0.61 * H)


@pytest.mark.parametrize("omega", [2 * np.pi / 180, -2 * np.pi / 180])
def test_one_archimedean_spiral_gives_one_tip_at_its_centre(omega):
    X, cells = mesh_arrays()
    errors = []
    for t in np.linspace(0.0, 180.0, 13):
        u, dudt = complex_field(archimedean(X, C, omega, t))
        tips = locate_tips(X, cells, u - 0.5, dudt)
        assert len(tips) == 1
        assert tips.charge[0] == np.sign(omega)
        errors.append(np.linalg.norm(tips.reference[0] - C))
    print(f"tip error max {max(errors):.2e} cm = {max(errors) / H:.4f} h")
    assert max(errors) < H / 10


def test_two_tips_of_opposite_charge():
    X, cells = mesh_arrays()
    c1, c2 = np.array([1.23, 1.71]), np.array([2.87, 2.46])
    z = X[:, 0] + 1j * X[:, 1]
    for t in (0.0, 37.0, 81.0):
        w = (z - complex(*c1)) * np.conj(z - complex(*c2)) * np.exp(-1j * 0.03 * t) / 1.5
        u, dudt = complex_field((w, -0.03j * w))
        tips = locate_tips(X, cells, u - 0.5, dudt)
        assert len(tips) == 2
        order = np.argsort(tips.reference[:, 0])
        err = np.linalg.norm(tips.reference[order] - [c1, c2], axis=1)
        assert np.all(err < H / 10), err
        assert list(tips.charge[order]) == [1, -1]


def test_a_tip_on_a_vertex_or_an_edge_is_found_once():
    X, cells = mesh_arrays()
    for c in (X[cells[100, 0]], 0.5 * (X[cells[100, 0]] + X[cells[100, 1]])):
        f, g = X[:, 0] - c[0], X[:, 1] - c[1]
        tips = find_tips(X, cells, f, g)
        assert tips.shape == (1, 2)
        assert np.allclose(tips[0], c, atol=1e-12)


def test_clustering_keeps_the_net_charge():
    X, cells = mesh_arrays()
    tips = locate_tips(X, cells, X[:, 0] - 2.03, X[:, 1] - 1.98)
    assert len(tips) == 1
    fake = tips._take(np.array([0, 0, 0]), np.array([1, -1, 1]))
    fake = type(fake)(fake.triangles, fake.weights, fake.reference + [[0, 0], [0.1, 0], [0.22, 0]],
                      fake.charge, fake.angle)
    one = fake.clustered(0.15)
    assert len(one) == 1 and one.charge[0] == 1
    assert np.allclose(one.reference[0], fake.reference[0])   # + member nearest the centroid
    pair = fake._take(np.array([0, 1]))
    assert len(pair.clustered(0.15)) == 0
    assert len(pair.clustered(0.05)) == 2


class FieldSim:
    """Just enough of :class:`mefx.coupling.Simulation` for an observer: u(X, t) is
    prescribed at the nodes instead of solved for."""

    def __init__(self, field, dt, slab=SLAB, comm=MPI.COMM_WORLD):
        self.comm, self.dt, self.field = comm, dt, field
        self.V = dolfinx.fem.functionspace(slab.create_mesh(comm), ("Lagrange", 1))
        self.coords = self.V.tabulate_dof_coordinates()[:, :2]
        self.u = dolfinx.fem.Function(self.V)
        self.gatherer = P1Gatherer(self.V)
        self.n, self.t = 0, 0.0
        self.u.x.array[:] = field(self.coords, 0.0)

    def run(self, t_end, observers):
        for obs in observers:
            obs.start(self)
        while self.n < round(t_end / self.dt):
            self.n += 1
            self.t = self.n * self.dt
            self.u.x.array[:] = self.field(self.coords, self.t)
            for obs in observers:
                obs.after_step(self)
        out = {}
        for obs in observers:
            out.update(obs.finish(self))
        return out


X0, R0, OMEGA, DT = np.array([2.0 + 0.29 * H, 2.0 + 0.44 * H]), 0.61, 2 * np.pi / 150.0, 0.5


def front_tip(t, dt=DT):
    """With ∂u/∂t = (u^n − u^{n−1})/Δt the tip is where the fronts at t and t − Δt cross:
    at angle ω(t − Δt/2), distance r0 / cos(ωΔt/2) from x0."""
    a = OMEGA * (t - 0.5 * dt)
    return X0 + R0 / np.cos(0.5 * OMEGA * dt) * np.array([np.cos(a), np.sin(a)])


AFFINE = np.array([[0.03, -0.01], [0.02, -0.015]]), np.array([0.004, -0.002])


def test_observer_follows_a_rotating_front_as_one_tip(tmp_path):
    """1.6 rotations, sampled every 2 steps: one id throughout, positions within h/10
    of the exact ones, period 2π/ω = 150 ms from the turning of ∇u to 0.1 % and from
    the orbit about the centroid to 3 % (1.6 turns put the centroid off the centre:
    148.2 ms), counter-clockwise."""
    sim = FieldSim(lambda X, t: rotating_front(X, t, X0, R0, OMEGA), DT)
    A, b = AFFINE
    obs = SpiralTips(every=2, t_from=10.0, displacement=lambda s: s.coords @ A.T + b)
    out = sim.run(250.0, [obs])["spiral_tips"]
    assert out["tips_max"] == 1 and out["fraction_with_tips"] == 1.0
    assert out["samples"] == len(out["series"]["t_ms"]) == 241
    assert out["trajectories"] == 1
    (tr,) = obs.trajectories
    err = np.linalg.norm(tr.X - np.array([front_tip(t) for t in tr.t]), axis=1)
    print(f"rotating front: tip error max {err.max():.2e} cm = {err.max() / H:.3f} h")
    assert err.max() < H / 10
    assert np.allclose(tr.x, tr.X + tr.X @ A.T + b, atol=1e-12)
    for method, rel in (("orientation", 0.001), ("orbit", 0.03)):
        rot = tr.rotation(method)
        print(method, rot)
        assert rot.period_ms == pytest.approx(2 * np.pi / OMEGA, rel=rel)
        assert rot.direction == 1 and rot.turns > 1.5
    assert tr.charge == 1

    obs.write_csv(tmp_path / "tips.csv")
    head = (tmp_path / "tips.csv").read_text().splitlines()[0]
    assert head == "t_ms,x,y,X,Y,tip_id"
    (back,) = read_tips_csv(tmp_path / "tips.csv")
    assert np.allclose(back.t, tr.t) and np.allclose(back.X, tr.X) and np.allclose(back.x, tr.x)
    figures.tip_trajectories(obs.trajectories, tmp_path / "tips.png", (SLAB.lx, SLAB.ly))
    assert (tmp_path / "tips.png").stat().st_size > 1000


def test_tracker_ids_new_tips_and_gaps():
    tr = TipTracker(max_jump=0.3, max_gap=1)
    assert list(tr.add(0.0, [[1.0, 1.0], [3.0, 3.0]], charge=[1, -1])) == [0, 1]
    assert list(tr.add(1.0, [[3.1, 3.0], [1.1, 1.0]], charge=[-1, 1])) == [1, 0]
    assert list(tr.add(2.0, [[1.2, 1.0], [2.0, 2.0]], charge=[1, 1])) == [0, 2]   # 1 missed once
    assert list(tr.add(3.0, [[1.3, 1.0], [3.2, 3.0]], charge=[1, -1])) == [0, 1]  # back after gap
    assert list(tr.add(4.0, [[1.4, 1.0], [1.45, 1.0]], charge=[-1, 1])) == [3, 0]  # charge decides
    assert list(tr.add(5.0, [[2.0, 1.0]], charge=[1])) == [4]                       # too far: new
    lengths = [len(t.t) for t in tr.trajectories]
    assert lengths == [5, 3, 1, 1, 1]


def test_rotation_period_of_a_sampled_angle():
    t = np.arange(0.0, 500.0, 1.0)
    rot = rotation_period(t, np.angle(np.exp(-1j * 2 * np.pi * t / 123.0)))
    assert rot.period_ms == pytest.approx(123.0, rel=1e-9) and rot.direction == -1
    assert rot.turns == pytest.approx(499 / 123.0, rel=1e-9)


MPI_SCRIPT = """
import sys, json
sys.path.insert(0, {tests!r})
import numpy as np
from mpi4py import MPI
from test_tips import FieldSim, rotating_front, X0, R0, OMEGA, DT, AFFINE
from mefx.analysis.tips import SpiralTips
A, b = AFFINE
sim = FieldSim(lambda X, t: rotating_front(X, t, X0, R0, OMEGA), DT)
obs = SpiralTips(every=4, displacement=lambda s: s.coords @ A.T + b)
out = sim.run(60.0, [obs])
if MPI.COMM_WORLD.rank == 0:
    (tr,) = obs.trajectories
    out["X"] = tr.X.tolist(); out["x"] = tr.x.tolist(); out["t"] = tr.t.tolist()
with open(f"{{sys.argv[1]}}.{{MPI.COMM_WORLD.rank}}.json", "w") as fh:
    json.dump(out, fh)
"""


@pytest.mark.mpi
def test_two_ranks_find_the_same_tips(tmp_path):
    from conftest import json_from_ranks

    res = {}
    for ranks, outs in json_from_ranks(tmp_path, MPI_SCRIPT.format(tests=str(Path(__file__).parent)),
                                       "tips_mpi").items():
        summaries = [{k: v for k, v in o.items() if k not in ("X", "x", "t")} for o in outs]
        assert all(s == summaries[0] for s in summaries)   # same dict on every rank
        res[ranks] = outs[0]
    assert res[1]["spiral_tips"]["series"] == res[2]["spiral_tips"]["series"]
    assert np.allclose(res[1]["X"], res[2]["X"], atol=1e-12)
    assert np.allclose(res[1]["x"], res[2]["x"], atol=1e-12)
    assert np.allclose(res[1]["X"], [front_tip(t) for t in res[1]["t"]], atol=H / 10)


def fk_spiral_run(t_end):
    from mefx.analysis.apd import ProbeTrace
    from mefx.coupling import ElectroSetup, Simulation
    from mefx.stimulus import Stimulus, quadrant, strip

    slab = Slab.square(12.4, 80)
    stim = (Stimulus(strip("left", 3 * slab.h, slab.lx, slab.ly), 0.0),
            Stimulus(quadrant("lower-left", slab.lx, slab.ly), FK_TS2))
    sim = Simulation(ElectroSetup(geometry=slab, dt=0.1, stimuli=stim))
    obs = SpiralTips(every=10, t_from=FK_TS2)
    probes = [ProbeTrace(p, 0.5) for p in [(1.0, 1.0), (11.4, 11.4), (1.0, 11.4), (11.4, 1.0)]]
    summary = sim.run(t_end, [obs, *probes])
    return slab, summary, obs, probes


FK_TS2 = 320.0


@pytest.fixture(scope="module")
def fk_spiral():
    return fk_spiral_run(1100.0)


def test_fenton_karma_spiral_keeps_one_tip_inside_the_slab(fk_spiral):
    """12.4 cm slab, 80² (h = 0.155 cm), Δt 0.1 ms, consistent mass, S1 left strip at
    0 ms, S2 the lower-left quadrant at 320 ms (both amplitude 2, 2 ms).

    Observed: the tip forms at 329 ms at the S2 quadrant's corner (6.4, 6.7) and is one
    track to 1100 ms, exactly one tip in every sample from 380 ms on, its path inside
    [4.64, 7.82] × [2.29, 6.69] cm (meander ~3 cm); rotation (turning of ∇u at the tip)
    clockwise — S2's wave climbs out of the quadrant and turns right over the S2-
    stimulated refractory block — with period 211 ms from 500 ms on (213 from 400, 208
    from 600). Mean activation interval from 500 ms on at the four corner probes 215.5,
    244.0, 203.7, 223.1 ms (single intervals 198–245: Doppler of a meandering source),
    their mean 221.6 ms. The run takes ~8 s (one core).
    """
    slab, summary, obs, probes = fk_spiral
    ser = summary["spiral_tips"]["series"]
    t, n = np.array(ser["t_ms"]), np.array(ser["tips"])
    late = t >= FK_TS2 + 60.0
    assert np.all(n[late] == 1)
    (tr,) = [tr for tr in obs.trajectories if tr.t[-1] >= 1100.0]
    assert tr.t[0] <= FK_TS2 + 60.0 and tr.charge == -1
    margin = 1.0
    assert tr.X.min() > margin and tr.X.max() < slab.lx - margin
    assert np.ptp(tr.X, axis=0).max() > 1.0          # it does meander, it is not pinned
    m = tr.t >= 500.0
    rot = rotation_period(tr.t[m], tr.angle[m])
    from mefx.analysis.apd import crossings
    cycles = []
    for p in probes:
        ups, _ = crossings(np.array(p.t), np.array(p.u), 0.5)
        ups = ups[ups >= 500.0]
        cycles.append((ups[-1] - ups[0]) / (len(ups) - 1))
    print(f"FK spiral: period {rot.period_ms:.1f} ms ({rot.turns:.2f} turns), "
          f"probe cycle lengths {np.round(cycles, 1)}, bbox {tr.summary()['bbox_reference_cm']}")
    assert rot.direction == -1
    assert 195.0 < rot.period_ms < 230.0
    assert abs(np.mean(cycles) - rot.period_ms) < 0.1 * rot.period_ms


def test_spiral_criterion_on_the_fenton_karma_run(fk_spiral):
    _, summary, _, _ = fk_spiral
    assert SpiralCriterion()(summary, FK_TS2)
    assert SpiralCriterion.survival(delay_ms=700.0)(summary, FK_TS2)
    late = SpiralCriterion.survival()            # 1 s after S2 is past the end of this run
    verdict = late.verdict(summary, FK_TS2)
    assert not verdict.spiral and "ended" in verdict.reason
