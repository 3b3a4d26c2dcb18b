#!/usr/bin/env python
"""One beat of the left ventricle (the ``lv-beat`` experiment's setup: TP06, Land 2017,
Holzapfel–Ogden, the base fixed, the Windkessel, the wall excited apex to base): where the
time goes — EP, contraction model, solid, circulation, feedback (``split_s`` of the run),
the rest (the maps, records, progress) — and ms per EP step, per mechanics step and per
solid solve.

Medians over ``--repeats`` (each a fresh Beat: the mesh, forms and kernels are built
anew; their cost is ``setup_s``, outside the split). The default is small (h = 0.4 cm,
20 ms: 400 EP steps, 4 mechanics steps of filling and isovolumic contraction).

    .venv/bin/python benchmarks/lv_beat.py [--h 0.4] [--duration 20] [--feedback none]
        [--mech-every 100] [--stimulus-ms 2] [--repeats 1] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics

import mefx  # noqa: F401
from mpi4py import MPI

from mefx.beat import FEEDBACKS, Beat
from mefx.experiments.lv_beat import setup_for
from mefx.telemetry import machine

PARTS = ("ep", "contraction", "solid", "circulation", "feedback")


def one_beat(params: dict) -> dict:
    with Beat(setup_for(params), MPI.COMM_WORLD) as beat:
        out = beat.run()
    split = dict(out["split_s"])
    # the loop's "ep" interval holds the Land step of each EP step too: take it out
    split["ep"] -= split["contraction"]
    split["other"] = out["wall_s"] - sum(split[k] for k in PARTS)
    n_ep, n_mech = max(out["ep_steps"], 1), max(out["mechanics_steps"], 1)
    return {"wall_s": out["wall_s"], "setup_s": out["setup_s"], "split_s": split,
            "ms_per_ep_step": out["ms_per_ep_step"],
            "ep_ms_per_ep_step": 1e3 * split["ep"] / n_ep,
            "contraction_ms_per_ep_step": 1e3 * split["contraction"] / n_ep,
            "s_per_mechanics_step": out["wall_s"] / n_mech,
            "s_per_solid_solve": split["solid"] / max(out["solid_solves"], 1),
            "ep_steps": out["ep_steps"], "mechanics_steps": out["mechanics_steps"],
            "solid_solves": out["solid_solves"], "newton_iterations": out["newton_iterations"],
            "dofs": out["dofs"], "stopped": out["stopped"],
            "coupling": out["setup"].get("coupling", "secant"),
            "final": {k: out["record"][-1][k] for k in ("t_ms", "phase", "cavity_pressure_kPa",
                                                        "cavity_volume_mL", "T_a_max")}}


def median(runs: list[dict], key: str, sub: str | None = None) -> float:
    return statistics.median(r[key][sub] if sub else r[key] for r in runs)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--h", type=float, default=0.4, help="cell size (cm)")
    ap.add_argument("--duration", type=float, default=20.0, help="ms")
    ap.add_argument("--feedback", default="none", choices=FEEDBACKS)
    ap.add_argument("--mech-every", type=int, default=100,
                    help="EP steps (0.05 ms) per mechanics step")
    ap.add_argument("--stimulus-ms", type=float, default=2.0,
                    help="end of the filling ramp, start of the excitation (ms)")
    ap.add_argument("--ep-refinement", type=int, default=0,
                    help="the EP on the solid's mesh refined this many times (0: one mesh)")
    ap.add_argument("--excite", default="wall-apex-to-base",
                    choices=("wall-apex-to-base", "endocardium"))
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    params = {"h": args.h, "feedback": args.feedback, "mech_every": args.mech_every,
              "duration": args.duration, "stimulus_ms": args.stimulus_ms,
              "ep_refinement": args.ep_refinement, "excite": args.excite}
    runs = [one_beat(params) for _ in range(args.repeats)]
    result = {"machine": machine(), "ranks": MPI.COMM_WORLD.size, "params": params,
              "repeats": args.repeats, "runs": runs,
              "median": {"wall_s": median(runs, "wall_s"), "setup_s": median(runs, "setup_s"),
                         "split_s": {k: median(runs, "split_s", k) for k in runs[0]["split_s"]},
                         **{k: median(runs, k) for k in (
                             "ms_per_ep_step", "ep_ms_per_ep_step", "contraction_ms_per_ep_step",
                             "s_per_mechanics_step", "s_per_solid_solve")}}}
    if MPI.COMM_WORLD.rank:
        return
    if args.json:
        print(json.dumps(result))
        return
    m, med, r0 = result["machine"], result["median"], runs[0]
    print(f"machine: {m['cpu']}, {m['cores']} cores; ranks {result['ranks']}; "
          f"medians of {args.repeats} beat(s)")
    print(f"beat: feedback {args.feedback}, h {args.h:g} cm ({r0['dofs']['ep']} EP nodes, "
          f"{r0['dofs']['solid']} solid dofs), {args.duration:g} ms = {r0['ep_steps']} EP steps, "
          f"{r0['mechanics_steps']} mechanics steps ({args.mech_every} EP steps each, "
          f"{r0['coupling']} coupling), "
          f"{r0['solid_solves']} solid solves, {r0['newton_iterations']} Newton iterations")
    f = r0["final"]
    print(f"end: t = {f['t_ms']:g} ms, {f['phase']}, cavity {f['cavity_pressure_kPa']:.3f} kPa, "
          f"{f['cavity_volume_mL']:.4f} mL, T_a max {f['T_a_max']:.2f} kPa" + (f"; STOPPED: {r0['stopped']['message']}"
                                              if r0["stopped"] else ""))
    print(f"wall {med['wall_s']:.2f} s (+ setup {med['setup_s']:.2f} s):")
    for k, v in med["split_s"].items():
        print(f"  {k:<12} {v:8.2f} s  {100 * v / med['wall_s']:5.1f} %")
    print(f"ms per EP step: {med['ms_per_ep_step']:.2f} all included, EP alone "
          f"{med['ep_ms_per_ep_step']:.3f}, contraction {med['contraction_ms_per_ep_step']:.3f}")
    print(f"s per mechanics step {med['s_per_mechanics_step']:.2f}, per solid solve "
          f"{med['s_per_solid_solve']:.2f}")


if __name__ == "__main__":
    main()
