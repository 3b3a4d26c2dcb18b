#!/usr/bin/env python
"""Convert the cardiac elastodynamics benchmark's published curves (Aróstica, Nolte et al.,
CMAME 435 (2025) 117485; the pickles of github.com/Reidmen/cardiac_benchmark_toolkit,
results/data/, MIT licence) into the plain CSV files under ``reference/``: one folder per
case, one file per code, SI units (m, m³, s).

The pickles are read with an unpickler that builds only numpy arrays and plain containers
(nothing else is imported or called). Columns: ``time_s``, ``p{0,1,2}_u{x,y,z}_m`` and
``volume_m3`` where the pickle has a volume series; the pickles' ``magnitude`` series (the
norm of the three components) and ``stress`` entries (unlabelled, on each code's own time
grid, present for four biventricle codes only) are left out; README.md says why.

    .venv/bin/python benchmarks/elastodynamics/vendor_reference.py GIT_DIR [--commit e8d4755]
"""

from __future__ import annotations

import argparse
import io
import pickle
import subprocess
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
OUT = HERE / "reference"

# the codes of each case as results/figures.py plots them (pickle name -> vendored name);
# the monoventricle's plain "simvascular" pickle equals "simvascular_p2" (checked below)
MONO = ["carpentry", "ambit", "4c", "simula", "chimera", "cheart", "lifex",
        "simvascular_p1p1", "simvascular_p2", "comsol"]
BIV = ["carpentry", "ambit", "4c", "simula", "chimera", "cheart", "lifex", "simvascular",
       "comsol"]
BIV_P1 = ["simula_p1", "chimera_p1", "cheart_p1", "lifex_p1", "comsol_p1"]


def _mono(step: str, code: str) -> str:
    # the toolkit spells 4C with a capital in steps 0A and 0B
    name = "4C" if code == "4c" and step in ("0A", "0B") else code
    return f"results/data/monoventricular_nonblinded_step_{step}_group_{name}.pickle"


CASES = {
    "monoventricle_0A": [(c, _mono("0A", c)) for c in MONO],
    "monoventricle_0B": [(c, _mono("0B", c)) for c in MONO],
    "monoventricle_1": [(c, _mono("1", c)) for c in MONO],
    "biventricle_coarse": [(c, f"results/data/biventricular_coarse_group_{c}.pkl") for c in BIV],
    "biventricle_coarse_p1": [(c, f"results/data/biventricular_coarse_group_{c}.pkl")
                              for c in BIV_P1],
}

_ALLOWED = {("numpy.core.multiarray", "_reconstruct"), ("numpy._core.multiarray", "_reconstruct"),
            ("numpy", "ndarray"), ("numpy", "dtype"), ("numpy.core.multiarray", "scalar"),
            ("numpy._core.multiarray", "scalar")}


class _ArraysOnly(pickle.Unpickler):
    def find_class(self, module, name):
        if (module, name) not in _ALLOWED:
            raise pickle.UnpicklingError(f"refusing to load {module}.{name}")
        return super().find_class(module.replace("numpy.core.", "numpy._core."), name)


def read_pickle(git_dir: Path, commit: str, path: str) -> dict:
    raw = subprocess.run(["git", "-C", str(git_dir), "show", f"{commit}:{path}"],
                         check=True, capture_output=True).stdout
    return _ArraysOnly(io.BytesIO(raw)).load()


def columns(data: dict) -> dict[str, np.ndarray]:
    time = np.asarray(data["time"], float)
    cols = {"time_s": time}
    for point in ("p0", "p1", "p2"):
        if point not in data["displacement"]:
            continue
        for comp in ("ux", "uy", "uz"):
            cols[f"{point}_{comp}_m"] = np.asarray(data["displacement"][point][comp], float)
    if data.get("volume") is not None:
        cols["volume_m3"] = np.asarray(data["volume"], float)
    for name, col in cols.items():
        if col.shape != time.shape:
            raise ValueError(f"{name}: {col.shape} samples against {time.shape} times")
    return cols


def write_csv(path: Path, cols: dict[str, np.ndarray]) -> None:
    table = np.column_stack(list(cols.values()))
    with path.open("w") as fh:
        fh.write(",".join(cols) + "\n")
        for row in table:
            fh.write(",".join(f"{v:.7g}" for v in row) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("git_dir", type=Path, help="a clone (bare or not) of cardiac_benchmark_toolkit")
    ap.add_argument("--commit", default="e8d4755")
    args = ap.parse_args()

    for step in ("0A", "0B", "1"):        # the duplicate left out is a duplicate
        plain = read_pickle(args.git_dir, args.commit, _mono(step, "simvascular"))
        p2 = read_pickle(args.git_dir, args.commit, _mono(step, "simvascular_p2"))
        a, b = columns(plain), columns(p2)
        assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a), step

    for case, entries in CASES.items():
        folder = OUT / case
        folder.mkdir(parents=True, exist_ok=True)
        for code, path in entries:
            data = read_pickle(args.git_dir, args.commit, path)
            cols = columns(data)
            write_csv(folder / f"{code}.csv", cols)
            print(f"{case}/{code}.csv: {len(cols['time_s'])} samples, {', '.join(cols)}")


if __name__ == "__main__":
    main()
