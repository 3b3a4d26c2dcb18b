"""What the beat reproductions share (``lv-beat``, :mod:`mefx.experiments.lv_beat`;
``biv-beat``, :mod:`mefx.experiments.biv_beat`): the sizes and a case's setup read from the
beat file shipped in ``mefx/scenarios``, one beat per case run with its checkpoints (a
reproduction killed mid-beat goes on from the last one), the per-node differences of the
maps from the run without feedback, the rows of a run's numbers.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Callable

import numpy as np

from mefx.experiments.sweep import RESUME

CHECKPOINT_MS = 50.0
"""Beat time between checkpoints of a case (each a few hundred kB at these sizes): a
reproduction killed mid-beat goes on from the last one when it is run again."""


def scenario_path(file: str):
    """The beat file ``file`` shipped in the package (``mefx/scenarios/``)."""
    from importlib import resources

    return resources.files("mefx").joinpath("scenarios", file)


def read_sizes(file: str, params: dict[str, str]) -> dict:
    """Per size (``full``: the file as written; ``quick``, ``tiny``: its ``[sizes]``
    tables) the values of ``params`` (a case's param → the beat file's ``section.key``)."""
    from mefx.beat import config

    out = {}
    for name in ("full", "quick", "tiny"):
        sc = config.load(scenario_path(file), size=None if name == "full" else name)
        values = {}
        for param, key in params.items():
            v = sc
            for part in key.split("."):
                v = getattr(v, part)
            values[param] = v
        out[name] = {"size": name, **values}
    return out


def _toml(value) -> str:
    return json.dumps(value) if isinstance(value, (str, bool)) else repr(value)


def load_case(path, params: dict, keys: dict[str, str]):
    """The beat file ``path`` at ``params["size"]`` (its ``[sizes]`` table; none or
    ``full``: the file as written) with the other ``keys`` (param → ``section.key``) that
    ``params`` gives set over it as ``--set`` would: a
    :class:`~mefx.beat.config.BeatScenario`."""
    from mefx.beat import config

    size = params.get("size")
    sets = [f"{key}={_toml(params[k])}" for k, key in keys.items() if k in params]
    return config.load(path, sets, size=None if size in (None, "full") else size)


def say(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def run_beat(setup, case_dir: Path, label: str, checkpoint_ms: float,
             save: Callable, name: str, wrap: Callable = lambda o: o) -> tuple[dict, dict, object]:
    """One beat of ``setup`` (a BeatSetup or BiventricleSetup) in ``case_dir``: its fields
    (``beat.bp``, on the solid's mesh: :func:`mefx.beat.outputs.solid_writer`) and
    epicardial activation written there (that observer passed through ``wrap``), saved
    by ``save(beat, folder)`` every ``checkpoint_ms`` into ``case_dir/resume`` and resumed
    from there where a save is; returns the run's result, the maps and the coupling."""
    from mpi4py import MPI

    from mefx.beat import Beat
    from mefx.beat.outputs import EpicardialActivation, solid_writer

    case_dir = Path(case_dir)
    case_dir.mkdir(parents=True, exist_ok=True)
    observers = [solid_writer(case_dir / "beat.bp", setup), wrap(EpicardialActivation(case_dir))]
    saved = case_dir / RESUME
    with Beat(setup, MPI.COMM_SELF, progress=say, observers=observers) as beat:
        resumed_at = resume(beat, saved)
        if resumed_at is not None:
            say(f"{name} {label}: resumed at t = {resumed_at:g} ms")
        while True:
            out = beat.run(until=beat.sim.t + checkpoint_ms)
            if beat.done:
                break
            save(beat, saved)
        maps = beat.maps.maps
        coupling = beat.coupling
    np.savez_compressed(case_dir / "maps.npz", **{k: v for k, v in maps.items()})
    out = {**out, "resumed_at_ms": resumed_at}
    return out, maps, coupling


def checkpoint(beat, folder: Path) -> None:
    """The beat's state in ``folder`` (the run's checkpoint, :meth:`mefx.beat.Beat.save`:
    each appears complete or not at all, the older one removed once the new one is there)."""
    beat.save(folder)


def resume(beat, folder: Path) -> float | None:
    """Load the checkpoint in ``folder`` (None where there is none)."""
    from mefx.io.checkpoint import read_meta

    return beat.load(folder) if read_meta(folder) is not None else None


def run_numbers(out: dict) -> dict:
    """A case's result: the run's counts, times and maps (``out`` of :meth:`Beat.run`)."""
    return {"stopped": out["stopped"], "wall_s": out["wall_s"],
            "newton_iterations": out["newton_iterations"],
            "solid_solves": out["solid_solves"], "mechanics_steps": out["mechanics_steps"],
            "ep_steps": out["ep_steps"], "ms_per_ep_step": out["ms_per_ep_step"],
            "split_s": out["split_s"], "dofs": out["dofs"], "maps": out["maps"],
            "setup": out["setup"], "outputs": out["outputs"],
            "resumed_at_ms": out["resumed_at_ms"]}


def fibre_stretch(record: list[dict]) -> dict:
    lam = [r["lambda_min"] for r in record] + [r["lambda_max"] for r in record]
    return {"fibre_stretch_min": float(min(lam)), "fibre_stretch_max": float(max(lam))}


def map_differences(folder: Path, feedbacks) -> dict:
    """Per node, activation and APD90 of each run minus those of ``none``."""
    base = folder / "none" / "maps.npz"
    if not base.exists():
        return {}
    ref = np.load(base)
    out = {}
    for fb in feedbacks:
        path = folder / fb / "maps.npz"
        if fb == "none" or not path.exists():
            continue
        d = np.load(path)
        entry = {}
        for name in ("activation_ms", "apd90_ms"):
            diff = d[name] - ref[name]
            ok = np.isfinite(diff)
            entry[name.removesuffix("_ms")] = (
                {"mean_ms": float(diff[ok].mean()), "max_abs_ms": float(np.abs(diff[ok]).max()),
                 "nodes": int(ok.sum())} if ok.any() else None)
        out[fb] = entry
    return out


def series(record: list[dict], name: str) -> list:
    """``name`` over a record (the names of mefx.io.names; a record stored before them
    read too)."""
    from mefx.io import names

    return [names.read(x, name, names.RECORD) for x in record]


PV_ROWS = (("EDV", "EDV_mL", "mL"), ("ESV", "ESV_mL", "mL"), ("EF", "EF", ""),
           ("peak pressure", "peak_pressure_mmHg", "mmHg"),
           ("stroke work", "stroke_work_mJ", "mJ"),
           ("dP/dt max", "dPdt_max_mmHg_per_s", "mmHg/s"))
"""The pressure–volume numbers of a cavity as report rows: (what, key, unit)."""


def pv_rows(pv: dict, case: str, prefix: str = "") -> list[dict]:
    """The rows of :data:`PV_ROWS` of one cavity's metrics (``prefix`` before each name:
    ``"LV "``)."""
    from mefx.experiments.results import row

    return [row(f"{prefix}{what}", pv[key], case=case, unit=unit) for what, key, unit in PV_ROWS]


def run_rows(r: dict, case: str) -> list[dict]:
    """The EP maps, fibre stretch and solver's rows of a run."""
    from mefx.experiments.results import row

    act, apd = (r["maps"] or {}).get("activation", {}), (r["maps"] or {}).get("apd90", {})
    return [row(what, value, case=case, unit=unit) for what, value, unit in (
        ("activation time, mean", act.get("mean_ms"), "ms"),
        ("activation time, max", act.get("max_ms"), "ms"),
        ("APD90, mean", apd.get("mean_ms"), "ms"), ("APD90, max", apd.get("max_ms"), "ms"),
        ("fibre stretch, min", r["fibre_stretch_min"], ""),
        ("fibre stretch, max", r["fibre_stretch_max"], ""),
        ("Newton iterations", r["newton_iterations"], ""), ("wall time", r["wall_s"], "s"))]


def difference_rows(diffs: dict, case: str) -> list[dict]:
    """The rows of a run's map differences from the run without feedback."""
    from mefx.experiments.results import row

    d, rows = diffs.get(case.replace("+", "-"), {}), []
    for name in ("activation", "apd90"):
        if d.get(name):
            rows.append(row(f"{name} − none, mean over nodes", d[name]["mean_ms"], case=case,
                            unit="ms"))
            rows.append(row(f"{name} − none, max abs over nodes", d[name]["max_abs_ms"],
                            case=case, unit="ms"))
    return rows


def stop_notes(runs: list[dict], failed: list[str]) -> list[str]:
    notes = []
    if failed:
        notes.append(f"FAILED runs: {', '.join(failed)} (see runs/KEY/error.txt)")
    stopped = [f"{r['feedback']}: {r['stopped']['message']}" for r in runs if r["stopped"]]
    if stopped:
        notes.append("Stopped early: " + "; ".join(stopped))
    return notes


def sweep_feedbacks(ctx, folder: Path, size: dict, title: str, fn,
                    done: str = "EDV_mL") -> tuple[list, list, list]:
    """One case per feedback (``mefx.beat.FEEDBACKS``) run by the context's sweep: the
    cases, the runs that gave numbers (their result holds ``done``) and the keys of those
    that failed."""
    from mefx.beat import FEEDBACKS
    from mefx.experiments.sweep import Case

    cases = [Case(fb.replace("+", "-"), {"feedback": fb, **size}) for fb in FEEDBACKS]
    res = ctx.sweep(cases, folder / "runs", title, fn=fn)
    runs = [res[c.key] for c in cases if done in res[c.key]]
    failed = [c.key for c in cases if done not in res[c.key]]
    return cases, runs, failed
