"""How the solid is solved: Newton (PETSc SNES, line search ``basic``), the paper's chord
Newton on the previous factorisation, and (load, T_a) continuation."""

from __future__ import annotations

from dataclasses import dataclass, field

from mefx.errors import SolidDiverged  # noqa: F401 (its old home)


@dataclass(frozen=True)
class SolverPolicy:
    """Newton for the solid.

    Converged when ‖R‖ ≤ rtol ‖R0‖ (R0 the residual the increment starts from), or
    ‖R‖ ≤ rtol ‖R_ref‖ with ``reference_scale`` (R_ref the residual of the full load on the
    reference state, so a warm re-solve after a tiny increment is not driven to round-off,
    and one whose residual is already small is skipped: the paper's coupled loop), or
    ‖R‖ ≤ atol.
    ``jacobian``: ``modified`` first tries the previous solve's Jacobian and factorisation
    (chord Newton, ``modified_max_it`` iterations), then falls back to full Newton; ``full``
    reassembles and refactors every iteration. ``continuation``: the homotopy from the last
    converged (load, T_a) to the target is walked in ``steps`` equal increments, each halved
    on divergence up to ``max_cuts`` times in all.
    """

    rtol: float = 1e-6
    atol: float = 0.0
    reference_scale: bool = True
    max_it: int = 25
    linear: str = "mumps"
    jacobian: str = "modified"
    modified_max_it: int = 8
    continuation: bool = True
    max_cuts: int = 8
    steps: int = 1
    quadrature_degree: int = 4

    def __post_init__(self):
        if self.linear not in ("mumps", "bicgstab-ilu"):
            raise ValueError(f"linear solver must be 'mumps' or 'bicgstab-ilu', got {self.linear!r}")
        if self.jacobian not in ("modified", "full"):
            raise ValueError(f"jacobian must be 'modified' or 'full', got {self.jacobian!r}")
        if self.steps < 1:
            raise ValueError(f"continuation steps must be >= 1, got {self.steps}")


@dataclass
class SolveReport:
    """One ``Solid.solve``: its target load, Newton iterations, Jacobians assembled,
    continuation cuts, the homotopy fractions reached (one per converged increment) and
    each attempt's residual history."""

    load: float
    iterations: int = 0
    jacobians: int = 0
    cuts: int = 0
    skipped: bool = False
    fractions: list = field(default_factory=list)
    increment_iterations: list = field(default_factory=list)
    residuals: list = field(default_factory=list)
    wall_s: float = 0.0
