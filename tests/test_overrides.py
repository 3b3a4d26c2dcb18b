"""``section.key=value`` overrides (mefx.overrides; what a ``--set`` option would pass): a
scenario loaded with one is the scenario whose file says so, accepted or refused with the
same message; array tables by index, missing tables made, bad keys refused in one line."""

import copy
import tomllib

import pytest

from conftest import ROOT
from mefx import scenario
from mefx.overrides import apply_overrides, parse
from mefx.scenario import ScenarioError

LV = ROOT / "scenarios" / "lv-mef.toml"
ELLIPSOID = ROOT / "scenarios" / "ellipsoid-mef.toml"


def edited(tmp_path, source, old: str, new: str):
    """The scenario file with one line changed by hand, and its path."""
    text = source.read_text()
    assert text.count(old) == 1, old
    path = tmp_path / source.name
    path.write_text(text.replace(old, new))
    return path


@pytest.mark.parametrize("source, assignment, old, new", [
    (LV, "mesh.h=0.5", "h = 0.25\n", "h = 0.5\n"),
    (LV, "time.duration=1", "duration = 300.0", "duration = 1"),
    (LV, "mechanics.bcs[1].value=2.5", "value = 1.0", "value = 2.5"),
    (LV, 'mechanics.bcs[1].law={ kind = "sin2", t2 = 1.0 }',
     'law = { kind = "rise", t2 = 0.0, tau = 20.0 }', 'law = { kind = "sin2", t2 = 1.0 }'),
    (ELLIPSOID, "stimulus[0].radius=0.4", "radius = 0.3", "radius = 0.4"),
    (ELLIPSOID, "stimulus[0].centre=[0.0, 0.0, -1.5]", "centre = [0.0, 0.0, -1.85]",
     "centre = [0.0, 0.0, -1.5]"),
    (ELLIPSOID, "output.fields=false", "fields = false", "fields = false"),
    (ELLIPSOID, "mechanics.material=guccione", 'material = "guccione"', 'material = "guccione"'),
])
def test_an_override_gives_the_scenario_whose_file_says_so(tmp_path, source, assignment, old, new):
    by_hand = scenario.load(edited(tmp_path, source, old, new))
    assert scenario.load(source, [assignment]).model_dump() == by_hand.model_dump()
    if old != new:
        assert scenario.load(source).model_dump() != by_hand.model_dump()


@pytest.mark.parametrize("assignment, old, new", [
    ("time.dt=-0.1", "dt = 0.1", "dt = -0.1"),
    ("mesh.order=3", "order = 1", "order = 3"),
    ("mesh.hh=0.5", "h = 0.25\n", "h = 0.25\nhh = 0.5\n"),
    ("mechanics.bcs[0].region=apex", 'region = "base"', 'region = "apex"'),
])
def test_a_bad_override_is_refused_with_the_message_of_the_file_that_says_so(
        tmp_path, assignment, old, new):
    with pytest.raises(ScenarioError) as in_file:
        scenario.load(edited(tmp_path, LV, old, new))
    with pytest.raises(ScenarioError) as overridden:
        scenario.load(LV, [assignment])
    assert str(overridden.value) == str(in_file.value).replace(str(tmp_path), str(LV.parent))


def test_a_missing_table_is_made_and_a_later_override_wins():
    sc = scenario.load(ROOT / "scenarios" / "pacing.toml",
                       ["output.checkpoint_interval=5.0", "analysis.maps=false",
                        "output.checkpoint_interval=7.5"])
    assert sc.output.checkpoint_interval == 7.5 and sc.analysis.maps is False
    assert "output" not in tomllib.loads((ROOT / "scenarios" / "pacing.toml").read_text())


def test_the_parsed_scenario_is_not_changed():
    data = tomllib.loads(LV.read_text())
    before = copy.deepcopy(data)
    after = apply_overrides(data, ["mesh.h=0.5", "mechanics.bcs[0].region=epi", "x.y.z=1"])
    assert data == before
    assert after["mesh"]["h"] == 0.5 and after["mechanics"]["bcs"][0]["region"] == "epi"
    assert after["x"] == {"y": {"z": 1}}


def test_values_are_toml_and_a_bare_word_is_a_string():
    assert parse("a.b=1") == (("a", "b"), 1)
    assert parse("a.b = 1.5") == (("a", "b"), 1.5)
    assert parse("a=true") == (("a",), True)
    assert parse('a="true"') == (("a",), "true")
    assert parse("mesh.kind=lv-ellipsoid") == (("mesh", "kind"), "lv-ellipsoid")
    assert parse("s[2].c=[1, 2]") == (("s", 2, "c"), [1, 2])
    assert parse("l={ t2 = 0.0 }") == (("l",), {"t2": 0.0})


@pytest.mark.parametrize("assignment, message", [
    ("mesh.h", "give section.key=value"),
    ("=1", "give section.key=value"),
    ("mesh.h=", "no value after '='"),
    ("mesh..h=1", "'' is not a key (letters, digits, _ and -, then optional [index])"),
    ("mesh.h=two words", "'two words' is not a TOML value (quote a string)"),
    ("stimulus[1].radius=0.2", "stimulus has 1 table(s), no [1]"),
    ("mesh[0].h=1", "mesh has 0 table(s), no [0]"),
    ("mesh.h.x=1", "mesh.h is a value, not a table"),
    ("nothing[0].x=1", "the scenario has no nothing"),
    ("stimulus[0].centre[5]=1", "stimulus[0].centre has no [5]"),
])
def test_a_key_that_cannot_be_set_is_refused_in_one_line(assignment, message):
    with pytest.raises(ScenarioError) as e:
        scenario.load(ELLIPSOID, [assignment])
    text = str(e.value)
    assert text == f"--set {assignment}: {message}", text
