"""Bytes of fields.bp for a 4 s coupled slab run, by precision and field set, without the
physics: :class:`mefx.io.fields.FieldWriter` writes frames of made-up values of the run's
fields on the run's EP mesh (file sizes depend only on the mesh, the fields, their dtype
and the number of frames). ``python benchmarks/fields_size.py [n] [frames]``: the 40 x 40
slab, 2001 frames (4 s at the 2 ms default) unless told."""

import shutil
import subprocess
import sys
import tempfile
import types
from pathlib import Path

from mpi4py import MPI

import dolfinx
import numpy as np

from mefx.io.fields import FieldWriter
from mefx.io.sizes import size_text

ALL = ("V", "T_a", "lambda", "J", "p", "D_min_eigenvalue", "D_max_eigenvalue")


def fake_sim(n: int, mechanics: bool = True):
    mesh = dolfinx.mesh.create_rectangle(MPI.COMM_WORLD, [[0.0, 0.0], [6.2, 6.2]], [n, n],
                                         dolfinx.mesh.CellType.triangle)
    P1 = dolfinx.fem.functionspace(mesh, ("Lagrange", 1))
    fields = {name: dolfinx.fem.Function(P1, name=name) for name in ALL}
    u = dolfinx.fem.Function(dolfinx.fem.functionspace(mesh, ("Lagrange", 1, (2,))), name="u")
    rng = np.random.default_rng(0)
    feedback = types.SimpleNamespace(ep_displacement=u, refresh_output=lambda: None,
                                     output=fields)
    sim = types.SimpleNamespace(comm=mesh.comm, dt=2.0, t=0.0, n=0,
                                feedback=feedback if mechanics else None,
                                output_functions=lambda names: [fields[k] for k in names])

    def step():
        sim.n += 1
        sim.t += sim.dt
        for f in fields.values():
            f.x.array[:] = rng.random(f.x.array.size)
        u.x.array[:] = 0.01 * rng.random(u.x.array.size)
    return sim, step


def measure(n: int, frames: int, names, precision: str, mesh: str = "reference",
            mechanics: bool = True) -> tuple[int, str]:
    """(bytes, ``du -sh``) of fields.bp: ``frames`` frames of ``names`` on an n x n slab."""
    sim, step = fake_sim(n, mechanics)
    folder = Path(tempfile.mkdtemp())
    writer = FieldWriter(folder / "fields.bp", names, interval=2.0, mesh=mesh,
                         precision=precision)
    writer.start(sim)
    for _ in range(frames - 1):
        step()
        writer.after_step(sim)
    writer.finish(sim)
    du = subprocess.run(["du", "-sh", str(folder / "fields.bp")], capture_output=True, text=True)
    size = sum(p.stat().st_size for p in (folder / "fields.bp").iterdir())
    shutil.rmtree(folder)
    return size, du.stdout.split()[0]


if __name__ == "__main__":
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 40
    frames = int(sys.argv[2]) if len(sys.argv) > 2 else 2001
    for precision, names in (("double", ALL), ("single", ("V",))):
        size, du = measure(n, frames, names, precision, mesh="deformed")
        print(f"{precision:6s} {'+'.join(names) + '+u':52s} {size:>11d} B  {size_text(size):>9s}"
              f"  du -sh {du}  (mesh = \"deformed\")")
    for precision, names in (("double", ALL), ("single", ALL), ("double", ("V", "T_a")),
                             ("single", ("V", "T_a", "lambda")), ("single", ("V", "T_a")),
                             ("single", ("V",))):
        size, du = measure(n, frames, names, precision)
        print(f"{precision:6s} {'+'.join(names) + '+u':52s} {size:>11d} B  {size_text(size):>9s}"
              f"  du -sh {du}")
