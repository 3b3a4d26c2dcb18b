"""Where the probe is traced. The default probe is the bounding box's centre; on the left
ventricle (endocardium 0.7 x 1.7 cm, epicardium 1.0 x 2.0, base at z = 0.5) that centre
lies in the cavity, so its trace is taken at the nearest node: a warning in the summary and
on stderr names that node and its distance (checked against the mesh's nodes and the
closed-form cavity). A probe the user gives in no cell is refused in one line naming
analysis.probe; a slab's centre, which is in the tissue, warns of nothing."""

import numpy as np
import pytest

from mefx import runner, scenario
from mefx.geometry.ventricle import LeftVentricle
from mefx.scenario import ScenarioError

H = 0.5
ENDO, EPI = (0.7, 1.7), (1.0, 2.0)      # the scenario's default sizes (cm): semi-axes, r and z


def lv(**analysis) -> scenario.Scenario:
    d = {"name": "probe", "mesh": {"kind": "lv-ellipsoid", "h": H, "order": 1},
         "time": {"dt": 0.1, "duration": 0.2},
         "stimulus": [{"region": "tagged", "name": "endocardium"}], "output": {"fields": False}}
    if analysis:
        d["analysis"] = analysis
    return scenario.from_dict(d, "probe test")


def in_cavity(p) -> bool:
    return (p[0] ** 2 + p[1] ** 2) / ENDO[0] ** 2 + p[2] ** 2 / ENDO[1] ** 2 < 1.0


@pytest.fixture(scope="module")
def default_run():
    assert lv().mesh.geometry() == LeftVentricle(h=H, order=1)
    return runner.run(lv(), None, show_progress=False)


def test_the_default_probe_in_the_cavity_is_moved_with_a_warning(default_run, capsys):
    probe = default_run["probe"]
    point, node = np.array(probe["point_cm"]), np.array(probe["node_cm"])
    assert in_cavity(point) and not probe["inside"]
    # the nearest node of the mesh, by brute force over its vertices
    x = LeftVentricle(h=H, order=1).domain().mesh.geometry.x
    d = np.linalg.norm(x - point, axis=1)
    np.testing.assert_allclose(node, x[np.argmin(d)], atol=1e-12)
    assert probe["distance_cm"] == pytest.approx(d.min(), rel=1e-12)
    # it is on the endocardium, so at least as far as the cavity's wall is from the point
    assert (node[0] ** 2 + node[1] ** 2) / ENDO[0] ** 2 + node[2] ** 2 / ENDO[1] ** 2 \
        == pytest.approx(1.0, abs=1e-6)
    t = np.linspace(0, 2 * np.pi, 721)
    z = np.linspace(-ENDO[1], 0.5, 721)
    rr = ENDO[0] * np.sqrt(np.clip(1 - z ** 2 / ENDO[1] ** 2, 0, None))
    wall = np.stack([np.outer(rr, np.cos(t)), np.outer(rr, np.sin(t)),
                     np.outer(z, np.ones_like(t))], axis=-1).reshape(-1, 3)
    assert probe["distance_cm"] >= np.linalg.norm(wall - point, axis=1).min() - 1e-3
    moved = [w for w in default_run["warnings"] if "default probe" in w]
    assert len(moved) == 1, default_run["warnings"]
    assert f"{probe['distance_cm']:.3g} cm away" in moved[0]
    assert "(" + ", ".join(f"{round(c, 4):g}" for c in node) + ") cm" in moved[0]
    # on stderr when the run shows its progress (again, on a fresh run)
    runner.run(lv(), None, show_progress=True)
    err = capsys.readouterr().err
    assert err.count("mefx: warning: the default probe") == 1 and "cm away" in err


def test_a_given_probe_in_the_cavity_is_refused_in_one_line_naming_the_field():
    with pytest.raises(ScenarioError) as e:
        runner.run(lv(probe=[0.0, 0.0, -0.5]), None, show_progress=False)
    message = str(e.value)
    assert "\n" not in message and "analysis.probe: (0.0, 0.0, -0.5) lies in no cell" in message


def test_a_probe_in_the_wall_and_a_slabs_centre_warn_of_nothing():
    wall = (0.5 * (ENDO[0] + EPI[0]), 0.0, -0.5)          # between the two surfaces
    r = runner.run(lv(probe=list(wall)), None, show_progress=False)
    assert r["probe"]["inside"] and not [w for w in r["warnings"] if "probe" in w]
    assert r["probe"]["distance_cm"] < H
    slab = scenario.from_dict({"name": "slab", "mesh": {"kind": "slab", "n": 4},
                               "time": {"dt": 0.1, "duration": 0.2},
                               "stimulus": [{"region": "strip"}]}, "slab")
    r = runner.run(slab, None, show_progress=False)
    assert r["probe"]["inside"] and r["probe"]["distance_cm"] < 1e-12
    assert not [w for w in r["warnings"] if "probe" in w]
