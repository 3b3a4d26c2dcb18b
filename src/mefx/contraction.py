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

The stretch rate, implicitly (:class:`Distortion`): the states whose derivative holds
dλ/dt are found in the model itself; where it is the distortion form dζ/dt = A dλ/dt − c ζ
(Land 2017's ζ_s, ζ_w) a coupled solver advances them with the solid (their exact
solution over a step at the constant rate (λ − λⁿ)/Δt, a function of the unknown λ) and
the kernel's ``hold_distortions`` variant leaves them as they are. :meth:`Land2017.tension`
writes the model's own T_a expression in UFL (or NumPy) from given λ and states, so a
solid can carry T_a(λ(F)) in its residual. A, c and every constant of T_a are the model's
expressions evaluated at its parameter values: nothing is typed twice.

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
import math
import sys
from dataclasses import dataclass
from functools import cached_property, reduce
from pathlib import Path
from typing import Mapping

import numpy as np

from mefx.cells.ode import CellModelError, _arg, _parse, _printer, cache_dir, gates
from mefx.checks import finite, name
from mefx.io import atomic

# beside the cell models, not among them: an [ionic] model must have a potential
LAND2017 = Path(__file__).parent / "cells" / "contraction" / "land2017.ode"
INPUTS = ("Ca_i", "lambda_f", "dlambda_dt")
STRETCH, RATE = "lambda_f", "dlambda_dt"
OUTPUT = "Ta"
GENERATOR_VERSION = "3"


@dataclass(frozen=True)
class ContractionKernel:
    step: object
    step_held: object                       # the same with the distortion states held
    states: tuple[str, ...]
    parameter_names: tuple[str, ...]
    default_parameters: tuple[tuple[str, float], ...]
    initial: tuple[tuple[str, float], ...]
    rush_larsen: tuple[str, ...]
    module_path: str
    tension: str                            # sympy srepr of T_a in states, λ, parameters
    distortions: tuple[tuple[str, str, str], ...]   # (state, srepr A, srepr c)
    rate_states: tuple[str, ...]            # every state whose derivative holds dλ/dt


@dataclass(frozen=True)
class Distortion:
    """A cross-bridge distortion ζ (a state of the model) with

        dζ/dt = A dλ/dt − c ζ,    A, c constants (the model's, at its parameter values).

    Over a step Δt in which λ goes from λⁿ to λ at the constant rate (λ − λⁿ)/Δt its exact
    solution (Rush–Larsen over Δt is exact here) is

        ζ(λ) = ζⁿ e^(−cΔt) + A (λ − λⁿ) (1 − e^(−cΔt))/(cΔt),

    affine in λ: :meth:`after` takes NumPy arrays or UFL expressions alike."""

    state: str
    A: float
    c: float

    def __post_init__(self):
        name("Distortion", "state", self.state)
        finite("Distortion", "A", self.A)
        finite("Distortion", "c", self.c)

    def coefficients(self, dt: float) -> tuple[float, float]:
        """(e^(−cΔt), A (1 − e^(−cΔt))/(cΔt)); the gain's limit A as cΔt → 0."""
        x = self.c * dt
        gain = -math.expm1(-x) / x if abs(x) > 1e-12 else 1.0 - 0.5 * x
        return math.exp(-x), self.A * gain

    def after(self, zeta_n, lam, lam_n, dt: float):
        decay, gain = self.coefficients(dt)
        return zeta_n * decay + gain * (lam - lam_n)


@dataclass(frozen=True)
class Land2017:
    """The Land 2017 model from ``source`` (the shipped file by default), with
    ``parameters`` (name, value) replacing the file's; the inputs are not parameters
    here."""

    source: str = str(LAND2017)
    parameters: tuple[tuple[str, float], ...] = ()

    def __post_init__(self):
        if not (isinstance(self.source, (str, Path)) and str(self.source)):
            raise ValueError(f"Land2017.source must be a model file (got {self.source!r})")
        if not isinstance(self.parameters, (tuple, list)):
            raise ValueError(f"Land2017.parameters must be (name, value) pairs "
                             f"(got {type(self.parameters).__name__})")
        for k, pair in enumerate(self.parameters):
            if not (isinstance(pair, (tuple, list)) and len(pair) == 2 and isinstance(pair[0], str)
                    and pair[0]):
                raise ValueError(f"Land2017.parameters[{k}] must be a (name, value) pair "
                                 f"(got {pair!r})")
            finite("Land2017", f"parameters[{k}] ({pair[0]})", pair[1])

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
    def values(self) -> dict[str, float]:
        """Every parameter's value: the file's, with ``parameters`` replacing them."""
        values = dict(self.kernel.default_parameters)
        values.update(dict(self.parameters))
        return values

    @property
    def parameter_values(self) -> np.ndarray:
        values = self.values
        return np.array([values[n] for n in self.kernel.parameter_names], dtype=float)

    def initial_states(self, n: int) -> list[np.ndarray]:
        return [np.full(n, v, dtype=float) for _, v in self.kernel.initial]

    def step(self, states: list[np.ndarray], Ca_i, lambda_f, dlambda_dt, t: float, dt: float,
             Ta: np.ndarray, parameters: np.ndarray | None = None,
             hold_distortions: bool = False) -> None:
        """Advance ``states`` in place over [t, t + dt] and write T_a (kPa) into ``Ta``;
        ``Ca_i`` (µM), ``lambda_f``, ``dlambda_dt`` (1/ms): arrays over the nodes. With
        ``hold_distortions`` the :attr:`distortions` keep their values (a solid advances
        them, :class:`Distortion`); the other states see ``dlambda_dt`` where their
        equations hold it."""
        n = len(Ta)
        args = [np.broadcast_to(np.asarray(a, dtype=float), (n,)) for a in (Ca_i, lambda_f,
                                                                            dlambda_dt)]
        p = self.parameter_values if parameters is None else parameters
        kernel = self.kernel.step_held if hold_distortions else self.kernel.step
        kernel(*states, *args, float(t), float(dt), p, Ta)

    # -- the rate implicitly: the distortions and T_a as expressions ---------------------
    @cached_property
    def distortions(self) -> tuple[Distortion, ...]:
        """The states of the form dζ/dt = A dλ/dt − c ζ (Land 2017: ζ_s, ζ_w), A and c the
        model's expressions at :attr:`values`."""
        values = self.values
        return tuple(Distortion(name, float(_evaluate(_expr(a), values, _NUMPY)),
                                float(_evaluate(_expr(c), values, _NUMPY)))
                     for name, a, c in self.kernel.distortions)

    @property
    def rate_states(self) -> tuple[str, ...]:
        """The states whose derivative holds dλ/dt (the distortions, and any other)."""
        return self.kernel.rate_states

    def tension(self, lam, states: Mapping[str, object], backend: str = "numpy"):
        """The model's T_a (kPa) of the fibre stretch ``lam`` and ``states`` (name → value:
        every state T_a depends on) as a NumPy array (``backend="numpy"``) or a UFL
        expression (``"ufl"``: values may be UFL expressions, Functions, numbers)."""
        lib = {"numpy": _NUMPY, "ufl": _UFL}[backend]
        values = {**self.values, **dict(states), STRETCH: lam}
        return _evaluate(self._tension_expr, values, lib)

    @property
    def tension_states(self) -> tuple[str, ...]:
        """The states T_a depends on (Land 2017: XS, XW, ζ_s, ζ_w)."""
        names = {str(x) for x in self._tension_expr.free_symbols}
        return tuple(k for k in self.state_names if k in names)

    @cached_property
    def _tension_expr(self):
        return _expr(self.kernel.tension)


# -- sympy expressions of the model, evaluated with NumPy or UFL ----------------------------

def _expr(text: str):
    import sympy

    return sympy.sympify(text)


_NUMPY = {"min": np.minimum, "max": np.maximum, "abs": np.abs, "exp": np.exp}


class _UFLOps:
    def __getitem__(self, name):
        import ufl

        return {"min": ufl.min_value, "max": ufl.max_value, "abs": abs, "exp": ufl.exp}[name]


_UFL = _UFLOps()


def _evaluate(e, values: Mapping[str, object], lib):
    """A sympy expression with each symbol replaced by ``values[name]``, the functions by
    ``lib``'s (min, max, abs, exp): arithmetic on numbers, arrays or UFL alike."""
    import sympy

    if e.is_Symbol:
        if e.name not in values:
            raise CellModelError(f"contraction model: T_a needs {e.name!r}, not given")
        return values[e.name]
    if e.is_Number:
        return float(e)
    args = [_evaluate(a, values, lib) for a in e.args]
    if e.is_Add:
        return reduce(lambda a, b: a + b, args)
    if e.is_Mul:
        return reduce(lambda a, b: a * b, args)
    if e.is_Pow:
        return args[0] ** args[1]
    for kind, name in ((sympy.Min, "min"), (sympy.Max, "max"), (sympy.Abs, "abs"),
                       (sympy.exp, "exp")):
        if isinstance(e, kind):
            return reduce(lib[name], args) if len(args) > 1 else lib[name](args[0])
    raise CellModelError(f"contraction model: cannot evaluate {e.func.__name__} in {e}")


def _inline(expr, assignments: dict):
    """``expr`` with every intermediate replaced by its expression, recursively."""
    while True:
        subs = {s: assignments[s.name].expr for s in expr.free_symbols if s.name in assignments}
        if not subs:
            return expr
        expr = expr.subs(subs)


def _rate_terms(ode, assignments: dict) -> tuple[tuple, tuple]:
    """(distortions as (state, srepr A, srepr c), every state whose dy/dt holds dλ/dt)."""
    import sympy

    params = {p.name for p in ode.parameters} - set(INPUTS)
    rate = next(p.symbol for p in ode.parameters if p.name == RATE)
    distortions, rate_states = [], []
    for d in ode.sorted_state_derivatives():
        f = _inline(d.expr, assignments)
        if rate not in f.free_symbols:
            continue
        rate_states.append(d.state.name)
        y = d.state.symbol
        A, minus_c = sympy.diff(f, rate), sympy.diff(f, y)
        constant = all(s.name in params for s in (A.free_symbols | minus_c.free_symbols))
        if constant and sympy.simplify(f - A * rate - minus_c * y) == 0:
            distortions.append((d.state.name, sympy.srepr(A), sympy.srepr(-minus_c)))
    return tuple(distortions), tuple(rate_states)


def _generate(ode) -> tuple[str, tuple, tuple, tuple, str, tuple, tuple]:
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
    distortions, rate_states = _rate_terms(ode, assignments)
    held = {name for name, _, _ in distortions}

    def hold(e: str) -> str:          # "_new_Zetas = ..." -> "_new_Zetas = Zetas"
        name = e.split(" =")[0].removeprefix("_new_")
        return f"_new_{name} = {name}" if e.startswith("_new_") and name in held else e
    eqs_held = [hold(e) for e in eqs]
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
    signature = ", ".join([*map(_arg, states), *map(_arg, INPUTS), "t", "dt", "parameters",
                           "_out_Ta"])

    def function(name, equations):
        lines = [f"    {p} = parameters[{i}]" for i, p in enumerate(others)]
        lines += ["    for _i in range(_out_Ta.shape[0]):"]
        lines += [f"        {i} = {_arg(i)}[_i]" for i in INPUTS]
        lines += [f"        {s} = {_arg(s)}[_i]" for s in states]
        lines += [f"        {e}" for e in equations]
        lines += [f"        {s} = _new_{s}" for s in states]
        lines += [f"        {_arg(s)}[_i] = {s}" for s in states]
        lines += [f"        {e}" for e in tension]
        lines += [f"        _out_Ta[_i] = {OUTPUT}"]
        return ['@numba.njit(cache=True, nogil=True, error_model="numpy")',
                f"def {name}({signature}):", *lines, "", ""]

    source = "\n".join([
        '"""Generated by mefx.contraction from a gotranx model; do not edit."""',
        "import math", "import numba", "", "",
        *function("step", eqs), *function("step_held", eqs_held)])
    ta = sympy.srepr(_inline(assignments[OUTPUT].expr, assignments))
    return source, tuple(states), tuple(others), rl, ta, distortions, rate_states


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
        source, states, others, rl, ta, distortions, rate_states = _generate(ode)
        values = {p.name: float(p.value) for p in ode.parameters}
        meta = {"states": states, "parameters": others,
                "defaults": [(p, values[p]) for p in others],
                "initial": [(s.name, float(s.value)) for s in ode.states], "rush_larsen": rl,
                "tension": ta, "distortions": distortions, "rate_states": rate_states}
        folder.mkdir(parents=True, exist_ok=True)
        atomic.write_text(module_path, source)
        atomic.write_json(meta_path, meta, end="")
    spec = importlib.util.spec_from_file_location(f"mefx_contraction_{key}", module_path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    kernel = _LOADED[key] = ContractionKernel(
        module.step, module.step_held, tuple(meta["states"]), tuple(meta["parameters"]),
        tuple(map(tuple, meta["defaults"])), tuple(map(tuple, meta["initial"])),
        tuple(meta["rush_larsen"]), str(module_path), meta["tension"],
        tuple(map(tuple, meta["distortions"])), tuple(meta["rate_states"]))
    return kernel
