"""Scroll-wave filaments against fields whose filament is known in closed form.

The meshes are built here with numpy: a box of cubes, each split into the six tetrahedra
of the Kuhn triangulation (dolfinx's ``create_box`` split), with the interior nodes
optionally jittered so that no face is axis-aligned. For fields affine in X the P1 answer
is exact: a straight filament is found to round-off on any mesh; nonlinear fields give
O(h²). The observer runs on a dolfinx block through the real gatherer (on 1 and 2 ranks),
and on a real Fenton–Karma scroll against the 2D spiral tips.
"""

import csv
import itertools
import json

import numpy as np
import pytest

from mefx.analysis.filaments import (Filament, ScrollFilaments, cell_segments,
                                     find_filaments)


def box_mesh(lengths=(1.0, 1.0, 1.0), n=(8, 8, 8), jitter=0.0, seed=0):
    """Nodes (N, 3) and tetrahedra (6 nx ny nz, 4) of the box (0, lx) × (0, ly) × (0, lz);
    ``jitter`` moves each interior node by up to that fraction of the spacing each way."""
    nx, ny, nz = n
    axes = [np.linspace(0.0, L, k + 1) for L, k in zip(lengths, n)]
    X = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    node = lambda i, j, k: (i * (ny + 1) + j) * (nz + 1) + k   # noqa: E731 (ij meshgrid order)
    i, j, k = (a.reshape(-1) for a in np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz),
                                                  indexing="ij"))
    tets = []
    for perm in itertools.permutations(range(3)):
        steps = np.zeros((4, 3), dtype=int)
        for m, ax in enumerate(perm):
            steps[m + 1:, ax] += 1
        tets.append(np.stack([node(i + s[0], j + s[1], k + s[2]) for s in steps], axis=1))
    cells = np.concatenate(tets)
    vol0 = volumes(X, cells)
    if jitter:
        h = np.array(lengths) / np.array(n)
        inner = np.all((X > 1e-12) & (X < np.array(lengths) - 1e-12), axis=1)
        rng = np.random.default_rng(seed)
        X[inner] += jitter * h * rng.uniform(-1.0, 1.0, (inner.sum(), 3))
    vol = volumes(X, cells)
    assert np.all(np.sign(vol) == np.sign(vol0)) and np.abs(vol).min() > 0.1 * np.abs(vol0).min()
    return X, cells


def volumes(X, cells):
    p = X[cells]
    return np.linalg.det(p[:, 1:] - p[:, :1]) / 6.0


def distance_to_line(points, p0, d):
    d = np.asarray(d, float) / np.linalg.norm(d)
    r = points - p0
    return np.linalg.norm(r - np.outer(r @ d, d), axis=1)


def clip_line(p0, d, lengths):
    """The part [t0, t1] of p0 + t d inside the box (slab method)."""
    lo, hi = -np.inf, np.inf
    for a in range(3):
        t = np.sort([(0.0 - p0[a]) / d[a], (lengths[a] - p0[a]) / d[a]])
        lo, hi = max(lo, t[0]), min(hi, t[1])
    return lo, hi


L = (1.0, 1.0, 1.2)
N = (8, 8, 10)
H = 1.0 / 8
X0 = np.array([0.5 + 0.37 * H, 0.5 - 0.21 * H, 0.0])   # on no node, edge or face


@pytest.fixture(scope="module")
def jittered():
    return box_mesh(L, N, jitter=0.2, seed=1)


def test_straight_filament_of_affine_fields_is_exact(jittered):
    """f = x − x0, g = y − y0 (rotated by α, so ∇f × ∇g = e_z still): the line x = x0,
    y = y0, from z = 0 to z = Lz along +z, to round-off on a jittered mesh."""
    X, cells = jittered
    a = 0.7
    dx, dy = X[:, 0] - X0[0], X[:, 1] - X0[1]
    f, g = np.cos(a) * dx - np.sin(a) * dy, np.sin(a) * dx + np.cos(a) * dy
    (fil,) = find_filaments(X, cells, f, g)
    assert not fil.closed
    assert distance_to_line(fil.points, X0, (0, 0, 1)).max() < 1e-12
    assert fil.ends[:, 2] == pytest.approx([0.0, L[2]], abs=1e-12)
    assert np.all(np.diff(fil.points[:, 2]) > 0)          # ordered along ∇f × ∇g = +e_z
    assert fil.length == pytest.approx(L[2], rel=1e-9)
    assert fil.centroid == pytest.approx([X0[0], X0[1], L[2] / 2], abs=1e-12)
    # one point per face crossed, none twice
    assert len(np.unique(fil.points.round(12), axis=0)) == len(fil)
    seg, keys = cell_segments(X, cells, f, g)
    assert len(seg) == len(fil) - 1 and keys.shape == (len(seg), 2, 3)
    # each interior point ends one segment and starts the next; the ends are on boundary faces
    starts, stops = ({tuple(k) for k in keys[:, e]} for e in (0, 1))
    assert len(starts) == len(stops) == len(seg) and len(starts & stops) == len(seg) - 1
    assert np.all(keys >= 0)                 # generic: every point inside a face
    # swapping f and g reverses the direction
    (back,) = find_filaments(X, cells, g, f)
    assert np.allclose(back.points, fil.points[::-1], atol=1e-12)


def test_twisted_scroll_with_quadratic_terms_stays_on_its_line():
    """f = p1 + β r², g = p2 − β r² with p = R(α + k z)(x − x0): the wave twists by
    k rad/cm along the line r = 0, the only filament in the box (the other zeros are at
    r = 1/(√2 β) = 2.4 cm). Not affine in any cell: within h/10 of the line, and the
    length error falls at second order (measured 2.9e-3, 7.6e-4 at h = 1/8, 1/16)."""
    errors = []
    for n in (8, 16):
        h = 1.0 / n
        X, cells = box_mesh(L, (n, n, round(L[2] * n)), jitter=0.2, seed=2)
        x0 = np.array([0.5 + 0.37 * h, 0.5 - 0.21 * h, 0.0])
        dx, dy = X[:, 0] - x0[0], X[:, 1] - x0[1]
        phase = 0.4 + 1.0 * X[:, 2]
        r2 = dx ** 2 + dy ** 2
        f = np.cos(phase) * dx - np.sin(phase) * dy + 0.3 * r2
        g = np.sin(phase) * dx + np.cos(phase) * dy - 0.3 * r2
        (fil,) = find_filaments(X, cells, f, g)
        err = distance_to_line(fil.points, x0, (0, 0, 1))
        errors.append(abs(fil.length / L[2] - 1))
        print(f"twisted scroll h = 1/{n}: max distance {err.max() / h:.4f} h, "
              f"length error {errors[-1]:.2e}")
        assert not fil.closed and err.max() < h / 10
        assert fil.ends[:, 2] == pytest.approx([0.0, L[2]], abs=1e-12)
        assert np.all(np.diff(fil.points[:, 2]) > 0)
    assert errors[0] < 1e-2 and errors[0] / errors[1] > 3.0


@pytest.mark.parametrize("d, through", [((1.0, 0.6, 0.8), None), ((-0.3, 1.0, 0.45), None),
                                        ((0.4, -0.7, 1.0), 5), ((1.0, 1.0, 1.0), 7)])
def test_tilted_filament_is_the_clipped_line(jittered, d, through):
    """Planes through p0 with normals n1, n2 ⟂ d: the line p0 + t d clipped to the box,
    its ends on the box's faces, oriented along n1 × n2; ``through``: p0 on a node (the
    one nearest (k, k, k)/10), where the line passes from cell to cell through a vertex."""
    X, cells = jittered
    d = np.asarray(d) / np.linalg.norm(d)
    n1 = np.cross(d, (0.0, 0.0, 1.0))
    n1 /= np.linalg.norm(n1)
    n2 = 2.5 * np.cross(d, n1)               # n1 × n2 = 2.5 d
    p0 = np.array([0.47, 0.53, 0.61])
    if through is not None:
        p0 = X[np.argmin(np.linalg.norm(X - through / 10, axis=1))]
    f, g = (X - p0) @ n1, (X - p0) @ n2
    (fil,) = find_filaments(X, cells, f, g)
    t0, t1 = clip_line(p0, d, L)
    assert not fil.closed
    assert distance_to_line(fil.points, p0, d).max() < 1e-12
    assert fil.length == pytest.approx(t1 - t0, rel=1e-9)
    assert np.allclose(fil.ends, [p0 + t0 * d, p0 + t1 * d], atol=1e-12)
    assert np.all(np.diff(fil.points @ d) > 0)
    keys = cell_segments(X, cells, f, g)[1]
    assert np.any(keys[..., 1] < 0) == (through is not None)    # a vertex key


def ring(n, R=0.3, centre=(0.5 + 0.013, 0.5 - 0.027)):
    """f = ρ − R, g = z − cz on a thin box of n × n × 3 cubes, cz between node layers."""
    h = 1.0 / n
    X, cells = box_mesh((1.0, 1.0, 3 * h), (n, n, 3))
    cz = 1.37 * h
    rho = np.hypot(X[:, 0] - centre[0], X[:, 1] - centre[1])
    return h, find_filaments(X, cells, rho - R, X[:, 2] - cz), (R, centre, cz)


def test_ring_filament_is_closed_and_converges_at_second_order():
    """A ring of radius R: one closed filament in the plane z = cz (g is affine), within
    h²/R of the circle; |length − 2πR| falls ~4× per halving of h; it runs clockwise about
    +z (∇f × ∇g = e_ρ × e_z = −e_φ)."""
    errors = []
    for n in (8, 16, 32, 64):
        h, fils, (R, c, cz) = ring(n)
        (fil,) = fils
        assert fil.closed
        rho = np.hypot(fil.points[:, 0] - c[0], fil.points[:, 1] - c[1])
        assert np.abs(fil.points[:, 2] - cz).max() < 1e-12
        assert np.abs(rho - R).max() < h ** 2 / R
        x, y = fil.points[:, 0] - c[0], fil.points[:, 1] - c[1]
        area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
        assert area == pytest.approx(-np.pi * R ** 2, rel=0.05)
        assert np.linalg.norm(fil.centroid[:2] - c) < h ** 2
        errors.append(abs(fil.length - 2 * np.pi * R))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    print(f"ring length errors {errors}, ratios {ratios}")
    assert np.all(ratios > 3.0)


def interpolated_zero(a, b, h):
    """The zero near a of the piecewise linear interpolant of (x − a)(x − b) on nodes k h."""
    x = np.floor(a / h) * h
    fa, fb = (x - a) * (x - b), (x + h - a) * (x + h - b)
    return x - fa * h / (fb - fa)


def test_two_lines_are_two_filaments_of_opposite_direction():
    """f = (x − a1)(x − a2), g = y − y0: on the Kuhn mesh the P1 interpolant of a function
    of x alone is the 1D interpolant, so the filaments are the lines at its zeros (to
    round-off), within h²/(4 |a2 − a1|) of a1, a2; ∂f/∂x < 0 at a1 points that one
    along −z."""
    X, cells = box_mesh(L, N)
    a1, a2, y0 = 0.23, 0.71, X0[1]
    fils = find_filaments(X, cells, (X[:, 0] - a1) * (X[:, 0] - a2), X[:, 1] - y0)
    assert len(fils) == 2 and not any(fl.closed for fl in fils)
    fils = sorted(fils, key=lambda fl: fl.centroid[0])
    for fl, a, b, sign in zip(fils, (a1, a2), (a2, a1), (-1, 1)):
        x = interpolated_zero(a, b, H)
        assert abs(x - a) < H ** 2 / (4 * abs(b - a))
        assert distance_to_line(fl.points, (x, y0, 0.0), (0, 0, 1)).max() < 1e-12
        assert fl.length == pytest.approx(L[2], rel=1e-9)
        assert np.all(sign * np.diff(fl.points[:, 2]) > 0)


def test_min_length_drops_short_filaments():
    X, cells = box_mesh(L, N)
    f, g = (X[:, 0] - 0.23) * (X[:, 0] - 0.71), X[:, 1] - X0[1]
    assert len(find_filaments(X, cells, f, g, min_length=L[2] * 0.99)) == 2
    assert find_filaments(X, cells, f, g, min_length=L[2] * 1.01) == []


def test_no_crossing_and_parallel_fields_give_no_filament():
    X, cells = box_mesh(L, N, jitter=0.2, seed=3)
    f = X[:, 0] - X0[0]
    for g in (X[:, 1] + 5.0,            # g never vanishes
              3.0 * f,                  # the same plane
              -0.7 * f + 1e-14 * X[:, 1]):  # parallel to round-off
        seg, keys = cell_segments(X, cells, f, g)
        assert seg.shape == (0, 2, 3) and keys.shape == (0, 2, 3)
        assert find_filaments(X, cells, f, g) == []
    assert find_filaments(X, cells, X[:, 0] - 2.0, X[:, 1] - 0.5) == []   # f outside the box


@pytest.mark.parametrize("x0, y0", [(0.5, 0.5),            # along a chain of mesh edges
                                    (0.5, X0[1]),          # inside the faces of x = 0.5
                                    (X0[0], X0[0])])       # x = y: the cubes' diagonal faces
def test_filament_on_mesh_edges_or_faces_is_found_once(x0, y0):
    """Through nodes and along edges, or lying in faces shared by two cells (where every
    cell around reports it): still one filament, no point twice, length exact."""
    X, cells = box_mesh(L, N)
    (fil,) = find_filaments(X, cells, X[:, 0] - x0, X[:, 1] - y0)
    assert not fil.closed
    assert distance_to_line(fil.points, (x0, y0, 0.0), (0, 0, 1)).max() < 1e-12
    assert fil.length == pytest.approx(L[2], rel=1e-9)
    assert np.all(np.diff(fil.points[:, 2]) > 0)


def test_filament_record():
    sq = Filament(np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float), True)
    assert sq.length == pytest.approx(4.0) and sq.ends is None and sq.segments.shape == (4, 2, 3)
    assert sq.centroid == pytest.approx([0.5, 0.5, 0.0])
    bent = Filament(np.array([[0, 0, 0], [3, 0, 0], [3, 1, 0]], float), False)
    assert bent.length == pytest.approx(4.0)
    assert bent.centroid == pytest.approx([(1.5 * 3 + 3 * 1) / 4, 0.5 * 1 / 4, 0.0])
    assert bent.as_dict()["length_cm"] == pytest.approx(4.0)


class FieldSim:
    """Just enough of :class:`mefx.coupling.Simulation` for an observer on a dolfinx block:
    u(X, t) is prescribed at the nodes instead of solved for."""

    def __init__(self, field, dt, block):
        from mpi4py import MPI

        import dolfinx

        from mefx.io.gather import P1Gatherer

        self.comm, self.dt, self.field = MPI.COMM_WORLD, dt, field
        V = dolfinx.fem.functionspace(block.create_mesh(self.comm), ("Lagrange", 1))
        self.coords = V.tabulate_dof_coordinates()
        self.u = dolfinx.fem.Function(V)
        self.gatherer = P1Gatherer(V)
        self.n, self.t = 0, 0.0
        self.u.x.array[:] = field(self.coords, 0.0)

    def run(self, t_end, observers, fresh=True):
        for obs in observers if fresh else ():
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


OMEGA, DT, R0, S = 2 * np.pi / 150.0, 0.5, 0.61, 0.3


def rotating_front(X, t, x0):
    """A straight front (a plane parallel to z) at distance R0 from the axis through x0,
    its normal turning at ω about z."""
    e = np.array([np.cos(OMEGA * t), np.sin(OMEGA * t)])
    return 0.5 + 0.5 * np.tanh(((X[:, :2] - x0) @ e - R0) / S)


def front_filament(t, x0):
    """With ∂u/∂t = (u^n − u^{n−1})/Δt the filament is where the fronts at t and t − Δt
    cross (as the tip in test_tips): the vertical line at angle ω(t − Δt/2), distance
    R0 / cos(ωΔt/2) from the axis."""
    a = OMEGA * (t - 0.5 * DT)
    return x0 + R0 / np.cos(0.5 * OMEGA * DT) * np.array([np.cos(a), np.sin(a)])


def test_observer_follows_a_rotating_scroll(tmp_path):
    """A rotating straight front in a 3 × 3 × 0.5 cm dolfinx block (h = 0.125 cm): one
    open filament spanning z at every sample, its centroid within h/10 of the closed form
    and its length the block's depth to 1 %; the summary is JSON, the CSV holds the frames,
    and a run stopped half way and restored from ``state()`` ends the same."""
    from mefx.geometry import Block

    block = Block(3.0, 3.0, 0.5, 24, 24, 4)
    h = block.h
    x0 = np.array([1.5 + 0.29 * h, 1.5 + 0.44 * h])
    field = lambda X, t: rotating_front(X, t, x0)   # noqa: E731
    obs = ScrollFilaments(every=4, t_from=10.0)
    out = FieldSim(field, DT, block).run(80.0, [obs])["scroll_filaments"]
    json.dumps(out)
    assert out["samples"] == len(obs.frames) == 36                 # t = 10, 12, ..., 80
    assert out["filaments_max"] == 1 and out["fraction_with_filaments"] == 1.0
    t = np.array(out["series"]["t_ms"])
    centroids = np.array([fr["centroid_cm"][0] for fr in obs.frames])
    err = np.linalg.norm(centroids[:, :2] - np.array([front_filament(s, x0) for s in t]), axis=1)
    print(f"rotating scroll: centroid error max {err.max() / h:.4f} h")
    assert err.max() < h / 10
    assert np.allclose(out["series"]["length_cm"], block.lz, rtol=1e-2)
    assert not any(fr["closed"][0] for fr in obs.frames)
    (last,) = obs.last
    assert last.ends[:, 2] == pytest.approx([0.0, block.lz], abs=1e-12)

    obs.write_csv(tmp_path / "filaments.csv")
    with open(tmp_path / "filaments.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["t_ms", "filament_id", "length_cm", "cx", "cy", "cz"]
    data = np.array(rows[1:], dtype=float)
    assert np.allclose(data[:, 0], t) and np.all(data[:, 1] == 0)
    assert np.allclose(data[:, 2], out["series"]["length_cm"])
    assert np.allclose(data[:, 3:], centroids)

    sim = FieldSim(field, DT, block)
    first = ScrollFilaments(every=4, t_from=10.0)
    sim.run(40.0, [first])
    second = ScrollFilaments(every=4, t_from=10.0)
    second.start(sim)
    second.restore_state(first.checkpoint_state())
    again = sim.run(80.0, [second], fresh=False)["scroll_filaments"]
    assert again == out


def cross_field(sim):
    """Fenton–Karma cross-field start: x < 1 cm excited, y < 1 cm refractory (v = 0), so
    the front's free end at (1, 1) curls into a spiral (2D) or a straight scroll (3D)."""
    sim.u.x.array[sim.coords[:, 0] < 1.0] = 1.0
    sim.states["v"].x.array[sim.coords[:, 1] < 1.0] = 0.0
    return sim


def test_fenton_karma_scroll_is_the_spiral_extruded():
    """A real run: the cross-field start, uniform in z, in a 2 × 2 × 0.25 cm block
    (h = 1/16 cm). Every 2 ms from 10 to 38 ms one open filament about as long as the block
    is deep (measured 0.250–0.276 cm) and centred in z; its xy centroid within 2h of the
    tip of the same start on the 2D slab (measured 0.9–1.4 h: the tetrahedra do not keep
    u uniform in z across the steep front). At 40 ms its end on z = 0 is the tip that
    :func:`locate_tips` finds on the block's bottom faces, and it runs along +z exactly
    when that tip's charge is +1 (the same convention in 2D and 3D)."""
    from mefx.analysis.tips import SpiralTips, locate_tips
    from mefx.coupling import ElectroSetup, Simulation
    from mefx.geometry import Block, Slab

    block = Block.with_spacing(2.0, 2.0, 0.25, 0.0625)
    h, lz = block.h, block.lz
    sim = cross_field(Simulation(ElectroSetup(geometry=block, dt=0.1)))
    obs = ScrollFilaments(every=20, t_from=10.0)
    out = sim.run(39.9, [obs])["scroll_filaments"]
    assert out["series"]["filaments"] == [1] * 15
    assert np.all((np.array(out["series"]["length_cm"]) > lz)
                  & (np.array(out["series"]["length_cm"]) < 1.15 * lz))
    centroids = np.array([fr["centroid_cm"][0] for fr in obs.frames])
    assert np.abs(centroids[:, 2] - lz / 2).max() < 0.05 * lz

    slab = cross_field(Simulation(ElectroSetup(geometry=Slab(2.0, 2.0, 32, 32), dt=0.1)))
    tips = SpiralTips(every=20, t_from=10.0)
    slab.run(39.9, [tips])
    assert [len(fr[1]) for fr in tips.frames] == [1] * 15
    err = np.linalg.norm(centroids[:, :2] - np.array([fr[1][0] for fr in tips.frames]), axis=1)
    print(f"FK scroll vs 2D spiral tip: max {err.max() / h:.2f} h")
    assert err.max() < 2 * h

    u_old = sim.u.x.array.copy()
    sim.run(40.0)
    gth = sim.gatherer
    X, cells = gth.coords, gth.cells
    f, g = gth.gather(sim.u.x.array) - 0.5, gth.gather((sim.u.x.array - u_old) / sim.dt)
    (fil,) = find_filaments(X, cells, f, g)
    faces = np.sort(cells[:, [[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]]].reshape(-1, 3), axis=1)
    bottom = faces[np.all(np.abs(X[faces, 2]) < 1e-12, axis=1)]
    tip = locate_tips(X, bottom, f, g)
    assert len(tip) == 1
    end = fil.points[np.argmin(fil.points[:, 2])]
    assert np.allclose(end, [*tip.reference[0], 0.0], atol=1e-12)
    assert np.sign(fil.points[-1, 2] - fil.points[0, 2]) == tip.charge[0]


MPI_SCRIPT = """
import sys, json
sys.path.insert(0, {tests!r})
import numpy as np
from mpi4py import MPI
from mefx.geometry import Block
from test_filaments import FieldSim, rotating_front, DT
from mefx.analysis.filaments import ScrollFilaments
block = Block(3.0, 3.0, 0.5, 24, 24, 4)
x0 = np.array([1.5 + 0.29 * block.h, 1.5 + 0.44 * block.h])
obs = ScrollFilaments(every=4)
out = FieldSim(lambda X, t: rotating_front(X, t, x0), DT, block).run(30.0, [obs])
out["frames_kept"] = obs.frames
with open(f"{{sys.argv[1]}}.{{MPI.COMM_WORLD.rank}}.json", "w") as fh:
    json.dump(out, fh)
"""


@pytest.mark.mpi
def test_two_ranks_find_the_same_filaments(tmp_path):
    """The same summary on every rank, and the same as serially, up to round-off."""
    from pathlib import Path

    from conftest import json_from_ranks

    res = {}
    for ranks, outs in json_from_ranks(tmp_path, MPI_SCRIPT.format(tests=str(Path(__file__).parent)),
                                       "filaments_mpi").items():
        assert all(o == outs[0] for o in outs)
        res[ranks] = outs[0]
    one, two = res[1]["scroll_filaments"], res[2]["scroll_filaments"]
    assert one["series"]["t_ms"] == two["series"]["t_ms"] and one["samples"] == 15
    assert one["series"]["filaments"] == two["series"]["filaments"] == [1] * 15
    assert np.allclose(one["series"]["length_cm"], two["series"]["length_cm"], atol=1e-12)
    c1, c2 = ([fr["centroid_cm"] for fr in r["frames_kept"]] for r in (res[1], res[2]))
    assert np.allclose(c1, c2, atol=1e-12)


def test_a_scenario_tracks_filaments_into_its_run_folder(tmp_path):
    """[analysis] scroll_filaments on a box of tetrahedra: a cross-field S1-S2 makes a
    scroll through the slab's thickness; filaments.csv holds its samples, each filament
    about as long as the slab is thick. On a slab the field is refused, naming it."""
    import csv

    from conftest import assert_scenario_rejected, mefx_cmd

    toml = """
name = "scroll"
[mesh]
kind = "box"
size = [2.0, 2.0, 0.25]
h = 0.125
[time]
duration = 260.0
[[stimulus]]
region = "box"
x = [0.0, 0.13]
y = [0.0, 2.0]
[[stimulus]]
region = "box"
x = [0.0, 2.0]
y = [0.0, 1.0]
start = 170.0
[analysis]
scroll_filaments = true
tips_every = 20
tips_from_ms = 180.0
[output]
fields = false
checkpoint_interval = 100.0
"""
    path = tmp_path / "scroll.toml"
    path.write_text(toml)
    r = mefx_cmd("run", path, "--out", tmp_path / "out", "--json")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    fil = summary["scroll_filaments"]
    every_ms = 20 * 0.1
    assert fil["samples"] == round((260.0 - 180.0) / every_ms) + 1
    assert fil["fraction_with_filaments"] > 0.5
    rows = list(csv.DictReader(open(tmp_path / "out" / "filaments.csv")))
    assert rows and {float(r["t_ms"]) for r in rows} <= set(fil["series"]["t_ms"])
    first = [float(r["length_cm"]) for r in rows if r["filament_id"] == "0"]
    assert 0.25 <= np.median(first) < 0.25 * 1.1       # through the thickness, nearly straight
    for name in ("filaments.png", "activation.png"):    # plotted: filaments, faces of the box
        assert (tmp_path / "out" / name).stat().st_size > 10_000, name
    (tmp_path / "rejected").mkdir()
    assert_scenario_rejected(tmp_path / "rejected", "[analysis]\nscroll_filaments = true\n",
                             "analysis.scroll_filaments: filaments need a 3D mesh of tetrahedra")
