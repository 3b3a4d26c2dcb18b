"""A user's own ventricle in a beat (``[mesh] kind = "file"``: mefx.beat.mesh_file,
mefx.geometry.ventricle_file), checked on the shipped left ventricle written to a file:
the mesh of ``scenarios/lv-beat.toml`` at its tests' size (``[sizes.tiny]``: h 0.4 cm,
order 2), gmsh's own model of it written as ``lv.msh`` (physical groups endo, epi, base,
wall: the surfaces' names given in the scenario), its fibres written as an ``.npz``.

- The cavity's reference volume, the endocardium closed by the base's plane, equals the
  closed form of the smooth cavity to the curved mesh's error (measured 5.7e-4 relative)
  and the built-in ventricle's meshed volume to round-off (the same mesh).
- The Laplace–helix rule's fibres equal the built-in helix rule's where the two rules
  agree, on the endocardium and the epicardium (t = 0, 1 in both, s0 the surface's
  normal in both) away from the axis (where e_c is a convention): f0 within 8° (measured
  6.9°, mean 1.0°). Inside the wall they differ by construction: the harmonic t is not
  the built-in rule's linear family of ellipsoids.
- A 2 ms beat (40 EP steps, 2 solid steps) from the file with the file's fibres equals
  the same beat on the built-in ventricle to 1e-10 (measured 2e-12 mV, 8e-14 cm); run by
  the runner (as ``mefx run``) with the rule's fibres it fills to within 0.5 % of the
  same volume (measured 0.27 %).
- Bad input: one line naming the key or the region (and the regions the file has).
"""

import tomllib
from pathlib import Path

import numpy as np
import pytest

from mefx.beat import Beat, config
from mefx.circulation import Windkessel
from mefx.errors import GeometryError, ScenarioError
from mefx.geometry.meshfile import MeshFile
from mefx.geometry.ventricle import LeftVentricle
from mefx.geometry.ventricle_file import VentricleFile

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = tomllib.loads((ROOT / "scenarios" / "lv-beat.toml").read_text())
TINY = config.merge(SHIPPED, SHIPPED["sizes"]["tiny"])
del TINY["sizes"]
# 2 ms: the endocardium excited at 1 ms while the cavity fills, the solid at 1 and 2 ms,
# the EP on the solid's mesh
SHORT = config.merge(TINY, {"time": {"mech_every": 20, "duration": 2.0},
                            "stimulus": {"at_ms": 1.0}, "ep": {"refinement": 0}})
LV = config.from_dict(TINY).mesh.geometry()
FILE_MESH = {"kind": "file", "path": "lv.msh", "endocardium": "endo", "epicardium": "epi"}


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """``lv.msh`` (the shipped ventricle's gmsh model, written where mefx finalises gmsh)
    and ``fibres.npz`` (its helix rule at the P2 nodes: points, f0, s0, n0)."""
    import dolfinx
    import gmsh

    assert LV == LeftVentricle(h=0.4, order=2)
    out = tmp_path_factory.mktemp("ventricle")
    finalize = gmsh.finalize

    def write_then_finalize():
        gmsh.write(str(out / "lv.msh"))
        finalize()

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(gmsh, "finalize", write_then_finalize)
        domain = LV.domain()
    V2 = dolfinx.fem.functionspace(domain.mesh, ("Lagrange", 2))
    x = V2.tabulate_dof_coordinates()
    f, s, n = LV.fibres().arrays(x)
    np.savez(out / "fibres.npz", points=x, f0=f, s0=s, n0=n)
    return out


def file_scenario(folder, over=None, **mesh):
    """SHORT with its ``[mesh]`` the file's (``mesh`` over FILE_MESH), ``over`` merged."""
    data = {**config.merge(SHORT, over or {}), "mesh": {**FILE_MESH, **mesh}}
    return config.from_dict(data, "test", folder=folder)


def test_the_cavity_is_the_endocardium_closed_by_the_base_plane(folder):
    """V0 of the file = the smooth cavity's closed form to the mesh's error, = the
    built-in ventricle's meshed V0 to round-off; the beat's windkessel is scaled to it."""
    from mefx.geometry.ventricle import cavity_volume

    sc = file_scenario(folder)
    ventricle = sc.mesh.geometry()
    v0 = ventricle.cavity_volume()
    closed = LV.cavity_volume()
    assert abs(v0 - closed) <= 1e-3 * closed                 # measured 5.7e-4
    assert abs(v0 - closed) > 1e-6 * closed                  # a mesh's volume, not the formula
    assert v0 == pytest.approx(cavity_volume(LV.domain()), rel=1e-12)
    setup = sc.setup()
    assert setup.ventricle == ventricle
    assert setup.circ().windkessel == Windkessel().scaled(v0 / 120.0)   # the default, to V0


def _angles(a, b):
    a = a.x.array.reshape(-1, 3)
    return np.degrees(np.arccos(np.clip(np.abs((a * b).sum(1)), 0, 1)))


def test_the_rules_fibres_are_the_ventricles_on_its_surfaces(folder):
    """At the P2 nodes of the endocardium and the epicardium (ρ > 0.2 cm): f0 and s0 of
    the Laplace–helix rule within 8° and 10° of the built-in rule's (measured 6.9° and
    8.3°, means 1.0° and 1.5°); the wall coordinate 0 and 1 there; f0, s0, n0 orthonormal."""
    import dolfinx

    ventricle = file_scenario(folder, fibres={"kind": "rule", "helix_deg": [60.0, -60.0]}
                              ).mesh.geometry()
    domain = ventricle.domain()
    V2 = dolfinx.fem.functionspace(domain.mesh, ("Lagrange", 2))
    f, s, n = ventricle.fibres(domain).build(V2)
    x = V2.tabulate_dof_coordinates()
    rule = LV.fibres()
    t_lv = rule.wall_coordinate(x)
    endo, epi = t_lv < 1e-9, t_lv > 1 - 1e-9
    assert endo.sum() > 100 and epi.sum() > 100
    surface = (endo | epi) & (np.hypot(x[:, 0], x[:, 1]) > 0.2)
    f_lv, s_lv, _ = rule.arrays(x)
    for got, ref, most in ((f, f_lv, 8.0), (s, s_lv, 10.0)):
        angle = _angles(got, ref)[surface]
        assert angle.max() <= most and angle.mean() <= 2.0, (angle.max(), angle.mean())
    F, S, N = (v.x.array.reshape(-1, 3) for v in (f, s, n))
    np.testing.assert_allclose(np.einsum("ij,ij->i", F, S), 0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(np.cross(F, S) - N, axis=1), 0, atol=1e-12)
    # the rule's wall coordinate: 0 on the endocardium, 1 on the epicardium
    t = ventricle.fibres(domain).field.wall_coordinate
    V1 = t.function_space
    for region, value in (("endocardium", 0.0), ("epicardium", 1.0)):
        dofs = domain.region_dofs(V1, region)
        np.testing.assert_allclose(t.x.array[dofs], value, atol=1e-12)


def test_the_fibres_reach_the_refined_ep_mesh_unchanged_at_the_solids_nodes(folder):
    """On the EP's mesh refined once (ep.refinement 1), the file's fibres are the solid
    mesh's P2 field interpolated: at the fine nodes that are P2 nodes of the solid's mesh
    (its vertices and edge nodes) they are the file's vectors (to the point search's
    1e-6)."""
    import dolfinx
    from scipy.spatial import cKDTree

    from mefx.geometry.nested import refine

    ventricle = file_scenario(folder, fibres={"kind": "file", "path": "fibres.npz"}
                              ).mesh.geometry()
    domain = ventricle.domain()
    field = ventricle.fibres(domain)
    fine = refine(domain, 1).fine
    V2 = dolfinx.fem.functionspace(fine.mesh, ("Lagrange", 2))
    f = field.build(V2)[0].x.array.reshape(-1, 3)
    x = V2.tabulate_dof_coordinates()
    with np.load(folder / "fibres.npz") as data:
        points, f_file = data["points"], data["f0"]
    dist, idx = cKDTree(points).query(x)
    same = dist < 1e-12
    assert same.sum() == len(points)                         # every solid node is a fine node
    np.testing.assert_allclose(f[same], f_file[idx[same]], atol=1e-6)


def _beat(scenario):
    with Beat(scenario.setup()) as beat:
        out = beat.run()
        assert out["stopped"] is None, out["stopped"]
        return (out["record"], beat.sim.u.x.array.copy(),
                beat.coupling.solid.displacement().x.array.copy())


@pytest.fixture(scope="module")
def built_in_beat():
    return _beat(config.from_dict(SHORT))


def test_a_beat_from_the_file_is_the_beat_of_the_built_in_ventricle(folder, built_in_beat):
    """The file with the file's fibres: the same records, V and u to 1e-10 (the same mesh,
    regions and fibres through another path); the cavity filled and the wall excited."""
    record, v, u = _beat(file_scenario(folder, fibres={"kind": "file",
                                                       "path": "fibres.npz"}))
    ref_record, ref_v, ref_u = built_in_beat
    assert len(record) == len(ref_record) == 3
    assert record[-1]["cavity_volume_mL"] > 1.2 * record[0]["cavity_volume_mL"]
    assert v.max() > -20.0                                    # excited: at rest −85 mV
    for row, ref in zip(record, ref_record):
        assert row.keys() == ref.keys()
        for key, value in ref.items():
            if isinstance(value, float):
                assert row[key] == pytest.approx(value, rel=1e-10, abs=1e-12), key
    assert np.abs(v - ref_v).max() <= 1e-10
    assert np.abs(u - ref_u).max() <= 1e-10


def test_a_run_with_the_rules_fibres_fills_as_the_built_in_ventricle(folder, built_in_beat,
                                                                    tmp_path):
    """The scenario run as ``mefx run`` runs it (the runner: preflight, the shipped
    scenario's outputs and analysis) with the Laplace–helix fibres, which differ from the
    built-in rule's inside the wall: the filled volume within 0.5 % (measured 0.27 %) of
    the built-in ventricle's, not equal (> 1e-4); the rule without its angles (0°, 0°)
    fills more than 0.5 % apart."""
    from mefx import runner
    from mefx.beat.problem import BeatProblem

    summary = runner.run(BeatProblem(file_scenario(folder)), tmp_path / "out",
                         show_progress=False)
    assert summary.get("stopped") is None, summary.get("stopped")
    assert (tmp_path / "out" / "summary.json").is_file()
    volume = summary["mechanics"]["record"][-1]["cavity_volume_mL"]
    ref = built_in_beat[0][-1]["cavity_volume_mL"]
    assert volume == pytest.approx(ref, rel=5e-3)
    assert volume != pytest.approx(ref, rel=1e-4)


@pytest.mark.parametrize("mesh, message", [
    ({"h": 0.4}, "mesh.h: unknown field; allowed: kind, path, unit"),
    ({"path": "none.msh"}, "mesh.path .*none.msh is not a file"),
    ({"path": "fibres.npz"}, r"mesh.path .*fibres.npz: a mesh file must be one of .msh, .xdmf"),
    ({"unit": "kg"}, "mesh.unit 'kg' is not a length"),
    ({"fibres": {"kind": "rule", "path": "fibres.npz"}}, "mesh.fibres.path must not be given"),
    ({"fibres": {"kind": "file"}}, "mesh.fibres.path must be given"),
    ({"fibres": {"kind": "file", "path": "short.npz"}},
     r"mesh.fibres.path .*short.npz: f0 holds 9 vectors, points 10: one vector per point"),
    ({"fibres": {"helix_deg": [200.0, 0.0]}},
     r"mesh.fibres.helix_deg\[0\] must be an angle within ±180°, got 200.0$"),
])
def test_bad_mesh_tables_are_refused_naming_the_key(folder, mesh, message):
    np.savez(folder / "short.npz", points=np.zeros((10, 3)), f0=np.ones((9, 3)))
    with pytest.raises(ScenarioError, match=message):
        file_scenario(folder, **mesh)


@pytest.mark.parametrize("over, message", [
    ({"stimulus": {"excite": "wall-apex-to-base"}},
     "stimulus.excite: a ventricle from a file is excited on its endocardium"),
    ({"cavity": [{"region": "base"}]}, "cavity.0..region: the cavity of a ventricle from a file"),
])
def test_rules_across_sections_are_refused_naming_the_key(folder, over, message):
    with pytest.raises(ScenarioError, match=message):
        file_scenario(folder, over)


def test_a_missing_region_names_it_and_the_regions_the_file_has(folder):
    ventricle = file_scenario(folder, epicardium="outer").mesh.geometry()
    with pytest.raises(GeometryError, match=r"no region 'outer' for the epicardium "
                       r"\(mesh.epicardium\); the file's regions: base, endo, epi, wall$"):
        ventricle.cavity_volume()
    # the file's regions are named endo, epi: the defaults are not there
    with pytest.raises(GeometryError, match="no region 'endocardium' for the endocardium"):
        VentricleFile(MeshFile(str(folder / "lv.msh"))).domain()


def test_a_fibre_file_of_the_wrong_size_is_refused(folder):
    """Vectors at every other P2 node: fewer points than the nodes the solid takes them at."""
    with np.load(folder / "fibres.npz") as data:
        x, f = data["points"], data["f0"]
    np.savez(folder / "half.npz", points=x[::2], f0=f[::2])
    ventricle = file_scenario(folder, fibres={"kind": "file", "path": "half.npz"}
                              ).mesh.geometry()
    with pytest.raises(GeometryError, match=rf"mesh.fibres.path: .*half.npz holds "
                       rf"{len(x[::2])} points, the mesh {len(x)} P2 nodes"):
        ventricle.fibres(ventricle.domain())


def _retagged(folder, name, move):
    """The file ventricle written as XDMF with its facet tags, ``move(midpoints, values,
    ids)`` changing some: the regions endocardium, epicardium, base (and other, value 9,
    where a facet carries it)."""
    import dolfinx
    from dolfinx.io import XDMFFile
    from mpi4py import MPI

    domain = VentricleFile(MeshFile(str(folder / "lv.msh")), "endo", "epi").domain()
    mesh, tags = domain.mesh, domain.tags[2]
    values = tags.values.copy()
    ids = {k: domain.regions[k][1][0] for k in ("endocardium", "epicardium", "base")}
    move(dolfinx.mesh.compute_midpoints(mesh, 2, tags.indices), values, ids)
    out = dolfinx.mesh.meshtags(mesh, 2, tags.indices, values)
    out.name = "facets"
    path = folder / f"{name}.xdmf"
    with XDMFFile(MPI.COMM_WORLD, str(path), "w") as f:
        f.write_mesh(mesh)
        f.write_meshtags(out, mesh.geometry)
    other = (("other", 9),) if (values == 9).any() else ()
    return VentricleFile(MeshFile(str(path), facet_tags="facets",
                                  facet_regions=(*ids.items(), *other)))


def test_a_cavity_the_base_does_not_close_is_refused(folder):
    """The endocardium's upper half retagged: its rim at the equator, 0.5 cm below the
    base's plane; the base with a band of epicardium: not planar."""
    def open_endocardium(mid, values, ids):
        values[(values == ids["endocardium"]) & (mid[:, 2] > 0.0)] = 9

    def bent_base(mid, values, ids):
        values[(values == ids["epicardium"]) & (mid[:, 2] > 0.2)] = ids["base"]

    with pytest.raises(GeometryError, match=r"the cavity is not closed: the endocardium's "
                       r"open rim reaches 0.\d+ cm off the base's plane"):
        _retagged(folder, "open", open_endocardium).cavity_volume()
    with pytest.raises(GeometryError, match=r"the base is not planar \(0.\d+ cm off"):
        _retagged(folder, "bent", bent_base).cavity_volume()
    # as written (all tags kept), the XDMF ventricle is closed, with the .msh's volume
    same = _retagged(folder, "same", lambda mid, values, ids: None)
    assert same.cavity_volume() == pytest.approx(
        file_scenario(folder).mesh.geometry().cavity_volume(), rel=1e-12)


def test_the_docs_example_is_a_beat_file_that_reads(folder, tmp_path):
    """The TOML of docs/ventricle.rst's "Your own ventricle", beside a copy of lv.msh (and
    of the fibres, for its commented-out file variant), validates as written."""
    import shutil

    text = (ROOT / "docs" / "ventricle.rst").read_text()
    block = text.split("relative to the beat file::\n\n", 1)[1]
    lines = []
    for line in block.splitlines():
        if line and not line.startswith("    "):
            break
        lines.append(line[4:])
    shutil.copy(folder / "lv.msh", tmp_path / "my-lv.msh")
    shutil.copy(folder / "fibres.npz", tmp_path / "my-fibres.npz")
    example = "\n".join(lines)
    (tmp_path / "mine.toml").write_text(example)
    sc = config.load(tmp_path / "mine.toml")
    assert (sc.mesh.kind, sc.mesh.path) == ("file", str(tmp_path / "my-lv.msh"))
    assert (sc.mesh.unit, sc.mesh.endocardium, sc.mesh.fibres.kind) == ("mm", "endo", "rule")
    variant = example.replace('kind = "rule"', "").replace("# kind", "kind").replace(
        "# path", "path")
    (tmp_path / "mine.toml").write_text(variant)
    assert config.load(tmp_path / "mine.toml").mesh.fibres.path == str(tmp_path /
                                                                        "my-fibres.npz")
