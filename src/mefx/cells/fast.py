"""Kernels generated from a gotranx model beside the exact ``step`` (:mod:`mefx.cells.ode`).

``quadrature_load``: the ionic current at the quadrature points (state-variable
interpolation, :mod:`mefx.ionic_current`) in one loop over the cells: at each point only
the states dV/dt reads are interpolated (17 of TP06's 19) and only the assignments dV/dt
needs are evaluated (no gate rate, no steady state, no Rush–Larsen exponential), and
w_q det J Δt dV/dt φ_i is summed onto the cell's vertices. The states themselves still
advance at the nodes.

``step_tables`` / ``tabulate``: the reaction step with lookup tables over the potential V,
in the way of openCARP's LIMPET. A table column is

- for a gate y whose rate g = ∂f/∂y and y-free part f0 = f(y = 0) depend on V only (and
  on parameters): E = e^{gΔt} and F = f0 (e^{gΔt} − 1)/g, so Rush–Larsen is y ← E y + F
  (13 of TP06's gates but fCass and R′, which depend on Ca_ss);
- the largest sub-expressions of the other assignments that depend on V only and contain
  an exp, a log, a non-integer power or a Piecewise (a factor group of a product or a sum,
  a whole assignment; inside a Piecewise branch only an exp or a whole assignment, so a
  guarded removable singularity is never tabulated without its guard).

The columns are evaluated exactly on V0, V0 + ΔV, … (parameters and Δt included) and
interpolated linearly; a V outside the table takes the exact expressions. A second table
holds the costly assignments that are functions of W = V − X alone, X one other assignment
(``_shifted``; TP06: I_K1 of V − E_K, whose 4 exps were a sixth of the step), over a W range
three times the V range and ΔV / ``ode.SHIFT_REFINE``; a W outside it takes the exact
expressions. Everything else (concentrations, the reversal potentials) is evaluated as in
``step``.
"""

from __future__ import annotations

import sympy


def _is_expensive_node(node) -> bool:
    if isinstance(node, (sympy.exp, sympy.log, sympy.Piecewise)):
        return True
    if isinstance(node, sympy.Function) and not isinstance(node, sympy.Abs):
        return True
    return isinstance(node, sympy.Pow) and not node.exp.is_Integer


class _Model:
    """The model's assignments with what each depends on."""

    def __init__(self, ode, potential: str):
        self.states = [s.name for s in ode.states]
        self.state_symbols = {s.symbol: s.name for s in ode.states}
        self.V = next(s.symbol for s in ode.states if s.name == potential)
        self.params = {p.symbol for p in ode.parameters}
        self.assignments = [(a.symbol, a.expr) for a in ode.sorted_assignments()]
        self.expr = dict(self.assignments)
        self.derivative = {d.state.name: d.symbol for d in ode.sorted_state_derivatives()}
        self.vonly: set = set()          # assignments of V and parameters only
        self.depends_on_v: set = set()
        self.expensive: set = set()
        self.state_deps: dict = {}
        for sym, e in self.assignments:
            fs = e.free_symbols
            if fs <= ({self.V} | self.params | self.vonly):
                self.vonly.add(sym)
            if self.V in fs or fs & self.depends_on_v:
                self.depends_on_v.add(sym)
            if (any(_is_expensive_node(n) for n in sympy.preorder_traversal(e))
                    or fs & self.expensive):
                self.expensive.add(sym)
            direct = {self.state_symbols[f] for f in fs if f in self.state_symbols}
            self.state_deps[sym] = direct.union(*(self.state_deps.get(f, set()) for f in fs))

    def is_vonly(self, e) -> bool:
        return e.free_symbols <= ({self.V} | self.params | self.vonly)

    def of_v(self, e) -> bool:
        fs = e.free_symbols
        return self.V in fs or bool(fs & self.depends_on_v)

    def costly(self, e) -> bool:
        return (any(_is_expensive_node(n) for n in sympy.preorder_traversal(e))
                or bool(e.free_symbols & self.expensive))

    def closure(self, exprs, known=None) -> list:
        """The assignments ``exprs`` need, in the model's order (``known``: replaced ones)."""
        known = known or {}
        need: set = set()
        todo = set().union(*(e.free_symbols for e in exprs))
        while todo:
            s = todo.pop()
            if s in self.expr and s not in need:
                need.add(s)
                todo |= known.get(s, self.expr[s]).free_symbols
        return [s for s, _ in self.assignments if s in need]


class _Tables:
    """Collects the tabulated sub-expressions (deduplicated) while rewriting expressions."""

    def __init__(self, m: _Model):
        self.m = m
        self.columns: list[tuple[str, object]] = []
        self._index: dict = {}

    def symbol(self, e):
        if e not in self._index:
            name = f"_T{len(self.columns)}"
            self._index[e] = sympy.Symbol(name)
            self.columns.append((name, e))
        return self._index[e]

    def rewrite(self, e, in_piecewise: bool = False):
        m = self.m
        worth = m.is_vonly(e) and m.of_v(e) and m.costly(e)
        if e.is_Symbol:
            return self.symbol(e) if worth and e in m.vonly else e
        if e.is_Atom:
            return e
        if worth and (not in_piecewise or isinstance(e, sympy.exp)):
            return self.symbol(e)
        if isinstance(e, sympy.Piecewise):
            return sympy.Piecewise(*[(self.rewrite(x, True), c) for x, c in e.args])
        if isinstance(e, (sympy.logic.boolalg.Boolean, sympy.core.relational.Relational)):
            return e
        if isinstance(e, (sympy.Mul, sympy.Add)) and not in_piecewise:
            group = [a for a in e.args if m.is_vonly(a)]
            if group and len(group) < len(e.args):
                g = e.func(*group)
                if m.of_v(g) and m.costly(g):
                    rest = [self.rewrite(a, in_piecewise) for a in e.args if not m.is_vonly(a)]
                    return e.func(self.symbol(g), *rest, evaluate=False)
        return e.func(*[self.rewrite(a, in_piecewise) for a in e.args])


def _shifted(m: _Model, body: list) -> list:
    """The step's costly assignments that are functions of W = V − X alone, X one other
    assignment (TP06: I_K1 of V − E_K, its 4 exps): (symbol, X, expression of the symbol
    ``_W``, the assignments its exact evaluation needs), the largest ones only (those that
    something not of V − X reads)."""
    W = sympy.Symbol("_W")
    in_body = set(body)
    full: dict = {}                       # symbol → (X, its expression in V and X alone)
    for s, e in m.assignments:
        if s not in in_body or s in m.vonly:
            continue
        fs = e.free_symbols - m.params - {m.V}
        xs = {full[f][0] for f in fs if f in full} | {f for f in fs if f not in full}
        xs -= {f for f in fs if f in m.vonly and not m.of_v(m.expr[f])}
        if len(xs) != 1:
            continue
        (x,) = xs
        if x in m.state_symbols or x not in m.expr or x in full or m.V not in (
                e.free_symbols | set().union(*(full[f][1].free_symbols for f in fs if f in full))):
            continue
        known = {f: full[f][1] for f in fs if f in full}
        known.update({f: m.expr[f] for f in fs if f in m.vonly and not m.of_v(m.expr[f])})
        e_vx = e.xreplace(known)
        e_w = e_vx.subs(m.V, W + x)
        if x in e_w.free_symbols or not (e_w.free_symbols <= m.params | {W}):
            continue
        full[s] = (x, e_vx, e_w)
    users: dict = {}
    for s, e in m.assignments:
        for f in e.free_symbols:
            users.setdefault(f, set()).add(s)
    out = []
    for s, (x, _, e_w) in full.items():
        if not any(_is_expensive_node(n) for n in sympy.preorder_traversal(e_w)):
            continue                      # X may be costly, the function of W is not
        readers = users.get(s, set()) & in_body
        if readers and all(r in full and full[r][0] == x for r in readers):
            continue                      # a part of a larger one
        inner = [t for t in m.closure([m.expr[s]]) if t in full and full[t][0] == x] + [s]
        out.append((s, x, e_w, inner))
    return out


def _header(printer, params) -> list[str]:
    return [f"    {p} = parameters[{i}]" for i, p in enumerate(params)]


def _decorator() -> str:
    return '@numba.njit(cache=True, nogil=True, error_model="numpy")'


def generate(ode, potential: str, rush_larsen: tuple[str, ...], printer, arg) -> tuple[str, dict]:
    """The source of ``quadrature_load``, ``tabulate`` and ``step_tables`` and what the
    caller needs to know of them (table column names, the states at the points)."""
    from gotranx import schemes

    m = _Model(ode, potential)
    p = printer.doprint
    params = [q.name for q in ode.parameters]
    others = [s for s in m.states if s != potential]
    V = potential
    dV = m.derivative[potential]
    out: list[str] = []

    # -- quadrature_load ---------------------------------------------------------------
    need = m.closure([dV])
    at_points = [s for s in m.states
                 if s == V or any(s in m.state_deps[a] for a in need)
                 or s in {m.state_symbols.get(f) for f in m.expr[dV].free_symbols}]
    out += ["", "", _decorator(),
            "def quadrature_load(dofs, phi, w, t, dt, parameters, out, "
            + ", ".join(arg(s) for s in at_points) + "):",
            *_header(printer, params),
            "    for _c in range(dofs.shape[0]):",
            "        for _q in range(phi.shape[0]):",
            *[f"            {s} = 0.0" for s in at_points],
            "            for _k in range(phi.shape[1]):",
            "                _p = phi[_q, _k]",
            "                _d = dofs[_c, _k]",
            *[f"                {s} += _p * {arg(s)}[_d]" for s in at_points],
            *[f"            {p(s)} = {p(m.expr[s])}" for s in need],
            f"            _val = w[_c, _q] * (dt * {p(dV)})",
            "            for _k in range(phi.shape[1]):",
            "                out[dofs[_c, _k]] += _val * phi[_q, _k]", ""]

    # -- the tables --------------------------------------------------------------------
    jac = schemes.diagonal_jacobian(ode)
    sym = {s.name: s.symbol for s in ode.states}
    tables = _Tables(m)
    gate_blocks: dict[str, tuple[object, object]] = {}
    for y in rush_larsen:
        f = m.expr[m.derivative[y]]
        g = jac[y]
        f0 = f.subs(sym[y], 0)
        through = set().union(*(m.state_deps.get(s, set()) for s in f.free_symbols))
        if y in through or not all(m.is_vonly(e) and m.of_v(e) for e in (g, f0)):
            continue                              # not a function of V alone
        gate_blocks[y] = (g, f0)
    rewritten = {s: (e if s in m.vonly else tables.rewrite(e)) for s, e in m.assignments}
    plain = [y for y in others if y not in gate_blocks]
    rl_plain = [y for y in plain if y in rush_larsen]
    rl_rates = {y: tables.rewrite(jac[y]) for y in rl_plain}
    roots = [dV, *(m.derivative[y] for y in plain), *rl_rates.values()]
    body = m.closure(roots, rewritten)
    # again with only what the step reads, so no column is tabulated for nothing
    tables = _Tables(m)
    rewritten = {s: (e if s in m.vonly else tables.rewrite(e)) if s in body else e
                 for s, e in m.assignments}
    rl_rates = {y: tables.rewrite(jac[y]) for y in rl_plain}
    exact_exprs = [e for _, e in tables.columns] + [e for gf in gate_blocks.values() for e in gf]
    exact_need = m.closure(exact_exprs)
    columns = [c for c, _ in tables.columns]
    for y in gate_blocks:
        columns += [f"_E_{y}", f"_F_{y}"]

    def exact_lines(indent: str) -> list[str]:
        lines = [f"{indent}{p(c)} = {p(e)}" for c, e in tables.columns]
        for y, (g, f0) in gate_blocks.items():
            lines += [f"{indent}_g = {p(g)}", f"{indent}_f0 = {p(f0)}",
                      f"{indent}_E_{y} = math.exp(_g * dt)",
                      f"{indent}_F_{y} = ((_f0 * math.expm1(_g * dt) / _g) if _g != 0.0 "
                      "else _f0 * dt)"]
        return lines

    pre = [s for s in body if s in m.vonly]                 # cheap V-only ones the body reads
    fallback = [s for s in exact_need if s not in set(pre)]
    shifted = _shifted(m, body)
    w_columns = [s for s, *_ in shifted]

    def body_lines(names: list, indent: str) -> list[str]:
        """``names``' assignments, a function of V − X from its table (the exact ones it
        needs only where W is outside it, unless something else reads them too)."""
        hidden = {t for s, _, _, inner in shifted if s in names for t in inner}
        while True:
            read = set().union(*(m.expr[s].free_symbols for s in names
                                 if s not in hidden)) - set(w_columns)
            if not read & hidden:
                break
            hidden -= read
        lines = []
        for s in names:
            if s in m.vonly:
                continue
            if s in w_columns:
                k = w_columns.index(s)
                x, inner = shifted[k][1], shifted[k][3]
                lines += [f"{indent}_y = ({V} - {p(x)} - _w0) * _inv_dw",
                          f"{indent}if _y >= 0.0 and _y < _wtop:",
                          f"{indent}    _kw = int(_y)",
                          f"{indent}    {p(s)} = _wtab[_kw, {k}] + (_y - _kw) * "
                          f"(_wtab[_kw + 1, {k}] - _wtab[_kw, {k}])",
                          f"{indent}else:",
                          *[f"{indent}    {p(t)} = {p(rewritten[t])}" for t in inner]]
            elif s not in hidden:
                lines.append(f"{indent}{p(s)} = {p(rewritten[s])}")
        return lines

    out += ["", "", _decorator(), "def tabulate(_v, dt, parameters, _out):",
            *_header(printer, params),
            "    for _i in range(_v.shape[0]):",
            f"        {V} = _v[_i]",
            *[f"        {p(s)} = {p(m.expr[s])}" for s in exact_need],
            *exact_lines("        "),
            *[f"        _out[_i, {k}] = {c}" for k, c in enumerate(columns)], ""]
    out += ["", "", _decorator(), "def tabulate_shifted(_wv, dt, parameters, _out):",
            *_header(printer, params),
            "    for _i in range(_wv.shape[0]):",
            "        _W = _wv[_i]",
            *[f"        _out[_i, {k}] = {p(e_w)}" for k, (_, _, e_w, _) in enumerate(shifted)],
            "        pass", ""]
    out += ["", "", _decorator(),
            "def step_tables(" + ", ".join([arg(V), *map(arg, others), "i_extra", "t", "dt",
                                           "parameters", "rhs", "_tab", "_v0", "_inv_dv",
                                           "_wtab", "_w0", "_inv_dw"]) + "):",
            *_header(printer, params),
            "    _top = _tab.shape[0] - 1.0",
            "    _wtop = _wtab.shape[0] - 1.0",
            f"    for _i in range({arg(V)}.shape[0]):",
            *[f"        {s} = {arg(s)}[_i]" for s in m.states],
            *[f"        {p(s)} = {p(m.expr[s])}" for s in pre],
            f"        _x = ({V} - _v0) * _inv_dv",
            "        if _x >= 0.0 and _x < _top:",
            "            _k = int(_x)",
            "            _a = _x - _k",
            *[f"            {c} = _tab[_k, {k}] + _a * (_tab[_k + 1, {k}] - _tab[_k, {k}])"
              for k, c in enumerate(columns)],
            "        else:",
            *[f"            {p(s)} = {p(m.expr[s])}" for s in fallback],
            *exact_lines("            "),
            "            pass",                 # a model with nothing to tabulate
            *body_lines(body, "        ")]
    for y in others:
        d = p(m.derivative[y])
        if y in gate_blocks:
            out.append(f"        {arg(y)}[_i] = _E_{y} * {y} + _F_{y}")
        elif y in rush_larsen:
            out += [f"        _g = {p(rl_rates[y])}",
                    f"        {arg(y)}[_i] = {y} + (({d} * math.expm1(_g * dt) / _g) "
                    f"if abs(_g) > 1e-08 else {d} * dt)"]
        else:
            out.append(f"        {arg(y)}[_i] = {y} + {d} * dt")
    out += [f"        rhs[_i] = ({V} + {p(dV)} * dt) + dt * i_extra[_i]", ""]

    # -- quadrature_load_tables: dV/dt at the points through the same table ------------
    q_need = m.closure([dV], rewritten)
    q_cols = sorted({str(f) for s in q_need for f in rewritten[s].free_symbols} & set(columns),
                    key=columns.index)
    q_exact = m.closure([e for c, e in tables.columns if c in q_cols])
    q_pre = [s for s in q_need if s in m.vonly]
    out += ["", "", _decorator(),
            "def quadrature_load_tables(dofs, phi, w, t, dt, parameters, out, _tab, _v0, _inv_dv, "
            "_wtab, _w0, _inv_dw, " + ", ".join(arg(s) for s in at_points) + "):",
            *_header(printer, params),
            "    _top = _tab.shape[0] - 1.0",
            "    _wtop = _wtab.shape[0] - 1.0",
            "    for _c in range(dofs.shape[0]):",
            "        for _q in range(phi.shape[0]):",
            *[f"            {s} = 0.0" for s in at_points],
            "            for _k in range(phi.shape[1]):",
            "                _p = phi[_q, _k]",
            "                _d = dofs[_c, _k]",
            *[f"                {s} += _p * {arg(s)}[_d]" for s in at_points],
            *[f"            {p(s)} = {p(m.expr[s])}" for s in q_pre],
            f"            _x = ({V} - _v0) * _inv_dv",
            "            if _x >= 0.0 and _x < _top:",
            "                _k = int(_x)",
            "                _a = _x - _k",
            *[f"                {c} = _tab[_k, {columns.index(c)}] + _a * (_tab[_k + 1, "
              f"{columns.index(c)}] - _tab[_k, {columns.index(c)}])" for c in q_cols],
            "            else:",
            *[f"                {p(s)} = {p(m.expr[s])}" for s in q_exact if s not in set(q_pre)],
            *[f"                {c} = {p(e)}" for c, e in tables.columns if c in q_cols],
            "                pass",
            *body_lines(q_need, "            "),
            f"            _val = w[_c, _q] * (dt * {p(dV)})",
            "            for _k in range(phi.shape[1]):",
            "                out[dofs[_c, _k]] += _val * phi[_q, _k]", ""]
    meta = {"table_columns": columns, "quadrature_states": at_points,
            "tabulated_gates": list(gate_blocks),
            "shifted_columns": [[str(s), str(x)] for s, x, _, _ in shifted]}
    return "\n".join(out), meta
