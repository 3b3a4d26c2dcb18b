"""Restitution runs (docs: restitution): one cell or a cable paced by an S1–S2 or a
dynamic protocol (:mod:`mefx.analysis.restitution`), one sweep case per interval, so that a
rerun skips the finished points (:mod:`mefx.experiments.sweep`).

- *Cell*: any cell model (a Fenton–Karma preset on its hand-written kernel, or any
  ``.ode``) advanced by its own reaction step — the kernel the tissue uses — at ``dt``
  (:func:`pace`).
- *Cable*: a thin slab (:class:`~mefx.analysis.restitution.Cable`) paced by a strip at its
  left edge, run by :class:`mefx.coupling.Simulation` with probes at the two CV points
  and at the far end; unloaded, or under a static loading of the paper with SAD and SAC
  (``loading``/``case``, as ``mefx cv``).

S1–S2: the S1 train up to the last S1 is one case (``prefix``); every S2 case starts from
its state there (the cell's states as numbers; the cable's as a checkpoint,
:mod:`mefx.experiments.prefix`) and runs the last S1 and its S2. Dynamic: one case per BCL,
from rest.

The pulse, unless given: twice the cell's capture amplitude at rest (the smallest
amplitude of a pulse of the given duration that elicits an action potential, found by
bisection to 0.5 %; *elicits* there: 20 ms after the pulse the potential still stands at
least half as far above rest as at the pulse's end), five times it in a cable (the strip's
electrotonic load). The activation threshold, unless given: halfway between rest and the
peak of the cell's action potential from rest under that pulse.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from mefx.analysis import restitution as rs
from mefx.analysis.restitution import Cable, Dynamic, ProtocolError, Pulse, S1S2
from mefx.io import atomic

CELL_DT_MS = 0.01
CABLE_DT_MS = 0.05
CELL_PULSE_FACTOR = 2.0
CABLE_PULSE_FACTOR = 5.0
PULSE_MS = 2.0
PREFIX = "prefix"


# ----------------------------------------------------------------------- the cell


def load_model(name: str, potential: str | None = None):
    """A Fenton–Karma preset (``paper``, ``fk1998-br``, …) or an ``.ode`` (a built-in name
    such as ``tentusscher-panfilov-2006-epi``, or a path)."""
    from mefx import ionic
    from mefx.cells.ode import CellModelError, OdeModel, builtin_models

    if name in ionic.PRESETS:
        if potential not in (None, "u"):
            raise ProtocolError("potential", f"the Fenton-Karma kernel's potential is u, not {potential!r}")
        return ionic.preset(name)
    try:
        return OdeModel.load(name, potential or "V")
    except CellModelError as e:
        known = ", ".join([*ionic.PRESETS, *builtin_models()])
        raise ProtocolError("model", f"{e} (Fenton-Karma presets and built-in models: {known})") from None


def pace(model, state: dict | None, n0: int, n1: int, dt: float, starts, pulse: Pulse,
         step=None) -> tuple[np.ndarray, np.ndarray, dict]:
    """One cell from step n0 (t = n0 dt, in ``state``: name → value; None: the model's
    initial state) to n1 with the model's reaction step; the pulse on at the steps where
    t − start ∈ [0, duration) for a start of ``starts`` (as :class:`mefx.stimulus.Stimulus`).
    Returns t, the potential and the final state."""
    step = step or model.reaction_step()
    init = model.initial_values if state is None else state
    u = np.array([float(init[model.potential])])
    states = [np.array([float(init[name])]) for name in model.state_names]
    n = n1 - n0
    tn = (n0 + np.arange(n)) * dt
    on = np.zeros(n, bool)
    for s in starts:
        d = tn - s + 1e-9
        on |= (d >= 0) & (d < pulse.duration)
    amp = np.where(on, pulse.amplitude, 0.0)
    rhs, i_ext = np.empty(1), np.zeros(1)
    v = np.empty(n + 1)
    v[0] = u[0]
    for k in range(n):
        i_ext[0] = amp[k]
        step(u, states, i_ext, tn[k], dt, rhs)
        u[0] = rhs[0]
        v[k + 1] = u[0]
    if not np.all(np.isfinite(v)):
        raise FloatingPointError(f"the cell's potential is not finite by t = {n1 * dt:g} ms "
                                 f"(dt = {dt:g} ms too long for this model?)")
    final = {model.potential: float(u[0]), **{name: float(s[0]) for name, s in
                                              zip(model.state_names, states)}}
    return (n0 + np.arange(n + 1)) * dt, v, final


def _fires(model, amplitude: float, duration: float, dt: float, step) -> tuple[bool, float]:
    n_end = int(round(duration / dt))
    n1 = n_end + int(round(20.0 / dt))
    _, v, _ = pace(model, None, 0, n1, dt, [0.0], Pulse(amplitude, duration), step)
    rest = v[0]
    return bool(v[n1] - rest >= 0.5 * (v[n_end] - rest)) and v[n1] > rest, float(v.max())


def capture_amplitude(model, duration: float = PULSE_MS, dt: float = CELL_DT_MS) -> float:
    """The smallest amplitude (model's potential per ms) of a ``duration`` ms pulse that
    elicits an action potential from rest (see the module's docstring), to 0.5 %."""
    step = model.reaction_step()
    a = 1.0
    if _fires(model, a, duration, dt, step)[0]:
        while _fires(model, a / 2, duration, dt, step)[0]:
            a /= 2
            if a < 1e-9:
                raise ProtocolError("stim_amplitude", "the cell fires with no stimulus")
        lo, hi = a / 2, a
    else:
        while not _fires(model, a, duration, dt, step)[0]:
            a *= 2
            if a > 1e9:
                raise ProtocolError("stim_amplitude", "no pulse of this duration excites the cell")
        lo, hi = a / 2, a
    while hi - lo > 0.005 * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if _fires(model, mid, duration, dt, step)[0] else (mid, hi)
    return hi


def activation_threshold(model, pulse: Pulse, dt: float = CELL_DT_MS) -> float:
    """Halfway between rest and the peak of the cell's action potential from rest."""
    _, v, _ = pace(model, None, 0, int(round((pulse.duration + 50.0) / dt)), dt, [0.0], pulse)
    return float(v[0] + 0.5 * (v.max() - v[0]))


# --------------------------------------------------------------------- the setup


@dataclass(frozen=True)
class Setup:
    """Everything a restitution sweep depends on (its cases' params). ``cable`` None: one
    cell. ``loading``/``case``: a static loading preset and a paper case (cable only)."""

    model: str
    protocol: S1S2 | Dynamic
    dt: float
    threshold: float
    potential: str | None = None
    cable: Cable | None = None
    d0: float | None = None
    loading: str | None = None
    case: str | None = None

    def __post_init__(self):
        if not (self.dt > 0 and math.isfinite(self.dt)):
            raise ProtocolError("dt", f"must be > 0, got {self.dt:g}")
        if self.loading is not None and self.cable is None:
            raise ProtocolError("loading", "a loading needs tissue (--tissue cable)")
        if self.case is not None and self.loading is None:
            raise ProtocolError("case", "a paper case (SAD, SAC) needs a loading (--loading)")

    def as_dict(self) -> dict:
        return {"model": self.model, "potential": self.potential, "dt_ms": self.dt,
                "threshold": self.threshold, "protocol": self.protocol.as_dict(),
                "cable": None if self.cable is None else self.cable.as_dict()
                | {"x1_fraction": self.cable.x1_fraction, "x2_fraction": self.cable.x2_fraction},
                "d0": self.d0, "loading": self.loading, "case": self.case}

    def case_dict(self) -> dict:
        """:meth:`as_dict` without the list of intervals: what one case depends on (adding
        points to a sweep leaves the finished ones valid)."""
        d = self.as_dict()
        d["protocol"].pop("coupling_ms" if self.protocol.kind == "s1s2" else "bcl_ms")
        return d

    @classmethod
    def from_dict(cls, d: dict, intervals=None) -> "Setup":
        """From :meth:`as_dict`, or from :meth:`case_dict` with the ``intervals`` to run."""
        p = d["protocol"]
        pulse = Pulse(p["stim_amplitude"], p["stim_duration_ms"])
        if p["kind"] == "s1s2":
            protocol = S1S2(p["bcl_ms"], p["s1_count"],
                            tuple(intervals or p.get("coupling_ms") or [p["bcl_ms"]]), pulse,
                            p.get("tail_ms"))
        else:
            protocol = Dynamic(tuple(intervals or p["bcl_ms"]), p["beats"], pulse)
        c = d["cable"]
        cable = None if c is None else Cable(c["length_cm"], c["h_cm"], c["ny"], c["x1_fraction"],
                                             c["x2_fraction"], c["stimulus_cells"])
        return cls(d["model"], protocol, d["dt_ms"], d["threshold"], d["potential"], cable,
                   d["d0"], d["loading"], d["case"])


def default_pulse(model, cable: bool, duration: float = PULSE_MS, dt: float = CELL_DT_MS) -> Pulse:
    capture = capture_amplitude(model, duration, dt)
    return Pulse((CABLE_PULSE_FACTOR if cable else CELL_PULSE_FACTOR) * capture, duration)


# ----------------------------------------------------------------------- the cases


def _digest(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()[:16]


def case_key(setup: Setup, interval: float) -> str:
    return f"{'ci' if setup.protocol.kind == 's1s2' else 'bcl'}={interval:g}"


def cases(setup: Setup):
    """(the prefix case or None, the interval cases), as :class:`~mefx.experiments.sweep.Case`.
    A point's params are the setup without the list of intervals, and its interval; the
    prefix's, the setup without the coupling intervals and the tail (the S1 train is the
    same for every S2): a longer or finer sweep reuses every finished case."""
    from mefx.experiments.sweep import Case

    one = setup.case_dict()
    prefix = None
    if setup.protocol.kind == "s1s2" and setup.protocol.n_s1 > 1:
        shared = json.loads(json.dumps(one))
        shared["protocol"].pop("tail_ms", None)
        prefix = Case(PREFIX, {"setup": shared, "role": "prefix"})
    points = [Case(case_key(setup, i), {"setup": one, "interval": i, "role": "point",
                                        "prefix": _digest(prefix.params) if prefix else None})
              for i in setup.protocol.intervals]
    return prefix, points


def run_case(params: dict, case_dir: Path) -> dict:
    """The sweep's case function (top level: it is pickled by name)."""
    if params["role"] == "prefix":
        setup = Setup.from_dict(params["setup"])
        return (_cable_prefix if setup.cable else _cell_prefix)(setup, Path(case_dir))
    interval = float(params["interval"])
    setup = Setup.from_dict(params["setup"], (interval,))
    return (_cable_point if setup.cable else _cell_point)(setup, interval, Path(case_dir))


def _steps(t: float, dt: float) -> int:
    return int(round(t / dt))


def _rest_after_last_peak(t, v, stimuli) -> float:
    """The lowest potential from the last beat's peak to the end of the trace (V_rest of
    the beat whose stimulus comes at the trace's end)."""
    s = max(stimuli)
    i0 = int(np.searchsorted(t, s - 1e-9))
    ip = i0 + int(np.argmax(v[i0:]))
    return float(v[ip:].min())


def _cell_prefix(setup: Setup, case_dir: Path) -> dict:
    p, model = setup.protocol, load_model(setup.model, setup.potential)
    starts = p.s1_times()[:-1]
    t, v, state = pace(model, None, 0, _steps(p.last_s1, setup.dt), setup.dt, starts, p.pulse)
    beats = rs.measure_beats(t, v, starts, setup.threshold)
    return {"state": state, "t_ms": float(t[-1]), "rest_before": _rest_after_last_peak(t, v, starts),
            "s1_beats": [b.as_dict() for b in beats]}


def _read_prefix(case_dir: Path) -> dict:
    path = case_dir.parent / PREFIX / "result.json"
    return json.loads(path.read_text())["result"]


def _cell_point(setup: Setup, interval: float, case_dir: Path) -> dict:
    p, model, dt = setup.protocol, load_model(setup.model, setup.potential), setup.dt
    if p.kind == "dynamic":
        starts = p.times(interval)
        t, v, _ = pace(model, None, 0, _steps(p.end(interval), dt), dt, starts, p.pulse)
        beats = rs.measure_beats(t, v, starts, setup.threshold)
        last = beats[-1]
        return _point_dict(interval, last, {"beats": [b.as_dict() for b in beats],
                                            "one_to_one": all(b.elicited for b in beats)})
    if p.n_s1 > 1:
        pre = _read_prefix(case_dir)
        state, n0, rest_before = pre["state"], _steps(p.last_s1, dt), pre["rest_before"]
    else:
        state, n0, rest_before = None, 0, None
    starts = (p.last_s1, p.s2_time(interval))
    t, v, _ = pace(model, state, n0, _steps(p.end(interval), dt), dt, starts, p.pulse)
    s1, s2 = rs.measure_beats(t, v, starts, setup.threshold, rest_before=rest_before)
    return _point_dict(interval, s2, {"s1_beat": s1.as_dict(), "s2_beat": s2.as_dict()})


def _point_dict(interval, beat: rs.Beat, extra: dict) -> dict:
    reason = None if beat.elicited else _why(beat)
    return rs.Point(interval, beat.di, beat.apd90, beat.elicited, reason=reason).as_dict() | extra


def _why(beat: rs.Beat) -> str:
    if beat.activation is None:
        return "no action potential: the potential never crossed the activation threshold"
    if beat.repolarisation is None:
        return "no 90 % repolarisation before the next stimulus or the end of the run"
    return (f"no action potential: amplitude {beat.amplitude:.4g} below "
            f"{100 * rs.AMPLITUDE_FRACTION:g} % of the reference beat's")


# ------------------------------------------------------------------------ the cable


def cable_scenario(setup: Setup, duration: float, starts, name: str) -> dict:
    """The scenario of a cable run: the strip at the left edge pulsing at ``starts``."""
    c, p = setup.cable, setup.protocol
    ionic = ({"preset": setup.model} if setup.model in _presets() else
             {"model": setup.model, "potential": setup.potential or "V"})
    pulse = {"region": "strip", "edge": "left", "cells": c.stimulus_cells,
             "duration": p.pulse.duration, "amplitude": p.pulse.amplitude}
    stimuli = [pulse | {"start": float(s)} for s in starts]
    data = {"name": name, "mesh": c.mesh(), "time": {"dt": setup.dt, "duration": float(duration)},
            "ionic": ionic, "stimulus": stimuli,
            "output": {"fields": False, "checkpoint_interval": None},
            "analysis": {"planar_cv": False, "activation_threshold": setup.threshold}}
    if setup.d0 is not None:
        data["diffusion"] = {"d0": setup.d0}
    if setup.loading is not None:
        data["mechanics"] = {"loading": setup.loading}
        data["mef"] = {"case": setup.case} if setup.case else {}
    return data


def _presets():
    from mefx import ionic

    return ionic.PRESETS


class Probes:
    """Observer: the potential at the nodes nearest each named point, every step (one
    process: the cases run on ``MPI.COMM_SELF``)."""

    def __init__(self, points: dict):
        self.points = dict(points)
        self.t: list[float] = []
        self.v: dict[str, list[float]] = {k: [] for k in self.points}

    def start(self, sim):
        from mefx.geometry import nearest_node

        self.nodes, self.coords = {}, {}
        for k, x in self.points.items():
            _, local, node = nearest_node(sim.V, x)
            self.nodes[k], self.coords[k] = local, [float(c) for c in node]
        self._record(sim)

    def _record(self, sim):
        a = sim.u.x.array
        self.t.append(sim.t)
        for k, i in self.nodes.items():
            self.v[k].append(float(a[i]))

    def after_step(self, sim):
        self._record(sim)

    def finish(self, sim):
        """The probes' nodes, in the reference frame and (with a solid) deformed at the end
        of the run: under a static loading the slab stands still, so their distance is the
        physical one."""
        deformed = dict(self.coords)
        if sim.feedback is not None:
            from mefx.runner import local_displacement

            disp = local_displacement(sim)
            deformed = {k: [float(c + d) for c, d in zip(self.coords[k], disp[i])]
                        for k, i in self.nodes.items()}
        return {"probe_nodes_cm": self.coords, "probe_nodes_deformed_cm": deformed}

    def arrays(self):
        return np.asarray(self.t), {k: np.asarray(v) for k, v in self.v.items()}


def _simulate(data: dict, observers, start_from: Path | None = None, stop=None) -> dict:
    from mpi4py import MPI

    from mefx import scenario as scn
    from mefx.coupling import Simulation
    from mefx.io import checkpoint
    from mefx.runner import electro_setup

    sc = scn.from_dict(data, data["name"])
    with Simulation(electro_setup(sc), MPI.COMM_SELF) as sim:
        if start_from is not None:
            meta = checkpoint.read_meta(start_from)
            if meta is None:
                raise RuntimeError(f"{start_from}: no state saved by the prefix")
            checkpoint.restore(sim, start_from, meta["fingerprint"])
        summary = sim.run(sc.time.duration, observers, stop=stop,
                          stop_every=max(1, int(round(2.0 / sc.time.dt))))
    stopped = summary.get("stopped")
    if stopped is not None:
        raise RuntimeError(f"the cable run stopped at t = {stopped['t_ms']:g} ms: {stopped['message']}")
    return summary


def _probe_beats(t, v, stimuli, threshold, rest_before=None) -> list[rs.Beat]:
    """Beats at a probe away from the strip: each window starts half the first beat's
    conduction delay after its stimulus (a wave reaches the probe later than the strip)."""
    first = rs.measure_beats(t, v, stimuli[:2], threshold, rest_before=rest_before)[0]
    delay = 0.0 if first.activation is None else 0.5 * (first.activation - first.stimulus)
    beats = rs.measure_beats(t, v, [s + delay for s in stimuli], threshold, rest_before=rest_before)
    return [replace(b, stimulus=s) for b, s in zip(beats, stimuli)]


def _cable_prefix(setup: Setup, case_dir: Path) -> dict:
    from mefx import scenario as scn
    from mefx.experiments.prefix import StateSaver, state_folder
    from mefx.io import checkpoint

    p = setup.protocol
    starts = p.s1_times()[:-1]
    data = cable_scenario(setup, p.last_s1, starts, "restitution-prefix")
    fp = checkpoint.fingerprint(scn.from_dict(data, "prefix").model_dump(mode="json"))
    probes = Probes(setup.cable.points())
    saver = StateSaver(case_dir, [p.last_s1], fp)
    summary = _simulate(data, [probes, saver])
    t, vs = probes.arrays()
    out = {"state": state_folder(case_dir, p.last_s1).name, "t_ms": float(t[-1]),
           "rest_before": {}, "s1_beats": {}, "probe_nodes_cm": summary["probe_nodes_cm"],
           "scenario": data}
    for k, v in vs.items():
        beats = _probe_beats(t, v, list(starts), setup.threshold)
        out["s1_beats"][k] = [b.as_dict() for b in beats]
        out["rest_before"][k] = _rest_after_last_peak(t, v, [b.activation or b.stimulus
                                                             for b in beats])
    out["probe_nodes_deformed_cm"] = summary["probe_nodes_deformed_cm"]
    out["s1_cv_m_per_s"] = _cvs(out["s1_beats"], summary["probe_nodes_deformed_cm"])
    out["s1_cv_reference_m_per_s"] = _cvs(out["s1_beats"], summary["probe_nodes_cm"])
    return out


def _cvs(beats: dict, nodes: dict) -> list:
    """(x2 − x1) / (t_act(x2) − t_act(x1)) per beat, m/s (cm/ms × 10); None where a
    probe did not activate."""
    dx = nodes["x2"][0] - nodes["x1"][0]
    out = []
    for b1, b2 in zip(beats["x1"], beats["x2"]):
        a1, a2 = b1["activation"], b2["activation"]
        out.append(10.0 * dx / (a2 - a1) if a1 is not None and a2 is not None and a2 > a1 else None)
    return out


class _Resolved:
    """Stops a cable S2 run once every probe has shown what the S2 did there: its S2 beat
    repolarised, or no activation by 3 × its S1 delay + 30 ms after the S2 (checked on the
    traces recorded so far, every 2 ms)."""

    def __init__(self, probes: Probes, stimuli, threshold, rest_before):
        self.probes, self.stimuli, self.threshold = probes, list(stimuli), threshold
        self.rest_before = rest_before

    def __call__(self, sim) -> bool:
        s2 = self.stimuli[-1]
        if sim.t <= s2:
            return False
        t, vs = self.probes.arrays()
        for k, v in vs.items():
            beats = _probe_beats(t, v, self.stimuli, self.threshold, self.rest_before.get(k))
            if len(beats) < 2:
                return False
            s1, b = beats[0], beats[1]
            if b.repolarisation is not None:
                continue
            delay = (s1.activation - s1.stimulus) if s1.activation is not None else 0.0
            if b.activation is None and sim.t > s2 + 3 * delay + 30.0:
                continue
            return False
        return True


def _cable_point(setup: Setup, interval: float, case_dir: Path) -> dict:
    from mefx.experiments.prefix import check_shared

    p = setup.protocol
    if p.kind == "dynamic":
        starts = list(p.times(interval))
        data = cable_scenario(setup, p.end(interval), starts, f"restitution-bcl={interval:g}")
        probes = Probes(setup.cable.points())
        summary = _simulate(data, [probes])
        return _cable_measure(setup, interval, probes, starts, {}, summary, dynamic=True)
    starts = [*p.s1_times(), p.s2_time(interval)]
    data = cable_scenario(setup, p.end(interval), starts, f"restitution-ci={interval:g}")
    rest_before, start_from = {}, None
    if p.n_s1 > 1:
        pre = _read_prefix(case_dir)
        check_shared(pre["scenario"], data, p.last_s1)
        rest_before = pre["rest_before"]
        start_from = case_dir.parent / PREFIX / "states" / pre["state"]
    probes = Probes(setup.cable.points())
    stop = _Resolved(probes, starts[-2:], setup.threshold, rest_before)
    summary = _simulate(data, [probes], start_from, stop)
    return _cable_measure(setup, interval, probes, starts[-2:], rest_before, summary)


def _cable_measure(setup, interval, probes, starts, rest_before, summary, dynamic=False) -> dict:
    t, vs = probes.arrays()
    beats = {k: _probe_beats(t, v, starts, setup.threshold, rest_before.get(k))
             for k, v in vs.items()}
    nodes = summary["probe_nodes_cm"]
    as_dicts = {k: [b.as_dict() for b in bs] for k, bs in beats.items()}
    cv = _cvs(as_dicts, summary["probe_nodes_deformed_cm"])
    cv_ref = _cvs(as_dicts, nodes)
    last = {k: bs[-1] for k, bs in beats.items()}
    b1 = last["x1"]
    elicited = b1.elicited
    propagated = bool(elicited and last["x2"].elicited and last["far"].elicited)
    reason = None
    if not elicited:
        reason = _why(b1) + " (at x1)"
    elif not propagated:
        where = "x2" if not last["x2"].elicited else "the far end"
        reason = f"no propagation: no action potential at {where}"
    point = rs.Point(interval, b1.di, b1.apd90, elicited, cv[-1] if propagated else None,
                     propagated, reason)
    extra = {"cv_reference_m_per_s": cv_ref[-1] if propagated else None, "beats": as_dicts,
             "cv_per_beat_m_per_s": cv, "probe_nodes_cm": nodes,
             "probe_nodes_deformed_cm": summary["probe_nodes_deformed_cm"],
             "t_end_ms": float(t[-1])}
    if dynamic:
        extra["one_to_one"] = all(b.elicited for b in beats["far"])
    return point.as_dict() | extra


# -------------------------------------------------------------------------- a sweep


def _point(d: dict) -> rs.Point:
    return rs.Point(d["interval_ms"], d["di_ms"], d["apd90_ms"], d["elicited"], d["cv_m_per_s"],
                    d["propagated"], d["reason"])


def run(setup: Setup, folder: Path, workers: int | None = None, progress: bool = True) -> dict | None:
    """Runs every case of ``setup`` not already done in ``folder/cases`` (the S1 train
    first, here; then the points on a pool of ``workers`` processes, on the ranks of an
    ``mpiexec`` launch, or here with ``workers=1``) and returns the results: every point,
    the curve's summary (:func:`mefx.analysis.restitution.summary`), the S1 train's beats.
    None on an ``mpiexec`` rank that only ran cases. SIGINT raises
    :class:`~mefx.experiments.sweep.Interrupted` (a rerun goes on from the finished cases)."""
    from mefx.experiments.context import WORKER_RANK, session_executor
    from mefx.experiments.sweep import run_cases

    folder = Path(folder)
    prefix, points = cases(setup)
    store = folder / "cases"
    pre, tally = None, {}
    with session_executor(workers) as pool:
        if pool is WORKER_RANK:
            return None
        if prefix is not None:
            res = run_cases([prefix], run_case, store, workers=1, progress=progress,
                            label="restitution S1 train")
            pre = res[PREFIX]
            tally["prefix"] = res.summary.as_dict()
            if pre.get("failed"):
                raise RuntimeError(f"the S1 train failed: {pre['error']}")
        res = (run_cases(points, run_case, store, workers=1, progress=progress, label="restitution")
               if pool is None else
               run_cases(points, run_case, store, executor=pool, progress=progress,
                         label="restitution"))
    tally["points"] = res.summary.as_dict()
    rows, failed = [], {}
    for case in points:
        r = res[case.key]
        if r.get("failed"):
            failed[case.key] = r["error"]
        else:
            rows.append(r)
    curve = rs.summary([_point(r) for r in rows], setup.cable is not None)
    train = None if pre is None else {k: v for k, v in pre.items() if k not in ("state", "scenario")}
    return {"setup": setup.as_dict(), "definitions": DEFINITIONS, "points": rows,
            "failed": failed, **curve, "s1_train": train, "sweeps": tally}


DEFINITIONS = {
    "activation": "first upward crossing of the activation threshold after the stimulus "
                  "(interpolated)",
    "apd90": "activation to the first downward crossing of V_rest + 0.1 (V_peak - V_rest) "
             "after the peak (interpolated); V_rest: the lowest potential from the previous "
             "peak to the stimulus, V_peak: the beat's maximum",
    "di": "activation minus the previous beat's 90 % repolarisation",
    "elicited": f"crossed the threshold after the previous beat repolarised, repolarised to "
                f"90 % itself, amplitude >= {100 * rs.AMPLITUDE_FRACTION:g} % of the reference "
                "beat's (the last S1; the first beat of a dynamic run)",
    "cv": "(x2 - x1) / (t_act(x2) - t_act(x1)) of the measured beat, the deformed "
          "(physical) positions under a loading; cv_reference: reference positions",
    "propagated": "an action potential at x1, x2 and the far end (x = length)",
    "max_slope": "finite_difference: the largest ΔAPD90/ΔDI between neighbouring points "
                 "sorted by DI; fit: the slope at the shortest DI of APD90 = a - b exp(-DI/τ) "
                 "fitted by least squares",
    "shortest": "scanning downward, the shortest interval that still elicits (propagates) "
                "before the first that does not; longest_failed_ms: that first one",
}


def write(results: dict, folder: Path) -> list[str]:
    """``folder/results.json`` and the figures (APD90 against DI; in a cable, CV against
    DI); returns the figure names."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    figures = plot(results, folder)
    results = results | {"figures": figures}
    atomic.write_json(folder / "results.json", results, indent=1, default=float)
    return figures


def _label(setup: dict) -> str:
    p = setup["protocol"]
    where = "one cell" if setup["cable"] is None else f"cable {setup['cable']['length_cm']:g} cm, " \
        f"h = {setup['cable']['h_cm']:.4g} cm"
    how = (f"S1–S2, {p['s1_count']} × S1 at {p['bcl_ms']:g} ms" if p["kind"] == "s1s2"
           else f"dynamic, {p['beats']} beats per BCL")
    load = f", {setup['loading']} case {setup['case']}" if setup.get("loading") else ""
    return f"{setup['model']}, {where}, {how}, dt = {setup['dt_ms']:g} ms{load}"


def plot(results: dict, folder: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    setup, pts = results["setup"], results["points"]
    ok = sorted((p for p in pts if p["elicited"] and p["di_ms"] is not None), key=lambda p: p["di_ms"])
    bad = [p["interval_ms"] for p in pts if not p["elicited"]]
    name = "coupling interval" if setup["protocol"]["kind"] == "s1s2" else "BCL"
    out = []
    fig, ax = plt.subplots(figsize=(6.4, 4.4), dpi=120)
    if ok:
        ax.plot([p["di_ms"] for p in ok], [p["apd90_ms"] for p in ok], "o-", color="tab:blue",
                label="APD90 of the measured beat")
    fit = (results.get("max_slope") or {}).get("fit_params")
    if fit and ok:
        x = np.linspace(min(p["di_ms"] for p in ok), max(p["di_ms"] for p in ok), 200)
        ax.plot(x, fit["a_ms"] - fit["b_ms"] * np.exp(-x / fit["tau_ms"]), "--", color="grey",
                label="a − b exp(−DI/τ)")
    ms = results.get("max_slope") or {}
    short = (results.get("elicited") or {}).get("shortest_ms")
    notes = []
    if ms.get("finite_difference") is not None:
        notes.append(f"max slope {ms['finite_difference']:.3g} (finite differences, at DI "
                     f"{ms['at_di_ms']:.1f} ms)")
    if short is not None:
        notes.append(f"shortest {name} eliciting an AP: {short:g} ms")
    if bad:
        notes.append(f"no AP at {name} " + ", ".join(f"{b:g}" for b in sorted(bad)[:6])
                     + (" …" if len(bad) > 6 else "") + " ms")
    if notes:
        ax.text(0.98, 0.04, "\n".join(notes), transform=ax.transAxes, ha="right", va="bottom",
                fontsize=7.5, bbox={"fc": "white", "ec": "0.8"})
    ax.set_xlabel("diastolic interval DI (ms)")
    ax.set_ylabel("APD90 (ms)")
    ax.set_title(f"APD restitution: {_label(setup)}", fontsize=8, wrap=True)
    if ok:
        ax.legend(fontsize=7.5, loc="upper left")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(folder / "apd90_vs_di.png")
    plt.close(fig)
    out.append("apd90_vs_di.png")
    if setup["cable"] is not None:
        prop = [p for p in ok if p["propagated"] and p["cv_m_per_s"] is not None]
        fig, ax = plt.subplots(figsize=(6.4, 4.4), dpi=120)
        if prop:
            ax.plot([p["di_ms"] for p in prop], [p["cv_m_per_s"] for p in prop], "o-",
                    color="tab:red", label="CV between x1 and x2")
            if setup.get("loading"):
                ax.plot([p["di_ms"] for p in prop], [p["cv_reference_m_per_s"] for p in prop],
                        "s--", color="tab:orange", ms=4, label="reference frame")
            ax.legend(fontsize=7.5, loc="lower right")
        shortp = (results.get("propagated") or {}).get("shortest_ms")
        if shortp is not None:
            ax.text(0.02, 0.96, f"shortest {name} propagating to the far end: {shortp:g} ms",
                    transform=ax.transAxes, va="top", fontsize=7.5)
        ax.set_xlabel("diastolic interval DI at x1 (ms)")
        ax.set_ylabel("conduction velocity (m/s)")
        ax.set_title(f"CV restitution: {_label(setup)}", fontsize=8, wrap=True)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(folder / "cv_vs_di.png")
        plt.close(fig)
        out.append("cv_vs_di.png")
    return out
