"""Figures a person would rather look at than read: snapshots of V, isochrones, AP traces.

Every figure says what it shows with units: the potential by the cell model's name and unit
(:class:`Potential`), lengths in cm (X, Y, Z on the reference mesh, x, y, z deformed),
times in ms. Nodes that a map has no value for (NaN: not activated) are grey, and a legend
says why. Layouts are constrained and long titles wrapped, so nothing is clipped or drawn
over the colour bar. Any mesh a run takes can be drawn: triangles and quadrilaterals
(split for drawing) in 2D; in 3D a box on its outer faces, flattened (:func:`surfaces`),
any other mesh (a gmsh or XDMF file) on its boundary surface seen from two sides.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.tri as mtri  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from mefx.io.names import POTENTIAL, snapshot_name  # noqa: E402

NAN_COLOUR = "0.86"
"""Where a map has no value (not activated): light grey, told apart from the white outside."""


# -- the potential as a figure labels it -------------------------------------------------

@dataclass(frozen=True)
class Potential:
    """The cell model's potential as figures label it: its ``name`` (``V`` whatever the
    model calls it, :mod:`mefx.io.names`), ``unit`` and the ``range`` colour bars span
    (values beyond it take the colour bar's end colours)."""

    name: str = "V"
    unit: str = "nondimensional"
    range: tuple[float, float] = (0.0, 1.0)

    @property
    def label(self) -> str:
        """``"V (mV)"``, ``"V (nondimensional)"``: for an axis or a colour bar."""
        return f"{self.name} ({self.unit})"

    def value(self, v: float) -> str:
        """``"V = −70 mV"``, ``"V = 0.1"``: a value of the potential, as text."""
        unit = "" if self.unit == "nondimensional" else f" {self.unit}"
        return f"{self.name} = {v:g}".replace("= -", "= −") + unit

    @classmethod
    def of(cls, model, range: tuple[float, float] | None = None) -> "Potential":
        """From a cell model (:class:`mefx.ionic.FentonKarma`, :class:`mefx.cells.ode.OdeModel`):
        named ``V``; its unit is the model's ``potential_unit`` where it has one,
        else read from its resting value: a model resting at 0 (|V_rest| ≤ 1: Fenton–Karma,
        hand-written or as ``fenton_karma.ode``, Aliev–Panfilov, Mitchell–Schaeffer) is
        nondimensional, one resting far from 0 (ten Tusscher–Panfilov: −85.23) is in mV,
        as gotranx and CellML ventricular models are. ``range`` (e.g. the scenario's
        ``mef.potential_range``) spans the colour bars; else (0, 1) nondimensional and, in
        mV, from the resting value rounded down to 10 mV up to +40 mV (an AP's overshoot)."""
        name = POTENTIAL
        rest = float(getattr(model, "u_rest", 0.0))
        unit = getattr(model, "potential_unit", None) or (
            "nondimensional" if abs(rest) <= 1.0 else "mV")
        if range is None:
            range = (0.0, 1.0) if unit == "nondimensional" else (10.0 * np.floor(rest / 10.0), 40.0)
        return cls(name, unit, (float(range[0]), float(range[1])))


# -- meshes as triangles ------------------------------------------------------------------

_TET_FACES = ((1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2))
_HEX_FACES = ((0, 1, 2, 3), (4, 5, 6, 7), (0, 1, 4, 5), (2, 3, 6, 7), (0, 2, 4, 6), (1, 3, 5, 7))
"""Faces of dolfinx's reference cells; a hexahedron's vertices (and so each face's) are in
tensor-product order: the face (a, b, c, d) has the diagonal a–d."""

_CELLS = {2: ("triangle", "quadrilateral"), 3: ("tetrahedron", "hexahedron")}


def _split_quads(quads: np.ndarray) -> np.ndarray:
    """Quadrilaterals in dolfinx's (tensor-product) vertex order as two triangles each."""
    return np.concatenate([quads[:, [0, 1, 3]], quads[:, [0, 3, 2]]])


def triangles(coords: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """The triangles to draw a 2D mesh of triangles or quadrilaterals (each split in two)."""
    cells = np.asarray(cells)
    if cells.shape[1] == 3:
        return cells
    if cells.shape[1] == 4 and coords.shape[1] == 2:
        return _split_quads(cells)
    raise ValueError(f"cannot draw cells of {cells.shape[1]} vertices in {coords.shape[1]}D as "
                     "triangles (2D meshes of triangles or quadrilaterals)")


def _triangulation(coords, cells):
    return mtri.Triangulation(coords[:, 0], coords[:, 1], triangles(coords, cells))


def boundary_triangles(cells: np.ndarray) -> np.ndarray:
    """The boundary of a 3D mesh (rows of ``cells``: tetrahedra, or hexahedra in dolfinx's
    order) as triangles (N, 3): the faces that belong to one cell only (quadrilateral faces
    split in two)."""
    cells = np.asarray(cells)
    faces = {4: _TET_FACES, 8: _HEX_FACES}.get(cells.shape[1])
    if faces is None:
        raise ValueError(f"cells of {cells.shape[1]} vertices: tetrahedra (4) or hexahedra (8)")
    all_faces = cells[:, np.array(faces)].reshape(-1, len(faces[0]))
    _, first, counts = np.unique(np.sort(all_faces, axis=1), axis=0, return_index=True,
                                 return_counts=True)
    outer = all_faces[np.sort(first[counts == 1])]
    return outer if outer.shape[1] == 3 else _split_quads(outer)


def _box_tolerance(coords):
    lo, hi = coords.min(axis=0), coords.max(axis=0)
    return lo, hi, 1e-6 * max(float((hi - lo).max()), 1e-300)


def is_box(coords: np.ndarray, facets: np.ndarray) -> bool:
    """Whether a 3D mesh is a box: every node of its boundary ``facets`` lies on a face of
    its bounding box (so :func:`surfaces` can flatten the faces)."""
    lo, hi, tol = _box_tolerance(coords)
    p = coords[np.unique(facets)]
    return bool(np.all(np.any((np.abs(p - lo) < tol) | (np.abs(p - hi) < tol), axis=1)))


def cannot_draw(dim: int, cell: str) -> str | None:
    """Why frames of V (``[output] snapshots``) and activation maps cannot be drawn on a mesh of
    ``dim`` dimensions and ``cell`` cells (dolfinx's name: triangle, quadrilateral,
    tetrahedron, hexahedron), or None when they can: 2D meshes are drawn whole, 3D boxes on
    their faces and any other 3D mesh on its boundary surface."""
    if cell in _CELLS.get(dim, ()):
        return None
    known = "; ".join(f"{d}D: {', '.join(c)}" for d, c in _CELLS.items())
    return f"frames and maps are drawn on meshes of {known}; this mesh is {dim}D of {cell}s"


def supports_snapshots(dim: int, cell_type: str, mesh_kind: str | None = None) -> str | None:
    """:func:`cannot_draw` under the name of the pre-run check: None when ``[output]
    snapshots`` can be drawn on such a mesh (any ``mesh_kind``: slab, box or file), else the
    reason."""
    return cannot_draw(dim, cell_type)


# -- layout ---------------------------------------------------------------------------------

def _wrap(fig, text: str, fontsize: float) -> str:
    """``text`` broken into lines that fit the figure's width at ``fontsize`` (points)."""
    chars = max(20, int(0.9 * fig.get_figwidth() * 72.0 / (0.55 * fontsize)))
    return "\n".join(textwrap.wrap(text, chars)) or text


def _title(fig, title: str, fontsize: float = 11.0):
    """The figure's title, wrapped: above every axes and colour bar (constrained layout)."""
    return fig.suptitle(_wrap(fig, title, fontsize), fontsize=fontsize)


def _figure(title: str, figsize=(5.6, 4.8), dpi=120, layout="constrained"):
    fig = plt.figure(figsize=figsize, dpi=dpi, layout=layout)
    _title(fig, title)
    return fig


def _axes(title, frame: str = "reference", figsize=(5.6, 4.8)):
    """One equal-aspect plan view in cm: X, Y on the reference mesh, x, y deformed."""
    fig = _figure(title, figsize, layout="compressed")     # constrained, for a fixed aspect
    ax = fig.add_subplot()
    ax.set_aspect("equal")
    ax.set_xlabel(("X" if frame == "reference" else "x") + " (cm)")
    ax.set_ylabel(("Y" if frame == "reference" else "y") + " (cm)")
    return fig, ax


def _save(fig, path: Path):
    fig.savefig(path)
    plt.close(fig)
    return fig


def not_activated_text(t_end: float | None, reason: str = "the run ended") -> str:
    """What the grey of an activation map means: not activated by ``t_end`` and why."""
    if t_end is None:
        return "not activated"
    return f"not activated by t = {t_end:g} ms ({reason})"


def fill_not_activated(ax, x, y, tris):
    """The triangles ``tris`` (a map's holes) filled grey, under the map."""
    from matplotlib.collections import PolyCollection

    if len(tris):
        ax.add_collection(PolyCollection(np.stack([x[tris], y[tris]], axis=-1),
                                         facecolors=NAN_COLOUR, edgecolors=NAN_COLOUR,
                                         linewidths=0.3, zorder=0.5))


def legend_not_activated(fig, t_end, reason):
    return fig.legend(handles=[Patch(facecolor=NAN_COLOUR, edgecolor="0.3", lw=0.8,
                                     label=not_activated_text(t_end, reason))],
                      loc="outside lower center", fontsize=9, frameon=False)


# -- 2D figures ------------------------------------------------------------------------------

def potential(path: Path, coords, cells, u, t: float, deformed: bool = False,
              model: Potential | None = None):
    """The potential V on a 2D mesh at time t, its colour bar over the model's range (:class:`Potential`)."""
    pot = model or Potential()
    fig, ax = _axes(f"{pot.name} at t = {t:.1f} ms" + (" (deformed slab)" if deformed else ""),
                    "deformed" if deformed else "reference")
    im = ax.tripcolor(_triangulation(coords, cells), u, shading="gouraud", cmap="inferno",
                      vmin=pot.range[0], vmax=pot.range[1])
    fig.colorbar(im, ax=ax, label=pot.label, extend="both")
    return _save(fig, path)


def isochrones(path: Path, coords, cells, times, step_ms: float = 10.0, title="Activation time",
               frame: str = "reference", t_end: float | None = None,
               reason: str = "the run ended", label: str = "activation time"):
    """Activation times on a 2D mesh: filled bands and a line every ``step_ms`` (or a finer
    round step where it would draw fewer than :data:`MIN_BANDS` over the map), the colour
    bar spanning the times drawn (:func:`colour_levels`). ``frame``
    names the axes (``deformed``: x, y); nodes never activated are grey and a legend says
    they were not activated by ``t_end`` (ms) and why (``reason``)."""
    tri = _triangulation(coords, cells)
    fig, ax = _axes(title, frame)
    ok = ~np.isnan(times)
    mask = ~np.all(ok[tri.triangles], axis=1)
    if mask.all():
        fill_not_activated(ax, tri.x, tri.y, tri.triangles)
        message = "no activation" if not ok.any() else "no triangle fully activated"
        if t_end is not None:
            message += f" by t = {t_end:g} ms ({reason})"
        ax.text(0.5, 0.5, _wrap(fig, message, 10) if len(message) > 40 else message,
                transform=ax.transAxes, ha="center", va="center")
        ax.set_xlim(coords[:, 0].min(), coords[:, 0].max())
        ax.set_ylim(coords[:, 1].min(), coords[:, 1].max())
    else:
        shown = times[np.unique(tri.triangles[~mask])]
        levels, _ = colour_levels(shown, step_ms)
        step = float(levels[1] - levels[0])
        t = np.where(ok, times, levels[-1])
        fill_not_activated(ax, tri.x, tri.y, tri.triangles[mask])
        tri.set_mask(mask)
        cs = ax.tricontourf(tri, t, levels=np.linspace(levels[0], levels[-1], 2 * len(levels) - 1),
                            cmap="viridis")
        ax.tricontour(tri, t, levels=levels, colors="k", linewidths=0.5)
        fig.colorbar(cs, ax=ax, label=f"{label} (ms); lines every {step:g} ms")
        if mask.any():
            legend_not_activated(fig, t_end, reason)
    return _save(fig, path)


def trace(path: Path, t, u, threshold: float | None = None, title="V at the probe",
          model: Potential | None = None):
    """The potential against time at a probe, labelled with the model's name and unit."""
    pot = model or Potential()
    fig = _figure(title, (6.4, 3.4))
    ax = fig.add_subplot()
    ax.plot(t, u, lw=1.2)
    if threshold is not None:
        ax.axhline(threshold, color="grey", ls="--", lw=0.8,
                   label=f"APD threshold {pot.value(threshold)}")
        ax.legend(loc="upper right", fontsize=8)
    ax.set_xlabel("t (ms)")
    ax.set_ylabel(pot.label)
    return _save(fig, path)


class Snapshots:
    """Observer: PNG of the potential V at the given times (nearest step), written on rank 0: the whole
    mesh in 2D, the faces of a box or the boundary of any other 3D mesh (:func:`surfaces`),
    on the deformed geometry with mechanics; the colour bar spans the cell model's range."""

    category = "output"

    def __init__(self, folder: Path, times):
        self.folder, self.times = Path(folder), sorted(float(t) for t in times)
        self.written: list[str] = []

    def start(self, sim):
        self._steps = {int(round(t / sim.dt)): t for t in self.times}
        mech = getattr(sim.setup, "mechanics", None)
        self.potential = Potential.of(sim.setup.ionic, getattr(mech, "potential_range", None))
        self._maybe(sim)

    def _maybe(self, sim):
        if sim.n in self._steps:
            g = sim.gatherer
            u = g.gather(sim.u.x.array)
            coords = sim.deformed_coords()          # the reference mesh without mechanics
            if g.is_root:
                self.folder.mkdir(parents=True, exist_ok=True)
                name = snapshot_name(sim.t)
                deformed = sim.feedback is not None
                if g.coords.shape[1] == 2:
                    potential(self.folder / name, coords, g.cells, u, sim.t, deformed=deformed,
                              model=self.potential)
                else:
                    pot = self.potential
                    title = f"{pot.name} at t = {sim.t:.1f} ms" + (" (deformed)" if deformed else "")
                    surfaces(self.folder / name, g.coords, u, title, label=pot.label,
                             positions=coords if deformed else None, cells=g.cells,
                             vrange=pot.range, cmap="inferno")
                self.written.append(name)

    def after_step(self, sim):
        self._maybe(sim)

    def checkpoint_state(self) -> dict:
        """The frames written so far (rank 0 draws them)."""
        return {"written": list(self.written)}

    def restore_state(self, state: dict) -> None:
        self.written = list(state["written"])

    def finish(self, sim):
        return {"snapshots": [f"{self.folder.name}/{n}" for n in self.written]}


def mechanical_state(path: Path, coords, cells, displacement, panels: dict, title: str):
    """Panels of P1 fields drawn on the deformed slab x = X + φ (``panels``: label → values;
    each label names its quantity and unit, it is the colour bar's)."""
    x = coords + displacement
    tri = mtri.Triangulation(x[:, 0], x[:, 1], triangles(coords, cells))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 4.2), dpi=110,
                             squeeze=False, layout="constrained")
    for ax, (label, values) in zip(axes[0], panels.items()):
        lo, hi = np.percentile(values, [1, 99])
        im = ax.tripcolor(tri, values, shading="gouraud", cmap="viridis", vmin=lo, vmax=hi)
        ax.plot(*_outline(coords).T, color="grey", lw=0.8, ls="--")
        ax.set_aspect("equal")
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("x (cm)")
        ax.set_ylabel("y (cm)")
        fig.colorbar(im, ax=ax, shrink=0.8, extend="both", label=label)
    _title(fig, f"{title} (deformed slab; dashed: reference; colour range 1st–99th percentile)",
           9)
    return _save(fig, path)


def _outline(coords):
    (x0, y0), (x1, y1) = coords.min(axis=0)[:2], coords.max(axis=0)[:2]
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]])


def tip_trajectories(tracks, path: Path, size, frame: str = "reference",
                     min_points: int = 2, title: str = "Spiral tip trajectories"):
    """Each trajectory (objects with ``t``, ``X`` reference, ``x`` deformed, ``tip_id``)
    as a line coloured by time, over the outline of the reference slab of ``size`` (Lx, Ly);
    a dot marks where each starts."""
    from matplotlib.collections import LineCollection

    lx, ly = size
    tracks = [tr for tr in tracks if len(tr.t) >= min_points]
    fig, ax = _axes(title + (" (deformed)" if frame == "deformed" else ""), frame)
    ax.plot([0, lx, lx, 0, 0], [0, 0, ly, ly, 0], color="k", lw=1.0)
    if not tracks:
        ax.text(0.5, 0.5, "no tips", transform=ax.transAxes, ha="center")
    else:
        t_all = np.concatenate([tr.t for tr in tracks])
        norm = plt.Normalize(float(t_all.min()), float(max(t_all.max(), t_all.min() + 1e-9)))
        for tr in tracks:
            p = np.asarray(tr.X if frame == "reference" else tr.x)
            seg = np.stack([p[:-1], p[1:]], axis=1)
            lc = LineCollection(seg, cmap="viridis", norm=norm, linewidths=1.2)
            lc.set_array(0.5 * (tr.t[:-1] + tr.t[1:]))
            ax.add_collection(lc)
            ax.plot(p[0, 0], p[0, 1], "o", ms=3, color=plt.cm.viridis(norm(tr.t[0])))
        fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap="viridis"), ax=ax, label="t (ms)")
    pad = 0.03 * max(lx, ly)
    ax.set_xlim(-pad, lx + pad)
    ax.set_ylim(-pad, ly + pad)
    return _save(fig, path)


# -- 3D figures ------------------------------------------------------------------------------

def _face_panels(coords: np.ndarray) -> list[tuple[str, np.ndarray, tuple[int, int]]]:
    """The outer faces of a 3D mesh's bounding box that hold nodes: the top (z max), the
    front (y min) and the side (x max), as (label, node mask, the two axes drawn)."""
    lo, hi, tol = _box_tolerance(coords)
    shown = np.round(lo, 9) + 0.0, np.round(hi, 9) + 0.0
    panels = [(f"top, Z = {shown[1][2]:.3g} cm", np.abs(coords[:, 2] - hi[2]) < tol, (0, 1)),
              (f"front, Y = {shown[0][1]:.3g} cm", np.abs(coords[:, 1] - lo[1]) < tol, (0, 2)),
              (f"side, X = {shown[1][0]:.3g} cm", np.abs(coords[:, 0] - hi[0]) < tol, (1, 2))]
    return [p for p in panels if p[1].sum() >= 3]


MIN_BANDS = 5
"""A step that gives fewer bands than this over a map's values is too coarse to show it: a
finer round one is taken (:func:`colour_levels`)."""


def nice_step(span: float, bands: int = 10) -> float:
    """The round spacing (1, 2 or 5 times a power of ten) nearest above ``span / bands``."""
    if not span > 0:
        return 1.0
    raw = span / bands
    base = 10.0 ** np.floor(np.log10(raw))
    return float(min((m * base for m in (1, 2, 5, 10) if m * base >= raw * (1 - 1e-12)),
                     default=raw))


def colour_levels(values, step: float | None = None, vrange: tuple[float, float] | None = None,
                  symmetric: bool = False) -> tuple[np.ndarray, str]:
    """A colour bar's levels and its ``extend``, for the values shown (NaN ignored).

    ``vrange`` (a field's physical range, the potential's): that range in 20 bands, values
    beyond it in the end colours ("both"). ``symmetric`` (a difference): centred on 0, out
    to max |value| rounded up to a round step (about ten bands over ±max). Else the values'
    own range, from the multiple of ``step`` at or below their minimum to the one at or
    above their maximum; a ``step`` giving fewer than :data:`MIN_BANDS` bands over that
    range (10 ms isochrones on a map spanning 2 ms) is replaced by a round one giving about
    ten, so the bar spans at most the range plus a step either side. A constant map: its
    value ± 0.5."""
    if vrange is not None:
        return np.linspace(float(vrange[0]), float(vrange[1]), 21), "both"
    v = np.asarray(values, dtype=float)
    finite = v[np.isfinite(v)]
    if symmetric:
        m = float(np.abs(finite).max()) if finite.size else 0.0
        m = m if m > 0 else 1.0
        s = nice_step(2 * m)
        k = int(np.ceil(m / s - 1e-9))
        return s * np.arange(-k, k + 1, dtype=float), "neither"
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    if not hi > lo:
        return np.linspace(lo - 0.5, lo + 0.5, 11), "neither"
    if not (step and step > 0 and (hi - lo) / step >= MIN_BANDS):
        step = nice_step(hi - lo)
    k0, k1 = int(np.floor(lo / step + 1e-9)), int(np.ceil(hi / step - 1e-9))
    return step * np.arange(k0, max(k1, k0 + 1) + 1, dtype=float), "neither"


def _levels(values, step_ms, vrange):
    """:func:`colour_levels` of ``values`` every ``step_ms`` (activation times) or over
    ``vrange`` (a potential)."""
    return colour_levels(values, step_ms, vrange)


def surfaces(path: Path, coords: np.ndarray, values: np.ndarray, title: str,
             label: str = "activation time (ms)", positions: np.ndarray | None = None,
             step_ms: float | None = 10.0, cmap: str = "viridis", cells: np.ndarray | None = None,
             vrange: tuple[float, float] | None = None, t_end: float | None = None,
             reason: str = "the run ended"):
    """A field of a 3D run on its surface. On a box: its outer faces, each flattened (the
    nodes' reference positions ``coords`` pick the faces; ``positions``, e.g. the deformed
    ones, place them), drawn to scale, so the thin faces of a slab are strips under the top.
    On any other mesh (``cells`` needed): its boundary seen from two opposite sides.

    Bands every ``step_ms`` over the values drawn (activation times; :func:`colour_levels`),
    or over ``vrange`` (a potential: values beyond it take the end colours); NaN (not
    activated) is grey, and a legend says it was not activated by ``t_end`` and why
    (``reason``). ``cells`` (tetrahedra or hexahedra)
    give the surface its triangles; without them each face is triangulated anew."""
    values = np.asarray(values, dtype=float)
    facets = boundary_triangles(cells) if cells is not None else None
    box = facets is None or is_box(coords, facets)
    panels = _face_panels(coords) if box else []
    if box and not panels:
        raise ValueError("surfaces: no face of the bounding box holds nodes; pass the cells "
                         "to draw the mesh's boundary")
    where = coords if positions is None else positions
    drawn = (np.any([mask for _, mask, _ in panels], axis=0) if box
             else np.unique(facets))           # the colour bar spans the nodes drawn
    levels, extend = _levels(values[drawn], step_ms, vrange)
    nan = np.isnan(values)
    filled = np.where(nan, levels[0], values)
    names = "XYZ" if positions is None else "xyz"
    if box:
        spans = [np.ptp(where[mask][:, list(ax)], axis=0) for _, mask, ax in panels]
        heights = [max(float(s[1]), 0.08 * float(s[0])) for s in spans]
        width = max(float(spans[0][0]), 1e-300)
        fig = plt.figure(figsize=(6.4, min(11.0, 1.2 + 0.8 * len(panels)
                                           + 4.4 * sum(heights) / width)),
                         dpi=120, layout="constrained")
        grid = fig.add_gridspec(len(panels), 1, height_ratios=heights)
        axes, artist = [], None
        for k, (name, mask, (i, j)) in enumerate(panels):
            ax = fig.add_subplot(grid[k, 0])
            axes.append(ax)
            ax.set_aspect("equal")
            ax.set_title(name, fontsize=8, loc="left")
            ax.set_xlabel(f"{names[i]} (cm)", fontsize=8)
            ax.set_ylabel(f"{names[j]} (cm)", fontsize=8)
            ax.tick_params(labelsize=7)
            if facets is not None:
                tri = mtri.Triangulation(where[:, i], where[:, j],
                                         facets[np.all(mask[facets], axis=1)])
                v = filled
                hole = nan
            else:
                tri = mtri.Triangulation(where[mask, i], where[mask, j])
                v, hole = filled[mask], nan[mask]
            gaps = np.any(hole[tri.triangles], axis=1)
            fill_not_activated(ax, tri.x, tri.y, tri.triangles[gaps])
            tri.set_mask(gaps)
            if not tri.mask.all():
                artist = (ax.tripcolor(tri, v, shading="gouraud", cmap=cmap, vmin=levels[0],
                                       vmax=levels[-1]) if vrange is not None else
                          ax.tricontourf(tri, v, levels=levels, cmap=cmap, extend=extend))
            lo, hi = where[mask][:, [i, j]].min(axis=0), where[mask][:, [i, j]].max(axis=0)
            ax.set_xlim(lo[0], hi[0])
            ax.set_ylim(lo[1], hi[1])
    else:
        artist, axes, fig = _boundary_views(where, facets, filled, nan, levels, cmap, names)
    if artist is not None:
        fig.colorbar(artist, ax=axes, label=label, extend=extend, shrink=0.9)
    _title(fig, title, 10)
    if nan.any():
        legend_not_activated(fig, t_end, reason)
    return _save(fig, path)


def _boundary_views(x, facets, values, nan, levels, cmap, names):
    """The boundary triangles of a 3D mesh at positions ``x`` from two opposite sides
    (orthographic), each triangle coloured by its nodes' mean value, grey where one is NaN."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    norm = plt.Normalize(levels[0], levels[-1])
    colours = plt.get_cmap(cmap)(norm(values[facets].mean(axis=1)))
    colours[np.any(nan[facets], axis=1)] = matplotlib.colors.to_rgba(NAN_COLOUR)
    fig = plt.figure(figsize=(9.0, 4.8), dpi=120, layout="constrained")
    axes = []
    lo, hi = x.min(axis=0), x.max(axis=0)
    for k, (azim, side) in enumerate(((-60.0, "seen from −x −y"), (120.0, "seen from +x +y"))):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        axes.append(ax)
        ax.add_collection3d(Poly3DCollection(x[facets], facecolors=colours,
                                             edgecolors=(0, 0, 0, 0.15), linewidths=0.2))
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(np.maximum(hi - lo, 1e-3 * float((hi - lo).max())), zoom=0.8)
        ax.set_proj_type("ortho")
        ax.view_init(elev=25.0, azim=azim)
        for axis, n in zip("xyz", names):
            getattr(ax, f"set_{axis}label")(f"{n} (cm)", fontsize=8)
        ax.tick_params(labelsize=6)
        ax.set_title(f"boundary, {side}", fontsize=8)
    artist = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    return artist, axes, fig


def filaments(path: Path, series: dict, frames: list[dict], lo, hi):
    """Scroll filaments over a run: their number and total length against time, and the
    centroid of each one sampled, projected on the x–y plane and coloured by time."""
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10.0, 4.2), dpi=120, layout="constrained")
    t = np.asarray(series["t_ms"])
    a1.step(t, series["length_cm"], where="post", color="C0", label="total length (cm)")
    a1.set_xlabel("t (ms)")
    a1.set_ylabel("total filament length (cm)")
    twin = a1.twinx()
    twin.step(t, series["filaments"], where="post", color="C1", label="filaments")
    twin.set_ylabel("filaments (count)")
    a1.set_title("Filaments over time")
    pts = [(fr["t"], *c[:2]) for fr in frames for c in fr["centroid_cm"]]
    a2.set_aspect("equal")
    a2.set_xlim(lo[0], hi[0])
    a2.set_ylim(lo[1], hi[1])
    a2.set_xlabel("X (cm)")
    a2.set_ylabel("Y (cm)")
    a2.set_title("Filament centroids (x–y)")
    if pts:
        p = np.asarray(pts)
        sc = a2.scatter(p[:, 1], p[:, 2], c=p[:, 0], s=6, cmap="viridis")
        fig.colorbar(sc, ax=a2, label="t (ms)")
    return _save(fig, path)


# -- sections through a 3D mesh ---------------------------------------------------------------

@dataclass(frozen=True)
class Section:
    """Where a plane cuts a mesh of simplices: for each cut cell, its polygon's corners in
    order (a segment for a triangle, a triangle or quadrilateral for a tetrahedron), each a
    point on a cut edge (a, b): (1 − t) P[a] + t P[b] for any positions P of the nodes, the
    reference ones or the deformed (x = X + u, exact for P1 u)."""

    groups: tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...]   # (a, b, t), each (n, corners)

    def polygons(self, positions: np.ndarray, dims=(0, 2)) -> list[np.ndarray]:
        """The polygons at ``positions``, in the coordinates ``dims`` (the plane's two)."""
        p = np.asarray(positions)[:, list(dims)]
        out = []
        for a, b, t in self.groups:
            out += list((1.0 - t)[..., None] * p[a] + t[..., None] * p[b])
        return out

    def __len__(self) -> int:
        return sum(len(a) for a, _, _ in self.groups)


def plane_section(points: np.ndarray, cells: np.ndarray, axis: int = 1,
                  offset: float = 0.0) -> Section:
    """The section of simplices (rows of ``cells``: triangles, or tetrahedra) by the plane
    ``points[:, axis] = offset`` (:class:`Section`). A node on the plane counts on the
    positive side, so a cell with a face in the plane is cut once, by its neighbour."""
    points, cells = np.asarray(points), np.asarray(cells)
    k = cells.shape[1]
    if k not in (3, 4):
        raise ValueError(f"plane_section cuts triangles or tetrahedra, not cells of {k} vertices")
    d = points[:, axis] - offset
    side = d >= 0
    npos = side[cells].sum(axis=1)
    groups = []
    for n in range(1, k):
        rows = cells[npos == n]
        if not len(rows):
            continue
        s = side[rows]
        order = np.argsort(~s, axis=1, kind="stable")     # the positive vertices first
        v = np.take_along_axis(rows, order, axis=1)
        pos, neg = v[:, :n], v[:, n:]
        if n == 1 or k - n == 1:                           # one vertex alone: a triangle / segment
            lone, rest = (pos[:, 0], neg) if n == 1 else (neg[:, 0], pos)
            a = np.repeat(lone[:, None], rest.shape[1], axis=1)
            b = rest
        else:                                              # tetrahedron, 2 + 2: a quadrilateral
            p1, p2, n1, n2 = pos[:, 0], pos[:, 1], neg[:, 0], neg[:, 1]
            a = np.stack([p1, p1, p2, p2], axis=1)
            b = np.stack([n1, n2, n2, n1], axis=1)
        t = d[a] / (d[a] - d[b])
        groups.append((a, b, t))
    return Section(tuple(groups))


def ecg(path: Path, t, signals: dict, unit: str = "units of the potential"):
    """The pseudo-ECG: one panel per electrode and lead, on a shared time axis."""
    names = list(signals)
    cols = 1 if len(names) <= 3 else 3
    rows = int(np.ceil(len(names) / cols))
    fig = _figure("Pseudo-ECG (infinite homogeneous volume conductor)",
                  (4.2 * cols, 1.7 * rows + 0.9))
    axes = fig.subplots(rows, cols, sharex=True, squeeze=False)
    for ax, name in zip(axes.flat, names):
        ax.plot(t, signals[name], lw=1.0)
        ax.axhline(0.0, color="0.7", lw=0.5)
        ax.set_title(name, fontsize=9, loc="left")
    for ax in axes.flat[len(names):]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("t (ms)")
    for ax in axes[:, 0]:
        ax.set_ylabel(f"φ ({unit})", fontsize=8)
    return _save(fig, path)


# -- differences from a reference run ----------------------------------------------------------

def differences_by_case(path: Path, cases: list[str], panels: dict, title: str,
                        reference: str = "none"):
    """Per case, a quantity's per-node difference from the ``reference`` run (this run
    minus it), one panel per quantity: ``panels`` maps its label (with unit) to one entry
    per case, ``(mean, max_abs)`` over the nodes or None (not measured). A bar at the mean,
    a line over ± the largest |difference| (every node's lies on it); each panel's axis
    symmetric about 0."""
    fig = _figure(title, (1.2 + 3.4 * len(panels), 3.8))
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    x = np.arange(len(cases))
    for ax, (label, values) in zip(axes, panels.items()):
        got = [abs(float(a)) for v in values if v is not None for a in v]
        m = 1.1 * max(got) if got and max(got) > 0 else 1.0
        first = next((k for k, v in enumerate(values) if v is not None), None)
        for k, v in enumerate(values):
            if v is None:
                ax.text(k, 0.0, "not\nmeasured", ha="center", va="center", fontsize=7,
                        color="0.4")
                continue
            mean, big = float(v[0]), abs(float(v[1]))
            ax.bar(k, mean, width=0.55, color="tab:red" if mean > 0 else "tab:blue",
                   label="mean over the nodes" if k == first else None)
            ax.annotate(f"{mean:.2g}", (k, mean), xytext=(9, 0), textcoords="offset points",
                        fontsize=7, va="center")
            ax.errorbar(k, 0.0, yerr=big, fmt="none", ecolor="0.25", capsize=4, lw=1.0,
                        label="± largest |difference| at a node" if k == first else None)
        ax.axhline(0.0, color="0.5", lw=0.6)
        ax.set_ylim(-m, m)
        ax.set_xticks(x, cases, fontsize=8)
        ax.set_xlim(-0.6, len(cases) - 0.4)
        ax.set_ylabel(label)
        ax.set_title(f"{label.split(' (')[0]}", fontsize=9)
    handles, labels = max((a.get_legend_handles_labels() for a in axes), key=lambda h: len(h[0]))
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncols=2, fontsize=8,
                   frameon=False)
    return _save(fig, path)
