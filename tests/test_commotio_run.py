"""Commotio cordis at the smallest size (issue 35): a blow to the resting 3 cm slab makes a
propagated beat with the SAC and nothing without it; the same blow in the absolute
refractory period of a paced beat makes nothing. The outcome is classified from each run
(mefx.analysis.outcome) and checked against the runner's own activation map."""

import numpy as np
import pytest

from mefx.analysis.outcome import OutcomeRule
from mefx.experiments import commotio

PEAK = 45.0
RULE = OutcomeRule(cycle_ms=400.0)


def case(tmp_path, key, t_impact, gs, stimuli=(), duration=250.0):
    sc = {"name": key, "mesh": {"n": 24, "length": 3.0},
          "time": {"dt": 0.1, "duration": duration},
          "mechanics": {"bcs": [{"kind": "fixed", "region": "bottom"}],
                        "load_path": dict(commotio.LOAD_PATH)},
          "mef": {"gs": gs, "u_sac": commotio.equivalent_sac([commotio.SAC_NONSELECTIVE])["u_sac"],
                  "d1": 0.0, "d2_rule": "zero"},
          "impact": {"at_ms": t_impact, "peak": PEAK, "centre": [1.5, 3.0], "radius": 0.4,
                     "duration_ms": 10.0},
          "stimulus": list(stimuli),
          "analysis": {"spiral_tips": True, "tips_every": 20, "tips_from_ms": t_impact,
                       "maps": True},
          "output": {"fields": False}}
    folder = tmp_path / key
    summary = commotio.run_case({"scenario": sc, "activations_from": t_impact,
                                 "quiet_after": t_impact + 10.0}, folder)
    return summary, RULE.of_summary(summary, t_impact), folder


@pytest.fixture(scope="module")
def at_rest(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("commotio")
    return {"on": case(tmp, "on", 5.0, commotio.SAC_NONSELECTIVE.g),
            "off": case(tmp, "off", 5.0, 0.0)}


def test_a_blow_at_rest_makes_a_beat_with_the_sac_and_nothing_without(at_rest):
    (s_on, on, folder), (s_off, off, _) = at_rest["on"], at_rest["off"]
    assert on.kind == "premature", on.reason
    assert off.kind == "none", off.reason
    # the same load: the solid stretched the fibres alike with and without the channel
    lam_on = s_on["impact_activations"]["lambda_max"]
    assert lam_on > 1.1 and lam_on == pytest.approx(s_off["impact_activations"]["lambda_max"],
                                                     rel=1e-12)
    # the rule's count against the runner's activation map (first crossing of each node,
    # an observer of its own): without pacing every activation is the blow's
    act = np.load(folder / "activation.npz")["activation_ms"]
    assert on.fraction_once == pytest.approx(np.isfinite(act).mean(), abs=1e-12)
    assert np.nanmin(act) >= 5.0 and on.fraction_twice == 0.0
    assert s_on["stopped"]["kind"] == "quiescent" and s_off["stopped"]["kind"] == "quiescent"


def test_a_blow_in_the_refractory_period_makes_nothing(tmp_path):
    """S1 from the left edge at t = 0 reaches the patch (x = 1.5 cm) at ~35 ms and the
    whole 3 cm slab by ~75 ms; the blow at 100 ms finds the patch ~65 ms into its action
    potential."""
    s1 = {"region": "strip", "cells": 3}
    s, out, _ = case(tmp_path, "arp", 100.0, commotio.SAC_NONSELECTIVE.g, [s1], 300.0)
    assert out.kind == "none", out.reason
    assert s["stopped"]["kind"] == "quiescent"
    assert s["impact_activations"]["lambda_max"] > 1.1


IMPACT_TOML = """name = "blow"
[mesh]
n = 24
length = 3.0
[time]
duration = 60.0
[mechanics]
bcs = [{kind = "fixed", region = "bottom"}]
load_path = {initial_nodes = 5, tol_lambda = 2e-3, tol_D = 1e-2}
[mef]
gs = 0.125
u_sac = 0.75
d2_rule = "zero"
[impact]
at_ms = 5.0
peak = 45.0
centre = [1.5, 3.0]
radius = 0.4
[output]
fields = false
"""


def _run(ranks, path, out):
    import os
    import subprocess
    import sys

    from conftest import BIN, ROOT

    cmd = [sys.executable, "-m", "mefx", "run", str(path), "--out", str(out), "--json"]
    if ranks > 1:
        if not (BIN / "mpiexec").exists():
            pytest.skip("no mpiexec beside the interpreter")
        cmd = [str(BIN / "mpiexec"), "-n", str(ranks), *cmd]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=ROOT,
                       env={**os.environ, "MPIR_CVAR_ENABLE_HEAVY_YIELD": "1"})
    assert r.returncode == 0, r.stderr[-3000:]
    z = np.load(out / "activation.npz")
    return z["coords"], z["activation_ms"]


@pytest.mark.mpi
@pytest.mark.slow
def test_a_blow_from_a_scenario_file_on_two_ranks_is_the_serial_one(tmp_path):
    """`mefx run` of an [impact] file: the patch cut on each rank's facets, the pulse's
    beat the same on 1 and 2 ranks (activation times to the solvers' tolerance)."""
    path = tmp_path / "blow.toml"
    path.write_text(IMPACT_TOML)
    x1, a1 = _run(1, path, tmp_path / "one")
    x2, a2 = _run(2, path, tmp_path / "two")
    o1, o2 = np.lexsort(np.round(x1, 9).T), np.lexsort(np.round(x2, 9).T)
    assert np.allclose(x1[o1], x2[o2])
    a1, a2 = a1[o1], a2[o2]
    assert np.isfinite(a1).mean() > 0.5                 # the blow made a beat
    assert np.array_equal(np.isfinite(a1), np.isfinite(a2))
    assert np.nanmax(np.abs(a1 - a2)) < 0.11            # at most one step apart
