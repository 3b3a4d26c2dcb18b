"""
A pseudo-ECG and the maps of a run, unloaded and stretched
==========================================================

What an EP user reads first: the extracellular potential at electrodes around the tissue
(a pseudo-ECG in an infinite bath), and the activation, repolarisation and APD90 maps. The
same planar wave is run on the unloaded slab and under the paper's static loading with
stress-assisted diffusion (case B): the faster wave of the stretched slab shortens the
QRS, and the ECG says so without looking at a single activation time.
"""

# %%
# A scenario names its electrodes (cm; on the 2D slab a third component is the height
# above its plane). ``[analysis.ecg]`` adds the observer; every run with a folder also
# writes the maps.
import matplotlib.pyplot as plt
import numpy as np

import mefx

n = mefx.demo_size(test=20, docs=40)
length = 3.0


def scenario(case):
    data = {"name": f"ecg-{case or 'unloaded'}", "mesh": {"n": n, "length": length},
            "time": {"duration": 300.0}, "stimulus": [{"region": "strip"}],
            "analysis": {"ecg": {"electrodes": {"east": [length + 1.5, length / 2, 0.5],
                                                "above": [length / 2, length / 2, 1.0]}}},
            "output": {"fields": False, "checkpoint_interval": None}}
    if case:
        data["mechanics"] = {"loading": "cv-static"}
        data["mef"] = {"case": case}
    return mefx.scenario_from_dict(data)


runs = {case: mefx.run(scenario(case), f"out/demo-07-{case or 'unloaded'}", show_progress=False,
                       force=True) for case in (None, "B")}

# %%
# QRS and QT come with the rule that measured them (in the summary, ``ecg.rule``).
for case, r in runs.items():
    east = r["ecg"]["signals"]["east"]
    print(f"{case or 'unloaded':9s} QRS {east['qrs_ms']:5.1f} ms, QT {east['qt_ms']:5.1f} ms, "
          f"mean APD90 {r['maps']['apd90']['mean_ms']:.1f} ms, CV {r['cv_m_per_s']:.3f} m/s")

# %%
# ``ecg.csv`` holds a column per electrode (and the twelve leads when RA, LA, LL are
# named); ``maps.npz`` the maps by node, ``maps.bp`` the same for ParaView.
fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.2))
for case in runs:
    folder = f"out/demo-07-{case or 'unloaded'}"
    ecg = np.genfromtxt(f"{folder}/ecg.csv", delimiter=",", names=True)
    a1.plot(ecg["t_ms"], ecg["east"], label=case or "unloaded")
a1.set_xlabel("t (ms)")
a1.set_ylabel("φ at 'east' (u units)")
a1.legend()
maps = np.load("out/demo-07-B/maps.npz")
tc = a2.tricontourf(maps["coords"][:, 0], maps["coords"][:, 1], maps["cells"], maps["apd90_ms"],
                    levels=12)
fig.colorbar(tc, ax=a2, label="APD90 (ms)")
a2.set_aspect("equal")
a2.set_xlabel("X (cm)")
a2.set_ylabel("Y (cm)")
a2.set_title("APD90, case B")
fig.tight_layout()
assert runs["B"]["ecg"]["signals"]["east"]["qrs_ms"] < runs[None]["ecg"]["signals"]["east"]["qrs_ms"]
