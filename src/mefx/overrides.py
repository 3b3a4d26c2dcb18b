"""Changes to a scenario given as ``section.key=value`` lines (what a ``--set`` option of the
command line would pass), applied to the parsed TOML before it is validated, so a changed
value is checked exactly as if it had been written in the file.

A key is a dotted path of TOML keys; ``name[k]`` picks the k-th table of an array of
tables (``stimulus[0].radius=0.2``, ``mechanics.bcs[1].value=2.0``). The value is a TOML
value (``0.5``, ``"lv-ellipsoid"``, ``[1.24, 1.24, 0.62]``, ``{ kind = "rise", tau = 20.0 }``,
``true``); a bare word that is not one is taken as a string (``mesh.kind=box``). A missing
table on the way is created (``output.checkpoint_interval=1.0`` without an ``[output]``);
a missing table of an array is an error.
"""

from __future__ import annotations

import copy
import re
import tomllib
from typing import Iterable

from mefx.scenario import ScenarioError

_PART = re.compile(r"^([A-Za-z_][A-Za-z0-9_-]*)((?:\[\d+\])*)$")


def parse(assignment: str) -> tuple[tuple[str | int, ...], object]:
    """``"a.b[0].c=value"`` → (("a", "b", 0, "c"), value). Raises ScenarioError."""
    key, sep, text = assignment.partition("=")
    key, text = key.strip(), text.strip()
    if not sep or not key:
        raise ScenarioError(f"--set {assignment}: give section.key=value")
    path: list[str | int] = []
    for part in key.split("."):
        m = _PART.match(part.strip())
        if m is None:
            raise ScenarioError(f"--set {assignment}: {part.strip()!r} is not a key "
                                "(letters, digits, _ and -, then optional [index])")
        path.append(m.group(1))
        path += [int(i) for i in re.findall(r"\[(\d+)\]", m.group(2))]
    if not text:
        raise ScenarioError(f"--set {assignment}: no value after '='")
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        if not re.fullmatch(r"[A-Za-z0-9_.+-]+", text):
            raise ScenarioError(f"--set {assignment}: {text!r} is not a TOML value "
                                "(quote a string)") from None
        value = text
    return tuple(path), value


def _where(path) -> str:
    return "".join(f"[{p}]" if isinstance(p, int) else ("." if i else "") + p
                   for i, p in enumerate(path))


def apply_overrides(data: dict, assignments: Iterable[str]) -> dict:
    """A copy of the parsed scenario ``data`` with each ``key=value`` of ``assignments`` set,
    in order (a later one wins). Validate the result with :func:`mefx.scenario.from_dict`."""
    out = copy.deepcopy(data)
    for assignment in assignments:
        path, value = parse(assignment)
        node = out
        for k, (part, nxt) in enumerate(zip(path, path[1:])):
            here = _where(path[: k + 1])
            if isinstance(part, int):
                if not isinstance(node, list) or part >= len(node):
                    n = len(node) if isinstance(node, list) else 0
                    raise ScenarioError(f"--set {assignment}: {_where(path[:k])} has {n} "
                                        f"table(s), no [{part}]")
                child = node[part]
            else:
                if not isinstance(node, dict):
                    raise ScenarioError(f"--set {assignment}: {_where(path[:k])} is not a table")
                child = node.get(part)
                if child is None:
                    if isinstance(nxt, int):
                        raise ScenarioError(f"--set {assignment}: the scenario has no {here}")
                    child = node[part] = {}
            if isinstance(nxt, str) and not isinstance(child, dict):
                raise ScenarioError(f"--set {assignment}: {here} is a value, not a table")
            node = child
        last = path[-1]
        if isinstance(last, int):
            if not isinstance(node, list) or last >= len(node):
                raise ScenarioError(f"--set {assignment}: {_where(path[:-1])} has no [{last}]")
        elif not isinstance(node, dict):
            raise ScenarioError(f"--set {assignment}: {_where(path[:-1])} is not a table")
        node[last] = value
    return out
