"""What the solid and the feedback are to be (:class:`MechanicsSetup`), apart from the code
that runs them (:mod:`mefx.feedback`, which re-exports these names): a description made
and checked without dolfinx, so that a scenario is validated without loading the solver.
"""

from __future__ import annotations

from dataclasses import dataclass

from mefx.diffusion import StressAssistedDiffusion
from mefx.geometry import Block, Slab
from mefx.loading import Loading, TimeLaw
from mefx.mef import ActiveTension, StretchActivatedCurrent
from mefx.solid.bcs import DIRICHLET, common_law
from mefx.solid.model import CardiacModel
from mefx.solid.policy import SolverPolicy
from mefx.solid.slab import loading_bcs

INDEFINITE_POLICIES = ("error", "record")
SCHEMES = ("auto", "literal", "load-path")


@dataclass(frozen=True)
class LoadPathSettings:
    """Refine an interval of the table while linear interpolation at its midpoint misses
    the solved midpoint by more than ``tol_D`` (max over cells of abs(ΔD) / max(abs(D), D0)) or
    ``tol_lambda`` (max abs(Δλ)), down to intervals of 2^-max_depth."""

    initial_nodes: int = 9
    tol_D: float = 1e-3
    tol_lambda: float = 1e-4
    max_depth: int = 10

    def __post_init__(self):
        if self.initial_nodes < 2:
            raise ValueError(f"load-path initial_nodes must be >= 2, got {self.initial_nodes}")
        if not (self.tol_D > 0 and self.tol_lambda > 0):
            raise ValueError("load-path tolerances must be > 0")
        if self.max_depth < 1:
            raise ValueError(f"load-path max_depth must be >= 1, got {self.max_depth}")


@dataclass(frozen=True)
class MechanicsSetup:
    """The solid and the feedback. ``on_indefinite``: ``error`` stops the run with an error
    naming time, place and eigenvalue; ``record`` (for sweeps) stops it cleanly as
    "no propagation: indefinite diffusion".

    The solid's boundary conditions: ``loading`` (one of the paper's, on the slab's named
    edges, :mod:`mefx.solid.slab`) or ``bcs`` (:mod:`mefx.solid.bcs`, on any domain's
    named regions), exactly one of the two. ``model``: material, active stress and
    volumetric treatment (:class:`mefx.solid.CardiacModel`; the paper's by default).

    ``scheme``: ``literal`` solves the solid and reassembles D every step (the paper's
    scheme); ``load-path`` reuses states tabulated along the load path (valid when the
    state is a function of the load factor alone: a hydrostatic active term J-Cinv on an
    incompressible solid, every loaded condition on one time law); ``auto`` (default) takes
    ``load-path`` where it is valid, else ``literal``. ``load_path``: how finely the
    load-path table is refined (when it cannot be, the run falls back to ``literal`` and
    says so). ``solid_coarsening`` k: the solid on the slab with k times fewer squares per
    side than the EP's (k divides both counts; 1: the same mesh; a 3D slab also has
    max(1, nz // k) cubes through its thickness).
    ``z_faces`` (a 3D slab): ``plane``, u_z = 0 on both z faces (the 2D plane-strain slab
    extruded), or ``free``. ``fibre``: a constant fibre axis f0 (e1 when None), or
    ``fibres``: a fibre field (:mod:`mefx.geometry.fibres`: a rule or a file), built on the
    solid's mesh and renormalised where it is evaluated; f0 is the axis of λ = abs(F f0), of
    a fibre active stress and of an anisotropic tissue D (``sad.d_fibre``), s0 (n0) go to
    the materials that read them. ``potential_range``: (V_rest, V_peak) of the cell
    model's potential, which the SAC and T_a see as 0 and 1 (mefx.mef)."""

    loading: Loading | None = None
    model: CardiacModel = CardiacModel()
    newton: SolverPolicy = SolverPolicy()
    sad: StressAssistedDiffusion = StressAssistedDiffusion()
    sac: StretchActivatedCurrent = StretchActivatedCurrent()
    active: ActiveTension = ActiveTension()
    on_indefinite: str = "error"
    scheme: str = "auto"
    load_path: LoadPathSettings = LoadPathSettings()
    solid_coarsening: int = 1
    z_faces: str = "plane"
    fibre: tuple[float, ...] | None = None
    potential_range: tuple[float, float] = (0.0, 1.0)
    bcs: tuple | None = None
    fibres: object = None

    def __post_init__(self):
        if (self.loading is None) == (self.bcs is None):
            raise ValueError("the solid needs either a loading (the slab's) or bcs (on "
                             "named regions), not both and not neither")
        if not (isinstance(self.solid_coarsening, int) and self.solid_coarsening >= 1):
            raise ValueError(f"solid_coarsening must be an integer >= 1, got {self.solid_coarsening!r}")
        if self.fibre is not None and self.fibres is not None:
            raise ValueError("give a constant fibre axis or a fibre field, not both")
        if self.scheme == "load-path" and self.model.tension_moves_solid:
            raise ValueError(f"the load-path scheme needs the hydrostatic active term J-Cinv "
                             f"on an incompressible solid (T_a does not move the solid); "
                             f"{self.model.active_kind!r} does")
        if self.scheme == "load-path" and self.bcs is not None:
            common_law(self.bcs)        # raises where the loads follow different laws
        if self.on_indefinite not in INDEFINITE_POLICIES:
            raise ValueError(f"on_indefinite must be one of {INDEFINITE_POLICIES}")
        if self.scheme not in SCHEMES:
            raise ValueError(f"scheme must be one of {SCHEMES}, got {self.scheme!r}")
        held = (self.loading.dirichlet_components() if self.loading is not None else
                [b for b in self.bcs if isinstance(b, DIRICHLET) or type(b).__name__ == "Spring"])
        if not held and self.model.active_kind == "fibre":
            raise ValueError(f"{'loading ' + repr(self.loading.name) if self.loading else 'bcs'}"
                             " hold no boundary: a fibre-directed active stress would move the "
                             "solid rigidly")

    @property
    def law(self) -> TimeLaw:
        """The load path's time law: the loading's, or the one of the loaded bcs."""
        if self.loading is not None:
            return self.loading.law
        try:
            return common_law(self.bcs) or TimeLaw()
        except ValueError:
            return None

    def boundary_conditions(self, geometry) -> tuple:
        """The solid's bcs: the loading's on the slab's (or 3D slab's) named edges, or
        ``bcs`` as given."""
        if self.bcs is not None:
            return tuple(self.bcs)
        if not isinstance(geometry, (Slab, Block)):
            raise ValueError(f"the loading {self.loading.name!r} acts on the slab's edges; a "
                             f"{type(geometry).__name__} needs bcs by region")
        size = ((geometry.lx, geometry.ly) if isinstance(geometry, Slab)
                else (geometry.lx, geometry.ly, geometry.lz))
        return loading_bcs(self.loading, size, self.z_faces)

    @property
    def load_path_valid(self) -> bool:
        return not self.model.tension_moves_solid and self.law is not None

    @property
    def effective_scheme(self) -> str:
        if self.scheme != "auto":
            return self.scheme
        return "load-path" if self.load_path_valid else "literal"

    @property
    def scheme_reason(self) -> str:
        """Why ``effective_scheme`` is what it is (the run summary says it)."""
        if self.scheme != "auto":
            return f"{self.scheme}: asked for"
        if self.load_path_valid:
            return ("auto -> load-path: the active term J-Cinv is hydrostatic, so the solid's "
                    "state is a function of the load factor alone")
        if self.law is None:
            return "auto -> literal: the loaded boundary conditions follow different time laws"
        return (f"auto -> literal: the active term {self.model.active_kind} moves the solid with "
                "T_a, so the state is not a function of the load factor alone")

    @property
    def solves_mechanics(self) -> bool:
        """Free edges, no load and a hydrostatic T_a leave the slab in its reference state."""
        if self.bcs is not None:
            return True
        return (bool(self.loading.dirichlet_components()) or self.model.active_kind == "fibre"
                or (self.model.active is not None and not self.model.incompressible))
