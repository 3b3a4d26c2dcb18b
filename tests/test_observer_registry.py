"""An optional observer is one declaration (:mod:`mefx.analysis.registry`): a toy one,
declared in this file alone, gets its own ``[analysis]`` key, runs when a scenario names
it, writes its own file, has its rule checked with the scenario's, and ``clear_outputs``
(``--force``) removes its file: neither the runner nor :mod:`mefx.scenario` names it."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from mefx import runner, scenario
from mefx.analysis import registry
from mefx.analysis.base import Outputs
from mefx.analysis.registry import ObserverSpec, Section

SLAB = {"mesh": {"length": 1.0, "n": 10}, "time": {"dt": 0.1, "duration": 3.0},
        "stimulus": [{"region": "strip"}], "output": {"fields": False, "checkpoint_interval": None}}


class StepCounter(Outputs):
    """Counts the steps it sees after ``from_ms``; writes the count to toy.txt."""

    def __init__(self, from_ms: float):
        self.from_ms, self.n = from_ms, 0

    def start(self, sim):
        self.n = 0

    def after_step(self, sim):
        self.n += sim.t > self.from_ms + 1e-9

    def finish(self, sim):
        return {"toy_steps": self.n}

    def write_outputs(self, run):
        (run.folder / "toy.txt").write_text(f"{self.n}\n")


class ToyKeys(Section):
    toy_count: bool = False
    """Count the steps (toy.txt)."""
    toy_from_ms: float = 0.0
    """Count from this time, ms."""


def build(sc, ctx):
    return [StepCounter(sc.analysis.toy_from_ms)] if sc.analysis.toy_count else []


def check(sc):
    if sc.analysis.toy_from_ms > sc.time.duration:
        raise ValueError("analysis.toy_from_ms: after the end of the run")


@pytest.fixture
def toy():
    before = scenario.Scenario
    spec = registry.register(ObserverSpec("toy", ToyKeys, build, outputs=("toy.txt",),
                                          check=check))
    yield spec
    registry.unregister("toy")
    assert scenario.Scenario is before             # the schema as it was


def with_analysis(**keys) -> dict:
    return {**SLAB, "analysis": keys}


def test_a_registered_observer_runs_writes_its_file_and_force_removes_it(toy, tmp_path):
    sc = scenario.from_dict(with_analysis(toy_count=True, toy_from_ms=1.0), "toy")
    out = tmp_path / "run"
    result = runner.run(sc, out, show_progress=False)
    steps_after = round((3.0 - 1.0) / 0.1)               # the steps with t in (1, 3] ms
    assert result["toy_steps"] == steps_after == 20
    assert (out / "toy.txt").read_text() == f"{steps_after}\n"
    assert "toy.txt" in result["files"]
    (out / "notes.txt").write_text("mine")
    removed = runner.clear_outputs(out)
    assert "toy.txt" in removed and "summary.json" in removed
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]


def test_its_keys_are_the_schemas_and_off_by_default(toy, tmp_path):
    keys = list(scenario.AnalysisConfig.model_fields)
    assert keys[-2:] == ["toy_count", "toy_from_ms"]             # after the built-in ones
    assert scenario.AnalysisConfig.model_fields["toy_count"].description == \
        "Count the steps (toy.txt)."
    assert isinstance(scenario.from_dict(SLAB), runner.Scenario)  # a subclass of the imported
    result = runner.run(scenario.from_dict(SLAB), tmp_path / "plain", show_progress=False)
    assert "toy_steps" not in result and not (tmp_path / "plain" / "toy.txt").exists()


def test_its_rule_and_its_types_refuse_a_scenario_naming_the_field(toy):
    with pytest.raises(scenario.ScenarioError,
                       match=r"^toy: analysis.toy_from_ms: after the end of the run$"):
        scenario.from_dict(with_analysis(toy_from_ms=5.0), "toy")
    with pytest.raises(scenario.ScenarioError, match=r"^toy: analysis.toy_count: Input should "
                                                     r"be a valid boolean"):
        scenario.from_dict(with_analysis(toy_count="often"), "toy")


def test_unregistered_its_key_is_unknown_again():
    with pytest.raises(scenario.ScenarioError, match=r"analysis.toy_count: unknown field; "
                                                     r"allowed: activation_threshold, "):
        scenario.from_dict(with_analysis(toy_count=True), "toy")
    assert "toy.txt" not in runner.outputs()


def test_a_key_another_observer_declares_is_refused_and_nothing_changes():
    class Again(Section):
        maps: bool = False
        """The maps' key again."""

    before = (scenario.Scenario, registry.specs())
    with pytest.raises(ValueError, match=r"^analysis.maps: declared by maps and by again$"):
        registry.register(ObserverSpec("again", Again, build))
    assert (scenario.Scenario, registry.specs()) == before


def test_the_builtin_observers_keep_their_keys_order_and_files():
    """What the runner built and removed by name before the registry, unchanged: the keys
    of [analysis] in the reference's order, the build order (a checkpoint holds the
    observers' states in it) and every file ``--force`` removed."""
    assert list(scenario.AnalysisConfig.model_fields) == [
        "activation_threshold", "probe", "apd_threshold", "planar_cv", "spiral_tips",
        "scroll_filaments", "tips_every", "tips_from_ms", "wavelength_at_ms",
        "wavelength_threshold", "ecg", "maps", "points"]
    assert [s.name for s in registry.specs()] == ["fronts", "ecg", "wavelength", "maps", "points"]
    assert sorted(runner.outputs()) == sorted(
        ("summary.json", "final.npz", "activation.npz", "activation*.png", "probe.png",
         "maps.bp", "maps.npz", "apd90.png", "repolarisation.png", "ecg.csv", "ecg.png",
         "tips.csv", "tips.png", "filaments.csv", "filaments.png", "fields.bp", "fields-*.bp",
         "fibres.bp", "frames", "checkpoint", "points.csv"))


def test_the_runner_names_no_optional_observer():
    source = Path(runner.__file__).read_text()
    imported = {a.name for node in ast.walk(ast.parse(source)) if isinstance(node, ast.ImportFrom)
                for a in node.names}
    for spec in registry.specs():
        assert spec.section.__module__ not in source
    assert not imported & {"SpiralTips", "ScrollFilaments", "PseudoECG", "WavelengthAt",
                           "RepolarisationMaps"}
    for key in ("spiral_tips", "scroll_filaments", "ecg", "wavelength", "analysis.maps"):
        assert key not in source, key


def test_the_preflight_names_no_optional_observer_and_asks_each_its_own():
    """What the built mesh cannot give an observer is the observer's preflight hook: the
    preflight module names none of their keys, and a toy's hook is heard before the run."""
    from mefx import preflight

    source = Path(preflight.__file__).read_text()
    for key in ("spiral_tips", "scroll_filaments", "analysis.ecg", "electrodes", "wavelength"):
        assert key not in source, key

    def refuse(sc, sim):
        return ["analysis.toy_count: the toy needs more than 1 cm"] if sc.analysis.toy_count else []

    registry.register(ObserverSpec("toy", ToyKeys, build, preflight=refuse))
    try:
        with pytest.raises(scenario.ScenarioError, match="analysis.toy_count: the toy needs"):
            runner.run(scenario.from_dict(with_analysis(toy_count=True), "toy"), None,
                       show_progress=False)
        runner.run(scenario.from_dict(with_analysis(toy_count=False), "toy"), None,
                   show_progress=False)
    finally:
        registry.unregister("toy")
