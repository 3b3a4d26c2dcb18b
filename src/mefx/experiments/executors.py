"""Where a sweep's cases run: the executor behind :func:`mefx.experiments.sweep.run_cases`.

The sweep engine keeps the case folders, the resumption and the report; an executor only
decides where ``_run_case`` is called. :class:`Where` names one:

* the local process pool (the default, :func:`mefx.experiments.context.session_executor`:
  ``workers`` spawned processes, or serially with ``workers=1``, or the ranks of an
  ``mpiexec`` launch);
* Dask distributed (``pip install 'mefx[dask]'``): a :class:`distributed.Client` to a
  running scheduler (``scheduler="tcp://HOST:PORT"``, or the path of a scheduler file
  written by ``dask scheduler --scheduler-file``), or a cluster started for the sweep and
  closed after it (``cluster="slurm"`` / ``"pbs"`` through dask-jobqueue, one batch job
  per ``cluster_jobs``; ``"local"``: a :class:`distributed.LocalCluster` of ``workers``
  processes here). Each Dask worker process runs one case at a time: a case builds PETSc
  objects, which are not thread-safe, so the workers of a running scheduler must have one
  thread each (``dask worker ADDR --nthreads 1 --nworkers N``); those of a cluster started
  here get a resource ``case=1`` that every case asks for. A worker that dies mid-case (a
  node lost, a job's wall time) takes the case with it and Dask runs it again elsewhere
  (up to ``distributed.scheduler.allowed-failures`` times); the case starts from an empty
  folder but for its ``resume/``, as in any rerun.

Any of them can run each case as an MPI job of ``ranks_per_case`` ranks
(:class:`MPIRanks`): the process that holds the case launches
``mpiexec -n k python -m mefx.experiments.executors SPOOL`` and waits for it; every rank
calls ``fn(params, case_dir)``, in which :func:`case_comm` is ``MPI.COMM_WORLD`` of those
k ranks (elsewhere ``MPI.COMM_SELF``), and rank 0's return value is the case's result.
Only a case function marked :func:`on_case_comm` (the scenario runs of the reproductions,
:func:`mefx.experiments.cases.run`) is run so; any other one keeps running in the worker.
The bookkeeping (``result.json``, ``error.json``) stays in the process that launched it.

Interrupted (SIGINT/SIGTERM): the cases not started are cancelled; a pool's workers, and a
cluster started here, are ended. Dask cannot stop a task already running on a scheduler
it did not start: those cases finish there (and write their ``result.json``), so wait for
them, or restart the workers, before rerunning the same folder.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import json
import os
import pickle
import shlex
import shutil
import socket
import subprocess
import sys
import threading
import time
import traceback
import uuid
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from mpi4py import MPI

__all__ = ["Where", "MPIRanks", "DaskExecutor", "open_executor", "case_comm", "on_case_comm",
           "CASE_COMM_ENV",
           "CLUSTERS", "ExecutorError"]

CASE_COMM_ENV = "MEFX_CASE_COMM"
"""Set to ``world`` in the ranks of an :class:`MPIRanks` case: :func:`case_comm` is then
``MPI.COMM_WORLD``."""

CLUSTERS = ("local", "slurm", "pbs")
"""The clusters a sweep can start for itself (``Where.cluster``)."""

RESOURCE = "case"
"""The Dask worker resource a case asks for (one per worker on a cluster started here)."""

LOG_FILE = "mpiexec.log"
"""What an :class:`MPIRanks` case's ranks printed, kept in its folder."""

_SPOOL = ".mpi"


class ExecutorError(RuntimeError):
    """An executor that cannot be set up: a scheduler that does not answer, a cluster that
    cannot be built. Its message is one line naming the option."""


def on_case_comm(fn):
    """Marks a case function that builds on :func:`case_comm` (and so can run on the k
    ranks of :class:`MPIRanks`); a sweep with ``ranks_per_case`` > 1 runs any other one
    in the worker itself, with a warning (on k ranks each would run the whole case)."""
    fn.on_case_comm = True
    return fn


def case_comm() -> MPI.Comm:
    """The communicator a case function builds its meshes and solvers on: the k ranks of an
    :class:`MPIRanks` case, else ``MPI.COMM_SELF`` (a pool process, a Dask worker, a worker
    rank of an ``mpiexec`` sweep, where ``COMM_WORLD`` also holds the others)."""
    return MPI.COMM_WORLD if os.environ.get(CASE_COMM_ENV) == "world" else MPI.COMM_SELF


# ------------------------------------------------------------------- where: the options


def _option_value(text: str):
    """``KEY=VALUE``'s value: a TOML value where it reads as one (``4``, ``true``,
    ``["--exclusive"]``, ``"a b"``), else the text itself (``2GB``, ``01:00:00``)."""
    import tomllib

    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_options(items) -> tuple[tuple[str, object], ...]:
    """``("cores=16", "memory=64GB", ...)`` as ``(("cores", 16), ("memory", "64GB"), ...)``;
    ValueError naming ``--cluster-option`` on an item without ``=``."""
    out = []
    for item in items or ():
        key, sep, value = str(item).partition("=")
        key = key.strip().replace("-", "_")
        if not sep or not key.isidentifier():
            raise ValueError(f"--cluster-option {item!r}: expected KEY=VALUE (e.g. cores=16)")
        out.append((key, _option_value(value.strip())))
    return tuple(out)


@dataclass(frozen=True)
class Where:
    """Where a sweep's cases run (the CLI's ``--workers``, ``--scheduler``, ``--cluster``,
    ``--cluster-jobs``, ``--cluster-option``, ``--ranks-per-case``).

    ``workers``: processes of the local pool (default: the cores, divided by
    ``ranks_per_case``), or of ``cluster="local"``. ``scheduler``: a Dask scheduler's
    address (``tcp://HOST:PORT``, ``HOST:PORT``) or the path of its scheduler file.
    ``cluster``: one of :data:`CLUSTERS`, started for the sweep. ``cluster_jobs``: batch
    jobs of a SLURM/PBS cluster. ``cluster_options``: keyword arguments of
    ``dask_jobqueue.SLURMCluster``/``PBSCluster`` (``cores``, ``memory``, ``walltime``,
    ``queue``, ``account``, ``job_extra_directives``, ...; ``processes`` defaults to
    ``cores // ranks_per_case``: one worker per case that fits the job). ``ranks_per_case``:
    MPI ranks of each case (1: the case runs in the worker itself). ``launcher``: the
    command that starts those ranks (default: the ``mpiexec`` beside the interpreter; e.g.
    ``"srun --mpi=pmix"``), given ``-n k`` and the program. ``connect_timeout_s``: how long
    to wait for a scheduler (default Dask's ``distributed.comm.timeouts.connect``)."""

    workers: int | None = None
    scheduler: str | None = None
    cluster: str | None = None
    cluster_jobs: int = 1
    cluster_options: tuple[tuple[str, object], ...] = ()
    ranks_per_case: int = 1
    launcher: tuple[str, ...] | None = None
    connect_timeout_s: float | None = None

    def __post_init__(self):
        if self.workers is not None and self.workers < 1:
            raise ValueError(f"--workers must be >= 1, got {self.workers}")
        if self.ranks_per_case < 1:
            raise ValueError(f"--ranks-per-case must be >= 1, got {self.ranks_per_case}")
        if self.scheduler is not None and self.cluster is not None:
            raise ValueError("--scheduler and --cluster exclude each other: the one names a "
                             "running scheduler, the other starts one")
        if self.scheduler is not None and not str(self.scheduler).strip():
            raise ValueError("--scheduler is empty: give tcp://HOST:PORT or a scheduler file")
        if self.cluster is not None and self.cluster not in CLUSTERS:
            raise ValueError(f"--cluster must be one of {', '.join(CLUSTERS)}, got {self.cluster!r}")
        if self.launcher is not None:
            if isinstance(self.launcher, str):
                object.__setattr__(self, "launcher", tuple(shlex.split(self.launcher)))
            if not self.launcher:
                raise ValueError("--launcher is empty: give the command that starts MPI ranks")
            if self.ranks_per_case == 1:
                raise ValueError("--launcher applies to --ranks-per-case k > 1 only")
        if self.cluster_jobs < 1:
            raise ValueError(f"--cluster-jobs must be >= 1, got {self.cluster_jobs}")
        if self.cluster not in ("slurm", "pbs"):
            if self.cluster_options:
                raise ValueError("--cluster-option applies to --cluster slurm or pbs only")
            if self.cluster_jobs != 1:
                raise ValueError("--cluster-jobs applies to --cluster slurm or pbs only")
        if self.workers is not None and (self.scheduler or self.cluster in ("slurm", "pbs")):
            raise ValueError("--workers sizes the local pool or --cluster local; a scheduler's "
                             "workers are its own (--cluster-jobs, --cluster-option processes=)")
        object.__setattr__(self, "cluster_options", tuple(
            (str(k), v) for k, v in (self.cluster_options.items()
                                     if isinstance(self.cluster_options, Mapping)
                                     else self.cluster_options)))

    @property
    def dask(self) -> bool:
        return self.scheduler is not None or self.cluster is not None

    @property
    def options(self) -> dict:
        return dict(self.cluster_options)


# ----------------------------------------------------------- each case an MPI job of k ranks


def default_launcher() -> list[str]:
    """The ``mpiexec`` beside the interpreter (the venv's), else the one on the PATH."""
    here = Path(sys.executable).parent / "mpiexec"
    if here.exists():
        return [str(here)]
    found = shutil.which("mpiexec")
    if not found:
        raise ExecutorError("--ranks-per-case: no mpiexec beside the interpreter or on the "
                            "PATH; name a launcher (e.g. srun)")
    return [found]


_MPI_ENV_PREFIXES = ("PMI_", "PMIX_", "HYDRA_", "HYDI_", "OMPI_", "MPIEXEC_", "I_MPI_HYDRA")


def _child_env() -> dict:
    """The launching process's environment less its own MPI launch's variables (a pool
    process is an MPI singleton; a worker of an ``mpiexec`` launch must not pass its PMI
    ones on), plus :data:`CASE_COMM_ENV`."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(_MPI_ENV_PREFIXES)}
    env[CASE_COMM_ENV] = "world"
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


@dataclass(frozen=True)
class MPIRanks:
    """A case function run as an MPI job: ``self(params, case_dir)`` launches ``ranks``
    ranks (``launcher -n ranks python -m mefx.experiments.executors SPOOL``) that each call
    ``fn(params, case_dir)`` with :func:`case_comm` their ``COMM_WORLD``, waits for them and
    returns rank 0's result; a rank that raises ends the job and its error is raised here
    (:class:`RuntimeError`, the rank's traceback in the message's last lines). The job's
    files (the pickled ``fn``, the params, rank 0's result) go in ``.KEY.mpi/`` beside the
    case's folder, which ``fn`` gets empty as ever, and are removed after; what the ranks
    printed is kept in ``case_dir/mpiexec.log``. The launched job watches the process
    that launched it and ends itself when that one is gone (a pool terminated, a Dask
    worker lost)."""

    fn: Callable
    ranks: int
    launcher: tuple[str, ...] = ()

    def __call__(self, params: dict, case_dir) -> dict:
        case_dir = Path(case_dir)
        spool = case_dir.parent / f".{case_dir.name}{_SPOOL}"     # the case's folder stays empty
        shutil.rmtree(spool, ignore_errors=True)
        spool.mkdir(parents=True)
        (spool / "fn.pkl").write_bytes(pickle.dumps(self.fn))
        (spool / "job.json").write_text(json.dumps({
            "params": params, "case_dir": str(case_dir.resolve()), "sys_path": sys.path,
            "parent_pid": os.getpid(), "parent_host": socket.gethostname()}))
        cmd = [*(self.launcher or default_launcher()), "-n", str(self.ranks), sys.executable,
               "-m", "mefx.experiments.executors", str(spool.resolve())]
        try:
            with open(spool / LOG_FILE, "wb") as log:
                rc = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL, env=_child_env()).returncode
            with contextlib.suppress(OSError):
                shutil.move(spool / LOG_FILE, case_dir / LOG_FILE)
            return self._outcome(spool, rc, case_dir / LOG_FILE)
        finally:
            shutil.rmtree(spool, ignore_errors=True)

    def _outcome(self, spool: Path, rc: int, log: Path) -> dict:
        out = spool / "out.json"
        if rc == 0 and out.is_file():
            return json.loads(out.read_text())
        errors = sorted(spool.glob("error-*.json"), key=lambda p: int(p.stem.split("-")[1]))
        if errors:
            e = json.loads(errors[0].read_text())
            raise RuntimeError(f"rank {e['rank']} of {self.ranks}: {e['error']}\n{e['traceback']}")
        try:
            tail = [ln for ln in log.read_text(errors="replace").splitlines() if ln.strip()][-5:]
        except OSError:
            tail = []
        raise RuntimeError(f"{self.ranks} MPI ranks exited with {rc} and no result"
                           + (": " + " | ".join(tail) if tail else ""))


def _watch_parent(pid: int, host: str) -> None:
    """In rank 0 of an :class:`MPIRanks` job: end the job (the launcher then ends the
    other ranks) once the process that launched it is gone."""
    if host != socket.gethostname():
        return

    def watch():
        while True:
            time.sleep(1.0)
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                os._exit(143)
            except PermissionError:
                pass

    threading.Thread(target=watch, daemon=True, name="mefx-parent-watch").start()


def _json_default(obj):
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"Object of type {type(obj).__name__} is not JSON serializable")


def _child_main(spool: str) -> int:
    """A rank of an :class:`MPIRanks` case (``python -m mefx.experiments.executors SPOOL``)."""
    from mefx import signals

    spool = Path(spool)
    job = json.loads((spool / "job.json").read_text())
    for p in reversed(job["sys_path"]):
        if p not in sys.path:
            sys.path.insert(0, p)
    comm = MPI.COMM_WORLD
    signals.leave_to_the_parent()          # the launching process ends the job
    if comm.rank == 0:
        _watch_parent(job["parent_pid"], job["parent_host"])
    try:
        fn = pickle.loads((spool / "fn.pkl").read_bytes())
        result = fn(job["params"], Path(job["case_dir"]))
        if comm.rank == 0:
            if not isinstance(result, Mapping):
                raise TypeError(f"fn returned {type(result).__name__}, not a dict")
            text = json.dumps(dict(result), default=_json_default)
            tmp = spool / f"out.json.{os.getpid()}.tmp"
            tmp.write_text(text)
            tmp.replace(spool / "out.json")
    except BaseException as exc:  # noqa: BLE001 (a rank's end, whatever it was, is recorded)
        (spool / f"error-{comm.rank}.json").write_text(json.dumps({
            "rank": comm.rank, "error": f"{type(exc).__name__}: {exc}",
            "traceback": "".join(traceback.format_exception(exc))}))
        sys.stdout.flush()
        if comm.size > 1:
            comm.Abort(1)                  # the other ranks would wait in a collective
        return 1
    return 0


# ------------------------------------------------------------------------------ Dask


def _dask():
    try:
        import distributed
    except ImportError:
        raise ExecutorError("--scheduler/--cluster need Dask: pip install 'mefx[dask]' "
                            "(dask[distributed], dask-jobqueue)") from None
    return distributed


class DaskExecutor(cf.Executor):
    """A :class:`concurrent.futures.Executor` on a :class:`distributed.Client`: each
    ``submit`` is one Dask task (``pure=False``: a case resubmitted runs again, never a
    cached result), keyed ``mefx-<case key>-<random>`` (the dashboard shows which case
    runs where), asking for the resource ``case=1`` where ``resources`` is set (a cluster
    started here). ``cluster``: the cluster started for the sweep, closed with the
    executor. ``ranks_per_case`` is read by :func:`~mefx.experiments.sweep.run_cases`."""

    def __init__(self, client, cluster=None, ranks_per_case: int = 1, resources: bool = False,
                 planned_workers: int | None = None, launcher: tuple[str, ...] | None = None):
        self.client, self.cluster = client, cluster
        self.ranks_per_case, self.launcher = ranks_per_case, launcher
        self._resources = {RESOURCE: 1} if resources else None
        self._planned = planned_workers
        self._inner = client.get_executor(pure=False)

    @property
    def _max_workers(self) -> int | None:
        """The workers there are now (or, for a batch cluster whose jobs have not started,
        the ones asked for): the sweep's estimate of the time left uses it."""
        try:
            now = len(_workers(self.client))
        except Exception:  # noqa: BLE001
            now = 0
        return max(now, self._planned or 0) or None

    @property
    def address(self) -> str:
        return self.client.scheduler.address

    def describe(self) -> str:
        """How the cases ran, in a reader's words (the results and the report say it)."""
        n = self._max_workers
        where = ("a cluster started for the sweep" if self.cluster is not None
                 else f"the scheduler at {self.address}")
        ranks = f", {self.ranks_per_case} MPI ranks per case" if self.ranks_per_case > 1 else ""
        return f"{n or 'the'} Dask workers of {where}{ranks}"

    def submit(self, fn, /, *args, **kwargs):
        name = args[1] if len(args) > 1 and isinstance(args[1], str) else getattr(fn, "__name__", "task")
        extra = {"key": f"mefx-{name}-{uuid.uuid4().hex[:8]}"}
        if self._resources:
            extra["resources"] = self._resources
        return self._inner.submit(fn, *args, **kwargs, **extra)

    def terminate(self) -> None:
        """Cancels what has not run; a cluster started here is closed (its workers, and the
        cases they ran, ended). On a scheduler of its own the running tasks finish there."""
        with contextlib.suppress(Exception):
            self.client.cancel(list(self._inner._futures), force=True)
        self.close()

    def shutdown(self, wait=True, *, cancel_futures=False):
        if cancel_futures:
            with contextlib.suppress(Exception):
                self.client.cancel(list(self._inner._futures), force=True)
        self._inner.shutdown(wait=wait)

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.client.close()
        if self.cluster is not None:
            with contextlib.suppress(Exception):
                self.cluster.close()


def _timeout(where: Where) -> float:
    import dask
    from dask.utils import parse_timedelta

    if where.connect_timeout_s is not None:
        return float(where.connect_timeout_s)
    return float(parse_timedelta(dask.config.get("distributed.comm.timeouts.connect"), "s"))


def connect(where: Where):
    """A Client to ``where.scheduler`` (an address or a scheduler file), or ExecutorError
    in one line naming ``--scheduler``."""
    distributed = _dask()
    address = str(where.scheduler).strip()
    timeout = _timeout(where)
    path = Path(address)
    try:
        if "://" not in address and path.suffix == ".json":
            if not path.is_file():
                raise ExecutorError(f"--scheduler {address}: no such scheduler file")
            client = distributed.Client(scheduler_file=str(path), timeout=timeout)
        else:
            client = distributed.Client(address, timeout=timeout)
    except ExecutorError:
        raise
    except (ValueError, TypeError) as exc:
        raise ExecutorError(f"--scheduler {address}: not a scheduler address "
                            f"({' '.join(str(exc).split())}): give tcp://HOST:PORT or a "
                            "scheduler file") from None
    except (OSError, TimeoutError) as exc:
        why = " ".join(str(exc).split()) or type(exc).__name__
        raise ExecutorError(f"--scheduler {address}: no Dask scheduler answered within "
                            f"{timeout:g} s ({type(exc).__name__}: {why})") from None
    return client


def _workers(client) -> dict:
    """The scheduler's workers, all of them (newer Dask lists only the first few unless
    asked for all)."""
    try:
        return client.scheduler_info(n_workers=-1)["workers"]
    except TypeError:                       # a Dask without n_workers
        return client.scheduler_info()["workers"]


def _check_threads(client, address: str, ranks: int) -> None:
    threads = {w.get("name", a): w.get("nthreads", 1) for a, w in _workers(client).items()}
    many = {k: n for k, n in threads.items() if n > 1}
    if many and ranks == 1:
        client.close()
        name, n = next(iter(many.items()))
        raise ExecutorError(f"--scheduler {address}: worker {name} runs {n} threads; a case "
                            "needs a process of its own (PETSc is not thread-safe): start the "
                            "workers with `dask worker ADDR --nthreads 1 --nworkers N`")


def jobqueue_cluster(where: Where):
    """The dask-jobqueue cluster ``where`` asks for (not yet scaled: no job submitted).
    ``processes`` defaults to ``cores // ranks_per_case``; each worker gets the resource
    ``case=1``, so it runs one case at a time whatever its threads."""
    _dask()
    try:
        import dask_jobqueue
    except ImportError:
        raise ExecutorError("--cluster slurm/pbs needs dask-jobqueue: pip install 'mefx[dask]'") from None
    cls = {"slurm": dask_jobqueue.SLURMCluster, "pbs": dask_jobqueue.PBSCluster}[where.cluster]
    kw = where.options
    k = where.ranks_per_case
    cores = kw.get("cores")
    if isinstance(cores, int) and "processes" not in kw:
        if cores < k:
            raise ExecutorError(f"--cluster-option cores={cores}: fewer cores per job than "
                                f"--ranks-per-case {k}")
        kw["processes"] = cores // k
    kw["worker_extra_args"] = [*kw.get("worker_extra_args", ()), "--resources", f"{RESOURCE}=1"]
    try:
        return cls(**kw)
    except (ValueError, TypeError, KeyError) as exc:
        raise ExecutorError(f"--cluster {where.cluster}: {' '.join(str(exc).split())} "
                            "(give it with --cluster-option KEY=VALUE)") from None


def dask_executor(where: Where) -> DaskExecutor:
    """The :class:`DaskExecutor` ``where`` names (connected, its cluster started)."""
    distributed = _dask()
    if where.scheduler is not None:
        client = connect(where)
        _check_threads(client, where.scheduler, where.ranks_per_case)
        return DaskExecutor(client, ranks_per_case=where.ranks_per_case, launcher=where.launcher)
    if where.cluster == "local":
        n = where.workers or max(1, (os.cpu_count() or 1) // where.ranks_per_case)
        cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True)
        return DaskExecutor(distributed.Client(cluster), cluster, where.ranks_per_case,
                            planned_workers=n, launcher=where.launcher)
    cluster = jobqueue_cluster(where)
    try:
        cluster.scale(jobs=where.cluster_jobs)
        client = distributed.Client(cluster)
    except Exception as exc:
        with contextlib.suppress(Exception):
            cluster.close()
        raise ExecutorError(f"--cluster {where.cluster}: could not submit the jobs "
                            f"({type(exc).__name__}: {' '.join(str(exc).split())})") from None
    per_job = getattr(getattr(cluster, "_dummy_job", None), "worker_processes", None)
    return DaskExecutor(client, cluster, where.ranks_per_case, resources=True,
                        planned_workers=(per_job or 1) * where.cluster_jobs,
                        launcher=where.launcher)


@contextlib.contextmanager
def open_executor(where: Where | None):
    """What a session's sweeps run on (the executor :class:`~mefx.experiments.context.Context`
    holds): :func:`~mefx.experiments.context.session_executor` for the local pool (None:
    serially; :data:`~mefx.experiments.context.WORKER_RANK` on a rank that only serves
    cases), or a :class:`DaskExecutor`. Left by an exception (an interruption), the running
    cases are ended where they can be (:meth:`DaskExecutor.terminate`)."""
    from mefx.experiments.context import RenewingPool, session_executor

    where = where or Where()
    k = where.ranks_per_case
    if k > 1 and MPI.COMM_WORLD.size > 1:
        raise ExecutorError("--ranks-per-case: not under mpiexec (a rank cannot launch ranks "
                            "of its own); use the pool, --scheduler or --cluster")
    if where.dask:
        if MPI.COMM_WORLD.size > 1:
            raise ExecutorError("--scheduler/--cluster: run mefx as one process, not under mpiexec")
        ex = dask_executor(where)
        try:
            yield ex
        except BaseException:
            ex.terminate()
            raise
        ex.shutdown(wait=True)
        ex.close()
        return
    if k == 1:
        with session_executor(where.workers) as pool:
            yield pool
        return
    pool = RenewingPool(where.workers or max(1, (os.cpu_count() or 1) // k))
    pool.ranks_per_case, pool.launcher = k, where.launcher
    try:
        yield pool
    except BaseException:
        pool.terminate()
        raise
    pool.shutdown(wait=True, cancel_futures=True)


if __name__ == "__main__":
    sys.exit(_child_main(sys.argv[1]))
