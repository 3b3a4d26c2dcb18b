"""From a TOML file or a dict to a :class:`~mefx.scenario.Scenario`, and a pydantic error
as one line naming the field."""

from __future__ import annotations

import re
import tomllib
from importlib import resources
from pathlib import Path
from typing import Sequence

from pydantic import BaseModel, ValidationError

from mefx.errors import ScenarioError
from mefx.scenario import root
from mefx.scenario.mesh import _MESHES
from mefx.scenario.stimuli import _STIMULI


def _location(loc) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif (part in _STIMULI and out.startswith("stimulus") or part in _MESHES and out == "mesh"
              or part in _FIBRES and out.endswith(".fibres")):
            continue  # the union tag pydantic inserts; the user never wrote it
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)"


_FIBRES = ("rule", "file", "ellipsoid", "helix")


def _section_at(loc) -> type[BaseModel] | None:
    """The model class that holds the last element of a pydantic error location."""
    cls: type[BaseModel] | None = root.Scenario
    prev = None
    for part in loc[:-1]:
        after, prev = prev, part
        if isinstance(part, int):
            continue
        if after == "mesh" and part in _MESHES:
            cls = _MESHES[part]
            continue
        if part in _STIMULI:
            cls = _STIMULI[part]
            continue
        info = cls.model_fields.get(part) if cls else None
        ann = info.annotation if info else None
        cls = ann if isinstance(ann, type) and issubclass(ann, BaseModel) else None
    return cls


def _message(err) -> str:
    kind, where = err["type"], _location(err["loc"])
    if kind == "extra_forbidden":
        cls = _section_at(err["loc"])
        allowed = f"; allowed: {', '.join(cls.model_fields)}" if cls else ""
        return f"{where}: unknown field{allowed}"
    msg = err["msg"].removeprefix("Value error, ")
    if kind == "union_tag_invalid":
        msg = ("kind must be one of " + ", ".join(f"'{k}'" for k in _MESHES) if where == "mesh" else
               "region must be one of " + ", ".join(f"'{k}'" for k in _STIMULI))
    if "input" in err and kind not in ("missing",) and not isinstance(err["input"], dict):
        msg += f" (got {err['input']!r})"
    if where == "(top level)" and re.match(r"[\w.\[\]]+: ", msg):
        return msg                    # a rule across sections names its own field
    return f"{where}: {msg}"


def from_dict(data: dict, source: str = "scenario") -> root.Scenario:
    try:
        return root.Scenario.model_validate(data)
    except ValidationError as e:
        raise ScenarioError("\n".join(f"{source}: {_message(err)}" for err in e.errors())) from None


def load(path: str | Path, overrides: Sequence[str] = ()) -> root.Scenario:
    """The scenario of a TOML file, with ``overrides`` (``section.key=value`` lines, see
    :mod:`mefx.overrides`) applied to it before it is validated. A beat file (``kind =
    "beat"``, :mod:`mefx.beat.config`) gives a :class:`mefx.beat.problem.BeatProblem`,
    which the runner runs as it runs a scenario; an elastodynamics file (``kind =
    "elastodynamics"``, :mod:`mefx.elastodynamics.config`) an
    :class:`mefx.elastodynamics.problem.ElastodynamicsProblem`, which runs itself."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise ScenarioError(f"{path}: cannot read ({e.strerror})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{path}: invalid TOML: {e}") from None
    from mefx.beat.config import is_beat_scenario
    from mefx.elastodynamics.config import is_elastodynamics_scenario

    if is_elastodynamics_scenario(data):        # mechanics only: its own run (no EP)
        from mefx.elastodynamics.problem import from_dict as elastodynamics

        return elastodynamics(data, str(path), overrides)

    if is_beat_scenario(data):                  # a beat: the ventricle's coupling runs it
        from mefx.beat import config
        from mefx.beat.problem import BeatProblem

        return BeatProblem(config.load(path, overrides), str(path))
    if overrides:
        from mefx.overrides import apply_overrides

        data = apply_overrides(data, overrides)
    for section, key in (("ionic", "model"), ("mesh", "path")):
        value = data.get(section, {}).get(key) if isinstance(data.get(section), dict) else None
        if isinstance(value, str) and (path.parent / value).is_file():
            data[section][key] = str((path.parent / value).resolve())
    fibres = data.get("tissue", {}).get("fibres") if isinstance(data.get("tissue"), dict) else None
    if isinstance(fibres, dict) and isinstance(fibres.get("path"), str) \
            and (path.parent / fibres["path"]).is_file():
        fibres["path"] = str((path.parent / fibres["path"]).resolve())
    return from_dict(data, str(path))


def builtin(name: str = "demo") -> root.Scenario:
    """A scenario shipped with mefx (``mefx demo`` runs ``demo``)."""
    text = resources.files("mefx").joinpath("scenarios", f"{name}.toml").read_text()
    return from_dict(tomllib.loads(text), f"<built-in {name}>")


def builtin_text(name: str = "demo") -> str:
    return resources.files("mefx").joinpath("scenarios", f"{name}.toml").read_text()
