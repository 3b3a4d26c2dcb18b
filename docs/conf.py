"""Sphinx configuration: the site is built offline from the sources in this repository
(``make docs``) and reads offline: MathJax is the copy bundled by sphinx-mathjax-offline,
copied into ``_static/mathjax``. The demos in ../demos are executed by sphinx-gallery
(which writes nothing into the tracked sources: no execution-times page). The pages under
``_generated/`` (the scenario reference from the pydantic schema, the API's names, the
module index) are written by a ``builder-inited`` hook, so every build — whatever runs
it — makes them before a page includes them; they are not committed."""

import os
from pathlib import Path

HERE = Path(__file__).parent
os.environ.setdefault("MEFX_DEMO_SIZE", "docs")
os.environ.setdefault("MPLBACKEND", "Agg")

import mefx  # noqa: E402  (MPI before dolfinx)
from mefx import scenario_reference  # noqa: E402

GENERATED = "_generated"


def _write(srcdir: Path, name: str, text: str) -> None:
    """Generated pages are rewritten only when they change (Sphinx rebuilds on mtime)."""
    target = Path(srcdir) / GENERATED / name
    target.parent.mkdir(exist_ok=True)
    if not target.exists() or target.read_text() != text:
        target.write_text(text)


def _public_api() -> str:
    """The names ``mefx`` exports, grouped as ``mefx._API`` groups them."""
    import inspect
    import re

    from pydantic import BaseModel

    source = (HERE.parent / "src" / "mefx" / "__init__.py").read_text()
    lines = []
    for title, body in re.findall(r"# ([a-z ,]+)\n((?:    .*\n)+?)(?=    #|})", source):
        heading = title.strip().capitalize()
        lines += [heading, "-" * len(heading), ""]
        for name in re.findall(r'"(\w+)": \(', body):
            obj = getattr(mefx, name)
            if inspect.isclass(obj):
                members = "" if issubclass(obj, BaseModel) else "   :members:\n"
                lines += [f".. autoclass:: mefx.{name}", "   :no-index:", members]
            else:
                lines += [f".. autofunction:: mefx.{name}", "   :no-index:", ""]
    return "\n".join(lines)


def _modules() -> str:
    """Every module of the package, one automodule each, in the order of the file tree."""
    import pkgutil

    lines = []
    for info in sorted(pkgutil.walk_packages(mefx.__path__, "mefx."), key=lambda m: m.name):
        if info.name.endswith("__main__"):
            continue
        # a package's members are its modules' (documented there); its page is its docstring
        members = [] if info.ispkg else ["   :members:"]
        lines += [f":mod:`{info.name}`", "~" * (len(info.name) + 7), "",
                  f".. automodule:: {info.name}", *members, ""]
    return "\n".join(lines)


def generate(app) -> None:
    """builder-inited: the generated pages, in the source folder's ``_generated/``."""
    for name, text in (("scenario-reference.rst", scenario_reference.rst()),
                       ("beat-reference.rst", scenario_reference.beat_rst()),
                       ("api-names.rst", _public_api()), ("modules.rst", _modules())):
        _write(app.srcdir, name, text)


project = "mefx"
author = "the mefx developers"
copyright = "2026, the mefx developers"
release = version = mefx.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.viewcode",
    "matplotlib.sphinxext.mathmpl",
    "sphinx_gallery.gen_gallery",
    "sphinx-mathjax-offline",       # MathJax from the site itself, not from a CDN
]
exclude_patterns = ["_build", "_generated/*.rst"]   # _generated is included, not a page
templates_path = []
html_theme = "alabaster"
html_title = f"mefx {release}"
html_static_path = []
html_theme_options = {"description": "Cardiac electromechanics with mechano-electric feedback",
                      "fixed_sidebar": True}

autodoc_member_order = "bysource"
autodoc_typehints = "description"
autoclass_content = "class"
autodoc_inherit_docstrings = False


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip())


def _formulas_as_literal(app, what, name, obj, options, lines):
    """mefx's docstrings are plain text: an indented block after a paragraph is a formula
    (or a table), to be shown as written, not parsed as a block quote."""
    out, prev, literal = [], None, None   # literal: the indentation of the text around one
    for i, line in enumerate(lines):
        if line.strip() and literal is not None and _indent(line) <= literal:
            literal = None
        if line.strip() and literal is None and i > 0 and not lines[i - 1].strip() \
                and prev is not None and _indent(line) > _indent(prev):
            if not prev.rstrip().endswith("::"):
                out += [" " * _indent(prev) + "::", ""]
            literal = _indent(prev)
        # prose never means an rST substitution: |x| is an absolute value
        out.append(line if literal is not None else line.replace("|", "\\|"))
        if line.strip():
            prev = line
    lines[:] = out


def setup(app):
    app.connect("builder-inited", generate)
    app.connect("autodoc-process-docstring", _formulas_as_literal)
suppress_warnings = ["config.cache"]

mathmpl_fontsize = 11.0

sphinx_gallery_conf = {
    "examples_dirs": str(HERE.parent / "demos"),
    "gallery_dirs": "demos",
    "filename_pattern": r"/demo_",
    "download_all_examples": False,
    "remove_config_comments": True,
    "matplotlib_animations": False,
    "within_subsection_order": "FileNameSortKey",
    "show_memory": False,
    "abort_on_example_error": True,
    # sg_execution_times.rst would be rewritten into docs/ on every build
    "write_computation_times": False,
}
