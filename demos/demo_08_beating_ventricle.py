"""
A beating left ventricle, and what it leaves to look at
=======================================================

The ventricle of Land et al. 2015 (a truncated ellipsoid, fibres turning from +60° to
−60° through the wall) fills to its end-diastolic pressure, is excited apex to base and
starts to contract against a Windkessel: ten Tusscher–Panfilov 2006 in the wall, the Land
2017 contraction driven by its calcium, a Holzapfel–Ogden solid with the base fixed. The
beat is short here (the solid is what costs: seconds per mechanics step), so it covers
filling and the start of the isovolumic contraction; ``MEFX_DEMO_SIZE=full`` runs 400 ms,
through ejection.

Observers read the beat without being part of its loop: the run's field writer on the
solid's mesh, a VTX file for ParaView (the displacement, V, T_a, the fibre stretch and the
Cauchy fibre stress), and the activation map on the deformed epicardium.
"""

# %%
# The setup names every choice (units: ms, cm, kPa, mL); ``mech_every`` EP steps of
# 0.05 ms make one mechanics step.
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import mefx
from mefx.beat import Beat, BeatSetup
from mefx.beat.outputs import ACTIVATION_FIGURE, EpicardialActivation, solid_writer
from mefx.circulation import MMHG
from mefx.geometry.ventricle import LeftVentricle

duration = mefx.demo_size(test=10.0, docs=30.0, full=400.0)
mech_every = mefx.demo_size(test=100, docs=200)
setup = BeatSetup(LeftVentricle(h=0.4), feedback="sad", duration=duration, stimulus_ms=2.0,
                  mech_every=mech_every, excite="wall-apex-to-base")
folder = Path("out/demo-08")
observers = [solid_writer(folder / "beat.bp", setup), EpicardialActivation(folder)]
with Beat(setup, progress=print, observers=observers) as beat:
    result = beat.run()
print(result["outputs"]["fields"])
print({k: round(v, 2) for k, v in result["split_s"].items()}, "s")

# %%
# The record holds one row per mechanics step: the phase, the cavity pressure and volume,
# the fibre stretch and T_a. ``beat.bp`` opens in ParaView (warp by ``u``).
rec = result["record"]
V = np.array([r["cavity_volume_mL"] for r in rec])
p = np.array([r["cavity_pressure_kPa"] for r in rec]) / MMHG
fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.4), width_ratios=(1, 1.6))
a1.plot(V, p, "o-")
for k, shift in ((0, (6, 0)), (-1, (-40, 6))):
    a1.annotate(f"t = {rec[k]['t_ms']:g} ms", (V[k], p[k]), fontsize=7, xytext=shift,
                textcoords="offset points")
a1.set_xlabel("cavity volume (mL)")
a1.set_ylabel("cavity pressure (mmHg)")
a1.set_title("pressure-volume: " + " → ".join(dict.fromkeys(r["phase"] for r in rec)),
             fontsize=8)
a2.imshow(plt.imread(folder / ACTIVATION_FIGURE))
a2.set_axis_off()
fig.tight_layout()
assert rec[-1]["cavity_volume_mL"] > rec[0]["cavity_volume_mL"]                 # it filled
assert result["stopped"] is None
