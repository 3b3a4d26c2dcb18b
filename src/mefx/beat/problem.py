"""A beat scenario file as ``mefx run`` runs it: the same runner, observers, checkpoints
and summary as any scenario (:mod:`mefx.runner`), the run's coupling the ventricle's
(:class:`mefx.beat.coupling.VentricleCoupling`).

The beat's own keys are :mod:`mefx.beat.config`'s; ``[output]`` and ``[analysis]`` are
those of every scenario (:class:`mefx.scenario.OutputConfig`,
:class:`mefx.scenario.AnalysisConfig`: fields, checkpoints, probes, maps, the pseudo-ECG,
filaments), validated here with the names they have there. The run's summary holds the
beat's record and pressure–volume numbers under ``mechanics`` (``record``, ``pv``); a
biventricle's ``record`` is the LV's, with ``records`` and ``pv`` per cavity (``lv``,
``rv``).
"""

from __future__ import annotations

from dataclasses import dataclass

from pydantic import BaseModel, ConfigDict, ValidationError
from mpi4py import MPI

from mefx.beat.config import BeatScenario
from mefx.scenario import AnalysisConfig, OutputConfig, ScenarioError, _message


class _RunTables(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    output: OutputConfig = OutputConfig()
    analysis: AnalysisConfig = AnalysisConfig()


@dataclass(frozen=True)
class _Potential:
    potential_range: tuple[float, float]


class BeatProblem:
    """A validated beat scenario, read by the runner as it reads a
    :class:`~mefx.scenario.Scenario`: ``name``, ``time.duration``, ``output``,
    ``analysis``, ``tissue``, ``mesh``, no slab stimuli (the beat's excitation is its
    coupling's), and :meth:`simulation`, the coupled run it builds."""

    def __init__(self, beat: BeatScenario, source: str = "beat scenario"):
        self.beat = beat
        tables = {"output": {k: v for k, v in (beat.output.model_extra or {}).items()},
                  "analysis": dict(beat.analysis)}
        try:
            run = _RunTables.model_validate(tables)
        except ValidationError as e:
            raise ScenarioError("\n".join(f"{source}: {_message(err)}" for err in e.errors())) \
                from None
        self.output, self.analysis = run.output, run.analysis
        self.name, self.time, self.mesh, self.tissue = beat.name, beat.time, beat.mesh, beat.tissue
        self.stimulus: tuple = ()
        self.mef = _Potential(tuple(beat.feedback.potential_range))

    def model_dump(self, mode: str = "json") -> dict:
        return self.beat.model_dump(mode=mode)

    def check_dimensions(self, dim: int, where: str) -> None:
        """What the preflight asks of a ``[mesh] kind = "file"``: nothing here, as a beat
        file's vectors are 3D and its ventricle refuses a mesh that is not
        (:class:`~mefx.geometry.ventricle_file.VentricleFile`)."""

    def setup(self):
        return self.beat.setup()

    def simulation(self, comm: MPI.Comm = MPI.COMM_WORLD):
        """The coupled run: the ventricle's coupling (the biventricle's,
        :class:`mefx.beat.biventricle.BiventricleCoupling`, for ``[mesh] kind =
        "biventricle"``) and the EP it couples to."""
        from mefx.beat.coupling import VentricleCoupling
        from mefx.coupling import Simulation

        setup = self.setup()
        build = getattr(setup, "build_coupling", None)       # a BiventricleSetup
        coupling = build(comm) if build is not None else VentricleCoupling(setup, comm)
        return Simulation(coupling.electro_setup(), comm, coupling=coupling)
