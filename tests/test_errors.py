"""mefx.errors: every error a user catches is defined there once, with a docstring, and its
old home hands out the same class object; importing it loads no dolfinx; the errors that
carry data keep it (and RunStopped its pickling across ranks)."""

import importlib
import pickle
import subprocess
import sys

import pytest

from conftest import ROOT
from mefx import errors

# each error and the modules a user has imported it from
OLD_HOMES = {
    "ScenarioError": ("mefx.scenario", "mefx"),
    "GeometryError": ("mefx.geometry.domain", "mefx.geometry", "mefx"),
    "CirculationError": ("mefx.circulation.windkessel", "mefx.circulation"),
    "CellModelError": ("mefx.cells.ode", "mefx.cells"),
    "UnitError": ("mefx.tissue",),
    "CannotResume": ("mefx.io.checkpoint",),
    "RunFolderError": ("mefx.runner",),
    "SolidDiverged": ("mefx.solid.policy", "mefx.solid", "mefx"),
    "IndefiniteDiffusion": ("mefx.diffusion",),
    "ProtocolError": ("mefx.analysis.restitution",),
    "RunStopped": ("mefx.coupling",),
}


def test_the_module_holds_exactly_the_errors_users_catch():
    assert sorted(errors.__all__) == sorted(OLD_HOMES)


@pytest.mark.parametrize("name,module", [(n, m) for n, ms in OLD_HOMES.items() for m in ms])
def test_an_old_import_gives_the_same_class_object(name, module):
    assert getattr(importlib.import_module(module), name) is getattr(errors, name)


@pytest.mark.parametrize("name", sorted(OLD_HOMES))
def test_each_is_defined_in_mefx_errors_with_a_docstring(name):
    cls = getattr(errors, name)
    assert cls.__module__ == "mefx.errors" and cls.__doc__ and cls.__doc__.strip()
    assert issubclass(cls, ValueError if name.endswith("Error") else RuntimeError)


def test_no_other_module_defines_one_of_them_again():
    again = [(str(p.relative_to(ROOT)), name) for p in (ROOT / "src" / "mefx").rglob("*.py")
             if p.name != "errors.py" for name in OLD_HOMES
             if f"\nclass {name}(" in p.read_text()]
    assert again == []


def test_importing_mefx_errors_loads_no_dolfinx():
    code = ("import sys, mefx.errors; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('dolfinx', 'ufl', 'basix', 'ffcx', 'petsc4py')))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


def test_a_control_import_does_load_dolfinx():
    """The check above can fail: a module that needs dolfinx shows in sys.modules."""
    code = "import sys, mefx.io.checkpoint; print('dolfinx' in sys.modules)"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                       timeout=300)
    assert r.stdout.strip() == "True", r.stderr


def test_run_stopped_keeps_its_data_through_a_pickle_and_as_a_dict():
    try:
        raise ZeroDivisionError("x")
    except ZeroDivisionError as e:
        stop = errors.RunStopped.from_exception(e, 12.5, "the solid")
    back = pickle.loads(pickle.dumps(stop))
    assert type(back) is errors.RunStopped
    assert (back.kind, back.t, back.where, str(back)) == ("error", 12.5, None,
                                                           "ZeroDivisionError in the solid: x")
    assert "ZeroDivisionError" in back.traceback and back.as_dict() == stop.as_dict()
    where = errors.RunStopped("quiescent", "no activity", 40.0, (0.1, 0.2))
    assert pickle.loads(pickle.dumps(where)).as_dict() == {
        "kind": "quiescent", "t_ms": 40.0, "message": "no activity", "where_cm": [0.1, 0.2]}


def test_indefinite_diffusion_and_protocol_error_keep_their_constructors():
    from mefx.diffusion import Definiteness

    result = Definiteness(-0.5, (0.1, 0.25), 0.125)
    e = errors.IndefiniteDiffusion(result, 3.0)
    assert e.result is result and e.t == 3.0
    assert str(e) == result.describe("D") + " at t = 3 ms"
    assert str(errors.IndefiniteDiffusion(result, what="D(F)")) == result.describe("D(F)")
    p = errors.ProtocolError("s2_ms", "must be > 0")
    assert (p.field, p.message, str(p)) == ("s2_ms", "must be > 0", "s2_ms: must be > 0")
