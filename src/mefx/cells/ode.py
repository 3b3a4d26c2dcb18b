"""Cell models from gotranx ``.ode`` files, compiled once into one fused reaction kernel.

The kernel advances every node of the nodal arrays by one step of the explicit part of
Step 1 of the time loop (docs: model, §Time stepping), from the values at t^n:

- the membrane potential V:  rhs = V + Δt (dV/dt(V, y) + i_extra)   (forward Euler; the
  diffusion solve then takes rhs to V^{n+1});
- a gating variable y (dy/dt linear in y: ∂f/∂y does not depend on y):  Rush–Larsen,
  y ← y + f/g (e^{g Δt} − 1), g = ∂f/∂y, exact for frozen coefficients (forward Euler
  where abs(g) < 1e-8, its limit);
- every other state: forward Euler.

Which states are gates is found from the model (``rush_larsen="auto"``) or given by name;
``rush_larsen=()`` is forward Euler throughout. gotranx parses the file and writes the
scheme's update expressions (``gotranx.schemes.hybrid_rush_larsen``); mefx prints them as
scalar code inside one numba loop over the nodes. The generated module is cached on disk
by a hash of the model text and the options (and numba caches its machine code beside it),
so a second run neither parses nor compiles.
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

from mefx.errors import CellModelError
from mefx.io import atomic

MODELS = Path(__file__).parent / "models"
GENERATOR_VERSION = "8"


SHIFT_REFINE = 4
"""The table of functions of V − X (TP06's I_K1) is 4× finer than ΔV: at ΔV it moved the
Niederer activation times at 0.5 mm by up to 1.3e-4 ms, 3× the V table's own error."""


def builtin_models() -> dict[str, Path]:
    return {p.stem.replace("_", "-"): p for p in sorted(MODELS.glob("*.ode"))}


def resolve(model: str | Path) -> Path:
    """A built-in model name (``fenton-karma``) or a path to an ``.ode`` or CellML file
    (``.cellml``/``.xml``, converted by gotranx through myokit)."""
    known = builtin_models()
    if str(model) in known:
        return known[str(model)]
    path = Path(model)
    if not path.is_file():
        raise CellModelError(f"cell model {str(model)!r}: no such file, and not a built-in "
                             f"model ({', '.join(known)})")
    return path


def cache_dir() -> Path:
    """``$MEFX_CACHE/cells`` (default ``~/.cache/mefx/cells``), or a folder under the
    system's temporary directory where that cannot be written."""
    root = os.environ.get("MEFX_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "mefx")
    folder = Path(root) / "cells"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        if os.access(folder, os.W_OK):
            return folder
    except OSError:
        pass
    import tempfile

    return Path(tempfile.gettempdir()) / f"mefx-cells-{os.getuid()}"


@dataclass(frozen=True)
class OdeModel:
    """A cell model read from a gotranx ``.ode`` file.

    ``potential``: the state that is the membrane potential (it diffuses);
    ``parameters``: values replacing the file's (by name); ``rush_larsen``: ``"auto"``
    (the states whose derivative is linear in themselves), or the names of the states to
    advance by Rush–Larsen (``()``: forward Euler for all); ``v_table``: ``None`` (exact
    evaluation, the default) or ``(V_low, V_high, ΔV)`` in the potential's unit: lookup
    tables over V for the voltage-dependent rates, gate updates and current factors,
    interpolated linearly, exact outside [V_low, V_high] (:mod:`mefx.cells.fast`).
    """

    source: str
    potential: str = "V"
    parameters: tuple[tuple[str, float], ...] = ()
    rush_larsen: str | tuple[str, ...] = "auto"
    v_table: tuple[float, float, float] | None = None

    def __post_init__(self):
        if self.v_table is not None:
            lo, hi, dv = (float(x) for x in self.v_table)
            if not (hi > lo and dv > 0 and (hi - lo) / dv <= 1e7):
                raise CellModelError(f"v_table must be (V_low, V_high, ΔV) with V_high > V_low, "
                                     f"ΔV > 0 and at most 1e7 intervals; got {self.v_table}")
            object.__setattr__(self, "v_table", (lo, hi, dv))

    @classmethod
    def load(cls, model: str | Path, potential: str = "V", parameters: dict | None = None,
             rush_larsen: str | tuple[str, ...] = "auto",
             v_table: tuple[float, float, float] | None = None) -> "OdeModel":
        path = resolve(model)
        m = cls(str(path), potential, tuple(sorted((parameters or {}).items())),
                rush_larsen if isinstance(rush_larsen, str) else tuple(rush_larsen),
                None if v_table is None else tuple(v_table))
        m.kernel  # noqa: B018  (parse, check and compile now: errors before any run)
        return m

    def with_tables(self, v_table: tuple[float, float, float] | None) -> "OdeModel":
        """The same model with tables over V (or, given ``None``, exact)."""
        from dataclasses import replace

        return replace(self, v_table=None if v_table is None else tuple(v_table))

    # -- the model as the simulation sees it --------------------------------------
    @property
    def state_names(self) -> tuple[str, ...]:
        """The states other than the potential, in kernel order."""
        return self.kernel.others

    @property
    def initial_values(self) -> dict[str, float]:
        return dict(self.kernel.initial)

    @property
    def u_rest(self) -> float:
        return self.kernel.initial[self.potential]

    def reaction_step(self) -> "OdeReactionStep":
        return OdeReactionStep(self.kernel, self.parameter_values, self.v_table)

    @property
    def parameter_values(self) -> np.ndarray:
        k = self.kernel
        values = dict(k.default_parameters)
        values.update(dict(self.parameters))
        return np.array([values[name] for name in k.parameter_names], dtype=float)

    @cached_property
    def kernel(self) -> "CompiledKernel":
        return compile_model(Path(self.source), self.potential, self.rush_larsen,
                             tuple(name for name, _ in self.parameters))


@dataclass(frozen=True)
class CompiledKernel:
    step: object
    potential: str
    others: tuple[str, ...]
    parameter_names: tuple[str, ...]
    default_parameters: tuple[tuple[str, float], ...]
    initial: dict[str, float]
    rush_larsen: tuple[str, ...]
    module_path: str
    quadrature_load: object = None        # mefx.cells.fast: dV/dt at the quadrature points
    quadrature_states: tuple[str, ...] = ()
    step_tables: object = None            # mefx.cells.fast: the step with tables over V
    tabulate: object = None
    quadrature_load_tables: object = None
    table_columns: tuple[str, ...] = ()
    tabulated_gates: tuple[str, ...] = ()
    tabulate_shifted: object = None       # mefx.cells.fast: functions of V − X (TP06: I_K1)
    shifted_columns: tuple[tuple[str, str], ...] = ()


class OdeReactionStep:
    """rhs = V + Δt (dV/dt + i_extra); the other states advanced in place. With
    ``v_table``, through tables over V (built at the first step of each Δt)."""

    def __init__(self, kernel: CompiledKernel, parameters: np.ndarray,
                 v_table: tuple[float, float, float] | None = None):
        self.kernel, self.parameters, self.v_table = kernel, parameters, v_table
        self._table, self._table_dt = None, None

    def table(self, dt: float) -> np.ndarray:
        """The table for this Δt: rows V_low + k ΔV, one column per tabulated quantity."""
        if self._table_dt != dt:
            lo, hi, dv = self.v_table
            v = lo + dv * np.arange(int(round((hi - lo) / dv)) + 1)
            table = np.empty((len(v), len(self.kernel.table_columns)))
            self.kernel.tabulate(v, dt, self.parameters, table)
            if not np.isfinite(table).all():
                bad = np.flatnonzero(~np.isfinite(table).all(axis=1))
                raise CellModelError(f"the lookup table is not finite at V = {v[bad[0]]:g} "
                                     f"({len(bad)} rows): narrow v_table or use exact evaluation")
            self._table, self._table_dt = table, dt
            self._shifted = self.shifted_table(dt)
        return self._table

    def shifted_table(self, dt: float) -> np.ndarray:
        """The columns of functions of W = V − X alone (``CompiledKernel.shifted_columns``)
        on W = W_low + k ΔV / SHIFT_REFINE, W_low = V_low − (V_high − V_low), up to V_high +
        (V_high − V_low): X is a reversal potential or the like, inside the V range."""
        lo, hi, dv = self.v_table
        w = (lo - (hi - lo)) + (dv / SHIFT_REFINE) * np.arange(
            3 * SHIFT_REFINE * int(round((hi - lo) / dv)) + 1)
        table = np.empty((len(w), max(len(self.kernel.shifted_columns), 1)))
        self.kernel.tabulate_shifted(w, dt, self.parameters, table)
        if self.kernel.shifted_columns and not np.isfinite(table).all():
            bad = np.flatnonzero(~np.isfinite(table).all(axis=1))
            raise CellModelError(f"the lookup table of V − X is not finite at {w[bad[0]]:g} "
                                 f"({len(bad)} rows): narrow v_table or use exact evaluation")
        return table

    def __call__(self, u: np.ndarray, states: list[np.ndarray], i_extra: np.ndarray,
                 t: float, dt: float, rhs: np.ndarray) -> None:
        if self.v_table is None:
            self.kernel.step(u, *states, i_extra, t, dt, self.parameters, rhs)
        else:
            table = self.table(dt)
            lo, hi, dv = self.v_table
            self.kernel.step_tables(u, *states, i_extra, t, dt, self.parameters, rhs, table,
                                    lo, 1.0 / dv, self._shifted, lo - (hi - lo),
                                    SHIFT_REFINE / dv)

    def quadrature_load(self, dofs: np.ndarray, phi: np.ndarray, w: np.ndarray, u: np.ndarray,
                        states: list[np.ndarray], t: float, dt: float, out: np.ndarray) -> None:
        """out[dofs[c, k]] += Σ_q w[c, q] Δt dV/dt(Πu, Πs)(x_q) phi[q, k] (exact evaluation;
        only the states dV/dt reads are interpolated)."""
        k = self.kernel
        by_name = dict(zip(k.others, states), **{k.potential: u})
        at_points = (by_name[s] for s in k.quadrature_states)
        if self.v_table is None:
            k.quadrature_load(dofs, phi, w, t, dt, self.parameters, out, *at_points)
        else:
            lo, hi, dv = self.v_table
            table = self.table(dt)
            k.quadrature_load_tables(dofs, phi, w, t, dt, self.parameters, out, table, lo,
                                     1.0 / dv, self._shifted, lo - (hi - lo), SHIFT_REFINE / dv,
                                     *at_points)


# -- generation -------------------------------------------------------------------------

def _quiet_gotranx():
    """gotranx logs through structlog to stdout at INFO: keep stdout for our own output
    (``--json``) and pass on only its warnings, through the standard ``logging`` module
    (logger ``gotranx``; unconfigured, that is stderr)."""
    import logging

    import gotranx
    import structlog

    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.WARNING),
                        logger_factory=structlog.stdlib.LoggerFactory())
    return gotranx


CELLML_SUFFIXES = (".cellml", ".xml")


def _parse(path: Path):
    gotranx = _quiet_gotranx()
    try:
        if path.suffix in CELLML_SUFFIXES:
            converted = _cellml_as_ode(path)
            try:
                return gotranx.load_ode(converted)
            finally:
                converted.unlink()
        return gotranx.load_ode(path)
    except Exception as e:                    # lark's and gotranx's own errors, many kinds
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise CellModelError(f"cell model {path}: cannot be parsed: {first}") from None


def _cellml_as_ode(path: Path) -> Path:
    """The .ode text of a CellML file (gotranx through myokit, which reads CellML 1.0, 1.1
    and 2.0), written beside the kernels: gotranx sorts a converted model's assignments
    only after a round trip through its own format."""
    import tempfile

    from gotranx.myokit import cellml_to_gotran

    ode = cellml_to_gotran(path)
    folder = cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile("w", suffix=".ode", dir=folder, delete=False) as f:
        out = Path(f.name)
    ode.save(out)
    return out


def _dependencies(ode) -> dict:
    """For every symbol, the set of states it depends on (through intermediates)."""
    deps = {s.symbol: {s.name} for s in ode.states}
    for a in ode.sorted_assignments():
        deps[a.symbol] = set().union(*(deps.get(f, set()) for f in a.expr.free_symbols))
    return deps


def gates(ode) -> tuple[str, ...]:
    """States y whose dy/dt is linear in y and depends on it (∂f/∂y free of y, not 0)."""
    from gotranx import schemes

    deps = _dependencies(ode)
    out = []
    for name, g in schemes.diagonal_jacobian(ode).items():
        if g == 0:
            continue
        if not any(name in deps.get(f, set()) for f in g.free_symbols):
            out.append(name)
    return tuple(sorted(out))


def _printer():
    from sympy.printing.pycode import PythonCodePrinter

    class Scalar(PythonCodePrinter):
        """Scalar Python for numba: math functions, ternaries for Piecewise."""

        def _print_Float(self, flt):
            return repr(float(flt))

    return Scalar({"fully_qualified_modules": True, "standard": "python3"})


def _generate(ode, potential: str, rush_larsen: tuple[str, ...]) -> tuple[str, tuple, tuple]:
    import sympy
    from gotranx import schemes

    printer = _printer()
    lines: list[str] = []

    def emit(lhs, rhs, use_variable_prefix=False):
        return f"{printer.doprint(lhs)} = {printer.doprint(rhs)}"

    dt = sympy.Symbol("dt")
    eqs = schemes.hybrid_rush_larsen(ode, dt, name="_new", printer=emit,
                                     stiff_states=list(rush_larsen))
    order = [d.state.name for d in ode.sorted_state_derivatives()]   # index of _new[k]
    states = [s.name for s in ode.states]
    others = tuple(s for s in states if s != potential)
    params = tuple(p.name for p in ode.parameters)
    for k, name in enumerate(order):
        eqs = [e.replace(f"_new[{k}] =", f"_new_{name} =") for e in eqs]
    lines += [f"    {p} = parameters[{i}]" for i, p in enumerate(params)]
    lines += [f"    for _i in range({_arg(potential)}.shape[0]):"]
    lines += [f"        {s} = {_arg(s)}[_i]" for s in states]
    lines += [f"        {e}" for e in eqs]
    lines += [f"        rhs[_i] = _new_{potential} + dt * i_extra[_i]"]
    lines += [f"        {_arg(s)}[_i] = _new_{s}" for s in others]
    signature = ", ".join([_arg(potential), *map(_arg, others), "i_extra", "t", "dt", "parameters",
                           "rhs"])
    from mefx.cells import fast

    extra, extra_meta = fast.generate(ode, potential, rush_larsen, printer, _arg)
    source = "\n".join([
        '"""Generated by mefx.cells.ode from a gotranx model; do not edit."""',
        "import math", "import numba", "", "",
        '@numba.njit(cache=True, nogil=True, error_model="numpy")',
        f"def step({signature}):", *lines, "", extra])
    return source, others, params, extra_meta


def _arg(state: str) -> str:
    return f"_s_{state}"


_LOADED: dict[str, CompiledKernel] = {}


def compile_model(path: Path, potential: str, rush_larsen, overridden: tuple[str, ...] = ()
                  ) -> CompiledKernel:
    text = path.read_text()
    key = hashlib.sha256("\0".join([GENERATOR_VERSION, text, potential, repr(rush_larsen)])
                         .encode()).hexdigest()[:20]
    kernel = _LOADED.get(key)
    if kernel is not None:
        _check_parameters(path, kernel.parameter_names, overridden)
        return kernel
    folder = cache_dir()
    module_path = folder / f"cell_{key}.py"
    meta_path = folder / f"cell_{key}.json"
    if module_path.exists() and meta_path.exists():
        meta = json.loads(meta_path.read_text())
    else:
        ode = _parse(path)
        states = [s.name for s in ode.states]
        if potential not in states:
            raise CellModelError(f"cell model {path}: no state {potential!r} to be the membrane "
                                 f"potential; its states: {', '.join(states)}")
        rl = gates(ode) if rush_larsen == "auto" else tuple(rush_larsen)
        unknown = [s for s in rl if s not in states]
        if unknown:
            raise CellModelError(f"cell model {path}: rush_larsen names unknown state(s) "
                                 f"{unknown}; its states: {', '.join(states)}")
        source, others, params, extra = _generate(ode, potential,
                                                  tuple(s for s in rl if s != potential))
        meta = {"others": others, "parameters": params, **extra,
                "defaults": tuple((p.name, float(p.value)) for p in ode.parameters),
                "initial": tuple((s.name, float(s.value)) for s in ode.states),
                "rush_larsen": tuple(s for s in rl if s != potential)}
        folder.mkdir(parents=True, exist_ok=True)
        atomic.write_text(module_path, source)
        atomic.write_json(meta_path, meta, end="")
    _check_parameters(path, meta["parameters"], overridden)
    spec = importlib.util.spec_from_file_location(f"mefx_cell_{key}", module_path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    kernel = _LOADED[key] = CompiledKernel(
        module.step, potential, tuple(meta["others"]), tuple(meta["parameters"]),
        tuple(map(tuple, meta["defaults"])), dict(meta["initial"]),
        tuple(meta["rush_larsen"]), str(module_path), quadrature_load=module.quadrature_load,
        quadrature_states=tuple(meta["quadrature_states"]), step_tables=module.step_tables,
        tabulate=module.tabulate, quadrature_load_tables=module.quadrature_load_tables,
        table_columns=tuple(meta["table_columns"]),
        tabulated_gates=tuple(meta["tabulated_gates"]), tabulate_shifted=module.tabulate_shifted,
        shifted_columns=tuple(map(tuple, meta["shifted_columns"])))
    return kernel


def _check_parameters(path: Path, known, overridden) -> None:
    unknown = [p for p in overridden if p not in known]
    if unknown:
        raise CellModelError(f"cell model {path}: unknown parameter(s) {unknown}; it has "
                             f"{', '.join(known)}")
