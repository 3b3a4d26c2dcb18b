"""The configuration does not import the solver: reading, checking and documenting a
scenario (``mefx.scenario``, ``mefx.beat.config``, ``mefx.overrides``,
``mefx.scenario_reference``) and the command line up to ``mefx run FILE --help`` load no
dolfinx, PETSc, UFL, basix or FFCx. Each check runs in a fresh interpreter, since this
one has long imported them."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("dolfinx", "petsc4py", "ufl", "basix", "ffcx")
CONFIG_MODULES = ("mefx.beat.config", "mefx.scenario", "mefx.overrides", "mefx.scenario_reference")
FILES = sorted([*ROOT.glob("scenarios/*.toml"), *ROOT.glob("scenarios/paper/*.toml"),
                *ROOT.glob("src/mefx/scenarios/*.toml")])

# After each step, the heavy modules then in sys.modules: the first step that lists one is
# the one that imported it.
_PROBE = r"""
import importlib, json, sys
HEAVY, modules, files = json.loads(sys.argv[1])
loaded = lambda: sorted(m for m in HEAVY if m in sys.modules)
steps = []
for name in modules:
    importlib.import_module(name)
    steps.append(["import " + name, loaded(), ""])
import mefx.scenario as scn
import mefx.scenario_reference as ref
ref.rst(), ref.beat_rst(), ref.undocumented()
steps.append(["scenario_reference.rst()", loaded(), ""])
for path in files:
    sc = scn.load(path)
    if hasattr(sc, "mechanics_setup"):
        sc.mechanics_setup()
    steps.append(["load " + path, loaded(), type(sc).__name__])
if len(sys.argv) > 2:
    from typer.testing import CliRunner
    from mefx.cli import app
    result = CliRunner().invoke(app, ["run", sys.argv[2], "--help"])
    steps.append(["mefx run FILE --help", loaded(), f"{result.exit_code} {result.output}"])
print(json.dumps(steps))
"""


def _probe(modules=CONFIG_MODULES, files=(), help_file=None) -> list:
    args = [json.dumps([HEAVY, list(modules), [str(f) for f in files]])]
    out = subprocess.run([sys.executable, "-c", _PROBE, *args, *([str(help_file)] if help_file else [])],
                         capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def _first_heavy(steps) -> str | None:
    return next((f"{step} imported {heavy}" for step, heavy, _ in steps if heavy), None)


@pytest.mark.parametrize("module", CONFIG_MODULES)
def test_each_config_module_alone_imports_no_solver(module):
    steps = _probe(modules=(module,))
    assert _first_heavy(steps) is None, _first_heavy(steps)


def test_every_scenario_file_loads_without_the_solver():
    assert len(FILES) > 25                         # scenarios/, scenarios/paper/, built-ins
    steps = _probe(files=FILES)
    assert _first_heavy(steps) is None, _first_heavy(steps)
    kinds = {Path(step.removeprefix("load ")).name: kind for step, _, kind in steps
             if step.startswith("load ")}
    assert len(kinds) == len({f.name for f in FILES})
    assert kinds["lv-beat.toml"] == "BeatProblem"   # the beat file, through the same load
    assert kinds["cv-static-A.toml"] == "Scenario"


def test_run_help_with_a_file_needs_no_solver():
    steps = _probe(modules=("mefx.cli",), help_file=ROOT / "scenarios" / "lv-mef.toml")
    step, heavy, output = steps[-1]
    code, _, text = output.partition(" ")
    assert code == "0" and "scenario TOML file" in text and "--set" in text, output
    assert _first_heavy(steps) is None, _first_heavy(steps)


def test_the_solver_names_are_still_where_they_were():
    """Lazy, not gone: the beat's API, the solid, the setup and the solver choices resolve
    from the modules that named them before."""
    import mefx.beat
    from mefx import feedback, feedback_setup, ionic_current, monodomain, solid, solver_options
    from mefx.beat import FEEDBACKS, Beat, BeatSetup, VentricleCoupling, pv_metrics  # noqa: F401
    from mefx.beat.loop import Beat as loop_beat

    assert Beat is loop_beat and {"Beat", "VentricleCoupling"} <= set(dir(mefx.beat))
    with pytest.raises(AttributeError, match="no attribute 'Nothing'"):
        mefx.beat.Nothing
    assert solid.Solid.__module__ == "mefx.solid.problem"
    assert feedback.MechanicsSetup is feedback_setup.MechanicsSetup
    assert feedback.LoadPathSettings is feedback_setup.LoadPathSettings
    assert monodomain.SOLVERS is solver_options.SOLVERS
    assert ionic_current.CURRENTS is solver_options.CURRENTS
