"""Colour bars span the values a figure shows: a map whose times span 1.4 ms gets a bar
over those 1.4 ms (not one 10 ms isochrone band), a map that starts late does not start its
bar at 0, a difference is centred on 0 and reaches its largest |value|, and a surface's bar
spans the surface's nodes, not the interior's. The limits are read from the colour bars of
the figures the drawing functions return."""

import numpy as np
import pytest

from mefx.io import figures

LO, SPAN = 32.1, 1.4           # ms: an activation map whose times all fall in one 10 ms band


def _grid(n=5):
    x, y = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    cells = []
    for j in range(n - 1):
        for i in range(n - 1):
            a = j * n + i
            cells += [[a, a + 1, a + n + 1], [a, a + n + 1, a + n]]
    return np.c_[x.ravel(), y.ravel()], np.array(cells)


def bar_limits(fig) -> tuple[float, float]:
    """The span of the figure's one colour bar, as drawn."""
    bars = [ax for ax in fig.axes if getattr(ax, "_colorbar", None) is not None]
    assert len(bars) == 1, f"{len(bars)} colour bars"
    ax = bars[0]
    lo, hi = ax.get_ylim() if ax._colorbar.orientation == "vertical" else ax.get_xlim()
    return float(lo), float(hi)


def spans_tightly(limits, lo: float, hi: float, slack: float = 0.25) -> bool:
    """The bar covers [lo, hi] and overshoots by at most ``slack`` of the range either side."""
    a, b = limits
    s = slack * (hi - lo)
    return a <= lo + 1e-9 and b >= hi - 1e-9 and a >= lo - s and b <= hi + s


def test_levels_follow_the_values_not_a_fixed_step():
    t = LO + SPAN * np.linspace(0.0, 1.0, 7)
    levels, extend = figures.colour_levels(t, 10.0)
    assert spans_tightly((levels[0], levels[-1]), LO, LO + SPAN)
    assert len(levels) - 1 >= figures.MIN_BANDS and extend == "neither"
    # a step that does give enough bands is kept: multiples of it, around the values
    wide = np.array([3.0, 97.0, np.nan])
    levels, _ = figures.colour_levels(wide, 10.0)
    assert levels[0] == 0.0 and levels[-1] == 100.0
    np.testing.assert_allclose(np.diff(levels), 10.0)
    # a physical range (the potential's) is kept as given, values beyond it in the end colours
    levels, extend = figures.colour_levels(t, vrange=(-90.0, 40.0))
    assert (levels[0], levels[-1], extend) == (-90.0, 40.0, "both")


def test_a_difference_is_centred_on_zero_and_reaches_its_largest_value():
    d = np.array([-0.3, -0.1, 0.02, 0.05, np.nan])
    levels, _ = figures.colour_levels(d, symmetric=True)
    assert levels[0] == -levels[-1]
    step = levels[1] - levels[0]
    assert 0.3 - 1e-12 <= levels[-1] <= 0.3 + step and 0.0 in np.round(levels, 12)
    assert figures.colour_levels(np.zeros(3), symmetric=True)[0][-1] > 0     # no empty bar


def test_isochrones_of_a_small_range_get_a_bar_over_that_range(tmp_path):
    coords, cells = _grid()
    t = LO + SPAN * coords[:, 0]
    fig = figures.isochrones(tmp_path / "iso.png", coords, cells, t, step_ms=10.0)
    assert spans_tightly(bar_limits(fig), LO, LO + SPAN)


def test_a_box_surface_bar_spans_the_faces_drawn(tmp_path):
    x, y, z = np.meshgrid(*(np.linspace(0, 1, 4),) * 3, indexing="ij")
    coords = np.c_[x.ravel(), y.ravel(), z.ravel()]
    t = LO + SPAN * coords[:, 0]
    fig = figures.surfaces(tmp_path / "faces.png", coords, t, "Activation", step_ms=10.0)
    assert spans_tightly(bar_limits(fig), LO, LO + SPAN)


def test_isochrone_panels_of_a_late_wave_do_not_start_at_zero(tmp_path):
    from mefx.experiments import plots

    coords, cells = _grid()
    late = 150.0 + 10.0 * coords[:, 0]             # an S2 wave: 150-160 ms
    fig = plots.isochrone_panels(tmp_path / "panels.png",
                                 [("a", coords, cells, late), ("b", coords, cells, late + 2.0)],
                                 5.0, "late")
    assert spans_tightly(bar_limits(fig), 150.0, 162.0, slack=0.5)


@pytest.mark.parametrize("symmetric", [False, True], ids=["map", "difference"])
def test_the_epicardium_bar_spans_the_epicardium_not_the_wall(tmp_path, symmetric):
    """A node off the surface (the wall's interior) with a far larger value does not
    stretch the colour bar of the surface drawn."""
    from mefx.beat.outputs import activation_on_surface

    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0.3, 0.3, 0.3]], float)
    tris = np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]])
    values = (np.array([-0.2, 0.1, 0.3, -0.05, 9.0]) if symmetric
              else np.array([LO, LO + 0.5, LO + SPAN, LO + 1.0, 90.0]))
    fig = activation_on_surface(tmp_path / "epi.png", pos, tris, values, "t",
                                symmetric=symmetric)
    a, b = bar_limits(fig)
    if symmetric:
        assert a == -b and 0.3 <= b <= 0.45
    else:
        assert spans_tightly((a, b), LO, LO + SPAN)
