"""Planar CV converges as h and Δt shrink together (h/Δt fixed at the paper's 0.62 cm/ms).

A planar wave does not depend on y, so a strip two cells high stands in for the slab (on
the 100² slab itself CV is 0.4507 m/s against 0.4509 m/s on the strip: 0.04 %).
Observed (this machine, consistent | lumped mass):
  h = 0.124  Δt 0.2    0.3892 | 0.2575
  h = 0.062  Δt 0.1    0.4509 | 0.3731     <- paper resolution
  h = 0.031  Δt 0.05   0.4603 | 0.4276
  h = 0.0155 Δt 0.025  0.4593 | 0.4507
  h = 0.00775 Δt 0.0125 0.4597 | 0.4576
Lumped converges monotonically with observed order ≈ 1.1 → 1.7; consistent converges
faster and is within 2 % of the limit (≈ 0.460 m/s) at paper resolution, where the Δt
error dominates (Δt 0.1 → 0.05 at h = 0.062 raises CV by 1.9 %).
"""

import numpy as np
import pytest

from mefx import runner, scenario


def strip_cv(n, dt, mass, length=6.2, ny=2):
    h = length / n
    sc = scenario.from_dict({
        "mesh": {"length": length, "height": ny * h, "n": n, "ny": ny},
        "time": {"dt": dt, "duration": 200.0}, "monodomain": {"mass": mass},
        "stimulus": [{"region": "strip", "cells": 3}], "output": {"fields": False}})
    return runner.run(sc, None, show_progress=False, stop_when_cv_measured=True)["cv_m_per_s"]


LEVELS = [(100, 0.1), (200, 0.05), (400, 0.025), (800, 0.0125)]


@pytest.fixture(scope="module")
def lumped():
    return np.array([strip_cv(n, dt, "lumped") for n, dt in LEVELS])


@pytest.fixture(scope="module")
def consistent():
    return np.array([strip_cv(n, dt, "consistent") for n, dt in LEVELS])


def test_lumped_cv_converges_monotonically(lumped):
    diffs = np.diff(lumped)
    orders = np.log2(diffs[:-1] / diffs[1:])
    print(f"lumped CV {lumped}, observed orders {orders}")
    assert np.all(diffs > 0)
    assert np.all(orders > 0.8) and np.all(orders < 2.5)


def test_consistent_cv_converges_to_the_same_limit(consistent, lumped):
    d = np.diff(lumped)
    p = np.log2(d[-2] / d[-1])
    limit = lumped[-1] + d[-1] / (2 ** p - 1)  # Richardson on the lumped sequence
    print(f"consistent CV {consistent}; lumped Richardson limit {limit:.4f} m/s")
    assert abs(consistent[-1] - consistent[-2]) < 2e-3
    assert abs(consistent[-1] - limit) / limit < 0.01
    # paper resolution (h = 0.062 cm, Δt = 0.1 ms): within 3 % of the limit
    assert abs(consistent[0] - limit) / limit < 0.03
    assert 0.44 < consistent[0] < 0.46
