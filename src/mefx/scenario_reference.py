"""The scenario reference, generated from the schema in :mod:`mefx.scenario`.

Every field's description is the docstring written under it, so the reference cannot drift
from the code: ``undocumented()`` lists the fields that lack one (a test keeps it empty) and
``rst()`` renders every section, variant and field with its type and default.
"""

from __future__ import annotations

import inspect
import types
import typing
from dataclasses import dataclass

from pydantic import BaseModel
from pydantic_core import PydanticUndefined

from mefx import scenario as scn


@dataclass(frozen=True)
class Section:
    """One table of a scenario file: ``key`` as written in TOML (``mesh``, ``stimulus``),
    the model that validates it, whether it is an array of tables, and the variant's tag
    (``kind = "box"``) where the table has several."""

    key: str
    model: type[BaseModel]
    array: bool = False
    tag: tuple[str, str] | None = None

    @property
    def heading(self) -> str:
        table = f"[[{self.key}]]" if self.array else f"[{self.key}]"
        return f'{table} {self.tag[0]} = "{self.tag[1]}"' if self.tag else table


def _strip(ann):
    """The annotation without Annotated and None."""
    while True:
        if typing.get_origin(ann) is typing.Annotated:
            ann = typing.get_args(ann)[0]
        elif typing.get_origin(ann) in (typing.Union, types.UnionType) \
                and type(None) in typing.get_args(ann):
            args = [a for a in typing.get_args(ann) if a is not type(None)]
            ann = args[0] if len(args) == 1 else typing.Union[tuple(args)]
        else:
            return ann


def _models(ann) -> tuple[list[type[BaseModel]], bool]:
    """The models a field holds (several for a tagged union) and whether it is an array."""
    ann = _strip(ann)
    array = False
    if typing.get_origin(ann) is tuple and typing.get_args(ann)[-1:] == (Ellipsis,):
        ann, array = _strip(typing.get_args(ann)[0]), True
    if typing.get_origin(ann) in (typing.Union, types.UnionType):
        members = [_strip(a) for a in typing.get_args(ann)]
    else:
        members = [ann]
    models = [m for m in members if isinstance(m, type) and issubclass(m, BaseModel)]
    return models, array


def _tag(model: type[BaseModel]) -> tuple[str, str] | None:
    for name in ("kind", "region"):
        info = model.model_fields.get(name)
        if info is not None and typing.get_origin(info.annotation) is typing.Literal:
            values = typing.get_args(info.annotation)
            if len(values) == 1:
                return name, values[0]
    return None


def sections(model: type[BaseModel] = scn.Scenario, prefix: str = "") -> list[Section]:
    """Every table below ``model``, depth first, in the order the fields are declared."""
    out = []
    for name, info in model.model_fields.items():
        models, array = _models(info.annotation)
        key = f"{prefix}.{name}" if prefix else name
        for m in models:
            tag = _tag(m) if len(models) > 1 or _tag(m) else None
            out.append(Section(key, m, array, tag))
            out.extend(sections(m, key))
    return out


def undocumented(model: type[BaseModel] = scn.Scenario) -> list[str]:
    """``section.field`` for every field without a description."""
    missing = [f"(top level).{n}" for n, i in model.model_fields.items() if not i.description]
    for s in sections(model):
        missing += [f"{s.heading}.{n}" for n, i in s.model.model_fields.items() if not i.description]
    return missing


def type_name(ann) -> str:
    """A reader's name for a field's type: ``float > 0``, ``"a" | "b"``, ``[float, float]``."""
    optional = False
    while typing.get_origin(ann) is typing.Annotated:
        ann, *meta = typing.get_args(ann)
    if typing.get_origin(ann) in (typing.Union, types.UnionType):
        args = typing.get_args(ann)
        optional = type(None) in args
        parts = [type_name(a) for a in args if a is not type(None)]
        text = " | ".join(dict.fromkeys(parts))
        return f"{text} (optional)" if optional else text
    origin = typing.get_origin(ann)
    if origin is typing.Literal:
        return " | ".join(f'"{v}"' if isinstance(v, str) else str(v) for v in typing.get_args(ann))
    if origin is tuple:
        args = typing.get_args(ann)
        if args[-1:] == (Ellipsis,):
            return f"list of {type_name(args[0])}"
        return "[" + ", ".join(type_name(a) for a in args) + "]"
    if origin is dict:
        return f"table of {type_name(typing.get_args(ann)[1])}"
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return "table"
    return getattr(ann, "__name__", str(ann))


def _bounds(info) -> str:
    words = {"gt": ">", "ge": "≥", "lt": "<", "le": "≤"}
    out = []
    for m in info.metadata:
        for attr, sym in words.items():
            v = getattr(m, attr, None)
            if v is not None:
                out.append(f"{sym} {v}")
    return ", ".join(out)


def _default(info) -> str:
    if info.is_required():
        return "required"
    value = info.default_factory() if info.default is PydanticUndefined else info.default
    if isinstance(value, BaseModel):
        return "(its defaults)"
    if value is None:
        return "none"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, tuple):
        return "[" + ", ".join(map(str, value)) + "]"
    if isinstance(value, dict):
        return "{}" if not value else str(value)
    return repr(value)


def _rows(model: type[BaseModel]) -> list[tuple[str, str, str, str]]:
    rows = []
    for name, info in model.model_fields.items():
        kind = type_name(info.annotation)
        bounds = _bounds(info)
        rows.append((f"``{name}``", kind + (f" ({bounds})" if bounds else ""),
                     f"``{_default(info)}``" if _default(info) != "required" else "required",
                     " ".join((info.description or "").split())))   # one line per cell
    return rows


def _table(rows) -> list[str]:
    out = [".. list-table::", "   :header-rows: 1", "   :widths: 18 22 14 46", "",
           "   * - field", "     - type", "     - default", "     - meaning"]
    for row in rows:
        out.append(f"   * - {row[0]}")
        out.extend(f"     - {cell.replace('|', '\\|') if i == 0 else cell}"
                   for i, cell in enumerate(row[1:]))
    return out + [""]


def _summary(path) -> str:
    """The first sentence of a model file's leading comment."""
    lines = []
    for line in path.read_text().splitlines():
        if not line.startswith("#"):
            break
        lines.append(line.lstrip("#").strip())
    text = " ".join(lines)
    return text.split(". ")[0].rstrip(".") if text else ""


def builtin_models() -> list[str]:
    """The built-in cell models, one line each, from the files shipped in
    ``mefx/cells/models`` (so the list cannot drift from what ``[ionic] model`` accepts)."""
    from mefx.cells.ode import builtin_models as shipped

    lines = ["Built-in cell models: ``[ionic] model`` takes one of these names (the file's name "
             "without ``.ode``, underscores written as hyphens); any other value is the path of a "
             "gotranx ``.ode`` or CellML (``.cellml``, ``.xml``) file, relative to the scenario "
             "file.", ""]
    for name, path in shipped().items():
        summary = _summary(path)
        lines.append(f"- ``{name}``" + (f": {summary}" if summary else ""))
    return lines + [""]


def rst() -> str:
    """The whole reference as reStructuredText."""
    lines = ["Scenario reference", "==================", "",
             "A scenario is a TOML file; every field below has a default (the paper's value "
             "where the paper gives one), so a file states only what differs. Unknown fields, "
             "wrong types and values out of range are rejected with a message naming the "
             "field. This page is generated from the schema in :mod:`mefx.scenario`.", "",
             "Top level", "---------", ""]
    top = [(n, i) for n, i in scn.Scenario.model_fields.items() if not _models(i.annotation)[0]]
    lines += _table([r for r in _rows(scn.Scenario) if r[0].strip("`") in dict(top)])
    for s in sections():
        title = s.heading
        lines += [title, "-" * len(title), ""]
        doc = inspect.getdoc(s.model)
        if doc and s.model.__doc__ is not None and s.model.__doc__ is not BaseModel.__doc__:
            lines += [doc, ""]
        lines += _table(_rows(s.model))
        if s.model is scn.IonicConfig:
            lines += builtin_models()
    return "\n".join(lines)


def beat_rst() -> str:
    """The reference of beat scenario files (:mod:`mefx.beat.config`), as reStructuredText."""
    from mefx.beat import config

    model = config.BeatScenario
    lines = ["Beat scenario reference", "=======================", "",
             "A beat scenario is a TOML file with ``kind = \"beat\"`` at its top: one beating "
             "left ventricle (:class:`mefx.beat.BeatSetup`), or with ``[mesh] kind = "
             "\"biventricle\"`` both ventricles of one solid in the closed loop of ``[circulation] "
             "kind = \"regazzoni2020-biventricular\"`` "
             "(:class:`mefx.beat.biventricle.BiventricleSetup`). Every key below is optional; its "
             "default is BeatSetup's own, so an empty beat file is ``BeatSetup()``. Unknown "
             "keys, wrong types, values out of range and rules across sections (a duration "
             "that is not a whole number of mechanics steps, a cavity region that is not a "
             "facet region of the mesh, a circulation without a cavity) are refused with one "
             "line naming the key. ``scenarios/lv-beat.toml`` is what ``mefx reproduce "
             "lv-beat`` runs: the file as written is the full size, its ``[sizes.quick]`` and "
             "``[sizes.tiny]`` tables (keys of the tables below, e.g. ``mesh.h = 0.4``) are "
             "merged over it for ``--quick`` and the tests' size; ``scenarios/biv-beat.toml`` "
             "is ``mefx reproduce biv-beat``'s, laid out the same. A mesh and a circulation "
             "that do not go together (a biventricle with a windkessel, or the other way), a "
             "cavity compartment the circulation has not, a cavity region that is not one of "
             "the mesh's facet regions are refused the same way. From Python: "
             "``mefx.beat.config.load(path, overrides=[\"time.duration=200.0\"], "
             "size=\"quick\")`` (the size first, then the ``--set`` lines), then "
             "``.setup(feedback=None)`` for the BeatSetup. This page is generated from the "
             "schema in :mod:`mefx.beat.config`.", "", "Top level", "---------", ""]
    top = [n for n, i in model.model_fields.items() if not _models(i.annotation)[0]]
    lines += _table([r for r in _rows(model) if r[0].strip("`") in top])
    for s in sections(model):
        lines += [s.heading, "-" * len(s.heading), ""]
        doc = inspect.getdoc(s.model)
        if doc:
            lines += [doc, ""]
        lines += _table(_rows(s.model))
    return "\n".join(lines)
