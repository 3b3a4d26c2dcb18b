"""Sweeps on Dask distributed (mefx.experiments.executors): a real LocalCluster of 2 worker
processes (1 thread each) reached through its address, as ``--scheduler`` reaches one.

The case functions live at the top of this module: the workers import it by name (spawned
processes get the test's ``sys.path``). The Laplace case has a closed form: u = 1 + x + a y
on the unit square is harmonic and linear, so P1 holds it exactly and ∫u = 3/2 + a/2.
"""

import json
import os
import signal
import socket
import threading
import time
import uuid
from pathlib import Path

import pytest

pytest.importorskip("distributed")

from mefx.experiments.context import Context, RenewingPool  # noqa: E402
from mefx.experiments.executors import (ExecutorError, Where, case_comm, dask_executor,  # noqa: E402
                                        jobqueue_cluster, on_case_comm, open_executor,
                                        parse_options)
from mefx.experiments.modes import QUICK  # noqa: E402
from mefx.experiments.sweep import (ERROR_FILE, RESULT_FILE, Case, Interrupted,  # noqa: E402
                                    interrupt_on_signals, run_cases)


def _called(params: dict, case_dir: Path) -> list[str]:
    """Leaves one file per call in ``params["calls"]`` (named after the case); returns what
    was in ``case_dir`` when the call started."""
    calls = Path(params["calls"])
    calls.mkdir(exist_ok=True)
    (calls / f"{case_dir.name}.{os.getpid()}.{uuid.uuid4().hex}").touch()
    return sorted(os.listdir(case_dir))


@on_case_comm
def laplace(params: dict, case_dir: Path) -> dict:
    """-Δu = 0 on the unit square (n × n, P1), u = 1 + x + a y on the boundary, solved by
    PETSc (CG + Jacobi to 1e-14) on :func:`case_comm`; returns ∫u, the largest nodal error
    against the exact u, the global dofs and the ranks. ``fail_on_rank``: that rank raises."""
    import numpy as np
    import ufl

    import dolfinx.fem.petsc

    comm = case_comm()
    found = _called(params, case_dir) if params.get("calls") and comm.rank == 0 else []
    if params.get("fail_on_rank") == comm.rank:
        raise ValueError(f"rank {comm.rank} refuses a = {params['a']}")
    a, n = params["a"], params["n"]
    mesh = dolfinx.mesh.create_unit_square(comm, n, n)
    V = dolfinx.fem.functionspace(mesh, ("Lagrange", 1))
    exact = dolfinx.fem.Function(V)
    exact.interpolate(lambda x: 1 + x[0] + a * x[1])
    mesh.topology.create_connectivity(1, 2)
    facets = dolfinx.mesh.exterior_facet_indices(mesh.topology)
    bc = dolfinx.fem.dirichletbc(exact, dolfinx.fem.locate_dofs_topological(V, 1, facets))
    u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
    zero = dolfinx.fem.Constant(mesh, 0.0)
    uh = dolfinx.fem.petsc.LinearProblem(
        ufl.inner(ufl.grad(u), ufl.grad(v)) * ufl.dx, zero * v * ufl.dx, bcs=[bc],
        petsc_options_prefix=f"laplace_{uuid.uuid4().hex[:6]}_",
        petsc_options={"ksp_type": "cg", "pc_type": "jacobi", "ksp_rtol": 1e-14,
                       "ksp_atol": 1e-15, "ksp_error_if_not_converged": True}).solve()
    owned = V.dofmap.index_map.size_local
    err = comm.allreduce(float(np.max(np.abs(uh.x.array[:owned] - exact.x.array[:owned]))),
                         op=__import__("mpi4py").MPI.MAX)
    integral = comm.allreduce(dolfinx.fem.assemble_scalar(dolfinx.fem.form(uh * ufl.dx)))
    (case_dir / "u.txt").write_text(f"{integral!r}\n")
    time.sleep(params.get("sleep", 0.0))
    return {"integral": integral, "max_error": err, "dofs": V.dofmap.index_map.size_global,
            "ranks": comm.size, "found": found, "pid": os.getpid()}


def wait_for(params: dict, case_dir: Path) -> dict:
    """x²; a case with ``params["gate"]`` waits (up to 60 s) until that file exists."""
    _called(params, case_dir)
    t0 = time.monotonic()
    while params.get("gate") and not Path(params["gate"]).exists() and time.monotonic() - t0 < 60:
        time.sleep(0.05)
    return {"y": params["x"] ** 2, "pid": os.getpid()}


def die_once(params: dict, case_dir: Path) -> dict:
    """x²; the first call of the case named in ``params["die"]`` leaves output behind and
    kills its worker process (as a lost node would) midway."""
    found = _called(params, case_dir)
    (case_dir / "partial.txt").write_text("half done")
    marker = Path(params["calls"]) / "died"
    if params.get("die") and not marker.exists():
        marker.touch()
        os._exit(9)
    return {"y": params["x"] ** 2, "found": found, "pid": os.getpid()}


def ncalls(calls: Path, key: str) -> int:
    return sum(1 for p in calls.iterdir() if p.name.rsplit(".", 2)[0] == key) if calls.exists() else 0


@pytest.fixture(autouse=True)
def watchdog():
    """A sweep that never ends (a lost task, a rank that never exits) must not hang the
    suite: after 300 s every thread's traceback is printed and the process ends."""
    import faulthandler

    faulthandler.dump_traceback_later(300, exit=True)
    yield
    faulthandler.cancel_dump_traceback_later()


@pytest.fixture(scope="module")
def cluster():
    """One cluster for the module's tests; its start and its close are watched as the
    tests are (the tests' watchdog is off between them)."""
    import faulthandler

    from distributed import LocalCluster

    faulthandler.dump_traceback_later(300, exit=True)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=":0") as c:
        faulthandler.cancel_dump_traceback_later()
        yield c
        faulthandler.dump_traceback_later(300, exit=True)
    faulthandler.cancel_dump_traceback_later()


@pytest.fixture
def dask_ex(cluster):
    """An executor on the cluster reached through its address (``--scheduler``)."""
    ex = dask_executor(Where(scheduler=cluster.scheduler_address))
    yield ex
    ex.shutdown(wait=True)
    ex.close()


def worker_pids(ex) -> set[int]:
    return set(ex.client.run(os.getpid).values())


def laplace_cases(tmp_path, values=(0.0, 0.5, 1.0, 2.0), **extra):
    return [Case(f"a={a:g}", {"a": a, "n": 6, "calls": str(tmp_path / "calls"), **extra})
            for a in values]


def stored(folder: Path, key: str) -> dict:
    return json.loads((folder / key / RESULT_FILE).read_text())


def test_a_dask_sweep_ends_equal_to_the_process_pools(tmp_path, dask_ex):
    """The same sweep through the reproductions' Context on a pool of 2 processes and on
    2 Dask workers: the same results (to the bit: the same solve in a fresh process), the
    same tallies (what results.json's ``sweeps`` and the report count), the same files;
    each against the closed form; the Dask cases ran in the cluster's worker processes."""
    cases = laplace_cases(tmp_path, sleep=0.3)
    pool = RenewingPool(2)
    try:
        by_pool = Context(tmp_path / "p", QUICK, pool, progress=False).sweep(
            cases, tmp_path / "p" / "runs", "laplace", fn=laplace)
    finally:
        pool.shutdown(wait=True)
    ctx = Context(tmp_path / "d", QUICK, dask_ex, progress=False)
    by_dask = ctx.sweep(cases, tmp_path / "d" / "runs", "laplace", fn=laplace)

    def drop(r):
        return {k: v for k, v in r.items() if k != "pid"}

    assert list(by_dask) == list(by_pool) == [c.key for c in cases]
    for c in cases:
        assert drop(by_dask[c.key]) == drop(by_pool[c.key])
        r = by_dask[c.key]
        assert r["integral"] == pytest.approx(1.5 + c.params["a"] / 2, abs=1e-12)
        assert r["max_error"] < 1e-11 and r["dofs"] == 49 and r["ranks"] == 1
        for side in ("p", "d"):
            s = stored(tmp_path / side / "runs", c.key)
            assert drop(s["result"]) == drop(by_dask[c.key]) and s["params"] == c.params
        assert ((tmp_path / "d" / "runs" / c.key / "u.txt").read_text()
                == (tmp_path / "p" / "runs" / c.key / "u.txt").read_text())
    counts = ("cases", "run_now", "skipped", "failed")
    assert ([ctx.tally["laplace"][k] for k in counts]
            == [by_pool.summary.total, by_pool.summary.done, 0, 0] == [4, 4, 0, 0])
    assert by_dask.summary.executor == "DaskExecutor" and by_dask.summary.workers == 2
    pids = {r["pid"] for r in by_dask.values()}
    assert pids <= worker_pids(dask_ex) and os.getpid() not in pids
    # a rerun on Dask reads every case back, as the pool's would
    again = run_cases(cases, laplace, tmp_path / "d" / "runs", executor=dask_ex, progress=False)
    assert (again.summary.skipped, again.summary.done) == (4, 0)
    assert all(ncalls(tmp_path / "calls", c.key) == 2 for c in cases)  # once per executor


def test_an_interrupted_dask_sweep_resumes_skipping_the_finished_cases(tmp_path, dask_ex):
    """SIGTERM while a cluster started for the sweep (--cluster local) runs it: Interrupted
    says 2 of 4 done, the cluster's workers (and the 2 cases stuck in them) are ended, no
    result.json for those; rerun on the other cluster, the 2 finished cases are skipped
    (never called again) and the 2 others start over, from empty folders."""
    folder, gate, calls = tmp_path / "sweep", tmp_path / "gate", tmp_path / "calls"
    cases = [Case(f"x={x}", {"x": x, "calls": str(calls), "gate": str(gate) if x >= 2 else None})
             for x in range(4)]

    def kill_when_two_are_done():
        t0 = time.monotonic()
        while time.monotonic() - t0 < 60 and not (
                all((folder / f"x={x}" / RESULT_FILE).exists() for x in (0, 1))
                and ncalls(calls, "x=2") + ncalls(calls, "x=3") == 2):
            time.sleep(0.05)
        os.kill(os.getpid(), signal.SIGTERM)

    killer = threading.Thread(target=kill_when_two_are_done)
    with interrupt_on_signals() as got:
        with pytest.raises(Interrupted) as info:
            with open_executor(Where(cluster="local", workers=2)) as ex:
                pids = worker_pids(ex)
                t0 = time.monotonic()
                killer.start()
                run_cases(cases, wait_for, folder, executor=ex, progress=False, label="toy")
    killer.join()
    assert time.monotonic() - t0 < 40                 # not the 60 s the stuck cases wait
    assert got["signum"] == signal.SIGTERM
    assert (info.value.done, info.value.total) == (2, 4)
    for pid in pids:                                   # the sweep's own workers are gone
        assert not Path(f"/proc/{pid}").exists() or \
            Path(f"/proc/{pid}/stat").read_text().split()[2] == "Z"
    assert not any((folder / f"x={x}" / RESULT_FILE).exists() for x in (2, 3))
    gate.touch()
    again = run_cases(cases, wait_for, folder, executor=dask_ex, progress=False)
    assert (again.summary.skipped, again.summary.done, again.summary.failed) == (2, 2, 0)
    assert [again[f"x={x}"]["y"] for x in range(4)] == [0, 1, 4, 9]
    assert [ncalls(calls, f"x={x}") for x in range(4)] == [1, 1, 2, 2]
    assert {again[f"x={x}"]["pid"] for x in (2, 3)} <= worker_pids(dask_ex)


def test_a_worker_killed_mid_case_reruns_it_and_the_sweep_completes(tmp_path, dask_ex):
    """A worker process dies midway through a case (its partial output left behind): Dask
    runs the case again on a live worker, which starts from an empty folder, and the sweep
    completes with every case done and no error recorded."""
    folder, calls = tmp_path / "sweep", tmp_path / "calls"
    cases = [Case(f"x={x}", {"x": x, "calls": str(calls), "die": x == 1}) for x in range(3)]
    before = worker_pids(dask_ex)
    res = run_cases(cases, die_once, folder, executor=dask_ex, progress=False)
    assert res.summary.ok and (res.summary.done, res.summary.failed) == (3, 0)
    assert [res[f"x={x}"]["y"] for x in range(3)] == [0, 1, 4]
    assert [ncalls(calls, f"x={x}") for x in range(3)] == [1, 2, 1]
    assert res["x=1"]["found"] == []                   # the rerun started clean
    assert not (folder / "x=1" / ERROR_FILE).exists()
    assert worker_pids(dask_ex) != before               # the dead worker was replaced


@pytest.mark.mpi
def test_each_case_an_mpi_job_of_two_ranks(tmp_path, dask_ex):
    """--ranks-per-case 2 on the Dask workers: each case runs on 2 MPI ranks (the mesh
    distributed over them) and gives the serial run's numbers; a case whose rank 1 raises
    fails alone, naming the rank and its error, and the good one beside it completes."""
    # one good case beside the bad one: both run at once (2 workers, an mpiexec each); a
    # second good case would launch a third job to check the same thing
    serial = run_cases(laplace_cases(tmp_path / "s", (0.5,)), laplace, tmp_path / "s",
                       workers=1, progress=False)
    cases = laplace_cases(tmp_path, (0.5,)) + [
        Case("bad", {"a": 1.0, "n": 6, "fail_on_rank": 1})]
    res = run_cases(cases, laplace, tmp_path / "m", executor=dask_ex, ranks_per_case=2,
                    progress=False)
    assert res.summary.ranks_per_case == 2 and (res.summary.done, res.summary.failed) == (1, 1)
    for key in ("a=0.5",):
        r, s = res[key], serial[key]
        assert (r["ranks"], s["ranks"]) == (2, 1) and r["dofs"] == s["dofs"] == 49
        assert r["integral"] == pytest.approx(s["integral"], abs=1e-12)
        assert r["max_error"] < 1e-11
        assert r["pid"] not in worker_pids(dask_ex)     # rank 0 was a process of its own
        assert r["found"] == []                          # the job's files are not in it
        assert not (tmp_path / "m" / f".{key}.mpi").exists()
        assert "mpiexec.log" in os.listdir(tmp_path / "m" / key)
    assert res["bad"]["error"].startswith("RuntimeError: rank 1 of 2: ValueError: rank 1 refuses")
    assert "refuses" in json.loads((tmp_path / "m" / "bad" / ERROR_FILE).read_text())["error"]


def comm_size(params: dict, case_dir: Path) -> dict:
    """The size of :func:`case_comm` (not marked on_case_comm)."""
    return {"ranks": case_comm().size}


@pytest.mark.mpi
def test_ranks_per_case_on_the_local_pool_and_an_unmarked_function(tmp_path, caplog):
    """--ranks-per-case 2 without Dask (open_executor: the local pool): the case runs on 2
    ranks; a case function not marked on_case_comm runs on 1, with a warning naming it."""
    with open_executor(Where(workers=1, ranks_per_case=2)) as pool:
        res = run_cases(laplace_cases(tmp_path, (1.0,)), laplace, tmp_path / "p",
                        executor=pool, progress=False)
        assert res["a=1"]["ranks"] == 2 and res.summary.ranks_per_case == 2
        assert res["a=1"]["integral"] == pytest.approx(2.0, abs=1e-12)
        with caplog.at_level("WARNING", logger="mefx.experiments.sweep"):
            plain = run_cases([Case("c", {})], comm_size, tmp_path / "u", executor=pool,
                              progress=False, label="toy")
    assert plain["c"]["ranks"] == 1 and plain.summary.ranks_per_case == 1
    assert any("comm_size" in r.getMessage() and "1 rank each, not 2" in r.getMessage()
               for r in caplog.records)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_bad_scheduler_address_fails_with_one_clear_line(tmp_path):
    """`mefx reproduce ... --scheduler` to a port where nothing listens, and to no address
    at all: exit 2, one line naming the option and the address, nothing written."""
    import dask
    from typer.testing import CliRunner

    from mefx.cli import app

    out = tmp_path / "out"
    port = free_port()
    for address, says in ((f"tcp://127.0.0.1:{port}", "no Dask scheduler answered within 1 s"),
                          ("nonsense", "not a scheduler address")):
        t0 = time.monotonic()
        with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
            r = CliRunner().invoke(app, ["reproduce", "baseline-cv", "--quick", "--scheduler",
                                         address, "--out", str(out)])
        assert r.exit_code == 2, r.output
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"mefx: error: --scheduler {address}: ")
        assert says in lines[0], lines
        assert time.monotonic() - t0 < 15
        assert not out.exists()


def test_workers_of_several_threads_are_refused(tmp_path):
    """A case needs a process of its own (PETSc is not thread-safe): a scheduler whose
    worker runs 2 threads is refused in one line; with 2 ranks per case (each case its own
    processes) it is used."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                      dashboard_address=":0") as c:
        with pytest.raises(ExecutorError, match=r"runs 2 threads.*--nthreads 1"):
            dask_executor(Where(scheduler=c.scheduler_address))
        ex = dask_executor(Where(scheduler=c.scheduler_address, ranks_per_case=2))
        assert ex.ranks_per_case == 2
        ex.close()


def test_the_sweep_flags_are_checked_and_a_batch_cluster_is_built(tmp_path):
    """The flags' bad combinations fail in one line naming the flag; --cluster slurm/pbs
    with options builds the job dask-jobqueue would submit (nothing is submitted here):
    cores // ranks-per-case worker processes per job, one case at a time each."""
    for kw, says in (({"ranks_per_case": 0}, "--ranks-per-case must be >= 1"),
                     ({"scheduler": "tcp://h:1", "cluster": "slurm"}, "exclude each other"),
                     ({"cluster": "sge"}, "--cluster must be one of local, slurm, pbs"),
                     ({"cluster_options": (("cores", 2),)}, "--cluster-option applies"),
                     ({"cluster": "local", "cluster_jobs": 2}, "--cluster-jobs applies"),
                     ({"launcher": "srun"}, "--launcher applies"),
                     ({"scheduler": "tcp://h:1", "workers": 2}, "--workers sizes")):
        with pytest.raises(ValueError, match=says):
            Where(**kw)
    with pytest.raises(ValueError, match="--cluster-option 'cores': expected KEY=VALUE"):
        parse_options(["cores"])
    opts = parse_options(["cores=12", "memory=16GB", "walltime=01:00:00", "account=abc",
                          'job_extra_directives=["--exclusive"]'])
    assert dict(opts)["cores"] == 12 and dict(opts)["job_extra_directives"] == ["--exclusive"]
    slurm = jobqueue_cluster(Where(cluster="slurm", cluster_jobs=3, ranks_per_case=2,
                                   cluster_options=opts))
    try:
        script = slurm.job_script()
    finally:
        slurm.close()
    for line in ("#SBATCH --cpus-per-task=12", "#SBATCH -A abc", "#SBATCH -t 01:00:00",
                 "#SBATCH --exclusive", "--nworkers 6 ", "--resources case=1"):
        assert line in script, script
    pbs = jobqueue_cluster(Where(cluster="pbs", cluster_options=parse_options(["cores=16",
                                                                                "memory=8GB"])))
    try:
        script = pbs.job_script()
    finally:
        pbs.close()
    assert "ncpus=16" in script and "--nworkers 16 " in script and "--nthreads 1 " in script
    with pytest.raises(ExecutorError, match="--cluster slurm: .*cores and memory.*--cluster-option"):
        jobqueue_cluster(Where(cluster="slurm"))
