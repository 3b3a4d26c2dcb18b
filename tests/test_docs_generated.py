"""The pages the docs include from ``_generated/`` are made by the docs build itself (a
``builder-inited`` hook of docs/conf.py), not left to a generator someone must remember to
run (issue 31): a build from a clean checkout finds every file it includes."""

import importlib.util
import os
import re

import pytest

from conftest import ROOT
from mefx import scenario_reference

DOCS = ROOT / "docs"


class App:
    """What conf.setup and its hooks use of a Sphinx application."""

    def __init__(self, srcdir):
        self.srcdir, self.hooks = str(srcdir), {}

    def connect(self, event, callback):
        self.hooks.setdefault(event, []).append(callback)


@pytest.fixture
def conf(monkeypatch, tmp_path):
    """docs/conf.py loaded as a module (its environment defaults kept out of this process)."""
    monkeypatch.setattr(os, "environ", dict(os.environ))
    spec = importlib.util.spec_from_file_location("docs_conf", DOCS / "conf.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def included(page) -> list[str]:
    return re.findall(r"^\.\. include:: (\S+)$", page.read_text(), re.M)


def test_every_build_writes_the_pages_the_docs_include(conf, tmp_path):
    app = App(tmp_path)
    conf.setup(app)
    assert list(tmp_path.iterdir()) == []           # loading conf.py writes nothing
    for hook in app.hooks["builder-inited"]:
        hook(app)
    wanted = [name for page in DOCS.glob("*.rst") for name in included(page)]
    assert "_generated/scenario-reference.rst" in wanted
    assert [n for n in wanted if not (tmp_path / n).is_file()] == []
    assert (tmp_path / "_generated" / "scenario-reference.rst").read_text() \
        == scenario_reference.rst()


def test_a_current_generated_page_is_left_as_it_is(conf, tmp_path):
    """Sphinx rebuilds on mtime: an unchanged page is not rewritten."""
    app = App(tmp_path)
    conf.generate(app)
    page = tmp_path / "_generated" / "scenario-reference.rst"
    os.utime(page, (1.0, 1.0))
    conf.generate(app)
    assert page.stat().st_mtime == 1.0
    page.write_text("stale")
    conf.generate(app)
    assert page.read_text() == scenario_reference.rst()
