"""Planar CV converges as h and Δt shrink, at the rates the scheme has.

A planar wave does not depend on y, so a strip two cells high stands in for the slab (on
the 100² slab itself CV is 0.4507 m/s against 0.4509 m/s on the strip: 0.04 %).
Observed (this machine, consistent | lumped mass), h/Δt fixed at the paper's 0.62 cm/ms:
  h = 0.124  Δt 0.2    0.3892 | 0.2575
  h = 0.062  Δt 0.1    0.4509 | 0.3731     <- paper resolution
  h = 0.031  Δt 0.05   0.4603 | 0.4276
  h = 0.0155 Δt 0.025  0.4593 | 0.4507
  h = 0.00775 Δt 0.0125 0.4597 | 0.4576
Separately: at h = 0.00775, Δt 0.1 … 0.0125 gives 0.4402, 0.4509, 0.4567, 0.4597
(consistent; observed order 0.88, 0.94 → 1: the scheme is first order in time, SPEC §5);
at Δt = 0.0125, lumped mass, h = 0.062 … 0.00775 gives 0.3839, 0.4355, 0.4537, 0.4576
(order 1.50, 2.22 → 2: P1 with a lumped mass is second order in space). The paper
resolution is 2.1 % below the limit for consistent mass (19 % lumped) because its Δt error (−5 %)
and its spatial error (+) partly cancel.
"""

from functools import lru_cache

import numpy as np
import pytest

from mefx import runner, scenario


@lru_cache(maxsize=None)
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


def observed_orders(values) -> np.ndarray:
    d = np.diff(values)
    return np.log2(d[:-1] / d[1:])


def test_cv_is_first_order_in_the_time_step():
    """h fixed and fine (0.00775 cm), Δt halved three times: the spatial error is the
    same in every run and cancels in the differences, which halve with Δt (order 1)."""
    cv = np.array([strip_cv(800, dt, "consistent") for dt in (0.1, 0.05, 0.025, 0.0125)])
    orders = observed_orders(cv)
    print(f"CV {cv}, observed orders in Δt {orders}")
    assert np.all(np.diff(cv) > 0)                   # a longer step slows the wave
    assert np.all(np.abs(orders - 1.0) < 0.2)


def test_lumped_cv_is_second_order_in_space():
    """Δt fixed (0.0125 ms), h halved three times with a lumped mass: the asymptotic order
    is 2; the coarsest pair (h = 0.062 → 0.031, where the front is 3–4 cells wide) is
    pre-asymptotic, so only the finest pair is held to it."""
    cv = np.array([strip_cv(n, 0.0125, "lumped") for n in (100, 200, 400, 800)])
    orders = observed_orders(cv)
    print(f"lumped CV {cv}, observed orders in h {orders}")
    assert np.all(np.diff(cv) > 0)                   # lumping slows the wave
    assert abs(orders[-1] - 2.0) < 0.4 and orders[-1] > orders[0]


def test_lumped_cv_converges_monotonically(lumped):
    """h and Δt together: every refinement speeds the wave (both errors slow it) and the
    increments shrink; at least first order, the slower of the two rates."""
    diffs = np.diff(lumped)
    orders = observed_orders(lumped)
    print(f"lumped CV {lumped}, observed orders {orders}")
    assert np.all(diffs > 0)
    assert np.all(orders > 0.9)


def test_consistent_cv_converges_to_the_same_limit(consistent, lumped):
    d = np.diff(lumped)
    p = np.log2(d[-2] / d[-1])
    limit = lumped[-1] + d[-1] / (2 ** p - 1)  # Richardson on the lumped sequence
    print(f"consistent CV {consistent}; lumped Richardson limit {limit:.4f} m/s")
    assert abs(consistent[-1] - consistent[-2]) < 2e-3
    assert abs(consistent[-1] - limit) / limit < 0.01
    # at every resolution the consistent mass is nearer the limit than the lumped one; at
    # the paper's (h = 0.062 cm, Δt = 0.1 ms) by far: measured 2.1 % against 19 %
    assert np.all(np.abs(consistent - limit) < np.abs(lumped - limit))
    assert abs(consistent[0] - limit) < 0.2 * abs(lumped[0] - limit)
