"""File sizes as a person reads them (the command line's lines, the report): ``512 B``,
``89 kB``, ``3.2 MB``, ``1.4 GB``, in powers of 1000; summary.json keeps the bytes."""

from __future__ import annotations

from pathlib import Path


def size_text(n_bytes: int | float) -> str:
    """``n_bytes`` in B under 1 kB, whole kB under 100 kB, else MB (one decimal) under
    1 GB, else GB."""
    n = float(n_bytes)
    if n < 1e3:
        return f"{n:.0f} B"
    if n < 1e5:
        return f"{n / 1e3:.0f} kB"
    if n < 1e9:
        return f"{n / 1e6:.1f} MB"
    return f"{n / 1e9:.1f} GB"


def tree_bytes(path: Path) -> int:
    """The bytes of a file, or of every file under a folder (0 for what is not there, or
    vanishes while counted: a run writing beside the count renames its files)."""
    path = Path(path)
    files = path.rglob("*") if path.is_dir() else [path]
    total = 0
    for f in files:
        try:
            if f.is_file():
                total += f.stat().st_size
        except OSError:
            pass
    return total
