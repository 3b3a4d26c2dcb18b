"""Beat scenario files (mefx.beat.config): scenarios/lv-beat.toml builds, for every size and
feedback, the very BeatSetup that ``mefx reproduce lv-beat`` built before it read the file
(the construction copied below as it was); every default is BeatSetup's; ``--set`` and the
``[sizes]`` tables; bad input refused in one line naming the key. No finite-element run:
seconds."""

import json
import subprocess
import sys
import tomllib
from dataclasses import fields, replace

import pytest

from conftest import ROOT
from mefx import scenario_reference
from mefx.beat import BeatSetup, FEEDBACKS, config, loop
from mefx.circulation import MMHG, Circulation, Windkessel
from mefx.experiments import lv_beat
from mefx.geometry.ventricle import LeftVentricle
from mefx.scenario import ScenarioError
from mefx.solid import HolzapfelOgden, SolverPolicy

FILE = ROOT / "scenarios" / "lv-beat.toml"

TODAY_SIZES = {"full": {"h": 0.35, "mech_every": 100, "duration": 800.0, "stimulus_ms": 100.0,
                        "ep_refinement": 2, "excite": "endocardium"},
               "quick": {"h": 0.4, "mech_every": 200, "duration": 400.0, "stimulus_ms": 20.0,
                         "ep_refinement": 1, "excite": "endocardium"},
               "tiny": {"h": 0.4, "mech_every": 200, "duration": 60.0, "stimulus_ms": 2.0,
                        "ep_refinement": 1, "excite": "endocardium"}}
"""lv_beat.SIZES as written in lv_beat.py before the beat file (2026-12-25)."""


def today_setup_for(params: dict) -> BeatSetup:
    """lv_beat.setup_for as it was before it read the beat file."""
    return BeatSetup(LeftVentricle(h=params["h"]), feedback=params["feedback"],
                     mech_every=params["mech_every"], duration=params["duration"],
                     stimulus_ms=params["stimulus_ms"],
                     excite=params.get("excite", "wall-apex-to-base"),
                     ep_refinement=params.get("ep_refinement", 0))


# -- the floor: the reproduction's setups unchanged ---------------------------------------

def test_the_sizes_read_from_the_file_are_the_reproductions():
    assert {k: {n: v for n, v in s.items() if n != "size"} for k, s in lv_beat.SIZES.items()} \
        == TODAY_SIZES
    assert [s["size"] for s in lv_beat.SIZES.values()] == list(TODAY_SIZES)


@pytest.mark.parametrize("feedback", FEEDBACKS)
@pytest.mark.parametrize("size", list(TODAY_SIZES))
def test_every_size_and_feedback_builds_the_setup_the_reproduction_built(size, feedback):
    """The case params the reproduction passes (lv_beat.run: feedback + SIZES[size])."""
    params = {"feedback": feedback, **lv_beat.SIZES[size]}
    setup = lv_beat.setup_for(params)
    assert setup == today_setup_for({"feedback": feedback, **TODAY_SIZES[size]})
    assert setup.circulation is None            # default_circulation: scaled to the cavity


@pytest.mark.parametrize("params", [
    {"feedback": "sac", "h": 0.4, "mech_every": 200, "duration": 40.0, "stimulus_ms": 2.0,
     "checkpoint_ms": 20.0},                                          # test_beat's case
    {"feedback": "none", "h": 0.4, "mech_every": 200, "duration": 40.0, "stimulus_ms": 2.0,
     "excite": "endocardium", "ep_refinement": 1},                    # test_beat_meshes'
    {**TODAY_SIZES["quick"], "feedback": "none", "duration": 500.0}],
    ids=["test_beat", "test_beat_meshes", "quick-500ms"])
def test_hand_written_cases_build_what_they_built(params):
    """Without a size: ep_refinement 0 and wall-apex-to-base unless given, as before."""
    assert lv_beat.setup_for(params) == today_setup_for(params)


def test_a_size_with_a_key_changed_takes_the_change():
    """test_beat_metrics' quick beat run on to 500 ms: SIZES["quick"] with duration 500."""
    sized = {**lv_beat.SIZES["quick"], "feedback": "none", "duration": 500.0}
    assert lv_beat.setup_for(sized) == today_setup_for(sized)
    assert lv_beat.setup_for(sized).duration == 500.0


def test_a_case_takes_every_key_of_its_size_table(tmp_path, monkeypatch):
    """setup_for reads the size's table, not only the keys the case's params repeat: a key
    only ``[sizes.quick]`` sets reaches the quick cases (and not the full ones)."""
    text = FILE.read_text().replace("[sizes.quick]\n", "[sizes.quick]\nsolver.max_cuts = 3\n")
    (tmp_path / "lv-beat.toml").write_text(text)
    monkeypatch.setattr(lv_beat, "scenario_path", lambda: tmp_path / "lv-beat.toml")
    assert lv_beat.setup_for({"feedback": "sad", **lv_beat.SIZES["quick"]}).policy.max_cuts == 3
    assert lv_beat.setup_for({"feedback": "sad", **lv_beat.SIZES["full"]}).policy.max_cuts == 10


def test_the_repository_file_is_the_packaged_one():
    assert FILE.read_text() == lv_beat.scenario_path().read_text()
    assert config.is_beat_scenario(tomllib.loads(FILE.read_text()))


# -- the defaults are BeatSetup's -----------------------------------------------------------

def test_an_empty_beat_file_is_the_default_beat_setup():
    assert config.from_dict({"kind": "beat"}).setup() == BeatSetup()
    assert config.from_dict({}).setup() == BeatSetup()


def test_the_mirrored_defaults_and_names_are_the_codes():
    """config.py imports no dolfinx, so it writes out what mefx.beat.loop, the materials
    and the ventricle hold: each read back here."""
    assert config.FEEDBACKS == loop.FEEDBACKS and config.SUPPORTS == loop.SUPPORTS
    assert config.EXCITATIONS == loop.EXCITATIONS and config.COUPLINGS == loop.COUPLINGS
    assert config.TP06 == loop.TP06
    assert config.BeatMaterial().build() == HolzapfelOgden()
    assert config.BeatSolver().policy() == BeatSetup().policy
    assert set(config.BeatSolver.model_fields) - {"coupling"} == {
        f.name for f in fields(SolverPolicy)}
    mesh = config.BeatMesh()
    assert replace(mesh.geometry(), h=0.25) == LeftVentricle()
    for sc in (config.BeatMesh(), config.BeatMesh(endo=(0.5, 1.2), base_z=-0.3)):
        assert sc.cavity_volume() == sc.geometry().cavity_volume()
    from mefx.scenario import BOUNDARY_REGIONS
    assert config.FACET_REGIONS == BOUNDARY_REGIONS["lv-ellipsoid"]


def test_the_config_module_imports_no_dolfinx():
    """config.py loaded alone (not through mefx.beat, whose loop needs dolfinx) validates
    the shipped file without importing dolfinx or petsc4py."""
    code = f"""
import importlib.util, sys, tomllib
spec = importlib.util.spec_from_file_location("beat_config", {str(ROOT / "src/mefx/beat/config.py")!r})
m = importlib.util.module_from_spec(spec); sys.modules["beat_config"] = m
spec.loader.exec_module(m)
sc = m.BeatScenario.model_validate(tomllib.loads(open({str(FILE)!r}).read()))
print(sc.mesh.h, "dolfinx" in sys.modules, "petsc4py" in sys.modules)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["0.35", "False", "False"]


# -- the circulation ------------------------------------------------------------------------

def test_the_circulation_scaled_to_the_cavity_or_given():
    """Scaled (the default): the human Windkessel × V0/120 mL with V0 the cavity's closed
    form, the filling as long as the wait for the stimulus; any number changed gives that
    Circulation (not None); ``scaled_to_cavity = false`` takes R_c, R_p, C as written."""
    base = config.load(FILE)
    v0 = LeftVentricle(h=0.35).cavity_volume()
    assert base.setup().circ() == Circulation(Windkessel().scaled(v0 / 120.0), filling_ms=100.0,
                                              volume_rtol=5e-7)
    sc = config.load(FILE, ["circulation.p_ed=1.2", "circulation.reference_volume=60.0"])
    assert sc.setup().circulation == Circulation(Windkessel().scaled(v0 / 60.0), p_ed=1.2,
                                                 filling_ms=100.0, volume_rtol=5e-7)
    sc = config.load(FILE, ["circulation.scaled_to_cavity=false", "circulation.R_c=2.0",
                            "circulation.R_p=40.0", "circulation.C=0.5",
                            "circulation.filling_ms=150.0", "circulation.p_arterial=9.0"])
    s = sc.setup()
    assert s.circulation == Circulation(Windkessel(2.0, 40.0, 0.5), filling_ms=150.0,
                                        volume_rtol=5e-7)
    assert s.p_arterial == 9.0 and base.setup().p_arterial == 80.0 * MMHG


def test_an_excitation_at_t0_takes_the_filling_the_file_gives():
    """With ``stimulus.at_ms = 0`` the default filling (as long as the wait) does not exist;
    a file that gives ``circulation.filling_ms`` gets that ramp, not a CirculationError from
    comparing with the default."""
    v0 = LeftVentricle(h=0.35).cavity_volume()
    s = config.load(FILE, ["stimulus.at_ms=0.0", "circulation.filling_ms=40.0"]).setup()
    assert s.stimulus_ms == 0.0
    assert s.circ() == Circulation(Windkessel().scaled(v0 / 120.0), filling_ms=40.0,
                                   volume_rtol=5e-7)


# -- --set and sizes --------------------------------------------------------------------------

def test_set_changes_a_key_and_nothing_else():
    full = config.load(FILE).setup("sad")
    assert config.load(FILE, ["time.duration=200.0"]).setup("sad") == replace(full, duration=200.0)
    assert config.load(FILE, ["feedback.kind=sac"]).setup() == replace(full, feedback="sac")
    assert config.load(FILE, ["contraction.rate=false"]).setup("sad") \
        == replace(full, contraction="land-no-rate")
    assert config.load(FILE, ["contraction.parameters={ Tref = 100.0 }"]).setup("sad") \
        == replace(full, contraction_parameters=(("Tref", 100.0),))


def test_a_size_is_merged_over_the_file_and_set_wins_over_it():
    quick = config.load(FILE, size="quick")
    assert (quick.mesh.h, quick.time.duration, quick.ep.refinement) == (0.4, 400.0, 1)
    assert quick.mesh.order == 2 and quick.material == config.load(FILE).material
    sc = config.load(FILE, ["time.duration=100.0", "mesh.h=0.5"], size="quick")
    assert (sc.time.duration, sc.mesh.h, sc.time.mech_every) == (100.0, 0.5, 200)


def test_a_bad_size_is_refused_when_the_file_is_read():
    data = tomllib.loads(FILE.read_text())
    data["sizes"]["quick"]["time"]["mech_evry"] = 3
    with pytest.raises(ScenarioError, match=r"^f: sizes\.quick: time\.mech_evry: unknown field"):
        config.from_dict(data, "f")                 # the full size asked for, quick checked
    with pytest.raises(ScenarioError, match=r"no size 'huge' \(its \[sizes\] tables: quick, tiny\)"):
        config.load(FILE, size="huge")


# -- bad input: one line naming the key ---------------------------------------------------

BAD = [
    (["cavity[0].region=wall"], "cavity[0].region: 'wall' is not a facet region of the "
                                "lv-ellipsoid mesh"),
    (["cavity[0].region=base"], "cavity[0].region: the beat's cavity is bounded by the "
                                "endocardium"),
    (["cavity=[]"], "circulation: a windkessel needs a [[cavity]]"),
    (["cavity[0].compartment=rv"], "cavity[0].compartment: 'rv' is not a compartment of the "
                                   "windkessel circulation (lv)"),
    (["circulation.R_c=-1.0"], "circulation.R_c: Input should be greater than 0"),
    (["circulation.R_p=0.0"], "circulation.R_p: Input should be greater than 0"),
    (["circulation.C=-0.5"], "circulation.C: Input should be greater than 0"),
    (["circulation.p_ed=0.5"], "circulation.p_ed (0.5 kPa) must not be below p_atrial"),
    (["circulation.kind=regazzoni"], "circulation.kind: must be one of windkessel, "
                                        "regazzoni2020-biventricular (got 'regazzoni')"),
    (["stimulus.at_ms=0.0"], "circulation.filling_ms: not given, the filling ramp lasts "
                             "stimulus.at_ms"),
    (["feedback.kind=sadd"], "feedback.kind: Input should be 'none', 'geometric'"),
    (["feedback.sad_d1=nan"], "feedback.sad_d1: must be a finite number"),
    (["feedback.potential_range=[40.0, -85.0]"], "feedback.potential_range: must be [low, high]"),
    (["time.duration=801.0"], "time.duration (801 ms) must be a whole number of mechanics "
                              "steps (time.dt × time.mech_every = 5 ms)"),
    (["time.mech_every=0"], "time.mech_every: Input should be greater than or equal to 1"),
    (["time.dtt=0.1"], "time.dtt: unknown field; allowed: dt, duration, mech_every"),
    (["stimulus.at_ms=900.0"], "stimulus.at_ms (900 ms) must come before time.duration"),
    (["stimulus.excite=apex"], "stimulus.excite: Input should be 'endocardium' or"),
    (["mesh.h=2.0"], "mesh.h (2 cm) must be smaller than the ventricle"),
    (["mesh.base_z=1.8"], "mesh.base_z (1.8 cm) must cut the cavity"),
    (["mesh.epi=[0.5, 2.0]"], "mesh.epi [0.5, 2.0] must enclose endo"),
    (["mesh.helix_deg=[200.0, 0.0]"], "mesh.helix_deg[0] must be an angle within ±180°"),
    (["mesh.kind=slab"], "mesh.kind: must be one of lv-ellipsoid, biventricle"),
    (["ep.refinement=4"], "ep.refinement: Input should be less than or equal to 3"),
    (["ionic.model=nope"], "ionic.model: cell model 'nope': no such file"),
    (['tissue.sigma_l="0.1 mV"'], "tissue.sigma_l: not a conductivity"),
    (["tissue.chi=-3.0"], "tissue.chi: must be > 0"),
    (["contraction.parameters={ nope = 1.0 }"], "contraction.parameters: unknown parameter(s) "
                                                "['nope']"),
    (["contraction.model=hunter"], "contraction.model: Input should be 'land-2017'"),
    (["material.a=0.0"], "material.a: Input should be greater than 0"),
    (["material.a_f=-1.0"], "material.a_f: Input should be greater than or equal to 0"),
    (["supports.kind=glued"], "supports.kind: Input should be 'fixed-base' or 'springs'"),
    (["supports.spring_kpa_per_cm=0.0"], "supports.spring_kpa_per_cm: Input should be greater"),
    (["solver.coupling=newton"], "solver.coupling: Input should be 'monolithic' or 'secant'"),
    (["solver.linear=gmres"], "solver.linear: Input should be 'mumps' or 'bicgstab-ilu'"),
    (["nope=1"], "nope: unknown field; allowed: kind, name"),
]


@pytest.mark.parametrize("sets, message", BAD, ids=[b[0][0] for b in BAD])
def test_bad_input_is_refused_in_one_line_naming_the_key(sets, message):
    with pytest.raises(ScenarioError) as e:
        config.load(FILE, sets)
    text = str(e.value)
    assert "\n" not in text
    assert text.startswith(f"{FILE}: {message}"), text


def test_a_feedback_not_of_the_beat_is_refused_by_setup():
    with pytest.raises(ValueError, match=r"^feedback: must be one of none, geometric"):
        config.load(FILE).setup("sad-sac")


# -- for mefx run and the docs ---------------------------------------------------------------

def test_only_beat_files_are_beat_scenarios():
    beats = {FILE.name, "biv-beat.toml"}
    others = [p for p in sorted((ROOT / "scenarios").rglob("*.toml")) if p.name not in beats]
    assert len(others) >= 6
    assert [p.name for p in others if config.is_beat_scenario(tomllib.loads(p.read_text()))] == []
    assert config.is_beat_scenario({"kind": "beat"}) and not config.is_beat_scenario({})
    assert all(config.is_beat_scenario(tomllib.loads((ROOT / "scenarios" / n).read_text()))
               for n in beats)


def test_every_key_is_documented_in_the_generated_reference():
    assert scenario_reference.undocumented(config.BeatScenario) == []
    text = scenario_reference.beat_rst()
    for s in scenario_reference.sections(config.BeatScenario):
        assert s.heading in text
        for name in s.model.model_fields:
            assert f"``{name}``" in text
    assert '[[cavity]]' in text and '[circulation] kind = "windkessel"' in text


def test_the_output_and_analysis_tables_pass_through():
    sc = config.load(FILE, ["output.fields=true", "analysis.ecg={ leads = 3 }"])
    assert sc.output.model_extra["fields"] is True and sc.analysis["ecg"] == {"leads": 3}
    assert sc.analysis["probe"] == [0.85, 0.0, 0.0]           # the file's, kept as written
    assert json.loads(sc.model_dump_json())["output"]["fields"] is True


# -- the biventricle's beat file (scenarios/biv-beat.toml) -----------------------------------

BIV_FILE = ROOT / "scenarios" / "biv-beat.toml"


def test_the_biventricle_file_at_the_tests_size_builds_what_test_biv_beat_built():
    """tests/test_biv_beat.py's beat as it was built in Python before the file (its
    ``_setup`` and ``BiventricleCoupling(_setup(), Biventricle(h=0.8, order=2),
    loop_options={"volume_rtol": 1e-5})``), and the loop the coupling built by default."""
    from mefx.beat.biventricle import BiventricleSetup
    from mefx.geometry.biventricle import Biventricle

    s = config.load(BIV_FILE, size="tiny").setup()
    assert isinstance(s, BiventricleSetup)
    policy = replace(BeatSetup().policy, quadrature_degree=2, rtol=1e-6)
    assert s.beat == BeatSetup(feedback="none", dt=0.1, mech_every=100, duration=500.0,
                               stimulus_ms=5.0, excite="wall-apex-to-base", policy=policy)
    assert s.biventricle == Biventricle(h=0.8, order=2)
    assert s.filling_kpa == pytest.approx((8.0 * MMHG, 4.0 * MMHG), rel=1e-12)
    assert dict(s.loop_options) == {"substep_ms": 0.5, "volume_rtol": 1e-5,
                                    "max_iterations": 20, "fd_kpa": 0.01}
    assert s.scale == pytest.approx(Biventricle().cavity_volume("lv") / 120.0, rel=1e-12)
    assert (s.duration, s.dt_mech, s.feedback) == (500.0, 10.0, "none")   # read as a beat


def test_the_loops_defaults_mirror_the_package_and_the_coupling():
    """The [circulation] of a biventricle: the vessels' defaults are the package's, the
    loop's options BiventricularLoop's, and an empty biventricle file (its circulation and
    cavities not written) gets that loop and both cavities."""
    import inspect

    from circulation.base import remove_units
    from circulation.regazzoni2020 import Regazzoni2020

    from mefx.circulation.closed_loop import BiventricularLoop

    pkg = remove_units(Regazzoni2020.default_parameters())["circulation"]
    c = config.BiventricularCirculation()
    assert {(a, b): v for a, b, v in c.vessels()} == {
        (side, k, ): v for side in ("SYS", "PUL") for k, v in pkg[side].items()}
    loop = inspect.signature(BiventricularLoop).parameters
    assert {k: loop[k].default for k, _ in c.loop_options()} == dict(c.loop_options())
    sc = config.from_dict({"kind": "beat", "mesh": {"kind": "biventricle"}})
    assert sc.circulation == c
    assert [(x.compartment, x.region) for x in sc.cavity] == [("lv", "lv_endocardium"),
                                                              ("rv", "rv_endocardium")]
    given = config.from_dict({"kind": "beat", "mesh": {"kind": "biventricle"},
                              "circulation": {"volume_rtol": 1e-4}})    # no kind: the mesh's
    assert given.circulation.kind == "regazzoni2020-biventricular"


def test_a_vessel_set_in_the_file_reaches_the_loop():
    """circulation.systemic.R_AR = 0.5 mmHg s/mL: the loop's systemic arterial resistance,
    scaled as every resistance (÷ scale); the others the package's."""
    import tempfile

    from mefx.beat.biventricle import default_loop

    s = config.load(BIV_FILE, ["circulation.systemic.R_AR=0.5"], size="tiny").setup()
    with tempfile.TemporaryDirectory() as d:
        loop = default_loop(s.biventricle, s.filling_kpa, d, **s.options())
        p = loop.model.parameters["circulation"]
        assert p["SYS"]["R_AR"] == pytest.approx(0.5 / s.scale, rel=1e-12)
        assert p["PUL"]["R_AR"] == pytest.approx(0.046 / s.scale, rel=1e-12)
        assert loop.scale == s.scale and loop.volume_rtol == 1e-5


BIV_BAD = [
    (["circulation={ kind = \"windkessel\" }"], "circulation.kind: the biventricle mesh is "
                                               "loaded by "
                                          "the regazzoni2020-biventricular circulation, not "
                                          "windkessel"),
    (["cavity[0].region=\"endocardium\""], "cavity[0].region: 'endocardium' is not a facet "
                                           "region of the biventricle mesh"),
    (["cavity[0].region=\"rv_endocardium\""], "cavity[0].region: the lv cavity is bounded by "
                                              "lv_endocardium, not 'rv_endocardium'"),
    (["cavity=[{ compartment = \"lv\", region = \"lv_endocardium\" }]"],
     "cavity: the regazzoni2020-biventricular circulation "
                                       "loads two cavities, lv and rv"),
    (["circulation.systemic.R_AR=-0.7"], "circulation.systemic.R_AR: Input should be greater "
                                         "than 0"),
    (["circulation.pulmonary.C_VEN=-16.0"], "circulation.pulmonary.C_VEN: Input should be "
                                            "greater than 0"),
    (["circulation.systemic.C_AR=0.0"], "circulation.systemic.C_AR: Input should be greater"),
    (["circulation.p_lv_filled=-1.0"], "circulation.p_lv_filled: Input should be greater "
                                       "than or equal to 0"),
    (["circulation.R_c=1.0"], "circulation.R_c: unknown field; allowed: kind, scaled_to_cavity"),
    (["circulation.max_iterations=1"], "circulation.max_iterations: Input should be greater"),
    (["ep.refinement=1"], "ep.refinement: must be 0 on a biventricle mesh"),
    (["solver.coupling=\"monolithic\""], "solver.coupling: a biventricle's two pressures "
                                         "are found by the loop over whole solid solves, "
                                         "which is \"secant\"; got 'monolithic'"),
    (["mesh.endo=[1.0, 2.0]"], "mesh.endo: unknown field; allowed: kind, lv_endo, lv_epi"),
    (["mesh.h=2.5"], "mesh.h (2.5 cm) must be smaller than the ventricle"),
    (["mesh.base_z=3.9"], "mesh.base_z (3.9 cm) must cut the RV cavity"),
    (["mesh.order=3"], "mesh.order: Input should be 1 or 2"),
]


@pytest.mark.parametrize("sets, message", BIV_BAD, ids=[b[0][0] for b in BIV_BAD])
def test_bad_biventricle_input_is_refused_in_one_line_naming_the_key(sets, message):
    with pytest.raises(ScenarioError) as e:
        config.load(BIV_FILE, sets)
    text = str(e.value)
    assert "\n" not in text
    assert text.startswith(f"{BIV_FILE}: {message}"), text


def test_a_left_ventricle_with_the_closed_loop_is_refused():
    with pytest.raises(ScenarioError, match=r"circulation\.kind: the lv-ellipsoid mesh is "
                                            r"loaded by the windkessel circulation, not "
                                            r"regazzoni2020-biventricular$"):
        config.load(FILE, ['circulation={ kind = "regazzoni2020-biventricular" }'])


BAD_SHAPES = [{"lv_epi": (1.6, 4.5)}, {"rv_epi": (3.0, 1.8, 4.2)}, {"rv_x": -1.0},
              {"rv_endo": (3.5, 1.9, 3.8), "rv_epi": (3.9, 2.3, 4.2)},
              {"rv_epi": (3.5, 2.3, 4.2)}, {"base_z": 4.2}, {"base_z": -3.9},
              {"h": 2.2}, {"helix_deg": (200.0, 0.0)}, {"lv_endo": (-1.7, 4.0)}]


@pytest.mark.parametrize("shape", BAD_SHAPES, ids=[str(s) for s in BAD_SHAPES])
def test_the_files_shape_rules_are_the_biventricles(shape):
    """Each shape refused by the file's [mesh] (its own copy of the rules: the geometry
    imports dolfinx) is refused by Biventricle itself, and the defaults pass both."""
    from mefx.geometry import GeometryError
    from mefx.geometry.biventricle import Biventricle

    with pytest.raises(GeometryError):
        Biventricle(**shape)
    with pytest.raises(ScenarioError, match=r"^f: mesh\."):
        config.from_dict({"kind": "beat", "mesh": {"kind": "biventricle",
                                                   **{k: list(v) if isinstance(v, tuple) else v
                                                      for k, v in shape.items()}}}, "f")
    assert config.BiventricleMesh().geometry() == Biventricle()


def test_a_biventricle_reads_solver_coupling_secant_what_its_loop_does():
    """``[solver] coupling = "secant"`` on a biventricle is what its loop does (whole solid
    solves at trial pressures): read and kept; "monolithic" is refused (BIV_BAD), and a
    file without the key keeps the beat's default, which the loop does not read."""
    s = config.load(BIV_FILE, ['solver.coupling="secant"'], size="tiny").setup()
    assert s.beat.coupling == "secant"
    assert config.load(BIV_FILE, size="tiny").setup().beat.coupling == "monolithic"
