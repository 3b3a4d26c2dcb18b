"""The model's configuration objects (materials, boundary conditions, the cardiac model, the
MEF parameters, stimuli, geometry shapes and fibre rules, the Land model, the tissue, the
static problem) refuse bad input when they are built, in one line naming the class and
the field (issue 31), and accept the edge values that presets, scenarios and tests use."""

import math

import pytest

from mefx import scenario
from mefx.contraction import Distortion, Land2017
from mefx.geometry.fibres import ConstantFibres, EllipsoidFibres, FibreFile, RotatingFibres
from mefx.geometry.shapes import TruncatedEllipsoid
from mefx.loading import PRESETS
from mefx.mef import ActiveTension, StretchActivatedCurrent
from mefx.solid import CardiacModel, Incompressible, Penalty
from mefx.solid.bcs import Displacement, Fixed, Pressure, Spring, Traction
from mefx.solid.materials import Guccione, HolzapfelOgden, Isochoric, MooneyRivlin, NeoHookean
from mefx.static import StaticProblem
from mefx.stimulus import Ball, Box, Disc, Stimulus, Tagged
from mefx.tissue import Tissue

NAN, INF = math.nan, math.inf


@pytest.mark.parametrize("build, kwargs, says", [
    (NeoHookean, {"mu": 0.0}, r"NeoHookean\.mu must be > 0 \(got 0\.0\)"),
    (NeoHookean, {"mu": NAN}, r"NeoHookean\.mu must be > 0"),
    (MooneyRivlin, {"c1": -1.0}, r"MooneyRivlin\.c1 must be > 0"),
    (MooneyRivlin, {"c2": -0.5}, r"MooneyRivlin\.c2 must be >= 0 \(got -0\.5\)"),
    (Guccione, {"C": 0.0}, r"Guccione\.C must be > 0"),
    (Guccione, {"b_f": -1.0}, r"Guccione\.b_f must be > 0 \(got -1\.0\)"),
    (Guccione, {"b_t": 0.0}, r"Guccione\.b_t must be > 0"),
    (Guccione, {"b_fs": INF}, r"Guccione\.b_fs must be > 0"),
    (HolzapfelOgden, {"a": 0.0}, r"HolzapfelOgden\.a must be > 0"),
    (HolzapfelOgden, {"b": 0.0}, r"HolzapfelOgden\.b must be > 0"),
    (HolzapfelOgden, {"a_f": -1.0}, r"HolzapfelOgden\.a_f must be >= 0"),
    (HolzapfelOgden, {"b_f": -1.0}, r"HolzapfelOgden\.b_f must be > 0"),
    (HolzapfelOgden, {"a_s": -1.0}, r"HolzapfelOgden\.a_s must be >= 0"),
    (HolzapfelOgden, {"b_s": 0.0}, r"HolzapfelOgden\.b_s must be > 0"),
    (HolzapfelOgden, {"a_fs": NAN}, r"HolzapfelOgden\.a_fs must be >= 0"),
    (HolzapfelOgden, {"b_fs": "1"}, r"HolzapfelOgden\.b_fs must be > 0"),
    (Isochoric, {"material": 3.0}, r"Isochoric\.material must be a material"),
    (Penalty, {"kappa": INF}, r"Penalty\.kappa must be > 0"),
    (Penalty, {"kappa": 1.0, "degree": 1.5}, r"Penalty\.degree must be an integer >= 1"),
    (Incompressible, {"degree": 2.0}, r"Incompressible\.degree must be an integer >= 1"),
    (CardiacModel, {"material": "guccione"}, r"CardiacModel\.material must be a material"),
    (CardiacModel, {"active": "fibre"}, r"CardiacModel\.active must be an ActiveStress"),
    (CardiacModel, {"volumetric": 1e3}, r"CardiacModel\.volumetric must be"),
    (Fixed, {"region": ""}, r"Fixed\.region must be a non-empty region name"),
    (Displacement, {"region": "x1", "value": (NAN, None)}, r"Displacement\.value\[0\] must be a finite"),
    (Displacement, {"region": "x1", "value": 0.1}, r"Displacement\.value must be 1 to 3"),
    (Displacement, {"region": "x1", "value": (0.1,), "law": "sin2"}, r"Displacement\.law must be a TimeLaw"),
    (Traction, {"region": "x1", "vector": (1.0, INF)}, r"Traction\.vector\[1\] must be a finite"),
    (Traction, {"region": "x1", "normal": NAN}, r"Traction\.normal must be a finite"),
    (Pressure, {"region": "endo", "value": NAN}, r"Pressure\.value must be a finite number \(got nan\)"),
    (Pressure, {"region": "endo", "value": INF}, r"Pressure\.value must be a finite"),
    (Pressure, {"region": None, "value": 1.0}, r"Pressure\.region must be a non-empty region name"),
    (Spring, {"region": "epi", "stiffness": INF}, r"Spring\.stiffness must be a finite"),
    (Spring, {"region": "epi", "stiffness": 1.0, "normal_only": "yes"}, r"Spring\.normal_only"),
    (Displacement, {"region": "", "value": (0.1,)}, r"Displacement\.region must be a non-empty"),
    (Traction, {"region": " ", "normal": 1.0}, r"Traction\.region must be a non-empty"),
    (Traction, {"region": "x1", "normal": 1.0, "law": 1.0}, r"Traction\.law must be a TimeLaw"),
    (Pressure, {"region": "endo", "value": 1.0, "law": "rise"}, r"Pressure\.law must be a TimeLaw"),
    (Spring, {"region": 3, "stiffness": 1.0}, r"Spring\.region must be a non-empty"),
    (Spring, {"region": "epi", "stiffness": "1"}, r"spring on 'epi': stiffness must be > 0"),
    (Spring, {"region": "epi", "stiffness": -1.0}, r"spring on 'epi': stiffness must be > 0"),
    (StretchActivatedCurrent, {"gs": -0.1}, r"StretchActivatedCurrent\.gs must be >= 0"),
    (StretchActivatedCurrent, {"u_sac": NAN}, r"StretchActivatedCurrent\.u_sac must be a finite"),
    (ActiveTension, {"k_ta": -9.58}, r"ActiveTension\.k_ta must be >= 0"),
    (ActiveTension, {"eps0": 0.0}, r"ActiveTension\.eps0 must be > 0"),
    (ActiveTension, {"u_switch": NAN}, r"ActiveTension\.u_switch must be a finite"),
    (ActiveTension, {"initial": INF}, r"ActiveTension\.initial must be a finite"),
    (Box, {"x0": 1.0, "x1": 0.0, "y0": 0.0, "y1": 1.0}, r"Box\.x0 must be <= Box\.x1"),
    (Box, {"x0": 0.0, "x1": 1.0, "y0": 0.0, "y1": NAN}, r"Box\.y1 must be a number"),
    (Box, {"x0": 0.0, "x1": 1.0, "y0": 0.0, "y1": 1.0, "z0": 2.0, "z1": 1.0}, r"Box\.z0 must be <= Box\.z1"),
    (Box, {"x0": NAN, "x1": 1.0, "y0": 0.0, "y1": 1.0}, r"Box\.x0 must be a number"),
    (Disc, {"cx": 0.0, "cy": NAN, "radius": 1.0}, r"Disc\.cy must be a finite"),
    (Ball, {"centre": (0.0, 0.0), "radius": 0.0}, r"Ball\.radius must be > 0"),
    (Ball, {"centre": (0.0, NAN), "radius": 1.0}, r"Ball\.centre\[1\] must be a finite"),
    (Ball, {"centre": 0.0, "radius": 1.0}, r"Ball\.centre must be 1 to 3"),
    (Disc, {"cx": 0.0, "cy": 0.0, "radius": -1.0}, r"Disc\.radius must be > 0"),
    (Disc, {"cx": INF, "cy": 0.0, "radius": 1.0}, r"Disc\.cx must be a finite"),
    (Tagged, {"name": ""}, r"Tagged\.name must be a non-empty region name"),
    (Stimulus, {"region": Tagged("s"), "duration": 0.0}, r"Stimulus\.duration must be > 0"),
    (Stimulus, {"region": Tagged("s"), "amplitude": NAN}, r"Stimulus\.amplitude must be >= 0"),
    (Stimulus, {"region": Tagged("s"), "amplitude": -1.0}, r"Stimulus\.amplitude must be >= 0"),
    (Stimulus, {"region": Tagged("s"), "start": NAN}, r"Stimulus\.start must be a finite"),
    (Stimulus, {"region": Tagged("s"), "count": 1.5}, r"Stimulus\.count must be an integer"),
    (Stimulus, {"region": Tagged("s"), "period": -1.0}, r"Stimulus\.period must be > 0"),
    (Stimulus, {"region": "left"}, r"Stimulus\.region must be a region"),
    (TruncatedEllipsoid, {"endo": (7.0, -17.0)}, r"TruncatedEllipsoid\.endo must be two positive"),
    (TruncatedEllipsoid, {"epi": (10.0,)}, r"TruncatedEllipsoid\.epi must be two positive"),
    (TruncatedEllipsoid, {"base_z": NAN}, r"TruncatedEllipsoid\.base_z must be a finite"),
    (TruncatedEllipsoid, {"endo": (10.0, 17.0)}, r"TruncatedEllipsoid\.epi .* must enclose endo"),
    (TruncatedEllipsoid, {"base_z": 25.0}, r"TruncatedEllipsoid\.base_z must cut"),
    (TruncatedEllipsoid, {"h": 0.0}, r"TruncatedEllipsoid\.h must be > 0"),
    (TruncatedEllipsoid, {"order": 0}, r"TruncatedEllipsoid\.order must be an integer >= 1"),
    (EllipsoidFibres, {"endo": (0.0, 17.0)}, r"EllipsoidFibres\.endo\[0\] must be > 0"),
    (EllipsoidFibres, {"endo": 7.0}, r"EllipsoidFibres\.endo must be two positive"),
    (EllipsoidFibres, {"angle_deg": (90.0,)}, r"EllipsoidFibres\.angle_deg must be 2 numbers"),
    (EllipsoidFibres, {"thickness": -3.0}, r"EllipsoidFibres\.thickness must be > 0"),
    (EllipsoidFibres, {"angle_deg": (90.0, NAN)}, r"EllipsoidFibres\.angle_deg\[1\] must be a finite"),
    (ConstantFibres, {"f0": (1.0, NAN)}, r"ConstantFibres\.f0\[1\] must be a finite"),
    (RotatingFibres, {"angle_deg": (INF, 0.0)}, r"RotatingFibres\.angle_deg\[0\] must be a finite"),
    (RotatingFibres, {"bounds": (0.0, NAN)}, r"RotatingFibres\.bounds\[1\] must be a finite"),
    (FibreFile, {"path": ""}, r"FibreFile\.path must be a file name"),
    (FibreFile, {"path": "f.npz", "tolerance": 0.0}, r"FibreFile\.tolerance must be > 0"),
    (FibreFile, {"path": "f.npz", "scale": -1.0}, r"FibreFile\.scale must be > 0"),
    (Land2017, {"parameters": (("Tref", NAN),)}, r"Land2017\.parameters\[0\] \(Tref\) must be a finite"),
    (Land2017, {"parameters": (("Tref",),)}, r"Land2017\.parameters\[0\] must be a \(name, value\)"),
    (Land2017, {"parameters": {"Tref": 1.0}}, r"Land2017\.parameters must be \(name, value\) pairs"),
    (Land2017, {"source": ""}, r"Land2017\.source must be a model file"),
    (Distortion, {"state": "", "A": 1.0, "c": 1.0}, r"Distortion\.state must be a non-empty"),
    (Distortion, {"state": "Zetas", "A": 1.0, "c": INF}, r"Distortion\.c must be a finite"),
    (Distortion, {"state": "Zetas", "A": NAN, "c": 1.0}, r"Distortion\.A must be a finite"),
    (Tissue, {"chi": INF}, r"Tissue\.chi must be > 0"),
    (Tissue, {"sigma_n": 0.0}, r"Tissue\.sigma_n must be > 0"),
    (Tissue, {"fibre": (1.0,)}, r"Tissue\.fibre must be 2 or 3 components"),
    (Tissue, {"fibre": (1.0, NAN)}, r"Tissue\.fibre\[1\] must be a finite"),
    (Tissue, {"fibre": (0.0, 0.0)}, r"Tissue\.fibre must not be zero"),
    (StaticProblem, {"loading": "cv-static"}, r"StaticProblem\.loading must be a Loading"),
    (StaticProblem, {"loading": PRESETS["cv-static"], "t": NAN}, r"StaticProblem\.t must be a finite"),
])
def test_a_bad_model_object_is_refused_when_built_naming_class_and_field(build, kwargs, says):
    with pytest.raises(ValueError, match=rf"^{says}") as e:
        build(**kwargs)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("build", [
    lambda: MooneyRivlin(6.0, 0.0),                     # c2 = 0: neo-Hookean
    lambda: HolzapfelOgden(a_s=0.0, a_fs=0.0),           # the sheet terms left out
    lambda: Guccione(10.0, 1.0, 1.0, 1.0),               # Land problem 2 (isotropic)
    lambda: Pressure("x1", -2.0),                        # a pull (test_solid)
    lambda: Pressure("endo", 0.0),
    lambda: Displacement("x1", (0.0, None, None)),       # held at 0 in x only
    lambda: Traction("x1", normal=0.0),
    lambda: Spring("epi", 0.5, True),
    lambda: StretchActivatedCurrent(0.0),
    lambda: ActiveTension(k_ta=0.0, initial=0.0),        # no active tension
    lambda: Box(0.5, 0.5, -INF, INF),                    # a plane of nodes, unbounded in y
    lambda: Stimulus(Box(0, 1, 0, 1), amplitude=0.0, start=-1.0),
    lambda: Stimulus(Disc(0, 0, 1), period=100.0, count=3),
    lambda: Ball((0.0, 0.0, 1.0), 0.25),
    lambda: TruncatedEllipsoid(h=4.0, order=2),
    lambda: TruncatedEllipsoid((0.7, 1.7), (1.0, 2.0), 0.5, 0.3),   # the scenario's cm
    lambda: EllipsoidFibres((0.7, 1.7), 0.3, (60.0, -60.0)),
    lambda: Land2017(parameters=(("Tref", 0.0), ("phi", 1))),
    lambda: Tissue(fibre=(1.0, 1.0, 0.0)),
    lambda: StaticProblem(PRESETS["cv-static"], t=0.0),
])
def test_the_edge_values_in_use_are_accepted(build):
    build()


def _mechanics(mechanics: dict) -> dict:
    return {"mesh": {"kind": "ellipsoid"},
            "mechanics": {"material": "guccione", "fibres": {"kind": "ellipsoid"},
                          "bcs": [{"kind": "fixed", "region": "base"},
                                  {"kind": "pressure", "region": "endo", "value": 1.0}],
                          **mechanics}}


@pytest.mark.parametrize("mechanics, says", [
    # the materials' own checks reach a scenario (pydantic has none on parameters)
    ({"parameters": {"b_f": -1.0}}, "s: mechanics: Guccione.b_f must be > 0 (got -1.0)"),
    ({"bcs": [{"kind": "pressure", "region": "endo", "value": math.nan}]},
     "s: mechanics.bcs[0]: Pressure.value must be a finite number (got nan)"),
    # the scenario's own messages still come first where it checks the same thing
    ({"bcs": [{"kind": "spring", "region": "epi", "stiffness": 0.0}]},
     "s: mechanics.bcs[0].stiffness: Input should be greater than 0 (got 0.0)"),
    ({"material": "mooney-rivlin", "fibres": None, "c1": -1.0},
     "s: mechanics.c1: Input should be greater than 0 (got -1.0)"),
    ({"kappa": 0.0}, "s: mechanics.kappa: Input should be greater than 0 (got 0.0)"),
])
def test_a_scenario_reports_the_model_objects_refusals_by_field(mechanics, says):
    with pytest.raises(scenario.ScenarioError) as e:
        scenario.from_dict(_mechanics(mechanics), "s")
    assert str(e.value) == says


@pytest.mark.parametrize("line, message", [("k_ta = -1.0", "mef.k_ta: Input should be greater than or equal to 0"),
                                           ("u_sac = nan", "mef.u_sac: Input should be a finite number"),
                                           ("ta0 = inf", "mef.ta0: Input should be a finite number")])
def test_the_active_tension_and_sac_keys_are_refused_under_their_own_names(tmp_path, line, message):
    """[mef] keys that build ActiveTension and the SAC: refused by the scenario, naming the
    [mef] key, not the model object behind it."""
    from conftest import assert_run_rejects

    assert_run_rejects(tmp_path, "mef", line, message)
