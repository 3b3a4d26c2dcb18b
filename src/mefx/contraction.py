"""Active tension from the cell's calcium: the Land et al. 2017 contraction model.

The model is the gotranx file ``mefx/cells/contraction/land2017.ode`` (its header gives the
equations, units and sources). Its inputs are three of its parameters, set per node each
step: ``Ca_i`` (µM), ``lambda_f`` (fibre stretch) and ``dlambda_dt`` (1/ms); its output
is the expression ``Ta`` (kPa). mefx compiles it, like a cell model
(:mod:`mefx.cells.ode`), into one numba kernel over the nodes:

    step(states..., Ca_i, lambda_f, dlambda_dt, t, dt, parameters, Ta)

which advances every state by one step from t^n to t^n + Δt with the inputs held over
the step (Rush–Larsen for the states whose derivative is linear in themselves — all six
— forward Euler otherwise), then writes T_a of the new states and the step's λ into
``Ta``. The generated module is cached on disk by a hash of the model text.

Use::

    land = Land2017.load()
    states = land.initial_states(n)          # list of arrays, one per state
    Ta = np.empty(n)
    land.step(states, ca, lam, dlam, t, dt, Ta)
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import sys
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from mefx.cells.ode import CellModelError, _arg, _parse, _printer, cache_dir, gates

# beside the cell models, not among them: an [ionic] model must have a potential
LAND2017 = Path(__file__).parent / "cells" / "contraction" / "land2017.ode"
INPUTS = ("Ca_i", "lambda_f", "dlambda_dt")
OUTPUT = "Ta"
GENERATOR_VERSION = "2"


@dataclass(frozen=True)
class ContractionKernel:
    step: object
    states: tuple[str, ...]
    parameter_names: tuple[str, ...]
    default_parameters: tuple[tuple[str, float], ...]
    initial: tuple[tuple[str, float], ...]
    rush_larsen: tuple[str, ...]
    module_path: str


@dataclass(frozen=True)
class Land2017:
    """The Land 2017 model from ``source`` (the shipped file by default), with
    ``parameters`` (name, value) replacing the file's; the inputs are not parameters
    here."""

    source: str = str(LAND2017)
    parameters: tuple[tuple[str, float], ...] = ()

    @classmethod
    def load(cls, parameters: dict | None = None, source: str | Path = LAND2017) -> "Land2017":
        m = cls(str(source), tuple(sorted((parameters or {}).items())))
        k = m.kernel
        unknown = [p for p, _ in m.parameters if p not in k.parameter_names]
        if unknown:
            raise CellModelError(f"contraction model {source}: unknown parameter(s) {unknown}; "
                                 f"it has {', '.join(k.parameter_names)}")
        return m

    @cached_property
    def kernel(self) -> ContractionKernel:
        return compile_contraction(Path(self.source))

    @property
    def state_names(self) -> tuple[str, ...]:
        return self.kernel.states

    @property
    def initial_values(self) -> dict[str, float]:
        return dict(self.kernel.initial)

    @property
    def parameter_values(self) -> np.ndarray:
        values = dict(self.kernel.default_parameters)
        values.update(dict(self.parameters))
        return np.array([values[n] for n in self.kernel.parameter_names], dtype=float)

    def initial_states(self, n: int) -> list[np.ndarray]:
        return [np.full(n, v, dtype=float) for _, v in self.kernel.initial]

    def step(self, states: list[np.ndarray], Ca_i, lambda_f, dlambda_dt, t: float, dt: float,
             Ta: np.ndarray, parameters: np.ndarray | None = None) -> None:
        """Advance ``states`` in place over [t, t + dt] and write T_a (kPa) into ``Ta``;
        ``Ca_i`` (µM), ``lambda_f``, ``dlambda_dt`` (1/ms): arrays over the nodes."""
        n = len(Ta)
        args = [np.broadcast_to(np.asarray(a, dtype=float), (n,)) for a in (Ca_i, lambda_f,
                                                                            dlambda_dt)]
        p = self.parameter_values if parameters is None else parameters
        self.kernel.step(*states, *args, float(t), float(dt), p, Ta)


def _generate(ode) -> tuple[str, tuple, tuple, tuple]:
    import sympy
    from gotranx import schemes

    printer = _printer()
    states = [s.name for s in ode.states]
    params = [p.name for p in ode.parameters]
    missing = [i for i in INPUTS if i not in params]
    if missing:
        raise CellModelError(f"contraction model: no input parameter(s) {missing}")
    assignments = {a.name: a for a in ode.sorted_assignments()}
    if OUTPUT not in assignments:
        raise CellModelError(f"contraction model: no expression {OUTPUT!r}")
    rl = gates(ode)

    def emit(lhs, rhs, use_variable_prefix=False):
        return f"{printer.doprint(lhs)} = {printer.doprint(rhs)}"

    eqs = schemes.hybrid_rush_larsen(ode, sympy.Symbol("dt"), name="_new", printer=emit,
                                     stiff_states=list(rl))
    order = [d.state.name for d in ode.sorted_state_derivatives()]
    for k, name in enumerate(order):
        eqs = [e.replace(f"_new[{k}] =", f"_new_{name} =") for e in eqs]
    # T_a of the new states: the assignments it depends on, in the model's order
    needed, stack = set(), [OUTPUT]
    while stack:
        name = stack.pop()
        if name in needed or name not in assignments:
            continue
        needed.add(name)
        stack += [str(s) for s in assignments[name].expr.free_symbols]
    tension = [emit(a.symbol, a.expr) for a in ode.sorted_assignments() if a.name in needed]
    others = [p for p in params if p not in INPUTS]
    lines = [f"    {p} = parameters[{i}]" for i, p in enumerate(others)]
    lines += ["    for _i in range(_out_Ta.shape[0]):"]
    lines += [f"        {i} = {_arg(i)}[_i]" for i in INPUTS]
    lines += [f"        {s} = {_arg(s)}[_i]" for s in states]
    lines += [f"        {e}" for e in eqs]
    lines += [f"        {s} = _new_{s}" for s in states]
    lines += [f"        {_arg(s)}[_i] = {s}" for s in states]
    lines += [f"        {e}" for e in tension]
    lines += [f"        _out_Ta[_i] = {OUTPUT}"]
    signature = ", ".join([*map(_arg, states), *map(_arg, INPUTS), "t", "dt", "parameters",
                           "_out_Ta"])
    source = "\n".join([
        '"""Generated by mefx.contraction from a gotranx model; do not edit."""',
        "import math", "import numba", "", "",
        '@numba.njit(cache=True, nogil=True, error_model="numpy")',
        f"def step({signature}):", *lines, ""])
    return source, tuple(states), tuple(others), rl


_LOADED: dict[str, ContractionKernel] = {}


def compile_contraction(path: Path) -> ContractionKernel:
    text = path.read_text()
    key = hashlib.sha256("\0".join(["contraction", GENERATOR_VERSION, text]).encode()
                         ).hexdigest()[:20]
    if key in _LOADED:
        return _LOADED[key]
    folder = cache_dir()
    module_path = folder / f"contraction_{key}.py"
    meta_path = folder / f"contraction_{key}.json"
    if module_path.exists() and meta_path.exists():
        meta = json.loads(meta_path.read_text())
    else:
        ode = _parse(path)
        source, states, others, rl = _generate(ode)
        values = {p.name: float(p.value) for p in ode.parameters}
        meta = {"states": states, "parameters": others,
                "defaults": [(p, values[p]) for p in others],
                "initial": [(s.name, float(s.value)) for s in ode.states], "rush_larsen": rl}
        folder.mkdir(parents=True, exist_ok=True)
        for target, content in ((module_path, source), (meta_path, json.dumps(meta))):
            tmp = target.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_text(content)
            os.replace(tmp, target)
    spec = importlib.util.spec_from_file_location(f"mefx_contraction_{key}", module_path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    kernel = _LOADED[key] = ContractionKernel(
        module.step, tuple(meta["states"]), tuple(meta["parameters"]),
        tuple(map(tuple, meta["defaults"])), tuple(map(tuple, meta["initial"])),
        tuple(meta["rush_larsen"]), str(module_path))
    return kernel
