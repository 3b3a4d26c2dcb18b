"""Time series for ParaView: ADIOS2 VTX (``.bp`` folders, opened by ParaView ≥ 5.9)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

import dolfinx


MESHES = ("reference", "deformed")
"""How :class:`FieldWriter` writes a mesh that moves (with mechanics): ``reference``, the
reference mesh X once with the displacement u beside the fields (x = X + u; ParaView's
Warp By Vector on u, scale factor 1, shows the deformed state); ``deformed``, every frame
on the moving mesh x = X + u (its geometry and cells again in each frame)."""


class FieldWriter:
    """Observer writing the named P1 fields every ``interval`` ms (and at the start). The
    mesh is written once, in the first frame; with mechanics the displacement ``u`` is
    written beside the fields (names: :mod:`mefx.io.names`) and, with ``mesh =
    "deformed"``, every frame is on the deformed mesh x = X + u instead (:data:`MESHES`).
    On curved cells (a P2 geometry) the P1 fields are written at their dofs, the vertices:
    ParaView shows straight cells through the (deformed) vertices."""

    category = "output"

    def __init__(self, path: Path, names: tuple[str, ...] = ("V",), interval: float = 1.0,
                 mesh: str = "reference"):
        if mesh not in MESHES:
            raise ValueError(f"FieldWriter mesh: {mesh!r} is not one of {MESHES}")
        self.path, self.names, self.interval, self.mesh = Path(path), tuple(names), interval, mesh
        self._writer = None

    def start(self, sim):
        funcs = sim.output_functions(self.names)
        fb = sim.feedback
        self._feedback, self._deformed = fb, None
        if fb is not None:
            funcs.append(fb.ep_displacement)
            if self.mesh == "deformed":
                self._deformed = DeformedGeometry(fb.ep_displacement)
        policy = dolfinx.io.VTXMeshPolicy.update if self._deformed is not None \
            else dolfinx.io.VTXMeshPolicy.reuse
        self._writer = dolfinx.io.VTXWriter(sim.comm, self.path, funcs, engine="BP4",
                                            mesh_policy=policy)
        self._every = max(1, int(round(self.interval / sim.dt)))
        self.frames = 0
        self._write(sim)

    def _write(self, sim):
        if self._feedback is None:
            self._writer.write(sim.t)
        elif self._deformed is None:
            self._feedback.refresh_output()
            self._writer.write(sim.t)
        else:
            self._feedback.refresh_output()
            with self._deformed:
                self._writer.write(sim.t)
        self.frames += 1

    def after_step(self, sim):
        if sim.n % self._every == 0:
            self._write(sim)

    def finish(self, sim):
        self._writer.close()
        fb = self._feedback
        geometry = ("reference (written once)" if fb is None else
                    "deformed" if self._deformed is not None else
                    "reference (written once); deformed x = X + u: warp by u, scale 1")
        return {"fields" if self.path.name == "fields.bp" else f"fields:{self.path.name}": {
            "path": self.path.name, "format": "VTX (ADIOS2 BP4)", "frames": self.frames,
            "interval_ms": self.interval,
            "names": [*self.names, *([fb.ep_displacement.name] if fb is not None else [])],
            "geometry": geometry}}


def write_static(path: Path, functions) -> None:
    """One frame of fields that do not change during a run (the fibres), for ParaView."""
    functions = list(functions)
    mesh = functions[0].function_space.mesh
    with dolfinx.io.VTXWriter(mesh.comm, Path(path), functions, engine="BP4") as writer:
        writer.write(0.0)


class DeformedGeometry:
    """Moves the mesh geometry to x = X + φ(X) for the duration of a ``with`` block (to
    write fields on the deformed slab), and back to X afterwards.

    φ is a P1 vector field on the mesh. On straight cells (a P1 geometry) each geometry
    node is a vertex and gets φ at its dof; on curved cells (a P2 geometry: the
    lv-ellipsoid's ``order = 2``) φ is interpolated onto the geometry's own element, whose
    dofs are the geometry nodes cell by cell, so an edge's middle node moves with the
    P1 φ there (the mean of its vertices' φ).
    """

    def __init__(self, displacement: dolfinx.fem.Function):
        self.phi = displacement
        mesh = displacement.function_space.mesh
        self.x = mesh.geometry.x
        self.gdim = mesh.geometry.dim
        self._on_nodes = None
        space = displacement.function_space
        if mesh.geometry.cmaps[0].degree != 1:
            coordinate = mesh.ufl_domain().ufl_coordinate_element()
            self._on_nodes = dolfinx.fem.Function(dolfinx.fem.functionspace(mesh, coordinate))
            space = self._on_nodes.function_space
        dofmap = space.dofmap.list
        geo = mesh.geometry.dofmaps[0]
        if dofmap.shape != geo.shape:
            raise ValueError(f"DeformedGeometry: {space.ufl_element()} does not sit on the "
                             f"geometry nodes ({dofmap.shape[1]} dofs a cell, "
                             f"{geo.shape[1]} nodes)")
        self.geo_to_dof = np.empty(len(self.x), dtype=np.int64)
        self.geo_to_dof[geo.reshape(-1)] = dofmap.reshape(-1)
        self._reference = self.x[:, : self.gdim].copy()

    def __enter__(self):
        phi = self.phi
        if self._on_nodes is not None:
            self._on_nodes.interpolate(phi)
            phi = self._on_nodes
        shift = phi.x.array.reshape(-1, self.gdim)[self.geo_to_dof]
        self.x[:, : self.gdim] = self._reference + shift
        return self

    def __exit__(self, *exc):
        self.x[:, : self.gdim] = self._reference


def write_state(path: Path, displacement: dolfinx.fem.Function, functions, t: float = 0.0) -> None:
    """One frame of P1 fields on the deformed slab (VTX), plus the displacement itself."""
    mesh = displacement.function_space.mesh
    with DeformedGeometry(displacement):
        with dolfinx.io.VTXWriter(mesh.comm, Path(path), [displacement, *functions],
                                  engine="BP4") as writer:
            writer.write(t)


def read_fields(path: Path, names: tuple[str, ...] | None = None) -> list[dict]:
    """Read a VTX time series written by :class:`FieldWriter` back (on one process).

    Returns one dict per frame: ``t`` (ms), ``coords`` (nodes, 3) of the geometry the
    frame was written on and each field as an array (nodes,) or (nodes, components),
    blocks of all writing ranks concatenated in rank order (ghost nodes dropped, so every
    node appears once). With mechanics ``coords`` is the reference mesh X and the deformed
    one is ``coords + frame["u"]`` (u has 3 components here too); a file written with
    ``[output] mesh = "deformed"`` has the deformed mesh in ``coords`` already. Needs the
    ``adios2`` package.
    """
    import adios2

    frames = []
    with adios2.FileReader(str(path)) as f:
        variables = f.available_variables()
        skip = {"NumberOfEntities", "NumberOfNodes", "connectivity", "geometry", "step", "types",
                "vtkGhostType", "vtkOriginalPointIds"}
        wanted = [n for n in variables if n not in skip] if names is None else list(names)
        missing = [n for n in wanted if n not in variables]
        if missing:
            raise KeyError(f"{path}: no field(s) {missing}; it has "
                           f"{sorted(set(variables) - skip)}")
        geometry_steps = f.all_blocks_info("geometry")
        blocks = len(geometry_steps[0])

        def has_geometry(step):
            return step < len(geometry_steps) and len(geometry_steps[step]) > 0

        for step in range(f.num_steps()):
            src = step if has_geometry(step) else 0

            def read(name, step=step, src=src):
                step = src if name in ("geometry", "vtkGhostType") else step
                return [f.read(name, step_selection=[step, 1], block_id=b) for b in range(blocks)]

            if step == 0 or has_geometry(step):     # a mesh that does not move: written once
                owned = [g.reshape(-1) == 0 for g in read("vtkGhostType")]
                coords = np.concatenate([g[o] for g, o in zip(read("geometry"), owned)])
            t = np.atleast_1d(f.read("step", step_selection=[step, 1]))[0]
            frame = {"t": float(t), "coords": coords}
            for name in wanted:
                parts = [a[o] for a, o in zip(read(name), owned)]
                data = np.concatenate(parts)
                frame[name] = data[:, 0] if data.ndim == 2 and data.shape[1] == 1 else data
            frames.append(frame)
    return frames
