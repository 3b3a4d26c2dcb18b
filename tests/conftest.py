import os
import subprocess
import sys
from pathlib import Path

import pytest

import mefx  # noqa: F401  (MPI before dolfinx)

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def mefx_cmd(*args, ranks: int = 1, timeout: float = 600):
    """Run the mefx command line (under mpiexec when ranks > 1)."""
    cmd = [sys.executable, "-m", "mefx", *map(str, args)]
    if ranks > 1:
        mpiexec = BIN / "mpiexec"
        if not mpiexec.exists():
            pytest.skip("no mpiexec beside the interpreter")
        cmd = [str(mpiexec), "-n", str(ranks), *cmd]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env, cwd=ROOT)
