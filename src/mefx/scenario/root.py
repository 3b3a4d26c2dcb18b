"""The root of a scenario (:class:`Scenario`): its sections and the rules across them."""

from __future__ import annotations

import sys

from pydantic import Field, PrivateAttr, model_validator

from mefx import stimulus as stim
from mefx import tissue
from mefx.analysis import registry
from mefx.impact import ImpactConfig
from mefx.loading import EDGE_NAMES
from mefx.scenario import output
from mefx.scenario._base import _Section
from mefx.scenario.electro import (DiffusionConfig, IonicConfig, MonodomainConfig, TimeConfig,
                                   TissueConfig)
from mefx.scenario.mechanics import MechanicsConfig, MefConfig
from mefx.scenario.mesh import BOUNDARY_REGIONS, MeshConfig, SlabMesh
from mefx.scenario.output import AnalysisConfig, OutputConfig
from mefx.scenario.stimuli import (BallStimulus, BoxStimulus, DiscStimulus, QuadrantStimulus,
                                   StimulusConfig, StripStimulus)


class Scenario(_Section):
    name: str = "scenario"
    """A name for the run (in summary.json)."""
    description: str = ""
    """Free text."""
    mesh: MeshConfig = SlabMesh()
    """The geometry: ``slab``, ``box``, ``file``, ``ellipsoid`` or ``lv-ellipsoid``."""
    time: TimeConfig = TimeConfig()
    """Time step and duration."""
    ionic: IonicConfig = IonicConfig()
    """The cell model."""
    diffusion: DiffusionConfig = DiffusionConfig()
    """The diffusion tensor in nondimensional units (without [tissue])."""
    monodomain: MonodomainConfig = MonodomainConfig()
    """The monodomain solve."""
    stimulus: tuple[StimulusConfig, ...] = ()
    """The stimuli ([[stimulus]] tables, one per stimulus)."""
    output: OutputConfig = OutputConfig()
    """What a run writes."""
    analysis: AnalysisConfig = AnalysisConfig()
    """What a run measures."""
    mechanics: MechanicsConfig | None = None
    """The solid (absent: electrophysiology only)."""
    mef: MefConfig = MefConfig()
    """Mechano-electric feedback: SAD, SAC and active tension."""
    tissue: TissueConfig | None = None
    """Tissue in physical units (replaces [diffusion])."""
    impact: ImpactConfig | None = None
    """A blow: a pressure pulse on a patch of the surface (:mod:`mefx.impact`)."""
    _mechanics_setup: object = PrivateAttr(None)

    @model_validator(mode="after")
    def _isotropic_with_mechanics(self):
        if self.mechanics is not None and self.diffusion.tensor is not None:
            raise ValueError("diffusion.tensor cannot be combined with [mechanics]: stress-"
                             "assisted diffusion starts from an isotropic diffusion.d0")
        if self.tissue is not None:
            if self.diffusion.model_fields_set:
                raise ValueError("[tissue] gives the diffusion tensor: remove [diffusion]")
            if self.mechanics is not None:
                raise ValueError("[tissue] cannot be combined with [mechanics] yet: stress-"
                                 "assisted diffusion starts from an isotropic diffusion.d0")
        elif any(isinstance(s.amplitude, str) for s in self.stimulus):
            raise ValueError("a stimulus amplitude with a unit needs [tissue] (χ and C_m)")
        return self

    def diffusion_value(self):
        """D0 or the constant tensor of [diffusion] (cm²/ms), or the tissue's tensor on
        its fibres (built on the mesh)."""
        if self.tissue is not None:
            return tissue.FibreDiffusion(self.tissue.build(), self.tissue.fibre_field(self.mesh))
        return self.diffusion.value()

    @model_validator(mode="after")
    def _slab_stimuli(self):
        """Strips and quadrants are drawn on the slab, or on a box through all of z (the
        paper's protocol on a 3D slab); the solid runs on either, of simplices."""
        if self.mesh.kind == "slab":
            return self
        for k, s in enumerate(self.stimulus):
            if (self.mesh.kind != "box" and isinstance(s, (StripStimulus, QuadrantStimulus))) or (
                    isinstance(s, DiscStimulus) and s.centre is None):
                raise ValueError(f"stimulus[{k}]: a {s.region} is drawn on the slab; on a "
                                 f"{self.mesh.kind} mesh use box, ball or tagged")
        m = self.mechanics
        if m is not None and self.mesh.kind == "box" and self.mesh.cell != "tetrahedron":
            raise ValueError(f"[mechanics] runs on simplices: a box of tetrahedra, not of "
                             f"{self.mesh.cell}")
        if m is not None and self.mesh.kind not in ("slab", "box") and m.bcs is None:
            raise ValueError(f"mechanics.bcs: the {self.mesh.kind} mesh has no slab edges for a "
                             "loading; give the boundary conditions by region")
        regions = BOUNDARY_REGIONS.get(self.mesh.kind)
        if m is not None and m.bcs is not None and regions is not None:
            for k, bc in enumerate(m.bcs):
                if bc.region not in regions:
                    raise ValueError(f"mechanics.bcs[{k}].region: the {self.mesh.kind} has no "
                                     f"boundary region {bc.region!r}; it has {', '.join(regions)}")
        return self

    @model_validator(mode="after")
    def _helix_on_its_surfaces(self):
        if self.mesh.kind == "lv-ellipsoid":
            return self
        for where, section in (("mechanics", self.mechanics), ("tissue", self.tissue)):
            f = section.fibres if section is not None else None
            if f is not None and f.kind == "helix" and (f.endo is None or f.epi is None):
                raise ValueError(f"{where}.fibres: the helix rule takes its surfaces from an "
                                 f"lv-ellipsoid mesh; on a {self.mesh.kind} mesh give endo and epi")
        return self

    @model_validator(mode="after")
    def _potential_scale_known(self):
        if (self.mechanics is not None and self.ionic.model is not None
                and self.mef.potential_range is None):
            raise ValueError("mef.potential_range: the SAC and T_a are written for a potential "
                             "from 0 (rest) to 1 (peak); give [rest, peak] of "
                             f"{self.ionic.model!r}'s {self.ionic.potential!r}")
        return self

    def potential_range(self) -> tuple[float, float]:
        return self.mef.potential_range or (0.0, 1.0)

    def vectors(self) -> list[tuple[str, tuple[float, ...]]]:
        """Every point or direction the scenario gives, by field: each must have as many
        components as the mesh has dimensions."""
        out = []
        if self.mechanics is not None and self.mechanics.fibre is not None:
            out.append(("mechanics.fibre", self.mechanics.fibre))
        for k, bc in enumerate((self.mechanics.bcs or ()) if self.mechanics is not None else ()):
            for name in ("vector", "value"):
                v = getattr(bc, name)
                if isinstance(v, tuple):
                    out.append((f"mechanics.bcs[{k}].{name}", v))
        if self.tissue is not None and "fibre" in self.tissue.model_fields_set:
            out.append(("tissue.fibre", self.tissue.fibre))
        if self.analysis.probe is not None:
            out.append(("analysis.probe", self.analysis.probe))
        for k, s in enumerate(self.stimulus):
            if isinstance(s, BallStimulus):
                out.append((f"stimulus[{k}].centre", s.centre))
        return out

    def check_dimensions(self, dim: int, what: str) -> None:
        """Refuse a vector whose length is not the mesh's dimension ``dim`` (``what``:
        the mesh, for the message)."""
        for name, v in self.vectors():
            if len(v) != dim:
                raise ValueError(f"{name}: {len(v)} components on {what} ({dim}D); give {dim}")
        for k, s in enumerate(self.stimulus):
            if isinstance(s, BoxStimulus) and s.z is not None and dim == 2:
                raise ValueError(f"stimulus[{k}].z: the mesh is 2D; leave z out")

    @model_validator(mode="after")
    def _vectors_fit_the_mesh(self):
        dim = {"slab": 2, "box": 3}.get(self.mesh.kind)
        if dim is not None:          # a mesh file's dimension is known once it is read
            self.check_dimensions(dim, f"a {self.mesh.kind} mesh")
        f = self.mechanics.fibre if self.mechanics is not None else None
        if f is not None and not any(f):
            raise ValueError("mechanics.fibre: the zero vector has no direction")
        return self

    @model_validator(mode="after")
    def _tensor_fits_the_mesh(self):
        t = self.diffusion.tensor
        dim = {"slab": 2, "box": 3}.get(self.mesh.kind)
        if t is not None and dim is not None and len(t) != dim:
            raise ValueError(f"diffusion.tensor: a {len(t)}×{len(t)} tensor on a {dim}D "
                             f"{self.mesh.kind} mesh; give {dim}×{dim}")
        return self

    @model_validator(mode="after")
    def _coarsening_divides(self):
        k = self.mechanics.solid_coarsening if self.mechanics is not None else 1
        if k > 1 and self.mesh.kind in ("slab", "box"):
            g = self.mesh.geometry()
            nx, ny = g.nx, g.ny
            if nx % k or ny % k:
                raise ValueError(f"mechanics.solid_coarsening: {k} must divide the slab's "
                                 f"{nx} × {ny} squares")
        return self

    @model_validator(mode="after")
    def _observer_rules(self):
        """Each optional observer's rule across sections (its ``check``), as it names it."""
        for spec in registry.specs():
            if spec.check is not None and spec.declared_in(self.analysis):
                spec.check(self)
        return self

    @model_validator(mode="after")
    def _impact_fits(self):
        imp = self.impact
        if imp is None:
            return self
        if self.mechanics is None:
            raise ValueError("impact: a blow is a load on the solid; add [mechanics]")
        if self.mesh.kind != "slab":
            raise ValueError(f"impact: the patch is cut from a slab's edge; not on a "
                             f"{self.mesh.kind} mesh yet")
        if len(imp.centre) != 2:
            raise ValueError(f"impact.centre: {len(imp.centre)} components on a slab (2D); give 2")
        if imp.surface not in EDGE_NAMES:
            raise ValueError(f"impact.surface: the slab has no boundary region {imp.surface!r}; "
                             f"it has {', '.join(EDGE_NAMES)}")
        return self

    @model_validator(mode="after")
    def _mechanics_builds(self):
        """The solid's setup is built here, once, and the run uses it: its rules (those of
        :class:`mefx.feedback.MechanicsSetup` and of what it holds: the scheme against the
        active term, one fibre source, a held boundary under a fibre stress) refuse the
        scenario before anything is built, named by the field they concern."""
        if self.mechanics is None:
            return self
        try:
            self._mechanics_setup = self._build_mechanics()
        except ValueError as e:
            raise ValueError(_named(str(e), _SETUP_FIELDS, "mechanics")) from None
        return self

    def _build_mechanics(self):
        from mefx.feedback_setup import LoadPathSettings, MechanicsSetup

        m = self.mechanics
        mef = self.mef
        loading, bcs = m.build_loading(), m.build_bcs()
        if self.impact is not None:          # the blow joins the solid's conditions
            from mefx.impact import impact_bcs

            bcs = impact_bcs(bcs, loading, self.mesh.geometry(), m.z_faces, self.impact.build())
            loading = None
        return MechanicsSetup(loading, m.model(), m.newton(), mef.sad(self.diffusion.d0),
                              mef.sac(), mef.active_tension(), mef.on_indefinite, m.scheme,
                              LoadPathSettings(**m.load_path.model_dump()), m.solid_coarsening,
                              m.z_faces, m.fibre, self.potential_range(),
                              bcs=bcs, fibres=m.fibre_field(self.mesh))

    def mechanics_setup(self):
        """The :class:`mefx.feedback.MechanicsSetup` of [mechanics] and [mef] (None without a
        solid): the one validation built."""
        return self._mechanics_setup

    def stimuli(self) -> tuple[stim.Stimulus, ...]:
        slab = self.mesh.geometry() if self.mesh.kind in ("slab", "box") else None
        t = self.tissue.build() if self.tissue is not None else None
        return tuple(s.build(slab, t) for s in self.stimulus)


_SETUP_FIELDS = (("load-path scheme", "mechanics.scheme", "; use scheme = literal or auto"),
                 ("fibre axis or a fibre field", "mechanics.fibres",
                  " (mechanics.fibre or [mechanics.fibres])"),
                 ("hold no boundary", "mechanics.bcs", ""),
                 ("different time laws", "mechanics.bcs", ""))
"""The field a MechanicsSetup refusal concerns (by the words that say it) and a hint."""


def _named(message: str, fields, section: str) -> str:
    for words, field, hint in fields:
        if words in message:
            return f"{field}: {message}{hint}"
    return f"{section}: {message}"


_BUILT = (Scenario, AnalysisConfig, registry.keyed())
"""The schema as imported: its classes and the observers it holds."""


def rebuild() -> None:
    """Make :class:`Scenario` and :class:`AnalysisConfig` again from the registered observers
    (:func:`mefx.analysis.registry.register` calls it): the new ``Scenario`` is a subclass of
    the one imported, its ``analysis`` the new section, and ``mefx.scenario`` names both."""
    global Scenario, AnalysisConfig
    base, base_analysis, base_specs = _BUILT
    specs = registry.keyed()
    if specs == base_specs:
        Scenario, AnalysisConfig = base, base_analysis
    else:
        AnalysisConfig = output.analysis_config(specs)
        field = Field(AnalysisConfig(), description=base.model_fields["analysis"].description)
        Scenario = type("Scenario", (base,), {"__module__": __name__, "__qualname__": "Scenario",
                                              "__annotations__": {"analysis": AnalysisConfig},
                                              "analysis": field})
    package = sys.modules.get("mefx.scenario")
    if package is not None:
        package.Scenario, package.AnalysisConfig = Scenario, AnalysisConfig


registry.on_change(rebuild)
