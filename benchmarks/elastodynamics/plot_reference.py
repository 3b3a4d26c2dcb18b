#!/usr/bin/env python
"""Draw the cardiac elastodynamics benchmark's published curves (the vendored
``reference/``) per case, every code one colour, the median across codes dashed black,
and the benchmark's prescribed active stress and pressures, into docs/figures/:

- ``elastodynamics-<case>.png``: the displacement components of p0 and p1 (and p2 for the
  biventricle) in mm, the cavity volume in mL for the monoventricle;
- ``elastodynamics-laws.png``: τ(t) and the cavities' p(t) (kPa) of mefx.elastodynamics.laws.

    .venv/bin/python benchmarks/elastodynamics/plot_reference.py [--out docs/figures]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mefx.elastodynamics import laws, reference  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
CASES = {"monoventricle_0A": "Monoventricle, step 0 case A (active stress only)",
         "monoventricle_0B": "Monoventricle, step 0 case B (pressure only)",
         "monoventricle_1": "Monoventricle, step 1 (active stress and pressure)",
         "biventricle_coarse": "Biventricle, coarse mesh"}
COLOURS = plt.get_cmap("tab10").colors


def plot_case(case: str, out: Path) -> Path:
    curves = reference.load(case)
    biv = case.startswith("biventricle")
    points = ("p0", "p1", "p2") if biv else ("p0", "p1")
    fig, axs = plt.subplots(3, 3, sharex=True, figsize=(10, 7), constrained_layout=True)
    for col, point in enumerate(points):
        axs[0, col].set_title(f"particle {point}", fontsize=10)
        for row, comp in enumerate("xyz"):
            ax, column = axs[row, col], f"{point}_u{comp}_m"
            for k, (code, cols) in enumerate(sorted(curves.items())):
                ax.plot(cols["time_s"], 1e3 * cols[column], lw=1, color=COLOURS[k % 10],
                        label=reference.LABELS[code])
            c = reference.consensus(case, column)
            ax.plot(c.time_s, 1e3 * c.median, "k--", lw=1, label="median")
            ax.set_ylabel(f"$u_{comp}$ (mm)")
    if not biv:
        ax = axs[0, 2]
        ax.set_title("cavity volume", fontsize=10)
        for k, (code, cols) in enumerate(sorted(curves.items())):
            if "volume_m3" in cols:
                ax.plot(cols["time_s"], 1e6 * cols["volume_m3"], lw=1, color=COLOURS[k % 10])
        c = reference.consensus(case, "volume_m3")
        ax.plot(c.time_s, 1e6 * c.median, "k--", lw=1)
        ax.set_ylabel("V (mL)")
        handles, labels = axs[0, 0].get_legend_handles_labels()
        axs[1, 2].axis("off")
        axs[2, 2].axis("off")
        axs[1, 2].legend(handles, labels, loc="upper left", fontsize=8, frameon=False)
    else:
        axs[2, 2].legend(loc="best", fontsize=7, frameon=False)
    for ax in axs[-1]:
        ax.set_xlabel("t (s)")
    fig.suptitle(CASES[case], fontsize=11)
    path = out / f"elastodynamics-{case}.png"
    fig.savefig(path, dpi=70)
    plt.close(fig)
    return path


def plot_laws(out: Path) -> Path:
    t = np.linspace(0.0, 1.0, 1001)
    fig, axs = plt.subplots(1, 2, figsize=(9, 3), constrained_layout=True)
    axs[0].plot(t, 1e-3 * laws.BestelActiveStress().integrate(t), "k")
    axs[0].set_title("active stress τ (Bestel)", fontsize=10)
    for law, label in ((laws.BestelPressure.monoventricle(), "monoventricle"),
                       (laws.BestelPressure.biventricle_lv(), "biventricle LV"),
                       (laws.BestelPressure.biventricle_rv(), "biventricle RV")):
        axs[1].plot(t, 1e-3 * law.integrate(t), label=label)
    axs[1].set_title("cavity pressure p", fontsize=10)
    axs[1].legend(fontsize=8, frameon=False)
    for ax in axs:
        ax.set_xlabel("t (s)")
        ax.set_ylabel("kPa")
    path = out / "elastodynamics-laws.png"
    fig.savefig(path, dpi=70)
    plt.close(fig)
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "figures")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for case in CASES:
        print(plot_case(case, args.out))
    print(plot_laws(args.out))


if __name__ == "__main__":
    main()
