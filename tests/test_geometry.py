"""Geometries a scenario names: boxes with named boundaries, gmsh and XDMF files with their
tags and units, fibre fields; the same physics whatever the source of the mesh."""

import json

import numpy as np
import pytest
from mpi4py import MPI
from scipy.spatial import cKDTree

import dolfinx
from conftest import assert_scenario_rejected, mefx_cmd
from mefx.analysis.activation import ActivationTimes
from mefx.coupling import ElectroSetup, Simulation
from mefx.geometry import Block, GeometryError, MeshFile, Slab
from mefx.geometry.fibres import ConstantFibres, FibreFile, RotatingFibres
from mefx.monodomain import LinearSolver
from mefx.stimulus import Box, Stimulus, Tagged
from mefx.tissue import FibreDiffusion, Tissue

SIDES = (0.6, 0.3, 0.2)     # cm


def write_box_msh(path, scale=1.0, h=0.05, groups=True):
    """A gmsh box of SIDES × scale with the physical groups tissue (volume), stim (x = 0)
    and far (x = max)."""
    import gmsh

    gmsh.initialize(interruptible=False)
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add("box")
    gmsh.model.occ.addBox(0, 0, 0, *(s * scale for s in SIDES))
    gmsh.model.occ.synchronize()
    if groups:
        gmsh.model.addPhysicalGroup(3, [1], 1, name="tissue")
        for tag, x, name in ((10, 0.0, "stim"), (11, SIDES[0] * scale, "far")):
            faces = [t for d, t in gmsh.model.getEntities(2)
                     if abs(gmsh.model.occ.getCenterOfMass(2, t)[0] - x) < 1e-9 * scale]
            gmsh.model.addPhysicalGroup(2, faces, tag, name=name)
    gmsh.option.setNumber("Mesh.MeshSizeMax", h * scale)
    gmsh.option.setNumber("Mesh.MeshSizeMin", h * scale)
    gmsh.model.mesh.generate(3)
    gmsh.write(str(path))
    gmsh.finalize()
    return path


def scaled_copy(src, dst, factor):
    """The same mesh, node for node, with its coordinates × factor."""
    import gmsh

    gmsh.initialize(interruptible=False)
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.merge(str(src))
    gmsh.model.mesh.affineTransform([factor, 0, 0, 0, 0, factor, 0, 0, 0, 0, factor, 0])
    gmsh.write(str(dst))
    gmsh.finalize()
    return dst


def activation(geometry, stimulus_region, t_end=40.0, tissue=None, dt=0.1):
    diffusion = FibreDiffusion(tissue, ConstantFibres()) if tissue else 1e-3
    setup = ElectroSetup(geometry=geometry, diffusion=diffusion, dt=dt,
                         stimuli=(Stimulus(stimulus_region, 0.0, 2.0, 2.0),),
                         solver=LinearSolver("cg", 1e-12))
    with Simulation(setup) as sim:
        act = ActivationTimes()
        sim.run(t_end, [act])
        return sim.gatherer.coords, act.map, sim


def test_boxes_name_their_boundary_planes():
    slab = Slab(1.0, 0.5, 4, 2).domain()
    V = dolfinx.fem.functionspace(slab.mesh, ("Lagrange", 1))
    assert sorted(slab.regions) == ["bottom", "left", "right", "top"]
    x = V.tabulate_dof_coordinates()
    assert np.allclose(x[slab.region_dofs(V, "right"), 0], 1.0) and len(slab.region_dofs(V, "right")) == 3
    block = Block(0.4, 0.3, 0.2, 4, 3, 2).domain()
    W = dolfinx.fem.functionspace(block.mesh, ("Lagrange", 1))
    y = W.tabulate_dof_coordinates()
    for name, axis, at, count in (("x0", 0, 0.0, 4 * 3), ("y1", 1, 0.3, 5 * 3), ("z1", 2, 0.2, 5 * 4)):
        dofs = block.region_dofs(W, name)
        assert len(dofs) == count and np.allclose(y[dofs, axis], at)
    with pytest.raises(GeometryError, match="no region 'left' in the 0.4 × 0.3 × 0.2 cm block; "
                                            "its regions: x0, x1, y0, y1, z0, z1"):
        block.region("left")


def test_a_gmsh_mesh_in_mm_runs_as_the_same_mesh_in_cm(tmp_path):
    """The unit scales the coordinates and nothing else: the same activation, node by node."""
    cm = MeshFile(str(write_box_msh(tmp_path / "cm.msh")), "cm")
    mm = MeshFile(str(scaled_copy(cm.path, tmp_path / "mm.msh", 10.0)), "mm")
    x1, t1, sim = activation(cm, Tagged("stim"))
    assert sorted(sim.domain.regions) == ["far", "stim", "tissue"]
    x2, t2, _ = activation(mm, Tagged("stim"))
    i = cKDTree(x1).query(x2)[1]
    assert np.abs(x1[i] - x2).max() < 1e-12
    assert np.isfinite(t1).all() and np.abs(t1[i] - t2).max() < 1e-9


def test_a_tagged_stimulus_on_a_gmsh_box_conducts_as_on_the_structured_block(tmp_path):
    """The planar front from the x = 0 face: the same speed on an unstructured gmsh mesh
    and on dolfinx's block at the same h, within the mesh error (measured 1.5 %)."""
    speeds = []
    for geometry, region in ((MeshFile(str(write_box_msh(tmp_path / "b.msh", h=0.025))), Tagged("stim")),
                             (Block.with_spacing(*SIDES, 0.025), Tagged("x0"))):
        x, t, _ = activation(geometry, region)
        mid = (x[:, 0] > 0.2) & (x[:, 0] < 0.45)
        speeds.append(np.polyfit(t[mid], x[mid, 0], 1)[0] * 10)        # m/s
    print(speeds)
    assert 0.3 < speeds[1] < 0.6
    assert abs(speeds[0] / speeds[1] - 1) < 0.04


def test_an_xdmf_mesh_with_tags_is_the_block_it_was_written_from(tmp_path):
    block = Block(0.4, 0.2, 0.1, 8, 4, 2)
    domain = block.domain(MPI.COMM_WORLD)
    path = tmp_path / "block.xdmf"
    with dolfinx.io.XDMFFile(MPI.COMM_WORLD, str(path), "w") as f:
        f.write_mesh(domain.mesh)
        tags = domain.tags[2]
        tags.name = "boundaries"
        f.write_meshtags(tags, domain.mesh.geometry)
    geometry = MeshFile(str(path), facet_tags="boundaries", facet_regions=(("left face", 1),))
    x1, t1, _ = activation(block, Tagged("x0"), t_end=20)
    x2, t2, _ = activation(geometry, Tagged("left face"), t_end=20)
    i = cKDTree(x1).query(x2)[1]
    assert np.abs(x1[i] - x2).max() < 1e-12 and np.abs(t1[i] - t2).max() < 1e-9
    with pytest.raises(GeometryError, match=r"no tags grid 'cells' \(mesh.cell_tags\)"):
        MeshFile(str(path), cell_tags="cells").domain()
    with pytest.raises(GeometryError, match="region 'stim': no entity of 'boundaries' carries the value 9"):
        MeshFile(str(path), facet_tags="boundaries", facet_regions=(("stim", 9),)).domain()


def test_hexahedra_and_tetrahedra_give_one_speed():
    speeds = []
    for cell in ("tetrahedron", "hexahedron"):
        x, t, _ = activation(Block.with_spacing(*SIDES, 0.025, cell), Tagged("x0"))
        mid = (x[:, 0] > 0.2) & (x[:, 0] < 0.45)
        speeds.append(np.polyfit(t[mid], x[mid, 0], 1)[0] * 10)
    print(speeds)
    assert abs(speeds[0] / speeds[1] - 1) < 0.03


def test_the_fibre_rule_turns_the_tensor_through_the_wall():
    """D at each node against σ_t I + (σ_l − σ_t) f f^T with f at the angle of the rule."""
    rule = RotatingFibres("z", (0.0, 0.2), (60.0, -60.0))
    t = Tissue(sigma_l=2e-3, sigma_t=5e-4)
    domain = Block(0.2, 0.2, 0.2, 2, 2, 4).domain()
    V = dolfinx.fem.functionspace(domain.mesh, ("Lagrange", 1))
    f0, s0, n0 = rule.build(V)
    x = V.tabulate_dof_coordinates()
    alpha = np.deg2rad(60.0 - 120.0 * x[:, 2] / 0.2)
    f = f0.x.array.reshape(-1, 3)
    assert np.allclose(f, np.column_stack([np.cos(alpha), np.sin(alpha), 0 * alpha]), atol=1e-14)
    s, n = s0.x.array.reshape(-1, 3), n0.x.array.reshape(-1, 3)
    assert np.allclose(np.einsum("ij,ij->i", f, s), 0) and np.allclose(n, [0, 0, 1])
    # D at each cell centroid: the formula on the interpolated, renormalised vectors
    dofs = V.dofmap.list
    centroid = np.full((1, 3), 0.25)
    for tissue in (t, Tissue(sigma_l=2e-3, sigma_t=5e-4, sigma_n=1e-4)):
        D, fields = FibreDiffusion(tissue, rule).on_mesh(V)
        assert set(fields) == {"f0", "s0", "n0"}
        cells = np.arange(len(dofs), dtype=np.int32)
        got = dolfinx.fem.Expression(D, centroid).eval(domain.mesh, cells).reshape(-1, 3, 3)
        unit = [(lambda v: v / np.linalg.norm(v, axis=1, keepdims=True))(a[dofs].mean(axis=1))
                for a in (f, s, n)]
        fc, sc, nc = unit
        outer = lambda a: np.einsum("ci,cj->cij", a, a)  # noqa: E731
        if tissue.sigma_n is None:
            want = tissue.d_t * np.eye(3) + (tissue.d_l - tissue.d_t) * outer(fc)
        else:
            want = tissue.d_l * outer(fc) + tissue.d_t * outer(sc) + tissue.d_n * outer(nc)
        assert np.abs(got - want).max() < 1e-14 * tissue.d_l


def test_a_fibre_file_is_matched_by_position_and_must_cover_the_mesh(tmp_path):
    rule = RotatingFibres("z", (0.0, 0.2), (60.0, -60.0))
    domain = Block(0.2, 0.2, 0.2, 2, 2, 4).domain()
    V = dolfinx.fem.functionspace(domain.mesh, ("Lagrange", 1))
    x = V.tabulate_dof_coordinates()
    order = np.random.default_rng(1).permutation(len(x))        # any order, another unit
    f, s, n = rule.arrays(x)
    np.savez(tmp_path / "fibres.npz", points=10 * x[order], f0=3 * f[order], s0=s[order], n0=n[order])
    read = FibreFile(str(tmp_path / "fibres.npz"), scale=0.1).build(V)
    for a, b in zip(read, rule.build(V)):
        assert np.allclose(a.x.array, b.x.array, atol=1e-14)
    np.savez(tmp_path / "half.npz", points=x[x[:, 2] < 0.1], f0=f[x[:, 2] < 0.1])
    with pytest.raises(GeometryError, match="has no point within 1e-06 cm of the node"):
        FibreFile(str(tmp_path / "half.npz")).build(V)


MSH_SCENARIO = """
[mesh]
kind = "file"
path = "{path}"
unit = "mm"
[time]
dt = 0.1
duration = 5
[output]
fields = false
[[stimulus]]
region = "tagged"
name = "{name}"
"""


def test_bad_geometry_input_is_one_line_naming_the_field(tmp_path):
    msh = write_box_msh(tmp_path / "box.msh", scale=10.0)
    assert_scenario_rejected(tmp_path, MSH_SCENARIO.format(path=msh, name="apex"),
                             "stimulus[0].name: no region 'apex' in box.msh; its regions: far, stim, tissue")
    bare = write_box_msh(tmp_path / "bare.msh", groups=False)
    assert_scenario_rejected(tmp_path, MSH_SCENARIO.format(path=bare, name="stim"),
                             "no physical group of dimension 3")
    assert_scenario_rejected(tmp_path, MSH_SCENARIO.format(path=tmp_path / "none.msh", name="stim"),
                             "none.msh: no such mesh file")
    assert_scenario_rejected(tmp_path, MSH_SCENARIO.format(path=msh, name="stim").replace('"mm"', '"ms"'),
                             "mesh: unit 'ms' is not a length")
    assert_scenario_rejected(tmp_path, MSH_SCENARIO.format(path=msh, name="stim")
                             + '[[stimulus]]\nregion = "strip"\n',
                             "stimulus[1]: a strip is drawn on the slab; on a file mesh use box, ball or tagged")
    assert_scenario_rejected(tmp_path, MSH_SCENARIO.format(path=msh, name="stim").replace('"file"', '"sphere"'),
                             "mesh: kind must be one of 'slab', 'box', 'file'")
    assert_scenario_rejected(tmp_path, '[mesh]\nkind = "box"\nsize = [1, 1, 1]\nh = 0.3\n',
                             "mesh: spacing 0.3 does not divide the side 1")


@pytest.mark.mpi
def test_a_gmsh_run_activates_alike_on_one_and_two_ranks(tmp_path):
    msh = write_box_msh(tmp_path / "box.msh", scale=10.0)
    path = tmp_path / "s.toml"
    path.write_text(MSH_SCENARIO.format(path=msh, name="stim").replace("duration = 5", "duration = 25")
                    + '[analysis]\nactivation_threshold = 0.5\n')
    maps = {}
    for ranks in (1, 2):
        out = tmp_path / f"out{ranks}"
        r = mefx_cmd("run", path, "--out", out, "--json", ranks=ranks)
        assert r.returncode == 0, r.stderr
        summary = json.loads(r.stdout.strip().splitlines()[-1])
        assert summary["ranks"] == ranks and summary["geometry"] == "box.msh"
        d = np.load(out / "activation.npz")
        maps[ranks] = d["coords"], d["activation_ms"]
    (x1, t1), (x2, t2) = maps[1], maps[2]
    i = cKDTree(x1).query(x2)[1]
    assert np.abs(x1[i] - x2).max() < 1e-12
    assert np.isfinite(t1).all() and np.abs(t1[i] - t2).max() < 1e-8
