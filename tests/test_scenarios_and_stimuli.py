import tomllib
from pathlib import Path

import numpy as np
import pytest

from mefx import scenario
from mefx.beat.config import is_beat_scenario
from mefx.geometry import Slab
from mefx.stimulus import Box, Disc, Stimulus, StimulusField, quadrant, strip

ROOT = Path(__file__).resolve().parents[1]


#: beat files (kind = "beat"): tests/test_beat_config.py
SCENARIOS = sorted(p for p in (ROOT / "scenarios").glob("*.toml")
                   if not is_beat_scenario(tomllib.loads(p.read_text())))


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.name)
def test_shipped_scenarios_validate(path):
    sc = scenario.load(path)
    assert sc.stimuli()


def test_builtin_demo_is_the_documented_default():
    sc = scenario.builtin("demo")
    assert sc.mesh.n == 100 and sc.time.dt == 0.1
    kinds = [s.region for s in sc.stimulus]
    assert kinds == ["strip", "disc"]


def test_s1_strip_takes_four_node_columns():
    slab = Slab.square(6.2, 100)
    x = np.array([[i * slab.h, 1.0] for i in range(10)])
    region = strip("left", 3 * slab.h, slab.lx, slab.ly)
    assert region.contains(x).sum() == 4


def test_quadrants_tile_the_slab():
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 6.2, (1000, 2))
    hits = sum(quadrant(q, 6.2, 6.2).contains(x).astype(int)
               for q in ("lower-left", "upper-left", "lower-right", "upper-right"))
    assert np.all(hits == 1)


def test_pacing_train_windows():
    s = Stimulus(Disc(0, 0, 1), start=10.0, duration=2.0, period=100.0, count=3)
    on = [t for t in np.arange(0, 400, 0.1).round(10) if s.active(t)]
    starts = [on[0]] + [b for a, b in zip(on, on[1:]) if b - a > 0.15]
    assert starts == pytest.approx([10.0, 110.0, 210.0])
    assert len(on) == 3 * 20  # 2 ms at 0.1 ms steps, three beats, none after the last
    with pytest.raises(ValueError, match="period"):
        Stimulus(Disc(0, 0, 1), count=2)


def test_stimuli_compose_additively():
    x = np.array([[0.5, 0.5], [1.5, 0.5], [5.0, 5.0]])
    field = StimulusField((Stimulus(Box(0, 1, 0, 1), amplitude=2.0),
                           Stimulus(Box(0, 2, 0, 1), amplitude=1.0, start=1.0)), x)
    out = np.empty(3)
    field.apply(1.5, out)
    np.testing.assert_array_equal(out, [3.0, 1.0, 0.0])
    assert not field.apply(50.0, out) and not out.any()


def test_paper_scenario_files_are_current_and_valid():
    import importlib.util

    from mefx import runner, scenario

    path = Path(__file__).resolve().parents[1] / "scripts" / "make_scenarios.py"
    spec = importlib.util.spec_from_file_location("make_scenarios", path)
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    expected = gen.files()
    on_disk = {p.name: p.read_text() for p in gen.FOLDER.glob("*.toml")}
    assert on_disk == expected, "scenarios/paper is stale: run scripts/make_scenarios.py"
    assert len(expected) == 4 + 16 + 5
    for name in expected:
        sc = scenario.load(gen.FOLDER / name)
        setup = runner.electro_setup(sc)
        assert setup.mechanics is not None and setup.mechanics.loading.name == sc.mechanics.loading
