"""A beat's ``[mesh] kind = "file"``: a user's ventricle mesh
(:class:`mefx.geometry.ventricle_file.VentricleFile`), read and checked here without
dolfinx: the file's name and unit, its surfaces' names, and the fibres (the Laplace–helix
rule or an ``.npz`` of vectors, whose arrays are checked here; that its points are the
mesh's nodes is checked when the mesh is read). Paths are relative to the beat file
(:func:`local_paths`)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

PositiveFloat = Annotated[float, Field(gt=0)]


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, use_attribute_docstrings=True)


class BeatMeshFibres(_Section):
    """The fibres of a ventricle from a file: ``rule`` (the Laplace–helix rule: t harmonic,
    0 on the endocardium, 1 on the epicardium; f0 at the helix angle α = α_endo +
    (α_epi − α_endo) t from the circumferential direction, s0 along ∇t) or ``file`` (an
    ``.npz`` with ``points`` (N, 3) in the mesh's ``unit`` and ``f0`` (N, 3), optionally
    ``s0`` and ``n0``, at the nodes of the mesh's P2 space: each node takes the vectors of
    its point, found by position within ``tolerance``)."""

    kind: Literal["rule", "file"] = "rule"
    """``rule`` or ``file``."""
    helix_deg: tuple[float, float] = (60.0, -60.0)
    """``rule``: the helix angle at the endocardium and at the epicardium, degrees (±180)."""
    path: str | None = None
    """``file``: the ``.npz`` (points, f0, optionally s0 and n0), relative to the beat file."""
    tolerance: PositiveFloat = 1e-6
    """``file``: the largest distance, cm, between a node and its point."""

    @model_validator(mode="after")
    def _source(self):
        for k, a in enumerate(self.helix_deg):
            if not (math.isfinite(a) and -180 <= a <= 180):
                raise ValueError(f"helix_deg[{k}] must be an angle within ±180°, got {a!r}")
        if self.kind == "rule":
            if self.path is not None:
                raise ValueError("path must not be given for the rule's fibres (kind = "
                                 "\"file\" reads a file)")
            return self
        if self.path is None:
            raise ValueError("path must be given: kind = \"file\" reads the .npz of the "
                             "fibre vectors")
        check_fibre_arrays(self.path)
        return self


def check_fibre_arrays(path: str) -> None:
    """ValueError, one line naming the array, unless ``path`` is an ``.npz`` holding
    ``points`` (N, 3) and ``f0`` (N, 3), and ``s0``, ``n0`` (N, 3) both or neither, every
    vector finite and f0 nowhere zero."""
    import numpy as np

    if not Path(path).is_file():
        raise ValueError(f"path {path} is not a file")
    try:
        with np.load(path) as data:
            arrays = {k: np.asarray(data[k]) for k in data.files}
    except (OSError, ValueError) as e:
        raise ValueError(f"path {path} is not an .npz of arrays ({type(e).__name__})") from None
    missing = [k for k in ("points", "f0") if k not in arrays]
    if missing:
        raise ValueError(f"path {path} has no {' and no '.join(missing)} (it has "
                         f"{', '.join(sorted(arrays)) or 'nothing'})")
    if ("s0" in arrays) != ("n0" in arrays):
        raise ValueError(f"path {path} must hold both s0 and n0, or neither")
    n = len(arrays["points"])
    for k in ("points", "f0", "s0", "n0"):
        if k not in arrays:
            continue
        a = arrays[k]
        if a.ndim != 2 or a.shape[1] != 3:
            raise ValueError(f"path {path}: {k} must be (N, 3), got {tuple(a.shape)}")
        if len(a) != n:
            raise ValueError(f"path {path}: {k} holds {len(a)} vectors, points {n}: one "
                             "vector per point")
        if not np.isfinite(a).all():
            raise ValueError(f"path {path}: {k} is not finite everywhere")
    if not (np.linalg.norm(arrays["f0"], axis=1) > 0).all():
        raise ValueError(f"path {path}: f0 has a zero vector")


class BeatMeshFile(_Section):
    """A ventricle from a mesh file (:class:`mefx.geometry.ventricle_file.VentricleFile`):
    gmsh ``.msh`` (its physical groups the regions) or XDMF (the facet tags of the grid
    ``facet_tags``, named by ``facet_regions``), relative to the beat file, coordinates in
    ``unit``. The facet regions ``endocardium``, ``epicardium`` and ``base`` are the
    surfaces the beat loads (the cavity pressure), holds (the supports) and closes the
    cavity with: the cavity's reference volume is the endocardium closed by the base's
    plane, computed on the mesh. The fibres: ``[mesh.fibres]``. The EP runs on this mesh
    or on it refined (``ep.refinement``: the fibres interpolated there) and is excited on
    the endocardium."""

    kind: Literal["file"]
    """``file``: a ventricle read from a mesh file."""
    path: str
    """The mesh file (.msh or .xdmf), relative to the beat file."""
    unit: str = "cm"
    """Length unit of the file's coordinates (any pint length: mm, um, cm, m)."""
    mesh_name: str = "mesh"
    """XDMF: the name of the mesh grid."""
    facet_tags: str | None = None
    """XDMF: the name of the grid of facet tags."""
    facet_regions: dict[str, int] = Field(default_factory=dict)
    """XDMF: region names for facet tag values (name = value)."""
    endocardium: str = "endocardium"
    """The file's region of the endocardium (the cavity's surface)."""
    epicardium: str = "epicardium"
    """The file's region of the epicardium."""
    base: str = "base"
    """The file's region of the base (planar: it closes the cavity)."""
    fibres: BeatMeshFibres = BeatMeshFibres()
    """The fibres: the Laplace–helix rule (the default) or a file (``[mesh.fibres]``)."""

    @model_validator(mode="after")
    def _readable(self):
        from mefx.geometry.domain import GeometryError
        from mefx.geometry.meshfile import MeshFile, length_in_cm

        if not Path(self.path).is_file():
            raise ValueError(f"path {self.path} is not a file")
        try:
            length_in_cm(self.unit)
        except GeometryError as e:
            raise ValueError(str(e)) from None
        try:
            MeshFile(self.path, self.unit, self.mesh_name, None, self.facet_tags, (),
                     tuple(self.facet_regions.items()))
        except GeometryError as e:
            raise ValueError(f"path {e}") from None
        for name in ("endocardium", "epicardium", "base"):
            if not getattr(self, name):
                raise ValueError(f"{name} must name a facet region of the file")
        return self

    def geometry(self):
        from mefx.geometry.fibres import FibreFile
        from mefx.geometry.meshfile import MeshFile, length_in_cm
        from mefx.geometry.ventricle_file import VentricleFile

        mesh = MeshFile(self.path, self.unit, self.mesh_name, None, self.facet_tags, (),
                        tuple(self.facet_regions.items()))
        f = self.fibres
        fibres = (FibreFile(f.path, length_in_cm(self.unit), f.tolerance)
                  if f.kind == "file" else None)
        return VentricleFile(mesh, self.endocardium, self.epicardium, self.base,
                             tuple(f.helix_deg), fibres)


def local_paths(data: dict, folder: Path | None) -> dict:
    """``[mesh] path`` and ``[mesh.fibres] path`` of a ``kind = "file"`` mesh made full
    paths from ``folder`` (the beat file's), where they are relative."""
    mesh = data.get("mesh")
    if folder is None or not (isinstance(mesh, dict) and mesh.get("kind") == "file"):
        return data
    mesh = dict(mesh)
    if isinstance(mesh.get("path"), str) and not Path(mesh["path"]).is_absolute():
        mesh["path"] = str((folder / mesh["path"]).resolve())
    fibres = mesh.get("fibres")
    if isinstance(fibres, dict) and isinstance(fibres.get("path"), str) \
            and not Path(fibres["path"]).is_absolute():
        mesh["fibres"] = {**fibres, "path": str((folder / fibres["path"]).resolve())}
    return {**data, "mesh": mesh}


def check_file_beat(scenario) -> None:
    """The rules across sections for a beat on a ventricle from a file (``scenario`` a
    :class:`~mefx.beat.config.BeatScenario` with ``[mesh] kind = "file"``): the
    windkessel's one cavity bounded by the endocardium, excited on the endocardium (the
    wall's apex-to-base bands are the lv-ellipsoid's). ValueError naming the key."""
    if scenario.circulation.kind != "windkessel":
        raise ValueError(f"circulation.kind: a ventricle from a file is loaded by the "
                         f"windkessel, not {scenario.circulation.kind}")
    for k, c in enumerate(scenario.cavity):
        if c.region not in ("endocardium", "endo"):
            raise ValueError(f"cavity[{k}].region: the cavity of a ventricle from a file is "
                             f"its endocardium (mesh.endocardium names the file's region), "
                             f"not {c.region!r}")
    if scenario.stimulus.excite != "endocardium":
        raise ValueError(f"stimulus.excite: a ventricle from a file is excited on its "
                         f"endocardium, not {scenario.stimulus.excite!r}")
