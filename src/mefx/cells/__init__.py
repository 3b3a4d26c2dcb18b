"""Cell models: what a node of tissue does between diffusion solves.

A cell model, to the simulation, is:

- ``potential`` states: the membrane potential (the one that diffuses) and
  ``state_names``, the others, with ``initial_values`` (name → value) and ``u_rest``;
- ``reaction_step()``: a callable ``(u, [states...], i_extra, t, dt, rhs)`` that writes
  rhs = u + Δt (du/dt + i_extra) and advances the other states in place, at every node,
  from the values at time t.

:class:`mefx.ionic.FentonKarma` (the paper's model, a hand-written kernel) and
:class:`mefx.cells.ode.OdeModel` (any gotranx ``.ode`` file, compiled) are the two kinds.
"""

import numpy as np

from mefx.cells.ode import CellModelError, OdeModel, builtin_models

__all__ = ["CellModelError", "OdeModel", "builtin_models", "integrate"]


def integrate(model, dt: float, t_end: float, stimulus=None) -> tuple[np.ndarray, dict]:
    """One cell with the tissue's own kernel: returns t and {state name: trace}, the
    potential first. ``stimulus(t)`` is the applied current (added to du/dt)."""
    steps = int(round(t_end / dt))
    step = model.reaction_step()
    initial = model.initial_values
    u = np.array([initial[model.potential]])
    states = [np.array([initial[name]]) for name in model.state_names]
    rhs, i_ext = np.empty(1), np.zeros(1)
    out = np.empty((steps + 1, 1 + len(states)))
    out[0] = [u[0], *(s[0] for s in states)]
    for n in range(steps):
        i_ext[0] = stimulus(n * dt) if stimulus is not None else 0.0
        step(u, states, i_ext, n * dt, dt, rhs)
        u[0] = rhs[0]
        out[n + 1] = [u[0], *(s[0] for s in states)]
    names = (model.potential, *model.state_names)
    return np.arange(steps + 1) * dt, {name: out[:, k] for k, name in enumerate(names)}
