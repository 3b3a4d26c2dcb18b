"""The load-path scheme gives the literal scheme's answer (issue: fast coupled loop).

The yardstick is the model's own round-off sensitivity. Fenton–Karma's Heaviside switches
make activation times on a discrete grid jump by O(Δt) where a node sits at a threshold: a
1e-9 relative change of D0 (or CG rtol 1e-10 → 1e-12) moves single nodes by up to 0.3–0.4 ms
(mean 0.06 ms) on a 12.4 cm slab at h = 0.155, Δt = 0.1 (measured). So "the same answer"
means: differences no larger than a round-off perturbation of the same run produces.

Measured here (40², 6.2 cm, the solid on 20² squares, S1–S2 at 230 ms, dynamic traction
from 200 ms, case C, 450 ms): literal vs load-path, S1 wave max 0.22 / mean 0.015 ms, S2
(spiral) wave 0.23 / 0.038 ms, tips ≤ 0.015 cm; load-path vs the same with D0 × (1 + 1e-9):
0.22 / 0.018 ms, 0.28 / 0.039 ms, tips ≤ 0.150 cm. The schemes differ as much as round-off
does. (With the solid on the EP's 40² mesh, 4x the literal scheme's cost: 0.17 / 0.017,
1.09 / 0.064 ms, tips ≤ 0.043 cm, against 0.22 / 0.018, 0.68 / 0.033 ms, tips ≤ 0.057 cm.)
"""

import numpy as np
import pytest

from mefx.analysis.activation import ActivationTimes
from mefx.analysis.tips import SpiralTips
from mefx.coupling import ElectroSetup, Simulation
from mefx.diffusion import StressAssistedDiffusion
from mefx.feedback import MechanicsSetup
from mefx.geometry import Slab
from mefx.loading import TimeLaw, preset
from mefx.mef import StretchActivatedCurrent
from mefx.stimulus import Stimulus, quadrant, strip

L, N, T_S2, T_END = 6.2, 40, 230.0, 450.0
#: the solid on 20² squares (the load-path table is built on it as the literal scheme's
#: solves are): the literal scheme's solve every step ~4x cheaper; the claim compares the
#: schemes on one and the same solid, not the solid's mesh error
K = 2
WAVES = ((0.0, T_S2), (T_S2, np.inf))


def run(scheme: str, d0: float = 1e-3):
    slab = Slab.square(L, N)
    load = preset("dynamic-traction").with_(law=TimeLaw("sin2", t2=200.0, period=400.0))
    ms = MechanicsSetup(load, sad=StressAssistedDiffusion(d0=d0), sac=StretchActivatedCurrent(0.125),
                        scheme=scheme, solid_coarsening=K)
    stimuli = (Stimulus(strip("left", 3 * slab.h, L, L), 0.0, 2.0, 2.0),
               Stimulus(quadrant("lower-left", L, L), T_S2, 2.0, 2.0))
    sim = Simulation(ElectroSetup(geometry=slab, stimuli=stimuli, mechanics=ms))
    maps = [ActivationTimes(t_from=a, t_to=b, label=f"wave{k}") for k, (a, b) in enumerate(WAVES)]
    tips = SpiralTips(every=10, t_from=T_S2)
    summary = sim.run(T_END, [*maps, tips])
    return [m.times for m in maps], tips.frames, summary


def differences(a, b):
    acts = []
    for x, y in zip(a[0], b[0]):
        ok = ~np.isnan(x) & ~np.isnan(y)
        acts.append((np.abs(x[ok] - y[ok]).max(), np.abs(x[ok] - y[ok]).mean(),
                     np.mean(np.isnan(x) != np.isnan(y))))
    dist = [np.linalg.norm(fa[1][0] - fb[1][0]) for fa, fb in zip(a[1], b[1])
            if len(fa[1]) == 1 and len(fb[1]) == 1]
    return acts, np.array(dist)


@pytest.mark.long        # ~50 s of CPU; the schemes' closed forms stay in make test
def test_load_path_scheme_reproduces_the_literal_one():
    literal, fast = run("literal"), run("load-path")
    perturbed = run("load-path", d0=1e-3 * (1 + 1e-9))
    assert literal[2]["mechanics"]["scheme"] == "literal" and fast[2]["mechanics"]["fallback"] is None
    (acts, dist), (acts_rt, dist_rt) = differences(literal, fast), differences(fast, perturbed)
    print("literal vs load-path:", acts, f"tips max {dist.max() if len(dist) else None}")
    print("round-off spread:    ", acts_rt, f"tips max {dist_rt.max() if len(dist_rt) else None}")
    print(f"ms per step: literal {literal[2]['ms_per_step']:.1f}, load-path {fast[2]['ms_per_step']:.1f}")
    assert len(dist) > 5, "the run must make a spiral tip to compare"
    for (mx, mean, flipped), (mx_rt, mean_rt, flipped_rt) in zip(acts, acts_rt):
        assert mean <= max(0.02, 2.0 * mean_rt)
        assert mx <= max(0.1, 2.0 * mx_rt)
        assert flipped <= max(2e-3, 2.0 * flipped_rt)
    assert acts[0][1] < 0.1                      # the planar S1 wave: mean within 0.1 ms
    assert dist.max() <= max(0.05, 2.0 * dist_rt.max(initial=0.0))
    assert fast[2]["ms_per_step"] < literal[2]["ms_per_step"] / 10
