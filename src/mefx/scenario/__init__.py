"""Scenario files: TOML validated into typed, immutable objects.

Every field has the paper's value as its default, so a scenario states only what differs.
Unknown keys, wrong types and out-of-range values are rejected with a message that names
the field (``ScenarioError``), before anything is computed or written.

Reading and checking a scenario imports no dolfinx, PETSc or UFL: what it validates
against (geometries, materials, boundary conditions, the mechanics setup) are plain
descriptions, and the solvers are imported by the methods that build them (a test keeps it
so: tests/test_config_light.py).

The sections live in the modules of this package, each table where its kind is:
:mod:`~mefx.scenario.mesh` (``[mesh]``), :mod:`~mefx.scenario.electro` (``[time]``,
``[ionic]``, ``[diffusion]``, ``[tissue]``, ``[monodomain]``), :mod:`~mefx.scenario.stimuli`
(``[[stimulus]]``), :mod:`~mefx.scenario.output` (``[output]``, ``[analysis]``: the run's
keys and those the optional observers of :mod:`mefx.analysis.registry` declare),
:mod:`~mefx.scenario.mechanics` (``[mechanics]``, ``[mef]``), :mod:`~mefx.scenario.root`
(:class:`Scenario` and the rules across sections) and :mod:`~mefx.scenario.reading`
(:func:`load`, :func:`from_dict`, the one-line messages). Every name is also here, where
it always was.
"""

from mefx.errors import ScenarioError
from mefx.analysis.declarations.ecg import EcgConfig
from mefx.scenario._base import NonNegFloat, PositiveFloat, _Section
from mefx.scenario.electro import (DiffusionConfig, EllipsoidFibreConfig, FibreConfig,
                                   FibreFileConfig, FibreRuleConfig, HelixFibreConfig,
                                   IonicConfig, MonodomainConfig, TimeConfig, TissueConfig)
from mefx.scenario.mechanics import (BC_FIELDS, BcConfig, DisplacedConfig, LoadPathConfig,
                                     MechanicsConfig, MefConfig, TimeLawConfig, TractionConfig)
from mefx.scenario.mesh import (BOUNDARY_REGIONS, _MESHES, BoxMesh, EllipsoidMesh, FileMesh,
                                LvEllipsoidMesh, MeshConfig, SlabMesh, _mesh_kind)
from mefx.scenario.output import OutputConfig, RunKeys, analysis_config
from mefx.scenario.root import _SETUP_FIELDS, AnalysisConfig, Scenario, _named, rebuild
from mefx.scenario.stimuli import (_STIMULI, BallStimulus, BoxStimulus, DiscStimulus,
                                   QuadrantStimulus, StimulusConfig, StripStimulus,
                                   TaggedStimulus, _StimulusBase)
from mefx.scenario.reading import (_FIBRES, _location, _message, _section_at, builtin,
                                   builtin_text, from_dict, load)

__all__ = ["AnalysisConfig", "BC_FIELDS", "BOUNDARY_REGIONS", "BallStimulus", "BcConfig",
           "BoxMesh", "BoxStimulus", "DiffusionConfig", "DiscStimulus", "DisplacedConfig",
           "EcgConfig", "EllipsoidFibreConfig", "EllipsoidMesh", "FibreConfig",
           "FibreFileConfig", "FibreRuleConfig", "FileMesh", "HelixFibreConfig", "IonicConfig",
           "LoadPathConfig", "LvEllipsoidMesh", "MechanicsConfig", "MefConfig", "MeshConfig",
           "MonodomainConfig", "NonNegFloat", "OutputConfig", "PositiveFloat",
           "QuadrantStimulus", "RunKeys", "Scenario", "ScenarioError", "SlabMesh",
           "StimulusConfig", "StripStimulus", "TaggedStimulus", "TimeConfig", "TimeLawConfig",
           "TissueConfig", "TractionConfig", "analysis_config", "builtin", "builtin_text",
           "from_dict", "load", "rebuild"]
