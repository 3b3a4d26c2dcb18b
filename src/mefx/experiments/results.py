"""The record an experiment leaves: ``DIR/NAME/results.json``, every measured number with
the paper's value beside it, the claims tested, the options used and the figures.

A *row* compares one number with a :class:`~mefx.paper.Reported` value (or with none:
a number the paper does not give); a *claim* records a qualitative statement of the
paper, the test applied and whether it held.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

from mefx.io import atomic
from mefx.paper import Claim, Reported


def verdict(match: bool | None) -> str:
    return {True: "match", False: "mismatch", None: "n/a"}[match]


def row(what: str, ours: float | None, reported: Reported | None = None, case: str = "",
        unit: str | None = None, note: str = "") -> dict:
    """``ours`` None: not measured (no propagation, no window): never a match."""
    if ours is not None and isinstance(ours, float) and math.isnan(ours):
        ours = None
    match = reported.matches(ours) if reported is not None else None
    if reported is not None and ours is None:
        match = False
    return {"what": what, "case": case, "ours": ours,
            "paper": reported.text() if reported is not None else None,
            "unit": unit or (reported.unit if reported is not None else ""),
            "tolerance": reported.tolerance_text() if reported is not None else None,
            "match": match, "verdict": verdict(match) if reported is not None else "—",
            "source": reported.source if reported is not None else None, "note": note}


def claim(c: Claim, holds: bool | None, test: str, detail: str = "") -> dict:
    return {"key": c.key, "claim": c.text, "source": c.source, "test": test,
            "holds": holds, "verdict": {True: "holds", False: "does not hold",
                                        None: "not testable"}[holds], "detail": detail}


def copy_figure(src: Path, folder: Path, name: str) -> str | None:
    """Copy a case's figure next to results.json; returns its name, None if absent."""
    src = Path(src)
    if not src.exists():
        return None
    shutil.copyfile(src, Path(folder) / name)
    return name


def write(folder: Path, results: dict) -> Path:
    return atomic.write_json(Path(folder) / "results.json", results, indent=1, default=_default)


def _default(obj):
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def read(folder: Path) -> dict | None:
    path = Path(folder) / "results.json"
    return json.loads(path.read_text()) if path.exists() else None
