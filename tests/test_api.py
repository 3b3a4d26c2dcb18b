"""The public API: every name resolves, and a run scripted through it gives the numbers
the CLI gives."""

import json

import numpy as np
import pytest

import mefx
from conftest import mefx_cmd


def test_every_public_name_resolves_and_unknown_ones_fail():
    for name in mefx.__all__:
        assert getattr(mefx, name) is not None, name
    with pytest.raises(AttributeError, match="no attribute 'Nope'"):
        mefx.Nope  # noqa: B018


def test_a_scripted_run_is_the_cli_run(tmp_path):
    from mefx import scenario as scn

    text = scn.builtin_text("demo").replace("duration = 700.0", "duration = 40.0")
    assert "duration = 40.0" in text
    path = tmp_path / "s.toml"
    path.write_text(text)
    sc = mefx.load_scenario(path)
    scripted = mefx.run(sc, None, show_progress=False)
    r = mefx_cmd("run", path, "--out", tmp_path / "out", "--json")
    assert r.returncode == 0, r.stderr
    cli = json.loads(r.stdout.strip().splitlines()[-1])
    assert scripted["steps"] == cli["steps"]
    a = scripted["activation"]
    assert a == cli["activation"]
    final = np.load(tmp_path / "out" / "final.npz")
    assert np.isfinite(final["V"]).all()
