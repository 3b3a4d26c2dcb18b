"""[mechanics] and [mef] are validated once: the scenario builds the solid's setup
(:class:`mefx.feedback.MechanicsSetup`) while it is validated, the run uses that object, and
the setup's own rules refuse the scenario as a :class:`~mefx.scenario.ScenarioError` naming
the field, before any mesh is built."""

import pytest

from mefx import runner, scenario
from mefx.feedback import MechanicsSetup

BOX = {"kind": "box", "size": [1.0, 1.0, 1.0], "h": 0.5}


@pytest.mark.parametrize("data, field, words", [
    ({"mechanics": {"active": "fibre", "scheme": "load-path"}}, "mechanics.scheme",
     "the load-path scheme needs the hydrostatic active term"),
    ({"mechanics": {"fibre": [1.0, 0.0], "fibres": {"kind": "rule", "bounds": [0.0, 1.0]}}},
     "mechanics.fibres", "not both"),
    # the schema alone let these through; the run then failed building its setup (a bare ValueError)
    ({"mesh": BOX, "mechanics": {"active": "fibre", "bcs": [
        {"kind": "pressure", "region": "x0", "value": 1.0}]}},
     "mechanics.bcs", "hold no boundary: a fibre-directed active stress would move the solid"),
    ({"mesh": BOX, "mechanics": {"scheme": "load-path", "bcs": [
        {"kind": "fixed", "region": "x0"},
        {"kind": "pressure", "region": "x1", "value": 1.0, "law": {"kind": "rise"}},
        {"kind": "pressure", "region": "y1", "value": 1.0, "law": {"kind": "sin2"}}]}},
     "mechanics.bcs", "follow different time laws"),
])
def test_the_setups_rules_refuse_the_scenario_naming_the_field(data, field, words):
    with pytest.raises(scenario.ScenarioError) as e:
        scenario.from_dict(data, "s")
    assert str(e.value).startswith(f"s: {field}: ") and words in str(e.value), str(e.value)


def test_the_run_uses_the_setup_the_validation_built():
    sc = scenario.from_dict({"mechanics": {"loading": "cv-static"}, "mef": {"case": "D"}}, "s")
    setup = sc.mechanics_setup()
    assert isinstance(setup, MechanicsSetup) and runner.mechanics_setup(sc) is setup
    assert runner.electro_setup(sc).mechanics is setup
    assert setup.sac.gs == 0.125 and setup.sad.d1 == -0.75e-4 and setup.loading.name == "cv-static"
    assert scenario.from_dict({}, "s").mechanics_setup() is None
