"""Each observer writes its own outputs (:class:`mefx.analysis.base.Outputs`): one an API
caller adds writes into the run folder from what the run hands it; an activation map or a
probe added only to measure leaves the run's own files as they are."""

import numpy as np

from mefx import runner, scenario
from mefx.analysis.activation import ActivationTimes
from mefx.analysis.apd import ProbeTrace
from mefx.analysis.base import Outputs

SLAB = {"mesh": {"length": 1.0, "n": 10}, "time": {"dt": 0.1, "duration": 3.0},
        "stimulus": [{"region": "strip"}], "output": {"fields": False, "checkpoint_interval": None}}


class Nodes(Outputs):
    """Writes the node count and the end time it is handed, after the run."""

    def start(self, sim):
        pass

    def after_step(self, sim):
        pass

    def finish(self, sim):
        return {}

    def write_outputs(self, run):
        (run.folder / "nodes.txt").write_text(f"{len(run.coords)} {run.t_end:g} "
                                              f"{run.deformed is None}\n")


def test_an_added_observer_writes_its_own_file_and_measuring_ones_write_none(tmp_path):
    sc = scenario.from_dict(SLAB, "s")
    plain = runner.run(sc, tmp_path / "plain", show_progress=False)
    act, probe = ActivationTimes(0.5), ProbeTrace((0.5, 0.5))
    added = runner.run(sc, tmp_path / "added", show_progress=False,
                       extra_observers=[Nodes(), act, probe])
    assert (tmp_path / "added" / "nodes.txt").read_text() == "121 3 True\n"    # 11 x 11 nodes
    assert added["files"] == sorted([*plain["files"], "nodes.txt"])
    for name in plain["files"]:
        if name.endswith(".png") or name.endswith(".npz"):
            a, b = ((tmp_path / f / name).read_bytes() for f in ("plain", "added"))
            assert a == b, name
    # the added map measured what the run's own did
    ours = np.load(tmp_path / "plain" / "activation.npz")["activation_ms"]
    np.testing.assert_array_equal(act.map, ours)
    assert probe.t and plain["probe"]["apd_threshold"] == probe.threshold
