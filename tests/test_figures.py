"""Figures must draw whatever a run produced, on any mesh it ran on, and be readable: units
on every axis, titles neither clipped nor over the colour bar, tick labels apart, the grey
of a map's unactivated part explained, sections of 3D meshes drawn as sections."""

import itertools
from types import SimpleNamespace

import matplotlib.image
import numpy as np
import pytest
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.patches import PathPatch

from mefx.io import figures
from mefx.io.figures import Potential, isochrones


def _grid(n=3, quads=False):
    x, y = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    cells = []
    for j in range(n - 1):
        for i in range(n - 1):
            a = j * n + i
            if quads:                         # dolfinx's order: (0,0) (1,0) (0,1) (1,1)
                cells += [[a, a + 1, a + n, a + n + 1]]
            else:
                cells += [[a, a + 1, a + n + 1], [a, a + n + 1, a + n]]
    return np.c_[x.ravel(), y.ravel()], np.array(cells)


@pytest.mark.parametrize("quads", [False, True], ids=["triangles", "quadrilaterals"])
@pytest.mark.parametrize(
    "activated",
    [
        pytest.param([], id="none"),
        pytest.param([4], id="no-full-triangle"),
        pytest.param(list(range(9)), id="all-at-once"),
        pytest.param([0, 1, 3, 4], id="partial"),
    ],
)
def test_isochrones_draw_any_activation_pattern(tmp_path, activated, quads):
    coords, cells = _grid(quads=quads)
    times = np.full(len(coords), np.nan)
    times[activated] = 2.0 + coords[activated, 0]
    path = tmp_path / "iso.png"
    isochrones(path, coords, cells, times)
    assert matplotlib.image.imread(path).shape[0] > 100


def _area(p, tris):
    a, b, c = p[tris[:, 0]], p[tris[:, 1]], p[tris[:, 2]]
    return 0.5 * np.abs((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def test_quadrilaterals_are_drawn_as_two_triangles_that_cover_them():
    coords, quads = _grid(5, quads=True)
    tris = figures.triangles(coords, quads)
    assert tris.shape == (2 * len(quads), 3)
    area = _area(coords, tris)
    assert area.min() > 0 and area.sum() == pytest.approx(1.0, abs=1e-12)


# -- 3D meshes: the boundary, boxes and other shapes ----------------------------------------

def _unit_cube(cell, n=2):
    import dolfinx
    from mpi4py import MPI

    mesh = dolfinx.mesh.create_unit_cube(MPI.COMM_SELF, n, n, n, getattr(dolfinx.mesh.CellType, cell))
    V = dolfinx.fem.functionspace(mesh, ("Lagrange", 1))
    return V.tabulate_dof_coordinates(), V.dofmap.list.copy()


@pytest.fixture(scope="module")
def ellipsoid():
    """Land's truncated ellipsoid (mm) at h = 4: its P1 nodes and tetrahedra."""
    import dolfinx
    from mpi4py import MPI

    from mefx.geometry.shapes import TruncatedEllipsoid

    shape = TruncatedEllipsoid(h=4.0)
    domain = shape.domain(MPI.COMM_SELF)
    V = dolfinx.fem.functionspace(domain.mesh, ("Lagrange", 1))
    return shape, V.tabulate_dof_coordinates(), V.dofmap.list.copy()


@pytest.mark.parametrize("cell", ["tetrahedron", "hexahedron"])
def test_the_boundary_of_a_cube_is_its_six_faces(cell):
    X, cells = _unit_cube(cell)
    facets = figures.boundary_triangles(cells)
    assert facets.shape == (48, 3)                      # 6 faces x 4 squares x 2 triangles
    a, b, c = X[facets[:, 0]], X[facets[:, 1]], X[facets[:, 2]]
    assert 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum() == pytest.approx(6.0)
    assert figures.is_box(X, facets)


def test_an_ellipsoid_is_not_a_box(ellipsoid):
    _, X, cells = ellipsoid
    assert not figures.is_box(X, figures.boundary_triangles(cells))


def test_every_mesh_a_run_takes_can_be_drawn():
    for dim, cell in [(2, "triangle"), (2, "quadrilateral"), (3, "tetrahedron"), (3, "hexahedron")]:
        assert figures.cannot_draw(dim, cell) is None
        assert figures.supports_snapshots(dim, cell, "file") is None
    why = figures.supports_snapshots(3, "prism", "file")
    assert "3D of prisms" in why and "tetrahedron" in why
    assert figures.cannot_draw(1, "interval") is not None


def _fake_sim(coords, cells, u, t=2.0, dt=0.1, ionic=None, mechanics=None, positions=None):
    """What :class:`figures.Snapshots` reads of a simulation, serial."""
    gatherer = SimpleNamespace(gather=lambda a: a, is_root=True, coords=coords, cells=cells)
    return SimpleNamespace(
        dt=dt, n=int(round(t / dt)), t=t, gatherer=gatherer, u=SimpleNamespace(x=SimpleNamespace(array=u)),
        deformed_coords=lambda: coords if positions is None else positions,
        feedback=None if positions is None else object(),
        setup=SimpleNamespace(ionic=ionic or _fk(), mechanics=mechanics))


def _fk():
    from mefx import ionic

    return ionic.preset("paper")


@pytest.mark.parametrize("cell", ["tetrahedron", "hexahedron"])
@pytest.mark.parametrize("deformed", [False, True])
def test_snapshots_of_a_3d_box_draw_u_on_its_faces(tmp_path, cell, deformed):
    X, cells = _unit_cube(cell, 3)
    X = X * [1.0, 1.0, 0.1]                             # a thin slab, as the runs use
    u = np.exp(-np.linalg.norm(X, axis=1) ** 2 / 0.2)
    shots = figures.Snapshots(tmp_path / "frames", [2.0])
    shots.start(_fake_sim(X, cells, u, positions=X * 1.05 if deformed else None))
    png = tmp_path / "frames" / shots.written[0]
    image = matplotlib.image.imread(png)
    assert image.shape[0] > 300
    assert np.ptp(image[..., :3], axis=2).max() > 0.5   # coloured, not a blank frame


def test_snapshots_of_a_mesh_file_draw_u_on_its_boundary(tmp_path, ellipsoid):
    _, X, cells = ellipsoid
    u = (X[:, 2] < -10).astype(float)
    shots = figures.Snapshots(tmp_path / "frames", [2.0])
    shots.start(_fake_sim(X / 10.0, cells, u))
    assert matplotlib.image.imread(tmp_path / "frames" / shots.written[0]).shape[0] > 300
    fig = figures.surfaces(tmp_path / "s.png", X / 10.0, u, "u", cells=cells, vrange=(0.0, 1.0))
    assert sum(ax.name == "3d" for ax in fig.axes) == 2     # seen from both sides
    _boxes_apart(fig)
    _axis_labels_have_units(fig)


def test_snapshots_of_a_quadrilateral_slab(tmp_path):
    coords, quads = _grid(6, quads=True)
    shots = figures.Snapshots(tmp_path / "frames", [2.0])
    shots.start(_fake_sim(coords, quads, coords[:, 0].copy()))
    assert (tmp_path / "frames" / shots.written[0]).stat().st_size > 5000


def test_a_3d_box_run_with_snapshots_writes_its_frames(tmp_path):
    """The run that crashed: a 3D box of tetrahedra with [output] snapshots."""
    import mefx

    sc = mefx.scenario_from_dict({
        "mesh": {"kind": "box", "size": [0.5, 0.5, 0.1], "h": 0.05}, "time": {"duration": 3.0},
        "stimulus": [{"region": "ball", "centre": [0.0, 0.0, 0.0], "radius": 0.15}]})
    shots = figures.Snapshots(tmp_path / "frames", [2.0])
    with mefx.Simulation(mefx.electro_setup(sc)) as sim:
        sim.run(3.0, [shots])
    assert shots.written == ["V_000002.0ms.png"]
    assert (tmp_path / "frames" / "V_000002.0ms.png").stat().st_size > 10_000


# -- units ----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def tp06():
    from mefx.cells import OdeModel

    return OdeModel.load("tentusscher-panfilov-2006-epi")


def test_the_potential_is_named_with_its_models_unit(tp06):
    from mefx.cells import OdeModel

    assert Potential.of(tp06) == Potential("V", "mV", (-90.0, 40.0))
    assert Potential.of(tp06, (-85.0, 30.0)).range == (-85.0, 30.0)
    assert Potential.of(_fk()) == Potential("V", "nondimensional", (0.0, 1.0))
    assert Potential.of(OdeModel.load("fenton-karma", potential="u")).label == "V (nondimensional)"


def test_a_ten_tusscher_trace_is_labelled_in_mv(tmp_path, tp06):
    pot = Potential.of(tp06)
    t = np.linspace(0, 400, 200)
    fig = figures.trace(tmp_path / "probe.png", t, -85 + 120 * np.exp(-t / 100), -70.0,
                        "V at the probe", model=pot)
    ax = fig.axes[0]
    assert ax.get_ylabel() == "V (mV)" and ax.get_xlabel() == "t (ms)"
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["APD threshold V = −70 mV"]


def test_frames_of_a_mv_model_span_its_range(tmp_path, tp06):
    coords, cells = _grid(4)
    u = -85.0 + 120.0 * coords[:, 0]
    fig = figures.potential(tmp_path / "u.png", coords, cells, u, 5.0, model=Potential.of(tp06))
    bar = fig.axes[-1]
    assert bar.get_ylabel() == "V (mV)"
    assert bar.get_ylim() == pytest.approx((-90.0, 40.0))
    shots = figures.Snapshots(tmp_path / "frames", [2.0])
    shots.start(_fake_sim(coords, cells, u, ionic=tp06))
    assert shots.potential.label == "V (mV)" and shots.potential.range == (-90.0, 40.0)


def _axis_labels_have_units(fig):
    """Every axis label (colour bars' too) names its unit in brackets: "x (cm)"."""
    import re

    labels = [label for ax in fig.axes for label in (ax.get_xlabel(), ax.get_ylabel()) if label]
    assert labels
    for label in labels:
        assert re.search(r"\([^()]+\)", label), label


# -- layout -----------------------------------------------------------------------------------

def _renderer(fig):
    """The renderer of a figure already saved and closed, drawn again as it was saved."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return canvas.get_renderer()


def _inside(box, frame, what):
    assert (box.x0 >= frame.x0 - 1 and box.x1 <= frame.x1 + 1 and box.y0 >= frame.y0 - 1
            and box.y1 <= frame.y1 + 1), f"{what} is clipped: {box} in {frame}"


def _drawn_inside(fig):
    """Every axes (with its labels and ticks as drawn), the title and the legends inside the
    figure; returns the renderer."""
    r = _renderer(fig)
    for ax in fig.axes:
        _inside(ax.get_tightbbox(r), fig.bbox, f"axes {ax.get_label() or ax.get_title()!r}")
    for artist in [fig._suptitle, *fig.legends]:
        if artist is not None:
            _inside(artist.get_window_extent(r), fig.bbox, artist)
    return r


def _boxes_apart(fig):
    """Everything drawn inside the figure, and the title clear of every colour bar."""
    r = _drawn_inside(fig)
    title = fig._suptitle.get_window_extent(r)
    bars = [ax for ax in fig.axes if ax.get_label() == "<colorbar>"]
    assert bars
    for bar in bars:
        assert not title.overlaps(bar.get_tightbbox(r)), "the title runs into the colour bar"


def _deformed_slab():
    coords, cells = _grid(12)
    X = coords * [7.0, 6.2]
    x = X + np.c_[0.05 * X[:, 0], -0.4 * np.sin(np.pi * X[:, 0] / 7.0) * (X[:, 1] - 3.1) / 3.1]
    return X, x, cells


def test_the_deformed_activation_map_keeps_its_title_clear_of_the_colour_bar(tmp_path):
    X, x, cells = _deformed_slab()
    fig = isochrones(tmp_path / "a.png", x, cells, 3.0 + 16.0 * X[:, 0], 10.0,
                     "Activation on the deformed slab", frame="deformed", t_end=150.0)
    _boxes_apart(fig)
    assert fig.axes[0].get_xlabel() == "x (cm)" and fig.axes[0].get_ylabel() == "y (cm)"
    _axis_labels_have_units(fig)
    long = isochrones(tmp_path / "b.png", X, cells, 3.0 + 16.0 * X[:, 0], 10.0,
                      "Activation from t = 250 ms, the second wave of a long protocol on the slab")
    _boxes_apart(long)


def test_frames_and_traces_keep_every_label_inside(tmp_path, tp06):
    pot = Potential.of(tp06)
    coords, cells = _grid(6)
    fig = figures.potential(tmp_path / "u.png", coords, cells, -85.0 + 120.0 * coords[:, 0], 10.0,
                            model=pot)
    _boxes_apart(fig)
    _axis_labels_have_units(fig)
    t = np.linspace(0, 400, 50)
    fig = figures.trace(tmp_path / "p.png", t, -85.0 + 0 * t, -70.0,
                        "V at the node nearest (3.100, 3.100, 0.050) cm", model=pot)
    _drawn_inside(fig)
    _axis_labels_have_units(fig)


@pytest.mark.parametrize("deformed", [False, True])
def test_the_activation_on_the_faces_keeps_its_title_clear(tmp_path, deformed):
    X, cells = _unit_cube("tetrahedron", 4)
    X = X * [1.0, 1.0, 0.1]
    t = 10.0 * np.linalg.norm(X, axis=1)
    fig = figures.surfaces(tmp_path / "s.png", X, t, "Activation on the deformed surface",
                           positions=X * 1.03 if deformed else None, cells=cells)
    _boxes_apart(fig)
    _axis_labels_have_units(fig)


# -- the parts a run did not activate ----------------------------------------------------------

def test_a_map_says_why_part_of_it_is_grey(tmp_path):
    coords, cells = _grid(6)
    times = 20.0 * coords[:, 0]
    times[coords[:, 0] > 0.5] = np.nan
    fig = isochrones(tmp_path / "a.png", coords, cells, times, t_end=40.0)
    (legend,) = fig.legends
    assert [t.get_text() for t in legend.get_texts()] == [
        "not activated by t = 40 ms (the run ended)"]
    grey = [c for c in fig.axes[0].collections if isinstance(c, PolyCollection)
            and np.allclose(c.get_facecolor()[:, :3], 0.86)]
    assert grey and len(grey[0].get_paths()) > 0        # the unactivated part is drawn grey
    assert not isochrones(tmp_path / "b.png", coords, cells, 20.0 * coords[:, 0], t_end=40.0).legends


def test_faces_say_why_part_of_them_is_grey(tmp_path, ellipsoid):
    X, cells = _unit_cube("tetrahedron", 3)
    t = 10.0 * X[:, 0]
    t[X[:, 0] > 0.5] = np.nan
    fig = figures.surfaces(tmp_path / "s.png", X, t, "Activation", cells=cells, t_end=5.0)
    assert [t.get_text() for t in fig.legends[0].get_texts()] == [
        "not activated by t = 5 ms (the run ended)"]
    _, E, tets = ellipsoid
    t = np.where(E[:, 2] < -10, 1.0, np.nan)
    fig = figures.surfaces(tmp_path / "e.png", E, t, "Activation", cells=tets, t_end=5.0)
    assert "not activated by t = 5 ms" in fig.legends[0].get_texts()[0].get_text()


# -- the Land benchmark's figures ---------------------------------------------------------------

def _land_runs(beam, ellipsoid):
    runs = [{"problem": "problem1", "dofs": d, "problem1.z_mm": 4.0 + 0.01 * k}
            for k, d in enumerate(beam)]
    for k, d in enumerate(ellipsoid):
        for p in ("problem2", "problem3"):
            runs.append({"problem": p, "dofs": d, f"{p}.apex_endo_z_mm": -26.5 - 0.1 / (k + 1),
                         f"{p}.apex_epi_z_mm": -28.2 - 0.1 / (k + 1)})
    return runs


@pytest.mark.parametrize("runs", [
    pytest.param(_land_runs((611, 3264, 9463, 20700, 65000), (9000, 15000, 29000, 44000, 70000)),
                 id="full"),
    pytest.param(_land_runs((611, 3264, 9463), (5200, 11000, 18500)), id="quick"),
    pytest.param(_land_runs((611, 700, 800, 900), (5200, 5600, 6000, 6400, 6800)), id="crowded"),
])
def test_the_land_convergence_tick_labels_do_not_overlap(tmp_path, runs):
    from mefx.experiments import land, plots

    fig = plots.land_convergence(tmp_path / "c.png", runs, land.PUBLISHED)
    r = _renderer(fig)
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            boxes = [t.get_window_extent(r) for t in axis.get_ticklabels()
                     if t.get_visible() and t.get_text()]
            assert len(boxes) >= 2
            for a, b in itertools.combinations(boxes, 2):
                assert not a.overlaps(b), (axis.axis_name, [t.get_text() for t in axis.get_ticklabels()])
        assert "log" in ax.get_xlabel() and ax.get_ylabel() == "z (mm)"


def test_a_plane_cuts_a_tetrahedron_in_a_triangle_or_a_quadrilateral():
    tet = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    (tri,) = figures.plane_section(tet, [[0, 1, 2, 3]], axis=2, offset=0.5).polygons(tet, (0, 1))
    assert sorted(map(tuple, np.round(tri, 12))) == [(0, 0), (0, 0.5), (0.5, 0)]
    tet = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0.2], [0.3, 1, 1]])   # two on each side
    (quad,) = figures.plane_section(tet, [[3, 0, 2, 1]], axis=1, offset=0.5).polygons(tet, (0, 2))
    assert len(quad) == 4
    # its corners go round it (no bow tie): the polygon's area is that of their convex hull
    from scipy.spatial import ConvexHull

    x, y = quad[:, 0], quad[:, 1]
    area = 0.5 * abs(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1)))
    assert area == pytest.approx(ConvexHull(quad).volume, rel=1e-12) and area > 0.05


def test_the_ellipsoid_section_is_drawn_where_its_walls_are(tmp_path, ellipsoid):
    from mefx.experiments import plots

    shape, X, cells = ellipsoid
    x = X * [1.05, 1.05, 1.15]
    fig = plots.land_cut(tmp_path / "cut.png", X, x, cells, "Problem 2")
    ax = fig.axes[0]
    assert not [line for line in ax.lines if line.get_marker() not in ("None", None, "")]
    assert not [c for c in ax.collections if type(c).__name__ == "PathCollection"]   # no scatter
    fills = [p for p in ax.patches if isinstance(p, PathPatch)]
    outlines = [c for c in ax.collections if isinstance(c, LineCollection)]
    assert len(fills) == 2 and len(outlines) == 2
    assert all(len(f.get_path().vertices) > 100 for f in fills)         # the cut cells'
    assert all(len(c.get_segments()) > 50 for c in outlines)            # the walls' cut
    assert ax.get_xlabel() == "x (mm)" and ax.get_ylabel() == "z (mm)"
    # the reference section against the closed-form surfaces, within h
    h = shape.h
    section = figures.plane_section(X, cells, 1, 0.0)
    outline = figures.plane_section(X, figures.boundary_triangles(cells), 1, 0.0)
    s = np.linspace(0.0, np.pi, 2000)

    def distance(p, radii):
        rs, rl = radii
        curve = np.c_[rs * np.sin(s), -rl * np.cos(s)]
        keep = curve[:, 1] <= shape.base_z
        q = np.c_[np.abs(p[:, 0]), p[:, 1]]               # the section is symmetric in x
        d = np.linalg.norm(q[:, None, :] - curve[keep][None], axis=2)
        return d.min(axis=1)

    pts = np.concatenate(outline.polygons(X))
    d_endo, d_epi = distance(pts, shape.endo), distance(pts, shape.epi)
    on_base = np.abs(pts[:, 1] - shape.base_z) < 1e-9
    assert np.all((np.minimum(d_endo, d_epi) < h) | on_base)
    assert (d_endo < 0.1 * h).sum() > 10 and (d_epi < 0.1 * h).sum() > 10   # both walls drawn
    corners = np.concatenate(section.polygons(X))
    r_endo = np.hypot(corners[:, 0] / shape.endo[0], corners[:, 1] / shape.endo[1])
    r_epi = np.hypot(corners[:, 0] / shape.epi[0], corners[:, 1] / shape.epi[1])
    assert r_endo.min() > 1 - h / shape.endo[0] and r_epi.max() < 1 + 1e-6
    assert corners[:, 1].max() <= shape.base_z + 1e-9
    # the area of the section: between the two half ellipses, below the base
    polys = section.polygons(X)
    area = sum(0.5 * abs(np.dot(p[:, 0], np.roll(p[:, 1], 1)) - np.dot(p[:, 1], np.roll(p[:, 0], 1)))
               for p in polys)
    exact = _half_ellipse_area(shape.epi, shape.base_z) - _half_ellipse_area(shape.endo, shape.base_z)
    assert area == pytest.approx(2 * exact, rel=0.1)


def _half_ellipse_area(radii, base_z, n=20001):
    """Area of {x >= 0, (x/rs)² + (z/rl)² <= 1, z <= base_z}."""
    rs, rl = radii
    z = np.linspace(-rl, base_z, n)
    return float(np.trapezoid(rs * np.sqrt(np.clip(1 - (z / rl) ** 2, 0, None)), z))
