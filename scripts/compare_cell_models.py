#!/usr/bin/env python
"""Two transcriptions of one cell model, paced alike: resting potential, peak and APD90
per beat, side by side. Both files go through mefx's own kernel generator (Rush–Larsen
for the gates), so differences are in the transcriptions.

    .venv/bin/python scripts/compare_cell_models.py tentusscher-panfilov-2006-epi OTHER.ode \\
        --zero-b stim_amplitude          # silence the other file's own stimulus

The applied current (52 pA/pF for 1 ms every --cl ms, added to dV/dt) is mefx's.
"""

from __future__ import annotations

import argparse

import numpy as np

import mefx  # noqa: F401
from mefx.cells import OdeModel, integrate


def beats(model: OdeModel, dt: float, cl: float, n: int, amplitude: float, potential: str):
    t, y = integrate(model, dt, n * cl, lambda t: amplitude if (t % cl) < 1.0 else 0.0)
    V, out = y[potential], []
    for b in range(n):
        sel = (t >= b * cl) & (t < (b + 1) * cl)
        tb, Vb = t[sel], V[sel]
        peak, rest = int(np.argmax(Vb)), Vb[0]
        v90 = Vb[peak] - 0.9 * (Vb[peak] - rest)
        up = tb[int(np.argmax(Vb > v90))]
        down = tb[peak + int(np.argmax(Vb[peak:] < v90))]
        out.append((rest, Vb[peak], down - up))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--potential", default="V")
    ap.add_argument("--zero-a", nargs="*", default=[], help="parameters of A set to 0")
    ap.add_argument("--zero-b", nargs="*", default=[], help="parameters of B set to 0")
    ap.add_argument("--dt", type=float, default=0.01)
    ap.add_argument("--cl", type=float, default=1000.0)
    ap.add_argument("--beats", type=int, default=5)
    ap.add_argument("--amplitude", type=float, default=52.0)
    a = ap.parse_args()
    rows = []
    for path, zero in ((a.a, a.zero_a), (a.b, a.zero_b)):
        m = OdeModel.load(path, a.potential, {p: 0.0 for p in zero})
        rows.append(beats(m, a.dt, a.cl, a.beats, a.amplitude, a.potential))
    print(f"{a.beats} beats at CL {a.cl:g} ms, dt {a.dt:g} ms: A = {a.a}, B = {a.b}")
    print(f"{'beat':>4} {'rest A':>9} {'rest B':>9} {'peak A':>8} {'peak B':>8} "
          f"{'APD90 A':>8} {'APD90 B':>8}   (mV, ms)")
    for k, (x, y) in enumerate(zip(*rows)):
        print(f"{k:4d} {x[0]:9.3f} {y[0]:9.3f} {x[1]:8.3f} {y[1]:8.3f} {x[2]:8.2f} {y[2]:8.2f}")


if __name__ == "__main__":
    main()
