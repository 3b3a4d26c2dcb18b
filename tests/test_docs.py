"""The documentation: the scenario reference is generated from the schema and covers every
field, the demos run at their smallest size, and the site builds without a warning and
renders in a real browser."""

import os
import subprocess
import sys
from typing import Literal

import pytest

from conftest import ROOT
from mefx import scenario as scn
from mefx import scenario_reference as ref

DEMOS = sorted((ROOT / "demos").glob("demo_*.py"))


def test_every_scenario_field_is_documented():
    assert ref.undocumented() == []


def test_a_field_without_documentation_is_found():
    class Extra(scn.TimeConfig):
        substeps: int = 1

    class WithExtra(scn.Scenario):
        time: Extra = Extra()
        """Time step, duration and sub-steps."""

    assert ref.undocumented(WithExtra) == ["[time].substeps"]


def test_the_reference_shows_every_section_field_type_and_default():
    text = ref.rst()
    for section in ref.sections():
        assert section.heading in text
        for name in section.model.model_fields:
            assert f"``{name}``" in text, (section.heading, name)
    assert '[[stimulus]] region = "ball"' in text and '[mesh] kind = "box"' in text
    assert "[mechanics.load_path]" in text and '[tissue.fibres] kind = "rule"' in text
    dt = text.split("[time]")[1].split("``duration``")[0]
    assert "float (> 0)" in dt and "``0.1``" in dt and "Time step, ms." in dt


def test_type_names_read_as_a_user_writes_them():
    assert ref.type_name(Literal["a", "b"]) == '"a" | "b"'
    assert ref.type_name(tuple[float, float]) == "[float, float]"
    assert ref.type_name(tuple[int, ...]) == "list of int"
    assert ref.type_name(float | None) == "float (optional)"
    assert ref.type_name(dict[str, float]) == "table of float"


@pytest.mark.parametrize("demo", DEMOS, ids=[d.stem for d in DEMOS])
def test_the_demo_runs_at_its_smallest_size(site, demo):
    """The docs build executes every demo at its test size (sphinx-gallery aborts the build
    on a demo's error); each page then shows the figure its run drew."""
    page = (site / "demos" / f"{demo.stem}.html").read_text()
    assert f"sphx_glr_{demo.stem}_001.png" in page
    assert (site / "_images" / f"sphx_glr_{demo.stem}_001.png").stat().st_size > 5_000


def test_the_demos_are_cells_a_notebook_opens():
    for demo in DEMOS:
        text = demo.read_text()
        assert text.startswith('"""') and "\n# %%\n" in text, demo.name


def _docs_tree() -> tuple[dict[str, str], set[str]]:
    """The tracked files under docs/ with the hash of their content, and the untracked
    files there that git does not ignore."""
    def git(*args):
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True,
                              check=True).stdout.split("\0")

    tracked = [p for p in git("ls-files", "-z", "docs") if p and (ROOT / p).is_file()]
    hashes = git("hash-object", "--", *tracked)[0].split() if tracked else []
    loose = {p for p in git("ls-files", "-z", "--others", "--exclude-standard", "docs") if p}
    return dict(zip(tracked, hashes)), loose


BUILD_TOUCHED: dict[str, list[str]] = {}
"""What the docs build changed in the source tree: modified tracked files, new files."""


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The site, built as ``make docs`` builds it (warnings are errors), demos at test size;
    what the build changed under docs/ is kept in BUILD_TOUCHED."""
    html = tmp_path_factory.mktemp("docs") / "html"
    env = {**os.environ, "MEFX_DEMO_SIZE": "test", "MPLBACKEND": "Agg"}
    before = _docs_tree()
    r = subprocess.run([sys.executable, "-m", "sphinx", "-b", "html", "-W", "--keep-going", "-q",
                        str(ROOT / "docs"), str(html)], env=env, capture_output=True, text=True,
                       timeout=900)
    after = _docs_tree()
    BUILD_TOUCHED["modified"] = sorted(p for p, h in after[0].items() if before[0].get(p) != h)
    BUILD_TOUCHED["new"] = sorted(after[1] - before[1])
    assert r.returncode == 0, (r.stdout[-2000:], r.stderr[-4000:])
    return html


def test_the_docs_build_writes_nothing_into_the_tracked_sources(site):
    """``make docs`` leaves ``git status`` as it found it: no tracked file rewritten (as
    sphinx-gallery's sg_execution_times.rst was), no new file git would offer to add."""
    assert BUILD_TOUCHED == {"modified": [], "new": []}


def test_the_api_page_renders_its_equations_offline(site):
    """The API page's equations (MathJax), opened with every request off the machine
    refused: none is made, and every equation Sphinx wrote is typeset."""
    from browser import render

    source = (site / "api.html").read_text()
    written = source.count('class="math notranslate nohighlight"')
    assert written > 0
    shown = render(site / "api.html", "docs-api", full_page=False)
    assert shown.outside_requests == [] and shown.failed_requests == []
    assert shown.console_errors == []
    assert shown.equations >= written and not shown.raw_tex


def test_the_site_has_every_page(site):
    for page in ("index", "getting-started", "model", "scenarios", "outputs", "restitution",
                 "reproduction", "benchmarks", "api", "demos/index",
                 *(f"demos/{d.stem}" for d in DEMOS)):
        assert (site / f"{page}.html").is_file(), page
    api = (site / "api.html").read_text()
    import mefx
    for name in mefx.__all__[1:]:
        assert f"mefx.</span></span><span class=\"sig-name descname\"><span class=\"pre\">{name}<" in api, name


@pytest.mark.parametrize("page, heading", [
    ("index.html", "mefx"), ("model.html", "The model"),
    ("scenarios.html", "Scenario reference"), ("demos/demo_02_spiral_tips.html", None)])
def test_a_docs_page_renders_in_a_browser(site, page, heading):
    import mefx
    from browser import render

    shown = render(site / page, "docs-" + page.replace("/", "-").removesuffix(".html"))
    assert shown.title.endswith(f"mefx {mefx.__version__}"), shown.title
    if heading:
        assert any(heading in h for h in shown.headings[1:]), shown.headings
    assert shown.broken_images() == []
    assert shown.console_errors == [] and shown.failed_requests == []
    assert shown.outside_requests == []       # the site reads offline
    if page == "model.html":
        equations = (ROOT / "docs" / "model.rst").read_text().count(".. mathmpl::")
        assert equations > 5 and len(shown.images) >= equations   # rendered offline
    if page == "scenarios.html":
        assert any("default" in t for t in shown.tables)
    if page.startswith("demos/"):
        assert any(im["src"].startswith("../_images/sphx_glr_demo_02") for im in shown.images)
