"""A beat driven from Python: :class:`Beat` is the one coupled run
(:class:`mefx.coupling.Simulation`, its time loop, stops and checkpoint state) with the
ventricle's coupling (:class:`mefx.beat.coupling.VentricleCoupling`: Land 2017, the solid,
the circulation and the feedback; its module says what each step does) and the
repolarisation maps, and the observers that read a beat (:class:`BeatObserver`) after each
mechanics step. A beat runs in one call or in several (``run(until=...)``), is saved
(:meth:`Beat.save`) after any EP step and resumes (:meth:`Beat.load`) on any number of
ranks.
"""

from __future__ import annotations

import json
import math
import sys
import time
import weakref
from pathlib import Path
from typing import Callable, Protocol, Sequence

from mpi4py import MPI

from mefx import signals
from mefx.beat.coupling import VentricleCoupling, _Built          # noqa: F401 (re-exported)
from mefx.beat.setup import (COUPLINGS, CONTRACTIONS, EXCITATIONS, FEEDBACKS,  # noqa: F401
                             PAPER_TA_PEAK, SUPPORTS, TA_REFERENCE_KPA, TP06, BeatSetup,
                             default_circulation, stimuli, with_feedback)


class BeatObserver(Protocol):
    """What reads a beat as it runs (outputs, maps, checks), without being wired into the
    loop: ``start`` before the first step, ``after_mechanics`` after each accepted
    mechanics step (Steps 2–3 done, the solid at the step's pressure), ``finish`` once at
    the end, returning what goes into the run's result under the observer's ``name``."""

    name: str

    def start(self, beat: "Beat") -> None: ...

    def after_mechanics(self, beat: "Beat", state) -> None: ...

    def finish(self, beat: "Beat") -> dict | None: ...


def _reads_the_run(observer) -> bool:
    """Whether ``observer`` is one of the run's (``start(sim)``, ``after_step(sim)``,
    ``finish(sim)`` returning entries of the result, e.g.
    :class:`mefx.io.fields.FieldWriter`) rather than a :class:`BeatObserver`."""
    return not hasattr(observer, "after_mechanics")


class _BeatObservers:
    """The run's observer for the beat's own: the maps (every EP step), the run's
    observers passed to the beat (every EP step) and the :class:`BeatObserver` s (after
    each mechanics step), started once for the whole beat however many ``run`` calls it
    takes; the beat finishes them when it ends."""

    category = "analysis"

    def __init__(self, beat: "Beat", observers: Sequence[BeatObserver]):
        self._beat, self.observers, self.started = weakref.ref(beat), tuple(observers), False

    @property
    def beat(self) -> "Beat":
        return self._beat()

    def start(self, sim) -> None:
        if self.started:
            return
        self.started = True
        self.beat._start_maps()
        for o in self.observers:
            o.start(sim) if _reads_the_run(o) else o.start(self.beat)

    def after_step(self, sim) -> None:
        self.beat.maps.after_step(sim)
        coupling = self.beat.coupling
        for o in self.observers:
            if _reads_the_run(o):
                o.after_step(sim)
            elif coupling.stepped:
                o.after_mechanics(self.beat, coupling.circ_state)

    def finish(self, sim) -> dict:
        return {}


class Beat:
    """The coupled ventricle of ``setup``. :meth:`run` returns the record (per mechanics
    step: ``t_ms``, ``phase``, ``cavity_pressure_kPa``, ``cavity_volume_mL``, ..., the names
    of :mod:`mefx.io.names`) and the run's numbers. The coupling's public state (``solid``,
    ``record``, ``Ta``, ``lam``, ``meshes``, ...) reads through the beat. A
    :class:`~mefx.beat.biventricle.BiventricleSetup` runs the biventricle's coupling (its
    ``record`` the LV's, ``record_rv`` beside it). ``observers``: :class:`BeatObserver` s
    and the run's own observers (those without ``after_mechanics``, e.g. the field writer
    :class:`mefx.io.fields.FieldWriter`: every EP step, their ``finish`` entries merged
    into ``outputs``)."""

    def __init__(self, setup: BeatSetup, comm: MPI.Comm = MPI.COMM_WORLD,
                 progress: Callable[[str], None] | None = None,
                 observers: Sequence[BeatObserver] = ()):
        from mefx.analysis.maps import RepolarisationMaps
        from mefx.coupling import Simulation

        t0 = time.perf_counter()
        self.setup, self.comm, self.progress = setup, comm, progress
        self.observers = tuple(observers)
        build = getattr(setup, "build_coupling", None)   # a biventricle's (BiventricleSetup)
        self.coupling = build(comm, progress) if build is not None else \
            VentricleCoupling(setup, comm, progress)
        self.sim = Simulation(self.coupling.electro_setup(), comm, coupling=self.coupling)
        ionic = self.coupling.ionic
        self.maps = RepolarisationMaps(-40.0, -40.0, ionic.initial_values[ionic.potential])
        self._observed = _BeatObservers(self, self.observers)
        self.stopped = None
        self.wall_s = 0.0
        self._finished = None
        self.setup_s = time.perf_counter() - t0

    def __getattr__(self, name):
        if name == "coupling":                        # not yet built
            raise AttributeError(name)
        return getattr(self.coupling, name)

    @property
    def done(self) -> bool:
        """The beat has reached its duration or stopped."""
        return self.stopped is not None or self.coupling.done

    def run(self, until: float | None = None, checkpoint=None) -> dict:
        """Run the beat to its duration, or (``until``, ms) to the first mechanics step at
        or after that time: a beat to go on by another run() or to be saved
        (:meth:`save`) and resumed in another Beat (:meth:`load`). The maps and the
        observers' results come with the call that ends the beat.

        SIGINT/SIGTERM (:func:`mefx.signals.stop_on_signals`, all ranks agreeing) stop it
        after the EP step in progress (before the first one where a ``stop_on_signals``
        block around the Beat's construction recorded the signal there): the beat is saved
        to the folder ``checkpoint`` (:meth:`save`, a previous save there replaced;
        :meth:`load` continues it) with ``stopped.json`` beside it, rank 0 says one line on
        stderr, and :class:`mefx.signals.RunInterrupted` is raised, its ``summary`` this
        call's result with ``stopped`` of kind ``signal``. Uncaught, it ends the program
        with status 128 + the signal and no traceback. ``checkpoint`` None: the stop is
        recorded and said, nothing is saved."""
        with signals.stop_on_signals():
            return self._run(until, checkpoint)

    def _run(self, until, checkpoint) -> dict:
        s, sim = self.setup, self.sim
        end = s.duration
        if until is not None:
            end = min(end, math.ceil(until / s.dt_mech - 1e-9) * s.dt_mech)
        if self.stopped is None and not self.coupling.done:
            summary = sim.run(end, [self._observed])
            self.wall_s += summary["wall_s"]
            if sim.stopped is not None:
                st = sim.stopped
                self.stopped = {"kind": st.kind, "t_ms": st.t,
                                "phase": getattr(st, "phase", self.coupling.circ_state.phase),
                                "message": str(st)}
                self.coupling._say(f"{self.coupling.label} {s.feedback}: stopped: {st}")
            elif sim.interrupted:
                self._interrupted(sim.interrupted, checkpoint)
        if self.done and self._finished is None:
            maps = self.maps.finish(sim)
            outputs = {}
            for o in self.observers:
                outputs.update(o.finish(sim) if _reads_the_run(o) else {o.name: o.finish(self)})
            self._finished = (maps, outputs)
        maps, outputs = self._finished or ({}, {})
        return self._result(self.stopped, maps, outputs)

    def _interrupted(self, signum: int, checkpoint) -> None:
        """A stop asked for by a signal, after an EP step: save, record, say, raise
        (:meth:`run`). Collective."""
        import shutil

        state = self.coupling.circ_state
        stopped = signals.stopped_record(
            signum, self.sim.t, self.sim.n, mechanics_steps=len(self.record) - 1,
            phase=state.phase, wall_s=self.wall_s + self.setup_s,
            checkpoint=None if checkpoint is None else str(checkpoint))
        if checkpoint is not None:
            folder = Path(checkpoint)
            new = folder.with_name(folder.name + ".new")
            self.save(new)
            if self.comm.rank == 0:
                (new / "stopped.json").write_text(json.dumps(stopped, indent=1) + "\n")
                if folder.is_dir():
                    shutil.rmtree(folder)
                new.rename(folder)
            self.comm.barrier()
        how = (f"checkpoint in {checkpoint} (Beat.load continues it)" if checkpoint is not None
               else "nothing saved (Beat.run(checkpoint=...) saves it)")
        if self.comm.rank == 0:
            print(f"mefx: lv-beat {self.setup.feedback} {stopped['message']} "
                  f"({state.phase}); {how}", file=sys.stderr, flush=True)
        raise signals.RunInterrupted(signum, self.sim.t, checkpoint is not None,
                                     self._result(stopped, {}, {}))

    def _result(self, stopped, maps: dict, outputs: dict) -> dict:
        s, sim, c = self.setup, self.sim, self.coupling
        wall = self.wall_s
        steps = max(sim.n, 1)
        ep = sum(v for k, v in sim.timings.total.items() if k in ("reaction", "ep_solve"))
        return {"setup": s.describe(), "record": c.record, "stopped": stopped,
                "wall_s": wall, "setup_s": self.setup_s, "ep_steps": sim.n,
                "mechanics_steps": len(c.record) - 1, "solid_solves": c.solves,
                "newton_iterations": c.newton_iterations,
                "fallbacks": c.fallbacks, "split_s": {"ep": ep, **c.timings},
                "ms_per_ep_step": 1e3 * wall / steps, "maps": maps.get("maps"),
                "dofs": {"ep": sim.V.dofmap.index_map.size_global, "solid": c.solid.dofs},
                "outputs": outputs}

    # -- checkpoints: the run's own (mefx.io.checkpoint) ---------------------------------
    def fingerprint(self) -> str:
        """What a resumed beat must share with the saved one (all but its duration)."""
        from mefx.io import checkpoint

        described = self.setup.describe()
        described.pop("duration_ms")
        return checkpoint.fingerprint(described)

    def save(self, folder) -> None:
        """The run's checkpoint in ``folder`` (:class:`mefx.io.checkpoint.Checkpointer`, as
        ``mefx run`` writes it: ``checkpoint/step-<n>`` and ``meta.json``, the older step
        removed): the EP, the coupling's state and the maps'. Collective."""
        from mefx.io.checkpoint import Checkpointer

        self._start_maps()
        if getattr(self, "_checkpointer", None) is None or self._checkpointer.root != Path(folder):
            self._checkpointer = Checkpointer(Path(folder), self.setup.duration,
                                              self.fingerprint(), [self.maps])
            self._checkpointer.root = Path(folder)
            self._checkpointer.start(self.sim)
        self._checkpointer.wall_before = self.setup_s + self.wall_s
        self._checkpointer.write(self.sim)

    def load(self, folder) -> float:
        """Go on from the checkpoint :meth:`save` (or ``mefx run``) wrote in ``folder``,
        on any number of ranks; returns its time (ms). Collective."""
        from mefx.io import checkpoint

        self._start_maps()
        meta, states = checkpoint.restore(self.sim, Path(folder), self.fingerprint())
        states([self.maps])
        return float(meta["t_ms"])

    def _start_maps(self) -> None:
        """The maps exist before the first step, so a beat saved or loaded before it has
        them (the observers start with the first run)."""
        if not hasattr(self.maps, "_stage"):
            self.maps.start(self.sim)

    def close(self) -> None:
        self.sim.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
