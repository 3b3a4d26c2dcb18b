"""A configuration object refuses bad input when it is built, naming the field (issue 31),
instead of failing later inside ``Beat.run``."""

import pytest

from mefx.beat.loop import BeatSetup
from mefx.circulation import Circulation, CirculationError, Windkessel
from mefx.circulation.phases import StepTarget
from mefx.geometry.ventricle import LeftVentricle

LV = LeftVentricle(h=0.5)


@pytest.mark.parametrize("field, value, says", [
    ("circulation", Windkessel(), r"Circulation\(windkessel=\.\.\.\)"),
    ("circulation", "windkessel", "got str"),
    ("ventricle", "lv", "LeftVentricle"),
    ("tissue", None, "Tissue"),
    ("policy", {}, "SolverPolicy"),
    ("material", 3.0, "strain_energy"),
    ("ionic_model", "no-such-model", "no such file"),
    ("potential_range", (40.0, -85.0), "low < high"),
    ("potential_range", (-85.0,), "low < high"),
    ("contraction_parameters", (("Tref",),), r"\(name, value\)"),
    ("contraction_parameters", (("Tref", "big"),), r"\(name, value\)"),
    ("p_arterial", float("nan"), "finite"),
    ("sad_d1", "0.1", "finite"),
    ("excite_speed", 0.0, "> 0"),
    ("excite_band", -0.2, "> 0"),
    ("progress_every_ms", float("inf"), "> 0"),
    ("stimulus_amplitude", -1.0, ">= 0"),
])
def test_a_bad_beat_setup_is_refused_when_built_naming_the_field(field, value, says):
    with pytest.raises(ValueError, match=rf"^beat\.{field}\b.*{says}"):
        BeatSetup(**{"ventricle": LV, field: value})


def test_good_beat_setups_are_accepted():
    circ = Circulation(Windkessel().scaled(LV.cavity_volume() / 120.0), filling_ms=10.0)
    for setup in (BeatSetup(LV), BeatSetup(LV, circulation=circ, stimulus_amplitude=0.0,
                                           potential_range=[-85.0, 40.0], sad_d1=0.0,
                                           contraction_parameters=(("Tref", 0.0),))):
        assert setup.circ().windkessel.R_p > 0


@pytest.mark.parametrize("build, field", [
    (lambda: Windkessel(C=0.0), "windkessel.C"),
    (lambda: Circulation(windkessel=None), "circulation.windkessel"),
    (lambda: Circulation(p_ed=-1.0), "circulation.p_ed"),
    (lambda: StepTarget("filling", "flow", 1.0), "target.kind"),
    (lambda: StepTarget("systole", "volume", 1.0), "target.phase"),
])
def test_the_circulation_objects_refuse_bad_input_when_built(build, field):
    with pytest.raises(CirculationError, match=rf"^{field}\b"):
        build()
