"""mefx: cardiac electromechanics with mechano-electric feedback on FEniCSx.

The PyPI build of dolfinx links against the MPI that mpi4py loads: ``mpi4py.MPI`` must be
imported before dolfinx or petsc4py, or ``libmpi.so.12`` is not found. Importing it here,
first, makes every ``import mefx...`` safe in any order.

The public API (imported on first use, so that ``import mefx`` stays light; the beating
heart too: ``mefx.load_beat_scenario``, ``mefx.BeatSetup``, ``mefx.Beat``,
``mefx.LeftVentricle``, ``mefx.Biventricle``, ``mefx.Windkessel``, ...)::

    import mefx
    sc = mefx.load_scenario("s.toml")            # or mefx.builtin_scenario("demo")
    result = mefx.run(sc, "out/run")             # the summary dict (rank 0)

    setup = mefx.ElectroSetup(geometry=mefx.Block.with_spacing(2.0, 0.7, 0.3, 0.02),
                              ionic=mefx.OdeModel.load("tentusscher-panfilov-2006-epi"),
                              diffusion=mefx.Tissue().tensor(), dt=0.05)
    with mefx.Simulation(setup) as sim:
        act = mefx.ActivationTimes(threshold=0.0)
        sim.run(150.0, [act])                      # any observer: start / after_step / finish
"""

import os as _os

# PETSc's own signal handler turns SIGINT/SIGTERM into error blocks on every rank; mefx
# stops on them itself (a clean, resumable stop), so PETSc is asked to leave them alone.
if "-no_signal_handler" not in _os.environ.get("PETSC_OPTIONS", ""):
    _os.environ["PETSC_OPTIONS"] = (_os.environ.get("PETSC_OPTIONS", "") + " -no_signal_handler").strip()

from mpi4py import MPI  # noqa: F401,E402  (must precede dolfinx / petsc4py)

__version__ = "0.1.0"

_API = {
    # scenarios and runs
    "load_scenario": ("mefx.scenario", "load"), "builtin_scenario": ("mefx.scenario", "builtin"),
    "scenario_from_dict": ("mefx.scenario", "from_dict"), "Scenario": ("mefx.scenario", "Scenario"),
    "ScenarioError": ("mefx.scenario", "ScenarioError"), "run": ("mefx.runner", "run"),
    "electro_setup": ("mefx.runner", "electro_setup"),
    "ElectroSetup": ("mefx.coupling", "ElectroSetup"), "Simulation": ("mefx.coupling", "Simulation"),
    "reproduce": ("mefx.experiments", "reproduce"),
    # geometry, tissue, stimuli
    "Slab": ("mefx.geometry", "Slab"), "Block": ("mefx.geometry", "Block"),
    "MeshFile": ("mefx.geometry", "MeshFile"), "Domain": ("mefx.geometry", "Domain"),
    "GeometryError": ("mefx.geometry", "GeometryError"),
    "TruncatedEllipsoid": ("mefx.geometry.shapes", "TruncatedEllipsoid"),
    "ConstantFibres": ("mefx.geometry.fibres", "ConstantFibres"),
    "RotatingFibres": ("mefx.geometry.fibres", "RotatingFibres"),
    "FibreFile": ("mefx.geometry.fibres", "FibreFile"),
    "Tissue": ("mefx.tissue", "Tissue"), "FibreDiffusion": ("mefx.tissue", "FibreDiffusion"),
    "Stimulus": ("mefx.stimulus", "Stimulus"), "Box": ("mefx.stimulus", "Box"),
    "Ball": ("mefx.stimulus", "Ball"), "Disc": ("mefx.stimulus", "Disc"),
    "Tagged": ("mefx.stimulus", "Tagged"),
    # cell models
    "FentonKarma": ("mefx.ionic", "FentonKarma"), "OdeModel": ("mefx.cells", "OdeModel"),
    "integrate_cell": ("mefx.cells", "integrate"),
    # mechanics
    "MechanicsSetup": ("mefx.feedback", "MechanicsSetup"),
    "Solid": ("mefx.solid", "Solid"), "CardiacModel": ("mefx.solid", "CardiacModel"),
    "SolverPolicy": ("mefx.solid", "SolverPolicy"), "SolidDiverged": ("mefx.solid", "SolidDiverged"),
    "Incompressible": ("mefx.solid", "Incompressible"), "Penalty": ("mefx.solid", "Penalty"),
    "Fixed": ("mefx.solid", "Fixed"), "Displacement": ("mefx.solid", "Displacement"),
    "Pressure": ("mefx.solid", "Pressure"), "Traction": ("mefx.solid", "Traction"),
    "Spring": ("mefx.solid", "Spring"), "ActiveStress": ("mefx.solid", "ActiveStress"),
    "NeoHookean": ("mefx.solid", "NeoHookean"), "MooneyRivlin": ("mefx.solid", "MooneyRivlin"),
    "Guccione": ("mefx.solid", "Guccione"), "HolzapfelOgden": ("mefx.solid", "HolzapfelOgden"),
    # the beating heart
    "BeatSetup": ("mefx.beat.setup", "BeatSetup"), "Beat": ("mefx.beat.loop", "Beat"),
    "VentricleCoupling": ("mefx.beat.coupling", "VentricleCoupling"),
    "BiventricleCoupling": ("mefx.beat.biventricle", "BiventricleCoupling"),
    "LeftVentricle": ("mefx.geometry.ventricle", "LeftVentricle"),
    "Biventricle": ("mefx.geometry.biventricle", "Biventricle"),
    "VentricleFile": ("mefx.geometry.ventricle_file", "VentricleFile"),
    "Windkessel": ("mefx.circulation.windkessel", "Windkessel"),
    "BiventricularLoop": ("mefx.circulation.closed_loop", "BiventricularLoop"),
    "pv_metrics": ("mefx.beat.metrics", "pv_metrics"),
    "load_beat_scenario": ("mefx.beat.config", "load"),
    # analysis
    "ActivationTimes": ("mefx.analysis.activation", "ActivationTimes"),
    "planar_cv": ("mefx.analysis.cv", "planar_cv"),
    "SpiralTips": ("mefx.analysis.tips", "SpiralTips"),
    "PseudoECG": ("mefx.analysis.ecg", "PseudoECG"), "EcgSettings": ("mefx.analysis.ecg", "EcgSettings"),
    "RepolarisationMaps": ("mefx.analysis.maps", "RepolarisationMaps"),
    "read_fields": ("mefx.io.fields", "read_fields"),
    # demos
    "demo_size": ("mefx.demo_sizes", "demo_size"),
}

__all__ = ["__version__", *_API]


def __getattr__(name: str):
    if name not in _API:
        raise AttributeError(f"module 'mefx' has no attribute {name!r}")
    from importlib import import_module

    module, attr = _API[name]
    value = getattr(import_module(module), attr)
    globals()[name] = value
    return value


def __dir__():
    return sorted(__all__)
