"""The documentation says what the code does, and stands alone: every number or rule a
docstring or a docs page states is read back from the code it describes, every citation
names a page and section the docs have, nothing points to files a user does not have, and
what a reader gets (the report, the help) speaks in plain words."""

import ast
import json
import re
import subprocess
import sys
import types
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT
from mefx import scenario as scn
from mefx import scenario_reference as ref

DOCS = ROOT / "docs"
USER_FOLDERS = ("src", "docs", "README.md", "benchmarks", "scripts", "demos", "scenarios")
"""What a user gets: the package, its docs, the benchmarks, the scripts, the demos and the
scenario files."""


def _tracked(*paths: str) -> list[Path]:
    out = subprocess.run(["git", "ls-files", "-z", "--", *paths], cwd=ROOT, capture_output=True,
                         text=True, check=True).stdout
    files = [ROOT / p for p in out.split("\0") if p]
    return [f for f in files if f.is_file() and b"\0" not in f.read_bytes()[:4096]]


# -- numbers the docs restate ------------------------------------------------------------

def test_the_mooney_rivlin_constants_the_docs_state_are_the_scenario_defaults():
    """Wherever the paper's c1, c2 are written out (docstrings, docs pages, the README), they
    are the defaults of the solid a scenario runs (materials.py once had them swapped)."""
    import inspect

    from mefx.solid import materials

    fields = scn.MechanicsConfig.model_fields
    defaults = (fields["c1"].default, fields["c2"].default)
    assert (materials.MooneyRivlin().c1, materials.MooneyRivlin().c2) == defaults
    texts = {"mefx.solid.materials.MooneyRivlin": inspect.getdoc(materials.MooneyRivlin),
             "README.md": (ROOT / "README.md").read_text()}
    texts |= {f"docs/{p.name}": p.read_text() for p in DOCS.glob("*.rst")}
    stated = [(where, float(a), float(b)) for where, text in texts.items()
              for a, b in re.findall(r"c1 = ([\d.]+),? c2 = ([\d.]+)", text)]
    assert stated, "no page states c1 and c2"
    assert [s for s in stated if s[1:] != defaults] == []
    for name in ("c1", "c2"):       # the scenario field's own "(paper: N)"
        for value in re.findall(r"paper: ([\d.]+)", fields[name].description):
            assert float(value) == fields[name].default, name


_CELL_WORDS = {"triangles": "triangle", "quadrilaterals": "quadrilateral",
               "tetrahedra": "tetrahedron", "hexahedra": "hexahedron"}


class _Reached(Exception):
    pass


@pytest.mark.parametrize("kind", ["Slab", "Block"])
def test_a_box_docstring_says_which_of_its_cells_take_the_solid(kind):
    """The docstring's "X take the solid" / "Y are EP only" against what a simulation with
    [mechanics] accepts: it refuses a geometry before building it, so a probe whose mesh
    is never built tells which cells pass."""
    from mefx.coupling import ElectroSetup, Simulation
    from mefx.feedback import MechanicsSetup
    from mefx.geometry import boxes
    from mefx.loading import preset

    base = getattr(boxes, kind)

    @dataclass(frozen=True)
    class Probe(base):
        def domain(self, comm=None):
            raise _Reached

    accepted, refused = set(), set()
    dim = 2 if kind == "Slab" else 3
    for cell in boxes.CELLS[dim]:
        geometry = Probe(1.0, 1.0, 2, 2, cell=cell) if dim == 2 else Probe(1, 1, 1, 2, 2, 2, cell)
        try:
            Simulation(ElectroSetup(geometry=geometry, mechanics=MechanicsSetup(preset("cv-static"))))
        except _Reached:
            accepted.add(cell)
        except ValueError:
            refused.add(cell)
    doc = " ".join(base.__doc__.split())
    said_yes = {_CELL_WORDS.get(w.lower(), w) for w in re.findall(r"(\w+) take the solid", doc)}
    said_no = {_CELL_WORDS.get(w.lower(), w) for w in re.findall(r"(\w+) are EP only", doc)}
    assert (said_yes, said_no) == (accepted, refused), doc


def _reproduction_row(name: str) -> str:
    text = (DOCS / "reproduction.rst").read_text()
    row = text.split(f"   * - ``{name}``\n", 1)[1].split("   * -", 1)[0]
    return " ".join(row.replace("- ", "", 1).split())


def _cases_named(text: str) -> set[str]:
    found = set()
    for group in re.findall(r"\bcases? ([A-D](?:\s*[–-]\s*[A-D])?(?:(?:,| and) [A-D])*)", text):
        for part in re.split(r",| and ", group):
            ends = re.split(r"\s*[–-]\s*", part.strip())
            found |= {chr(c) for c in range(ord(ends[0]), ord(ends[-1]) + 1)}
    return found


def test_the_reproduction_page_says_which_cases_baseline_cv_runs(monkeypatch, tmp_path):
    """The planar cases ``baseline-cv`` asks for (caught before they run) are the ones its
    row of the reproduction page names: unloaded or not, and which of A–D."""
    from mefx.experiments import baseline_cv, planar

    asked = []

    class Stop(Exception):
        pass

    def case(ctx, loading, paper_case=None, *a, **k):
        asked.append((loading, paper_case))
        return types.SimpleNamespace(key=f"{loading}-{paper_case}", params={"scenario": {}})

    def measure(*a, **k):
        raise Stop

    monkeypatch.setattr(planar, "case", case)
    monkeypatch.setattr(planar, "measure", measure)
    with pytest.raises(Stop):
        baseline_cv.run(types.SimpleNamespace(folder=lambda name: tmp_path))
    row = _reproduction_row(baseline_cv.NAME)
    assert ("unloaded" in row) == any(loading is None for loading, _ in asked), row
    assert _cases_named(row) == {c for _, c in asked if c is not None}, row


# -- the scenario reference ----------------------------------------------------------------

def test_the_fields_folder_the_reference_names_is_the_one_a_run_writes(tmp_path):
    import mefx

    described = scn.OutputConfig.model_fields["fields"].description
    assert " ".join(described.split()) in ref.rst()
    named = re.findall(r"``([\w.-]+(?:\.bp|/))``", described)
    assert named, described
    sc = mefx.scenario_from_dict({
        "mesh": {"length": 1.0, "n": 8}, "time": {"dt": 0.1, "duration": 1.0},
        "stimulus": [{"region": "strip", "edge": "left", "cells": 2, "start": 0.0}],
        "output": {"fields": True, "field_interval": 0.5}})
    mefx.run(sc, tmp_path / "run", show_progress=False)
    assert [n for n in named if not (tmp_path / "run" / n.rstrip("/")).exists()] == []


def test_the_fibre_angle_is_measured_from_the_axis_the_reference_names():
    """For each ``axis``, the reference says from which axis the angle turns towards which;
    the rule's own fibres at 0° and 90° are along those two axes."""
    from mefx.geometry.fibres import RotatingFibres

    text = " ".join(scn.FibreRuleConfig.model_fields["angle_deg"].description.split())
    assert text in ref.rst()
    stated = re.findall(r"\b([xyz]) → ([xyz]) for axis ([xyz])\b", text)
    assert sorted(a for *_, a in stated) == ["x", "y", "z"], text
    x = np.array([[0.3, 0.4, 0.5]])
    unit = dict(zip("xyz", np.eye(3)))
    for start, towards, axis in stated:
        for angle, along in ((0.0, start), (90.0, towards)):
            f0 = RotatingFibres(axis, (0.0, 1.0), (angle, angle)).arrays(x)[0][0]
            assert np.allclose(f0, unit[along]), (axis, angle, f0)


def test_every_shipped_cell_model_is_listed_and_each_listed_name_resolves():
    from mefx.cells.ode import builtin_models, resolve

    text = ref.rst()
    assert "Built-in cell models" in text
    listing = text.split("Built-in cell models", 1)[1].split("\n\n[", 1)[0]
    listed = re.findall(r"^- ``([\w-]+)``", listing, re.M)
    shipped = builtin_models()
    assert shipped and sorted(listed) == sorted(shipped)
    for name in listed:
        assert resolve(name) == shipped[name]


# -- the repository stands alone -----------------------------------------------------------

OUTSIDE = re.compile(r"\bSPEC\b|BENCHMARKS\.md|\.\./shared|shared folder")
"""Citations of files a user of the repository does not have."""


def test_nothing_a_user_gets_cites_files_outside_the_repository():
    hits = [f"{p.relative_to(ROOT)}:{i}: {line.strip()[:90]}"
            for p in _tracked(*USER_FOLDERS)
            for i, line in enumerate(p.read_text(errors="replace").splitlines(), 1)
            if OUTSIDE.search(line)]
    assert hits == [], "\n".join(hits)


def test_the_outside_pattern_catches_the_old_citations():
    for old in ("SPEC §9 item 3", "(SPEC §5, Step 1)", "BENCHMARKS.md §1", "`../shared/SPEC.md`",
                "SPEC's [choice]s"):
        assert OUTSIDE.search(old), old
    assert not OUTSIDE.search("ITEM = 3; spec_item")


def _headings(page: Path) -> list[str]:
    lines = page.read_text().splitlines()
    return [a.strip() for a, b in zip(lines, lines[1:])
            if a.strip() and b.strip() and set(b.strip()) <= set("=-~^\"'") and len(b.strip()) >= len(a.strip())]


CITATION = re.compile(r"docs: ([a-z-]+)(?:, §([^\n]+))?")


def test_every_docs_citation_names_a_page_and_one_of_its_sections():
    """``docs: PAGE, §Section`` in the code and the docs: PAGE is a page of the site and
    the text after § begins with one of its headings (or the part of one before a colon)."""
    pages = {p.stem: p for p in DOCS.glob("*.rst")}
    cited, bad = 0, []
    for p in _tracked(*USER_FOLDERS):
        text = re.sub(r"\s+", " ", p.read_text(errors="replace"))
        for page, rest in CITATION.findall(text):
            cited += 1
            if page not in pages:
                bad.append(f"{p.relative_to(ROOT)}: no page {page!r}")
                continue
            if not rest:
                continue
            heads = {h for h in _headings(pages[page])} | {h.split(":")[0] for h in _headings(pages[page])}
            if not any(rest.startswith(h) and not rest[len(h):len(h) + 1].isalnum() for h in heads):
                bad.append(f"{p.relative_to(ROOT)}: {page} has no section {rest[:40]!r}")
    assert cited > 20 and bad == [], "\n".join(bad)


def test_the_citation_check_finds_a_missing_section():
    assert "Time stepping" in _headings(DOCS / "model.rst")
    assert "Nonexistent" not in _headings(DOCS / "model.rst")


# -- what a reader gets ------------------------------------------------------------------------

def _fake_paper_results(out: Path, executor: str) -> None:
    from mefx.experiments.baseline_cv import NAME, TITLE

    res = {"experiment": NAME, "title": TITLE, "spec_item": 1, "rows": [], "claims": [],
           "figures": [], "notes": [], "options": {}, "quick": True,
           "mode": {"n": 10, "h_cm": 0.62, "dt": 0.1}, "wall_s": 1.0, "case_wall_s": 1.0,
           "executor": executor, "ranks": 1, "finished": "2026-01-01T00:00:00+00:00"}
    (out / NAME).mkdir(parents=True)
    (out / NAME / "results.json").write_text(json.dumps(res))


def _fake_benchmark_results(out: Path) -> None:
    from mefx.experiments.niederer import NAME, TITLE

    res = {"experiment": NAME, "title": TITLE, "spec_item": "", "rows": [], "claims": [],
           "figures": [], "notes": ["a note"], "tables": [], "options": {}, "quick": True,
           "wall_s": 1.0, "case_wall_s": 1.0, "finished": "2026-01-01T00:00:00+00:00"}
    (out / NAME).mkdir(parents=True)
    (out / NAME / "results.json").write_text(json.dumps(res))


def _titles(out: Path) -> tuple[str, str]:
    from mefx import report

    md = report.write(out).read_text()
    html = (out / "report.html").read_text()
    return md.splitlines()[0].removeprefix("# "), re.search(r"<title>(.*?)</title>", html).group(1)


@pytest.mark.parametrize("holds", ["benchmarks", "paper", "both"])
def test_a_report_is_titled_for_what_it_holds(tmp_path, holds):
    if holds in ("paper", "both"):
        _fake_paper_results(tmp_path, "serial")
    if holds in ("benchmarks", "both"):
        _fake_benchmark_results(tmp_path)
    md, html = _titles(tmp_path)
    assert md == html
    assert ("Loppini" in md) == (holds != "benchmarks"), md
    assert ("benchmark" in md) == (holds != "paper"), md


def _class_names() -> set[str]:
    """Every class mefx defines, and the executors it runs on, that reads as code
    (CamelCase with two capitals or more)."""
    names = {"ProcessPoolExecutor", "ThreadPoolExecutor", "MPICommExecutor", "MPIPoolExecutor"}
    for p in (ROOT / "src" / "mefx").rglob("*.py"):
        names |= {n.name for n in ast.walk(ast.parse(p.read_text())) if isinstance(n, ast.ClassDef)}
    return {n for n in names if len(re.findall(r"[A-Z]", n)) >= 2 and not n.isupper()}


def _code_words(text: str, names: set[str]) -> set[str]:
    return {w for w in re.findall(r"\b[A-Za-z_]\w*\b", text) if w in names}


def test_a_report_speaks_of_worker_processes_not_of_classes(tmp_path):
    """How the cases ran, as an experiment stamps it on a pool of worker processes and as
    older results wrote it (a class name), reads as words in the report."""
    from mefx import report
    from mefx.experiments import stamped
    from mefx.experiments.context import RenewingPool

    pool = RenewingPool(1)
    try:
        ctx = types.SimpleNamespace(mode=types.SimpleNamespace(as_dict=lambda: {}, quick=True, name="t"),
                                    tally={}, executor=pool)
        now = stamped({}, ctx, 1.0)["executor"]
    finally:
        pool.shutdown()
    names = _class_names()
    assert "RenewingPool" in names
    for executor, folder in ((now, "now"), ("RenewingPool", "older")):
        _fake_paper_results(tmp_path / folder, executor)
        _fake_benchmark_results(tmp_path / folder)
        text = report.render(tmp_path / folder)
        assert _code_words(text, names) == set(), (executor, text)
    assert _code_words("ran on RenewingPool", names) == {"RenewingPool"}


def test_the_command_line_help_speaks_of_no_classes():
    from typer.main import get_command
    from typer.testing import CliRunner

    from mefx.cli import app

    names = _class_names()
    command = get_command(app)
    helps = [CliRunner().invoke(app, ["--help"]).output]
    helps += [CliRunner().invoke(app, [name, "--help"]).output for name in command.commands]
    assert len(helps) > 3 and all("Usage" in h for h in helps)
    assert {w for h in helps for w in _code_words(h, names)} == set()
    assert not any(OUTSIDE.search(h) for h in helps)


# -- the demos -------------------------------------------------------------------------------

DEMOS = sorted((ROOT / "demos").glob("demo_*.py"))


def _declared_distributions() -> set[str]:
    import tomllib

    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    return {re.split(r"[<>=!~\[; ]", d, 1)[0].lower().replace("_", "-") for d in deps}


@pytest.mark.parametrize("demo", DEMOS, ids=[d.stem for d in DEMOS])
def test_a_demo_imports_only_mefx_the_standard_library_and_mefx_dependencies(demo):
    """A downloaded demo runs alone: every module it imports is mefx, a module of the
    standard library, or one installed by a distribution mefx declares (not a helper
    that lives beside the demos)."""
    owners = metadata.packages_distributions()
    declared = _declared_distributions()
    alien = []
    for node in ast.walk(ast.parse(demo.read_text())):
        if isinstance(node, ast.Import):
            tops = [a.name.split(".")[0] for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            tops = ["." if node.level else node.module.split(".")[0]]
        else:
            continue
        for top in tops:
            dists = {d.lower().replace("_", "-") for d in owners.get(top, [])}
            if not (top == "mefx" or top in sys.stdlib_module_names or dists & declared):
                alien.append(top)
    assert alien == [], alien


def test_demo_size_reads_the_environment(monkeypatch):
    import mefx

    for size, expected in (("test", 1), ("docs", 2), ("full", 3)):
        monkeypatch.setenv("MEFX_DEMO_SIZE", size)
        assert mefx.demo_size(test=1, docs=2, full=3) == expected
    monkeypatch.setenv("MEFX_DEMO_SIZE", "full")
    assert mefx.demo_size(test=1, docs=2) == 2
    monkeypatch.delenv("MEFX_DEMO_SIZE")
    assert mefx.demo_size(test=1, docs=2) == 2
    monkeypatch.setenv("MEFX_DEMO_SIZE", "huge")
    with pytest.raises(SystemExit, match="MEFX_DEMO_SIZE"):
        mefx.demo_size(test=1, docs=2)


# -- the docs build --------------------------------------------------------------------------

def test_the_execution_times_page_is_neither_tracked_nor_left_untracked():
    path = "docs/sg_execution_times.rst"
    tracked = subprocess.run(["git", "ls-files", path], cwd=ROOT, capture_output=True, text=True)
    ignored = subprocess.run(["git", "check-ignore", "-q", path], cwd=ROOT)
    assert tracked.stdout == "" and ignored.returncode == 0


def test_the_docs_configuration_loads_every_script_from_the_site(tmp_path):
    """One page with an equation, built with the docs' own extensions and math settings:
    every script and stylesheet it loads is a file of the built site (no http(s), no CDN)."""
    src, out = tmp_path / "src", tmp_path / "html"
    src.mkdir()
    (src / "conf.py").write_text(f"""
import runpy
_docs = runpy.run_path({str(DOCS / "conf.py")!r})
extensions = [e for e in _docs["extensions"] if not e.startswith("sphinx_gallery")]
globals().update({{k: v for k, v in _docs.items() if k.startswith(("mathjax", "katex"))}})
html_theme = _docs["html_theme"]
""")
    (src / "index.rst").write_text("Math\n====\n\nInline :math:`a^2` and\n\n.. math:: S = 2 c_1 I\n")
    r = subprocess.run([sys.executable, "-m", "sphinx", "-b", "html", "-q", str(src), str(out)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    html = (out / "index.html").read_text()
    refs = re.findall(r'<script[^>]*\bsrc="([^"]+)"', html) + re.findall(r'<link[^>]*\bhref="([^"]+)"', html)
    assert any("mathjax" in s.lower() or "katex" in s.lower() for s in refs), refs
    remote = [s for s in refs if re.match(r"^(https?:)?//", s)]
    missing = [s for s in refs if s not in remote and not s.startswith("#")
               and not (out / s.split("?")[0]).is_file()]
    assert (remote, missing) == ([], [])
