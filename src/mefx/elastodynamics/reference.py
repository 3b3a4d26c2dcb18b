"""The cardiac elastodynamics benchmark's published curves (Aróstica, Nolte et al., CMAME 435
(2025) 117485), as vendored under ``benchmarks/elastodynamics/reference/`` (MIT licence; its
README says where they come from): one folder per case, one CSV per code, SI units.

Columns: ``time_s`` (s), ``p{0,1,2}_u{x,y,z}_m`` (the displacement of the points p0, p1
and, for the biventricle, p2, in m) and, where the code reported it, ``volume_m3`` (the
cavity volume, m³).

    from mefx.elastodynamics import reference
    curves = reference.load("monoventricle_1")              # {code: {column: array}}
    c = reference.consensus("monoventricle_1", "p0_ux_m")   # median and spread per time

:func:`consensus` puts every code that has the column on the benchmark's 101 sample times
(0, 0.01, …, 1 s: some codes' first and last samples are at 1 ms and 999 ms, and one
biventricle code's every 20 ms, so each is interpolated linearly onto them, held
constant past its ends) and takes the median, least and greatest value per time.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[3] / "benchmarks" / "elastodynamics" / "reference"
"""Where the vendored CSVs lie (in the repository, beside the benchmark's scripts)."""

CASES = ("monoventricle_0A", "monoventricle_0B", "monoventricle_1", "biventricle_coarse",
         "biventricle_coarse_p1")
"""Step 0 case A (active stress only, no cavity pressure), case B (cavity pressure only),
step 1 (both) of the monoventricle, and the coarse biventricle (each code at its second
order, and the five that also ran at first order)."""

LABELS = {"carpentry": "CARPentry", "ambit": "Ambit", "4c": "4C", "simula": "Simula",
          "chimera": "CHimeRA", "cheart": "CHeart", "lifex": "lifex",
          "simvascular_p1p1": "SimVascular P1", "simvascular_p2": "SimVascular P2",
          "simvascular": "SimVascular P1", "comsol": "COMSOL",
          "simula_p1": "Simula P1", "chimera_p1": "CHimeRA P1", "cheart_p1": "CHeart P1",
          "lifex_p1": "lifex P1", "comsol_p1": "COMSOL P1"}
"""The codes' names as the paper's figures print them (the biventricle's ``simvascular``
is its first-order run, as the toolkit's figure script labels it)."""

SAMPLE_TIMES = np.linspace(0.0, 1.0, 101)
"""The benchmark's output times (s)."""


def _folder(case: str) -> Path:
    if case not in CASES:
        raise ValueError(f"reference case must be one of {', '.join(CASES)} (got {case!r})")
    if not (ROOT / case).is_dir():
        raise FileNotFoundError(f"no reference curves at {ROOT / case}: they lie in the "
                                "repository's benchmarks/elastodynamics/reference")
    return ROOT / case


def codes(case: str) -> list[str]:
    """The codes with curves for ``case``, sorted."""
    return sorted(p.stem for p in _folder(case).glob("*.csv"))


def load(case: str) -> dict[str, dict[str, np.ndarray]]:
    """Every code's curves for ``case``: {code: {column: array}} (SI units)."""
    out = {}
    for code in codes(case):
        path = _folder(case) / f"{code}.csv"
        with path.open() as fh:
            header = fh.readline().strip().split(",")
        table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        if table.shape[1] != len(header):
            raise ValueError(f"{path.name}: {table.shape[1]} values a row against "
                             f"{len(header)} columns")
        out[code] = {name: table[:, i] for i, name in enumerate(header)}
    return out


@dataclass(frozen=True)
class Consensus:
    """One column's spread across codes at the sample times: ``time_s`` (s), and per
    time the ``median``, the least (``low``) and greatest (``high``) value, in the
    column's unit; ``codes`` those that have the column."""

    time_s: np.ndarray
    median: np.ndarray
    low: np.ndarray
    high: np.ndarray
    codes: tuple[str, ...]

    @property
    def half_range(self) -> np.ndarray:
        """(high − low)/2 per time: the ± the codes fall within about their middle."""
        return 0.5 * (self.high - self.low)


def on_sample_times(curve: dict[str, np.ndarray], column: str,
                    times: np.ndarray = SAMPLE_TIMES) -> np.ndarray:
    """One code's ``column`` interpolated linearly onto ``times`` (held past its ends)."""
    return np.interp(times, curve["time_s"], curve[column])


def consensus(case: str, column: str, exclude: tuple[str, ...] = ()) -> Consensus:
    """The median and spread of ``column`` across the codes of ``case`` that have it
    (less those in ``exclude``), at :data:`SAMPLE_TIMES`."""
    curves = load(case)
    have = [c for c in sorted(curves) if column in curves[c] and c not in exclude]
    if not have:
        raise ValueError(f"no code of {case} has the column {column!r}")
    table = np.array([on_sample_times(curves[c], column) for c in have])
    return Consensus(SAMPLE_TIMES.copy(), np.median(table, axis=0), table.min(axis=0),
                     table.max(axis=0), tuple(have))
