"""What a beat leaves to look at: observers of :class:`mefx.beat.Beat` (``observers=[...]``)
and the figures drawn from what they saved.

- :class:`SolidFields`: the ventricle's fields on the solid's mesh for the run's field
  writer (:class:`mefx.io.fields.FieldWriter`, ``source=SolidFields``; :func:`solid_writer`
  builds one for every k-th mechanics step): the displacement ``u`` (cm; the mesh is the
  reference one, written once: warp by ``u``), the potential ``V`` (mV), ``T_a`` (kPa), the
  fibre stretch ``lambda`` and the Cauchy fibre stress ``sigma_ff`` = f·σf (kPa),
  f = F f0/|F f0|, all on the solid's P1 space (u interpolated from the solid's P2
  displacement, exact at the vertices; σ_ff by the lumped L2 projection the beat uses for
  λ; V at the solid's vertices, which are EP vertices where the EP is on a refined mesh).
- :class:`EpicardialActivation`: the epicardium (its triangles, reference and deformed
  node positions) at end-systole and at the end of the beat, saved as ``epicardium.npz``
  beside the activation map drawn on the deformed epicardium (``activation_deformed.png``).
- :func:`activation_difference`: the activation time of one run minus another's (SAD −
  none) on the deformed epicardium, from the runs' ``maps.npz`` and ``epicardium.npz``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import ufl

import dolfinx

from mefx.io import names
from mefx.io.names import DISPLACEMENT, POTENTIAL

FIELDS = (DISPLACEMENT, POTENTIAL, "T_a", "lambda", "sigma_ff")
"""What beat.bp holds, by the names of :mod:`mefx.io.names`."""
UNITS = {DISPLACEMENT: "cm", POTENTIAL: "mV", "T_a": "kPa", "lambda": "1", "sigma_ff": "kPa"}
SURFACE_FILE = names.EPICARDIUM
SURFACE_KEYS = ("coords", "triangles", "deformed_coords_end", "deformed_coords_end_systole",
                "t_end_ms", "t_end_systole_ms", "activation_ms")
"""What epicardium.npz holds, by the names of :mod:`mefx.io.names`."""
ACTIVATION_FIGURE = "activation_deformed.png"


def fibre_cauchy_stress(solid):
    """σ_ff = f·σ f with f = F f0/|F f0| (kPa), the solid's Cauchy stress along the
    deformed fibre."""
    ff = solid.F * solid.f0
    return ufl.inner(ff, solid.sigma * ff) / ufl.inner(ff, ff)


def _p1_vector(beat) -> dolfinx.fem.Function:
    """A P1 vector field on the solid's mesh."""
    V = beat.lam.function_space
    gdim = V.mesh.geometry.dim
    return dolfinx.fem.Function(dolfinx.fem.functionspace(V.mesh, ("Lagrange", 1, (gdim,))),
                                name=DISPLACEMENT)


def _resumed(beat) -> bool:
    """Whether the beat starts from a restored state (its record holds steps already)."""
    return len(beat.record) > 1


class SolidFields:
    """The ventricle's fields on the solid's mesh, for
    :class:`mefx.io.fields.FieldWriter` (``source=SolidFields``: a ``.bp`` of their own
    beside the EP mesh's ``fields.bp``): the displacement ``u`` (cm, the solid's P2 field
    interpolated at its vertices, exact there) and ``names`` among :data:`FIELDS`' others,
    all on the solid's P1 space — V (mV) at the solid's vertices (EP vertices where the EP
    is on a refined mesh: injection), T_a (kPa) and λ as the beat holds them, σ_ff = f·σf
    (kPa, f = F f0/|F f0|) by the lumped L2 projection the beat uses for λ. ``sim`` is the
    beat's run (its ``feedback`` the ventricle's coupling)."""

    mesh_name = "solid"

    def __init__(self, sim, names: tuple[str, ...]):
        from mefx.projection import LumpedProjection

        known = FIELDS[1:]
        missing = [n for n in names if n not in known]
        if missing:
            raise KeyError(f"no output field(s) {missing} on the solid's mesh; it has "
                           f"{sorted(known)}")
        self._sim, self._coupling = sim, sim.feedback
        V = self._coupling.lam.function_space    # the solid's P1 (the EP's on one mesh)
        gdim = V.mesh.geometry.dim
        self.displacement = dolfinx.fem.Function(
            dolfinx.fem.functionspace(V.mesh, ("Lagrange", 1, (gdim,))), name=DISPLACEMENT)
        self._f = {n: dolfinx.fem.Function(V, name=n) for n in names}
        if "sigma_ff" in self._f:
            self._project = LumpedProjection(V)
            self._sigma_ff = fibre_cauchy_stress(self._coupling.solid)
        self.functions = [self.displacement, *self._f.values()]
        self.units = {n: UNITS[n] for n in (DISPLACEMENT, *names)}

    def refresh(self) -> None:
        c, f = self._coupling, self._f
        self.displacement.interpolate(c.solid.displacement())
        if POTENTIAL in f:
            f[POTENTIAL].x.array[:] = c.meshes.to_solid(self._sim.u.x.array)
        if "T_a" in f:
            f["T_a"].x.array[:] = c.Ta
        if "lambda" in f:
            f["lambda"].x.array[:] = c.lam.x.array
        if "sigma_ff" in f:
            self._project("sigma_ff", self._sigma_ff, f["sigma_ff"])


def solid_writer(path: Path, setup, every: int = 1, precision: str = "double",
                 name: str = "fields"):
    """The field writer of a beat's :data:`FIELDS` on the solid's mesh at ``path``: the
    filled state at t = 0 and every ``every``-th mechanics step (``setup.dt_mech``), in
    double unless ``precision = "single"``, the step value the beat's time (ms); a beat
    resumed from a checkpoint at time t writes ``<stem>-from-<t>ms.bp`` beside ``path``,
    from the restored state on (the frames before t stay where the first run wrote them)."""
    from mefx.io.fields import FieldWriter

    if isinstance(every, bool) or not (isinstance(every, int) and every >= 1):
        raise ValueError(f"outputs.every must be an integer >= 1, got {every!r}")
    return FieldWriter(path, FIELDS[1:], every * setup.dt_mech, precision=precision,
                       source=SolidFields, name=name, name_resumed=True)


def epicardial_triangles(beat) -> np.ndarray | None:
    """The epicardium's facets as triangles of P1 dofs in global numbering (the order of
    the beat's gathered maps: the EP's mesh), on rank 0 (None elsewhere)."""
    mesh = beat.sim.V.mesh
    tdim = mesh.topology.dim
    _, facets = beat.meshes.ep_domain.region("epicardium")
    facets = facets[facets < mesh.topology.index_map(tdim - 1).size_local]
    mesh.topology.create_connectivity(tdim - 1, 0)
    mesh.topology.create_connectivity(tdim, 0)
    f2v = mesh.topology.connectivity(tdim - 1, 0)
    c2v = mesh.topology.connectivity(tdim, 0)
    V = beat.sim.V
    n_cells = mesh.topology.index_map(tdim).size_local + mesh.topology.index_map(tdim).num_ghosts
    cell_vertices = np.array([c2v.links(c) for c in range(n_cells)])
    vertex_dof = np.empty(mesh.topology.index_map(0).size_local
                          + mesh.topology.index_map(0).num_ghosts, dtype=np.int64)
    # a P1 cell's dofs follow its reference vertices, as the cell-to-vertex links do
    vertex_dof[cell_vertices.reshape(-1)] = V.dofmap.list[:n_cells].reshape(-1)
    local = vertex_dof[np.array([f2v.links(f) for f in facets]).reshape(-1, tdim)] \
        if len(facets) else np.zeros((0, tdim), dtype=np.int64)
    glob = V.dofmap.index_map.local_to_global(local.reshape(-1).astype(np.int32))
    parts = mesh.comm.gather(glob.reshape(-1, tdim), root=0)
    return np.concatenate(parts) if mesh.comm.rank == 0 else None


class EpicardialActivation:
    """Observer: the epicardium at end-systole (the smallest cavity volume from
    end-diastole on, as :func:`mefx.beat.pv_metrics` reads ESV; a beat that never ejected
    has none) and at the end; ``finish`` (rank 0) saves them in ``folder``/epicardium.npz —
    ``coords`` (N, 3) reference positions (cm) in the maps' order, ``triangles``,
    ``deformed_coords_end``/``deformed_coords_end_systole`` deformed positions, their times
    ``t_end_ms``/``t_end_systole_ms`` (NaN when none), ``activation_ms``: the names of
    :mod:`mefx.io.names`, :data:`SURFACE_KEYS` — and draws the activation
    map on the deformed epicardium ``at`` end-systole (or at the end when the beat did not
    eject, said in the title), or ``at="end"``. In a beat resumed from a checkpoint the
    phases before it come from the record; where end-systole fell before the resume its
    positions are not known, and the map is drawn at the end, the title saying why."""

    def __init__(self, folder: Path, at: str = "end-systole", name: str = "activation_figure"):
        if at not in ("end-systole", "end"):
            raise ValueError(f"outputs.at must be 'end-systole' or 'end', got {at!r}")
        self.folder, self.at, self.name = Path(folder), at, name

    def _positions(self, beat) -> np.ndarray:
        """The displacement at the EP's vertices: the solid's P2 field at its own vertices,
        carried to a refined EP mesh P1-wise (exact at the solid's vertices)."""
        self._u.interpolate(beat.solid.displacement())
        gdim = self._u.function_space.mesh.geometry.dim
        at_solid = self._u.x.array.reshape(-1, gdim)
        if beat.setup.ep_refinement == 0:
            return at_solid.copy()
        out = np.empty((len(beat.sim.u.x.array), gdim))
        column = np.empty(len(out))
        for k in range(gdim):
            beat.meshes.to_ep(np.ascontiguousarray(at_solid[:, k]), column)
            out[:, k] = column
        return out

    def start(self, beat) -> None:
        self._u = _p1_vector(beat)
        self._triangles = epicardial_triangles(beat)
        self._filled = False            # past end-diastole
        self._ejected = False
        self._es = None     # (t, cavity volume, local displacement at the vertices or None)
        rows = beat.record[1:] if _resumed(beat) else []
        for k, r in enumerate(rows):
            self._filled |= r["phase"] != "filling"
            self._ejected |= r["phase"] == "ejection"
            volume = r["cavity_volume_mL"]
            if self._filled and (self._es is None or volume < self._es[1]):
                last = k == len(rows) - 1       # the restored state itself: its positions
                self._es = (r["t_ms"], volume, self._positions(beat) if last else None)

    def after_mechanics(self, beat, state) -> None:
        if state.phase != "filling":
            self._filled = True
        if state.phase == "ejection":
            self._ejected = True
        if self._filled and (self._es is None or state.volume < self._es[1]):
            self._es = (state.t, state.volume, self._positions(beat))

    def finish(self, beat) -> dict | None:
        g = beat.sim.gatherer
        end = g.gather(self._positions(beat))
        known = self._ejected and self._es[2] is not None
        es = g.gather(self._es[2]) if known else None
        if not g.is_root:
            return None
        coords = g.coords
        t_end = float(beat.sim.t)
        t_es = float(self._es[0]) if self._ejected else float("nan")
        act = np.asarray(beat.maps.maps["activation_ms"], dtype=float)
        self.folder.mkdir(parents=True, exist_ok=True)
        at_es = coords + es if es is not None else np.full_like(coords, np.nan)
        # t_end_systole_ms is kept where only the positions are unknown (a resume after it)
        np.savez_compressed(self.folder / SURFACE_FILE, coords=coords, triangles=self._triangles,
                            deformed_coords_end=coords + end, deformed_coords_end_systole=at_es,
                            t_end_ms=t_end, t_end_systole_ms=t_es, activation_ms=act)
        if self.at == "end-systole" and es is not None:
            where, when = coords + es, f"at end-systole (t = {t_es:g} ms)"
        else:
            where = coords + end
            when = f"at the end of the beat (t = {t_end:g} ms)"
            if self.at == "end-systole" and not self._ejected:
                when += ", which did not eject"
            elif self.at == "end-systole":
                when += f"; end-systole (t = {t_es:g} ms) came before the resume"
        activation_on_surface(self.folder / ACTIVATION_FIGURE, where, self._triangles, act,
                              f"Activation time on the epicardium, deformed {when}",
                              t_end=t_end)
        return {"figure": ACTIVATION_FIGURE, "surface": SURFACE_FILE, "drawn": when,
                "t_end_systole_ms": None if np.isnan(t_es) else t_es,
                "triangles": int(len(self._triangles))}


def activation_on_surface(path: Path, positions: np.ndarray, triangles: np.ndarray,
                          values: np.ndarray, title: str, label: str = "activation time (ms)",
                          t_end: float | None = None, symmetric: bool = False,
                          reason: str = "the beat ended"):
    """``values`` per node on the triangles at ``positions`` (cm, deformed: x, y, z), seen
    from two opposite sides, each triangle coloured by its nodes' mean; bands about every
    tenth of the range, or (``symmetric``, a difference) a diverging map centred on 0; grey
    where a node has no value (NaN), with a legend saying why."""
    from mefx.analysis.maps import _step
    from mefx.io import figures

    values = np.asarray(values, dtype=float)
    nan = np.isnan(values)
    shown = values[np.unique(triangles)]          # the colour bar spans the surface's values
    levels, _ = figures.colour_levels(shown, _step(shown), symmetric=symmetric)
    cmap = "RdBu_r" if symmetric else "viridis"
    filled = np.where(nan, levels[0], values)
    artist, axes, fig = figures._boundary_views(np.asarray(positions), np.asarray(triangles),
                                                filled, nan, levels, cmap, "xyz")
    for ax in axes:
        ax.set_title(ax.get_title().replace("boundary", "epicardium"), fontsize=8)
    fig.colorbar(artist, ax=axes, label=label, shrink=0.9)
    figures._title(fig, title, 10)
    if nan[np.unique(triangles)].any():
        if symmetric:
            from matplotlib.patches import Patch

            fig.legend(handles=[Patch(facecolor=figures.NAN_COLOUR, edgecolor="0.3", lw=0.8,
                                      label=reason)],
                       loc="outside lower center", fontsize=9, frameon=False)
        else:
            figures.legend_not_activated(fig, t_end, reason)
    return figures._save(fig, Path(path))


def activation_difference(path: Path, run: Path, reference: Path,
                          labels: tuple[str, str] = ("sad", "none"),
                          at: str = "end-systole") -> dict:
    """The activation time of ``run`` minus ``reference`` (case folders, each with the
    ``maps.npz`` of ``lv_beat.case``; ``run`` also with :data:`SURFACE_FILE`) drawn on
    ``run``'s deformed epicardium ``at`` end-systole (or the end, where it did not eject).
    Returns the difference's mean and max |·| over the epicardium's nodes and over all
    nodes (ms; NaN where a node activated in one run only)."""
    run, reference = Path(run), Path(reference)
    a = np.load(run / "maps.npz")["activation_ms"].astype(float)
    b = np.load(reference / "maps.npz")["activation_ms"].astype(float)
    if a.shape != b.shape:
        raise ValueError(f"activation_difference: {run} has {a.size} nodes and {reference} "
                         f"{b.size}: the runs are not on one mesh")
    s = np.load(run / SURFACE_FILE)
    diff = a - b
    tri = s["triangles"]
    at_es = names.read(s, "deformed_coords_end_systole", SURFACE_FILE)   # older files' too
    known = bool(np.isfinite(at_es).all())       # it ejected, not before a resume
    where, when = ((at_es, f"end-systole, t = {float(s['t_end_systole_ms']):g} ms")
                   if at == "end-systole" and known else
                   (names.read(s, "deformed_coords_end", SURFACE_FILE),
                    f"the end, t = {float(s['t_end_ms']):g} ms"))
    epi = diff[np.unique(tri)]

    def stats(d):
        ok = d[np.isfinite(d)]
        return ({"mean_ms": float(ok.mean()), "max_abs_ms": float(np.abs(ok).max()),
                 "nodes": int(ok.size)} if ok.size else None)

    out = {"epicardium": stats(epi), "all_nodes": stats(diff)}
    big = out["epicardium"]["max_abs_ms"] if out["epicardium"] else 0.0
    activation_on_surface(path, where, tri, diff,
                          f"Activation time, {labels[0]} − {labels[1]}, on the epicardium "
                          f"deformed at {when} (max |difference| {big:.3g} ms)",
                          label=f"activation time {labels[0]} − {labels[1]} (ms)",
                          symmetric=True, reason="activated in one run only")
    return out
