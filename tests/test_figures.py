"""Figures must draw whatever a run produced, including a front that never got going."""

import matplotlib.image
import numpy as np
import pytest

from mefx.io.figures import isochrones


def _grid(n=3):
    x, y = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    cells = []
    for j in range(n - 1):
        for i in range(n - 1):
            a = j * n + i
            cells += [[a, a + 1, a + n + 1], [a, a + n + 1, a + n]]
    return np.c_[x.ravel(), y.ravel()], np.array(cells)


@pytest.mark.parametrize(
    "activated",
    [
        pytest.param([], id="none"),
        pytest.param([4], id="no-full-triangle"),
        pytest.param(list(range(9)), id="all-at-once"),
        pytest.param([0, 1, 3, 4], id="partial"),
    ],
)
def test_isochrones_draw_any_activation_pattern(tmp_path, activated):
    coords, cells = _grid()
    times = np.full(len(coords), np.nan)
    times[activated] = 2.0 + coords[activated, 0]
    path = tmp_path / "iso.png"
    isochrones(path, coords, cells, times)
    assert matplotlib.image.imread(path).shape[0] > 100
