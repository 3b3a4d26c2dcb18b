#!/usr/bin/env python
"""Run a case of the cardiac elastodynamics benchmark (scenarios/elastodynamics/) and put
mefx's curves beside the nine codes' published ones (reference/).

Writes, into ``--out`` (default ``out/elastodynamics/case-<case>-h<h mm>``): the run's
``points.csv`` and ``summary.json`` (as ``mefx run`` writes them), ``figure.png`` (the
displacement components of p0 and p1 in mm and the cavity volume in mL: every code one
thin colour, the codes' median dashed, mefx thick black) and ``comparison.json``: per
series the extremum mefx reaches (value, time) beside each code's own extremum and the
codes' range of them, and mefx's deviation from the codes' median over the 101 sample
times (largest, RMS). It reports; it tunes nothing.

    .venv/bin/python benchmarks/elastodynamics/run_cases.py --case 1 --h 0.005
    .venv/bin/python benchmarks/elastodynamics/run_cases.py --case 0A --h 0.01 --set time.dt=2e-3
    .venv/bin/python benchmarks/elastodynamics/run_cases.py --case 1 --plot-only --out DIR

``--h`` sets ``mesh.h`` (m; the benchmark's reference size is 5 mm); ``--set`` any other
key of the file. ``--plot-only`` redraws from an existing folder's points.csv.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
FILES = {"0A": "case-0a.toml", "0B": "case-0b.toml", "1": "case-1.toml"}
REFERENCE = {"0A": "monoventricle_0A", "0B": "monoventricle_0B", "1": "monoventricle_1"}
#: the series the comparison reads: each displacement at its peak, the side the codes'
#: median reaches furthest from 0 (None); the volume's least and greatest
SERIES = (("p0_ux_m", None), ("p0_uy_m", None), ("p0_uz_m", None), ("p1_ux_m", None),
          ("p1_uy_m", None), ("p1_uz_m", None), ("volume_m3", "min"), ("volume_m3", "max"))


def read_points(folder: Path) -> dict[str, np.ndarray]:
    """points.csv as columns, with ``volume_m3`` (the reference's unit) from volume_ml."""
    with open(folder / "points.csv") as f:
        header = f.readline().strip().split(",")
    table = np.loadtxt(folder / "points.csv", delimiter=",", skiprows=1, ndmin=2)
    cols = {name: table[:, i] for i, name in enumerate(header)}
    if "volume_ml" in cols:
        cols["volume_m3"] = 1e-6 * cols["volume_ml"]
    return cols


def _extremum(t, y, kind):
    i = int(np.argmin(y) if kind == "min" else np.argmax(y))
    return float(y[i]), float(t[i])


def compare(case: str, mine: dict[str, np.ndarray]) -> dict:
    """Per series: mefx's extremum and time, each code's, the codes' range, and the
    deviation from the codes' median at the sample times mefx has."""
    from mefx.elastodynamics import reference

    ref = REFERENCE[case]
    curves = reference.load(ref)
    out = {}
    for column, kind in SERIES:
        if column not in mine:
            continue
        have = {c: v for c, v in sorted(curves.items()) if column in v}
        if not have:
            continue
        cons = reference.consensus(ref, column)
        if kind is None:
            kind = "min" if -cons.median.min() > cons.median.max() else "max"
        value, at = _extremum(mine["time_s"], mine[column], kind)
        codes = {c: _extremum(v["time_s"], v[column], kind) for c, v in have.items()}
        values = [v for v, _ in codes.values()]
        median = np.interp(mine["time_s"], cons.time_s, cons.median)
        dev = mine[column] - median
        out[f"{column} {kind}"] = {
            "column": column, "extremum": kind, "mefx": value, "mefx_t_s": at,
            "codes": {c: {"value": v, "t_s": t} for c, (v, t) in codes.items()},
            "codes_range": [min(values), max(values)], "codes_median": float(np.median(values)),
            "inside_codes_range": min(values) <= value <= max(values),
            "largest_deviation_from_median": float(np.abs(dev).max()),
            "rms_deviation_from_median": float(np.sqrt(np.mean(dev ** 2))),
            "samples": int(len(dev))}
    return out


def figure(case: str, mine: dict[str, np.ndarray], path: Path, label: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mefx.elastodynamics import reference

    ref = REFERENCE[case]
    curves = reference.load(ref)
    colours = plt.get_cmap("tab10").colors
    fig, axs = plt.subplots(3, 3, sharex=True, figsize=(10, 7), constrained_layout=True)
    for col, point in enumerate(("p0", "p1")):
        axs[0, col].set_title(f"particle {point}", fontsize=10)
        for row, comp in enumerate("xyz"):
            ax, column = axs[row, col], f"{point}_u{comp}_m"
            for k, (code, cols) in enumerate(sorted(curves.items())):
                ax.plot(cols["time_s"], 1e3 * cols[column], lw=0.8, color=colours[k % 10],
                        label=reference.LABELS[code])
            c = reference.consensus(ref, column)
            ax.plot(c.time_s, 1e3 * c.median, "k--", lw=0.8, label="median")
            ax.plot(mine["time_s"], 1e3 * mine[column], "k", lw=2.2, label=label)
            ax.set_ylabel(f"$u_{comp}$ (mm)")
    ax = axs[0, 2]
    ax.set_title("cavity volume", fontsize=10)
    for k, (code, cols) in enumerate(sorted(curves.items())):
        if "volume_m3" in cols:
            ax.plot(cols["time_s"], 1e6 * cols["volume_m3"], lw=0.8, color=colours[k % 10])
    c = reference.consensus(ref, "volume_m3")
    ax.plot(c.time_s, 1e6 * c.median, "k--", lw=0.8)
    if "volume_m3" in mine:
        ax.plot(mine["time_s"], 1e6 * mine["volume_m3"], "k", lw=2.2)
    ax.set_ylabel("V (mL)")
    handles, labels = axs[0, 0].get_legend_handles_labels()
    axs[1, 2].axis("off")
    axs[2, 2].axis("off")
    axs[1, 2].legend(handles, labels, loc="upper left", fontsize=8, frameon=False)
    for a in axs[-1]:
        a.set_xlabel("t (s)")
    fig.suptitle(f"Monoventricle, case {case}: mefx ({label}) beside the benchmark's codes",
                 fontsize=11)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--case", choices=FILES, default="1")
    ap.add_argument("--h", type=float, default=0.005, help="mesh.h, m (benchmark: 0.005)")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--plot-only", action="store_true")
    args = ap.parse_args(argv)
    out = args.out or ROOT / "out" / "elastodynamics" / f"case-{args.case}-h{1e3 * args.h:g}mm"
    sets = [f"mesh.h={args.h!r}", *args.sets]
    if not args.plot_only:
        from mefx import scenario as scn

        problem = scn.load(ROOT / "scenarios" / "elastodynamics" / FILES[args.case], sets)
        t0 = time.perf_counter()
        result = problem.run(out, show_progress=True, force=True, overrides=sets)
        print(f"case {args.case}: {result['steps']} steps in {time.perf_counter() - t0:.0f} s "
              f"({result['dofs']} dofs, {result['newton']['per_step']:.2f} Newton iterations "
              f"a step, {result['newton']['jacobians']} Jacobians)")
        if "stopped" in result:
            print(f"stopped: {result['stopped']['message']}")
    summary = json.loads((out / "summary.json").read_text())
    mine = read_points(out)
    ed, order = summary["elastodynamics"], summary["scenario"]["mesh"]["order"]
    label = (f"h {1e3 * ed['h_m']:g} mm {'curved' if order == 2 else 'straight'}, "
             f"dt {1e3 * ed['dt_s']:g} ms")
    table = compare(args.case, mine)
    (out / "comparison.json").write_text(json.dumps(
        {"case": args.case, "label": label, "wall_s": summary["wall_s"],
         "setup_s": summary.get("setup_s"), "dofs": summary["dofs"], "ranks": summary["ranks"],
         "newton": summary["newton"], "split_s": summary.get("split_s"),
         "series": table}, indent=2))
    figure(args.case, mine, out / "figure.png", label)
    for key, row in table.items():
        column = row["column"]
        unit, scale = ("mL", 1e6) if column == "volume_m3" else ("mm", 1e3)
        lo, hi = row["codes_range"]
        print(f"{column:10s} {row['extremum']} mefx {scale * row['mefx']:8.2f} {unit} at "
              f"{row['mefx_t_s']:.2f} s; codes {scale * lo:8.2f} .. {scale * hi:8.2f} "
              f"(median {scale * row['codes_median']:.2f}); largest |mefx - median| "
              f"{scale * row['largest_deviation_from_median']:.2f} {unit}")
    print(f"wrote {out}/points.csv, summary.json, comparison.json, figure.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
