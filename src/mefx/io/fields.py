"""Time series for ParaView: ADIOS2 VTX (``.bp`` folders, opened by ParaView ≥ 5.9)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

import dolfinx


PRECISIONS = ("single", "double")
"""How :class:`FieldWriter` writes the fields' values: ``single`` (float32, the default)
or ``double`` (float64). float32 rounds each value to a relative 2⁻²⁴ ≈ 6e-8: V in mV to
~6e-6 mV, u of a millimetre to ~1e-8 cm; the node coordinates (dolfinx computes them in
float32 from the reference nodes: a few roundings) of a 6.2 cm slab to ~7e-7 cm. The
solid's Newton stops at a relative 1e-6 of its residual and the EP's Krylov solve at a
relative 1e-8, so what float32 drops lies below what the solvers resolve.
final.npz and the checkpoints stay double whatever this says."""

DEFAULT_MECHANICS: tuple[str, ...] = ()
"""What ``[output] fields = true`` writes beside V with mechanics: nothing but the
displacement u (written whatever is named), so that a 4 s, 40 x 40 coupled slab's
fields.bp at the 2 ms default stays under 100 MB. Per node and frame, in float32, a scalar
costs 4 bytes, u 12 (three components, z = 0 on a slab) and the node ids and ghost flags
that dolfinx's VTXWriter writes in every frame 9 more: that slab (1681 nodes, 2001 frames)
writes 86.6 MB with V and u, 100.5 MB with T_a beside them, 114.4 MB with λ too, 170.1 MB
with all seven fields (305.0 MB in double); ``benchmarks/fields_size.py`` measures these.
T_a, λ = abs(F f0), J = det F, p and the eigenvalues of D are one name away
(``fields = "all"`` or a list); λ and J also follow from u (ParaView's Gradient)."""

MESHES = ("reference", "deformed")
"""How :class:`FieldWriter` writes a mesh that moves (with mechanics): ``reference``, the
reference mesh X once with the displacement u beside the fields (x = X + u; ParaView's
Warp By Vector on u, scale factor 1, shows the deformed state); ``deformed``, every frame
on the moving mesh x = X + u (its geometry and cells again in each frame)."""


class EPFields:
    """What :class:`FieldWriter` writes by default: the run's named P1 fields on the EP's
    mesh (:meth:`mefx.coupling.Simulation.output_functions`) and, with mechanics, the
    displacement ``u`` carried there (``displacement``; None without mechanics)."""

    mesh_name = "EP"

    def __init__(self, sim, names: tuple[str, ...]):
        self._feedback = fb = sim.feedback
        self.functions = sim.output_functions(names)
        self.displacement = None if fb is None else fb.ep_displacement
        if self.displacement is not None:
            self.functions.append(self.displacement)

    def refresh(self) -> None:
        """The fields' values now (the feedback's output-only fields and u brought up)."""
        if self._feedback is not None:
            self._feedback.refresh_output()


class FieldWriter:
    """Observer writing the named P1 fields every ``interval`` ms (and at the start), in
    float32 unless ``precision = "double"`` (:data:`PRECISIONS`). The
    mesh is written once, in the first frame; with mechanics the displacement ``u`` is
    written beside the fields (names: :mod:`mefx.io.names`) and, with ``mesh =
    "deformed"``, every frame is on the deformed mesh x = X + u instead (:data:`MESHES`).
    On curved cells (a P2 geometry) the P1 fields are written at their dofs, the vertices:
    ParaView shows straight cells through the (deformed) vertices.

    ``source``: which mesh's fields, built at the start as ``source(sim, names)``, an
    object with ``functions`` (P1 fields on one mesh, the displacement among them where
    there is one), ``displacement`` (that Function or None), ``refresh()`` (the values
    now), ``mesh_name`` and optionally ``units`` (name → unit, said in :meth:`finish`):
    :class:`EPFields` (the default, the EP's mesh) or a second mesh's, e.g. the
    ventricle's solid (:class:`mefx.beat.outputs.SolidFields`), into a ``.bp`` of its own.
    ``name``: the key of :meth:`finish`'s entry (default ``fields`` for ``fields.bp``,
    else ``fields:<file name>``). ``name_resumed``: a run that starts from a restored
    state (steps already taken) writes ``<stem>-from-<t>ms.bp`` beside ``path`` instead,
    from that state on, as the runner names a resumed run's files (a VTX file cannot be
    appended to)."""

    category = "output"

    def __init__(self, path: Path, names: tuple[str, ...] = ("V",), interval: float = 1.0,
                 mesh: str = "reference", precision: str = "single", source=EPFields,
                 name: str | None = None, name_resumed: bool = False):
        if mesh not in MESHES:
            raise ValueError(f"FieldWriter mesh: {mesh!r} is not one of {MESHES}")
        if precision not in PRECISIONS:
            raise ValueError(f"FieldWriter precision: {precision!r} is not one of {PRECISIONS}")
        if isinstance(interval, bool) or not (isinstance(interval, (int, float))
                                              and np.isfinite(interval) and interval > 0):
            raise ValueError(f"FieldWriter interval: {interval!r} is not a time > 0 (ms)")
        self.path, self.names, self.interval, self.mesh = Path(path), tuple(names), interval, mesh
        self._asked = self.path
        self.precision, self.source, self.name = precision, source, name
        self.name_resumed = name_resumed
        self._writer = None

    def start(self, sim):
        src = self._source = self.source(sim, self.names)
        self.resumed_at = float(sim.t) if self.name_resumed and sim.n > 0 else None
        p = self._asked
        self.path = p if self.resumed_at is None else \
            p.with_name(f"{p.stem}-from-{self.resumed_at:g}ms{p.suffix}")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        funcs = list(src.functions)
        self._deformed = None
        if src.displacement is not None and self.mesh == "deformed":
            self._deformed = DeformedGeometry(src.displacement)
        policy = dolfinx.io.VTXMeshPolicy.update if self._deformed is not None \
            else dolfinx.io.VTXMeshPolicy.reuse
        self._single = SinglePrecision(funcs) if self.precision == "single" else None
        written = funcs if self._single is None else self._single.functions
        self._writer = dolfinx.io.VTXWriter(sim.comm, self.path, written, engine="BP4",
                                            mesh_policy=policy)
        self._every = max(1, int(round(self.interval / sim.dt)))
        self.frames = 0
        self._write(sim)

    def _write(self, sim):
        self._source.refresh()
        if self._deformed is None:
            self._put(sim.t)
        else:
            with self._deformed:
                self._put(sim.t, moved=True)
        self.frames += 1

    def _put(self, t: float, moved: bool = False):
        if self._single is not None:
            self._single.refresh(geometry=moved)
        self._writer.write(t)

    def after_step(self, sim):
        if sim.n % self._every == 0:
            self._write(sim)

    def finish(self, sim):
        self._writer.close()
        u = self._source.displacement
        geometry = ("reference (written once)" if u is None else
                    "deformed" if self._deformed is not None else
                    "reference (written once); deformed x = X + u: warp by u, scale 1")
        name = self.name or ("fields" if self.path.name == "fields.bp"
                             else f"fields:{self.path.name}")
        entry = {"path": self.path.name, "format": "VTX (ADIOS2 BP4)", "frames": self.frames,
                 "dtype": "float32" if self._single is not None else "float64",
                 "interval_ms": self.interval,
                 "names": [*self.names, *([u.name] if u is not None else [])],
                 "geometry": geometry}
        if self._source.mesh_name != EPFields.mesh_name:
            entry["mesh"] = self._source.mesh_name
        units = getattr(self._source, "units", None)
        if units:
            entry["units"] = dict(units)
        if self.name_resumed:
            entry["resumed_at_ms"] = self.resumed_at
        return {name: entry}


class SinglePrecision:
    """float32 copies of P1 fields for dolfinx's ``VTXWriter<float>``, which writes the
    values in the mesh's own floating type: a float32 twin of the fields' mesh (the same
    topology and geometry dofmap, its node coordinates rounded to float32), a float32
    function on it for each field, with the field's own dofmap, so that :meth:`refresh`
    copies the values (ghosts included) entry by entry. The twin's coordinates, written
    once, are X to a few float32 roundings: ~7e-7 cm on a 6.2 cm slab."""

    def __init__(self, functions):
        import basix.ufl
        import ufl
        from dolfinx import cpp as _cpp

        mesh = functions[0].function_space.mesh
        g, cmap = mesh.geometry, mesh.geometry.cmaps[0]
        self.source, self._x = list(functions), g.x
        element = dolfinx.fem.coordinate_element(mesh.topology.cell_type, cmap.degree,
                                                 cmap.variant, dtype=np.float32)
        geometry = dolfinx.mesh.create_geometry(g.index_map(), g.dofmaps[0], element,
                                                g.x.astype(np.float32), g.input_global_indices)
        twin = _cpp.mesh.Mesh_float32(mesh.comm, mesh.topology._cpp_object,
                                      geometry._cpp_object)
        coordinates = _single(mesh.ufl_domain().ufl_coordinate_element(), basix.ufl)
        self.mesh = dolfinx.mesh.Mesh(twin, ufl.Mesh(coordinates))
        self.functions = []
        for f in self.source:              # VTXWriter checks that they share one mesh
            e = _single(f.function_space.ufl_element(), basix.ufl)
            fe = dolfinx.fem.finiteelement(mesh.topology.cell_type, e, np.float32)
            space = _cpp.fem.FunctionSpace_float32(twin, fe._cpp_object,
                                                   f.function_space.dofmap._cpp_object)
            self.functions.append(dolfinx.fem.Function(
                dolfinx.fem.FunctionSpace(self.mesh, e, space), name=f.name, dtype=np.float32))
        self.refresh()

    def refresh(self, geometry: bool = False) -> None:
        """The fields' current values, rounded to float32 (and, with ``geometry``, the
        mesh's current node coordinates: a moved mesh)."""
        for f, single in zip(self.source, self.functions):
            single.x.array[:] = f.x.array
        if geometry:
            self.mesh.geometry.x[:] = self._x


def _single(e, basix_ufl):
    """The float32 twin of a (blocked) Basix UFL element."""
    sub = e.sub_elements[0] if e.block_size > 1 else e
    return basix_ufl.element(sub.element_family, sub.cell_type, sub.degree,
                             sub.lagrange_variant, shape=e.reference_value_shape or None,
                             discontinuous=sub.discontinuous, dtype=np.float32)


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
